"""An on-disk cache for the engine's built kernels (the step, the neighbour rebuild, the energy pass).

A scene's step is a closure over other ``@njit`` kernels (the law's pair kernel for its effects, the
integrator, the boundary, the observers' reducers), so numba's own ``cache=True`` never hits: it keys a
closure on the pickled cell contents, and a pickled dispatcher carries a random per-process uuid. Every
``granular-fw`` run, sweep worker and test file then paid the 15-20 s of compiling the same step again.

Here the key is a *fingerprint of the code*, taken through everything the kernel can reach: the
bytecode and constants of each function, its closure cells and the globals its code names, recursively
through dispatchers and intrinsics, plus a hash of every source file of the installed ``granular_fw``
(which covers what a fingerprint cannot see, e.g. ``@overload`` implementations) and the numba,
llvmlite and numpy versions. numba still checks the CPU and the source file's stamp. Anything the
fingerprint does not know how to hash (an object that is not code, a number, a string, a module or a
class) makes the kernel uncacheable: it is then compiled as before, never loaded stale.

``GRANULAR_FW_KERNEL_CACHE=0`` turns the cache off; ``NUMBA_CACHE_DIR`` moves it (numba's locators:
``__pycache__`` beside the source where writable, else the user-wide cache).
"""

from __future__ import annotations

import functools
import hashlib
import os
import types

import numba
from numba.core import caching
from numba.core.dispatcher import Dispatcher

ENV = "GRANULAR_FW_KERNEL_CACHE"


def enabled() -> bool:
    return os.environ.get(ENV, "1").strip().lower() not in ("0", "false", "no", "off")


def _disjoint_function_ids():
    """Start this process's numba function ids at a random offset.

    numba names a compiled function ``qualname$id``, with ids from a per-process counter, and exports it
    ``linkonce_odr``: when two libraries define the same name, the JIT keeps one, assuming both are the
    same code. That holds within one process. It does not for kernels loaded from the disk cache: two
    closures with the same qualname but different bodies (the step of a damped and of an undamped
    scene), each compiled first in its own process, get the same id there, and a process that loads
    both ran the damped step with the undamped pair pass (found by tests/test_hard_cases.py in CI).
    Ids from disjoint random ranges give every compiled body its own name."""
    import itertools

    from numba.core.bytecode import FunctionIdentity

    start = int.from_bytes(os.urandom(6), "little") * 1_000_000 + 1
    FunctionIdentity._unique_ids = itertools.count(start)


if enabled():
    _disjoint_function_ids()
    # a forked child (the sweep's process pool) would go on from its parent's counter, and two children
    # would name their kernels alike
    os.register_at_fork(after_in_child=_disjoint_function_ids)


class Uncacheable(TypeError):
    """The fingerprint met an object it cannot hash faithfully."""


@functools.cache
def package_fingerprint() -> str:
    """sha256 over the path and bytes of every .py file of the installed granular_fw, and the versions
    of numba, llvmlite and numpy."""
    import llvmlite
    import numpy

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    h = hashlib.sha256()
    for d, dirs, files in os.walk(root):
        dirs[:] = sorted(x for x in dirs if x != "__pycache__")
        for name in sorted(files):
            if name.endswith(".py"):
                path = os.path.join(d, name)
                h.update(os.path.relpath(path, root).encode())
                with open(path, "rb") as fh:
                    h.update(fh.read())
    h.update(f"{numba.__version__}|{llvmlite.__version__}|{numpy.__version__}".encode())
    return h.hexdigest()


def _code_names(code):
    names = set(code.co_names)
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            names |= _code_names(c)
    return names


def _code_fp(code):
    consts = tuple(_code_fp(c) if isinstance(c, types.CodeType)
                   else repr(sorted(c, key=repr)) if isinstance(c, frozenset)  # `in {...}`: repr order varies
                   else repr(c) for c in code.co_consts)
    return ("code", code.co_code.hex(), consts, code.co_names, code.co_varnames, code.co_freevars)


def fingerprint(obj, _seen=None) -> tuple:
    """A nested tuple of strings that changes whenever the code ``obj`` can reach changes."""
    seen = set() if _seen is None else _seen
    if obj is None or isinstance(obj, (bool, int, float, complex, str, bytes)):
        return ("v", type(obj).__name__, repr(obj))
    if isinstance(obj, (tuple, list, frozenset)):
        items = sorted(obj, key=repr) if isinstance(obj, frozenset) else obj
        return (type(obj).__name__,) + tuple(fingerprint(x, seen) for x in items)
    if isinstance(obj, types.ModuleType):
        return ("module", obj.__name__)
    if isinstance(obj, type):
        # a class named by a kernel (rare): its name; a change of its code is caught by the package hash
        # when it is ours, so a class from elsewhere is not trusted
        if not obj.__module__.startswith(("granular_fw", "numba", "numpy", "builtins")):
            raise Uncacheable(f"class {obj.__module__}.{obj.__qualname__}")
        return ("class", obj.__module__, obj.__qualname__)
    if isinstance(obj, Dispatcher):
        opts = tuple(sorted((k, repr(v)) for k, v in obj.targetoptions.items()))
        return ("dispatcher", opts, fingerprint(obj.py_func, seen))
    if isinstance(obj, numba.core.extending._Intrinsic):
        return ("intrinsic", fingerprint(obj._defn, seen))
    if isinstance(obj, types.FunctionType):
        if id(obj) in seen:  # recursion (a kernel naming itself)
            return ("seen", obj.__module__, obj.__qualname__)
        seen.add(id(obj))
        cells = tuple(fingerprint(c.cell_contents, seen) for c in (obj.__closure__ or ()))
        glb = obj.__globals__
        refs = tuple((n, fingerprint(glb[n], seen)) for n in sorted(_code_names(obj.__code__)) if n in glb)
        return ("function", obj.__module__, _code_fp(obj.__code__), cells, refs)
    if isinstance(obj, numba.core.types.Type):
        return ("nbtype", repr(obj))
    raise Uncacheable(f"{type(obj).__module__}.{type(obj).__qualname__}")


class _KeyedImpl(caching.CompileResultCacheImpl):
    """numba's cache of compile results, one index file per kernel role and key (not per function
    name: the step's name is unique per process)."""

    def __init__(self, py_func, role, key):
        self._role = f"{role}_{package_fingerprint()[:8]}_{key[:16]}"
        super().__init__(py_func)
        _prune_once(self.locator.get_cache_path())

    def get_filename_base(self, fullname, abiflags):
        return super().get_filename_base(f"granular_fw_{self._role}", abiflags)


_PRUNED = set()


def _prune_once(path):
    """Delete, once per process and folder, the kernels of other versions of the source (their file
    names carry another package fingerprint): each edit of the package would otherwise leave ~1 MB."""
    if path in _PRUNED:
        return
    _PRUNED.add(path)
    mine = f"_{package_fingerprint()[:8]}_"
    try:
        names = os.listdir(path)
    except OSError:
        return
    for name in names:
        if name.startswith("granular_fw_") and mine not in name and name.endswith((".nbi", ".nbc")):
            try:
                os.remove(os.path.join(path, name))
            except OSError:
                pass


class _TolerantIndex(caching.IndexDataCacheFile):
    """An index that a process cannot read (e.g. its signatures name a law's parameter class this process
    never built) is a miss, not an error."""

    def _load_index(self):
        try:
            return super()._load_index()
        except Exception:  # noqa: BLE001 - any unreadable index only means: compile
            return {}


class KeyedFunctionCache(caching.FunctionCache):
    """A FunctionCache whose index key is the code fingerprint instead of the pickled closure."""

    def __init__(self, py_func, role, key):
        # caching.Cache.__init__ with the impl built for the role
        self._gf_key = key
        self._name = repr(py_func)
        self._py_func = py_func
        self._impl = _KeyedImpl(py_func, role, key)
        self._cache_path = self._impl.locator.get_cache_path()
        self._cache_file = _TolerantIndex(cache_path=self._cache_path, filename_base=self._impl.filename_base,
                                          source_stamp=self._impl.locator.get_source_stamp())
        self.enable()

    def _index_key(self, sig, codegen):
        return (sig, codegen.magic_tuple(), self._gf_key)

    def load_overload(self, sig, target_context):
        try:
            return super().load_overload(sig, target_context)
        except Exception:  # noqa: BLE001 - an entry that does not load (another numba, a torn file) is a miss
            return None


def cached(dispatcher, role: str):
    """Give ``dispatcher`` (an uncompiled ``@njit``) the on-disk cache, keyed on the fingerprint of the
    dispatcher: its options (``parallel``: the serial and the threaded build of one function are different
    code) and its function, which reaches what it was built from (closure cells, the globals it names).
    Returns the dispatcher; left as it is when the cache is off or something it reaches cannot be
    fingerprinted."""
    if not enabled():
        return dispatcher
    try:
        fp = fingerprint(dispatcher)
        key = hashlib.sha256((package_fingerprint() + repr(fp)).encode()).hexdigest()
        dispatcher._cache = KeyedFunctionCache(dispatcher.py_func, role, key)
    except (Uncacheable, RuntimeError, OSError):
        # RuntimeError / OSError: numba found no writable cache location
        pass
    return dispatcher


def cache_folder() -> str:
    """The folder numba's locators choose for the engine's kernels (``NUMBA_CACHE_DIR``, else
    ``__pycache__`` beside the engine's source where writable, else the user-wide cache). The locators key
    the folder on the source file's directory, so this module's own function names the same folder as the
    step's (``builder._rebuild_impl``) without importing the builder (which imports this module)."""
    return caching.FunctionCache(cache_folder)._cache_path


def cache_entries(folder=None) -> list:
    """(file name, bytes) of the engine's cached kernels in ``folder`` (default: ``cache_folder()``)."""
    folder = cache_folder() if folder is None else folder
    try:
        names = sorted(n for n in os.listdir(folder) if n.startswith("granular_fw_") and n.endswith((".nbi", ".nbc")))
    except OSError:
        return []
    return [(n, os.path.getsize(os.path.join(folder, n))) for n in names]


def clear(folder=None) -> int:
    """Delete the engine's cached kernels; returns how many files went."""
    folder = cache_folder() if folder is None else folder
    gone = 0
    for name, _ in cache_entries(folder):
        try:
            os.remove(os.path.join(folder, name))
            gone += 1
        except OSError:
            pass
    return gone

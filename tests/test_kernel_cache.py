"""The on-disk kernel cache (engine/kernel_cache.py): a step loaded in a fresh process is the step
compiled there, bitwise; the key follows the code; what cannot be fingerprinted is never cached."""

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from numba import njit

from granular_fw.engine import kernel_cache as kc

SCRIPT = textwrap.dedent("""
    import json, sys
    import numpy as np
    from granular_fw.demo import collision
    sim, ledger = collision(velocity=3.0, impact_parameter=0.3, steps=400, every=100)
    st = sim._advance.stats
    np.savez(sys.argv[1], x=sim.x, v=sim.v, w=sim.w, hist=sim.hist)
    print(json.dumps({"hits": sum(st.cache_hits.values()), "misses": sum(st.cache_misses.values())}))
""")


def _run(tmp_path, tag, cache):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "nbcache"), GRANULAR_FW_KERNEL_CACHE=cache)
    out = tmp_path / f"{tag}.npz"
    p = subprocess.run([sys.executable, "-c", SCRIPT, str(out)], env=env, capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1]), np.load(out)


def test_a_step_loaded_from_the_cache_is_the_compiled_step_bitwise(tmp_path):
    off, a = _run(tmp_path, "off", "0")
    first, b = _run(tmp_path, "first", "1")
    again, c = _run(tmp_path, "again", "1")
    assert off["hits"] == 0  # no cache: compiled
    assert first["hits"] == 0 and first["misses"] >= 1  # compiled, then saved
    assert again["hits"] >= 1 and again["misses"] == 0  # loaded, nothing compiled
    for name in ("x", "v", "w", "hist"):
        assert np.array_equal(a[name], b[name]) and np.array_equal(a[name], c[name]), name


def _kernel(scale):
    @njit
    def k(x):
        return x * scale
    return k


def test_frozenset_constants_fingerprint_alike_under_any_hash_seed():
    code = ("from granular_fw.engine import kernel_cache as kc\n"
            "def f(x):\n    return x in {'alpha', 'beta', 'gamma', 'delta'}\n"
            "print(repr(kc.fingerprint(f)))")
    outs = {subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                           env=dict(os.environ, PYTHONHASHSEED=str(seed))).stdout for seed in (1, 2, 3)}
    assert len(outs) == 1


def test_the_serial_and_the_threaded_build_have_different_keys():
    """The same function jitted with and without ``parallel=True`` is two kernels: before the options
    entered the key, a threaded scene loaded the serial step and ran on one thread at any thread count."""
    def f(x):
        return x + 1.0

    keys = {kc.cached(njit(parallel=par)(f), "test")._cache._gf_key for par in (False, True)}
    assert len(keys) == 2


def test_the_key_follows_the_code_and_the_closure():
    @njit
    def g(x):
        return x + 1.0

    @njit
    def h(x):
        return x + 2.0

    def outer(fn):
        def f(x):
            return fn(x)
        return f

    assert kc.fingerprint(outer(g)) == kc.fingerprint(outer(g))
    assert kc.fingerprint(outer(g)) != kc.fingerprint(outer(h))  # a callee's body changed
    assert kc.fingerprint(_kernel(2.0).py_func) != kc.fingerprint(_kernel(3.0).py_func)  # a closed-over value
    assert kc.fingerprint(_kernel(2.0).py_func) == kc.fingerprint(_kernel(2.0).py_func)


def test_the_fingerprint_is_the_same_in_another_process():
    code = ("from granular_fw.engine import kernel_cache as kc, builder;"
            "import hashlib;print(hashlib.sha256(repr(kc.fingerprint(builder.make_rebuild(False).py_func)).encode())"
            ".hexdigest())")
    keys = {subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
            for _ in range(2)}
    assert len(keys) == 1


def test_what_cannot_be_fingerprinted_is_not_cached(monkeypatch):
    class Opaque:
        pass

    thing = Opaque()

    def f(x):
        return thing

    with pytest.raises(kc.Uncacheable):
        kc.fingerprint(f)
    d = njit(f)
    before = d._cache
    assert kc.cached(d, "test") is d and d._cache is before  # left as numba made it
    monkeypatch.setenv(kc.ENV, "0")
    d2 = njit(lambda x: x)
    before = d2._cache
    assert kc.cached(d2, "test") is d2 and d2._cache is before


def test_params_pickle_into_a_process_that_never_built_them():
    from granular_fw.contact.jkr_dt import JKRDominikTielens

    p = JKRDominikTielens().params()
    code = ("import pickle,sys;p=pickle.loads(sys.stdin.buffer.read());"
            "print(type(p).__name__, float(p[0]))")
    import pickle

    out = subprocess.run([sys.executable, "-c", code], input=pickle.dumps(p), capture_output=True, check=True)
    name, first = out.stdout.decode().split()
    assert name == type(p).__name__ and float(first) == float(p[0])


def test_kernels_of_other_source_versions_are_pruned(tmp_path):
    mine = f"granular_fw_advance_{kc.package_fingerprint()[:8]}_0123456789abcdef-120.py311.nbi"
    other = "granular_fw_advance_deadbeef_0123456789abcdef-120.py311.nbi"
    foreign = "somebody_else-12.py311.nbi"
    for n in (mine, other, foreign):
        (tmp_path / n).write_bytes(b"x")
    kc._prune_once(str(tmp_path))
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([mine, foreign])


IMPACT = textwrap.dedent("""
    import sys
    import numpy as np
    import granular_fw as gf
    from granular_fw.observe.ledger import EnergyLedger
    out, prebuild, *dampings = sys.argv[1:]
    if prebuild == "1":  # build (not compile) another scene's step first: this one is then advance_2
        m = gf.JKRDominikTielens(material="ice")
        gf.Simulation([[0, 0, 0], [2.05 * m.radius, 0, 0]], model=m)._build()
    rows = []
    for k in map(float, dampings):
        m = gf.JKRDominikTielens(material="ice", damping_coefficient=k)
        r0 = m.radius
        sim = gf.Simulation([[0, 0, 0], [2.05 * r0, 0, 0]], [[3.2, 0, 0], [-3.2, 0, 0]], model=m,
                            observers=[EnergyLedger(every=100)])
        sim.run(3000)
        rows.append(np.concatenate([sim.x.ravel(), sim.v.ravel()]))
    np.save(out, np.array(rows))
""")


def test_kernels_cached_by_different_processes_load_side_by_side(tmp_path):
    """The undamped and the damped step (the same closures with other bodies) compiled each in a process of
    its own, then both loaded into a third: each must run its own pair pass. numba names a compiled
    function qualname + a per-process counter and links it ``linkonce_odr``, so the two processes named
    their different pair passes alike, and the third ran the damped scene with the undamped one (CI,
    tests/test_hard_cases.py). The names in the two cached libraries must not meet. Whether two fresh
    processes happen to number alike depends on their compile histories, so this end-to-end check need
    not meet the collision; the mechanism itself is checked deterministically by the two tests below."""
    import re

    cache = tmp_path / "nbcache"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), GRANULAR_FW_KERNEL_CACHE="1")

    def run(tag, *dampings, cache_on="1"):
        out = tmp_path / f"{tag}.npy"
        subprocess.run([sys.executable, "-c", IMPACT, str(out), "0", *map(str, dampings)], check=True,
                       timeout=600, env=dict(env, GRANULAR_FW_KERNEL_CACHE=cache_on))
        return np.load(out)

    def names():
        found = {}
        for f in sorted(cache.rglob("granular_fw_advance_*.nbc")):
            found[f.name] = set(re.findall(rb"_ZN11granular_fw[0-9A-Za-z_]+", f.read_bytes()))
        return found

    run("a", 0.0)
    first = names()
    run("b", 0.3)  # the same history in another process: only the damping differs
    second = {k: v for k, v in names().items() if k not in first}
    assert len(first) == 1 and len(second) == 1
    (na,), (nb,) = first.values(), second.values()
    assert na and nb and not (na & nb), sorted(na & nb)[:3]
    both = run("c", 0.0, 0.3)  # loads both
    ref = run("ref", 0.0, 0.3, cache_on="0")
    assert not np.array_equal(ref[0], ref[1])  # the control: damping changes the outcome
    assert np.array_equal(both, ref)


def test_numba_function_ids_of_two_processes_are_disjoint():
    """The fix behind the test above: each process numbers its compiled functions from its own random
    offset (without it both start at 1 and every process names its n-th kernel alike)."""
    code = ("import granular_fw; from numba.core.bytecode import FunctionIdentity as F; "
            "print(next(F._unique_ids))")
    starts = [int(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                                 env=dict(os.environ, GRANULAR_FW_KERNEL_CACHE="1")).stdout) for _ in range(2)]
    assert min(starts) > 1_000_000 and abs(starts[0] - starts[1]) > 100_000, starts


def test_forked_children_number_their_functions_apart():
    code = textwrap.dedent("""
        import os, granular_fw
        from numba.core.bytecode import FunctionIdentity as F
        r, w = os.pipe()
        if os.fork() == 0:
            os.write(w, str(next(F._unique_ids)).encode()); os._exit(0)
        os.wait()
        print(next(F._unique_ids), os.read(r, 64).decode())
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env=dict(os.environ, GRANULAR_FW_KERNEL_CACHE="1")).stdout.split()
    parent, child = map(int, out)
    assert abs(parent - child) > 100_000, (parent, child)


def test_cache_command_lists_and_clears(tmp_path):
    """``granular-fw cache`` names the folder and counts the kernels; ``--clear`` empties it."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    folder = subprocess.run([sys.executable, "-c", "from granular_fw.engine import kernel_cache as kc; "
                             "print(kc.cache_folder())"], env=env, capture_output=True, text=True,
                            check=True).stdout.strip()
    os.makedirs(folder, exist_ok=True)
    for n in ("granular_fw_advance_x_y-1.py311.nbi", "granular_fw_advance_x_y-1.py311.1.nbc", "other-1.py311.nbi"):
        with open(os.path.join(folder, n), "wb") as fh:
            fh.write(b"0" * 1000)

    def cli(*args):
        return subprocess.run([sys.executable, "-m", "granular_fw.cli", "cache", *args], env=env,
                              capture_output=True, text=True, check=True).stdout

    assert folder in cli() and "1 cached kernels" in cli()
    assert "removed 2 cached kernel files" in cli("--clear")
    assert sorted(os.listdir(folder)) == ["other-1.py311.nbi"] and "0 cached kernels" in cli()

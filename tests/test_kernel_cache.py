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

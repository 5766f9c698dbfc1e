"""pytest hooks for suites that compile many numba scene variants (import them in a conftest)."""

import os


_EXIT = {"status": 0}


def pytest_sessionfinish(session, exitstatus):
    _EXIT["status"] = int(exitstatus)


def pytest_unconfigure(config):
    # Skip interpreter teardown: LLVM (llvmlite 0.50) can trip an assertion in StringMap::RemoveKey
    # while numba frees many compiled scene variants at exit, after every test has already reported.
    # Known issue, see docs/performance.md; a crash during the tests themselves still fails the run.
    import sys

    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(_EXIT["status"])

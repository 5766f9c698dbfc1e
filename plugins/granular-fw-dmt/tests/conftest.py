# skip LLVM teardown at exit (see granular_fw.testing.exit_hooks)
from granular_fw.testing.exit_hooks import pytest_sessionfinish, pytest_unconfigure  # noqa: F401

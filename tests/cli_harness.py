"""The CLI called in-process, and the shape of a refusal (exit 2, a named error, no traceback), for the
reliability tests (tests/test_reliability*.py)."""

from granular_fw.cli import main


def cli(argv, capsys):
    """granular_fw.cli.main in-process: (exit code, stdout, stderr)."""
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def refused(code, err, *needles, only=True, anywhere=False):
    """Exit 2, no traceback, no ``internal error``, and each of ``needles`` in the refusal: the lines from the
    last ``granular-fw <cmd>: error: ...`` on (``only``: that line is all of stderr), or with ``anywhere``
    anywhere on stderr."""
    assert code == 2, err
    assert "Traceback" not in err and "internal error" not in err, err
    if anywhere:
        refusal = err
    else:
        lines = err.strip().splitlines()
        at = [k for k, ln in enumerate(lines) if ln.startswith("granular-fw ") and ": error: " in ln]
        assert at, err
        if only:
            assert len(lines) == 1, err
        refusal = "\n".join(lines[at[-1]:])
    for s in needles:
        assert s in refusal, err

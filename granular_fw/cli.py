"""``granular-fw`` command line."""

from __future__ import annotations

import argparse
import os
import sys


def _cmd_plugins(args):
    from .registry import describe_all

    rows = describe_all()
    w = max(len(r[1]) for r in rows)
    for kind, name, target, dist in rows:
        print(f"{kind:<15} {name:<{w}}  {target:<55} [{dist}]")
    return 0


def _cmd_material(args):
    from .materials import format_table, material

    overrides = {}
    for item in args.set or ():
        key, _, val = item.partition("=")
        overrides[key] = float(val)
    mat = material(args.name, **overrides)
    extra = _mean_radii_text(mat, args) if args.radius_sigma or args.radii_file else None  # refused before printing
    print(format_table(mat))
    if extra:
        print(extra)
    return 0


def _mean_radii_text(mat, args) -> str:
    """Every mean radius of a distribution of monomer radii (median: the material's radius), with T19 Eq. 33
    and Eq. 31 at --phi for each: the log-normal expectation and the BCCA a run of --n, --seed would build."""
    from .aggregates import generate_bcca
    from .aggregates.radii import check_radius_sigma, lognormal_mean_radii, read_radii_file
    from .materials import mean_radius_strengths
    from .protocol.polydisperse import format_mean_radii, mean_radius_set

    sigma = check_radius_sigma(args.radius_sigma or 0.0)
    if sigma > 0 and args.radii_file:
        raise ValueError("give --radius-sigma (log-normal radii) or --radii-file, not both")
    if not (isinstance(args.phi, float) and 0.0 < args.phi < 1.0):
        raise ValueError(f"--phi (filling factor) must lie in (0, 1), got {args.phi!r}")
    out = []
    if sigma > 0:
        ln = lognormal_mean_radii(mat.radius, sigma).as_dict()
        ln = {"median": mat.radius, **{k: v for k, v in ln.items() if k != "contact_reduced"}}
        out += [f"log-normal radii, median {mat.radius:.4g} m, sigma of ln r = {sigma:g} (expectation):",
                format_mean_radii(ln, *mean_radius_strengths(mat, ln, args.phi), args.phi)]
    radii = read_radii_file(args.radii_file, n=args.n) if args.radii_file else None
    agg = generate_bcca(args.n, mat.radius, seed=args.seed, radius_sigma=sigma, radii=radii)
    r = agg.monomer_radii
    got = mean_radius_set(r, agg.contacts, mat.radius)
    out += [f"the BCCA of n = {args.n}, seed {args.seed} (granular-fw tensile --n {args.n} --seed {args.seed}): radii "
            f"{r.min():.4g} ... {r.max():.4g} m, 2 <R> over its {len(agg.contacts)} contacts:",
            format_mean_radii(got, *mean_radius_strengths(mat, got, args.phi), args.phi)]
    return "\n".join(out)


def _cmd_collide(args):
    from .demo import collision_demo

    return collision_demo(velocity=args.velocity, impact_parameter=args.impact, out=args.out, steps=args.steps)


def _cmd_cache(args):
    from .engine import kernel_cache as kc

    folder = kc.cache_folder()
    if args.clear:
        print(f"removed {kc.clear(folder)} cached kernel files from {folder}")
        return 0
    entries = kc.cache_entries(folder)
    steps = sum(1 for n, _ in entries if n.endswith(".nbi"))
    size = sum(b for _, b in entries) / 1e6
    state = "on" if kc.enabled() else f"off ({kc.ENV}=0)"
    print(f"kernel cache {state}: {folder}\n{steps} cached kernels, {size:.1f} MB")
    return 0


def build_parser():
    p = argparse.ArgumentParser(prog="granular-fw", description="DEM of adhesive dust aggregates")
    sub = p.add_subparsers(dest="command", required=True)
    sp = sub.add_parser("plugins", help="list registered plugins and their distributions")
    sp.set_defaults(func=_cmd_plugins)
    sp = sub.add_parser("material", help="print a material's derived constants in SI and cgs")
    sp.add_argument("name", help="preset: ice or silicate")
    sp.add_argument("--set", action="append", metavar="FIELD=VALUE", help="override a field (SI)")
    sp.add_argument("--radius-sigma", type=float, default=None,
                    help="sigma of ln r: print every mean radius of log-normal radii (median: the radius) with "
                    "Eq. 33 and Eq. 31 for each")
    sp.add_argument("--radii-file", default=None, help="... or of these radii (one per line; exactly --n)")
    sp.add_argument("--n", type=int, default=1024, help="with --radius-sigma / --radii-file: the BCCA's monomers "
                    "(its contacts give 2 <R>; default 1024)")
    sp.add_argument("--seed", type=int, default=1, help="with --radius-sigma: the BCCA's seed (default 1)")
    sp.add_argument("--phi", type=float, default=0.1, help="filling factor of Eq. 33 / Eq. 31 (default 0.1)")
    sp.set_defaults(func=_cmd_material)
    sp = sub.add_parser("collide", help="two-monomer collision demo (prints and plots)")
    sp.add_argument("--velocity", type=float, default=1.0, help="relative speed [m/s]")
    sp.add_argument("--impact", type=float, default=0.0, help="impact parameter in units of r0")
    sp.add_argument("--steps", type=int, default=20000)
    sp.add_argument("--out", default="collision.png")
    sp.set_defaults(func=_cmd_collide)
    sp = sub.add_parser("cache", help="where the compiled kernels are cached, how many, and --clear")
    sp.add_argument("--clear", action="store_true", help="delete the cached kernels (e.g. after editing an "
                    "@overload outside granular_fw, the one change the cache key cannot see)")
    sp.set_defaults(func=_cmd_cache)
    try:
        from .aggregates.cli import register as _agg
    except ImportError:  # pragma: no cover
        _agg = None
    if _agg is not None:
        _agg(sub)
    try:
        from .protocol.cli import register as _proto
    except ImportError:
        _proto = None
    if _proto is not None:
        _proto(sub)
    from .figures import register as _figure

    _figure(sub)
    try:
        from .sweep.cli import register as _sweep
    except ImportError:
        _sweep = None
    if _sweep is not None:
        _sweep(sub)
    return p


def _describe(exc: BaseException) -> str:
    """One line for an exception: its message, with the file name and the OS reason where it has them."""
    if isinstance(exc, OSError) and exc.filename is not None:
        reason = exc.strerror or str(exc)
        name = exc.filename if exc.filename2 is None else f"{exc.filename} -> {exc.filename2}"
        return f"{name!s}: {reason}"
    if isinstance(exc, KeyError) and len(exc.args) == 1:
        return f"missing entry {exc.args[0]!s}"
    msg = str(exc)
    return msg if msg else type(exc).__name__


def _from_h5py(exc: BaseException) -> bool:
    tb = exc.__traceback__
    last = None
    while tb is not None:
        last = tb.tb_frame.f_code.co_filename
        tb = tb.tb_next
    return last is not None and f"{os.sep}h5py{os.sep}" in last


def _user_errors() -> tuple:
    """Exceptions that are user-caused outcomes, not bugs, though not ValueErrors: a network that does not
    span the box (small N), a plugin that cannot be loaded."""
    out = []
    try:
        from .protocol.stages import PercolationError

        out.append(PercolationError)
    except ImportError:  # pragma: no cover
        pass
    from .registry import PluginError

    out.append(PluginError)
    return tuple(out)


def _interrupted(cmd, exc) -> int:
    from .interrupt import Interrupted

    code = getattr(exc, "exit_code", 130)
    name = "SIGTERM" if code == 143 else "SIGINT" if isinstance(exc, Interrupted) else "Ctrl-C"
    detail = getattr(exc, "detail", "")
    print(f"granular-fw {cmd}: interrupted ({name})" + (f"; {detail}" if detail else ""), file=sys.stderr, flush=True)
    return code


def main(argv=None):
    """Entry point. No traceback reaches the user: bad input and file errors (ValueError, including
    granular_fw.preflight.InputError and tomllib.TOMLDecodeError; KeyError, TypeError; OSError,
    including FileNotFoundError, PermissionError and h5py's errors; a network that does not span the box;
    a plugin that cannot be loaded) print ``granular-fw <cmd>: error: ...`` and exit 2; SIGINT exits 130
    and SIGTERM 143, saying what was kept (granular_fw/interrupt.py); anything else prints an
    internal-error line and exits 1 (set ``GRANULAR_FW_DEBUG=1`` for the traceback)."""
    import signal

    from . import interrupt

    import threading

    main_thread = threading.current_thread() is threading.main_thread()
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)} if main_thread else {}
    interrupt.install()
    try:
        return _main(argv, interrupt)
    finally:  # in-process callers (tests, notebooks) get their handlers back
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)


def _main(argv, interrupt):
    args = build_parser().parse_args(argv)
    cmd = getattr(args, "command", None) or "?"
    debug = os.environ.get("GRANULAR_FW_DEBUG", "") not in ("", "0")
    from .validate import numba_cache_problem

    problem = numba_cache_problem()
    if problem:  # numba would silently write kernels into the installed package
        print(f"granular-fw {cmd}: error: {problem}", file=sys.stderr)
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt as exc:
        return _interrupted(cmd, exc)
    except SystemError as exc:  # a signal raised inside a compiled call: still an interrupt, not a bug
        if interrupt.pending() is None:
            if debug:
                raise
            print(f"granular-fw {cmd}: internal error: SystemError: {_describe(exc)} "
                  "(set GRANULAR_FW_DEBUG=1 to see the traceback)", file=sys.stderr)
            return 1
        return _interrupted(cmd, interrupt.Interrupted(interrupt.pending()))
    except BrokenPipeError:  # e.g. piped into `head`: nothing left to tell; keep the exit flush quiet
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        return 1
    except (ValueError, KeyError, TypeError, OSError, ArithmeticError, MemoryError) as exc:
        if debug:
            raise
        print(f"granular-fw {cmd}: error: {_describe(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:  # a bug: still no traceback for the user, but say how to get one
        if debug:
            raise
        if isinstance(exc, _user_errors()):
            print(f"granular-fw {cmd}: error: {_describe(exc)}", file=sys.stderr)
            return 2
        if _from_h5py(exc):  # h5py's own RuntimeErrors are file problems, not bugs
            print(f"granular-fw {cmd}: error: {_describe(exc)}", file=sys.stderr)
            return 2
        print(f"granular-fw {cmd}: internal error: {type(exc).__name__}: {_describe(exc)} "
              "(set GRANULAR_FW_DEBUG=1 to see the traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())

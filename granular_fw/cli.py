"""``granular-fw`` command line."""

from __future__ import annotations

import argparse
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
    print(format_table(material(args.name, **overrides)))
    return 0


def _cmd_collide(args):
    from .demo import collision_demo

    return collision_demo(velocity=args.velocity, impact_parameter=args.impact, out=args.out, steps=args.steps)


def build_parser():
    p = argparse.ArgumentParser(prog="granular-fw", description="DEM of adhesive dust aggregates")
    sub = p.add_subparsers(dest="command", required=True)
    sp = sub.add_parser("plugins", help="list registered plugins and their distributions")
    sp.set_defaults(func=_cmd_plugins)
    sp = sub.add_parser("material", help="print a material's derived constants in SI and cgs")
    sp.add_argument("name", help="preset: ice or silicate")
    sp.add_argument("--set", action="append", metavar="FIELD=VALUE", help="override a field (SI)")
    sp.set_defaults(func=_cmd_material)
    sp = sub.add_parser("collide", help="two-monomer collision demo (prints and plots)")
    sp.add_argument("--velocity", type=float, default=1.0, help="relative speed [m/s]")
    sp.add_argument("--impact", type=float, default=0.0, help="impact parameter in units of r0")
    sp.add_argument("--steps", type=int, default=20000)
    sp.add_argument("--out", default="collision.png")
    sp.set_defaults(func=_cmd_collide)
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
    try:
        from .sweep.cli import register as _sweep
    except ImportError:
        _sweep = None
    if _sweep is not None:
        _sweep(sub)
    return p


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, KeyError, TypeError) as exc:
        print(f"granular-fw {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

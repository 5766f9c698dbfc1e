"""``granular-fw tensile`` and ``granular-fw compress``."""

from __future__ import annotations

import json
import math

OPTIONS = [
    # (flag, config key, type, help)
    ("--n", "n", int, "number of monomers (power of two)"),
    ("--phi-init", "phi_init", float, "filling factor at the end of compression"),
    ("--material", "material", str, "ice or silicate"),
    ("--model", "contact_model", str, "contact law by registry name (`granular-fw plugins`): jkr_dt (default, T19) "
     "or e.g. dmt_mindlin (the granular-fw-dmt plugin)"),
    ("--model-option", "model_options", "keyvalue", "a field of the contact law, KEY=VALUE (repeatable), "
     "e.g. friction_coefficient=0.5 for dmt_mindlin"),
    ("--radius", "radius", "length", "monomer radius, e.g. 0.1um (the median with --radius-sigma)"),
    ("--radius-sigma", "radius_sigma", float, "sigma of ln r: log-normal monomer radii of median --radius "
     "(default 0: equal monomers)"),
    ("--radii-file", "radii_file", str, "text file of monomer radii, one per line (m, or e.g. 2.3um); exactly --n"),
    ("--gamma", "surface_energy", float, "surface energy [J m^-2]"),
    ("--xi-crit", "critical_rolling_displacement", "length", "critical rolling displacement, e.g. 8A or 0.8nm"),
    ("--k-n", "damping_coefficient", float, "normal damping coefficient k_n (T19 Eq. 5)"),
    ("--v-b", "boundary_speed", float, "stretching boundary speed [m/s] (default: --v-b-ratio x c_s,eff(phi_init))"),
    ("--v-b-ratio", "boundary_speed_ratio", float, "v_b in units of c_s,eff(phi_init), T19 Eq. 10 (default: "
     "min(0.2 c_s,eff, 0.3 v_break), v_break = sqrt(2 E_break / m0) of the law)"),
    ("--allow-dynamic", "allow_dynamic", "flag", "permit v_b >= c_s,eff (the run then measures inertia, not strength)"),
    ("--compression-rate", "compression_rate", float, "compression rate C_v (dL/dt = -C_v L / t_c)"),
    ("--max-speed-ratio", "max_speed_ratio", float, "cap on the compression face speed in units of c_s,eff"),
    ("--spanning-speed-ratio", "spanning_speed_ratio", "optional_float",
     "cap on the compression face speed, in units of c_s,eff, once the network spans the box (none: off)"),
    ("--compression-breaking-ratio", "compression_breaking_ratio", "optional_float",
     "cap on the compression face speed in units of the law's breaking speed sqrt(2 E_break / m0), lowered while "
     "the kinetic energy per monomer exceeds E_break / 4 (default 0.25; none: off)"),
    ("--compression-start", "compression_start", str, "first_contact (default: the smallest cube where no "
     "periodic image interacts yet) or isolated (the loose cube of model_spec F.3)"),
    ("--seed", "seed", int, "BCCA seed"),
    ("--threads", "threads", int, "numba threads"),
    ("--window", "window", int, "stress averaging window [steps]"),
    ("--stop-phi-change", "stop_phi_change", "optional_float", "the stop rule waits for 3 averaging windows "
     "of at most this relative change of phi (default 0.1, T19 section 2.5); none: 3 stress windows"),
    ("--relax-steps", "relax_steps", int, "relaxation steps between compression and stretching "
     "(default: half a sound crossing, L0 / (2 c_s,eff), in whole windows; 0: none)"),
    ("--initial-state", "initial_state", str, "stretch a state saved by `granular-fw compress --states` "
     "(skips the compression; seed, phi_init and compression settings are the state's)"),
]


def _length(text):
    """'0.1um', '8A' or '8Å', '0.8nm', bare metres: the package's one length parser (exact decimal scaling)."""
    from ..aggregates.io import parse_length

    return parse_length(text)


def _optional_float(text, flag):
    """'none' / 'off' -> None, else a float (the option named in the error)."""
    if text.strip().lower() in ("none", "off"):
        return None
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"{flag} takes a number or 'none', got {text!r}") from None


def _kinetic_text(res) -> str:
    """The compression's kinetic energy per monomer over the contact breaking energy, where measured."""
    k = res.get("compression_max_kinetic_over_breaking_spanning")
    if k is None or not k > 0:  # no compression in this run (None, NaN), or a law without a breaking energy
        return ""
    from .stages import Compress

    flag = "" if k <= Compress.STATIC_KINETIC_RATIO else " NOT STATIC"
    return f", kinetic energy per monomer <= {k:.2g} E_break{flag}"


def _spanning_text(res):
    """', then <= 0.3 (cap 0.3) once spanning at phi = ...' for the headline, or ''."""
    cap, phi = res.get("compression_spanning_speed_cap"), res.get("compression_spanning_phi")
    if cap is None or phi is None:
        return ""
    return (f"; once the network spans the box at phi = {phi:.3g}: <= "
            f"{res['compression_max_face_over_sound_speed_spanning']:.3g} c_s,eff, cap {cap:g}")


def _key_values(items):
    """["a=1", "b=x"] -> {"a": 1.0, "b": "x"} (numbers where they parse)."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--model-option takes KEY=VALUE, got {item!r}")
        try:
            out[key.strip()] = float(value)
        except ValueError:
            out[key.strip()] = value.strip()
    return out


def _config(args):
    from .tensile import TensileConfig

    given = {}
    for flag, key, typ, _ in OPTIONS:
        val = getattr(args, key)
        if val is not None:
            given[key] = (_length(val) if typ == "length" else _key_values(val) if typ == "keyvalue"
                          else _optional_float(val, flag) if typ == "optional_float" else val)
    if getattr(args, "accuracy", None):  # a preset (granular_fw/protocol/presets.py), then the TOML, then flags
        from .presets import config_from

        cfg = config_from(args.accuracy, args.config, given)
    else:
        cfg = TensileConfig.from_toml(args.config, **given) if args.config else TensileConfig.from_mapping(given)
    if cfg.initial_state:
        from ..preflight import check_h5_file

        check_h5_file(cfg.initial_state, "--initial-state", kind="state")
    return cfg


def _add_options(sp):
    sp.add_argument("--config", help="TOML file with any of the options (unknown keys are errors)")
    for flag, key, typ, hlp in OPTIONS:
        if typ == "flag":
            sp.add_argument(flag, dest=key, action="store_const", const=True, default=None, help=hlp)
        elif typ == "keyvalue":
            sp.add_argument(flag, dest=key, action="append", default=None, metavar="KEY=VALUE", help=hlp)
        else:
            sp.add_argument(flag, dest=key, type=str if typ in ("length", "optional_float") else typ, default=None,
                            help=hlp)


def _check_outputs(args, checkpoint=False):
    """Refuse bad resource flags, unwritable outputs, an output that is another output or an input, and an
    existing result (without --overwrite), all before the first step (issue 29)."""
    import os

    from ..preflight import InputError, check_distinct_paths, check_output_path, check_overwrite
    from ..validate import check_resources

    check_resources(threads=getattr(args, "threads", None), checkpoint_every=getattr(args, "checkpoint_every", None),
                    window=getattr(args, "window", None), relax_steps=getattr(args, "relax_steps", None))
    if getattr(args, "predict_only", False) and not getattr(args, "accuracy", None):
        raise InputError("--predict-only predicts from an accuracy preset: give --accuracy {draft,standard,paper} "
                         "with it (without it the full run would start)")
    check_output_path(args.out, what="--out")
    if checkpoint:
        check_output_path(args.out + ".ckpt", what="--out (checkpoint)")
    if getattr(args, "json", None):
        check_output_path(args.json, what="--json")
    if getattr(args, "states", None):
        check_output_path(os.path.join(args.states, "state_phi0.h5"), what="--states")
    base = os.path.splitext(args.out)[0]
    outputs = {"--out": args.out, "--out's checkpoint": args.out + ".ckpt", "--out's lock": args.out + ".lock",
               "--json": getattr(args, "json", None)}
    plots = ("_pressure.png",) if getattr(args, "states", None) is not None or hasattr(args, "targets") else (
        "_stress.png", "_dissipation.png")
    outputs.update({f"--out's plot {base + p!r}": base + p for p in plots})
    if getattr(args, "states", None):
        from .pipeline import state_path

        for phi in getattr(args, "targets", None) or ():
            outputs[f"--states (phi = {phi:g})"] = state_path(args.states, phi)
    check_distinct_paths(outputs, {"--config": getattr(args, "config", None),
                                   "--initial-state": getattr(args, "initial_state", None)})
    resuming = checkpoint and not getattr(args, "fresh", False) and os.path.exists(args.out + ".ckpt")
    if not resuming and getattr(args, "seeds", None) is None:
        over = getattr(args, "overwrite", False)
        check_overwrite(args.out, "--out", over)
        check_overwrite(getattr(args, "json", None), "--json", over)
        for what, path in outputs.items():
            if what.startswith("--states"):
                check_overwrite(path, what, over)


def _locked_run(args, run):
    """``run()`` holding ``<out>.lock`` (a second writer of the same --out is refused), after removing the
    temporary files an interrupted run left next to --out."""
    import sys

    from ..atomic import clean_stale_temporaries, output_lock

    with output_lock(args.out, "--out"):
        removed = clean_stale_temporaries(args.out)
        if removed:
            print(f"removed {len(removed)} temporary file(s) an interrupted run left: "
                  f"{', '.join(p.name for p in removed)}", file=sys.stderr, flush=True)
        try:
            return run()
        except KeyboardInterrupt as exc:  # stopped before the stages stepped: say what is on disk
            if getattr(exc, "detail", ""):
                raise
            import os
            import signal

            from ..interrupt import Interrupted

            ckpt = args.out + ".ckpt"
            kept = (f"the checkpoint {ckpt} from an earlier segment is kept; rerun the same command to resume"
                    if os.path.exists(ckpt) else "nothing was kept (no checkpoint yet)")
            raise Interrupted(getattr(exc, "signum", signal.SIGINT), kept) from None


# T19 tested Eq. 33's independence of xi_crit over xi_crit / r0 = 2 A / 0.1 um to 32 A / 0.1 um (their Fig. 8)
XI_OVER_R0_TESTED = (2e-3, 3.2e-2)
# this model's P_max / Eq. 33 = A (xi_crit / r0 / 8e-3)^B: `python benchmarks/main_job_rows.py scales`, ten
# N = 1024 row groups at phi_init = 0.1 (docs/tensile.md, "Two stress scales")
XI_FIT_PREFACTOR, XI_FIT_EXPONENT = 0.94, 0.19


def xi_note(cfg) -> str | None:
    """A line for runs whose xi_crit / r0 lies outside the range in which T19 tested that Eq. 33 does not
    depend on xi_crit, with this model's measured P_max / Eq. 33 there; None elsewhere, and for a law
    without Eq. 33 or without rolling."""
    model = cfg.model()
    c = getattr(model, "constants", None)
    xi = getattr(c, "xi_roll_crit", None)
    if not xi or model.tensile_strength_prediction(cfg.phi_init) is None:
        return None
    ratio = xi / c.r0
    if XI_OVER_R0_TESTED[0] <= ratio <= XI_OVER_R0_TESTED[1]:
        return None
    expect = XI_FIT_PREFACTOR * (ratio / 8e-3) ** XI_FIT_EXPONENT
    return (f"note: xi_crit / r0 = {ratio:.2g} is outside {XI_OVER_R0_TESTED[0]:g}-{XI_OVER_R0_TESTED[1]:g}, where T19 "
            f"tested that Eq. 33 does not depend on xi_crit; at phi_init = 0.1 this model gives P_max / Eq. 33 ~ "
            f"{XI_FIT_PREFACTOR:g} (xi_crit/r0 / 8e-3)^{XI_FIT_EXPONENT:g} = {expect:.2f} "
            f"(docs/tensile.md, 'Two stress scales')")


def _cmd_tensile(args):
    from .tensile import run_tensile

    _check_outputs(args, checkpoint=True)
    cfg = _config(args)
    cfg.check()  # refuse a dynamic stretch before building anything
    note = xi_note(cfg)
    if note:
        print(note, flush=True)
    if args.accuracy:  # predicted wall time and P_max band, from docs/accuracy.md's study
        from .presets import announce

        pred = announce(cfg, calibrate_now=not args.no_calibration)
        if args.seeds is not None:  # the ensemble's CI and wall time from the same study (protocol/ensemble.py)
            from .ensemble import format_ensemble_prediction

            print(format_ensemble_prediction(cfg, pred, args.seeds, args.workers), flush=True)
        if args.predict_only:
            return 0
    if args.seeds is not None:  # an ensemble of seeds (protocol/ensemble.py)
        from .ensemble import run_from_cli

        return run_from_cli(args, cfg)
    print(f"stretching at v_b = {cfg.resolved_boundary_speed():.4g} m/s = "
          f"{cfg.resolved_boundary_speed() / cfg.sound_speed():.3g} c_s,eff(phi_init = {cfg.phi_init:g}) = "
          f"{cfg.sound_speed():.4g} m/s (set by: {cfg.boundary_speed_rule()[1]})",
          flush=True)
    if cfg.scales() is not None:  # unequal monomers: which radius set each scale (protocol/polydisperse.py)
        from .polydisperse import format_scales

        print(format_scales(cfg), flush=True)
    res = _locked_run(args, lambda: run_tensile(cfg, out=args.out, checkpoint_every=args.checkpoint_every,
                                                resume=not args.fresh))
    if res.get("measurement_failed"):  # issue 29: never printed as a tensile strength
        from ..atomic import atomic_write_json
        from .analysis import MeasurementFailed

        if args.json:
            atomic_write_json(args.json, {k: v for k, v in res.items() if k != "plots"}, indent=2)
        raise MeasurementFailed(f"no tensile strength measured: {res['failure_reason']}. The run is kept in "
                                f"{args.out}{' and ' + args.json if args.json else ''} with measurement_failed: true")
    pred = res["eq33_prediction_Pa"]  # None: the law has no Eq. 33 (no ratio is printed)
    qs = "quasi-static" if res["quasi_static"] else "NOT QUASI-STATIC (quasi_static: false)"
    vbr = res.get("boundary_speed_over_breaking_speed")
    vbr = f" = {vbr:.2g} v_break" if vbr is not None and math.isfinite(vbr) else ""
    print(f"[{qs}] v_b = {res['boundary_speed_m_s']:.4g} m/s = {res['boundary_speed_over_sound_speed']:.3g} c_s,eff{vbr}; "
          f"compression face <= {res['compression_max_face_over_sound_speed']:.3g} c_s,eff (cap "
          f"{res['compression_speed_cap']:g}{_spanning_text(res)}){_kinetic_text(res)}; {res['window_steps']}-step windows; "
          f"relax {res['relax_steps']} steps; "
          f"stopped: {res['stop_reason']}")
    print(f"tensile strength P_max = {res['tensile_strength_coarse_Pa']:.4g} Pa at "
          f"{res['phi_at_peak_coarse_over_phi_init']:.3f} phi_init (windows of {res['coarse_window_steps']} steps, "
          f"phi changing <= 10 % in each: T19 section 2.5)"
          + (f"; ratio to Eq. 33 {res['tensile_strength_coarse_Pa'] / pred:.3f}" if pred is not None else ""))
    print(f"  with the {res['window_steps']}-step windows: {res['tensile_strength_Pa']:.4g} Pa at phi = "
          f"{res['phi_at_peak']:.4g} ({res['phi_at_peak_over_phi_init']:.3f} phi_init)"
          + (f"; ratio {res['ratio_to_eq33']:.3f}" if pred is not None else ""))
    if pred is not None:
        print(f"Eq. 33 (0.12 F_c/r0^2 phi_init^1.8) = {pred:.4g} Pa")
    else:
        print(f"contact law {res['contact_model']}: no closed-form tensile strength to compare with (no Eq. 33)")
    if res["compressive_strength_eq9_Pa"] is not None:
        print(f"compressive strength (Eq. 9, E_roll of T19) at phi_init = {res['compressive_strength_eq9_Pa']:.4g} Pa")
    if res.get("polydisperse"):  # issue 26: which mean radius puts P_max on Eq. 33
        from .polydisperse import format_mean_radii

        print(f"unequal monomers: radii {res['radius_min_m']:.4g} ... {res['radius_max_m']:.4g} m; Eq. 33 and Eq. 31 "
              f"at phi_init for each mean radius of the run (2 <R> over the contacts when the stretch started):")
        print(format_mean_radii(res["mean_radii_m"], res["eq33_by_mean_radius_Pa"], res["eq31_by_mean_radius_Pa"],
                                res["phi_init"], pmax=res["tensile_strength_coarse_Pa"]))
    print(f"{res['steps']} steps, {res['particle_steps']:.3g} particle-steps, {res['wall_time_s']:.1f} s; "
          f"wrote {args.out} and {', '.join(res.get('plots', []))}")
    if args.json:
        from ..atomic import atomic_write_json

        atomic_write_json(args.json, {k: v for k, v in res.items() if k != "plots"}, indent=2)
    return 0


def _cmd_compress(args):
    from .tensile import run_compress

    _check_outputs(args, checkpoint=True)
    cfg = _config(args)
    targets = args.targets or [cfg.phi_init]
    cfg = cfg.__class__(**{**__import__("attrs").asdict(cfg), "phi_init": max(targets)})
    from ..validate import check_physics

    check_physics(cfg)  # the model's validity before BCCA and the kernel build
    cfg.check_unequal_monomers()  # radius_sigma / radii_file: each pair's validity, the box against the cutoff
    res = _locked_run(args, lambda: run_compress(cfg, targets, out=args.out, states_dir=args.states,
                                                 checkpoint_every=args.checkpoint_every, resume=not args.fresh))
    r = res["records"]
    print(f"{'phi':>10} {'P [Pa]':>12}")
    for phi, p in zip(r["filling_factor"], r["pressure"]):
        print(f"{phi:10.4g} {p:12.4g}")
    print(f"wrote {args.out} and {res['plot']} ({res['steps']} steps, {res['wall_time_s']:.1f} s)")
    for phi, path in sorted(res["states"].items()):
        print(f"state at phi = {phi:g}: {path}  (granular-fw tensile --initial-state {path})")
    return 0


def _preset_name(text):
    import argparse

    from .presets import PRESETS, unknown_preset_message

    if text not in PRESETS:
        raise argparse.ArgumentTypeError(unknown_preset_message(text))
    return text


def register(sub):
    sp = sub.add_parser("tensile", help="BCCA -> compression -> stretching: the tensile strength (main job)")
    _add_options(sp)
    sp.add_argument("--out", default="tensile.h5md", help="H5MD output path (.h5md: MDAnalysis recognises it alone)")
    sp.add_argument("--checkpoint-every", type=int, default=None, help="checkpoint interval [steps]")
    sp.add_argument("--fresh", action="store_true", help="ignore an existing checkpoint")
    sp.add_argument("--json", help="also write the results as JSON")
    sp.add_argument("--overwrite", action="store_true", help="replace an existing --out / --json (refused without)")
    sp.add_argument("--accuracy", type=_preset_name, default=None, metavar="{draft,standard,paper}",
                    help="accuracy preset: dt, v_b, N, windows and compression cap from docs/accuracy.md (flags and "
                    "--config keys override it); prints the predicted wall time and P_max band first")
    sp.add_argument("--predict-only", action="store_true", help="with --accuracy: print the prediction and stop")
    sp.add_argument("--no-calibration", action="store_true",
                    help="with --accuracy: predict from the study's speed, without timing this machine first")
    from .ensemble import add_arguments

    add_arguments(sp)  # --seeds, --workers, --precision, --max-seeds, --dask, --pair
    sp.set_defaults(func=_cmd_tensile)
    sp = sub.add_parser("compress", help="static compression only: P(phi) with Eq. 9")
    _add_options(sp)
    sp.add_argument("--targets", type=float, nargs="*", help="filling factors to reach (default phi_init)")
    sp.add_argument("--out", default="compress.h5md")
    sp.add_argument("--states", help="directory for the full state at each target (for tensile --initial-state)")
    sp.add_argument("--checkpoint-every", type=int, default=None,
                    help="checkpoint interval [steps]; rerunning the same command resumes from OUT.ckpt")
    sp.add_argument("--fresh", action="store_true", help="ignore an existing checkpoint")
    sp.add_argument("--overwrite", action="store_true", help="replace an existing --out (refused without)")
    sp.set_defaults(func=_cmd_compress)

"""The tensile strength from the stretch's stress windows: the peak, windows merged to <= 10 % change of phi
(T19 section 2.5), and the results dictionary of a run (``run_tensile`` returns it, the H5MD file and the
JSON carry it). The reference lines come from the contact law (``tensile_strength_prediction``: T19 Eq. 33
for JKR-DT; a law without one gives None, and the results then carry no ratio)."""

from __future__ import annotations

import math

import numpy as np

from .stages import Compress, Relax, windows_per_group

#: the pinned estimator of the tensile strength (issue 25; docs/tensile.md, "The estimator"). T19 section 3.1
#: reads: "We choose the number of time steps when the rate of change of the volume filling factor does not
#: exceed 10%. [...] The maximum value of tensile stress is called the tensile strength": the maximum of P_x
#: over averaging windows as long as phi allows within a 10 % change, i.e. the merged windows below. The
#: maximum over the 10^4-step stress windows (``tensile_strength_Pa``) stays as the second column.
ESTIMATOR = "tensile_strength_coarse_Pa"
ESTIMATOR_PHI = "phi_at_peak_coarse_over_phi_init"
ESTIMATOR_READING = ("T19 sections 2.5 and 3.1 read literally: P_x averaged over windows whose length is the number "
                     "of steps in which phi changes by at most 10 % (10^4 steps at least), and P_max the largest "
                     "of those averages; the maximum over the 10^4-step windows is the other column (_fine)")


def coarsen_windows(px, phi, counts, phi_start, max_phi_change=0.1):
    """Merge consecutive stress windows into the longest fixed-size groups within which phi changes by at
    most ``max_phi_change`` (relative), as T19 Fig. 3 (right) does with 2e5-step windows. Returns
    (group means of P_x weighted by steps, group mean phi, windows per group)."""
    px, phi, counts = (np.asarray(a, float) for a in (px, phi, counts))
    if len(px) == 0:
        return px, phi, 0
    k = windows_per_group(phi_start, phi, max_phi_change)
    m = len(px) // k
    if m == 0:
        return px[:0], phi[:0], k
    w = counts[:m * k].reshape(m, k)
    pm = (px[:m * k].reshape(m, k) * w).sum(1) / w.sum(1)
    return pm, phi[:m * k].reshape(m, k).mean(1), k


def stretch_slice(vs, context, idx_stretch):
    """The virial records and the selection of the windows that end after stage ``idx_stretch`` began."""
    r = vs.as_arrays()
    s0 = context["stage_steps"].get(idx_stretch)
    sel = r["step"] > s0 if s0 is not None else np.zeros(len(r["step"]), bool)
    return r, sel


def stretch_series(vs, context, stretch):
    """The stretch's windows: (records, its full windows, those past the start transient)."""
    r, sel = stretch_slice(vs, context, max(context["stage_steps"]))
    full = sel & (r["window_steps"] == stretch.grid)
    return r, full, full & (r["filling_factor"] <= stretch.transient_phi_ratio * stretch.phi_init)


def _prediction(value):
    return None if value is None else float(value)


class MeasurementFailed(ValueError):
    """The run ended without a tensile strength (no counted window); a user-facing outcome, not a bug."""


def measurement_failure(pmax, pmax_coarse, series) -> str | None:
    """Why a stretch measured no tensile strength, or None when it did (issue 29): a P_max that is not
    finite or not positive (the network carried no tension: P_x < 0 is compression), or a stress that never
    rose above its value in the stretch's first window (it only fell: no peak was resolved). ``series``: P_x
    [Pa] of the stretch's full windows in order."""
    for name, value in (("P_max", pmax), ("P_max (windows of <= 10 % phi change)", pmax_coarse)):
        if not math.isfinite(value):
            return f"{name} = {value} is not finite"
        if value <= 0.0:
            return (f"{name} = {value:.4g} Pa is not positive: the network carried no tension (P_x < 0 is "
                    f"compression)")
    series = np.asarray(series, float)
    if len(series) >= 2 and not np.max(series[1:]) > series[0]:
        return (f"the tensile stress never rose above its value at the start of the stretch ({series[0]:.4g} Pa; "
                f"largest later {np.max(series[1:]):.4g} Pa): no peak was resolved")
    return None


def results(cfg, sim, stages, context, wall) -> dict:
    """The results of a finished run (the stretch is ``stages[-1]``, its windows in ``context["virial"]``).
    A failed measurement (:func:`measurement_failure`) carries ``measurement_failed: True`` and its
    ``failure_reason``; its numbers are no tensile strength."""
    stretch = stages[-1]
    idx = max(context["stage_steps"])
    r, full, counting = stretch_series(context["virial"], context, stretch)
    if not counting.any():
        raise MeasurementFailed(f"the stretch ended ({stretch.stop_reason}) before any full stress window below "
                                f"{stretch.transient_phi_ratio} phi_init: no tensile strength measured")
    px = r["tensile_stress"][counting]
    phi = r["filling_factor"][counting]
    k = int(np.argmax(px))
    pmax = float(px[k])
    model = sim.model
    pred = _prediction(model.tensile_strength_prediction(stretch.phi_init))
    pc, phic, kc = coarsen_windows(r["tensile_stress"][full], r["filling_factor"][full], r["window_steps"][full],
                                   stretch.phi_init)
    okc = phic <= stretch.transient_phi_ratio * stretch.phi_init
    kk = int(np.flatnonzero(okc)[np.argmax(pc[okc])]) if okc.any() else -1
    window = int(stretch.grid)
    comp = next((s for s in stages if isinstance(s, Compress)), None)
    relax = next((s for s in stages if isinstance(s, Relax)), None)
    failure = measurement_failure(pmax, float(pc[kk]) if kk >= 0 else math.nan, r["tensile_stress"][full])
    res = {
        # issue 29: a negative or non-finite P_max, or a stress that never rose, is no tensile strength
        "measurement_failed": failure is not None,
        "failure_reason": failure,
        "phi_init": float(stretch.phi_init),
        "tensile_strength_Pa": pmax,
        "phi_at_peak": float(phi[k]),
        "phi_at_peak_over_phi_init": float(phi[k] / stretch.phi_init),
        # the law's closed-form strengths (JKR-DT: T19 Eq. 33 and Eq. 9); None where it has none
        "eq33_prediction_Pa": pred,
        "ratio_to_eq33": pmax / pred if pred is not None else None,
        "compressive_strength_eq9_Pa": _prediction(model.compressive_strength_prediction(stretch.phi_init)),
        # the same with windows merged up to a 10 % change of phi (T19 Fig. 3 right)
        "tensile_strength_coarse_Pa": float(pc[kk]) if kk >= 0 else math.nan,
        "ratio_coarse_to_eq33": float(pc[kk]) / pred if kk >= 0 and pred is not None else None,
        "phi_at_peak_coarse_over_phi_init": float(phic[kk] / stretch.phi_init) if kk >= 0 else math.nan,
        "coarse_window_steps": int(kc * window),
        "window_steps": window,
        # what was run: the stretch speed against c_s,eff (T19 Eq. 10), the compression against its cap
        "boundary_speed_m_s": float(stretch.boundary_speed),
        "sound_speed_m_s": float(stretch.boundary_speed / stretch.speed_ratio),
        "boundary_speed_over_sound_speed": float(stretch.speed_ratio),
        "quasi_static": bool(stretch.quasi_static),
        # v_b over the breaking speed sqrt(2 E_break / m): warned above Stretch.BREAKING_SPEED_RATIO
        "boundary_speed_over_breaking_speed": float(stretch.breaking_speed_ratio),
        "stop_reason": stretch.stop_reason,
        "stop_phi_change": stretch.stop_phi_change,
        "compression_rate_Cv": float(cfg.compression_rate),
        "compression_speed_cap": float(cfg.max_speed_ratio),
        "compression_max_face_over_sound_speed": float(comp.max_face_ratio) if comp is not None else math.nan,
        "compression_spanning_speed_cap": cfg.spanning_speed_ratio,
        # the face cap in units of v_break, and the smallest fraction of it the kinetic energy allowed (issue 24)
        "compression_breaking_speed_cap": cfg.compression_breaking_ratio,
        "compression_min_throttle": float(comp.min_throttle) if comp is not None else math.nan,
        "compression_spanning_phi": float(comp.spanning_phi) if comp is not None and comp.spanning_phi > 0 else None,
        "compression_max_face_over_sound_speed_spanning": float(comp.max_face_ratio_spanning) if comp is not None else math.nan,
        # kinetic energy per monomer over the contact breaking energy (static: <= Compress.STATIC_KINETIC_RATIO)
        "compression_max_kinetic_over_breaking_spanning": float(comp.max_kinetic_ratio_spanning) if comp is not None else math.nan,
        "relax_steps": int(relax.steps) if relax is not None else 0,
        "steps": int(sim.step),
        "stretch_steps": int(sim.step - context["stage_steps"][idx]),
        "particle_steps": int(sim.step) * sim.n,
        "wall_time_s": wall,
        "contacts_end": int(len(sim.contacts())),
        "effects": ", ".join(sorted(sim.effects)),
        "contact_model": cfg.contact_model,
        # the stretch's P_x(phi), its stress windows and the <= 10 % phi averaging windows (T19 Figs. 3, 4, 8)
        "stress_curve": {"filling_factor": r["filling_factor"][full].tolist(),
                         "tensile_stress_Pa": r["tensile_stress"][full].tolist(),
                         "filling_factor_coarse": np.asarray(phic).tolist(),
                         "tensile_stress_coarse_Pa": np.asarray(pc).tolist()},
    }
    if getattr(sim, "polydisperse", False):  # every mean radius with its Eq. 33 and Eq. 31 (issue 26)
        from .polydisperse import results_entries

        res.update(results_entries(cfg, sim, stretch, res["tensile_strength_coarse_Pa"]))
    return res

"""Pictures with matplotlib (Agg): shaded-sphere renders of aggregates and the analysis plots.

The render is a per-pixel z-buffer of exact sphere impostors (numba): for each monomer, the pixels inside its
projected disk get depth z + sqrt(R^2 - rho^2) and the sphere normal; the nearest wins. Shading is Blinn-Phong
(ambient + Lambert + specular) with depth cueing, rendered at ``supersample``x and box-filtered, then shown
with ``imshow`` on axes in micrometres. Intersections and occlusion are exact, so 16384 overlapping-looking
monomers stay readable where a scatter plot would smear.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional, Sequence

import numpy as np
from numba import njit

from .bcca import Aggregate
from .io import atomic_path

__all__ = ["render_aggregate", "view_rotation", "plot_neighbour_counts", "plot_fractal_fit"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path, dpi) -> Path:
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower() or "png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=dpi)
    return path


def view_rotation(positions: np.ndarray, view: str = "principal") -> np.ndarray:
    """Rotation matrix whose rows are the screen x, screen y and toward-viewer axes.

    "principal": largest principal axis of the gyration tensor horizontal, smallest toward the viewer (the
    most spread-out view); "x", "y", "z": look down that axis.
    """
    if view == "principal":
        d = positions - positions.mean(axis=0)
        w, v = np.linalg.eigh(d.T @ d)
        r = v[:, ::-1].T.copy()  # rows: largest, middle, smallest
        if np.linalg.det(r) < 0:
            r[2] *= -1
        return r
    axes = {"x": [[0, 1, 0], [0, 0, 1], [1, 0, 0]], "y": [[0, 0, 1], [1, 0, 0], [0, 1, 0]], "z": np.eye(3)}
    if view not in axes:
        raise ValueError(f"view must be 'principal', 'x', 'y' or 'z', got {view!r}")
    return np.asarray(axes[view], dtype=np.float64)


@njit(cache=True)
def _zbuffer(px, py, pz, rad, width, height):
    """Depth and normal buffers of spheres given in pixel units (x right, y down, z toward viewer); ``rad``
    holds each sphere's radius in pixels."""
    depth = np.full((height, width), -np.inf)
    nrm = np.zeros((height, width, 3))
    for s in range(len(px)):
        r = rad[s]
        x0 = max(int(math.floor(px[s] - r)), 0)
        x1 = min(int(math.ceil(px[s] + r)), width - 1)
        y0 = max(int(math.floor(py[s] - r)), 0)
        y1 = min(int(math.ceil(py[s] + r)), height - 1)
        r2 = r * r
        for iy in range(y0, y1 + 1):
            dy = iy + 0.5 - py[s]
            for ix in range(x0, x1 + 1):
                dx = ix + 0.5 - px[s]
                q = dx * dx + dy * dy
                if q < r2:
                    dz = math.sqrt(r2 - q)
                    z = pz[s] + dz
                    if z > depth[iy, ix]:
                        depth[iy, ix] = z
                        nrm[iy, ix, 0] = dx / r
                        nrm[iy, ix, 1] = -dy / r
                        nrm[iy, ix, 2] = dz / r
    return depth, nrm


def _shade(depth, nrm, color, background, light=(-0.45, 0.55, 0.70), fog=0.45):
    hit = np.isfinite(depth)
    lgt = np.asarray(light, dtype=np.float64)
    lgt /= np.linalg.norm(lgt)
    half = lgt + np.array([0.0, 0.0, 1.0])
    half /= np.linalg.norm(half)
    lam = np.clip(nrm @ lgt, 0.0, 1.0)
    spec = np.clip(nrm @ half, 0.0, 1.0) ** 40
    zmin = depth[hit].min() if hit.any() else 0.0
    zmax = depth[hit].max() if hit.any() else 1.0
    cue = 1.0 - fog * (zmax - np.where(hit, depth, zmax)) / max(zmax - zmin, 1e-30)
    base = np.asarray(color, dtype=np.float64)
    rgb = (0.3 + 0.7 * lam)[..., None] * base * cue[..., None] + 0.35 * spec[..., None] * cue[..., None]
    rgb = np.clip(rgb, 0.0, 1.0)
    out = np.empty(depth.shape + (3,))
    out[:] = np.asarray(background, dtype=np.float64)
    out[hit] = rgb[hit]
    return out


def render_aggregate(
    agg: Aggregate,
    path=None,
    view: str = "principal",
    size_px: int = 1600,
    supersample: int = 2,
    color: Sequence[float] = (0.55, 0.72, 0.92),
    background: Sequence[float] = (1.0, 1.0, 1.0),
    title: Optional[str] = None,
    dpi: int = 200,
):
    """Draw ``agg`` as shaded spheres. Returns the matplotlib Figure; saves it when ``path`` is given.

    ``size_px`` is the long side of the rendered image (before the figure frame); the short side follows the
    aspect ratio of the projected aggregate.
    """
    plt = _pyplot()
    rot = view_rotation(agg.positions, view)
    x = (agg.positions - agg.positions.mean(axis=0)) @ rot.T  # screen coordinates, metres
    r0 = agg.radius
    rad = np.asarray(agg.monomer_radii, dtype=np.float64)
    pad = 4.0 * max(r0, float(rad.max()))
    lo = x[:, :2].min(axis=0) - pad
    hi = x[:, :2].max(axis=0) + pad
    span = hi - lo
    scale = supersample * size_px / span.max()  # pixels per metre
    w = max(int(math.ceil(span[0] * scale)), 1)
    h = max(int(math.ceil(span[1] * scale)), 1)
    px = (x[:, 0] - lo[0]) * scale
    py = (hi[1] - x[:, 1]) * scale  # image rows grow downward
    pz = x[:, 2] * scale
    order = np.argsort(pz)  # far to near: fewer buffer overwrites
    depth, nrm = _zbuffer(
        np.ascontiguousarray(px[order]), np.ascontiguousarray(py[order]), np.ascontiguousarray(pz[order]),
        np.ascontiguousarray(rad[order] * scale), w, h
    )
    img = _shade(depth, nrm, color, background)
    if supersample > 1:
        hh, ww = (h // supersample) * supersample, (w // supersample) * supersample
        img = img[:hh, :ww].reshape(hh // supersample, supersample, ww // supersample, supersample, 3).mean(axis=(1, 3))
        w, h = ww, hh
    um = 1e6
    extent = (lo[0] * um, (lo[0] + w / scale) * um, (hi[1] - h / scale) * um, hi[1] * um)
    fig_w = 7.0
    fig_h = max(2.5, fig_w * h / max(w, 1) + 0.8)
    fig, ax = plt.subplots(figsize=(fig_w, fig_h))
    ax.imshow(img, extent=extent, interpolation="lanczos", origin="upper")
    ax.set_xlabel("screen x [\u00b5m]")
    ax.set_ylabel("screen y [\u00b5m]")
    if title is None:
        title = (
            f"{agg.method.upper()}  N = {agg.n}, "
            + (f"median r = {r0 * 1e6:.3g} \u00b5m, \u03c3(ln r) = {np.std(np.log(agg.radii)):.2f}" if agg.polydisperse
               else f"r0 = {r0 * 1e6:.3g} \u00b5m")
            + (f", seed {agg.seed}" if agg.seed is not None else "")
            + (f", {agg.material}" if agg.material else "")
        )
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    if path is not None:
        _save(fig, path, dpi)
    return fig


def plot_neighbour_counts(r_over_r0, counts, path=None, label: str = "aggregate", title: Optional[str] = None):
    """Log-log N(r < r_in) against r_in/r0 with D = 2 and D = 3 guide lines (Tatsuuma et al. 2019 Fig. 10)."""
    plt = _pyplot()
    r = np.asarray(r_over_r0, dtype=np.float64)
    c = np.asarray(counts, dtype=np.float64)
    fig, ax = plt.subplots(figsize=(5.2, 4.2))
    ax.loglog(r, c, "o-", ms=3, lw=1.2, label=label)
    ref = np.argmin(np.abs(r - 4.0))
    for d, style in ((2, "--"), (3, ":")):
        ax.loglog(r, c[ref] * (r / r[ref]) ** d, "k" + style, lw=0.9, label=f"$\\propto r_{{in}}^{d}$ (D = {d})")
    ax.set_ylim(0.8, c.max() * 2)
    ax.set_xlabel("$r_{in}/r_0$")
    ax.set_ylabel("$N(r < r_{in})$")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", lw=0.3, alpha=0.5)
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    if path is not None:
        _save(fig, path, 150)
    return fig


def plot_fractal_fit(fit, path=None, full=None, samples=None, literature_D: float = 1.9, title: Optional[str] = None):
    """ln N against <ln(R_g/r0)> per size with the fitted power law (left) and the local D between doublings
    (right), Mukai et al. 1992 / Okuzumi et al. 2009 D = 1.9 for comparison.

    ``full`` (optional): a FractalFit over all sizes, drawn in grey outside the fit range and used for the local
    D panel. ``samples`` (optional): dict size -> ln(R_g/r0) of every cluster, drawn as faint points.
    """
    plt = _pyplot()
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 4.2), gridspec_kw={"width_ratios": [1.35, 1]})
    if samples:
        for m, v in samples.items():
            v = np.asarray(v)
            ax.plot(np.exp(v), np.full(len(v), m), ".", color="0.8", ms=1.5, zorder=1)
    if full is not None:
        ax.plot(np.exp(full.mean_log_rg), full.sizes, "o", mfc="none", color="0.5", ms=5, zorder=2,
                label="mean over clusters (all sizes)")
    rg = np.exp(fit.mean_log_rg)
    err = rg * fit.sem_log_rg
    ax.errorbar(rg, fit.sizes, xerr=err, fmt="o", color="C0", ms=5, zorder=3,
                label=f"fitted sizes N = {fit.n_min} ... {fit.n_max}")
    lo = np.exp((full or fit).mean_log_rg).min()
    xx = np.geomspace(lo / 1.2, rg.max() * 1.3, 50)
    d_err = fit.D_err if math.isnan(fit.D_boot_err) else fit.D_boot_err
    k_err = fit.k0_err if math.isnan(fit.k0_boot_err) else fit.k0_boot_err
    ax.plot(xx, fit.k0 * xx**fit.D, "C3-", lw=1.2, zorder=2,
            label=f"fit: D = {fit.D:.3f} $\\pm$ {d_err:.3f}, $k_0$ = {fit.k0:.2f} $\\pm$ {k_err:.2f}")
    xm = math.exp(float(np.mean(fit.mean_log_rg)))
    ax.plot(xx, fit.k0 * xm**fit.D * (xx / xm) ** literature_D, "k--", lw=0.9,
            label=f"D = {literature_D} (Mukai+1992, Okuzumi+2009)")
    ax.set_xscale("log")
    ax.set_yscale("log", base=2)
    ax.set_xlabel("$R_g/r_0$")
    ax.set_ylabel("N")
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(True, which="both", lw=0.3, alpha=0.5)
    src = full if full is not None else fit
    mid = np.sqrt(src.sizes[1:] * src.sizes[:-1])
    ax2.plot(mid, src.local_D, "o-", color="C2", label="local D, doubling N -> 2N")
    ax2.set_xscale("log", base=2)
    ax2.axhline(fit.D, color="C3", lw=1, label=f"fitted D ({fit.n_min} ... {fit.n_max})")
    ax2.axhline(literature_D, color="k", ls="--", lw=0.9, label=f"D = {literature_D}")
    ax2.set_xlabel("N (geometric mean of N and 2N)")
    ax2.set_ylabel("local D")
    ax2.legend(fontsize=8)
    ax2.grid(True, which="both", lw=0.3, alpha=0.5)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    if path is not None:
        _save(fig, path, 150)
    return fig

"""Initial aggregates (hierarchical BCCA, BPCA) and their structure analysis. See docs/aggregates.md.

Typical use::

    from granular_fw.aggregates import generate_bcca, percolates, fractal_fit
    agg = generate_bcca(16384, "0.1um", seed=3, material="ice")   # positions (N, 3) m, contacts (N-1, 2)
    fit = fractal_fit([generate_bcca(4096, 1e-7, seed=s) for s in range(10)], n_min=256)
    ok = percolates(x, pairs, box_lengths, axes=(0,))               # before stretching along x
    poly = generate_bcca(1024, "0.1um", seed=3, radius_sigma=0.4)   # log-normal radii, median 0.1 um
    mean_radii(poly.radii, poly.contacts)                            # the mean radii of docs/polydisperse.md
"""

from .analysis import (
    FractalFit,
    cluster_size_samples,
    contact_pairs,
    coordination_distribution,
    coordination_numbers,
    fit_fractal_dimension,
    fractal_fit,
    mass_radius_dimension,
    minimum_image_shifts,
    neighbour_counts,
    network_images,
    percolates,
    power_law_slope,
    radius_of_gyration,
    spanning_axes,
    subcluster_radii_of_gyration,
    unwrap_positions,
)
from .bcca import BCCA, Aggregate, generate_bcca
from .bpca import BPCA, generate_bpca
from .export import export, write_extxyz, write_lammps_dump, write_vtp
from .io import parse_length, read_h5md, read_h5md_box, write_h5md
from .radii import (
    MeanRadii,
    filling_factor_of,
    lognormal_from_mean_sd,
    lognormal_mean_radii,
    mean_radii,
    read_radii_file,
    reduced_radii,
)

__all__ = [
    "Aggregate",
    "BCCA",
    "BPCA",
    "generate_bcca",
    "generate_bpca",
    "radius_of_gyration",
    "subcluster_radii_of_gyration",
    "cluster_size_samples",
    "FractalFit",
    "fit_fractal_dimension",
    "fractal_fit",
    "mass_radius_dimension",
    "neighbour_counts",
    "power_law_slope",
    "coordination_numbers",
    "coordination_distribution",
    "contact_pairs",
    "MeanRadii",
    "mean_radii",
    "lognormal_mean_radii",
    "lognormal_from_mean_sd",
    "filling_factor_of",
    "read_radii_file",
    "reduced_radii",
    "minimum_image_shifts",
    "network_images",
    "spanning_axes",
    "percolates",
    "unwrap_positions",
    "parse_length",
    "write_h5md",
    "read_h5md",
    "read_h5md_box",
    "export",
    "write_extxyz",
    "write_lammps_dump",
    "write_vtp",
]

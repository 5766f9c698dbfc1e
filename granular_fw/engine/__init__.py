"""The compiled step (builder, passes, neighbour search, kernel cache).

``KERNEL_VERSION`` names the formulation of the per-contact arithmetic. Two formulations of the same
physics differ in round-off, so each realization they produce is a different draw: every run record
carries this string, and ensembles never pool records of two versions (issue 24, item 5)."""

KERNEL_VERSION = "k1"

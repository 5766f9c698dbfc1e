"""The compiled step (builder, passes, neighbour search, kernel cache).

``KERNEL_VERSION`` names the formulation of the per-contact arithmetic. Two formulations of the same
physics differ in round-off, so each realization they produce is a different draw: every run record
carries this string, and ensembles never pool records of two versions (issue 24, item 5).

k1: Newton loop for the JKR root, pointers renormalised by sqrt and division, yields compared on |.|.
k2: one Chebyshev step for the JKR root between steps, pointers renormalised by one Newton step of
    1/sqrt, yields compared squared, one division for the contact normal (tests/test_kernel_k2.py)."""

KERNEL_VERSION = "k2"

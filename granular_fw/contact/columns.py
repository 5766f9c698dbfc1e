"""The per-contact history columns the composer itself owns (every part's own columns are declared on the part).

Below both ``compose.py`` (which lays out a law's history) and ``assemble.py`` (which writes the one pair
kernel over it), so neither imports the other at module level.
"""

#: the composer's shared body-fixed contact pointers (W07): present when a pointer part is declared
POINTER_FIELDS = ("pointer_i_x", "pointer_i_y", "pointer_i_z", "pointer_j_x", "pointer_j_y", "pointer_j_z")
#: the overlap at the end of the previous step (the trapezoid work and the making booking use it)
OVERLAP_FIELD = "previous_overlap"

"""The one place for geometric tolerances (local metres)."""

# Coordinates closer than this are the same point (and visilibity's epsilon).
EPS = 1e-7
# Lengths below this are zero (e.g. a degenerate straight between two arcs).
LENGTH_EPS = 1e-6
# Areas below this (m²) are empty (slivers left by polygon clipping).
AREA_EPS = 1e-3
# Angles below this (radians) are equal.
ANGLE_EPS = 1e-9

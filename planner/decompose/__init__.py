"""Minimum-altitude decomposition of a polygon with holes (thesis Algorithms 2 and 3).

One module per step, each importing only modules before it in this list: `rings` (ring
arithmetic and the decomposition's tolerances), `cut_space` (the best cut of a cell from a
reflex vertex, Algorithm 3), `mesh` (cells over shared point ids: the trapezoidal and
Hertel-Mehlhorn starts, and their re-optimisation by merging and re-cutting neighbours) and
`decomposition` (Algorithm 2 from both starts, the best kept: `decompose`, and the other
partitions found on the way for the layout to choose from: `decompositions`).
"""

from planner.decompose.decomposition import (
    Decomposition,
    Partitions,
    decompose,
    decompositions,
    merged,
    minimum_altitude_partitions,
    partition_along,
)

__all__ = [
    "Decomposition",
    "Partitions",
    "decompose",
    "decompositions",
    "merged",
    "minimum_altitude_partitions",
    "partition_along",
]

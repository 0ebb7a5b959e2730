"""Assignment of cells to launch points: bottleneck-optimal, then least sum of costs.

Brute force over the permutations up to _BRUTE_FORCE_MAX vehicles (ties to the
lexicographically first); beyond, the bottleneck is found by bisection over the cost values with
a perfect-matching test, and the sum minimised under it by the Hungarian method.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np
from shapely.geometry import Polygon

from planner.errors import PlanningError
from planner.team.chi import _check_spacing, _f1, _shape_terms

# Brute-force assignment up to this many vehicles (8! = 40320 permutations).
_BRUTE_FORCE_MAX = 8


def assign(
    cells: Sequence[Polygon],
    starts: Sequence[tuple[float, float]],
    spacing: float,
    c1: float = 1.0,
    c2: float = 0.0,
) -> list[int]:
    """Cell index per vehicle minimising the largest χ, then the sum of χ (optimal)."""
    if len(cells) != len(starts):
        raise PlanningError(f"{len(cells)} cells for {len(starts)} vehicles")
    r = 0.5 * spacing
    _check_spacing(spacing)
    shapes = [_shape_terms(c, r, c2 != 0.0) for c in cells]
    cost = np.array(
        [
            [c1 * (_f1(c, s) + f2) + c2 * f3 for c, (f2, f3) in zip(cells, shapes, strict=True)]
            for s in starts
        ]
    )
    return assign_matrix(cost)


def assign_matrix(cost: np.ndarray, brute_force_max: int = _BRUTE_FORCE_MAX) -> list[int]:
    """Column per row of a square cost matrix: bottleneck-optimal, then least sum."""
    cost = np.asarray(cost, dtype=float)
    n = len(cost)
    if n == 0:
        return []
    if n <= brute_force_max:
        perms = np.array(list(itertools.permutations(range(n))))
        picked = cost[np.arange(n)[None, :], perms]
        # lexsort is stable: ties go to the lexicographically first permutation.
        best = np.lexsort((picked.sum(axis=1), picked.max(axis=1)))[0]
        return perms[best].tolist()
    # The bottleneck is the smallest threshold under which a perfect matching exists.
    values = np.unique(cost)
    lo, hi = 0, len(values) - 1
    while lo < hi:
        mid = (lo + hi) // 2
        if _perfect_matching(cost <= values[mid]):
            hi = mid
        else:
            lo = mid + 1
    limit = values[lo]
    big = (np.abs(cost).sum() + 1.0) * (n + 1)
    return _hungarian(np.where(cost <= limit, cost, big))


def _perfect_matching(allowed: np.ndarray) -> bool:
    """Whether the bipartite graph `allowed` (rows x columns) has a perfect matching."""
    n = len(allowed)
    match_col = [-1] * n

    def augment(row: int, seen: list[bool]) -> bool:
        for col in np.flatnonzero(allowed[row]).tolist():
            if not seen[col]:
                seen[col] = True
                if match_col[col] < 0 or augment(match_col[col], seen):
                    match_col[col] = row
                    return True
        return False

    return all(augment(row, [False] * n) for row in range(n))


def _hungarian(cost: np.ndarray) -> list[int]:
    """Column per row minimising the sum (Kuhn-Munkres with potentials, O(n³))."""
    n = len(cost)
    u = np.zeros(n + 1)
    v = np.zeros(n + 1)
    p = np.zeros(n + 1, dtype=int)  # p[j]: row (1-based) matched to column j
    way = np.zeros(n + 1, dtype=int)
    for i in range(1, n + 1):
        p[0] = i
        j0 = 0
        minv = np.full(n + 1, np.inf)
        used = np.zeros(n + 1, dtype=bool)
        while True:
            used[j0] = True
            i0 = p[j0]
            cur = cost[i0 - 1, :] - u[i0] - v[1:]
            free = ~used[1:]
            better = free & (cur < minv[1:])
            minv[1:][better] = cur[better]
            way[1:][better] = j0
            cand = np.where(free, minv[1:], np.inf)
            j1 = int(np.argmin(cand)) + 1
            delta = cand[j1 - 1]
            u[p[used]] += delta
            v[used] -= delta
            minv[1:][free] -= delta
            j0 = j1
            if p[j0] == 0:
                break
        while j0:
            j1 = way[j0]
            p[j0] = p[j1]
            j0 = j1
    out = [0] * n
    for j in range(1, n + 1):
        out[p[j] - 1] = j - 1
    return out

"""The initial team split: an area-balanced partition into one cell per vehicle.

Bands of the field's minimum-altitude lanes, by recursive bisection: a piece for k vehicles is
cut in the share floor(k/2) : ceil(k/2) by a chord parallel to the lanes, placed by bisection on
its offset; where no such chord leaves two whole pieces at that share (a hole or a notch in the
way) the chord across the lanes is tried too and the closer one kept.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from planner.altitude import min_altitude
from planner.errors import PlanningError
from planner.team.chi import _check_spacing
from planner.team.cutter import _clean, _Cutter
from planner.tolerance import AREA_EPS

# Offsets tried per initial cut: four per lane across the piece, within these bounds.
_GRID_MIN, _GRID_MAX = 64, 400
# Bisection steps placing an initial cut at its area share.
_BISECT_STEPS = 40
# An initial cut along the lanes may miss its area share by this fraction before the cut across
# the lanes is also tried.
_SHARE_SLACK = 1e-3


def _prepare(area: Polygon) -> Polygon:
    """`area` validated and oriented (exterior CCW, holes CW)."""
    if not isinstance(area, Polygon):
        raise PlanningError(f"the team area must be one Polygon, got {area.geom_type}")
    if area.is_empty or area.area <= AREA_EPS:
        raise PlanningError("the team area is empty")
    if not area.is_valid:
        raise PlanningError(f"the team area is invalid: {shapely.is_valid_reason(area)}")
    return orient(area, 1.0)


def initial_split(
    area: Polygon, n: int, spacing: float, shares: Sequence[float] | None = None
) -> tuple[Polygon, ...]:
    """n cells of (nearly) equal area, or of areas in proportion to `shares` (n positive
    numbers, in sweep order): bands along the field's minimum-altitude lanes.

    Recursive bisection: a piece for k vehicles is cut in the share floor(k/2) : ceil(k/2) (of
    the shares, if given) by a chord parallel to the lanes (a band of lanes each side), placed by
    bisection on its offset. Where no such chord leaves two whole pieces at that share (a hole
    or a notch in the way) the chord across the lanes is tried too and the closer one kept.
    Cells come out in sweep order.
    """
    _check_spacing(spacing)
    if n < 1:
        raise PlanningError(f"the number of vehicles must be at least 1, got {n}")
    weights = [1.0] * n if shares is None else [float(x) for x in shares]
    if len(weights) != n or not all(math.isfinite(x) and x > 0 for x in weights):
        raise PlanningError(f"shares must be {n} positive numbers, got {shares!r}")
    area = _prepare(area)
    _, theta = min_altitude(area)
    cells = _bisect(area, weights, theta, spacing)
    return tuple(c2 if (c2 := _clean(c)) is not None else c for c in cells)


def _bisect(piece: Polygon, weights: list[float], theta: float, spacing: float) -> list[Polygon]:
    """`piece` in len(weights) cells of areas in proportion to them (see `initial_split`).

    The share floor(k/2) : ceil(k/2) by the better chord first; where a piece it leaves cannot
    be cut further (a notch in the way of both directions), the other direction's chord, then
    the other shares, the most even first."""
    k = len(weights)
    if k == 1:
        return [piece]
    for k1 in sorted(range(1, k), key=lambda m: (abs(2 * m - k) + (m != k // 2), m)):
        target = piece.area * sum(weights[:k1]) / sum(weights)
        found = []
        for phi in (theta, theta + 0.5 * math.pi):
            cut = _area_cut(piece, target, phi, spacing)
            if cut is not None:
                found.append(cut)
                if cut[0] <= _SHARE_SLACK * target:
                    break
        for _, below, above in sorted(found, key=lambda c: c[0]):
            try:
                return _bisect(below, weights[:k1], theta, spacing) + _bisect(
                    above, weights[k1:], theta, spacing
                )
            except PlanningError:
                continue
    raise PlanningError(
        f"cannot split a {piece.area / 1e4:.2f} ha piece of the field in two whole cells"
    )


def _area_cut(
    piece: Polygon, target: float, phi: float, spacing: float
) -> tuple[float, Polygon, Polygon] | None:
    """(|error|, below, above): the chord across direction phi leaving `target` area below it."""
    cutter = _Cutter(piece)
    normal = np.array([math.cos(phi), math.sin(phi)])
    proj = cutter.xy @ normal
    t_lo, t_hi = float(proj.min()), float(proj.max())
    grid_n = int(np.clip(round(4.0 * (t_hi - t_lo) / spacing), _GRID_MIN, _GRID_MAX))

    def below_at(t: float, ref: np.ndarray | None):
        """(below area, below, above, midpoint) for the chord at t nearest to ref, or None."""
        found = cutter.line_chords(normal, t)
        if ref is not None:
            found.sort(key=lambda c: float(np.hypot(*(c[2] - ref))))
            found = found[:1]
        out = []
        for a, b, mid in found:
            pieces = cutter.cut(a, b)
            if pieces is not None:
                out.append((pieces[0].area, pieces[0], pieces[1], mid))
        return out

    grid = t_lo + (np.arange(grid_n) + 0.5) / grid_n * (t_hi - t_lo)
    best = None  # (error, grid index, below area, below, above, midpoint)
    for g, t in enumerate(grid.tolist()):
        for s, below, above, mid in below_at(t, None):
            err = abs(s - target)
            if best is None or err < best[0]:
                best = (err, g, s, below, above, mid)
    if best is None:
        return None
    err, g, s, below, above, mid = best
    # Bisection between the neighbouring offsets, following the same chord.
    side = grid[g + 1] if s < target and g + 1 < grid_n else grid[g - 1] if g > 0 else None
    if side is not None and err > 0.0:
        other = below_at(float(side), mid)
        if other and (other[0][0] - target) * (s - target) < 0.0:
            lo, hi = sorted((float(grid[g]), float(side)))
            ref = mid
            for _ in range(_BISECT_STEPS):
                t = 0.5 * (lo + hi)
                found = below_at(t, ref)
                if not found:
                    break
                s_t, b_t, a_t, ref = found[0]
                if abs(s_t - target) < err:
                    err, below, above = abs(s_t - target), b_t, a_t
                if s_t < target:
                    lo = t
                else:
                    hi = t
    return err, below, above

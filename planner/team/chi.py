"""The thesis's cost χ of a cell for a vehicle (Definition 5.2.1, Algorithm 8).

χ(w, q0) = c1 (F1 + F2) + c2 F3 estimates the coverage cost of a cell w for a vehicle launched
at q0 without planning its route: F1 twice the distance from q0 to w, F2 = (area -
A_uncovered^max) / r with r = spacing / 2 (Appendix A, A.8), F3 2π per inward offset contour
spaced 2r (the thesis's 360°, in radians so that c2 is the planner's weight in metres per
radian). θ_max is the widest angle between two edge lines (Algorithm 8, line 4, with lines
compared mod π); F2 is clamped at 0 (it is a lower bound).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Point, Polygon

from planner.altitude import edges_min_altitude, ring_edges
from planner.errors import PlanningError
from planner.tolerance import ANGLE_EPS, AREA_EPS


@dataclass(frozen=True)
class ChiTerms:
    """The three terms of χ (Definition 5.2.1) for one cell and one launch point."""

    f1: float  # twice the distance from the launch point to the cell (m)
    f2: float  # (area - A_uncovered^max) / r: the straight-segment estimate (m)
    f3: float  # 2π per inward offset contour (rad; the thesis's 360°)

    def value(self, c1: float = 1.0, c2: float = 0.0) -> float:
        """c1 (F1 + F2) + c2 F3."""
        return c1 * (self.f1 + self.f2) + c2 * self.f3


def _theta_max(edges: np.ndarray) -> float:
    """Largest angle between two edge lines of a polygon, in (0, π/2] (Algorithm 8, line 4).

    Edge directions are lines (mod π) and the difference of two lines is folded into [0, π/2]:
    for a square θ_max is π/2, the lanes meeting its sides square on as in Appendix A.
    """
    a = np.mod(np.arctan2(edges[:, 1], edges[:, 0]), np.pi)
    if len(a) <= 64:
        d = np.abs(a[:, None] - a[None, :])
        return float(np.minimum(d, np.pi - d).max())
    a = np.sort(a)
    # The partner of each line that makes the widest angle with it lies nearest to it + π/2.
    idx = np.searchsorted(a, np.mod(a + 0.5 * np.pi, np.pi))
    m = len(a)
    d = np.abs(np.stack((a[idx % m], a[(idx - 1) % m])) - a[None, :])
    return float(np.minimum(d, np.pi - d).max())


def _shape_terms(cell: Polygon, r: float, with_f3: bool) -> tuple[float, float]:
    """(F2, F3) of a cell for footprint radius r; F3 is 0 unless `with_f3`."""
    edges = ring_edges(cell)
    alpha, _ = edges_min_altitude(edges)
    theta = _theta_max(edges)
    # ceil(alpha / r) lane ends (Appendix A, A.8); the epsilon keeps an exact multiple exact.
    ends = math.ceil(alpha / r - 1e-9)
    a_unc = ends * r * r * (4.0 / math.sin(theta) - math.pi) if theta > ANGLE_EPS else 0.0
    # F2 bounds the straight length from below; a negative bound says nothing more than 0.
    f2 = max(0.0, (cell.area - a_unc) / r)
    return f2, (_contours(cell, r, alpha) * 2.0 * math.pi if with_f3 else 0.0)


def _contours(cell: Polygon, r: float, alpha: float) -> int:
    """Closed inward offset contours of `cell`: at r, 3r, 5r ... from the boundary."""
    count = 0
    d = r
    # No contour lies deeper than half the minimum altitude.
    while d < 0.5 * alpha + r:
        inner = cell.buffer(-d, quad_segs=4)
        parts = [g for g in shapely.get_parts(inner) if g.area > AREA_EPS]
        if not parts:
            break
        count += len(parts)
        d += 2.0 * r
    return count


def _f1(cell: Polygon, start: tuple[float, float] | Point) -> float:
    """Twice the distance from the launch point to the cell (0 inside it)."""
    pt = start if isinstance(start, Point) else Point(start[0], start[1])
    return 2.0 * float(shapely.distance(pt, cell))


def chi_terms(cell: Polygon, start: tuple[float, float], spacing: float) -> ChiTerms:
    """F1, F2 and F3 of χ for a cell, a launch point and the lane spacing (Algorithm 8)."""
    _check_spacing(spacing)
    f2, f3 = _shape_terms(cell, 0.5 * spacing, True)
    return ChiTerms(_f1(cell, start), f2, f3)


def chi(
    cell: Polygon,
    start: tuple[float, float],
    spacing: float,
    *,
    c1: float = 1.0,
    c2: float = 0.0,
) -> float:
    """χ(cell, start) = c1 (F1 + F2) + c2 F3 (Definition 5.2.1) with r = spacing / 2."""
    _check_spacing(spacing)
    f2, f3 = _shape_terms(cell, 0.5 * spacing, c2 != 0.0)
    return c1 * (_f1(cell, start) + f2) + c2 * f3


def _check_spacing(spacing: float) -> None:
    if not (math.isfinite(spacing) and spacing > 0):
        raise PlanningError(f"lane spacing must be a positive number, got {spacing}")

"""Coverage checks for lanes: imaged footprint, covered fraction of a field, length over a region.

A lane images a strip of width `spacing` centred on it (half each side) with flat ends, the
footprint rule of DESIGN.md ("What done means"). Lanes are given as `Lane`-like objects (with
`.a` and `.b`), as pairs of points, or as an array of shape (K, 2, 2).
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from planner.tolerance import AREA_EPS, LENGTH_EPS

Point = tuple[float, float]
Lanes = Iterable[Any] | np.ndarray


def lane_segments(lanes: Lanes) -> np.ndarray:
    """Lanes as a float array of shape (K, 2, 2): K segments of two (x, y) points."""
    if isinstance(lanes, np.ndarray):
        arr = np.asarray(lanes, dtype=float)
    else:
        rows = [(ln.a, ln.b) if hasattr(ln, "a") else ln for ln in lanes]
        arr = np.asarray(rows, dtype=float) if rows else np.empty((0, 2, 2))
    if arr.size == 0:
        return np.empty((0, 2, 2))
    if arr.ndim != 3 or arr.shape[1:] != (2, 2):
        raise ValueError(f"lanes must have shape (K, 2, 2), got {arr.shape}")
    return arr


def _lines(lanes: Lanes) -> np.ndarray:
    """Lanes as an array of shapely LineStrings."""
    return shapely.linestrings(lane_segments(lanes))


def lane_footprint(lanes: Lanes, spacing: float) -> BaseGeometry:
    """Union of the lanes each widened by spacing/2 on both sides, flat ends."""
    return lane_footprints([lanes], spacing)[0]


def lane_footprints(lane_sets: Sequence[Lanes], spacing: float) -> np.ndarray:
    """`lane_footprint` of each set of lanes (an array of geometries), made together.

    A fixed-precision union: the floating one (GEOS 3.14) silently dropped a whole strip from
    ~100 nearly parallel, slightly overlapping ones; snapping to 1e-6 m is exact enough.
    """
    segments = [lane_segments(lanes) for lanes in lane_sets]
    width = max((len(seg) for seg in segments), default=0)
    if width == 0:
        return np.array([Polygon() for _ in segments], dtype=object)
    strips = shapely.buffer(
        shapely.linestrings(np.concatenate(segments)), spacing / 2.0, cap_style="flat"
    )
    # One row per set, padded with None (not part of a row's union).
    rows = np.full((len(segments), width), None, dtype=object)
    k = 0
    for i, seg in enumerate(segments):
        rows[i, : len(seg)] = strips[k : k + len(seg)]
        k += len(seg)
    out = shapely.union_all(rows, grid_size=LENGTH_EPS, axis=1)
    empty = np.array([len(seg) == 0 for seg in segments])
    out[empty] = Polygon()
    return out


def coverage_fraction(field: Polygon, lanes: Lanes, spacing: float) -> float:
    """Fraction of the field's area (its holes excluded) inside the lanes' footprint."""
    area = field.area
    if area <= 0.0:
        return 1.0
    covered = shapely.intersection(lane_footprint(lanes, spacing), field, grid_size=LENGTH_EPS).area
    return float(min(1.0, covered / area))


def length_over(lanes: Lanes, region: BaseGeometry) -> float:
    """Total length of the lanes inside `region` (its boundary included, as a reviewer counts)."""
    lines = _lines(lanes)
    if len(lines) == 0 or region.is_empty:
        return 0.0
    shapely.prepare(region)
    hit = shapely.intersects(lines, region)
    if not hit.any():
        return 0.0
    return float(shapely.length(shapely.intersection(lines[hit], region)).sum())


def union_cells(cells: Sequence[BaseGeometry]) -> BaseGeometry:
    """The union of cells that (nearly) partition an area, one checked pair at a time.

    GEOS 3.14.1's floating overlay can return a wrong union without an error
    (libgeos/geos#1344): on cells meeting along edges noded slightly apart (a near coverage)
    it dropped a whole cell. Found on χ splits of random star fields: three cells of 37.5, 37.2
    and 37.2 ha whose `union_all` is 74.7 ha; five cells of 140.1 ha whose pairwise union is
    111.9 ha. So each pair's union is checked (`_holds`) and, if wrong, made again with
    snap-rounding on the LENGTH_EPS grid, the overlay GEOS documents as fully robust.
    """
    return functools.reduce(_union_pair, cells, Polygon())


def _union_pair(a: BaseGeometry, b: BaseGeometry) -> BaseGeometry:
    """a ∪ b, checked; snap-rounded where the floating overlay got it wrong."""
    out = shapely.union(a, b)
    if _holds(out, a, b, 0.0):
        return out
    out = shapely.union(a, b, grid_size=LENGTH_EPS)
    if _holds(out, a, b, LENGTH_EPS):
        return out
    raise RuntimeError(f"GEOS {shapely.geos_version_string} could not unite two cells")


def _holds(union: BaseGeometry, a: BaseGeometry, b: BaseGeometry, reach: float) -> bool:
    """Whether `union` can be a ∪ b: no larger than both (to what moving their outlines by
    `reach` adds), and holding (to `reach`) a point inside every part of either that has
    area."""
    if union.area > a.area + b.area + AREA_EPS + reach * (a.length + b.length):
        return False
    parts = [g for g in (*shapely.get_parts(a), *shapely.get_parts(b)) if g.area > AREA_EPS]
    inner = shapely.point_on_surface(np.array(parts, dtype=object))
    return bool(shapely.dwithin(union, inner, reach).all())

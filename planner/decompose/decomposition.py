"""The minimum-altitude decomposition of a polygon with holes (thesis Algorithm 2).

Algorithm 2 starts from any convex decomposition. We build two and keep the better result: a
trapezoidal decomposition with its cuts along the lanes of the whole polygon's minimum-altitude
direction (the cells' widths then add up to that altitude, so the start is never worse than one
cell), and Hertel-Mehlhorn over a constrained Delaunay triangulation (the thesis's kind). A first
re-optimisation pass tries the reflex vertices at the ends of the removed cut, as in the thesis;
a second pass tries every reflex vertex of the merged cell. A change is kept only if it lowers
the sum of minimum altitudes by more than _GAIN, or if merging keeps the sum (one cell fewer,
one turn-around less; all such merges together may add at most _GAIN). The other partitions
found on the way are offered too: they cost more altitude but may fly fewer lanes.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from planner.altitude import edges_min_altitude
from planner.coverage import union_cells
from planner.decompose.mesh import _Mesh
from planner.decompose.rings import _GAIN, _PARALLEL, _edges, _polygon_edges, _rolled
from planner.errors import PlanningError
from planner.tolerance import AREA_EPS, LENGTH_EPS

# Re-optimisation steps per polygon vertex before giving up (strict improvement already
# guarantees termination; this bounds the time on pathological inputs).
_STEPS_PER_VERTEX = 50


@dataclass(frozen=True)
class Decomposition:
    """Cells partitioning a polygon, each with its minimum-altitude direction."""

    cells: tuple[Polygon, ...]
    thetas: tuple[float, ...]
    msa: float
    initial_msa: float
    initial_cells: int


def decompose(poly: Polygon, *, time_budget_s: float | None = None) -> Decomposition:
    """Minimum-altitude decomposition of `poly` (Algorithm 2); stops re-optimising at the budget."""
    return decompositions(poly, time_budget_s=time_budget_s)[0]


def decompositions(
    poly: Polygon,
    *,
    directions: Sequence[float] = (),
    time_budget_s: float | None = None,
) -> tuple[Decomposition, ...]:
    """The minimum-altitude decomposition of `poly` first, then the other partitions found.

    The others, in a fixed order and without repeats, are each start's re-optimised result
    (the best start's before phase 2 too) and the starts themselves (trapezoids and
    Hertel-Mehlhorn), then for every angle in `directions` a trapezoidal start along it,
    re-optimised from the cut ends (phase 1). They cost more altitude but may fly fewer
    lanes: the layout chooses. (`minimum_altitude_partitions`, `partition_along` and
    `merged` are the three steps, for callers that make them side by side.)
    """
    start = time.perf_counter()
    found = minimum_altitude_partitions(poly, bool(directions), time_budget_s, start)
    along = [partition_along(poly, d, _share(start, time_budget_s, 1)) for d in directions]
    return merged(poly, found, along)


@dataclass(frozen=True)
class Partitions:
    """`minimum_altitude_partitions`: the decomposition and the other partitions on the way."""

    best: Decomposition
    others: tuple[tuple[Polygon, ...], ...]


def minimum_altitude_partitions(
    poly: Polygon,
    before_phase_2: bool = False,
    time_budget_s: float | None = None,
    start: float | None = None,
) -> Partitions:
    """The minimum-altitude decomposition (Algorithm 2 from the trapezoidal and the
    Hertel-Mehlhorn starts) and, as others, each start's re-optimised result and the starts
    themselves (with `before_phase_2` or two starts, the best start's phase-1 result first).

    `time_budget_s` counts from `start` (perf_counter; default now).
    """
    start = time.perf_counter() if start is None else start
    poly = _prepare(poly)
    n_vertices = len(poly.exterior.coords) + sum(len(r.coords) for r in poly.interiors)
    max_steps = _STEPS_PER_VERTEX * n_vertices
    _, theta = edges_min_altitude(_polygon_edges(poly))
    hertel_mehlhorn = _Mesh.from_polygon(poly)
    hertel_mehlhorn.hertel_mehlhorn()
    starts = [m for m in (_Mesh.from_trapezoids(poly, theta), hertel_mehlhorn) if m is not None]
    # Phase 1 (cuts from the ends of the removed cut, as in the thesis) runs on every start;
    # phase 2 (cuts from every reflex vertex, dearer) only on the best of them.
    runs = []
    for i, mesh in enumerate(starts):
        initial = (mesh.msa(), len(mesh.rings), tuple(mesh.polygons()))
        mesh.reoptimise(
            _share(start, time_budget_s, len(starts) + 1 - i), max_steps, every_reflex=False
        )
        runs.append((mesh.msa(), len(mesh.rings), i, mesh, initial))
    runs.sort(key=lambda run: run[:3])
    others: list[tuple[Polygon, ...]] = []
    if len(runs) > 1 or before_phase_2:
        # The best start's phase-1 result, before phase 2 changes it.
        others.append(tuple(runs[0][3].polygons()))
    runs[0][3].reoptimise(_share(start, time_budget_s, 1), max_steps, every_reflex=True)
    best: tuple[float, int, tuple[Polygon, ...], list[tuple[float, float]], float, int] | None
    best = None
    for _, _, _, mesh, (initial_msa, initial_cells, initial) in runs:
        for cells in (tuple(mesh.polygons()), initial):
            if _partitions(poly, cells):
                break
        else:
            continue
        found = [edges_min_altitude(_polygon_edges(c)) for c in cells]
        msa = float(sum(alpha for alpha, _ in found))
        if (
            best is None
            or msa < best[0] - _GAIN
            or (msa <= best[0] + _GAIN and len(cells) < best[1])
        ):
            best = (msa, len(cells), cells, found, initial_msa, initial_cells)
    if best is None:
        raise PlanningError("decomposition failed: no exact partition of the polygon was found")
    msa, _, cells, found, initial_msa, initial_cells = best
    decomposition = Decomposition(
        cells=cells,
        thetas=tuple(theta for _, theta in found),
        msa=msa,
        initial_msa=initial_msa,
        initial_cells=initial_cells,
    )
    others += [tuple(run[3].polygons()) for run in runs] + [run[4][2] for run in runs]
    return Partitions(decomposition, tuple(others))


def partition_along(
    poly: Polygon, direction: float, deadline: float | None = None
) -> tuple[Polygon, ...] | None:
    """A trapezoidal start along `direction`, re-optimised from the cut ends (phase 1);
    None if it runs along the minimum-altitude direction (the decomposition's own start)."""
    poly = _prepare(poly)
    n_vertices = len(poly.exterior.coords) + sum(len(r.coords) for r in poly.interiors)
    _, theta = edges_min_altitude(_polygon_edges(poly))
    gap = (float(direction) - theta) % math.pi
    if min(gap, math.pi - gap) <= _PARALLEL:
        return None
    mesh = _Mesh.from_trapezoids(poly, float(direction))
    if mesh is None:
        return None
    mesh.reoptimise(deadline, _STEPS_PER_VERTEX * n_vertices, every_reflex=False)
    return tuple(mesh.polygons())


def merged(
    poly: Polygon, found: Partitions, along: Sequence[tuple[Polygon, ...] | None]
) -> tuple[Decomposition, ...]:
    """The decomposition, then the other partitions and those `along` directions, in order,
    each once and only if it partitions `poly`."""
    poly = _prepare(poly)
    out = [found.best]
    seen = {_partition_key(found.best.cells)}
    for cand in [*found.others, *(a for a in along if a is not None)]:
        key = _partition_key(cand)
        if key in seen or not _partitions(poly, cand):
            continue
        seen.add(key)
        cells = [edges_min_altitude(_polygon_edges(c)) for c in cand]
        out.append(
            Decomposition(
                cells=cand,
                thetas=tuple(theta for _, theta in cells),
                msa=float(sum(alpha for alpha, _ in cells)),
                initial_msa=found.best.initial_msa,
                initial_cells=found.best.initial_cells,
            )
        )
    return tuple(out)


def _partition_key(cells: tuple[Polygon, ...]) -> tuple:
    """The same partition gives the same key (cells as rounded vertex sets, in any order)."""
    return tuple(
        sorted(
            tuple(sorted(map(tuple, np.round(shapely.get_coordinates(c), 6).tolist())))
            for c in cells
        )
    )


def _share(start: float, budget: float | None, parts: int) -> float | None:
    """Deadline giving the next step an equal share of what is left of the budget."""
    if budget is None:
        return None
    now = time.perf_counter()
    return now + (start + budget - now) / parts


def _partitions(poly: Polygon, cells: tuple[Polygon, ...]) -> bool:
    """Whether `cells` are valid hole-free polygons whose union is `poly` without overlaps."""
    if not all(c.is_valid and not c.interiors and c.area > AREA_EPS for c in cells):
        return False
    tol = AREA_EPS * max(1, len(cells))
    if abs(sum(c.area for c in cells) - poly.area) > tol:
        return False
    return union_cells(cells).symmetric_difference(poly).area <= tol


def _prepare(poly: Polygon) -> Polygon:
    """`poly` validated and oriented (exterior CCW, holes CW), repeated points removed.

    A vertex of one ring that touches another ring's edge (a hole touching the boundary) is
    inserted into that edge as well, so that all rings meet at shared vertices.
    """
    if not isinstance(poly, Polygon):
        raise PlanningError(f"decompose needs a Polygon, got {poly.geom_type}")
    if poly.is_empty or poly.area <= AREA_EPS:
        raise PlanningError("cannot decompose an empty polygon")
    if not poly.is_valid:
        raise PlanningError(f"cannot decompose an invalid polygon: {shapely.is_valid_reason(poly)}")
    poly = orient(poly, 1.0)
    rings = []
    for ring in [poly.exterior, *poly.interiors]:
        xy = np.asarray(ring.coords, dtype=float)[:-1, :2]
        step = np.hypot(*(_rolled(xy, 1) - xy).T)
        rings.append(xy[step > LENGTH_EPS])
    if len(rings) > 1:
        points = np.concatenate(rings)
        rings = [_insert_touching(xy, points) for xy in rings]
    return Polygon(rings[0], rings[1:])


def _insert_touching(xy: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The ring `xy` with every point of `points` that lies inside one of its edges inserted."""
    e = _edges(xy)
    ee = np.maximum((e * e).sum(axis=1), LENGTH_EPS**2)
    rel = points[None, :, :] - xy[:, None, :]
    t = (rel * e[:, None, :]).sum(axis=2) / ee[:, None]
    gap = rel - t[..., None] * e[:, None, :]
    length = np.sqrt(ee)[:, None]
    on = (np.hypot(gap[..., 0], gap[..., 1]) <= LENGTH_EPS) & (t * length > LENGTH_EPS)
    on &= (1.0 - t) * length > LENGTH_EPS
    if not on.any():
        return xy
    out = []
    for i in range(len(xy)):
        out.append(xy[i])
        hits = np.flatnonzero(on[i])
        out.extend(points[hits[np.argsort(t[i, hits])]])
    return np.asarray(out)

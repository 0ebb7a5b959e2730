"""Minimum-altitude decomposition of a polygon with holes (thesis Algorithms 2 and 3).

Algorithm 2 starts from any convex decomposition. We build two and keep the better result: a
trapezoidal decomposition with its cuts along the lanes of the whole polygon's minimum-altitude
direction (the cells' widths then add up to that altitude, so the start is never worse than one
cell), and Hertel-Mehlhorn over a constrained Delaunay triangulation (the thesis's kind).

Re-optimisation takes each cut shared by two adjacent cells, merges the two cells and either keeps
them merged or splits them again by the best cut from a reflex vertex (Algorithm 3: the cut
space is the boundary visible from that vertex; by Lemma 4.2.2 only the endpoints of its pieces
and the transition points, where the cut runs parallel to an edge, can be optimal). A first pass
tries the reflex vertices at the ends of the removed cut, as in the thesis; a second pass tries
every reflex vertex of the merged cell. A change is kept only if it lowers the sum of minimum
altitudes by more than _GAIN, or if merging keeps the sum (one cell fewer, one turn-around less;
all such merges together may add at most _GAIN).

Cells are rings of shared point ids so that neighbours agree exactly on their common boundary: a
cut that ends inside an edge inserts its endpoint into the cell across that edge as well. Cells
never get holes: two cells are merged only when they share one connected chain and touch nowhere
else, which keeps the union simply connected.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections import deque
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import shapely
import visilibity as vis
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from planner.altitude import edges_directions, edges_min_altitude
from planner.coverage import union_cells
from planner.errors import PlanningError
from planner.tolerance import ANGLE_EPS, AREA_EPS, EPS, LENGTH_EPS

# The visibility observer sits this far inside the polygon along the angle bisector of its
# vertex: visilibity is unreliable for an observer exactly on a vertex, and the nudge must be
# well above its epsilon (EPS) to count as inside.
_NUDGE = 10.0 * EPS
# A visibility-polygon edge lies on a boundary edge when its midpoint is this close to it.
_ON_EDGE = 10.0 * LENGTH_EPS
# A change must lower the sum of altitudes by more than this (1 mm): smaller gains are rounding
# noise or slightly skewed edges of a projected field, and chasing them only costs time.
_GAIN = 1e3 * LENGTH_EPS
# Cut endpoints this close to a vertex end at the vertex; vertices this close to a cut's line
# stop it. Projected fields have "straight" corners that are off by about 1e-4 m.
_SNAP = 1e3 * LENGTH_EPS
# Cut directions within this angle (radians) of a polygon edge run along that edge.
_PARALLEL = 1e-5
# Re-optimisation steps per polygon vertex before giving up (strict improvement already
# guarantees termination; this bounds the time on pathological inputs).
_STEPS_PER_VERTEX = 50
# Candidate cuts are checked for validity in batches of this many, cheapest first.
_BATCH = 64


@dataclass(frozen=True)
class Decomposition:
    """Cells partitioning a polygon, each with its minimum-altitude direction."""

    cells: tuple[Polygon, ...]
    thetas: tuple[float, ...]
    msa: float
    initial_msa: float
    initial_cells: int


@dataclass(frozen=True)
class _Cut:
    """A cut from ring vertex 0 (the reflex vertex) to edge `k` at parameter `t` (0: vertex k)."""

    cost: float
    k: int
    t: float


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


def _polygon_edges(poly: Polygon) -> np.ndarray:
    """Edge vectors of all rings of `poly`."""
    rings = [poly.exterior, *poly.interiors]
    return np.concatenate([_edges(np.asarray(r.coords, dtype=float)[:-1, :2]) for r in rings])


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


def _rolled(xy: np.ndarray, i: int) -> np.ndarray:
    """The ring's points starting at point i (np.roll(xy, -i, axis=0), without its overhead)."""
    if len(xy) == 0:
        return xy
    i %= len(xy)
    return np.concatenate((xy[i:], xy[:i]))


def _edges(xy: np.ndarray) -> np.ndarray:
    """Edge vectors of the closed ring through the points `xy` (not repeated at the end)."""
    return _rolled(xy, 1) - xy


def _turns(xy: np.ndarray) -> np.ndarray:
    """Per vertex of a CCW ring: -1 reflex, 0 straight, +1 convex (relative angle tolerance)."""
    e_in = xy - _rolled(xy, -1)
    e_out = _rolled(xy, 1) - xy
    cross = e_in[:, 0] * e_out[:, 1] - e_in[:, 1] * e_out[:, 0]
    scale = np.hypot(*e_in.T) * np.hypot(*e_out.T) * ANGLE_EPS
    return np.where(cross > scale, 1, np.where(cross < -scale, -1, 0))


def _inward_bisector(xy: np.ndarray) -> np.ndarray:
    """Unit vector halving the interior angle at vertex 0 of the CCW ring `xy`."""
    d_next = xy[1] - xy[0]
    d_prev = xy[-1] - xy[0]
    # The interior at a vertex of a CCW ring spans from the next edge CCW to the previous one.
    phi = math.atan2(
        d_next[0] * d_prev[1] - d_next[1] * d_prev[0], d_next[0] * d_prev[0] + d_next[1] * d_prev[1]
    ) % (2.0 * math.pi)
    base = math.atan2(d_next[1], d_next[0]) + phi / 2.0
    return np.array([math.cos(base), math.sin(base)])


def _environment(xy: np.ndarray) -> vis.Environment | None:
    """The visilibity environment of the simple CCW ring `xy`, or None if it rejects it."""
    # Straight-through vertices (cut ends on a neighbour's edge) change nothing that can be
    # seen, and visilibity's simplicity test rejects them.
    xy = xy[_turns(xy) != 0]
    env = vis.Environment([vis.Polygon([vis.Point(float(x), float(y)) for x, y in xy])])
    with _stderr_silenced():  # a rejected ring is no error of the user's: ours to handle
        valid = env.is_valid(EPS)
    return env if valid else None


@contextmanager
def _stderr_silenced() -> Iterator[None]:
    """File descriptor 2 to /dev/null: visilibity's C++ prints why it rejects a ring there."""
    sys.stderr.flush()
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)


def _cut_space(
    xy: np.ndarray, shape: Polygon, env: vis.Environment | None
) -> list[tuple[int, float, float]]:
    """Boundary visible from vertex 0 of the simple CCW ring `xy`, as (edge, t0, t1) pieces.

    `shape` and `env` are the same ring as a shapely polygon and a visilibity environment (in
    any vertex order). Edges touching vertex 0 are left out (a cut along them cuts nothing).
    Falls back to every other edge in full when visilibity cannot be used; the caller checks
    each cut anyway.
    """
    n = len(xy)
    everything = [(k, 0.0, 1.0) for k in range(1, n - 1)]
    if env is None:
        return everything
    observer = xy[0] + _NUDGE * _inward_bisector(xy)
    if not shape.contains(shapely.points(observer)):
        return everything
    vp = vis.Visibility_Polygon(vis.Point(*map(float, observer)), env, EPS)
    m = vp.n()
    if m < 3:
        return everything
    p = np.array([(vp[i].x(), vp[i].y()) for i in range(m)])
    q = _rolled(p, 1)
    mid = 0.5 * (p + q)
    a, e = xy[1 : n - 1], _edges(xy)[1 : n - 1]
    ee = np.maximum((e * e).sum(axis=1), LENGTH_EPS**2)
    # Distance of every vis-polygon edge midpoint to every candidate boundary edge.
    rel = mid[:, None, :] - a[None, :, :]
    s = np.clip((rel * e[None]).sum(axis=2) / ee, 0.0, 1.0)
    gap = rel - s[..., None] * e[None]
    dist2 = (gap * gap).sum(axis=2)
    best = dist2.argmin(axis=1)
    on = np.flatnonzero(dist2[np.arange(m), best] < _ON_EDGE**2)
    j = best[on]
    t0 = np.clip(((p[on] - a[j]) * e[j]).sum(axis=1) / ee[j], 0.0, 1.0)
    t1 = np.clip(((q[on] - a[j]) * e[j]).sum(axis=1) / ee[j], 0.0, 1.0)
    return list(
        zip((j + 1).tolist(), np.minimum(t0, t1).tolist(), np.maximum(t0, t1).tolist(), strict=True)
    )


def _best_cut(xy: np.ndarray, shape: Polygon, env: vis.Environment | None) -> _Cut | None:
    """The cheapest valid cut from vertex 0 of the simple CCW ring `xy` (Algorithm 3).

    `shape` (prepared) and `env` are the same ring as shapely and visilibity see it.
    """
    n = len(xy)
    if n < 4:
        return None
    e = _edges(xy)
    v = xy[0]
    pieces = _cut_space(xy, shape, env)
    if not pieces:
        return None
    # Lines through v parallel to each edge: where they meet the cut space, the altitude in
    # that edge's normal direction changes slope (transition points, Lemma 4.2.2).
    normals = edges_directions(e)
    dirs = np.stack((-np.sin(normals), np.cos(normals)), axis=1)
    pk = np.array([k for k, _, _ in pieces])
    lo = np.array([lo for _, lo, _ in pieces])
    hi = np.array([hi for _, _, hi in pieces])
    ek, w = e[pk], v - xy[pk]
    denom = np.outer(ek[:, 0], dirs[:, 1]) - np.outer(ek[:, 1], dirs[:, 0])
    num = np.outer(w[:, 0], dirs[:, 1]) - np.outer(w[:, 1], dirs[:, 0])
    ok = np.abs(denom) > ANGLE_EPS * np.hypot(*ek.T)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        tt = np.where(ok, num / np.where(ok, denom, 1.0), -1.0)
    inside = (tt > lo[:, None]) & (tt < hi[:, None])
    rows = np.nonzero(inside)[0]
    ks = np.concatenate((pk, pk, pk[rows]))
    ts = np.concatenate((lo, hi, tt[inside]))
    k, t = ks, ts
    # Cuts that end within _SNAP of a vertex end at the vertex: no sliver edges.
    length = np.hypot(*e[k].T)
    t = np.where(t * length < _SNAP, 0.0, t)
    at_next = (1.0 - t) * length < _SNAP
    k = np.where(at_next, k + 1, k)
    t = np.where(at_next, 0.0, t)
    # A cut to vertex 1 or n-1 runs along an edge at v; one to an edge at v is not a cut.
    keep = np.where(t == 0.0, (k >= 2) & (k <= n - 2), (k >= 1) & (k <= n - 2))
    kt = np.unique(np.stack((k[keep], t[keep]), axis=1), axis=0)
    if len(kt) == 0:
        return None
    k = kt[:, 0].astype(int)
    t = kt[:, 1]
    cost = _split_costs(xy, e, normals, k, t)
    order = np.lexsort((t, k, cost))
    order = order[np.isfinite(cost[order])]
    for start in range(0, len(order), _BATCH):
        batch = order[start : start + _BATCH]
        q = xy[k[batch]] + t[batch, None] * e[k[batch]]
        valid = _clear_cuts(shape, xy, k[batch], q)
        if valid.any():
            i = batch[np.flatnonzero(valid)[0]]
            return _Cut(float(cost[i]), int(k[i]), float(t[i]))
    return None


def _split_costs(
    xy: np.ndarray, e: np.ndarray, normals: np.ndarray, k: np.ndarray, t: np.ndarray
) -> np.ndarray:
    """alpha*(left) + alpha*(right) for cuts from vertex 0 to xy[k] + t e[k] (inf if degenerate).

    The left piece is ring vertices 0..k then the cut point, the right one the rest. Each
    piece's altitude is half its summed edge projections, taken from prefix sums over the ring;
    its candidate directions are among the ring's edge normals plus the cut's own normal.
    """
    n = len(xy)
    v = xy[0]
    q = xy[k] + t[:, None] * e[k]
    cut = q - v
    # Fixed directions: normals of the ring's edges.
    u = np.stack((np.cos(normals), np.sin(normals)))
    proj = np.abs(e @ u)
    pre = np.vstack((np.zeros(len(normals)), np.cumsum(proj, axis=0)))
    c = np.abs(cut @ u)
    part = t[:, None] * proj[k]
    left = 0.5 * (pre[k] + part + c)
    right = 0.5 * (pre[n] - pre[k + 1] + proj[k] - part + c)
    # The cut's own normal, one direction per candidate.
    uc = np.stack((-cut[:, 1], cut[:, 0])) / np.maximum(np.hypot(*cut.T), LENGTH_EPS)
    proj_c = np.abs(e @ uc)
    pre_c = np.vstack((np.zeros(len(k)), np.cumsum(proj_c, axis=0)))
    cols = np.arange(len(k))
    part_c = t * proj_c[k, cols]
    left_c = 0.5 * (pre_c[k, cols] + part_c)
    right_c = 0.5 * (pre_c[n, cols] - pre_c[k + 1, cols] + proj_c[k, cols] - part_c)
    cost = np.minimum(left.min(axis=1), left_c) + np.minimum(right.min(axis=1), right_c)
    # Signed areas of the left piece from prefix sums of the shoelace terms.
    nxt = _rolled(xy, 1)
    cross = xy[:, 0] * nxt[:, 1] - xy[:, 1] * nxt[:, 0]
    pre_a = np.concatenate(([0.0], np.cumsum(cross)))
    p_k = xy[k]
    area_left = 0.5 * (
        pre_a[k] + p_k[:, 0] * q[:, 1] - p_k[:, 1] * q[:, 0] + q[:, 0] * v[1] - q[:, 1] * v[0]
    )
    area_right = 0.5 * pre_a[n] - area_left
    return np.where((area_left > AREA_EPS) & (area_right > AREA_EPS), cost, np.inf)


def _clear_cuts(shape: Polygon, xy: np.ndarray, k: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Whether each cut xy[0] -> q[i] (ending on edge k[i]) runs inside `shape` with clearance.

    It must touch the boundary only at its ends, and pass every other vertex at more than
    _SNAP: a cut that grazes a vertex or runs along an edge would leave a sliver or a spike.
    """
    v = xy[0]
    d = q - v
    length = np.hypot(*d.T)
    unit = d / np.maximum(length, LENGTH_EPS)[:, None]
    # Shorten both ends a little: the endpoints themselves are on the boundary by design.
    trim = np.minimum(LENGTH_EPS, 0.25 * length)[:, None] * unit
    lines = shapely.linestrings(np.stack((v + trim, q - trim), axis=1))
    ok = shapely.contains_properly(shape, lines) & (length > _SNAP)
    # Distance of every vertex to every cut segment.
    rel = xy[None, :, :] - v
    s = np.clip((rel * unit[:, None, :]).sum(axis=2), 0.0, length[:, None])
    gap = rel - s[..., None] * unit[:, None, :]
    dist = np.hypot(gap[..., 0], gap[..., 1])
    dist[:, 0] = np.inf
    ends_at_vertex = np.all(q == xy[k], axis=1)
    dist[np.flatnonzero(ends_at_vertex), k[ends_at_vertex]] = np.inf
    return ok & (dist.min(axis=1) > _SNAP)


def _points_into(d_next: np.ndarray, d_prev: np.ndarray, d: np.ndarray) -> bool:
    """Whether direction d at a vertex points into the interior, clear of both edges there.

    The interior at a vertex of a ring with the domain on its left spans from the next edge
    counter-clockwise to the previous one. Directions within _PARALLEL of an edge do not count:
    that edge already bounds the cell.
    """

    def angle(w: np.ndarray) -> float:
        return math.atan2(w[1], w[0])

    span = (angle(d_prev) - angle(d_next)) % (2.0 * math.pi)
    at = (angle(d) - angle(d_next)) % (2.0 * math.pi)
    return _PARALLEL < at < span - _PARALLEL


def _ray_target(
    xy: np.ndarray,
    a: np.ndarray,
    e: np.ndarray,
    length: np.ndarray,
    heads: np.ndarray,
    tails: np.ndarray,
    v: int,
    d: np.ndarray,
) -> tuple[str, int, float] | None:
    """First boundary point on the ray from point v along unit d, or None if there is none.

    Returns ("vertex", point id, 0.0) or ("edge", edge index, t). A vertex within _SNAP of the
    ray stops it there (so cuts never graze vertices), and a hit within _SNAP of an edge's end
    is that end.
    """
    p = xy[v]
    denom = e[:, 0] * d[1] - e[:, 1] * d[0]
    w = p - a
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[:, 0] * d[1] - w[:, 1] * d[0]) / denom
        s = (w[:, 0] * e[:, 1] - w[:, 1] * e[:, 0]) / denom
    ok = (heads != v) & (tails != v) & (np.abs(denom) > 0) & (s > _SNAP)
    ok &= (t >= 0.0) & (t <= 1.0)
    s_edge = np.where(ok, s, np.inf)
    j = int(s_edge.argmin())
    # Vertices (nearly) on the ray.
    rel = xy - p
    along = rel @ d
    side = np.abs(rel[:, 0] * d[1] - rel[:, 1] * d[0])
    on_ray = (side < _SNAP) & (along > _SNAP)
    on_ray[v] = False
    s_vert = np.where(on_ray, along, np.inf)
    k = int(s_vert.argmin())
    if not np.isfinite(s_edge[j]) and not np.isfinite(s_vert[k]):
        return None
    if s_vert[k] <= s_edge[j] + _SNAP:
        return ("vertex", k, 0.0)
    tj = float(t[j])
    if tj * length[j] < _SNAP:
        return ("vertex", int(heads[j]), 0.0)
    if (1.0 - tj) * length[j] < _SNAP:
        return ("vertex", int(tails[j]), 0.0)
    return ("edge", j, tj)


def _faces(xy: np.ndarray, half: set[tuple[int, int]]) -> list[list[int]] | None:
    """Faces to the left of the half-edges of a planar graph, or None if one is degenerate."""
    around: dict[int, list[int]] = {}
    for u, w in sorted(half | {(w, u) for u, w in half}):
        around.setdefault(u, []).append(w)
    for u, nbrs in around.items():
        nbrs.sort(key=lambda w: math.atan2(xy[w, 1] - xy[u, 1], xy[w, 0] - xy[u, 0]))
    # The next half-edge after u -> w leaves w just clockwise of w -> u.
    position = {(u, w): i for u, nbrs in around.items() for i, w in enumerate(nbrs)}
    faces = []
    seen: set[tuple[int, int]] = set()
    for start in sorted(half):
        if start in seen:
            continue
        face = []
        u, w = start
        while (u, w) not in seen:
            seen.add((u, w))
            face.append(u)
            nbrs = around[w]
            x = nbrs[(position[(w, u)] - 1) % len(nbrs)]
            u, w = w, x
            if (u, w) not in half:
                return None
        if (u, w) != start or len(set(face)) != len(face) or len(face) < 3:
            return None
        if Polygon(xy[face]).area <= AREA_EPS or not _ccw(xy[face]):
            return None
        faces.append(face)
    return faces


def _ccw(xy: np.ndarray) -> bool:
    """Whether the ring through `xy` runs counter-clockwise."""
    nxt = _rolled(xy, 1)
    return float((xy[:, 0] * nxt[:, 1] - xy[:, 1] * nxt[:, 0]).sum()) > 0.0


class _Mesh:
    """A conforming partition of a polygon into simple cells over shared point ids."""

    def __init__(self) -> None:
        self.xy: list[tuple[float, float]] = []
        self.rings: dict[int, list[int]] = {}
        self.alpha: dict[int, tuple[float, float]] = {}
        # Directed edge (a, b) -> the cell whose CCW ring runs a -> b.
        self.owner: dict[tuple[int, int], int] = {}
        self._next_cell = 0
        # Total cost added by merging cells of (nearly) equal cost, at most _GAIN.
        self.tie_slack = 0.0

    @classmethod
    def _with_points(cls, poly: Polygon) -> tuple[_Mesh, list[list[int]]]:
        """An empty mesh holding the vertices of `poly`, and its rings as point ids."""
        mesh = cls()
        index: dict[tuple[float, float], int] = {}
        rings = []
        for ring in [poly.exterior, *poly.interiors]:
            ids = []
            for x, y in np.asarray(ring.coords, dtype=float)[:-1, :2]:
                key = (float(x), float(y))
                if key not in index:
                    index[key] = len(mesh.xy)
                    mesh.xy.append(key)
                ids.append(index[key])
            rings.append(ids)
        return mesh, rings

    @classmethod
    def from_polygon(cls, poly: Polygon) -> _Mesh:
        """The constrained Delaunay triangulation of `poly`, one cell per triangle."""
        mesh, _ = cls._with_points(poly)
        index = {xy: i for i, xy in enumerate(mesh.xy)}
        pts = np.asarray(mesh.xy)
        tris = shapely.constrained_delaunay_triangles(poly)
        for tri in shapely.get_parts(tris):
            ids = []
            for x, y in np.asarray(orient(tri, 1.0).exterior.coords, dtype=float)[:-1, :2]:
                i = index.get((float(x), float(y)))
                if i is None:
                    # The triangulation adds no points; snap any rounding to the nearest vertex.
                    i = int(np.hypot(pts[:, 0] - x, pts[:, 1] - y).argmin())
                ids.append(i)
            if len(set(ids)) == 3 and tri.area > 0.0:
                mesh.add(ids)
        return mesh

    @classmethod
    def from_trapezoids(cls, poly: Polygon, theta: float) -> _Mesh | None:
        """Trapezoidal decomposition of `poly` with cuts along the lanes of direction `theta`.

        From every vertex a cut runs along +-(lane direction) to the first boundary point,
        wherever that direction points into the polygon. All cells are convex and their widths
        across `theta` sum to alpha(poly, theta). None if the cut graph comes out degenerate.
        """
        mesh, rings = cls._with_points(poly)
        xy = np.asarray(mesh.xy)
        heads = np.concatenate([r for r in rings])
        tails = np.concatenate([r[1:] + r[:1] for r in rings])
        a, e = xy[heads], xy[tails] - xy[heads]
        length = np.hypot(*e.T)
        lane = np.array([-math.sin(theta), math.cos(theta)])
        # Steiner points per boundary edge: edge index -> {t: point id}.
        steiner: dict[int, dict[float, int]] = {}
        cuts: set[tuple[int, int]] = set()
        edge_of = {(int(h), int(t)): i for i, (h, t) in enumerate(zip(heads, tails, strict=True))}
        # A vertex shared by two rings (a hole touching the boundary) sees the domain only
        # where both rings agree.
        corners: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
        for ring in rings:
            n = len(ring)
            for i, v in enumerate(ring):
                d_prev, d_next = xy[ring[i - 1]] - xy[v], xy[ring[(i + 1) % n]] - xy[v]
                corners.setdefault(v, []).append((d_next, d_prev))
        for v, spans in corners.items():
            for d in (lane, -lane):
                if not all(_points_into(d_next, d_prev, d) for d_next, d_prev in spans):
                    continue
                target = _ray_target(xy, a, e, length, heads, tails, v, d)
                if target is None:
                    return None
                kind, j, t = target
                if kind == "vertex":
                    if j != v:
                        cuts.add((min(v, j), max(v, j)))
                    continue
                slot = steiner.setdefault(j, {})
                near = [q for tq, q in slot.items() if abs(tq - t) * length[j] < _SNAP]
                if near:
                    q = near[0]
                else:
                    q = len(mesh.xy)
                    mesh.xy.append((float(a[j, 0] + t * e[j, 0]), float(a[j, 1] + t * e[j, 1])))
                    slot[t] = q
                cuts.add((min(v, q), max(v, q)))
        # Half-edges with the domain on their left: split boundary edges, both ways along cuts.
        half: set[tuple[int, int]] = set()
        for (h, t), j in edge_of.items():
            chain = [h] + [q for _, q in sorted(steiner.get(j, {}).items())] + [t]
            half.update(zip(chain[:-1], chain[1:], strict=True))
        for u, w in cuts:
            if (u, w) in half or (w, u) in half:
                continue  # a cut along the boundary is no cut
            half.add((u, w))
            half.add((w, u))
        faces = _faces(np.asarray(mesh.xy), half)
        if faces is None:
            return None
        area = 0.0
        for face in faces:
            mesh.add(face)
            area += Polygon(mesh.coords(face)).area
        if abs(area - poly.area) > AREA_EPS * len(faces):
            return None
        return mesh

    def coords(self, ring: list[int]) -> np.ndarray:
        """Coordinates of a ring of point ids, shape (n, 2)."""
        return np.array([self.xy[i] for i in ring], dtype=float)

    def add(self, ring: list[int]) -> int:
        """Add a cell with this CCW ring; returns its id."""
        cid = self._next_cell
        self._next_cell += 1
        self.rings[cid] = ring
        self.alpha[cid] = edges_min_altitude(_edges(self.coords(ring)))
        n = len(ring)
        for i in range(n):
            self.owner[(ring[i], ring[(i + 1) % n])] = cid
        return cid

    def remove(self, cid: int) -> None:
        """Remove a cell."""
        ring = self.rings.pop(cid)
        del self.alpha[cid]
        n = len(ring)
        for i in range(n):
            del self.owner[(ring[i], ring[(i + 1) % n])]

    def msa(self) -> float:
        """Sum of the cells' minimum altitudes."""
        return float(sum(a for a, _ in self.alpha.values()))

    def neighbours(self, cid: int) -> list[int]:
        """Cells sharing at least one edge with cell `cid`, sorted."""
        ring = self.rings[cid]
        n = len(ring)
        found = {self.owner.get((ring[(i + 1) % n], ring[i])) for i in range(n)}
        found.discard(None)
        return sorted(found)  # type: ignore[arg-type]

    def merged(self, a: int, b: int) -> tuple[list[int], int, int] | None:
        """Ring of cell a + cell b and the two ends of their shared chain, if simply connected."""
        ra, rb = self.rings[a], self.rings[b]
        na, nb = len(ra), len(rb)
        shared = [i for i in range(na) if self.owner.get((ra[(i + 1) % na], ra[i])) == b]
        if not shared or len(shared) >= min(na, nb):
            return None
        in_chain = set(shared)
        starts = [i for i in shared if (i - 1) % na not in in_chain]
        if len(starts) != 1:
            return None  # two separate chains: the union would enclose a hole
        s, run = starts[0], len(shared)
        p, r = ra[s], ra[(s + run) % na]
        part_a = [ra[(s + run + j) % na] for j in range(na - run + 1)]  # r ... p
        jb = rb.index(p)
        part_b = [rb[(jb + j) % nb] for j in range(nb - run + 1)]  # p ... r
        ring = part_a + part_b[1:-1]
        if len(set(ring)) != len(ring) or len(ring) < 3:
            return None  # the cells also touch at a point: the union would pinch
        return ring, p, r

    def hertel_mehlhorn(self) -> None:
        """Remove triangulation diagonals whose removal leaves a convex cell, longest first."""
        diagonals = sorted(
            {(min(a, b), max(a, b)) for a, b in self.owner if (b, a) in self.owner},
            key=lambda ab: (-math.dist(self.xy[ab[0]], self.xy[ab[1]]), ab),
        )
        for a_pt, b_pt in diagonals:
            a = self.owner.get((a_pt, b_pt))
            b = self.owner.get((b_pt, a_pt))
            if a is None or b is None:
                continue
            found = self.merged(a, b)
            if found is None:
                continue
            ring, p, r = found
            xy = self.coords(ring)
            turns = _turns(xy)
            if turns[ring.index(p)] >= 0 and turns[ring.index(r)] >= 0:
                self.remove(a)
                self.remove(b)
                self.add(ring)

    def reoptimise(self, deadline: float | None, max_steps: int, every_reflex: bool) -> None:
        """Re-optimise shared cuts until none improves, the deadline passes or steps run out.

        Pairs of cells are examined in a queue; every new cell queues its pairs again.
        """
        queue: deque[tuple[int, int]] = deque()
        queued: set[tuple[int, int]] = set()

        def push(cid: int) -> None:
            for other in self.neighbours(cid):
                pair = (min(cid, other), max(cid, other))
                if pair not in queued:
                    queued.add(pair)
                    queue.append(pair)

        for cid in sorted(self.rings):
            push(cid)
        steps = 0
        while queue and steps < max_steps:
            if deadline is not None and time.perf_counter() > deadline:
                break
            pair = queue.popleft()
            queued.discard(pair)
            if pair[0] not in self.rings or pair[1] not in self.rings:
                continue
            steps += 1
            for cid in self.improve(*pair, every_reflex):
                if cid in self.rings:
                    push(cid)

    def improve(self, a: int, b: int, every_reflex: bool) -> list[int]:
        """Merge cells a and b, then keep them merged or re-split them, if that is better.

        The new cut starts at a reflex vertex of the merged cell: one at an end of the removed
        chain, or any one with `every_reflex`. Returns the new cells (none if nothing changed).
        """
        found = self.merged(a, b)
        if found is None:
            return []
        ring, p, r = found
        xy = self.coords(ring)
        current = self.alpha[a][0] + self.alpha[b][0]
        best_cost, _ = edges_min_altitude(_edges(xy))
        merged_cost = best_cost
        best: tuple[int, _Cut] | None = None
        reflex = _turns(xy) < 0
        if every_reflex:
            ends = np.flatnonzero(reflex).tolist()
        else:
            ends = [i for i in (ring.index(p), ring.index(r)) if reflex[i]]
        if ends:
            shape = Polygon(xy)
            shapely.prepare(shape)
            env = _environment(xy)
            for i in ends:
                cut = _best_cut(_rolled(xy, i), shape, env)
                # Ties go to keeping the cells merged: fewer cells, fewer turns between them.
                if cut is not None and cut.cost < best_cost - _GAIN:
                    best_cost, best = cut.cost, (i, cut)
        # Keeping the merged cell at the same cost is also a gain: one cell (and turn-around)
        # fewer. "Same" has to allow a little: the nearly parallel edges of a projected field
        # make equal costs differ by about 1e-5 m. All such increases together stay within
        # _GAIN, so the result never costs more than the start by more than that.
        rise = max(0.0, merged_cost - current)
        merge_ties = best is None and self.tie_slack + rise <= _GAIN
        if best_cost >= current - _GAIN and not merge_ties:
            return []
        if best is None:
            self.tie_slack += rise
        self.remove(a)
        self.remove(b)
        if best is None:
            return [self.add(ring)]
        i, cut = best
        ids = ring[i:] + ring[:i]
        k = cut.k
        if cut.t == 0.0:
            left = ids[: k + 1]
            right = ids[k:] + [ids[0]]
        else:
            a_pt, b_pt = ids[k], ids[(k + 1) % len(ids)]
            x0, y0 = self.xy[a_pt]
            x1, y1 = self.xy[b_pt]
            q = len(self.xy)
            self.xy.append((x0 + cut.t * (x1 - x0), y0 + cut.t * (y1 - y0)))
            self._split_edge(b_pt, a_pt, q)
            left = ids[: k + 1] + [q]
            right = [q] + ids[k + 1 :] + [ids[0]]
        return [self.add(left), self.add(right)]

    def _split_edge(self, a_pt: int, b_pt: int, q: int) -> None:
        """Insert point q into the cell (if any) whose ring runs a_pt -> b_pt."""
        cid = self.owner.pop((a_pt, b_pt), None)
        if cid is None:
            return
        ring = self.rings[cid]
        i = next(
            j for j in range(len(ring)) if ring[j] == a_pt and ring[(j + 1) % len(ring)] == b_pt
        )
        ring.insert(i + 1, q)
        self.owner[(a_pt, q)] = cid
        self.owner[(q, b_pt)] = cid

    def polygons(self) -> list[Polygon]:
        """The cells as shapely polygons (CCW), straight-through vertices dropped."""
        out = []
        for cid in sorted(self.rings):
            xy = self.coords(self.rings[cid])
            xy = xy[_turns(xy) != 0]
            out.append(orient(Polygon(xy), 1.0))
        return out

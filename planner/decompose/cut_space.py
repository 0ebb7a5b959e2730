"""The best cut of a cell from a reflex vertex (thesis Algorithm 3).

The cut space is the boundary visible from the vertex (visilibity); by Lemma 4.2.2 only the
endpoints of its pieces and the transition points, where the cut runs parallel to an edge, can
be optimal. Candidates are costed all at once (the sum of the two pieces' minimum altitudes,
from prefix sums over the ring) and checked for clearance cheapest first.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import shapely
import visilibity as vis
from shapely.geometry import Polygon

from planner.altitude import edges_directions
from planner.decompose.rings import _SNAP, _edges, _inward_bisector, _rolled, _turns
from planner.tolerance import ANGLE_EPS, AREA_EPS, EPS, LENGTH_EPS

# The visibility observer sits this far inside the polygon along the angle bisector of its
# vertex: visilibity is unreliable for an observer exactly on a vertex, and the nudge must be
# well above its epsilon (EPS) to count as inside.
_NUDGE = 10.0 * EPS
# A visibility-polygon edge lies on a boundary edge when its midpoint is this close to it.
_ON_EDGE = 10.0 * LENGTH_EPS
# Candidate cuts are checked for validity in batches of this many, cheapest first.
_BATCH = 64


@dataclass(frozen=True)
class _Cut:
    """A cut from ring vertex 0 (the reflex vertex) to edge `k` at parameter `t` (0: vertex k)."""

    cost: float
    k: int
    t: float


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

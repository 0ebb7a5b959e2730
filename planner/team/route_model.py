"""The route model: a cell's route length estimated from its lanes, fitted to planned routes.

χ is an estimate (real routes differ by some 10 %, mostly by their turns). `_RouteModel` costs a
cell for vehicle i as λ_i (lane length + lanes · h_i) + d_i + δ_i, the lanes as `_lane_pieces`
estimates them (a vectorised scanline over the cell's rings, strips flush with its extremes as
the sweep places them), and fits h_i, λ_i and δ_i to vehicle i's last planned route; it also
offers the chords of the lane grid as cuts. The real-route refinement re-optimises on it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import shapely
from shapely.geometry import Point, Polygon
from shapely.geometry.polygon import orient

from planner.altitude import edges_min_altitude, min_altitude
from planner.coverage import union_cells
from planner.path import Pose, path_length
from planner.route import Route
from planner.team.chi import _f1
from planner.team.cutter import _SNAP, _Cutter
from planner.team.pairwise import _Objective
from planner.tolerance import AREA_EPS, LENGTH_EPS


def _lane_pieces(cell: Polygon, spacing: float, extra: Sequence[float] = ()) -> tuple[float, int]:
    """(length, count) of a cell's lanes, estimated, in the best of a few directions.

    The directions are the cell's minimum-altitude direction, the normals of its two longest
    edges and `extra`; like the planner, the fewest lanes win, then the least length.
    """
    rings = [np.asarray(r.coords, dtype=float)[:, :2] for r in (cell.exterior, *cell.interiors)]
    heads = np.concatenate([r[:-1] for r in rings])
    tails = np.concatenate([r[1:] for r in rings])
    e = tails - heads
    _, theta = edges_min_altitude(e)
    ext = np.diff(rings[0], axis=0)
    longest = np.argsort(-np.hypot(*ext.T))[:2]
    normals = np.mod(np.arctan2(ext[longest, 1], ext[longest, 0]) + 0.5 * np.pi, np.pi)
    seen: list[float] = []
    for th in [theta, *normals.tolist(), *extra]:
        th = float(np.mod(th, np.pi))
        if not any(abs(th - o) < 1e-6 or abs(abs(th - o) - np.pi) < 1e-6 for o in seen):
            seen.append(th)
    got = _lanes_at(heads, tails, seen, spacing)
    return min(got, key=lambda lc: (lc[1], lc[0]))


def _lanes_at(
    heads: np.ndarray, tails: np.ndarray, thetas: Sequence[float], spacing: float
) -> list[tuple[float, int]]:
    """(length, count) of the lanes across each direction of the rings with these edges.

    ceil(w / d) strips flush with both extremes of the cell (as the sweep places them); each
    strip's lane pieces span what the cell holds of the strip's two edges and centre line (the
    sweep flies a strip's whole projection), so a hole or a notch in the way costs a lane more
    and a slanted cut makes lanes longer. A scanline over all ring edges (even-odd rule),
    vectorised over the lines of all directions.
    """
    th = np.asarray(thetas, dtype=float)
    normals = [np.array([math.cos(x), math.sin(x)]) for x in th.tolist()]
    alongs = [np.array([-n[1], n[0]]) for n in normals]
    # (direction, edge): each edge's ends across and along each direction
    sa, sb = np.array([heads @ n for n in normals]), np.array([tails @ n for n in normals])
    ta, tb = np.array([heads @ u for u in alongs]), np.array([tails @ u for u in alongs])
    lo = np.minimum(sa.min(axis=1), sb.min(axis=1))
    width = np.maximum(sa.max(axis=1), sb.max(axis=1)) - lo
    ks = np.array([max(1, math.ceil((w - 0.01) / spacing)) for w in width.tolist()])
    # three lines per strip, the outer two just inside the strip's edges; strip j of all
    # directions' strips lies across direction `dir_of[j]`
    dir_of = np.repeat(np.arange(len(th)), ks)
    strip = np.concatenate([np.arange(k) for k in ks.tolist()])
    w_of, k_of = width[dir_of], ks[dir_of]
    centre = lo[dir_of] + (strip + 0.5) * w_of / k_of
    half = 0.5 * w_of / k_of * (1.0 - 1e-3)
    c = (centre[:, None] + half[:, None] * np.array([-1.0, 0.0, 1.0])[None, :]).ravel()
    t, m = _crossings(c, np.repeat(dir_of, 3), sa, sb, ta, tb)
    out = [(0.0, 1)] * len(th)
    if m == 0:
        return out
    k = len(strip)
    # the intervals of a strip's three lines, sorted by start (missing ones at the end)
    a = t[:, 0:m:2].reshape(k, -1)
    b = t[:, 1:m:2].reshape(k, -1)
    valid = np.isfinite(a) & np.isfinite(b)
    a = np.where(valid, a, np.inf)
    b = np.where(valid, b, -np.inf)
    order = np.argsort(a, axis=1, kind="stable")
    a = np.take_along_axis(a, order, axis=1)
    b = np.take_along_axis(b, order, axis=1)
    valid = np.take_along_axis(valid, order, axis=1)
    # their union: a piece starts where no earlier interval of the strip reaches
    reach = np.maximum.accumulate(b, axis=1)
    new = valid.copy()
    new[:, 1:] &= a[:, 1:] > reach[:, :-1]
    width_p = a.shape[1]
    first = np.flatnonzero(new.ravel())
    if len(first) == 0:
        return out
    rows = first // width_p
    row_last = np.arange(k) * width_p + valid.sum(axis=1) - 1
    nxt = np.append(first[1:], k * width_p)
    last = np.where(nxt // width_p == rows, nxt - 1, row_last[rows])
    pieces = reach.ravel()[last] - a.ravel()[first]
    # pieces much shorter than a strip is wide are left to the sweep's patches or dropped
    keep = pieces >= 0.5 * spacing
    piece_dir = dir_of[rows]
    for i in range(len(th)):
        mine = keep & (piece_dir == i)
        out[i] = (float(pieces[mine].sum()), max(1, int(mine.sum())))
    return out


def _crossings(
    c: np.ndarray,
    row_dir: np.ndarray,
    sa: np.ndarray,
    sb: np.ndarray,
    ta: np.ndarray,
    tb: np.ndarray,
) -> tuple[np.ndarray, int]:
    """Where the ring edges cross each line: (rows, m) of positions along the line, sorted,
    padded with inf, and m, the most crossings of a line rounded down to even.

    Line r lies at c[r] across direction row_dir[r] (a direction's lines in increasing c);
    edge e spans [sa, sb] across direction i and [ta, tb] along it (rows sa[i], ...). An edge
    crosses line c when c lies in [s_a, s_b) either way round (each crossing once). Only the
    crossings are computed (a direction's lines by bisection on each edge's span), not every
    line against every edge: the same positions, in a fraction of the time on cells with
    holes.
    """
    rows_of, line_of, edge_of = [], [], []
    for i in range(sa.shape[0]):
        mine = np.flatnonzero(row_dir == i)
        lo, hi = np.minimum(sa[i], sb[i]), np.maximum(sa[i], sb[i])
        first = np.searchsorted(c[mine], lo, side="left")
        count = np.searchsorted(c[mine], hi, side="left") - first
        count[sa[i] == sb[i]] = 0
        edges = np.repeat(np.arange(len(lo)), count)
        offset = np.arange(len(edges)) - np.repeat(np.cumsum(count) - count, count)
        lines = mine[np.repeat(first, count) + offset]
        rows_of.append(np.full(len(edges), i))
        line_of.append(lines)
        edge_of.append(edges)
    d, line, e = np.concatenate(rows_of), np.concatenate(line_of), np.concatenate(edge_of)
    a0, b0 = sa[d, e], sb[d, e]
    ds = np.where(b0 != a0, b0 - a0, 1.0)
    t = ta[d, e] + (c[line] - a0) / ds * (tb[d, e] - ta[d, e])
    per_line = np.bincount(line, minlength=len(c))
    width = int(per_line.max()) if len(c) else 0
    out = np.full((len(c), max(width, 1)), np.inf)
    order = np.lexsort((t, line))
    line, t = line[order], t[order]
    starts = np.cumsum(per_line) - per_line
    out[line, np.arange(len(line)) - starts[line]] = t
    return out, width // 2 * 2


class _RouteModel(_Objective):
    """Estimated route length of a cell for vehicle i, fitted to planned routes.

    λ_i (lane length + lanes · h_i) + d_i + δ_i: lanes as `_lane_pieces` estimates them, h_i the
    overhead per lane (lead-in, run-out, turn), λ_i the ratio of the real to the estimated work
    over the cell, d_i the distance from the launch point to the cell (and from the cell to the
    end pose) and δ_i what the real transit flies beyond it; all fitted to vehicle i's last
    planned route. Also offers the chords of the lane grid as cuts (whole strips either side).
    """

    theta: float  # the lane grid's direction: always given here

    def __init__(
        self,
        starts: Sequence[tuple[float, float]],
        ends: Sequence[tuple[float, float] | None],
        spacing: float,
        theta: float,
        anchors: Sequence[Point] | None = None,
    ) -> None:
        super().__init__(starts, spacing, 1.0, 0.0, theta, anchors)
        n = len(self.starts)
        self.spacing = spacing
        self.theta = theta
        self.ends = list(ends)
        self.h = [0.0] * n
        self.lam = [1.0] * n
        self.delta = [0.0] * n
        # the estimate moves in steps of a lane: refining between samples gains little
        self.refine_steps = 0
        # lane estimates per cell (WKB): re-cuts of an unchanged union recur from step to step
        self._shapes: dict[bytes, tuple[float, int]] = {}

    def shape(self, cell: Polygon) -> tuple:
        key = shapely.to_wkb(cell)
        got = self._shapes.get(key)
        if got is None:
            got = self._shapes[key] = _lane_pieces(cell, self.spacing, (self.theta,))
        return got

    def _distance(self, i: int, cell: Polygon) -> float:
        d = 0.5 * _f1(cell, self.starts[i])
        end = self.ends[i]
        return d + (0.5 * _f1(cell, end) if end is not None else 0.0)

    def cost(self, i: int, cell: Polygon, shape: tuple | None = None) -> float:
        length, count = shape if shape is not None else self.shape(cell)
        work = self.lam[i] * (length + count * self.h[i])
        return work + self._distance(i, cell) + self.delta[i]

    def calibrate(self, i: int, cell: Polygon, route: Route) -> None:
        """Fit vehicle i's terms to its planned route over `cell`."""
        transit = path_length(route.transitions[0]) + (
            path_length(route.transitions[-1]) if self.ends[i] is not None else 0.0
        )
        work = route.total_length - transit
        self.h[i] = max(0.0, (work - route.imaging_length) / max(1, len(route.transects)))
        length, count = self.shape(cell)
        model = length + count * self.h[i]
        self.lam[i] = work / model if model > LENGTH_EPS else 1.0
        self.delta[i] = transit - self._distance(i, cell)

    def chords(self, cutter: _Cutter) -> list[tuple[float, float]]:
        """Chords of the lane grid (every spacing from either extreme of the outline)."""
        normal = np.array([math.cos(self.theta), math.sin(self.theta)])
        s = cutter.xy @ normal
        lo, hi = float(s.min()), float(s.max())
        steps = np.arange(1, int((hi - lo) / self.spacing) + 1) * self.spacing
        offsets = np.unique(np.round(np.concatenate((lo + steps, hi - steps)), 6))
        offsets = offsets[(offsets > lo + _SNAP) & (offsets < hi - _SNAP)]
        return [(a, b) for t in offsets.tolist() for a, b, _ in cutter.line_chords(normal, t)]


def _union(cells: Sequence[Polygon]) -> Polygon:
    """The area the cells partition (rounding specks dropped)."""
    parts = [g for g in shapely.get_parts(union_cells(cells)) if g.area > AREA_EPS]
    return orient(max(parts, key=lambda g: g.area), 1.0)


def _model(
    starts: Sequence[Pose],
    ends: Sequence[Pose | None],
    spacing: float,
    cells: Sequence[Polygon],
    routes: Sequence[Route],
    pins: Sequence[Point] | None = None,
) -> _RouteModel:
    """The route model fitted to these cells' routes (`pins`: the cells' anchors, if pinned)."""
    _, theta = min_altitude(_union(cells))
    model = _RouteModel(
        [(s[0], s[1]) for s in starts],
        [None if e is None else (e[0], e[1]) for e in ends],
        spacing,
        theta,
        pins,
    )
    for i in range(len(cells)):
        model.calibrate(i, cells[i], routes[i])
    return model

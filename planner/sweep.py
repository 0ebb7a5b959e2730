"""Parallel sweep lanes per cell (the thesis's line decomposition), with coverage to the edges.

A cell's direction `theta` is the direction along which its width (altitude) is measured; its
lanes run perpendicular to it (heading theta + pi/2) and each images a strip of width `spacing`.
Working in the frame rotated by -theta, a point has an offset s (across lanes) and a position t
(along lanes): lanes are vertical segments s = c, t0 <= t <= t1.

Beyond the thesis:
- the strips of a cell tile its whole offset range (first and last strip flush with its
  extremes, spacing at most d) and every lane runs over the full projection of (cell ∩ its
  tile), so edges and corners are imaged too; lanes may reach past the field edge for that,
  never past their tile's projection;
- lanes never cross a hole: they are split there and stop HOLE_CLEARANCE short of it; a lane
  running along a hole edge is moved a fraction of a metre instead of being lost;
- a cell's spare overlap goes where its lanes stop at slanted hole edges (they leave
  triangles unimaged beside their ends);
- cells with the same direction share an offset grid where that costs no extra lane, so that
  collinear pieces merge across cuts into one lane (fewer turns);
- what holes still leave unimaged is patched, most area per lane first, with lanes in the
  cell's direction or along hole edges, until COVERAGE_TARGET of the cells is imaged.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from planner.coverage import lane_footprint, lane_footprints, union_cells
from planner.errors import PlanningError
from planner.tolerance import AREA_EPS, LENGTH_EPS

Point = tuple[float, float]

# A cell at most this much wider than k strips gets k lanes: projected fields have "straight"
# edges off by about 1e-4 m, and a lane more for a 1 cm sliver would be absurd.
WIDTH_SLACK = 0.01
# Cells whose directions differ by less than this (radians) are swept as one direction, so
# that their lanes can share a grid and merge; 1e-4 rad moves a lane 0.1 m over a kilometre.
DIRECTION_TOL = 1e-4
# A lane piece shorter than this costs a whole turn for at most MIN_PIECE * spacing of area.
MIN_PIECE = 1.0
# Collinear pieces closer than this are flown as one: the short gap is cheaper than a turn.
MERGE_GAP = 1.0
# Lanes stop this far short of holes, so that rounding waypoints to 1e-7 degrees (about 1 cm)
# cannot push an imaging leg into a hole.
HOLE_CLEARANCE = 0.05
# Patch lanes are added until this fraction of the cells (holes excluded) is imaged; the
# 0.2 % margin over the 99.5 % rule is for what the mission layer loses in flight (each
# 0.1 % more costs about 4 lanes on a 15-hole bench field).
COVERAGE_TARGET = 0.997
# Uncovered pieces smaller than this fraction of spacing² are not worth two turns of a patch
# (on small fields: 5 % of the uncovered area the target allows).
PATCH_MIN_AREA_FRACTION = 0.05
# Offset shifts (m) tried for a lane cut by a hole, at most _NUDGE_MAX * spacing.
_NUDGES = (0.1, 0.25, 0.5, 1.0, 2.0)
_NUDGE_MAX = 0.05
# Uncovered pieces thinner than twice this are slivers (e.g. the hole clearance): cut them off.
_SLIVER = 0.25
# Hole edges nearly parallel to the lanes leave long thin triangles, but a cell's own extent
# bounds them: cap the slope the offset fitting sees.
_SLOPE_CAP = 10.0
_PATCH_ROUNDS = 2
# Patching stops without measuring the footprint again once the lanes added beat the target
# by this share of the cells' area: what each covers of the pieces left tracks the area left
# uncovered to 2e-9 of the cells' (the worst of the bench fields' 229 patch rounds).
_SURE_SURPLUS = 1e-7
_PATCH_CANDIDATES = 5
# Runners-up of the fast single-direction search that are re-ranked with the full sweep.
_BASELINE_RERANK = 5
# Lanes a hole may swallow whole in the bound on a direction's lane count (lanes lying along
# a hole's edge, or in a corridor beside it, are moved or dropped).
_BASELINE_BOUND_SLACK = 1


@dataclass(frozen=True)
class Lane:
    """One straight imaging lane from `a` to `b`, swept for cell `cell` in direction `theta`."""

    a: Point
    b: Point
    cell: int
    theta: float

    @property
    def length(self) -> float:
        """Length in metres."""
        return math.hypot(self.b[0] - self.a[0], self.b[1] - self.a[1])


# ---------------------------------------------------------------------------------------------
# frame


@dataclass(frozen=True)
class LaneRules:
    """What the aircraft asks of lane placement beyond the spacing (`PlanOptions.lane_rules`).

    min_gap: a cell's neighbouring lanes are at least this far apart (m, at most the spacing):
      twice the turn radius where the spacing allows, so that the turn onto the next lane is a
      half circle, not a loop. A cell whose width would space them closer has its outer strips
      reach past its extremes instead; lanes sharing an offset grid with other cells are
      `spacing` apart.
    bridge: collinear pieces of a lane line closer than this (m) are flown as one lane, imaging
      across the gap (outside the field, or over another cell); holes and keep-out areas still
      split it. Worth it up to what an extra transect costs: its straight ends and a half turn.
      Below MERGE_GAP it is MERGE_GAP.
    """

    min_gap: float = 0.0
    bridge: float = 0.0

    @property
    def gap(self) -> float:
        """The merge gap along a lane line."""
        return max(MERGE_GAP, self.bridge)


# No gap floor, no bridges: lanes as the geometry alone places them.
PLAIN_RULES = LaneRules()


def _to_frame(geom: BaseGeometry, theta: float) -> BaseGeometry:
    """The geometry in the (s, t) frame of direction theta."""
    c, s = math.cos(theta), math.sin(theta)

    def rot(xy: np.ndarray) -> np.ndarray:
        return np.column_stack((xy[:, 0] * c + xy[:, 1] * s, -xy[:, 0] * s + xy[:, 1] * c))

    return shapely.transform(geom, rot)


def _from_frame(s: float, t: float, theta: float) -> Point:
    """The (x, y) point at offset s and position t in the frame of direction theta."""
    c, n = math.cos(theta), math.sin(theta)
    return (s * c - t * n, s * n + t * c)


def _lane_count(width: float, spacing: float) -> int:
    """Strips of width `spacing` needed across `width` (a width of about k strips needs k)."""
    return max(1, math.ceil((width - WIDTH_SLACK) / spacing))


# ---------------------------------------------------------------------------------------------
# offsets: where the lanes of a cell go across it


@dataclass(frozen=True)
class _Tiling:
    """Lane offsets `centres` of a cell and the tile [lo, hi] of the offset range each covers."""

    centres: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    keys: tuple[tuple, ...]


def _own_tiling(
    s_min: float, s_max: float, spacing: float, key: tuple, min_gap: float = 0.0
) -> _Tiling:
    """Lanes flush with both extremes (first/last strip edge on them), spaced at most `spacing`.

    Lanes that would be closer than `min_gap` (at most `spacing`) are spaced `min_gap` apart
    instead, centred on the cell: their outer strips then reach past its extremes.
    """
    w = s_max - s_min
    n = _lane_count(w, spacing)
    if n == 1:
        centres = np.array([(s_min + s_max) / 2.0])
    elif (w - spacing) / (n - 1) < min_gap:
        centres = (s_min + s_max) / 2.0 + (np.arange(n) - (n - 1) / 2.0) * min_gap
    else:
        centres = s_min + spacing / 2.0 + np.arange(n) * ((w - spacing) / (n - 1))
    mids = (centres[1:] + centres[:-1]) / 2.0
    # The outer tiles reach past the extremes: nothing is there, and this avoids slivers.
    lo = np.concatenate(([s_min - spacing], mids))
    hi = np.concatenate((mids, [s_max + spacing]))
    return _Tiling(centres, lo, hi, tuple((*key, i) for i in range(n)))


def _fitted_tiling(
    s_min: float,
    s_max: float,
    spacing: float,
    key: tuple,
    w_minus: np.ndarray,
    w_plus: np.ndarray,
    min_gap: float = 0.0,
) -> _Tiling:
    """Like `_own_tiling`, with the spare overlap moved to where lanes stop at slanted holes.

    A lane cut short by a hole edge at slope k (dt/ds) leaves a triangle of about |k|/2 * h²
    unimaged beside its end, h being how far its tile reaches on that side beyond what the
    neighbouring strip covers. `w_minus`/`w_plus` hold those |k|/2 per lane and side. With y
    the part of each gap (and of both ends) beyond half a strip, minimise sum(W * y²) for the
    fixed total the cell's width leaves: water-filling, y = clip(mu / 2W, low, d/2), low
    keeping neighbouring lanes `min_gap` apart.
    """
    d = spacing
    w = s_max - s_min
    n = len(w_plus)
    weights = np.concatenate(([w_minus[0]], w_plus[:-1] + w_minus[1:], [w_plus[-1]]))
    total = w - (n - 1) * d / 2.0
    low = np.full(n + 1, max(0.0, min_gap - d / 2.0))
    low[[0, -1]] = 0.0
    if n == 1 or total >= (n + 1) * d / 2.0 or total <= low.sum() or not weights.any():
        return _own_tiling(s_min, s_max, d, key, min_gap)
    # A little weight everywhere spreads the rest of the slack evenly, as the plain tiling does.
    weights = weights + 1e-6 + 1e-3 * weights.max()
    lo_mu, hi_mu = 0.0, float(weights.max() * d)
    twice, y = 2.0 * weights, np.empty(n + 1)
    for _ in range(60):  # bisection on mu (np.minimum/maximum: np.clip's overhead is most)
        mu = (lo_mu + hi_mu) / 2.0
        np.minimum(np.maximum(np.divide(mu, twice, out=y), low, out=y), d / 2.0, out=y)
        if y.sum() < total:
            lo_mu = mu
        else:
            hi_mu = mu
    y = np.clip(hi_mu / twice, low, d / 2.0)
    y *= total / y.sum()
    centres = s_min + y[0] + np.concatenate(([0.0], np.cumsum(d / 2.0 + y[1:-1])))
    mids = (centres[1:] + centres[:-1]) / 2.0
    lo = np.concatenate(([s_min - d], mids))
    hi = np.concatenate((mids, [s_max + d]))
    return _Tiling(centres, lo, hi, tuple((*key, i) for i in range(n)))


def _phase_window(s_min: float, s_max: float, spacing: float) -> tuple[float, float]:
    """Grid phases g (lanes at g + k*spacing) that cover [s_min, s_max] with no extra lane.

    Returned as an arc (start mod spacing, length). Within it every lane centre also lies in
    [s_min, s_max], so no lane of the cell runs entirely outside it (over a neighbour's hole).
    """
    d = spacing
    n = _lane_count(s_max - s_min, d)
    slack = max(0.0, n * d - (s_max - s_min))
    # phi = how far the first strip starts before s_min.
    phi_lo, phi_hi = max(0.0, slack - d / 2.0), min(slack, d / 2.0)
    return (s_min + d / 2.0 - phi_hi) % d, max(0.0, phi_hi - phi_lo)


def _choose_phases(ranges: Sequence[tuple[float, float]], spacing: float) -> list[float | None]:
    """A shared grid phase for as many cells as possible (greedy); None: the cell tiles alone."""
    d = spacing
    tol = 1e-9 * max(1.0, d)
    windows = [_phase_window(a, b, d) for a, b in ranges]
    phases: list[float | None] = [None] * len(ranges)
    left = list(range(len(ranges)))

    def offset_in(p: float, j: int) -> float | None:
        start, length = windows[j]
        delta = (p - start) % d
        if delta > d - tol:
            delta -= d
        return delta if delta <= length + tol else None

    while len(left) >= 2:
        best: list[int] = []
        best_p = 0.0
        for i in left:
            p = windows[i][0]
            members = [j for j in left if offset_in(p, j) is not None]
            if len(members) > len(best):
                best, best_p = members, p
        if len(best) < 2:
            break
        # Centre the phase in the common window, keeping lanes off the cells' extremes.
        deltas = [offset_in(best_p, j) or 0.0 for j in best]
        room_below = min(deltas)
        room_above = min(windows[j][1] - dj for j, dj in zip(best, deltas, strict=True))
        g = (best_p + (room_above - room_below) / 2.0) % d
        for j in best:
            phases[j] = g
        left = [j for j in left if j not in best]
    return phases


def _grid_tiling(s_min: float, s_max: float, spacing: float, g: float, key: tuple) -> _Tiling:
    """Lanes of a cell on the grid g + k*spacing; keys carry k so grid lines match across cells."""
    d = spacing
    n = _lane_count(s_max - s_min, d)
    # phi: how far the first strip starts before s_min; just below d means just after it.
    phi = (s_min - g + d / 2.0) % d
    if phi > d - 1e-9 * max(1.0, d):
        phi -= d
    k0 = round((s_min - phi + d / 2.0 - g) / d)
    # The phase window guarantees that n grid strips from k0 reach s_max; rounding could not
    # make it fail by more than a lane, and a lane too many is better than a gap.
    while g + (k0 + n - 0.5) * d < s_max - WIDTH_SLACK:
        n += 1
    ks = k0 + np.arange(n)
    centres = g + ks * d
    lo = centres - d / 2.0
    hi = centres + d / 2.0
    lo[0] = min(lo[0], s_min - d)
    hi[-1] = max(hi[-1], s_max + d)
    return _Tiling(centres, lo, hi, tuple((*key, int(k)) for k in ks))


# ---------------------------------------------------------------------------------------------
# extents: how far each lane runs


# A lane's source: its extent t0..t1, the cell, and the offsets s0..s1 the piece spans.
_Item = tuple[float, float, int, float, float]
# Per piece of cell ∩ tile: tile index, t0, t1, s0, s1.
_Extents = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


# shapely's own ufunc behind shapely.clip_by_rect, without the wrapper's argument checks
# (a third of the time of the many small clips here).
_CLIP_BY_RECT = getattr(getattr(shapely, "lib", None), "clip_by_rect", shapely.clip_by_rect)


def _clip_rect(geom: BaseGeometry, x0: float, y0: float, x1: float, y1: float) -> BaseGeometry:
    """`geom` clipped to a rectangle: fast rectangle clipping, the general one where it fails."""
    try:
        return _CLIP_BY_RECT(geom, x0, y0, x1, y1)
    except shapely.errors.GEOSException:
        # A polygon with a near-degenerate pinch (seen on unions of many cells) can come out
        # of the rotation slightly self-intersecting, and GEOS's rectangle clipper then
        # fails; the repaired polygon clips with the general intersection.
        return shapely.intersection(shapely.make_valid(geom), shapely.box(x0, y0, x1, y1))


def _band_extents(cell_f: BaseGeometry, lo: np.ndarray, hi: np.ndarray) -> _Extents:
    """(tile index, t0, t1, s0, s1) of every connected piece of cell ∩ tile (rotated frame)."""
    _, t_min, _, t_max = cell_f.bounds
    # Rectangle clipping is an order of magnitude faster than a general intersection; its
    # output may be untidy, but only the pieces' extents are used. All tiles in one call,
    # tile by tile where that fails.
    try:
        inter = _CLIP_BY_RECT(cell_f, lo, t_min - 1.0, hi, t_max + 1.0)
    except shapely.errors.GEOSException:
        inter = np.array(
            [
                _clip_rect(cell_f, a, t_min - 1.0, b, t_max + 1.0)
                for a, b in zip(lo.tolist(), hi.tolist(), strict=True)
            ],
            dtype=object,
        )
    parts, idx = shapely.get_parts(inter, return_index=True)
    b = shapely.bounds(parts).reshape(-1, 4)
    # Slivers left where a tile edge nearly meets a cell edge parallel to the lanes (1e-3 m
    # apart on projected fields) would each cost a lane for nothing.
    keep = (shapely.area(parts) > AREA_EPS) & (b[:, 2] - b[:, 0] > WIDTH_SLACK)
    b = b[keep]
    return idx[keep], b[:, 1], b[:, 3], b[:, 0], b[:, 2]


def _merge_intervals(items: list[_Item], gap: float) -> list[tuple[float, float, list[_Item]]]:
    """Union of the items' intervals t0..t1 closer than `gap`, each with its contributors."""
    out: list[tuple[float, float, list[_Item]]] = []
    for item in sorted(items):
        t0, t1 = item[0], item[1]
        if out and t0 <= out[-1][1] + gap:
            a, b, who = out[-1]
            who.append(item)
            out[-1] = (a, max(b, t1), who)
        else:
            out.append((t0, t1, [item]))
    return out


class _HoleEdges:
    """The edges of the (widened) holes in a frame, for cutting vertical lanes fast."""

    def __init__(self, holes_f: BaseGeometry) -> None:
        rings = shapely.get_rings(shapely.get_parts(holes_f)) if not holes_f.is_empty else []
        segs = [np.column_stack((c[:-1], c[1:])) for c in map(shapely.get_coordinates, rings)]
        e = np.concatenate(segs) if segs else np.empty((0, 4))
        self.x1, self.y1, self.x2, self.y2 = e[:, 0], e[:, 1], e[:, 2], e[:, 3]
        # For clip: each edge's offset range and what its crossing point needs.
        self._lo, self._hi = np.minimum(self.x1, self.x2), np.maximum(self.x1, self.x2)
        dx = self.x2 - self.x1
        self._dy, self._dx = self.y2 - self.y1, np.where(dx == 0.0, 1.0, dx)

    @property
    def empty(self) -> bool:
        """No hole at all."""
        return len(self.x1) == 0

    def slopes_at(self, c: np.ndarray, t: np.ndarray) -> np.ndarray:
        """dt/ds of the hole edge crossing each line s = c nearest to t (0 if none)."""
        if self.empty or len(c) == 0:
            return np.zeros(len(c))
        cc = c[:, None]
        cross = ((self.x1 <= cc) & (cc < self.x2)) | ((self.x2 <= cc) & (cc < self.x1))
        dx = self.x2 - self.x1
        safe = np.where(dx == 0.0, 1.0, dx)
        k = (self.y2 - self.y1) / safe
        ty = self.y1 + (cc - self.x1) * k
        dist = np.where(cross, np.abs(ty - t[:, None]), np.inf)
        j = np.argmin(dist, axis=1)
        return np.where(np.isfinite(dist[np.arange(len(c)), j]), k[j], 0.0)

    def clip(
        self, c: np.ndarray, t0: np.ndarray, t1: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Lanes (c, t0..t1) minus the holes: (source index, t0, t1) of the pieces left."""
        idx = np.arange(len(c))
        if self.empty or len(c) == 0:
            return idx, t0, t1
        # Only edges within the lanes' offset range can cross one.
        near = np.flatnonzero((self._hi > c.min()) & (self._lo <= c.max()))
        if len(near) == 0:
            return idx, t0, t1
        cc = c[:, None]
        # Half-open crossing rule: a line through a vertex crosses exactly one of its edges,
        # and edges along the line do not count (even-odd inside/outside stays consistent).
        cross = (self._lo[near] <= cc) & (cc < self._hi[near])
        rows = np.flatnonzero(cross.any(axis=1))
        if len(rows) == 0:
            return idx, t0, t1
        ty = self.y1[near] + (cc[rows] - self.x1[near]) * self._dy[near] / self._dx[near]
        ty = np.sort(np.where(cross[rows], ty, np.inf), axis=1)
        if ty.shape[1] % 2:
            ty = np.column_stack((ty, np.full(len(rows), np.inf)))
        # Sorted crossings pair up into the disjoint stretches inside holes; what is left of
        # [t0, t1] are the gaps between them, clamped to the lane.
        a, b = t0[rows, None], t1[rows, None]
        h0 = np.clip(ty[:, 0::2], a, b)
        h1 = np.clip(ty[:, 1::2], a, b)
        starts = np.column_stack((a, h1))
        ends = np.column_stack((h0, b))
        keep = ends - starts > LENGTH_EPS
        r, k = np.nonzero(keep)
        plain = np.ones(len(c), dtype=bool)
        plain[rows] = False
        src = np.concatenate((idx[plain], rows[r]))
        n0 = np.concatenate((t0[plain], starts[r, k]))
        n1 = np.concatenate((t1[plain], ends[r, k]))
        order = np.lexsort((n0, src))
        return src[order], n0[order], n1[order]


class _Holes:
    """What lanes must not cross (holes, keep-out areas) widened by the clearance, per frame."""

    def __init__(self, field: Polygon, keep_out: BaseGeometry | None = None) -> None:
        areas = [Polygon(r) for r in field.interiors]
        if keep_out is not None and not keep_out.is_empty:
            areas += [g for g in shapely.get_parts(keep_out) if g.area > AREA_EPS]
        self.geom: BaseGeometry = (
            shapely.union_all(shapely.buffer(areas, HOLE_CLEARANCE, join_style="mitre"))
            if areas
            else Polygon()
        )
        self._edges: dict[float, _HoleEdges] = {}

    def edges(self, frame: float) -> _HoleEdges:
        """The hole edges in the frame of direction `frame` (computed once per frame)."""
        if frame not in self._edges:
            geom_f = _to_frame(self.geom, frame) if not self.geom.is_empty else self.geom
            self._edges[frame] = _HoleEdges(geom_f)
        return self._edges[frame]


# Within `shared_holes`: the `_Holes` of each (field, keep-out) swept so far. A layout sweeps
# one field many times (every direction, every finalist), each of which would widen the holes
# again and turn them to the same frames.
_holes_cache: ContextVar[dict[tuple[bytes, bytes | None], _Holes] | None] = ContextVar(
    "swathwing_holes", default=None
)


@contextmanager
def shared_holes() -> Iterator[None]:
    """Sweeps inside this block share the prepared holes of their field (one plan's block:
    the same geometries give the same `_Holes`, so sharing changes no lane)."""
    token = _holes_cache.set({}) if _holes_cache.get() is None else None
    try:
        yield
    finally:
        if token is not None:
            _holes_cache.reset(token)


def _holes_of(field: Polygon, keep_out: BaseGeometry | None = None) -> _Holes:
    """`_Holes(field, keep_out)`, inside `shared_holes` the one made for the same geometries."""
    cache = _holes_cache.get()
    if cache is None:
        return _Holes(field, keep_out)
    key = (field.wkb, None if keep_out is None else keep_out.wkb)
    if key not in cache:
        cache[key] = _Holes(field, keep_out)
    return cache[key]


@dataclass
class _Line:
    """Intervals gathered on one lane line (offset c in the frame of theta)."""

    theta: float
    c: float
    items: list[_Item]


def _clip_nudged(
    c: np.ndarray, t0: np.ndarray, t1: np.ndarray, edges: _HoleEdges, spacing: float, nudge: bool
) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Offsets, moved a little where that keeps much more of a lane off the holes, and the
    lanes at those offsets minus the holes (edges.clip).

    A lane running along a hole edge (common with rectilinear fields) loses its whole length
    to the hole; a shift of a fraction of a metre keeps it at the price of a thin gap.
    Returns `c` itself if no lane moves (or not `nudge`).
    """
    clipped = edges.clip(c, t0, t1)
    if not nudge or edges.empty or len(c) == 0:
        return c, clipped
    src, a, b = clipped
    whole = np.bincount(src, weights=b - a, minlength=len(c))
    hit = np.flatnonzero(whole < (t1 - t0) - LENGTH_EPS)
    if len(hit) == 0:
        return c, clipped
    shifts = np.array([0.0] + [x for n in _NUDGES if n <= _NUDGE_MAX * spacing for x in (n, -n)])
    m = len(hit)
    # All shifts of all cut lanes in one batch: row r * m + i is lane hit[i] shifted by r.
    bsrc, ba, bb = edges.clip(
        (c[hit][None, :] + shifts[:, None]).ravel(),
        np.tile(t0[hit], len(shifts)),
        np.tile(t1[hit], len(shifts)),
    )
    piece = bb - ba
    useful = np.where(piece >= MIN_PIECE, piece, 0.0)
    kept = np.bincount(bsrc, weights=useful, minlength=m * len(shifts)).reshape(len(shifts), m)
    # Imaged area kept against the gap the shift opens beside the lane; ties keep the order
    # of `shifts` (no shift first, then the smallest).
    score = spacing * kept - np.abs(shifts)[:, None] * (t1[hit] - t0[hit])[None, :]
    score = np.round(score / AREA_EPS) * AREA_EPS
    best = np.argmax(score, axis=0)
    if not best.any():
        return c, clipped
    out = c.copy()
    out[hit] = c[hit] + shifts[best]
    # The moved lanes' pieces are already in the batch, in the row of their shift.
    moved = best != 0
    plain = ~np.isin(src, hit[moved])
    chosen = np.isin(bsrc, (best * m + np.arange(m))[moved])
    src2 = np.concatenate((src[plain], hit[bsrc[chosen] % m]))
    a2 = np.concatenate((a[plain], ba[chosen]))
    b2 = np.concatenate((b[plain], bb[chosen]))
    order = np.lexsort((a2, src2))
    return out, (src2[order], a2[order], b2[order])


@dataclass(frozen=True)
class _Pieces:
    """Lane pieces of some lines: merged runs split at holes, tiny pieces dropped.

    Piece k lies on offset c[k] from t0[k] to t1[k] and comes from run src[k]; run r merged
    the sorted items items[first[r]:first[r + 1]], rows of (line, t0, t1, cell, s0, s1).
    """

    c: np.ndarray
    t0: np.ndarray
    t1: np.ndarray
    src: np.ndarray
    first: np.ndarray
    items: np.ndarray


def _pieces(
    lines: list[_Line],
    holes: _Holes,
    frame: float,
    spacing: float,
    nudge: bool = True,
    gap: float = MERGE_GAP,
) -> _Pieces:
    """Merge each line's intervals closer than `gap` into runs, split them at holes, drop tiny
    pieces."""
    d = spacing
    rows = [(i, *it) for i, ln in enumerate(lines) for it in ln.items]
    if not rows:
        empty = np.empty(0)
        return _Pieces(empty, empty, empty, empty.astype(int), empty.astype(int), np.empty((0, 6)))
    a = np.array(rows, dtype=float)
    a = a[np.lexsort((a[:, 5], a[:, 4], a[:, 3], a[:, 2], a[:, 1], a[:, 0]))]
    line, t0, t1, s0, s1 = a[:, 0], a[:, 1], a[:, 2], a[:, 4], a[:, 5]
    # Within a line, sorted by start, an item joins the run before it when it starts within
    # `gap` of the furthest end so far (after a break that is the run's own end).
    line_start = np.concatenate(([True], line[1:] != line[:-1]))
    bounds = np.flatnonzero(line_start).tolist() + [len(a)]
    reach = np.concatenate(
        [np.maximum.accumulate(t1[i:j]) for i, j in zip(bounds[:-1], bounds[1:], strict=True)]
    )
    brk = line_start.copy()
    brk[1:] |= t0[1:] > reach[:-1] + gap
    first = np.flatnonzero(brk)
    last = np.concatenate((first[1:], [len(a)])) - 1
    r_t0, r_t1 = t0[first], reach[last]
    s1_max = np.maximum.reduceat(s1, first)
    s0_min = np.minimum.reduceat(s0, first)
    # A piece of a tile off the lane's line (a corridor beside a wall) is imaged from
    # anywhere within half a strip of all its offsets: fly over it, not beside it.
    lo = np.maximum(s1_max - d / 2.0, s0_min)
    hi = np.minimum(s0_min + d / 2.0, s1_max)
    c_line = np.array([ln.c for ln in lines])[line[first].astype(int)]
    c_arr = np.where(lo <= hi, np.minimum(np.maximum(c_line, lo), hi), c_line)
    c_arr, (src, p0, p1) = _clip_nudged(c_arr, r_t0, r_t1, holes.edges(frame), spacing, nudge)
    keep = p1 - p0 >= MIN_PIECE
    src = src[keep]
    return _Pieces(c_arr[src], p0[keep], p1[keep], src, first, a)


def _lines_to_lanes(
    lines: list[_Line],
    holes: _Holes,
    thetas: Sequence[float],
    frame: float,
    spacing: float,
    nudge: bool = True,
    gap: float = MERGE_GAP,
) -> tuple[list[Lane], list[int]]:
    """Merge each line's intervals, split them at holes, drop tiny pieces: the lanes, and the
    index of each lane's line."""
    pc = _pieces(lines, holes, frame, spacing, nudge, gap)
    if len(pc.src) == 0:
        return [], []
    cells = pc.items[:, 3].astype(int)
    ends = np.concatenate((pc.first[1:], [len(pc.items)])).tolist()
    starts = pc.first.tolist()
    # Runs fed by one cell belong to it; a merged one to the cell that contributed most.
    single = np.minimum.reduceat(cells, pc.first) == np.maximum.reduceat(cells, pc.first)
    items = pc.items.tolist()
    lanes = []
    for r, c, t0, t1 in zip(
        pc.src.tolist(), pc.c.tolist(), pc.t0.tolist(), pc.t1.tolist(), strict=True
    ):
        if single[r]:
            cell = int(cells[starts[r]])
        else:
            share: dict[int, float] = {}
            for _, a, b, cl, *_ in items[starts[r] : ends[r]]:
                k = int(cl)
                share[k] = share.get(k, 0.0) + max(0.0, min(b, t1) - max(a, t0))
            cell = max(sorted(share), key=lambda k: share[k])
        lanes.append(Lane(_from_frame(c, t0, frame), _from_frame(c, t1, frame), cell, thetas[cell]))
    return lanes, pc.items[pc.first[pc.src], 0].astype(int).tolist()


def _group_directions(thetas: Sequence[float]) -> list[tuple[float, list[int]]]:
    """Cells grouped by direction modulo pi: (frame angle in [0, pi), cell indices)."""
    groups: list[tuple[float, list[int]]] = []
    for i, th in enumerate(thetas):
        m = th % math.pi
        for rep, members in groups:
            diff = abs(m - rep)
            if min(diff, math.pi - diff) <= DIRECTION_TOL:
                members.append(i)
                break
        else:
            groups.append((m, [i]))
    return groups


def _gather(
    lines: dict[tuple, _Line], frame: float, cell: int, tiling: _Tiling, extents: _Extents
) -> None:
    """Add a cell's lane extents to the lines they lie on (keyed so grid lines are shared)."""
    for i, a, b, s0, s1 in zip(*(x.tolist() for x in extents), strict=True):
        key = tiling.keys[i]
        line = lines.setdefault(key, _Line(frame, float(tiling.centres[i]), []))
        line.items.append((a, b, cell, s0, s1))


def _merging_cells(lines: dict[tuple, _Line], gap: float) -> set[int]:
    """Cells with a lane that merges with another cell's (pieces closer than `gap`)."""
    out: set[int] = set()
    for ln in lines.values():
        for _, _, who in _merge_intervals(ln.items, gap):
            cells = {it[2] for it in who}
            if len(cells) > 1:
                out |= cells
    return out


def _hole_weights(
    tiling: _Tiling, extents: _Extents, edges: _HoleEdges, gap: float
) -> tuple[np.ndarray, np.ndarray]:
    """|k|/2 of the triangles left beside lane ends at holes, per lane: (minus side, plus side)."""
    n = len(tiling.centres)
    w_minus, w_plus = np.zeros(n), np.zeros(n)
    idx, t0, t1 = extents[:3]
    per_tile: dict[int, list[_Item]] = {}
    for i, a, b in zip(idx.tolist(), t0.tolist(), t1.tolist(), strict=True):
        per_tile.setdefault(i, []).append((a, b, 0, 0.0, 0.0))
    tiles, lo, hi = [], [], []
    for i, items in sorted(per_tile.items()):
        for a, b, _ in _merge_intervals(items, gap):
            tiles.append(i)
            lo.append(a)
            hi.append(b)
    if not tiles:
        return w_minus, w_plus
    tile, lo_a, hi_a = np.array(tiles), np.array(lo), np.array(hi)
    c = tiling.centres[tile]
    src, p0, p1 = edges.clip(c, lo_a, hi_a)
    eps = 10.0 * LENGTH_EPS
    # A piece starting above its lane's start begins at a hole's far edge; one ending early
    # stops at a hole's near edge. The triangle lies on the side where the edge recedes.
    for ends, cut, sign in ((p0, p0 > lo_a[src] + eps, -1.0), (p1, p1 < hi_a[src] - eps, 1.0)):
        if not cut.any():
            continue
        k = edges.slopes_at(c[src][cut], ends[cut])
        k = np.clip(k, -_SLOPE_CAP, _SLOPE_CAP)
        side = sign * np.sign(k)
        lane = tile[src][cut]
        np.add.at(w_plus, lane[side > 0], np.abs(k[side > 0]) / 2.0)
        np.add.at(w_minus, lane[side < 0], np.abs(k[side < 0]) / 2.0)
    return w_minus, w_plus


def _main_lanes(
    cells: Sequence[Polygon],
    thetas: Sequence[float],
    spacing: float,
    holes: _Holes,
    fit: bool = True,
    rules: LaneRules = PLAIN_RULES,
) -> list[Lane]:
    """Lanes of all cells before patching: tiled, extended to the edges, merged, split at holes.

    With `fit`, cells whose lanes merge with no neighbour's get offsets fitted to their holes.
    """
    lanes: list[Lane] = []
    for frame, lines in _main_lines(cells, thetas, spacing, holes, fit, rules):
        lanes.extend(_lines_to_lanes(lines, holes, thetas, frame, spacing, gap=rules.gap)[0])
    return lanes


def _main_lines(
    cells: Sequence[Polygon],
    thetas: Sequence[float],
    spacing: float,
    holes: _Holes,
    fit: bool = True,
    rules: LaneRules = PLAIN_RULES,
) -> list[tuple[float, list[_Line]]]:
    """The lines of the main lanes, per direction group: (frame angle, lines)."""
    d = spacing
    min_gap = min(rules.min_gap, d)
    out: list[tuple[float, list[_Line]]] = []
    for gi, (frame, members) in enumerate(_group_directions(thetas)):
        edges = holes.edges(frame)
        cells_f = {j: _to_frame(cells[j], frame) for j in members if cells[j].area > AREA_EPS}
        order = sorted(cells_f)
        ranges = {j: (cells_f[j].bounds[0], cells_f[j].bounds[2]) for j in order}
        phases = _choose_phases([ranges[j] for j in order], d)
        tilings: dict[int, _Tiling] = {}
        for j, g in zip(order, phases, strict=True):
            s_min, s_max = ranges[j]
            if g is None:
                tilings[j] = _own_tiling(s_min, s_max, d, ("own", j), min_gap)
            else:
                tilings[j] = _grid_tiling(s_min, s_max, d, g, ("grid", gi, g))
        extents = {j: _band_extents(cells_f[j], tilings[j].lo, tilings[j].hi) for j in order}
        if fit and not edges.empty:
            merging: set[int] = set()  # a cell alone merges with no other
            if len(order) > 1:
                lines: dict[tuple, _Line] = {}
                for j in order:
                    _gather(lines, frame, j, tilings[j], extents[j])
                merging = _merging_cells(lines, rules.gap)
            for j in order:
                if j in merging:
                    continue
                s_min, s_max = ranges[j]
                if tilings[j].keys[0][0] != "own":
                    tilings[j] = _own_tiling(s_min, s_max, d, ("own", j), min_gap)
                    extents[j] = _band_extents(cells_f[j], tilings[j].lo, tilings[j].hi)
                w_minus, w_plus = _hole_weights(tilings[j], extents[j], edges, rules.gap)
                if w_minus.any() or w_plus.any():
                    tilings[j] = _fitted_tiling(
                        s_min, s_max, d, ("own", j), w_minus, w_plus, min_gap
                    )
                    extents[j] = _band_extents(cells_f[j], tilings[j].lo, tilings[j].hi)
        lines = {}
        for j in order:
            _gather(lines, frame, j, tilings[j], extents[j])
        out.append((frame, list(lines.values())))
    return out


# ---------------------------------------------------------------------------------------------
# patches: extra lanes where holes cut lanes short


def _patch_lanes(
    pieces: Sequence[Polygon],
    owners: Sequence[int],
    thetas: Sequence[float],
    spacing: float,
    holes: _Holes,
) -> list[list[Lane]]:
    """Per uncovered piece, lanes in its owner cell's direction that image it as well as the
    holes allow (pieces of one direction made together; each as if made alone)."""
    d = spacing
    out: list[list[Lane]] = [[] for _ in pieces]
    frames: dict[float, list[int]] = {}
    for n, cell in enumerate(owners):
        frames.setdefault(thetas[cell] % math.pi, []).append(n)
    for frame, group in frames.items():
        pieces_f = _to_frame(np.array([pieces[n] for n in group], dtype=object), frame)
        bounds = shapely.bounds(pieces_f).tolist()
        wide: dict[tuple, _Line] = {}
        narrow: list[tuple[int, list[float], float, float]] = []
        narrow_f = []  # their pieces in the frame
        for n, piece_f, (s_min, t_min, s_max, t_max) in zip(group, pieces_f, bounds, strict=True):
            if s_max - s_min > d:
                tiling = _own_tiling(s_min, s_max, d, ("patch", n))
                extents = _band_extents(piece_f, tiling.lo, tiling.hi)
                _gather(wide, frame, owners[n], tiling, extents)
                continue
            # One lane images the piece from anywhere in [s_max - d/2, s_min + d/2]; holes
            # cut some positions shorter than others (a slanted hole edge), so try a few,
            # centre first.
            lo, hi = s_max - d / 2.0, s_min + d / 2.0
            mid = (lo + hi) / 2.0
            cands = sorted(
                np.linspace(lo, hi, _PATCH_CANDIDATES).tolist(), key=lambda s: abs(s - mid)
            )
            narrow.append((n, cands, t_min, t_max))
            narrow_f.append(piece_f)
        keys = list(wide)
        _lanes_to(out, wide.values(), [key[1] for key in keys], holes, thetas, frame, d, True)
        if not narrow:
            continue
        # Every narrow piece's candidate positions at once: index k * m + j is position j
        # of the piece narrow[k].
        m = _PATCH_CANDIDATES
        c_all = np.array([c for _, cands, _, _ in narrow for c in cands])
        t0_all = np.repeat([t for _, _, t, _ in narrow], m)
        t1_all = np.repeat([t for _, _, _, t in narrow], m)
        src, p0, p1 = holes.edges(frame).clip(c_all, t0_all, t1_all)
        keep = p1 - p0 >= MIN_PIECE
        # In the frame a lane's footprint is a box: score each position by what it images.
        c = c_all[src[keep]]
        strips = shapely.box(c - d / 2.0, p0[keep], c + d / 2.0, p1[keep])
        of = np.array(narrow_f, dtype=object)[src[keep] // m]
        imaged = shapely.area(shapely.intersection(strips, of))
        hit = np.bincount(src[keep] // m, minlength=len(narrow)) > 0
        lines, owner = [], []
        for k, (n, cands, t_min, t_max) in enumerate(narrow):
            if not hit[k]:
                continue
            mine = keep & (src // m == k)
            score = np.round(
                np.bincount(src[mine] - k * m, weights=imaged[mine[keep]], minlength=m) / AREA_EPS
            )
            best = cands[int(np.argmax(score))]
            lines.append(_Line(frame, best, [(t_min, t_max, owners[n], best, best)]))
            owner.append(n)
        # The positions were chosen against the holes already: no nudging.
        _lanes_to(out, lines, owner, holes, thetas, frame, d, False)
    return out


def _lanes_to(
    out: list[list[Lane]],
    lines: Iterable[_Line],
    owner: Sequence[int],
    holes: _Holes,
    thetas: Sequence[float],
    frame: float,
    spacing: float,
    nudge: bool,
) -> None:
    """`_lines_to_lanes` of all `lines` at once, each line's lanes added to out[owner[line]]."""
    lanes, line = _lines_to_lanes(list(lines), holes, thetas, frame, spacing, nudge)
    for lane, k in zip(lanes, line, strict=True):
        out[owner[k]].append(lane)


def _owner(cells_arr: np.ndarray, piece: BaseGeometry) -> int:
    """The cell holding most of `piece`."""
    if len(cells_arr) == 1:
        return 0
    return int(np.argmax(shapely.area(shapely.intersection(cells_arr, piece))))


def _edge_candidates(
    field: Polygon,
    uncovered: BaseGeometry,
    cells_arr: np.ndarray,
    spacing: float,
    holes: _Holes,
    min_area: float,
) -> list[list[Lane]]:
    """Lanes along hole edges, half a strip off them, over what is left unimaged beside them.

    Lanes stopping at a slanted hole edge leave a saw-tooth of triangles along it, all within
    half a strip of the edge: one lane parallel to the edge images the whole row.
    """
    d = spacing
    edges = []  # (p, u, n) of every hole edge, n pointing away from the hole
    for ring in field.interiors:
        xy = np.asarray(ring.coords)
        ccw = ring.is_ccw
        for p, q in zip(xy[:-1], xy[1:], strict=True):
            e = q - p
            length = math.hypot(e[0], e[1])
            if length < MIN_PIECE:
                continue
            u = e / length
            # Away from the hole: right of a counter-clockwise ring's edges, else left.
            n = np.array([u[1], -u[0]]) if ccw else np.array([-u[1], u[0]])
            edges.append((p, q, u, n))
    if not edges:
        return []
    bands = shapely.polygons([[p, q, q + n * d, p + n * d] for p, q, _, n in edges])
    near_all = shapely.intersection(uncovered, bands)
    out: list[list[Lane]] = [[] for _ in edges]
    frames: dict[float, tuple[list[_Line], list[int]]] = {}
    for k, ((p, _, u, n), near) in enumerate(zip(edges, near_all, strict=True)):
        if near.area < min_area:
            continue
        proj = (shapely.get_coordinates(near) - p) @ u
        heading = math.atan2(u[1], u[0])
        theta = (heading - math.pi / 2.0) % math.pi
        frame_u = np.array([math.cos(theta), math.sin(theta)])
        frame_v = np.array([-math.sin(theta), math.cos(theta)])
        a = p + u * proj.min() + n * (d / 2.0)
        b = p + u * proj.max() + n * (d / 2.0)
        t0, t1 = sorted((float(a @ frame_v), float(b @ frame_v)))
        cell = _owner(cells_arr, near)
        c = float(a @ frame_u)
        lines, owner = frames.setdefault(theta, ([], []))
        lines.append(_Line(theta, c, [(t0, t1, cell, c, c)]))
        owner.append(k)
    # Edges of one direction together (each as if alone).
    for theta, (lines, owner) in frames.items():
        _lanes_to(out, lines, owner, holes, [theta] * len(cells_arr), theta, d, False)
    return [got for got in out if got]


def polygonal(geom: BaseGeometry) -> BaseGeometry:
    """The areal part of `geom`: cells that touch the field's edge add lines and points."""
    if geom.geom_type in ("Polygon", "MultiPolygon"):
        return geom
    parts = [g for g in shapely.get_parts(geom) if g.geom_type in ("Polygon", "MultiPolygon")]
    return shapely.union_all(parts) if parts else Polygon()


def _patch(
    field: Polygon,
    cells: Sequence[Polygon],
    thetas: Sequence[float],
    spacing: float,
    holes: _Holes,
    lanes: list[Lane],
    target: float,
) -> list[Lane]:
    """`lanes` plus patch lanes, most area per lane first, until `target` of the cells is imaged.

    Candidates: lanes in the cell's direction over each uncovered piece, and lanes along hole
    edges. Picking them is a set cover, solved greedily (lazily: gains only shrink).
    """
    cells_arr = np.array(cells, dtype=object)
    region = polygonal(shapely.intersection(union_cells(cells), field))
    area = region.area
    if area <= AREA_EPS:
        return lanes
    # Small pieces are not worth two turns, unless the field is so small that they matter.
    min_area = min(PATCH_MIN_AREA_FRACTION * spacing * spacing, 0.05 * (1.0 - target) * area)
    for _ in range(_PATCH_ROUNDS):
        uncovered = shapely.difference(region, lane_footprint(lanes, spacing), grid_size=LENGTH_EPS)
        deficit = uncovered.area - (1.0 - target) * area
        if deficit <= 0.0:
            break
        # Slivers join pieces on both sides of a hole into one that no lane can patch.
        opened = shapely.buffer(
            shapely.buffer(uncovered, -_SLIVER, join_style="mitre"), _SLIVER, join_style="mitre"
        )
        parts = shapely.get_parts(shapely.intersection(opened, uncovered))
        parts = [g for g in parts if g.area >= min_area]
        owners = [_owner(cells_arr, piece) for piece in parts]
        cands = [got for got in _patch_lanes(parts, owners, thetas, spacing, holes) if got]
        cands += _edge_candidates(field, uncovered, cells_arr, spacing, holes, min_area)
        if not cands:
            break
        prints = lane_footprints(cands, spacing)
        sizes = np.array([len(c) for c in cands], dtype=float)
        # Work on the uncovered pieces each footprint touches, not on the whole remainder.
        left = np.array(shapely.get_parts(uncovered), dtype=object)
        tree = shapely.STRtree(left)
        touching = [tree.query(fp, predicate="intersects") for fp in prints]
        pi, ci = tree.query(prints, predicate="intersects")
        first = shapely.area(shapely.intersection(left[ci], prints[pi]))
        gains = np.bincount(pi, weights=first, minlength=len(cands)) / sizes
        heap = [(-float(g), i) for i, g in enumerate(gains)]
        heapq.heapify(heap)
        added = False
        while heap and deficit > 0.0:
            _, i = heapq.heappop(heap)
            near = touching[i]
            covered = float(shapely.area(shapely.intersection(left[near], prints[i])).sum())
            gain = covered / sizes[i]
            if gain < min_area:
                continue
            if heap and gain < -heap[0][0] - AREA_EPS:
                heapq.heappush(heap, (-gain, i))
                continue
            lanes = lanes + cands[i]
            left[near] = shapely.difference(left[near], prints[i])
            deficit -= covered
            added = True
        if not added or deficit < -_SURE_SURPLUS * area:
            break
    return lanes


# ---------------------------------------------------------------------------------------------
# public


def sweep(
    field: Polygon,
    cells: Sequence[Polygon],
    thetas: Sequence[float],
    spacing: float,
    *,
    target: float = COVERAGE_TARGET,
    keep_out: BaseGeometry | None = None,
    rules: LaneRules = PLAIN_RULES,
) -> tuple[Lane, ...]:
    """Lanes for every cell in its direction, imaging the cells to the edges, never over holes.

    `target`: patch lanes are added until this fraction of the cells (holes excluded) is
    imaged (0: none). `keep_out`: areas lanes must not cross either (e.g. no-fly zones; lanes
    otherwise reach past the field edge by up to their strip's projection). `rules`: the
    aircraft's (LaneRules) for the main lanes; patch lanes keep to the cells.
    """
    if len(cells) != len(thetas):
        raise PlanningError(f"{len(cells)} cells but {len(thetas)} sweep directions")
    _check_spacing(spacing)
    holes = _holes_of(field, keep_out)
    lanes = _main_lanes(cells, thetas, spacing, holes, rules=rules)
    if target > 0.0:
        lanes = _patch(field, cells, thetas, spacing, holes, lanes, target)
    return tuple(lanes)


class LaneCounter:
    """Lanes of single cells before patching, for ranking candidate layouts fast.

    The holes (and keep-out areas) of one field are prepared once; `lanes` then costs about a
    millisecond per cell on a thesis-size field.
    """

    def __init__(
        self,
        field: Polygon,
        spacing: float,
        keep_out: BaseGeometry | None = None,
        *,
        fit: bool = True,
        rules: LaneRules = PLAIN_RULES,
    ) -> None:
        _check_spacing(spacing)
        self.spacing = spacing
        self.fit = fit  # False: skip fitting offsets to holes (faster, a lane off at times)
        self.rules = rules
        self._holes = _holes_of(field, keep_out)

    def lanes(self, cell: BaseGeometry, theta: float) -> list[Lane]:
        """The main lanes of `cell` alone in direction `theta` (no patches), never over holes."""
        return _main_lanes([cell], [theta], self.spacing, self._holes, self.fit, self.rules)

    def count(self, cell: BaseGeometry, theta: float) -> tuple[int, float]:
        """How many main lanes `lanes` gives, and their total length (to rounding)."""
        n, length = 0, 0.0
        for frame, lines in _main_lines(
            [cell], [theta], self.spacing, self._holes, self.fit, self.rules
        ):
            pc = _pieces(lines, self._holes, frame, self.spacing, gap=self.rules.gap)
            n += len(pc.src)
            length += float((pc.t1 - pc.t0).sum())
        return n, length


def _flown_cost(lanes: Sequence[Lane], theta: float) -> tuple[int, float, float]:
    """Ranking of a single-direction sweep: lanes, then total length, then angle."""
    return (len(lanes), round(sum(ln.length for ln in lanes), 6), theta)


def _main_cost(
    field: Polygon, theta: float, spacing: float, holes: _Holes, rules: LaneRules
) -> tuple[int, float, float]:
    """`_flown_cost` of the field's main lanes (no fitting), without building the lanes."""
    count, lengths = 0, []
    for frame, lines in _main_lines([field], [theta], spacing, holes, False, rules):
        pc = _pieces(lines, holes, frame, spacing, gap=rules.gap)
        count += len(pc.src)
        # The same arithmetic as Lane.length of the lanes `_from_frame` would build.
        c, n = math.cos(frame), math.sin(frame)
        x0, y0 = pc.c * c - pc.t0 * n, pc.c * n + pc.t0 * c
        x1, y1 = pc.c * c - pc.t1 * n, pc.c * n + pc.t1 * c
        lengths += map(math.hypot, (x1 - x0).tolist(), (y1 - y0).tolist())
    return count, round(sum(lengths), 6), theta


def _check_spacing(spacing: float) -> None:
    """Refuse a lane spacing that is not a positive number."""
    if not (math.isfinite(spacing) and spacing > 0.0):
        raise PlanningError(f"lane spacing must be a positive number of metres, got {spacing}")


def single_direction_sweep(
    field: Polygon,
    spacing: float,
    step_deg: float = 1.0,
    *,
    keep_out: BaseGeometry | None = None,
    rules: LaneRules = PLAIN_RULES,
) -> tuple[float, tuple[Lane, ...]]:
    """The baseline: the whole field in one direction, the one flown with fewest lanes.

    Directions k * step_deg in [0, 180) are ranked by the lanes flown (pieces after clipping
    to the field and splitting at holes), then total lane length, then angle; the best few
    are re-ranked with the full sweep (patches included). Returns (theta, lanes). `rules`: as
    in `sweep`.
    """
    with shared_holes():
        thetas = baseline_directions(field, spacing, step_deg, keep_out=keep_out, rules=rules)
        best = best_direction(field, spacing, thetas, keep_out=keep_out, rules=rules)
    assert best is not None
    return best


def baseline_directions(
    field: Polygon,
    spacing: float,
    step_deg: float = 1.0,
    *,
    keep_out: BaseGeometry | None = None,
    rules: LaneRules = PLAIN_RULES,
) -> tuple[float, ...]:
    """The directions the baseline re-ranks with the full sweep, best main-lane count first.

    Directions k * step_deg in [0, 180) ranked by their main lanes (before patches), then
    total lane length, then angle.
    """
    _check_spacing(spacing)
    if not (math.isfinite(step_deg) and step_deg > 0.0):
        raise PlanningError(f"angle step must be a positive number of degrees, got {step_deg}")
    holes = _holes_of(field, keep_out)
    n = max(1, math.ceil(180.0 / step_deg - 1e-9))
    thetas = np.radians(np.arange(n) * step_deg)
    bound = _lane_bound(field, thetas, spacing)
    ranked: list[tuple[int, float, float]] = []
    # Narrowest first; once the bound of the rest is over the count of the best few, none of
    # them can rank among those.
    for k in sorted(range(n), key=lambda k: (bound[k], k)):
        if len(ranked) >= _BASELINE_RERANK and bound[k] > ranked[_BASELINE_RERANK - 1][0]:
            break
        ranked.append(_main_cost(field, float(thetas[k]), spacing, holes, rules))
        ranked.sort()
    return tuple(theta for _, _, theta in ranked[:_BASELINE_RERANK])


def _lane_bound(field: Polygon, thetas: np.ndarray, spacing: float) -> list[int]:
    """Per direction, a lower bound on the main lanes of the field alone (`_main_cost`).

    The tiling puts `_lane_count(width)` lanes across the field (measured without its parts
    thinner than MIN_PIECE), each on a piece of it, spaced at most d over [s_min + d/2,
    s_max - d/2]; a lane through a hole well inside the field (field on both sides along the
    lane) leaves a piece either side of it, and at least ceil(L / d) - 2 lanes pass through a
    hole L wide (a margin kept for nudged lanes). Holes close together count as the widest of
    them, holes near the outline not at all; the bound is then lowered by
    _BASELINE_BOUND_SLACK.
    """
    c, s = np.cos(thetas)[:, None], np.sin(thetas)[:, None]

    def widths(ring) -> np.ndarray:
        xy = shapely.get_coordinates(ring)
        proj = c * xy[None, :, 0] + s * xy[None, :, 1]
        return proj.max(axis=1) - proj.min(axis=1)

    d = spacing
    # Only strips holding a piece of MIN_PIECE or more fly a lane: measure the field without
    # what is thinner (a spike left by a cut, the tip of a sharp corner).
    opened = shapely.buffer(shapely.buffer(field, -MIN_PIECE, join_style="mitre"), MIN_PIECE)
    if opened.is_empty:
        return [1 - _BASELINE_BOUND_SLACK] * len(thetas)
    # parts joined by a thin neck: lanes over the neck may not fly, count the widest part
    counts = [
        [_lane_count(w, d) for w in widths(part.exterior).tolist()]
        for part in shapely.get_parts(opened)
    ]
    bound = np.max(np.array(counts), axis=0)
    near = 2.0 * HOLE_CLEARANCE + MIN_PIECE + 1.0
    holes = [Polygon(r) for r in field.interiors]
    holes = [h for h in holes if h.distance(field.exterior) > near]
    if holes:
        groups = shapely.get_parts(shapely.union_all(shapely.buffer(holes, near / 2.0)))
        extra = np.zeros((len(groups), len(thetas)))
        tree = shapely.STRtree(groups)
        for h in holes:
            g = int(tree.query(h.representative_point(), predicate="within")[0])
            through = np.ceil((widths(h.exterior) - 1.1 * d) / d) - 1.0
            extra[g] = np.maximum(extra[g], through)
        bound = bound + np.maximum(extra, 0.0).sum(axis=0).astype(int)
    return (bound - _BASELINE_BOUND_SLACK).tolist()


def best_direction(
    field: Polygon,
    spacing: float,
    thetas: Sequence[float],
    *,
    keep_out: BaseGeometry | None = None,
    at_most: int | None = None,
    rules: LaneRules = PLAIN_RULES,
) -> tuple[float, tuple[Lane, ...]] | None:
    """Of `thetas`, the one whose full sweep of the whole field flies fewest lanes.

    Ties go to less lane length, then the smaller angle. With `at_most`, a direction whose
    main lanes alone are more than that is not swept (patches only add lanes): the answer is
    the same whenever it flies at most `at_most` lanes, and None if no direction can.
    `rules`: as in `sweep`.
    """
    _check_spacing(spacing)
    holes = _holes_of(field, keep_out)
    return best_sweep(
        [(th, _direction_sweep(field, th, spacing, holes, rules, at_most)) for th in thetas],
        at_most,
    )


def direction_sweep(
    field: Polygon,
    theta: float,
    spacing: float,
    *,
    keep_out: BaseGeometry | None = None,
    rules: LaneRules = PLAIN_RULES,
    at_most: int | None = None,
) -> tuple[Lane, ...] | None:
    """The full sweep of the whole field in direction theta (`sweep` of the field as one
    cell); None if its main lanes alone are more than `at_most`."""
    _check_spacing(spacing)
    return _direction_sweep(field, theta, spacing, _holes_of(field, keep_out), rules, at_most)


def _direction_sweep(
    field: Polygon,
    theta: float,
    spacing: float,
    holes: _Holes,
    rules: LaneRules,
    at_most: int | None,
) -> tuple[Lane, ...] | None:
    main = _main_lanes([field], [theta], spacing, holes, rules=rules)
    if at_most is not None and len(main) > at_most:
        return None
    return tuple(_patch(field, [field], [theta], spacing, holes, main, COVERAGE_TARGET))


def best_sweep(
    sweeps: Sequence[tuple[float, tuple[Lane, ...] | None]], at_most: int | None = None
) -> tuple[float, tuple[Lane, ...]] | None:
    """Of (theta, lanes) sweeps of one field (lanes None: not swept), the `best_direction`:
    fewest lanes, then less lane length, then the smaller angle; None if it flies more than
    `at_most` lanes.

    A direction left unswept because its main lanes were more than `at_most`, or swept though
    they were, gives the same answer: it flies more than `at_most` either way.
    """
    got = [(_flown_cost(lanes, th), th, lanes) for th, lanes in sweeps if lanes is not None]
    if not got:
        return None
    _, theta, lanes = min(got, key=lambda g: g[0])
    if at_most is not None and len(lanes) > at_most:
        return None
    return theta, lanes

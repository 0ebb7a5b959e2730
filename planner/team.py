"""Team planning: the cost metric χ and the split of a field among N vehicles (thesis chapter 5).

χ(w, q0) = c1 (F1 + F2) + c2 F3 (Definition 5.2.1, Algorithm 8) estimates the coverage cost of a
cell w for a vehicle launched at q0 without planning its route: F1 twice the distance from q0 to
w, F2 = (area - A_uncovered^max) / r with r = spacing / 2 (Appendix A, A.8), F3 2π per inward
offset contour spaced 2r (the thesis's 360°, in radians so that c2 is the planner's weight in
metres per radian). θ_max is the widest angle between two edge lines (Algorithm 8, line 4, with
lines compared mod π); F2 is clamped at 0 (it is a lower bound).

The team split starts from an area-balanced partition into one cell per vehicle (bands of the
field's minimum-altitude lanes), assigns cells to vehicles optimally (bottleneck, then sum) and
re-optimises pairs of neighbours from the costliest cell (Algorithm 4, with the depth-first
Algorithm 5 or breadth-first Algorithm 6): the two cells are merged and re-cut by the chord from
an endpoint of their shared boundary to one of K points sampled on its cut space, the chord
minimising the larger χ of the two (Algorithm 7). A change is kept only if the pair's larger χ
falls (by 0.3 %), so the search terminates; a step cap and an optional time budget bound it.

Beyond the thesis:
- A pair whose union encloses a hole of the field is re-optimised too (the thesis's implementation
  could not: its section 5.5, Figure 5.7). Cuts are chords of the union's outline with its field
  holes filled in, so a cut may pass straight through a hole; the hole's area then goes to neither
  cell. The cut space is the outline visible from the endpoint (visilibity), with other cells that
  the union encloses as obstacles. A cut that would leave a piece in two parts is never made.
- Besides the thesis's endpoint chords, Algorithm 7 tries chords along the field's lanes (bands of
  whole lanes, and a translated cut in one step where endpoint rotations zig-zag) and across
  them; the best sample of each family is refined by a golden-section search. The recursion also
  descends into neighbours of equal cost (a visited set prevents cycles): balanced chains
  otherwise cut the costliest cell off from cheap ones.
- χ is an estimate (real routes differ by some 10 %, mostly by their turns). `refine_by_routes`
  plans the cells with the single-vehicle planner and re-optimises on a route model fitted to
  those routes (lane pieces x overhead per lane + transit, as `_RouteModel`), then moves the cut
  between the longest route's cell and a neighbour, trying a few candidate cuts with real routes
  (chords, and lane-share cuts: along the lane grid with a step across one strip, so that two
  cells share that strip's lanes end to end where whole bands cannot balance them). A new split
  is kept only if its longest real route is shorter (and, for gains under 1 %, the routes no less
  even). Balancing moves then re-cut short routes' cells with longer neighbours the same way,
  kept if the lengths grow more even with no route longer than the longest and the range no
  wider. These local steps start from the best split planned, and also from the most promising
  one (the least half-way between its longest and mean route) if that is another, whose work
  balanced may beat the best one's. Unless the routes are then even to within 4 % (longest /
  mean), further rounds of both steps (`_settle`) follow from the better result, each with the
  model fitted to the current routes, more lane-share cuts (also in strips where a band cut
  would leave a piece in parts) and a rejected cut's second route left unplanned: balancing
  moves carry work along chains of cells a step at a time (a -> b, then b -> c) and the
  longest route's cell then sheds work to the cells they evened out. `plan_team` keeps the
  best split it planned: never worse than the initial one. Routes are planned once per cell
  and launch pose (vehicles launched together share them).

The initial cells may be the operator's (`initial`, drawn by hand as the thesis's were) and
pinned to their vehicles (`pinned`): a pinned cell keeps its anchor, the point of the drawn cell
farthest from its edges, through every re-cut, and is never reassigned.

Cells are single Polygons, exterior counter-clockwise. A cell may enclose holes of the field or be
notched by holes that a cut passed through. Everything is deterministic: searches are seeded by
nothing but the geometry, ties go to the lower index, and the route-based step is bounded by
counts of planned routes, not by time (an explicit time budget is the only exception).
"""

from __future__ import annotations

import itertools
import math
import time
from collections import deque
from collections.abc import Iterable, Sequence
from concurrent.futures import BrokenExecutor, Executor, Future
from contextlib import AbstractContextManager
from dataclasses import dataclass, field, replace

import numpy as np
import shapely
import visilibity as vis
from shapely.geometry import LineString, Point, Polygon
from shapely.geometry.polygon import orient
from shapely.ops import polylabel

from planner.altitude import edges_min_altitude, min_altitude, ring_edges
from planner.coverage import union_cells
from planner.errors import PlanningError
from planner.path import Pose, path_length
from planner.plan import PlanOptions, plan_coverage
from planner.progress import report, within
from planner.route import Route
from planner.tolerance import ANGLE_EPS, AREA_EPS, EPS, LENGTH_EPS
from planner.workers import workers

SEARCHES = ("dfs", "bfs")
# A pair's larger χ must fall by more than this (1 mm of estimated flight) for a cut to count:
# smaller changes are rounding noise, and the strict decrease is what makes the search terminate.
_GAIN = 1e3 * LENGTH_EPS
# ... and by more than this fraction of it: χ estimates a route to some 10 %, so changes of
# 0.3 % are noise, and chasing them costs many steps (pairwise balancing converges
# geometrically along a chain of cells).
_REL_GAIN = 3e-3
# Cut endpoints this close to a ring vertex are that vertex (no sliver edges).
_SNAP = 1e3 * LENGTH_EPS
# Boundaries closer than this are shared (cut ends inserted on one side only leave T-junctions
# whose rounding is far below it).
_TOUCH = 10.0 * LENGTH_EPS
# Cells sharing less boundary than this (m) are not neighbours: they touch at a point.
_MIN_SHARED = 1e-2
# The visibility observer sits this far inside the union from the cut's endpoint: visilibity is
# unreliable for an observer exactly on the boundary (as in planner.decompose).
_NUDGE = 10.0 * EPS
# A visibility-polygon edge lies on a ring edge when both its ends are this close to its line.
_ON_EDGE = 10.0 * LENGTH_EPS
# Golden-section steps refining the best sampled cut (the bracket shrinks to 0.618^12 ~ 0.3 % of
# two sample spacings: decimetres on a field).
_GOLDEN_STEPS = 12
# Samples of the families of chords along and across the lanes (before golden-section steps).
_PARALLEL_SAMPLES = 32
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
# Offsets tried per initial cut: four per lane across the piece, within these bounds.
_GRID_MIN, _GRID_MAX = 64, 400
# Bisection steps placing an initial cut at its area share.
_BISECT_STEPS = 40
# An initial cut along the lanes may miss its area share by this fraction before the cut across
# the lanes is also tried.
_SHARE_SLACK = 1e-3
# Re-optimisation steps (accepted cuts) per cell at most: strict decrease already guarantees
# termination, this bounds the time on pathological inputs.
_STEPS_PER_CELL = 60
# Brute-force assignment up to this many vehicles (8! = 40320 permutations).
_BRUTE_FORCE_MAX = 8
# Rounds of route-model re-optimisation in the route-based refinement.
_REFINE_ROUNDS = 2
# Then the local step: candidate cuts per pair evaluated with real routes, and at most this
# many new routes planned for it in all (a count, not a time: the result stays deterministic).
_POLISH_TRIES = 2
_POLISH_PLANS = 8
# Then balancing moves narrowing the range of route lengths: at most this many new routes.
_EVEN_PLANS = 6
# Then further rounds of both (`_settle`): at most this many new routes, the balancing moves of a
# round at most _SETTLE_EVEN_PLANS, with this many lane-share cuts per pair; rounds stop once
# the longest route is within _EVEN_ENOUGH of the mean (it could gain no more than that).
_SETTLE_PLANS = 45
_SETTLE_EVEN_PLANS = 12
_SETTLE_SHARES = 3
_EVEN_ENOUGH = 0.04
# Positions sampled along the lanes for the step of a lane-share cut.
_SHARE_SAMPLES = 16
# Worker processes planning cell routes side by side, at most (and no more than the cores).
_WORKERS = 4
# Candidate cuts leaving areas within this fraction of the pair's to cell i are one candidate.
_DISTINCT = 2e-3
# A shorter longest route by less than this fraction is within the tour heuristic's own noise:
# such a split is taken only if it is also no less even.
_MEANINGFUL = 0.01
# A cut's pieces make up the ground cut to this fraction (rounding: at most 5e-9 over the team
# tests); more, and an overlay lost or made ground.
_CONSERVED = 1e-6


def _gain(cost: float) -> float:
    """How much a cost must fall for a change to count."""
    return max(_GAIN, _REL_GAIN * abs(cost))


@dataclass(frozen=True)
class ChiTerms:
    """The three terms of χ (Definition 5.2.1) for one cell and one launch point."""

    f1: float  # twice the distance from the launch point to the cell (m)
    f2: float  # (area - A_uncovered^max) / r: the straight-segment estimate (m)
    f3: float  # 2π per inward offset contour (rad; the thesis's 360°)

    def value(self, c1: float = 1.0, c2: float = 0.0) -> float:
        """c1 (F1 + F2) + c2 F3."""
        return c1 * (self.f1 + self.f2) + c2 * self.f3


@dataclass(frozen=True)
class TeamSplit:
    """One cell per vehicle (cells[i] is vehicle i's) with χ; the same for the initial split."""

    cells: tuple[Polygon, ...]
    chi: tuple[float, ...]
    initial_cells: tuple[Polygon, ...]
    initial_chi: tuple[float, ...]


@dataclass(frozen=True)
class TeamPlan:
    """Cells and routes per vehicle with the team's figures, and the initial split's figures."""

    cells: tuple[Polygon, ...]
    routes: tuple[Route, ...]
    chi: tuple[float, ...]
    initial: dict
    max_chi: float
    range_chi: float
    makespan_m: float  # longest route.total_length
    balance: float  # longest / mean route length
    range_m: float  # longest - shortest route length
    metrics: dict = field(default_factory=dict, compare=False)

    @property
    def lengths(self) -> tuple[float, ...]:
        """Route lengths (m) per vehicle."""
        return tuple(r.total_length for r in self.routes)


# --- χ -------------------------------------------------------------------------------------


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


# --- assignment ----------------------------------------------------------------------------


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


# --- cutting polygons by chords ------------------------------------------------------------


def _ring(ring) -> np.ndarray:
    """Coordinates of a closed ring without the repeated point and repeated vertices, (n, 2)."""
    xy = np.asarray(ring.coords, dtype=float)[:-1, :2]
    step = np.hypot(*(np.roll(xy, -1, axis=0) - xy).T)
    return xy[step > LENGTH_EPS]


def _shoelace(xy: np.ndarray) -> float:
    """Signed area of the ring through `xy` (positive counter-clockwise)."""
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _despike(xy: np.ndarray) -> np.ndarray:
    """The ring `xy` without repeated points and spikes: edges doubling back within _SNAP.

    Projected fields have "straight" edges off by about 1e-4 m, so two cuts ending on one such
    edge can leave a needle a tenth of a millimetre wide and hundreds of metres long.
    """
    xy = np.asarray(xy, dtype=float)
    while len(xy) >= 3:
        step = np.hypot(*(np.roll(xy, -1, axis=0) - xy).T)
        if (step <= LENGTH_EPS).any():
            xy = xy[step > LENGTH_EPS]
            continue
        e_in = xy - np.roll(xy, 1, axis=0)
        e_out = np.roll(xy, -1, axis=0) - xy
        cross = np.abs(e_in[:, 0] * e_out[:, 1] - e_in[:, 1] * e_out[:, 0])
        dot = (e_in * e_out).sum(axis=1)
        l_in, l_out = np.hypot(*e_in.T), np.hypot(*e_out.T)
        # a tip: the edges turn back, and the shorter one's far end lies within _SNAP of the
        # longer one's line (cross / longer = that distance)
        tip = (dot < 0.0) & (cross <= _SNAP * np.maximum(l_in, l_out))
        if not tip.any():
            break
        xy = xy[~tip]
    return xy


def _clean(poly: Polygon) -> Polygon | None:
    """`poly` oriented, its rings despiked and slivers of holes dropped; None if degenerate
    (invalid, empty or pinched) or if cleaning would change its area by more than needles do."""
    shell = _despike(np.asarray(poly.exterior.coords)[:-1, :2])
    if len(shell) < 3:
        return None
    holes = []
    for ring in poly.interiors:
        h = _despike(np.asarray(ring.coords)[:-1, :2])
        # rounding leaves slits between cells (mean width under _SNAP): not holes of the field
        if len(h) >= 3 and Polygon(h).area > max(AREA_EPS, _SNAP * shapely.length(ring)):
            holes.append(h)
    out = orient(Polygon(shell, holes), 1.0)
    if not out.is_valid or out.area <= AREA_EPS:
        return None
    # Needles and slits are under _SNAP wide: what they take is at most _SNAP times the rings'
    # length. More means the despiking cascaded into real area (a thin sharp corner): refuse.
    if abs(out.area - poly.area) > _SNAP * poly.length + AREA_EPS:
        return None
    # A neck narrower than this (a chord clipping a hole's corner) makes two cells of one.
    if shapely.minimum_clearance(out) < LENGTH_EPS:
        return None
    return out


class _Cutter:
    """A polygon cut in two by chords of its outline; its passable holes may be crossed.

    Holes in `obstacles` (other cells the polygon encloses) may not be crossed: chords must stay
    inside the polygon with them cut out. Field holes are filled in for the chord test, so a chord
    passes through them; a piece is the chord's side of the outline minus the holes it holds.
    """

    def __init__(self, poly: Polygon, obstacles: Sequence[int] = ()) -> None:
        self.poly = poly
        self.xy = _ring(poly.exterior)
        if _shoelace(self.xy) < 0.0:
            self.xy = self.xy[::-1].copy()
        n = len(self.xy)
        self.edges = np.roll(self.xy, -1, axis=0) - self.xy
        self.lengths = np.hypot(*self.edges.T)
        holes = [_ring(r) for r in poly.interiors]
        holes = [h if _shoelace(h) < 0.0 else h[::-1].copy() for h in holes]  # clockwise
        obstacle_set = set(obstacles)
        self.obstacle_rings = [h for i, h in enumerate(holes) if i in obstacle_set]
        self.hole_rings = [h for i, h in enumerate(holes) if i not in obstacle_set]
        self.obstacles = [Polygon(h) for h in self.obstacle_rings]
        self.holes = [Polygon(h) for h in self.hole_rings]
        for g in (*self.obstacles, *self.holes):
            shapely.prepare(g)
        self.filled = Polygon(self.xy, self.obstacle_rings)
        shapely.prepare(self.filled)
        self.outline = Polygon(self.xy)
        shapely.prepare(self.outline)
        self.n = n
        self._env: vis.Environment | None | bool = False

    def locate(self, pt: np.ndarray) -> float:
        """Ring position (edge index + fraction) of the ring point nearest to `pt`, snapped."""
        rel = pt[None, :] - self.xy
        ee = np.maximum(self.lengths**2, LENGTH_EPS**2)
        t = np.clip((rel * self.edges).sum(axis=1) / ee, 0.0, 1.0)
        gap = rel - t[:, None] * self.edges
        k = int(np.argmin((gap * gap).sum(axis=1)))
        return self.snap(k, float(t[k]))

    def snap(self, k: int, t: float) -> float:
        """Ring position of edge k at fraction t, moved onto a vertex within _SNAP."""
        if t * self.lengths[k] < _SNAP:
            return float(k)
        if (1.0 - t) * self.lengths[k] < _SNAP:
            return float((k + 1) % self.n)
        return k + t

    def point(self, pos: float) -> np.ndarray:
        """Coordinates of a ring position."""
        k = int(math.floor(pos)) % self.n
        t = pos - math.floor(pos)
        return self.xy[k] + t * self.edges[k]

    def _between(self, a: float, b: float) -> np.ndarray:
        """Ring vertices strictly after position a and before b, going counter-clockwise."""
        n = self.n
        span = (b - a) % n
        offs = (np.arange(n) - a) % n
        sel = np.flatnonzero((offs > 1e-12) & (offs < span - 1e-12))
        return sel[np.argsort(offs[sel])]

    def cut(self, a: float, b: float) -> tuple[Polygon, Polygon] | None:
        """The pieces on either side of the chord between ring positions a and b, or None.

        The first piece runs from a counter-clockwise to b (it lies right of the chord a -> b).
        None if the chord leaves the polygon, runs along its boundary, crosses an obstacle, or a
        piece comes out empty or in two parts.
        """
        pa, pb = self.point(a), self.point(b)
        d = pb - pa
        length = float(np.hypot(*d))
        if length <= _SNAP:
            return None
        inner = shapely.linestrings([pa + d * (_SNAP / length), pb - d * (_SNAP / length)])
        if not self.filled.contains(inner):
            return None
        rings = []
        for u, w in ((a, b), (b, a)):
            xy = np.vstack((self.point(u), self.xy[self._between(u, w)], self.point(w)))
            if len(xy) < 3:
                return None
            rings.append(xy)
        inside: list[list[np.ndarray]] = [[], []]
        crossing = []
        if self.obstacle_rings or self.hole_rings:
            chord = shapely.linestrings([pa, pb])
            first = Polygon(rings[0])
            shapely.prepare(first)
            for ring in self.obstacle_rings:
                inside[0 if shapely.contains_xy(first, *ring[0]) else 1].append(ring)
            for ring, hole in zip(self.hole_rings, self.holes, strict=True):
                if hole.intersects(chord):
                    crossing.append(hole)
                else:
                    inside[0 if shapely.contains_xy(first, *ring[0]) else 1].append(ring)
        pieces = []
        for side in (0, 1):
            piece = Polygon(rings[side], inside[side])
            if crossing:
                if not piece.is_valid:
                    return None
                try:
                    piece = piece.difference(shapely.union_all(crossing))
                except shapely.errors.GEOSException:
                    return None
                if not isinstance(piece, Polygon):
                    parts = [g for g in shapely.get_parts(piece) if g.area > AREA_EPS]
                    if len(parts) != 1:
                        return None
                    piece = parts[0]
                piece = orient(piece, 1.0)
                piece = _clean(piece)
                if piece is None:
                    return None
            # The chord lies inside, so both rings run counter-clockwise: no orientation check.
            if piece.is_empty or piece.area <= AREA_EPS:
                return None
            pieces.append(piece)
        if not _conserves(pieces[0].area + pieces[1].area, self.poly.area):
            return None  # an overlay lost or made ground (libgeos/geos#1344)
        return pieces[0], pieces[1]

    def line_chords(self, normal: np.ndarray, t: float) -> list[tuple[float, float, np.ndarray]]:
        """Chords of the outline on the line {x . normal = t}: (a, b, midpoint), a -> b
        oriented so that the first piece of `cut(a, b)` is the one on the -normal side."""
        lane = np.array([-normal[1], normal[0]])
        reach = float(np.abs(self.xy @ lane).max()) + 1.0
        base = normal * t
        line = LineString([base - reach * lane, base + reach * lane])
        out = []
        for g in shapely.get_parts(self.outline.intersection(line)):
            if not isinstance(g, LineString) or g.length <= _SNAP:
                continue
            xy = np.asarray(g.coords, dtype=float)
            mid = 0.5 * (xy[0] + xy[-1])
            if not self.outline.contains(Point(*mid)):
                continue  # along the boundary
            a, b = self.locate(xy[0]), self.locate(xy[-1])
            d = xy[-1] - xy[0]
            if d[1] * normal[0] - d[0] * normal[1] > 0.0:
                a, b = b, a
            out.append((a, b, mid))
        return out

    def env(self) -> vis.Environment | None:
        """The visilibity environment (outline and obstacles), or None if it rejects them."""
        if self._env is False:
            rings = [_drop_straight(self.xy)] + [_drop_straight(h) for h in self.obstacle_rings]
            # visilibity prints to stdout about rings it finds not simple: keep it from seeing
            # rings that nearly touch themselves (the chord check then does without it).
            if shapely.minimum_clearance(self.filled) < 100.0 * EPS:
                self._env = None
                return None
            env = vis.Environment(
                [vis.Polygon([vis.Point(float(x), float(y)) for x, y in r]) for r in rings]
            )
            self._env = env if env.is_valid(EPS) else None
        return self._env  # type: ignore[return-value]

    def cut_space(self, a: float) -> list[tuple[int, float, float]]:
        """Pieces (edge, t0, t1) of the outline visible from ring position a (Algorithm 7, 4).

        Edges at a are left out (a chord along them cuts nothing). Falls back to every other
        edge in full when visilibity cannot be used; `cut` checks each chord anyway.
        """
        n = self.n
        ka = int(math.floor(a))
        at_vertex = a == ka
        skip = {ka, (ka - 1) % n} if at_vertex else {ka}
        everything = [(k, 0.0, 1.0) for k in range(n) if k not in skip]
        env = self.env()
        if env is None:
            return everything
        observer = self.point(a) + _NUDGE * self._inward(a)
        if not self.filled.contains(Point(*observer)):
            return everything
        try:
            vp = vis.Visibility_Polygon(vis.Point(*map(float, observer)), env, EPS)
        except Exception:  # visilibity raises bare C++ errors on degenerate input
            return everything
        m = vp.n()
        if m < 3:
            return everything
        p = np.array([(vp[i].x(), vp[i].y()) for i in range(m)])
        q = np.roll(p, -1, axis=0)
        e = self.edges
        ee = np.maximum(self.lengths**2, LENGTH_EPS**2)
        length = np.maximum(self.lengths, LENGTH_EPS)

        def off_line(pts: np.ndarray) -> np.ndarray:
            rel = pts[:, None, :] - self.xy[None, :, :]
            return np.abs(rel[..., 0] * e[:, 1] - rel[..., 1] * e[:, 0]) / length

        on = (off_line(p) < _ON_EDGE) & (off_line(q) < _ON_EDGE)
        tp = ((p[:, None, :] - self.xy[None]) * e[None]).sum(axis=2) / ee
        tq = ((q[:, None, :] - self.xy[None]) * e[None]).sum(axis=2) / ee
        lo = np.clip(np.minimum(tp, tq), 0.0, 1.0)
        hi = np.clip(np.maximum(tp, tq), 0.0, 1.0)
        on &= (hi - lo) * self.lengths[None, :] > LENGTH_EPS
        out = []
        for i, k in zip(*np.nonzero(on), strict=True):
            if int(k) not in skip:
                out.append((int(k), float(lo[i, k]), float(hi[i, k])))
        out.sort()
        return out or everything

    def _inward(self, a: float) -> np.ndarray:
        """Unit vector into the polygon at ring position a (the angle bisector at a vertex)."""
        k = int(math.floor(a))
        e = self.edges[k] / max(self.lengths[k], LENGTH_EPS)
        if a != k:
            return np.array([-e[1], e[0]])
        prev = self.edges[(k - 1) % self.n]
        d_next, d_prev = e, -prev / max(float(np.hypot(*prev)), LENGTH_EPS)
        # The interior at a vertex of a CCW ring spans from the next edge CCW to the previous.
        phi = math.atan2(
            d_next[0] * d_prev[1] - d_next[1] * d_prev[0],
            d_next[0] * d_prev[0] + d_next[1] * d_prev[1],
        ) % (2.0 * math.pi)
        base = math.atan2(d_next[1], d_next[0]) + phi / 2.0
        return np.array([math.cos(base), math.sin(base)])


def _conserves(area: float, whole: float) -> bool:
    """Whether pieces of `area` in all make up ground of area `whole` (to rounding)."""
    return abs(area - whole) <= _CONSERVED * whole + AREA_EPS


def _drop_straight(xy: np.ndarray) -> np.ndarray:
    """The ring without straight-through vertices (visilibity's simplicity test rejects them)."""
    e_in = xy - np.roll(xy, 1, axis=0)
    e_out = np.roll(xy, -1, axis=0) - xy
    cross = e_in[:, 0] * e_out[:, 1] - e_in[:, 1] * e_out[:, 0]
    scale = np.hypot(*e_in.T) * np.hypot(*e_out.T) * ANGLE_EPS
    keep = np.abs(cross) > scale
    return xy[keep] if keep.sum() >= 3 else xy


# --- initial split -------------------------------------------------------------------------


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


# --- pairwise re-optimisation (Algorithms 4-7) ---------------------------------------------


class _Objective:
    """Cost of a cell for vehicle i: χ (the thesis's cost)."""

    def __init__(
        self,
        starts: Sequence[tuple[float, float]],
        spacing: float,
        c1: float,
        c2: float,
        theta: float | None = None,
        anchors: Sequence[Point] | None = None,
    ) -> None:
        self.starts = [(float(x), float(y)) for x, y in starts]
        self.points = [Point(x, y) for x, y in self.starts]
        # pinned cells (`anchors`): vehicle i's cell always holds anchors[i], so no re-cut
        # hands a vehicle's cell to the other vehicle of the pair
        self.anchors = None if anchors is None else list(anchors)
        # the field's minimum-altitude direction: chords parallel to its lanes are tried too
        self.theta = theta
        self.r = 0.5 * spacing
        self.c1, self.c2 = c1, c2
        # χ is smooth between its jumps: the best sample is worth refining
        self.refine_steps = _GOLDEN_STEPS

    def shape(self, cell: Polygon) -> tuple:
        """What the cost needs of the cell alone (the same for every vehicle)."""
        return _shape_terms(cell, self.r, self.c2 != 0.0)

    def cost(self, i: int, cell: Polygon, shape: tuple | None = None) -> float:
        """Cost of `cell` for vehicle i."""
        f2, f3 = shape if shape is not None else self.shape(cell)
        return self.c1 * (_f1(cell, self.points[i]) + f2) + self.c2 * f3

    def chords(self, cutter: _Cutter) -> list[tuple[float, float]]:
        """Cuts to try besides Algorithm 7's (none: the thesis's search)."""
        return []

    def keeps(self, i: int, ci: Polygon, j: int, cj: Polygon) -> bool:
        """Whether cells ci, cj may go to vehicles i, j: each holds its anchor, if pinned."""
        a = self.anchors
        return a is None or (ci.intersects(a[i]) and cj.intersects(a[j]))


class _Team:
    """Cells per vehicle and their costs, re-optimised pairwise (Algorithms 4-7)."""

    def __init__(
        self,
        area: Polygon,
        cells: Sequence[Polygon],
        objective: _Objective,
        k_samples: int,
        deadline: float | None = None,
        loose_shares: bool = False,
    ) -> None:
        self.area = area
        shapely.prepare(self.area)
        self.cells = list(cells)
        self.objective = objective
        self.k = k_samples
        self.deadline = deadline
        self.version = [0] * len(self.cells)
        self.cost = [objective.cost(i, c) for i, c in enumerate(self.cells)]
        self._failed: set[tuple[int, int, int, int]] = set()
        self._shared: dict[tuple[int, int, int, int], object] = {}
        self.accepted = 0
        # lane-share cuts also in strips whose bounding band cuts leave a piece in parts
        self.loose_shares = loose_shares

    def out_of_time(self) -> bool:
        return self.deadline is not None and time.perf_counter() > self.deadline

    def shared(self, i: int, j: int):
        """The boundary cells i and j share (merged lines), or None if under _MIN_SHARED."""
        a, b = min(i, j), max(i, j)
        key = (a, b, self.version[a], self.version[b])
        if key not in self._shared:
            ca, cb = self.cells[a], self.cells[b]
            got = None
            if ca.distance(cb) <= _TOUCH:
                near = ca.boundary.intersection(cb.buffer(_TOUCH, quad_segs=2))
                lines = [g for g in shapely.get_parts(near) if g.geom_type == "LineString"]
                if sum(g.length for g in lines) > _MIN_SHARED:
                    got = shapely.line_merge(shapely.multilinestrings(lines))
            self._shared[key] = got
        return self._shared[key]

    def neighbours(self, i: int) -> list[int]:
        """Cells sharing boundary with cell i, cheapest first (ties by index)."""
        found = [j for j in range(len(self.cells)) if j != i and self.shared(i, j) is not None]
        return sorted(found, key=lambda j: (self.cost[j], j))

    def run(self, search: str) -> int:
        """Algorithm 4: re-optimise from the costliest cell until nothing changes; steps made."""
        max_steps = _STEPS_PER_CELL * len(self.cells)
        steps = 0
        while steps < max_steps and not self.out_of_time():
            top = max(range(len(self.cells)), key=lambda i: (self.cost[i], -i))
            changed = self._dfs(top, set()) if search == "dfs" else self._bfs(top)
            if not changed:
                break
            steps += 1
        return steps

    def _dfs(self, i: int, seen: set[int]) -> bool:
        """Algorithm 5, going on to the next neighbour when a branch fails.

        The thesis descends into cheaper neighbours only; we also descend into neighbours of
        (nearly) equal cost (the visited set prevents cycles), because pairwise balancing leaves
        chains of equal costs that would otherwise cut the costliest cell off from cheap ones.
        """
        seen.add(i)
        for j in self.neighbours(i):
            if self.out_of_time():
                return False
            if j in seen or self.cost[j] > self.cost[i] + _gain(self.cost[i]):
                continue
            if (self.cost[j] < self.cost[i] and self.try_pair(i, j)) or self._dfs(j, seen):
                return True
        return False

    def _bfs(self, i: int) -> bool:
        """Algorithm 6: all cheaper neighbours of a level before the next level (as `_dfs`)."""
        queue = deque([i])
        seen = {i}
        while queue:
            v = queue.popleft()
            for j in self.neighbours(v):
                if self.out_of_time():
                    return False
                if j in seen or self.cost[j] > self.cost[v] + _gain(self.cost[v]):
                    continue
                if self.cost[j] < self.cost[v] and self.try_pair(v, j):
                    return True
                seen.add(j)
                queue.append(j)
        return False

    def _union(self, i: int, j: int) -> tuple[Polygon, list[int]] | None:
        """The union of cells i and j (one polygon) and the indices of its holes that are
        other cells (obstacles), or None."""
        a, b = self.cells[i], self.cells[j]
        u = shapely.union(a, b)
        parts = [g for g in shapely.get_parts(u) if g.area > AREA_EPS]
        if len(parts) > 1 or not _conserves(u.area, a.area + b.area):
            # Cut ends inserted on one side of a shared edge leave T-junctions whose rounding
            # can keep the two cells apart by a hair: unite them on a 1 µm grid instead. Also
            # where the floating overlay lost ground (libgeos/geos#1344 dropped a whole cell:
            # its neighbour alone was then re-cut as the pair, and the field lost the cell).
            u = shapely.union(a, b, grid_size=LENGTH_EPS)
            parts = [g for g in shapely.get_parts(u) if g.area > AREA_EPS]
        if len(parts) != 1 or not _conserves(parts[0].area, a.area + b.area):
            return None
        # Rounding at T-junctions can leave specks of holes between the two cells (filled) and
        # spikes where their shared edge meets the outline (cut off).
        u = _clean(parts[0])
        if u is None:
            return None
        obstacles = [
            h
            for h, ring in enumerate(u.interiors)
            if self.area.intersection(Polygon(ring)).area > AREA_EPS
        ]
        return u, obstacles

    def try_pair(self, i: int, j: int) -> bool:
        """Algorithm 7: re-cut cells i and j if that lowers their larger cost; whether it did."""
        key = (i, j, self.version[i], self.version[j])
        if key in self._failed:
            return False
        found = self._best_cut(i, j)
        if found is None:
            self._failed.add(key)
            return False
        ci, cj, _, _ = found
        ci, cj = _clean(ci), _clean(cj)
        if ci is None or cj is None:
            self._failed.add(key)
            return False
        cost_i, cost_j = self.objective.cost(i, ci), self.objective.cost(j, cj)
        if max(cost_i, cost_j) >= max(self.cost[i], self.cost[j]):
            self._failed.add(key)
            return False
        self.cells[i], self.cells[j] = ci, cj
        self.cost[i], self.cost[j] = cost_i, cost_j
        self.version[i] += 1
        self.version[j] += 1
        self.accepted += 1
        return True

    def candidates(self, i: int, j: int, m: int) -> list[tuple[Polygon, Polygon]]:
        """The m best distinct re-cuts of cells i and j by the objective (pieces for i, j)."""
        found: list[tuple] = []
        self._best_cut(i, j, found)
        found.sort(key=lambda g: (g[0], g[3] + g[4]))
        total = self.cells[i].area + self.cells[j].area
        out: list[tuple[Polygon, Polygon]] = []
        kept: list[float] = []
        for _, ci, cj, _, _ in found:
            # cuts leaving (nearly) the same area to cell i are the same candidate
            if any(abs(ci.area - a) < _DISTINCT * total for a in kept):
                continue
            ci, cj = _clean(ci), _clean(cj)
            if ci is None or cj is None:
                continue
            kept.append(ci.area)
            out.append((ci, cj))
            if len(out) == m:
                break
        return out

    def recuts(self, i: int, j: int, m: int, shares: int = 1) -> list[tuple[Polygon, Polygon]]:
        """The m best distinct re-cuts of cells i and j and their `shares` best lane-share
        cuts, leaving out those that keep (nearly) the current cut."""
        total = self.cells[i].area + self.cells[j].area
        return [
            (ci, cj)
            for ci, cj in self.candidates(i, j, m) + self.shares(i, j, shares)
            if abs(ci.area - self.cells[i].area) >= _DISTINCT * total
        ]

    def shares(self, i: int, j: int, m: int) -> list[tuple[Polygon, Polygon]]:
        """The m best distinct lane-share cuts of cells i and j by the objective (pieces for i, j).

        A lane-share cut runs along a line of the lane grid (flush with the union's extreme, as
        the sweep places lanes), steps across one strip and goes on along the next grid line: the
        two cells share that strip's lanes end to end, where whole bands cannot balance them.
        The strip is where the costs of the two bands either side cross over.
        """
        merged = self._union(i, j)
        theta = getattr(self.objective, "theta", None)
        spacing = 2.0 * self.objective.r
        if merged is None or theta is None:
            return []
        union = merged[0]
        obj = self.objective
        normal = np.array([math.cos(theta), math.sin(theta)])
        along = np.array([-normal[1], normal[0]])
        xy = np.asarray(union.exterior.coords, dtype=float)[:, :2]
        proj, run = xy @ normal, xy @ along
        lo, hi = float(proj.min()), float(proj.max())
        a_lo, a_hi = float(run.min()), float(run.max())
        reach = float(np.abs(xy).max()) * 4.0 + 1.0
        lines = lo + spacing * np.arange(1, math.ceil((hi - lo) / spacing - 1e-9))
        if len(lines) < 1:
            return []
        shapely.prepare(union)

        def split(region: np.ndarray) -> tuple[Polygon, Polygon] | None:
            """union within the staircase region (a, b frame) and the rest; None unless whole."""
            inner = Polygon(region[:, :1] * along + region[:, 1:] * normal)
            box = np.array([(-reach, -reach), (reach, -reach), (reach, reach), (-reach, reach)])
            outer = Polygon(box[:, :1] * along + box[:, 1:] * normal, [inner.exterior.coords])
            pieces = []
            for g in (union.intersection(inner), union.intersection(outer)):
                parts = [q for q in shapely.get_parts(g) if q.area > AREA_EPS]
                if len(parts) != 1 or not isinstance(parts[0], Polygon):
                    return None
                piece = _clean(orient(parts[0], 1.0))
                if piece is None:
                    return None
                pieces.append(piece)
            if not _conserves(pieces[0].area + pieces[1].area, union.area):
                return None  # an overlay lost or made ground (libgeos/geos#1344)
            return pieces[0], pieces[1]

        def stair(t0: float, t1: float, x: float, left: bool) -> np.ndarray:
            """The region below grid line t0 and, in the strip up to t1, left (right) of x."""
            if left:
                pts = [(-reach, -reach), (reach, -reach), (reach, t0), (x, t0), (x, t1)]
                return np.array([*pts, (-reach, t1)])
            pts = [(-reach, -reach), (reach, -reach), (reach, t1), (x, t1), (x, t0)]
            return np.array([*pts, (-reach, t0)])

        def costs(pieces: tuple[Polygon, Polygon]) -> list[tuple[float, float, Polygon, Polygon]]:
            """(cost for i, cost for j, cell i, cell j) with the lower piece going to i, to j."""
            p0, p1 = pieces
            s0, s1 = obj.shape(p0), obj.shape(p1)
            return [
                (obj.cost(i, p0, s0), obj.cost(j, p1, s1), p0, p1),
                (obj.cost(i, p1, s1), obj.cost(j, p0, s0), p1, p0),
            ]

        # differences (cost i - cost j) of the whole-band cuts, for either side going to i
        bands = []
        for t in lines.tolist():
            pieces = split(stair(t, t, 0.0, True))
            bands.append(None if pieces is None else [c[0] - c[1] for c in costs(pieces)])
        found = []
        samples = min(self.k, _SHARE_SAMPLES)
        for k in range(-1, len(lines)):
            t0 = lo if k < 0 else float(lines[k])
            t1 = hi if k + 1 >= len(lines) else float(lines[k + 1])
            # the band cuts either side of the strip, an empty or whole piece at the extremes
            d0 = bands[k] if k >= 0 else [-math.inf, math.inf]
            d1 = bands[k + 1] if k + 1 < len(lines) else [math.inf, -math.inf]
            if (d0 is None or d1 is None) and not self.loose_shares:
                continue
            for side in (0, 1):
                if d0 is not None and d1 is not None and d0[side] * d1[side] > 0.0:
                    continue  # the costs do not cross over in this strip
                for x in (a_lo + (np.arange(samples) + 0.5) / samples * (a_hi - a_lo)).tolist():
                    for left in (True, False):
                        pieces = split(stair(t0, t1, x, left))
                        if pieces is None:
                            continue
                        cost_i, cost_j, ci, cj = costs(pieces)[side]
                        if obj.keeps(i, ci, j, cj):
                            found.append((max(cost_i, cost_j), cost_i + cost_j, ci, cj))
        found.sort(key=lambda g: g[:2])
        total = self.cells[i].area + self.cells[j].area
        out: list[tuple[Polygon, Polygon]] = []
        for _, _, ci, cj in found:
            if all(abs(ci.area - c.area) >= _DISTINCT * total for c, _ in out):
                out.append((ci, cj))
            if len(out) == m:
                break
        return out

    def _best_cut(
        self, i: int, j: int, collect: list | None = None
    ) -> tuple[Polygon, Polygon, float, float] | None:
        shared = self.shared(i, j)
        merged = self._union(i, j)
        if shared is None or merged is None:
            return None
        union, obstacles = merged
        cutter = _Cutter(union, obstacles)
        outline = LineString(np.vstack((cutter.xy, cutter.xy[:1])))
        ends = []
        for g in shapely.get_parts(shared):
            xy = np.asarray(g.coords, dtype=float)
            if np.hypot(*(xy[0] - xy[-1])) <= _TOUCH:
                continue  # a closed loop has no ends
            for p in (xy[0], xy[-1]):
                if outline.distance(Point(*p)) <= 10.0 * _TOUCH:
                    pos = cutter.locate(p)
                    if pos not in ends:
                        ends.append(pos)
        if not ends:
            return None
        current = max(self.cost[i], self.cost[j])
        best: tuple[float, Polygon, Polygon, float, float] | None = None

        def evaluate(a: float, b: float) -> tuple[float, Polygon, Polygon, float, float] | None:
            pieces = cutter.cut(a, b)
            if pieces is None:
                return None
            p0, p1 = pieces
            obj = self.objective
            s0, s1 = obj.shape(p0), obj.shape(p1)
            opts = []
            for ci, cj, si, sj in ((p0, p1, s0, s1), (p1, p0, s1, s0)):
                if not obj.keeps(i, ci, j, cj):
                    continue
                cost_i, cost_j = obj.cost(i, ci, si), obj.cost(j, cj, sj)
                opts.append((max(cost_i, cost_j), cost_i + cost_j, ci, cj, cost_i, cost_j))
            if not opts:
                return None
            m, _, ci, cj, cost_i, cost_j = min(opts, key=lambda o: o[:2])
            if collect is not None:
                collect.append((m, ci, cj, cost_i, cost_j))
            return m, ci, cj, cost_i, cost_j

        obj = self.objective
        found = []
        for a in ends:
            space = cutter.cut_space(a)
            lengths = np.array([(t1 - t0) * cutter.lengths[k] for k, t0, t1 in space])
            total = float(lengths.sum())
            if total <= LENGTH_EPS:
                continue
            cum = np.concatenate(([0.0], np.cumsum(lengths)))

            def at(s: float, a=a, space=space, cum=cum, lengths=lengths) -> list:
                """The chord from a to the cut-space point at arc length s."""
                idx = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(space) - 1))
                k, t0, t1 = space[idx]
                frac = (s - cum[idx]) / lengths[idx] if lengths[idx] > 0 else 0.0
                return [(a, cutter.snap(k, t0 + float(np.clip(frac, 0.0, 1.0)) * (t1 - t0)))]

            found.append(_search(at, 0.0, total, self.k, obj.refine_steps, evaluate))
        if obj.theta is not None:
            # Beyond the thesis: chords parallel to the field's lanes across the merged pair
            # (bands of lanes either side; the endpoint rotations reach such a translated cut
            # only by zig-zagging), and chords across the lanes (halves of the same lanes,
            # where a few long lanes cannot be shared out in whole bands).
            for phi in (obj.theta, obj.theta + 0.5 * math.pi):
                normal = np.array([math.cos(phi), math.sin(phi)])
                proj = cutter.xy @ normal

                def across(t: float, normal=normal) -> list:
                    return [(a, b) for a, b, _ in cutter.line_chords(normal, t)]

                found.append(
                    _search(
                        across,
                        float(proj.min()),
                        float(proj.max()),
                        min(self.k, _PARALLEL_SAMPLES),
                        obj.refine_steps,
                        evaluate,
                    )
                )
        for a, b in obj.chords(cutter):
            found.append(evaluate(a, b))
        for got in found:
            if got is not None and (best is None or got[0] < best[0]):
                best = got
        if best is None or best[0] >= current - _gain(current):
            return None
        _, ci, cj, cost_i, cost_j = best
        return ci, cj, cost_i, cost_j


def _search(chords_at, lo: float, hi: float, k: int, steps: int, evaluate):
    """Best evaluated cut of a one-parameter family: k samples, then golden-section steps.

    `chords_at(x)` gives the cuts (ring position pairs) at parameter x in [lo, hi]; the family's
    value at x is its best cut's. Returns evaluate's tuple for the best cut found, or None.
    """
    best = None

    def value(x: float):
        nonlocal best
        top = None
        for a, b in chords_at(x):
            got = evaluate(a, b)
            if got is not None and (top is None or got[0] < top[0]):
                top = got
        if top is not None and (best is None or top[0] < best[0]):
            best = top
        return math.inf if top is None else top[0]

    xs = lo + (np.arange(k) + 0.5) / k * (hi - lo)
    scores = [value(x) for x in xs.tolist()]
    i = int(np.argmin(scores))
    if steps == 0 or not math.isfinite(scores[i]):
        return best
    # Golden-section search around the best sample (two sample spacings wide).
    a = float(xs[i - 1]) if i > 0 else lo
    b = float(xs[i + 1]) if i + 1 < k else hi
    x1, x2 = b - _GOLDEN * (b - a), a + _GOLDEN * (b - a)
    f1, f2 = value(x1), value(x2)
    for _ in range(steps):
        if f1 <= f2:
            b, x2, f2 = x2, x1, f1
            x1 = b - _GOLDEN * (b - a)
            f1 = value(x1)
        else:
            a, x1, f1 = x1, x2, f2
            x2 = a + _GOLDEN * (b - a)
            f2 = value(x2)
    return best


def _check_search(search: str, k_samples: int) -> None:
    if search not in SEARCHES:
        raise PlanningError(f"unknown search '{search}' (expected {', '.join(SEARCHES)})")
    if k_samples < 1:
        raise PlanningError(f"k_samples must be at least 1, got {k_samples}")


def _chis(
    cells: Sequence[Polygon], starts: Sequence[tuple[float, float]], spacing: float, c1, c2
) -> tuple[float, ...]:
    obj = _Objective(starts, spacing, c1, c2)
    return tuple(obj.cost(i, c) for i, c in enumerate(cells))


def _check_partition(area: Polygon, cells: Sequence[Polygon], n: int) -> tuple[Polygon, ...]:
    """`cells` (n Polygons) oriented, if they partition `area` within 0.01 % of its area."""
    if len(cells) != n:
        raise PlanningError(f"{len(cells)} initial cells for {n} vehicles")
    out = []
    for i, c in enumerate(cells):
        if not isinstance(c, Polygon) or c.is_empty or not c.is_valid:
            raise PlanningError(f"initial cell {i} is not a valid Polygon")
        out.append(orient(c, 1.0))
    gap = union_cells(out).symmetric_difference(area).area
    overlap = sum(c.area for c in out) - area.area
    if gap > 1e-4 * area.area or abs(overlap) > 1e-4 * area.area:
        raise PlanningError("the initial cells do not partition the area (gap or overlap)")
    return tuple(out)


def team_split(
    area: Polygon,
    starts: Sequence[tuple[float, float]],
    spacing: float,
    *,
    c1: float = 1.0,
    c2: float = 0.0,
    k_samples: int = 100,
    search: str = "dfs",
    reopt: bool = True,
    time_budget_s: float | None = None,
    initial: Sequence[Polygon] | None = None,
    pinned: bool = False,
) -> TeamSplit:
    """One cell per launch point minimising the largest χ (Algorithms 4-7).

    `initial`: cells to start from instead of `initial_split` (e.g. drawn by hand, as in the
    thesis); they are assigned to the vehicles optimally all the same, unless `pinned`: then
    vehicle i starts from initial[i], and its cell keeps that one's `anchors` point through
    every re-cut (no step hands it the other vehicle's side).
    """
    _check_search(search, k_samples)
    _check_spacing(spacing)
    if not starts:
        raise PlanningError("a team needs at least one vehicle")
    if pinned and initial is None:
        raise PlanningError("pinned cells need the initial cells")
    t0 = time.perf_counter()
    area = _prepare(area)
    if initial is None:
        cells = initial_split(area, len(starts), spacing)
    else:
        cells = _check_partition(area, initial, len(starts))
    order = range(len(cells)) if pinned else assign(cells, starts, spacing, c1, c2)
    first = tuple(cells[k] for k in order)
    first_chi = _chis(first, starts, spacing, c1, c2)
    if not reopt or len(starts) == 1:
        return TeamSplit(first, first_chi, first, first_chi)
    deadline = None if time_budget_s is None else t0 + time_budget_s
    objective = _Objective(
        starts, spacing, c1, c2, min_altitude(area)[1], anchors(first) if pinned else None
    )
    final = _optimise(area, first, objective, k_samples, search, deadline, reassign=not pinned)
    return TeamSplit(final, _chis(final, starts, spacing, c1, c2), first, first_chi)


def anchors(cells: Sequence[Polygon]) -> list[Point]:
    """A point deep inside each cell (its pole of inaccessibility, to 1 % of its size): what a
    pinned cell keeps wherever its re-cuts move its edges."""
    out = []
    for c in cells:
        minx, miny, maxx, maxy = c.bounds
        out.append(polylabel(c, 0.01 * min(maxx - minx, maxy - miny)))
    return out


def _optimise(
    area: Polygon,
    cells: Sequence[Polygon],
    objective: _Objective,
    k_samples: int,
    search: str,
    deadline: float | None,
    reassign: bool = True,
) -> tuple[Polygon, ...]:
    """Algorithm 4 from `cells`, then reassigned if that lowers the largest cost, and again."""
    cells = tuple(cells)
    n = len(cells)
    for _ in range(n):
        team = _Team(area, cells, objective, k_samples, deadline)
        team.run(search)
        cells = tuple(team.cells)
        if not reassign:
            break
        shapes = [objective.shape(c) for c in cells]
        cost = np.array(
            [
                [objective.cost(v, c, s) for c, s in zip(cells, shapes, strict=True)]
                for v in range(n)
            ]
        )
        order = assign_matrix(cost)
        now, new = np.diag(cost), cost[np.arange(n), order]
        if new.max() >= now.max() - _gain(now.max()) or team.out_of_time():
            break
        cells = tuple(cells[k] for k in order)
    return cells


# --- real routes ---------------------------------------------------------------------------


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
    row = np.repeat(dir_of, 3)
    sa, sb, ta, tb = sa[row], sb[row], ta[row], tb[row]
    # An edge crosses line c when c lies in [s_a, s_b) either way round (each crossing once).
    cc = c[:, None]
    cross = ((sa <= cc) & (cc < sb)) | ((sb <= cc) & (cc < sa))
    ds = np.where(sb != sa, sb - sa, 1.0)
    t = ta + (cc - sa) / ds * (tb - ta)
    t = np.sort(np.where(cross, t, np.inf), axis=1)
    m = int(cross.sum(axis=1).max()) // 2 * 2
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


class _RouteModel(_Objective):
    """Estimated route length of a cell for vehicle i, fitted to planned routes.

    λ_i (lane length + lanes · h_i) + d_i + δ_i: lanes as `_lane_pieces` estimates them, h_i the
    overhead per lane (lead-in, run-out, turn), λ_i the ratio of the real to the estimated work
    over the cell, d_i the distance from the launch point to the cell (and from the cell to the
    end pose) and δ_i what the real transit flies beyond it; all fitted to vehicle i's last
    planned route. Also offers the chords of the lane grid as cuts (whole strips either side).
    """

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


def cell_options(options: PlanOptions) -> PlanOptions:
    """The planner options a team cell's route is planned with: no bridges.

    A gap outside a team cell is mostly a neighbouring vehicle's cell: a lane bridging it would
    image that vehicle's work again and fly over it (on farm-150 with 4 vehicles bridged cell
    routes came out 2 % longer and took twice the planning).
    """
    return replace(options, bridge=False)


def plan_cells(
    cells: Sequence[Polygon],
    start: Pose,
    options: PlanOptions,
    nofly: Sequence[Polygon],
    end: Pose | None,
    holes: Sequence[Polygon],
) -> tuple[Route | None, str | None]:
    """One vehicle's single-vehicle route over its cells, or None and why the planner cannot
    fly it (a candidate rejected, not an error)."""
    try:
        _, route = plan_coverage(list(cells), start, options, nofly=nofly, end=end, holes=holes)
    except (PlanningError, shapely.errors.GEOSException, ValueError) as err:
        return None, str(err)
    return route, None


def strands(route: Route | None) -> bool:
    """Whether the route leaves out lanes it cannot turn onto beside a no-fly zone: a cut
    that strands lanes is no candidate (it is shorter for imaging less)."""
    return route is not None and route.metrics.get("unreachable_lanes", 0) > 0


def _workers() -> AbstractContextManager[Executor | None]:
    """Worker processes for planning cell routes side by side (None: plan them in turn)."""
    return workers(_WORKERS)


class _Routes:
    """Single-vehicle routes of cells per vehicle, each cell planned once.

    With a `pool`, `prefetch` starts routes in its worker processes; `route` takes them when
    asked for them, in the order asked, exactly as if it had planned them then.
    """

    def __init__(
        self,
        starts: Sequence[Pose],
        options: PlanOptions,
        nofly: Sequence[Polygon],
        ends: Sequence[Pose | None],
        cells: Sequence[Polygon],
        pool: Executor | None = None,
    ) -> None:
        self.starts, self.nofly, self.ends = starts, nofly, ends
        self.options = cell_options(options)
        # the whole field's holes: a cell's lanes must not reach into a neighbouring hole
        whole = union_cells(cells)
        self.holes = [Polygon(r) for p in getattr(whole, "geoms", [whole]) for r in p.interiors]
        # keyed by launch and end pose, not by vehicle: vehicles launched together share routes
        self._cache: dict[tuple, Route | None] = {}
        self._pending: dict[tuple, Future] = {}
        self.pool = pool
        self.planned = 0
        self.errors: list[str] = []

    def _key(self, i: int, cell: Polygon) -> tuple:
        end = self.ends[i]
        # the same cell from another cut may start its rings elsewhere and differ by vertices
        # in line or by rounding: compare normal forms on a _SNAP grid
        shape = shapely.to_wkb(
            shapely.normalize(shapely.set_precision(shapely.simplify(cell, _SNAP), _SNAP))
        )
        return (tuple(self.starts[i]), None if end is None else tuple(end), shape)

    def _job(self, i: int, cell: Polygon) -> tuple:
        return ([cell], self.starts[i], self.options, self.nofly, self.ends[i], self.holes)

    def prefetch(self, jobs: Iterable[tuple[int, Polygon]]) -> None:
        """Start planning vehicle i's route over each (i, cell) in the workers, if any."""
        for i, cell in jobs:
            if self.pool is None:
                return
            key = self._key(i, cell)
            if key in self._cache or key in self._pending:
                continue
            try:
                self._pending[key] = self.pool.submit(plan_cells, *self._job(i, cell))
            except (BrokenExecutor, RuntimeError):
                self.pool = None

    def route(self, i: int, cell: Polygon, lenient: bool = False) -> tuple[Route | None, bool]:
        """Vehicle i's route over `cell` (None if no lane fits, or unless `lenient` if it
        strands lanes), and whether it is new."""
        key = self._key(i, cell)
        if key in self._cache:
            route = self._cache[key]
            return (route if lenient or not strands(route) else None), False
        got = None
        future = self._pending.pop(key, None)
        if future is not None:
            report(f"team: cell route {self.planned + 1}", 0, 0)  # planned in a worker
            try:
                got = future.result()
            except BrokenExecutor:
                self.pool = None
        if got is None:
            with within(f"team: cell route {self.planned + 1}"):
                got = plan_cells(*self._job(i, cell))
        route, error = got
        if error is not None:
            # A candidate cell the planner cannot fly is a rejected candidate (the caller
            # reports a failure on cells it cannot do without).
            self.errors.append(f"vehicle {i}: {error}")
        self._cache[key] = route
        self.planned += 1
        return (route if lenient or not strands(route) else None), True


def _makespan(routes: Sequence[Route]) -> float:
    return max(r.total_length for r in routes)


def _better(new: Sequence[Route], old: Sequence[Route]) -> bool:
    """Whether routes `new` beat `old`: the longest is shorter, and if by less than _MEANINGFUL
    of it, the routes are no less even (longest / mean)."""
    a, b = _makespan(new), _makespan(old)
    if a >= b - _GAIN:
        return False
    if a <= b * (1.0 - _MEANINGFUL):
        return True
    mean_new = sum(r.total_length for r in new) / len(new)
    mean_old = sum(r.total_length for r in old) / len(old)
    return a / mean_new <= b / mean_old


def _refine(
    area: Polygon,
    start: Sequence[Polygon],
    best: tuple[tuple[Polygon, ...], tuple[Route, ...]],
    planner: _Routes,
    model: _RouteModel,
    rounds: int,
    k_samples: int,
    search: str,
    deadline: float | None,
    others: Sequence[tuple[tuple[Polygon, ...], tuple[Route, ...]]] = (),
) -> tuple[tuple[Polygon, ...], tuple[Route, ...]]:
    """Rounds of route-model re-optimisation from `start`, then from the best split so far;
    then the local steps (`_polish`, `_even`) from the best split planned, and from the most
    promising one (`_promise`; `others` are more planned splits) if that is another; then
    further rounds of both (`_settle`) from the better result, which is returned."""
    cells = tuple(start)
    local = (planner, model, k_samples, deadline)
    planned = [best, *others]
    for _ in range(rounds):
        if deadline is not None and time.perf_counter() > deadline:
            break
        # Cells keep their vehicles: the model's fit belongs to each vehicle's own cell.
        candidate = _optimise(area, cells, model, k_samples, search, deadline, reassign=False)
        planner.prefetch(enumerate(candidate))
        routes = []
        for i, cell in enumerate(candidate):
            route, new = planner.route(i, cell)
            if route is None:
                break
            if new:
                model.calibrate(i, cell, route)
            routes.append(route)
        else:
            planned.append((candidate, tuple(routes)))
            if _better(routes, best[1]):
                best = (candidate, tuple(routes))
        if all(a.equals_exact(b, 0.0) for a, b in zip(candidate, cells, strict=True)):
            break
        cells = best[0]
    got = _even(area, _polish(area, best, planner, model, k_samples, deadline), *local)
    # ties go to the best split (listed first)
    top = min([best, *planned], key=lambda s: _promise(s[1]))
    if top is not best:
        other = _even(area, _polish(area, top, planner, model, k_samples, deadline), *local)
        if _better(other[1], got[1]):
            got = other
    return _settle(area, got, *local)


def _promise(routes: Sequence[Route]) -> float:
    """What balancing routes may make of their longest: half-way from it to their mean (the
    longest cannot get shorter than the mean of the same work)."""
    lengths = [r.total_length for r in routes]
    return 0.5 * (max(lengths) + sum(lengths) / len(lengths))


def _pair_routes(
    planner: _Routes,
    model: _RouteModel,
    cut: tuple[int, Polygon, int, Polygon],
    cap: float,
    lazy: bool = False,
) -> tuple[Route, Route] | None:
    """Routes of vehicles i and j over cells ci and cj of `cut` = (i, ci, j, cj), the model
    fitted to new ones; None if either cannot be planned or is longer than `cap`. Both are
    planned all the same (a rejected cut's routes still teach the model), unless `lazy`: then
    the cell the model rates costlier is asked for first, and the other not if that one is
    rejected (half the planning asked for of a rejected cut; the other is started in a worker
    meanwhile, if there are workers, and kept should it be asked for later)."""
    i, ci, j, cj = cut
    found: dict[int, Route | None] = {}
    order = _asking_order(model, cut, lazy)
    planner.prefetch(order[1:] if lazy else order)
    for v, cell in order:
        route, new = planner.route(v, cell)
        if route is not None and new:
            model.calibrate(v, cell, route)
        found[v] = route
        if lazy and (route is None or route.total_length > cap):
            return None
    ri, rj = found[i], found[j]
    if ri is None or rj is None or max(ri.total_length, rj.total_length) > cap:
        return None
    return ri, rj


def _prefetch_cuts(
    planner: _Routes,
    model: _RouteModel,
    i: int,
    j: int,
    cuts: Sequence[tuple[Polygon, Polygon]],
    lazy: bool,
) -> None:
    """Start the routes that `_pair_routes` will ask for over these cuts of vehicles i and j,
    all at once (the workers plan them side by side): both cells of each, or if `lazy` the one
    it asks for first (as the model rates them now)."""
    jobs = []
    for ci, cj in cuts:
        order = _asking_order(model, (i, ci, j, cj), lazy)
        jobs += order[:1] if lazy else order
    planner.prefetch(jobs)


def _asking_order(
    model: _RouteModel, cut: tuple[int, Polygon, int, Polygon], lazy: bool
) -> list[tuple[int, Polygon]]:
    """The (vehicle, cell) routes of a cut in the order `_pair_routes` asks for them: if
    `lazy`, the cell the model rates costlier first."""
    i, ci, j, cj = cut
    if lazy and model.cost(j, cj) > model.cost(i, ci):
        return [(j, cj), (i, ci)]
    return [(i, ci), (j, cj)]


def _polish(
    area: Polygon,
    best: tuple[tuple[Polygon, ...], tuple[Route, ...]],
    planner: _Routes,
    model: _RouteModel,
    k_samples: int,
    deadline: float | None,
    tries: int = _POLISH_TRIES,
    shares: int = 1,
    plans: int = _POLISH_PLANS,
    wide: bool = False,
) -> tuple[tuple[Polygon, ...], tuple[Route, ...]]:
    """The local real-route step: re-cut the longest route's cell with a neighbour.

    For the vehicle with the longest route and each of its neighbours (shortest route first),
    the model's `tries` best distinct cuts of the pair are planned; the best is kept if it beats
    the team's routes (`_better`). Repeats until nothing improves or `plans` new routes have
    been planned; the pair just re-cut is not tried again next (the same union's candidates).
    `shares` lane-share cuts are tried per pair besides; `wide` as in `_settle`.
    """
    cells, routes = best
    budget = planner.planned + plans
    last: set[int] = set()
    while planner.planned < budget:
        if deadline is not None and time.perf_counter() > deadline:
            break
        lengths = [r.total_length for r in routes]
        i = max(range(len(cells)), key=lambda v: (lengths[v], -v))
        team = _Team(area, cells, model, k_samples, deadline, loose_shares=wide)
        improved = False
        for j in sorted(team.neighbours(i), key=lambda v: (lengths[v], v)):
            if {i, j} == last:
                continue  # their union was just re-cut at the best of its candidates
            top = None
            cuts = team.recuts(i, j, tries, shares)
            _prefetch_cuts(planner, model, i, j, cuts, wide)
            for ci, cj in cuts:
                pair = _pair_routes(planner, model, (i, ci, j, cj), lengths[i] - _GAIN, wide)
                if pair is None:
                    continue
                trial = list(routes)
                trial[i], trial[j] = pair
                if _better(trial, routes) and (top is None or _better(trial, top[1])):
                    new_cells = list(cells)
                    new_cells[i], new_cells[j] = ci, cj
                    top = (tuple(new_cells), tuple(trial))
                if planner.planned >= budget:
                    break
            if top is not None:
                cells, routes = top
                improved = True
                last = {i, j}
                break
            if planner.planned >= budget:
                break
        if not improved:
            break
    return cells, routes


def _spread(routes: Sequence[Route]) -> tuple[float, float]:
    """(range, standard deviation) of the route lengths."""
    lengths = [r.total_length for r in routes]
    return max(lengths) - min(lengths), float(np.std(lengths))


def _even(
    area: Polygon,
    best: tuple[tuple[Polygon, ...], tuple[Route, ...]],
    planner: _Routes,
    model: _RouteModel,
    k_samples: int,
    deadline: float | None,
    tries: int = _POLISH_TRIES,
    shares: int = 1,
    plans: int = _EVEN_PLANS,
    wide: bool = False,
) -> tuple[tuple[Polygon, ...], tuple[Route, ...]]:
    """Balancing moves: even out the route lengths, the longest no longer, the range no wider.

    For the vehicles from the shortest route up and each of their neighbours with a longer
    route (longest first), the pair's re-cuts (`_Team.recuts`) are planned until one lowers the
    lengths' standard deviation (by 0.3 %) with neither a route longer than the team's longest
    nor a wider range; the most even of that pair's is kept. Repeats until nothing evens the
    routes out or `plans` new routes have been planned; the pair just re-cut is not tried
    again next. `shares` and `wide` as in `_polish`.
    """
    cells, routes = best
    budget = planner.planned + plans
    last: set[int] = set()
    while planner.planned < budget:
        if deadline is not None and time.perf_counter() > deadline:
            break
        lengths = [r.total_length for r in routes]
        longest, spread = max(lengths), _spread(routes)
        team = _Team(area, cells, model, k_samples, deadline, loose_shares=wide)
        top = None
        pairs = [
            (i, j)
            for j in sorted(range(len(cells)), key=lambda v: (lengths[v], v))
            for i in sorted(team.neighbours(j), key=lambda v: (-lengths[v], v))
            if lengths[i] > lengths[j] and {i, j} != last
        ]
        if wide:
            # the longest donors first, as work moves along chains of cells towards the
            # shortest; the longest route's pairs last: `_polish` has just tried their cuts
            pairs.sort(key=lambda p: (lengths[p[0]] >= longest, -lengths[p[0]], lengths[p[1]]))
        for i, j in pairs:
            cuts = team.recuts(i, j, tries, shares)
            _prefetch_cuts(planner, model, i, j, cuts, wide)
            for ci, cj in cuts:
                pair = _pair_routes(planner, model, (i, ci, j, cj), longest + _GAIN, wide)
                if pair is None:
                    continue
                trial = list(routes)
                trial[i], trial[j] = pair
                (width, dev), (width0, dev0) = _spread(trial), spread
                evener = width <= width0 + _GAIN and dev < dev0 - _gain(dev0)
                kept = top is None or dev < _spread(top[1])[1]
                if evener and kept and _makespan(trial) <= longest + _GAIN:
                    new_cells = list(cells)
                    new_cells[i], new_cells[j] = ci, cj
                    top = (tuple(new_cells), tuple(trial), {i, j})
                if planner.planned >= budget:
                    break
            if top is not None or planner.planned >= budget:
                break
        if top is None:
            break
        cells, routes, last = top[0], top[1], top[2]
    return cells, routes


def _settle(
    area: Polygon,
    best: tuple[tuple[Polygon, ...], tuple[Route, ...]],
    planner: _Routes,
    model: _RouteModel,
    k_samples: int,
    deadline: float | None,
    plans: int = _SETTLE_PLANS,
) -> tuple[tuple[Polygon, ...], tuple[Route, ...]]:
    """Further rounds of the local steps (`_polish`, then `_even`) until a round changes
    nothing, the routes are even to within _EVEN_ENOUGH (longest / mean) or `plans` new routes
    have been planned.

    Each round first fits the model to the current cells' routes (cached: no planning), so
    that its candidate cuts are changes from the split as it is; the rounds are wider than the
    first local steps (`wide`): more lane-share cuts per pair, also in strips where a band cut
    would leave a piece in parts, a pair's second route not planned once its first is over
    the cap, and the balancing moves try the longest route's pairs last (`_polish` has just
    tried them). Every step keeps the longest route no longer, so the result is never worse.
    Balancing moves take work along chains of cells a step at a time (a -> b, then b -> c),
    and each round lets the longest route's cell shed work to the neighbours they evened out.
    """
    cells, routes = best
    budget = planner.planned + plans
    while planner.planned < budget:
        if deadline is not None and time.perf_counter() > deadline:
            break
        lengths = [r.total_length for r in routes]
        if max(lengths) <= (1.0 + _EVEN_ENOUGH) * sum(lengths) / len(lengths):
            break
        for v, (cell, route) in enumerate(zip(cells, routes, strict=True)):
            model.calibrate(v, cell, route)
        step = (planner, model, k_samples, deadline)
        got = _polish(
            area,
            (cells, routes),
            *step,
            shares=_SETTLE_SHARES,
            plans=min(_POLISH_PLANS, budget - planner.planned),
            wide=True,
        )
        got = _even(
            area,
            got,
            *step,
            shares=_SETTLE_SHARES,
            plans=min(_SETTLE_EVEN_PLANS, budget - planner.planned),
            wide=True,
        )
        if all(a.equals_exact(b, 0.0) for a, b in zip(got[0], cells, strict=True)):
            break
        cells, routes = got
    return cells, routes


def refine_by_routes(
    cells: Sequence[Polygon],
    starts: Sequence[Pose],
    options: PlanOptions,
    *,
    nofly: Sequence[Polygon] = (),
    ends: Sequence[Pose | None] | None = None,
    routes: Sequence[Route] | None = None,
    rounds: int = _REFINE_ROUNDS,
    k_samples: int = 100,
    search: str = "dfs",
    time_budget_s: float | None = None,
) -> tuple[tuple[Polygon, ...], tuple[Route, ...]]:
    """Cells re-cut with real routes in the loop, never keeping a longer longest route.

    `rounds` rounds re-optimise the cells pairwise (Algorithms 4-7) on `_RouteModel` costs fitted
    to the routes planned so far and plan the cells that changed; then the local step re-cuts
    the longest route's cell with a neighbour, trying the model's best few cuts with real routes
    (at most _POLISH_PLANS new routes). A new split is kept only if it beats the current one
    (`_better`: a shorter longest route, and for gains under 1 % routes no less even); the model is
    re-fitted to every route planned, so a rejected round teaches the next. Balancing moves
    (`_even`, at most _EVEN_PLANS new routes) then even the routes out, the longest no longer
    and the range no wider. Both local steps run from the best split planned and, if another,
    from the most promising one (`_refine`); further rounds of both (`_settle`, at most
    _SETTLE_PLANS new routes) follow from the better result unless its routes are even to
    within _EVEN_ENOUGH. `routes` are the cells' routes if already planned. Returns cells and
    routes per vehicle.
    """
    _check_search(search, k_samples)
    t0 = time.perf_counter()
    cells = tuple(orient(c, 1.0) for c in cells)
    if len(starts) != len(cells):
        raise PlanningError(f"{len(cells)} cells for {len(starts)} vehicles")
    ends_ = list(ends) if ends is not None else [None] * len(cells)
    with _workers() as pool:
        planner = _Routes(starts, options, nofly, ends_, cells, pool)
        if routes is None:
            planner.prefetch(enumerate(cells))
            found = [planner.route(i, c, lenient=True)[0] for i, c in enumerate(cells)]
            if any(r is None for r in found):
                raise PlanningError(f"a team cell cannot be planned: {'; '.join(planner.errors)}")
            routes = found  # type: ignore[assignment]
        routes = tuple(routes)  # type: ignore[arg-type]
        if len(cells) < 2:
            return cells, routes
        model = _model(starts, ends_, options.spacing, cells, routes)
        deadline = None if time_budget_s is None else t0 + time_budget_s
        return _refine(
            _union(cells),
            cells,
            (cells, routes),
            planner,
            model,
            rounds,
            k_samples,
            search,
            deadline,
        )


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


def _figures(chis: Sequence[float], routes: Sequence[Route]) -> dict:
    lengths = [r.total_length for r in routes]
    return {
        "max_chi": float(max(chis)),
        "range_chi": float(max(chis) - min(chis)),
        "makespan_m": float(max(lengths)),
        "balance": float(max(lengths) / (sum(lengths) / len(lengths))),
        "range_m": float(max(lengths) - min(lengths)),
    }


def plan_team(
    area: Polygon,
    starts: Sequence[Pose],
    options: PlanOptions,
    *,
    nofly: Sequence[Polygon] = (),
    ends: Sequence[Pose | None] | None = None,
    reopt: bool = True,
    search: str = "dfs",
    k_samples: int = 100,
    time_budget_s: float | None = None,
    initial: Sequence[Polygon] | None = None,
    pinned: bool = False,
) -> TeamPlan:
    """Split `area` among the vehicles launched at `starts` and plan each vehicle's route.

    The initial split (`initial_split`, or `initial`: `team_split`, as is `pinned`) is always
    planned, for the `initial` figures. With `reopt` the χ-optimised split (`team_split`) is
    planned too, the better of the two is refined with real routes (`refine_by_routes`, the
    pinned cells keeping their anchors), and the best split planned is returned; without,
    the initial split is flown as it is (`--no-reopt`). Vehicle i launches from
    `starts[i]` (and ends at `ends[i]` if given); `time_budget_s` (None: no limit) bounds the
    whole call, at the cost of machine-dependent results.
    """
    t0 = time.perf_counter()
    _check_search(search, k_samples)
    if ends is not None and len(ends) != len(starts):
        raise PlanningError(f"{len(ends)} end poses for {len(starts)} vehicles")
    ends_ = list(ends) if ends is not None else [None] * len(starts)
    points = [(s[0], s[1]) for s in starts]
    c1, c2 = 1.0, options.c2
    split = team_split(
        area,
        points,
        options.spacing,
        c1=c1,
        c2=c2,
        k_samples=k_samples,
        search=search,
        reopt=reopt,
        time_budget_s=None if time_budget_s is None else 0.4 * time_budget_s,
        initial=initial,
        pinned=pinned,
    )
    t_split = time.perf_counter() - t0
    with _workers() as pool:
        planner = _Routes(starts, options, nofly, ends_, [area], pool)
        planner.prefetch(enumerate(split.initial_cells))
        if reopt and len(starts) > 1:
            planner.prefetch(enumerate(split.cells))
        found = [planner.route(i, c, lenient=True)[0] for i, c in enumerate(split.initial_cells)]
        if any(r is None for r in found):
            raise PlanningError(
                f"a cell of the initial team split cannot be planned: {'; '.join(planner.errors)}"
            )
        initial_routes: tuple[Route, ...] = tuple(found)  # type: ignore[arg-type]
        first = _figures(split.initial_chi, initial_routes)
        cells, routes = split.initial_cells, initial_routes
        if reopt and len(starts) > 1:
            found = [planner.route(i, c)[0] for i, c in enumerate(split.cells)]
            others = []
            if all(r is not None for r in found):
                others = [(split.cells, tuple(found))]
                if _better(found, routes):  # type: ignore[arg-type]
                    others = [(cells, routes)]
                    cells, routes = split.cells, tuple(found)  # type: ignore[arg-type]
            # The route model is fitted to the better split's routes, and refines that split.
            pins = anchors(split.initial_cells) if pinned else None
            model = _model(starts, ends_, options.spacing, cells, routes, pins)
            deadline = None if time_budget_s is None else t0 + time_budget_s
            cells, routes = _refine(
                _prepare(area),
                cells,
                (cells, routes),
                planner,
                model,
                _REFINE_ROUNDS,
                k_samples,
                search,
                deadline,
                others,  # type: ignore[arg-type]
            )
    chis = _chis(cells, points, options.spacing, c1, c2)
    fig = _figures(chis, routes)
    return TeamPlan(
        cells=tuple(cells),
        routes=tuple(routes),
        chi=chis,
        initial=first,
        max_chi=fig["max_chi"],
        range_chi=fig["range_chi"],
        makespan_m=fig["makespan_m"],
        balance=fig["balance"],
        range_m=fig["range_m"],
        metrics={
            "split_s": t_split,
            "routes_planned": planner.planned,
            "runtime_s": time.perf_counter() - t0,
        },
    )

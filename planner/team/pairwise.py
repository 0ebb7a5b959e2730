"""Pairwise re-optimisation of the team split (thesis Algorithms 4-7).

From the initial cells, assigned to the vehicles optimally, pairs of neighbours are re-optimised
from the costliest cell (Algorithm 4, with the depth-first Algorithm 5 or breadth-first
Algorithm 6): the two cells are merged and re-cut by the chord from an endpoint of their shared
boundary to one of K points sampled on its cut space, the chord minimising the larger cost of
the two (Algorithm 7). A change is kept only if the pair's larger cost falls (by 0.3 %), so the
search terminates; a step cap and an optional time budget bound it. The cost is an `_Objective`:
χ here, the route model (`planner.team.route_model`) in the real-route refinement.

Beyond the thesis:
- A pair whose union encloses a hole of the field is re-optimised too (the thesis's
  implementation could not: its section 5.5, Figure 5.7); cuts may pass through holes
  (`planner.team.cutter`), with other cells that the union encloses as obstacles.
- Besides the thesis's endpoint chords, Algorithm 7 tries chords along the field's lanes (bands
  of whole lanes, and a translated cut in one step where endpoint rotations zig-zag) and across
  them; the best sample of each family is refined by a golden-section search. `_Team.shares`
  gives lane-share cuts (along the lane grid with a step across one strip, so that two cells
  share that strip's lanes end to end where whole bands cannot balance them). The recursion also
  descends into neighbours of equal cost (a visited set prevents cycles): balanced chains
  otherwise cut the costliest cell off from cheap ones.

The initial cells may be the operator's (`initial`, drawn by hand as the thesis's were) and
pinned to their vehicles (`pinned`): a pinned cell keeps its anchor, the point of the drawn cell
farthest from its edges, through every re-cut, and is never reassigned. Searches are seeded by
nothing but the geometry and ties go to the lower index.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon
from shapely.geometry.polygon import orient
from shapely.ops import polylabel

from planner.altitude import min_altitude
from planner.coverage import union_cells
from planner.errors import PlanningError
from planner.team.assign import assign, assign_matrix
from planner.team.chi import _check_spacing, _f1, _shape_terms
from planner.team.cutter import _clean, _conserves, _Cutter
from planner.team.initial import _prepare, initial_split
from planner.tolerance import AREA_EPS, LENGTH_EPS

SEARCHES = ("dfs", "bfs")
# A pair's larger χ must fall by more than this (1 mm of estimated flight) for a cut to count:
# smaller changes are rounding noise, and the strict decrease is what makes the search terminate.
_GAIN = 1e3 * LENGTH_EPS
# ... and by more than this fraction of it: χ estimates a route to some 10 %, so changes of
# 0.3 % are noise, and chasing them costs many steps (pairwise balancing converges
# geometrically along a chain of cells).
_REL_GAIN = 3e-3
# Boundaries closer than this are shared (cut ends inserted on one side only leave T-junctions
# whose rounding is far below it).
_TOUCH = 10.0 * LENGTH_EPS
# Cells sharing less boundary than this (m) are not neighbours: they touch at a point.
_MIN_SHARED = 1e-2
# Golden-section steps refining the best sampled cut (the bracket shrinks to 0.618^12 ~ 0.3 % of
# two sample spacings: decimetres on a field).
_GOLDEN_STEPS = 12
# Samples of the families of chords along and across the lanes (before golden-section steps).
_PARALLEL_SAMPLES = 32
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
# Re-optimisation steps (accepted cuts) per cell at most: strict decrease already guarantees
# termination, this bounds the time on pathological inputs.
_STEPS_PER_CELL = 60
# Positions sampled along the lanes for the step of a lane-share cut.
_SHARE_SAMPLES = 16
# Candidate cuts leaving areas within this fraction of the pair's to cell i are one candidate.
_DISTINCT = 2e-3


def _gain(cost: float) -> float:
    """How much a cost must fall for a change to count."""
    return max(_GAIN, _REL_GAIN * abs(cost))


@dataclass(frozen=True)
class TeamSplit:
    """One cell per vehicle (cells[i] is vehicle i's) with χ; the same for the initial split."""

    cells: tuple[Polygon, ...]
    chi: tuple[float, ...]
    initial_cells: tuple[Polygon, ...]
    initial_chi: tuple[float, ...]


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

"""Lane layouts of one field: the min-turn layout and the single-direction baseline.

The thesis minimises the sum of the cells' minimum altitudes, a proxy for turns; the min-turn
layout minimises the lanes actually flown. Its candidates are the minimum-altitude
decomposition and the other partitions `decompositions` finds on the way (the other start,
the starts themselves, trapezoidal starts along the field's main edge directions). On each
partition a coordinate descent gives every cell a direction: its own minimum-altitude one or a
neighbour's for a single cell, a neighbour's, a main edge direction or the baseline's for a
whole group. Adjacent cells with one direction are swept as one cell, so their lanes run on
across the cut between them. Layouts are ranked by their main lanes (a cheap count, before
patches); the best few are swept in full, and the best single direction is flown where it
still flies fewer lanes, so the layout never flies more than the baseline. Every candidate is
counted with the aircraft's LaneRules: with bridges, a lane across a notch counts once.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, Future
from dataclasses import dataclass
from functools import partial

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from planner.altitude import altitude, ring_edges
from planner.coverage import union_cells
from planner.decompose import (
    Decomposition,
    merged,
    minimum_altitude_partitions,
    partition_along,
)
from planner.progress import report
from planner.sweep import (
    DIRECTION_TOL,
    PLAIN_RULES,
    Lane,
    LaneCounter,
    LaneRules,
    baseline_directions,
    best_sweep,
    direction_sweep,
    shared_holes,
    single_direction_sweep,
    sweep,
)
from planner.workers import (
    Share,
    result,
    stop_speculation,
    stopping,
    submit,
    taken,
    workers,
)

# The field's edge directions, weighted by edge length, offered to every group of cells
# (and, as trapezoidal starts, to the decomposition).
MAIN_DIRECTIONS = 3
# Edge normals closer than this (radians) are one direction when weighting them.
_SAME_EDGE_DIRECTION = 2e-3
# Partitions with more cells than this (the decomposition itself aside) are not searched:
# their descents cost much and, on the bench, won next to never.
MAX_CELLS = 30
# Descent passes per start, and the best layouts by main lanes swept in full at the end.
_MAX_PASSES = 6
FINALISTS = 2
# Work limit of the search, in lanes counted per vertex of the field (a cheap count costs
# about 20 us per lane plus _EVAL_OVERHEAD lanes' worth): about 0.1 s on a thesis-size
# field, a second or two on a 15-hole one. A count, not a clock, so that the same input
# gives the same layout.
WORK_PER_VERTEX = 200
_EVAL_OVERHEAD = 20
# Cells sharing less boundary than this (m) are not neighbours (they touch at a point).
_SHARED_EDGE = 1e-3

Cost = tuple[int, float]


@dataclass(frozen=True)
class Layout:
    """Cells of a field and the lanes that cover it.

    msa: the baseline's altitude, or for the min-turn layout the sum of the minimum altitudes
    of the minimum-altitude decomposition (the thesis's figure), whichever cells are flown.
    """

    cells: tuple[Polygon, ...]
    lanes: tuple[Lane, ...]
    msa: float


def flown(lanes: Sequence[Lane]) -> tuple[int, float]:
    """How a lane set ranks: fewer lanes (turns) first, then less lane length."""
    return len(lanes), round(sum(ln.length for ln in lanes), 3)


def baseline_layout(
    field: Polygon,
    spacing: float,
    keep_out: BaseGeometry | None,
    rules: LaneRules = PLAIN_RULES,
) -> Layout:
    """The whole field in the one direction flown with fewest lanes (QGC, Fields2Cover)."""
    theta, lanes = single_direction_sweep(field, spacing, keep_out=keep_out, rules=rules)
    return Layout((field,), lanes, altitude(field, theta))


def min_turn_layout(
    field: Polygon,
    spacing: float,
    keep_out: BaseGeometry | None,
    rules: LaneRules = PLAIN_RULES,
) -> Layout:
    """The layout of the decompositions' cells that flies fewest lanes, or a single direction.

    `rules` (LaneRules) place the lanes of every candidate, so that the lanes counted are the
    lanes flown (with `rules.bridge`, pieces across a notch count once).
    """
    with shared_holes(), workers(1) as pool:
        return _min_turn_layout(field, spacing, keep_out, rules, pool)


def _min_turn_layout(
    field: Polygon,
    spacing: float,
    keep_out: BaseGeometry | None,
    rules: LaneRules,
    pool: Executor | None,
) -> Layout:
    """`min_turn_layout`, with a worker process (if any) beside this one.

    The worker finds the minimum-altitude partitions while this process ranks the single
    directions, then both find the partitions along the main directions (this process then
    sweeps single directions until the worker is done); the worker searches
    every other partition ahead of this process, which replays that search from the lane
    counts the worker made (the same moves, the same budget spent); then both sweep the best
    single directions. Whoever makes a step, the layout is the same.
    """
    # `decompositions`, its steps side by side: the worker finds the minimum-altitude
    # partitions, then helps with the partitions along the main directions
    mains = main_directions(field, MAIN_DIRECTIONS)
    core_job = submit(pool, minimum_altitude_partitions, field, bool(mains))
    along = partial(partition_along, field)
    alongs = Share(pool, along, mains)
    base_dirs = baseline_directions(field, spacing, keep_out=keep_out, rules=rules)
    along_cells = alongs.finish(along)
    # While the worker still finds them, the single directions' sweeps from the last.
    one_direction = partial(direction_sweep, field, spacing=spacing, keep_out=keep_out, rules=rules)
    early: dict[float, tuple[Lane, ...] | None] = {}
    while core_job is not None and not core_job.done() and len(early) < len(base_dirs):
        theta = base_dirs[-1 - len(early)]
        early[theta] = one_direction(theta)
    core = result(core_job, minimum_altitude_partitions, field, bool(mains))
    decs = merged(field, core, along_cells)
    offered = _distinct([base_dirs[0], *mains])
    counter = LaneCounter(field, spacing, keep_out, rules=rules)
    vertices = len(field.exterior.coords) + sum(len(r.coords) for r in field.interiors)
    budget = _Budget(WORK_PER_VERTEX * vertices)
    found: dict[tuple, tuple[Cost, tuple[Polygon, ...], tuple[float, ...]]] = {}
    # The decomposition first, then the other partitions, smaller (cheaper) ones first.
    order = [0] + sorted(range(1, len(decs)), key=lambda i: (len(decs[i].cells), i))
    searched = [i for i in order if i == 0 or len(decs[i].cells) <= MAX_CELLS]
    # Searches ahead, by the worker or by this process, get at most the budget left when they
    # start (this process has no more when it gets there).
    ahead: dict[int, Future | None] = {}  # the worker's
    mine: dict[int, dict] = {}  # this process's
    search_args = (base_dirs[0], offered)

    def after(i: int) -> int | None:
        k = searched.index(i) + 1
        return searched[k] if k < len(searched) else None

    for done, i in enumerate(order):
        report("decomposition", done, len(order))
        dec = decs[i]
        if budget.spent:
            break
        if i not in searched:
            continue
        job, counts = ahead.pop(i, None), mine.pop(i, None)
        if job is not None and not job.cancel():  # the worker has it
            j = after(i)
            if not job.done() and j is not None and j not in mine:
                # still searching: meanwhile the next one here, the one after in the worker
                k = after(j)
                if k is not None:
                    ahead[k] = submit(
                        pool, _partition_counts, decs[k], *search_args, budget.left, counter
                    )
                mine[j] = _partition_counts(decs[j], *search_args, budget.left, counter)
            counts = taken(job)
        elif counts is None and pool is not None:
            # searched here: the worker meanwhile searches the next one
            j = after(i)
            if j is not None and j not in ahead and j not in mine:
                ahead[j] = submit(
                    pool, _partition_counts, decs[j], *search_args, budget.left, counter
                )
        search = _Search(dec.cells, dec.thetas, counter, offered, budget, counts)
        for cost, cells, directions in _descents(search, dec, base_dirs[0]):
            key = _layout_key(cells, directions)
            if key not in found or cost < found[key][0]:
                found[key] = (cost, cells, directions)
    stop_speculation()
    # The other single directions' full sweeps: the worker takes them from the front, this
    # process from the end once the finalists give it a lane count to beat.
    rest = [th for th in base_dirs if th not in early]
    sweeps = Share(pool, one_direction, rest)
    best: Layout | None = None
    for _, cells, directions in sorted(found.values(), key=lambda f: f[0])[:FINALISTS]:
        lanes = sweep(field, cells, directions, spacing, keep_out=keep_out, rules=rules)
        if best is None or flown(lanes) < flown(best.lanes):
            best = Layout(cells, lanes, decs[0].msa)
    assert best is not None
    # The best single direction: the same whichever swept which (a direction whose main
    # lanes are more than `at_most` cannot win, swept or not).
    at_most = len(best.lanes)
    swept = early | dict(
        zip(rest, sweeps.finish(partial(one_direction, at_most=at_most)), strict=True)
    )
    got = best_sweep([(th, swept[th]) for th in base_dirs], at_most)
    if got is not None and flown(got[1]) < flown(best.lanes):
        return Layout((field,), got[1], decs[0].msa)
    return best


def _descents(
    search: _Search, dec: Decomposition, baseline: float
) -> list[tuple[Cost, tuple[Polygon, ...], tuple[float, ...]]]:
    """A partition's layouts: descents from its cells' own directions and from the
    baseline's direction for all; (cost, cells, directions) each."""
    out = []
    for start in (dec.thetas, (baseline,) * len(dec.cells)):
        cost, thetas = search.descend(start)
        out.append((cost, *search.layout(thetas)))
    return out


def _partition_counts(
    dec: Decomposition,
    baseline: float,
    offered: Sequence[float],
    left: int,
    counter: LaneCounter,
) -> dict:
    """The lane counts a partition's `_descents` make with `left` lanes of budget (a search
    ahead, in a worker or here), or until `stopping` (no longer wanted in a worker)."""
    search = _Search(dec.cells, dec.thetas, counter, offered, _Budget(left, stopping))
    _descents(search, dec, baseline)
    return search.counts


def main_directions(field: Polygon, count: int) -> list[float]:
    """The `count` edge normals of the field (in [0, pi)) with the most edge length along them."""
    edges = ring_edges(field)
    if len(edges) == 0 or count <= 0:
        return []
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    normals = np.mod(np.arctan2(edges[:, 1], edges[:, 0]) + math.pi / 2.0, math.pi)
    groups: list[list[float]] = []  # [normal, total length]
    for i in np.argsort(normals, kind="stable").tolist():
        if groups and normals[i] - groups[-1][0] < _SAME_EDGE_DIRECTION:
            groups[-1][1] += float(lengths[i])
        else:
            groups.append([float(normals[i]), float(lengths[i])])
    # The circle of directions closes at pi.
    if len(groups) > 1 and groups[-1][0] > math.pi - _SAME_EDGE_DIRECTION:
        groups[0][1] += groups.pop()[1]
    groups.sort(key=lambda g: (-round(g[1], 6), g[0]))
    return [g[0] for g in groups[:count]]


def _same(a: float, b: float) -> bool:
    """Whether two sweep directions are one (modulo pi)."""
    x = (a - b) % math.pi
    return min(x, math.pi - x) <= DIRECTION_TOL


def _distinct(thetas: Sequence[float]) -> list[float]:
    """The directions in order, each once (modulo pi), in [0, pi)."""
    out: list[float] = []
    for th in thetas:
        if not any(_same(th, u) for u in out):
            out.append(th % math.pi)
    return out


def _layout_key(cells: Sequence[Polygon], thetas: Sequence[float]) -> tuple:
    """Equal layouts give equal keys (cells by rounded bounds and area, and their directions)."""
    return tuple(
        sorted(
            (tuple(np.round(c.bounds, 3).tolist()), round(c.area, 1), round(th % math.pi, 6))
            for c, th in zip(cells, thetas, strict=True)
        )
    )


class _Budget:
    """Work left to the search, in lanes counted (`stop`: also spent once it says so)."""

    def __init__(self, lanes: int, stop: Callable[[], bool] | None = None) -> None:
        self.left = lanes
        self.stop = stop

    def spend(self, lanes: int) -> None:
        """Count one evaluation that counted `lanes` lanes."""
        self.left -= lanes + _EVAL_OVERHEAD

    @property
    def spent(self) -> bool:
        """Nothing left."""
        return self.left <= 0 or (self.stop is not None and self.stop())


class _Search:
    """Directions for the cells of one partition, by coordinate descent on the lanes flown."""

    def __init__(
        self,
        cells: Sequence[Polygon],
        own: Sequence[float],
        counter: LaneCounter,
        offered: Sequence[float],
        budget: _Budget,
        known: dict | None = None,
    ) -> None:
        """`known`: the `counts` of a search of the same partition made elsewhere (a worker):
        taken instead of counting again, the budget spent as if counted here."""
        self.cells = list(cells)
        self.own = [th % math.pi for th in own]  # each cell's minimum-altitude direction
        self.counter = counter
        self.offered = list(offered)
        self.budget = budget
        self.nbrs = self._neighbours()
        self._cost: dict[tuple[tuple[int, ...], float], Cost] = {}
        self._known = known or {}
        self._poly: dict[tuple[int, ...], BaseGeometry] = {}

    @property
    def counts(self) -> dict:
        """The lane counts made so far (for `known`)."""
        return self._cost

    def _neighbours(self) -> list[list[int]]:
        """Per cell, the cells sharing a stretch of boundary with it, sorted."""
        n = len(self.cells)
        arr = np.array(self.cells, dtype=object)
        tree = shapely.STRtree(arr)
        nbrs: list[set[int]] = [set() for _ in range(n)]
        for i in range(n):
            for j in tree.query(arr[i], predicate="intersects").tolist():
                if j <= i:
                    continue
                if shapely.intersection(arr[i].boundary, arr[j].boundary).length > _SHARED_EDGE:
                    nbrs[i].add(j)
                    nbrs[j].add(i)
        return [sorted(s) for s in nbrs]

    def components(self, thetas: Sequence[float]) -> list[tuple[int, ...]]:
        """Groups of adjacent cells with one direction, sorted."""
        n = len(thetas)
        seen = [False] * n
        out = []
        for i in range(n):
            if seen[i]:
                continue
            seen[i] = True
            stack, comp = [i], []
            while stack:
                u = stack.pop()
                comp.append(u)
                for v in self.nbrs[u]:
                    if not seen[v] and _same(thetas[u], thetas[v]):
                        seen[v] = True
                        stack.append(v)
            out.append(tuple(sorted(comp)))
        return sorted(out)

    def polygon(self, comp: tuple[int, ...]) -> BaseGeometry:
        """The union of a component's cells."""
        if comp not in self._poly:
            self._poly[comp] = (
                self.cells[comp[0]]
                if len(comp) == 1
                else union_cells([self.cells[i] for i in comp])
            )
        return self._poly[comp]

    def component_cost(self, comp: tuple[int, ...], theta: float) -> Cost:
        """Main lanes and their length of one component swept in direction theta."""
        key = (comp, round(theta % math.pi, 9))
        if key not in self._cost:
            got = self._known.get(key)
            count, length = self.counter.count(self.polygon(comp), theta) if got is None else got
            self.budget.spend(count)
            self._cost[key] = (count, length)
        return self._cost[key]

    def cost(self, thetas: Sequence[float]) -> Cost:
        """Main lanes of the layout (and their length, rounded): lower is better."""
        count, length = 0, 0.0
        for comp in self.components(thetas):
            c, ln = self.component_cost(comp, thetas[comp[0]])
            count += c
            length += ln
        return count, round(length, 3)

    def descend(self, start: Sequence[float]) -> tuple[Cost, tuple[float, ...]]:
        """Best single-cell, then whole-group direction changes, until none helps.

        A cell may take its own direction or a neighbour's; a group of adjacent cells with
        one direction a neighbour's, a main edge direction or the baseline's. The budget may
        stop it early; what it has then is still a layout.
        """
        thetas = [th % math.pi for th in start]
        cur = self.cost(thetas)
        for _ in range(_MAX_PASSES):
            improved = False
            for i in range(len(thetas)):
                if self.budget.spent:
                    return cur, tuple(thetas)
                cands = [self.own[i], *(thetas[j] for j in self.nbrs[i])]
                got = self._best_move(thetas, [i], cands, cur)
                if got is not None:
                    cur, thetas = got
                    improved = True
            for comp in self.components(thetas):
                if self.budget.spent:
                    return cur, tuple(thetas)
                cands = [thetas[j] for i in comp for j in self.nbrs[i]] + self.offered
                got = self._best_move(thetas, list(comp), cands, cur)
                if got is not None:
                    cur, thetas = got
                    improved = True
            if not improved:
                break
        return cur, tuple(thetas)

    def _best_move(
        self, thetas: list[float], members: list[int], cands: list[float], cur: Cost
    ) -> tuple[Cost, list[float]] | None:
        """The best strict improvement from giving `members` one of `cands`, if any."""
        best: tuple[Cost, list[float]] | None = None
        for th in _distinct(cands):
            if all(_same(th, thetas[i]) for i in members):
                continue
            trial = list(thetas)
            for i in members:
                trial[i] = th
            c = self.cost(trial)
            if c < cur and (best is None or c < best[0]):
                best = (c, trial)
        return best

    def layout(self, thetas: Sequence[float]) -> tuple[tuple[Polygon, ...], tuple[float, ...]]:
        """The cells to sweep (components as one polygon each) and their directions."""
        cells: list[Polygon] = []
        directions: list[float] = []
        for comp in self.components(thetas):
            poly = self.polygon(comp)
            # A union that rounding left in pieces is swept cell by cell (on one grid).
            parts = [poly] if isinstance(poly, Polygon) else [self.cells[i] for i in comp]
            cells += parts
            directions += [float(thetas[comp[0]])] * len(parts)
        return tuple(cells), tuple(directions)

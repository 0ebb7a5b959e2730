"""Real routes of team cells: each cell planned once per launch pose, in worker processes.

A cell's route is the single-vehicle planner's (`plan_coverage`, without bridges: a gap outside
a team cell is mostly a neighbour's cell). `_Routes` caches routes by launch pose, end pose and
the cell's normal form (vehicles launched together share them) and, with a pool, plans the
routes asked for next side by side, taking them in the order asked exactly as if planned then.
A candidate cell the planner cannot fly, or whose route strands lanes beside a no-fly zone, is a
rejected candidate, not an error.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from concurrent.futures import BrokenExecutor, Executor, Future
from contextlib import AbstractContextManager
from dataclasses import replace

import shapely
from shapely.geometry import Polygon

from planner.coverage import union_cells
from planner.errors import PlanningError
from planner.path import Pose
from planner.plan import PlanOptions, plan_coverage
from planner.progress import report, within
from planner.route import Route
from planner.team.cutter import _SNAP
from planner.workers import workers

# Worker processes planning cell routes side by side, at most (and no more than the cores).
_WORKERS = 4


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

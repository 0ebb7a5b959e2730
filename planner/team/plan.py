"""One field split among a team and planned: `plan_team`, the team pipeline end to end.

The initial split is always planned, for the `initial` figures; with `reopt` the χ-optimised
split (`team_split`) is planned too, the better of the two is refined with real routes
(`planner.team.refine`), and the best split planned is returned: never worse than the initial
one.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

from shapely.geometry import Polygon

from planner.errors import PlanningError
from planner.path import Pose
from planner.plan import PlanOptions
from planner.route import Route
from planner.team.initial import _prepare
from planner.team.pairwise import _check_search, _chis, anchors, team_split
from planner.team.refine import _REFINE_ROUNDS, _better, _refine
from planner.team.route_model import _model
from planner.team.routes import _Routes, _workers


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

"""The real-route refinement of a team split: cells re-cut with real routes in the loop.

`refine_by_routes` plans the cells with the single-vehicle planner and re-optimises on the
route model fitted to those routes, then moves the cut between the longest route's cell and a
neighbour (`_polish`), trying a few candidate cuts with real routes (chords, and lane-share
cuts). A new split is kept only if its longest real route is shorter (and, for gains under 1 %,
the routes no less even). This step starts from the best split planned, and also from the most
promising one (the least half-way between its longest and mean route) if that is another.
Balancing moves (`_even`) then re-cut short routes' cells of the better result with longer
neighbours the same way, kept if the lengths grow more even with no route longer than the
longest and the range no wider. Unless the routes are then even to within 4 % (longest / mean),
further rounds of both steps (`_settle`) follow, each with the model fitted to the current
routes, more lane-share cuts and a rejected cut's second route left unplanned: balancing moves
carry work along chains of cells a step at a time (a -> b, then b -> c) and the longest route's
cell then sheds work to the cells they evened out. Bounded by counts of planned routes, not by
time (an explicit time budget is the only exception), so the result is deterministic.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from planner.errors import PlanningError
from planner.path import Pose
from planner.plan import PlanOptions
from planner.route import Route
from planner.team.pairwise import _GAIN, _check_search, _gain, _optimise, _Team
from planner.team.route_model import _model, _RouteModel, _union
from planner.team.routes import _Routes, _workers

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
# A shorter longest route by less than this fraction is within the tour heuristic's own noise:
# such a split is taken only if it is also no less even.
_MEANINGFUL = 0.01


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
    then the local step (`_polish`) from the best split planned, and from the most promising
    one (`_promise`; `others` are more planned splits) if that is another; then balancing moves
    (`_even`) and further rounds of both (`_settle`) from the better result, which is
    returned."""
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
    got = _polish(area, best, planner, model, k_samples, deadline)
    # ties go to the best split (listed first)
    top = min([best, *planned], key=lambda s: _promise(s[1]))
    if top is not best:
        other = _polish(area, top, planner, model, k_samples, deadline)
        if _better(other[1], got[1]):
            got = other
    # Balancing moves on the better branch alone: on the losing one they were planned routes
    # for nothing (6 of the 33 on the 1093 ha field with 20 holes for 4 vehicles)
    return _settle(area, _even(area, got, *local), *local)


def _even_enough(routes: Sequence[Route]) -> bool:
    """Whether the longest route is within _EVEN_ENOUGH of the mean (no balancing move could
    shorten it by more)."""
    lengths = [r.total_length for r in routes]
    return max(lengths) <= (1.0 + _EVEN_ENOUGH) * sum(lengths) / len(lengths)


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
        if _even_enough(routes):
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
    re-fitted to every route planned, so a rejected round teaches the next. The local step runs
    from the best split planned and, if another, from the most promising one (`_refine`);
    balancing moves (`_even`, at most _EVEN_PLANS new routes) then even the better result's
    routes out, the longest no longer and the range no wider; further rounds of both
    (`_settle`, at most _SETTLE_PLANS new routes) follow unless its routes are even to within
    _EVEN_ENOUGH. `routes` are the cells' routes if already planned. Returns cells and routes
    per vehicle.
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

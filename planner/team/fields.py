"""A team over several fields: pieces of the fields allotted to the vehicles.

`plan_team` (planner.team.plan) splits one field. A job of several fields (paddocks apart from
each other) is shared out in pieces instead: each field whole, or, where a field alone is more
than its share of the work, cut into area-balanced cells (`initial_split`). Piece counts are
tried step by step (the field with the most work per piece cut once more); for each, the pieces
go to the vehicles greedily, largest first, each to the vehicle it leaves least loaded (its
estimated work plus the transit to the piece; pieces of one field to different vehicles while
there are vehicles without one), and every vehicle flies its pieces as one single-vehicle route
(`plan_coverage` over its pieces). The counts least loaded by estimate are planned, each field
shared by several vehicles is re-cut in pieces sized to even their routes out (`initial_split`
with shares, kept if the longest route gets shorter), and the counts with the shortest longest
route are kept. Then moves of single pieces from the longest route's vehicle to another, planned
for real, are kept while they shorten the longest route, at most _MOVE_PLANS routes planned. A
step whose route cannot be planned is not taken. Deterministic: ties go to the lower index.

A piece's work is estimated from the field's own route, planned alone from its nearest launch
point: the route's length without its first transit, shared by area among the field's pieces.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Point, Polygon

from planner.errors import PlanningError
from planner.path import Pose, path_length
from planner.plan import PlanOptions
from planner.route import Route
from planner.team.assign import assign_matrix
from planner.team.chi import chi
from planner.team.initial import initial_split
from planner.team.routes import cell_options, plan_cells, strands
from planner.workers import result, submit, workers

# piece counts planned for real and re-cut (the best by estimate)
_CANDIDATES = 2
# rounds of re-cutting the fields shared by several vehicles to even their routes out
_RECUT_ROUNDS = 2
# routes planned for the moves of pieces between vehicles, at most
_MOVE_PLANS = 16
# worker processes for routes planned side by side
_WORKERS = 4


@dataclass(frozen=True)
class FieldsTeamPlan:
    """Pieces and a route per vehicle, with the team's figures and the first allotment's."""

    pieces: tuple[tuple[Polygon, ...], ...]  # per vehicle
    routes: tuple[Route, ...]
    chi: tuple[float, ...]  # per vehicle: the sum of its pieces' χ
    initial: dict  # makespan_m, balance, range_m of the allotment flown without re-optimising
    makespan_m: float
    balance: float
    range_m: float
    metrics: dict = field(default_factory=dict, compare=False)


def _figures(routes: Sequence[Route]) -> dict:
    lengths = [r.total_length for r in routes]
    return {
        "makespan_m": max(lengths),
        "balance": max(lengths) / (sum(lengths) / len(lengths)),
        "range_m": max(lengths) - min(lengths),
    }


def plan_team_fields(
    fields: Sequence[Polygon],
    starts: Sequence[Pose],
    options: PlanOptions,
    *,
    nofly: Sequence[Polygon] = (),
    ends: Sequence[Pose | None] | None = None,
    reopt: bool = True,
    drawn: Sequence[Polygon | MultiPolygon] | None = None,
    pinned: bool = False,
) -> FieldsTeamPlan:
    """Share `fields` out among the vehicles launched at `starts` (see the module's text).

    Without `reopt` the allotment least loaded by estimate is flown as it is (no counts
    planned for real, no re-cuts, no moves). `drawn`: one cell per vehicle (its pieces, one per
    field it takes ground in) instead of the counts tried: assigned to the vehicles (least
    longest estimated load), or if `pinned` drawn[i] is vehicle i's and flown as drawn (a
    re-cut or a move would hand a vehicle ground it was not drawn). Routes are planned side by
    side in worker processes where there are any, with the same result."""
    n = len(starts)
    if n < 1:
        raise PlanningError("a team needs at least one vehicle")
    if drawn is not None and len(drawn) != n:
        raise PlanningError(f"{len(drawn)} drawn cells for {n} vehicles")
    ends_ = list(ends) if ends is not None else [None] * n
    with workers(_WORKERS) as pool:
        return _share_out(
            fields, starts, options, nofly, ends_, reopt and not pinned, pool, drawn, pinned
        )


def _share_out(
    fields: Sequence[Polygon],
    starts: Sequence[Pose],
    options: PlanOptions,
    nofly: Sequence[Polygon],
    ends_: Sequence[Pose | None],
    reopt: bool,
    pool: Executor | None,
    drawn: Sequence[Polygon | MultiPolygon] | None,
    pinned: bool,
) -> FieldsTeamPlan:
    """`plan_team_fields` with the workers' pool (None: in turn)."""
    n = len(starts)
    opts = cell_options(options)
    # every field's holes: a piece's lanes must not reach into a neighbouring piece's hole
    holes = [Polygon(r) for f in fields for r in f.interiors]
    planned = 0

    errors: list[str] = []

    def routes_of(
        jobs: Sequence[tuple[int, Sequence[Polygon]]], lenient: bool = False
    ) -> list[Route] | None:
        """Routes of vehicles over polygons, (v, polygons) each, side by side in the workers;
        None if one cannot be planned (why is kept in `errors`), or unless `lenient` if one
        strands lanes (`strands`)."""
        nonlocal planned
        planned += len(jobs)
        args = [(list(polys), starts[v], opts, nofly, ends_[v], holes) for v, polys in jobs]
        started = [submit(pool, plan_cells, *a) for a in args]
        got = [result(job, plan_cells, *a) for job, a in zip(started, args, strict=True)]
        errors.extend(e for _, e in got if e is not None)
        if not lenient and any(strands(r) for r, _ in got):
            errors.append("a lane beside a no-fly zone cannot be reached")
            return None
        routes = [r for r, _ in got if r is not None]
        return routes if len(routes) == len(got) else None

    def nearest(poly: Polygon) -> int:
        return min(range(n), key=lambda v: (poly.distance(Point(starts[v][:2])), v))

    # work of each field: its own route without the transit to it
    alone = routes_of([(nearest(f), [f]) for f in fields], lenient=True)
    if alone is None:
        raise PlanningError(f"a field cannot be planned: {errors[0]}")
    work = [max(r.total_length - path_length(r.transitions[0]), 1.0) for r in alone]
    share = sum(work) / n
    # The fields' piece counts: the field with the most work per piece gets one piece more,
    # step by step, from one piece each up to twice as many pieces as vehicles; the
    # _CANDIDATES counts whose allotments are least loaded by estimate are planned, and the
    # one with the shortest longest route is kept (the fewest pieces on a tie).
    counts = [1] * len(fields)
    cuts: dict[tuple[int, int], tuple[Polygon, ...]] = {}  # (field, count) -> its cells
    tried: list[tuple[float, int, list, list]] = []
    if drawn is not None:
        pieces, allotted = _drawn(fields, drawn, work, starts, pinned)
        tried.append((0.0, len(pieces), pieces, allotted))
    while drawn is None:
        if sum(counts) >= n:
            pieces = _pieces(fields, counts, work, cuts)
            allotted, load = _allot(pieces, starts, n)
            tried.append((round(max(load), 6), len(pieces), pieces, allotted))
        k = max(range(len(fields)), key=lambda i: (work[i] / counts[i], -i))
        if counts[k] >= n or sum(counts) >= 2 * n or work[k] / counts[k] < 0.25 * share:
            break
        try:
            cuts[k, counts[k] + 1] = initial_split(fields[k], counts[k] + 1, options.spacing)
        except PlanningError:
            break  # the field cannot be cut in more whole cells
        counts[k] += 1
    if not tried:
        raise PlanningError(
            f"{len(fields)} fields cannot be cut into pieces for {n} vehicles: use fewer vehicles"
        )
    tried.sort(key=lambda t: t[:2])

    def recut(pieces: list, allotted: list[list[int]], routes: list[Route]) -> tuple[list, list]:
        """Each field shared by several vehicles re-cut so that their routes come out even: a
        piece's work is in proportion to its area, and each vehicle's piece is sized to bring
        it to the level that shares the field's work out (`initial_split` with those shares).
        Fields with the longest routes' vehicles first; a re-cut is kept if the longest route
        gets shorter; _RECUT_ROUNDS rounds."""
        owner = {p: v for v in range(n) for p in allotted[v]}
        for _ in range(_RECUT_ROUNDS):
            improved = False
            lengths = [r.total_length for r in routes]
            shared = sorted(
                {f for _, f, _ in pieces if len(_of(pieces, f)) > 1},
                key=lambda f: (-max(lengths[owner[p]] for p in _of(pieces, f)), f),
            )
            for f in shared:
                idx = _of(pieces, f)
                owners = [owner[p] for p in idx]
                if len(set(owners)) < len(owners):
                    continue  # one vehicle flies two of its pieces: no level to share
                lengths = [r.total_length for r in routes]
                density = work[f] / fields[f].area
                other = [
                    lengths[v] - density * pieces[p][0].area
                    for p, v in zip(idx, owners, strict=True)
                ]
                level = (work[f] + sum(other)) / len(idx)
                floor = 0.05 * work[f] / len(idx)
                try:
                    cells = initial_split(
                        fields[f], len(idx), options.spacing, [max(floor, level - o) for o in other]
                    )
                except PlanningError:
                    continue
                trial = list(pieces)
                for p, c in zip(idx, cells, strict=True):
                    trial[p] = (c, f, work[f] * c.area / fields[f].area)
                jobs = [(v, [trial[q][0] for q in allotted[v]]) for v in owners]
                made = routes_of(jobs)
                if made is None:
                    continue
                got = dict(zip(owners, made, strict=True))
                new = [got.get(v, r) for v, r in enumerate(routes)]
                if max(r.total_length for r in new) < max(lengths) - 1e-6:
                    pieces, routes, improved = trial, new, True
            if not improved:
                break
        return pieces, routes

    chosen = None
    first: tuple[Route, ...] = ()  # the allotment flown without re-optimisation
    for _, size, pieces, allotted in tried[: _CANDIDATES if reopt else 1]:
        got = routes_of([(v, [pieces[p][0] for p in allotted[v]]) for v in range(n)])
        if got is None:
            continue
        first = first or tuple(got)
        if reopt:
            pieces, got = recut(pieces, allotted, got)
        key = (round(max(r.total_length for r in got), 6), size)
        if chosen is None or key < chosen[0]:
            chosen = (key, pieces, allotted, got)
    if chosen is None and tried:
        # the first allotment, leaving out lanes boxed in beside no-fly zones if it must
        _, size, pieces, allotted = tried[0]
        got = routes_of([(v, [pieces[p][0] for p in allotted[v]]) for v in range(n)], True)
        if got is not None:
            first = tuple(got)
            chosen = ((round(max(r.total_length for r in got), 6), size), pieces, allotted, got)
    if chosen is None:
        raise PlanningError(f"a vehicle's pieces cannot be planned: {errors[-1]}")
    _, pieces, allotted, routes = chosen
    # moves of single pieces from the longest route's vehicle, planned for real
    budget = planned + (_MOVE_PLANS if reopt else 0)
    while planned < budget:
        lengths = [r.total_length for r in routes]
        top = max(range(n), key=lambda v: (lengths[v], -v))
        best = None
        movable = allotted[top] if len(allotted[top]) > 1 else []
        for p in sorted(movable, key=lambda p: (-pieces[p][2], p)):
            for v in sorted(range(n), key=lambda v: (lengths[v], v)):
                if v == top or planned + 2 > budget:
                    continue
                rest = [pieces[q][0] for q in allotted[top] if q != p]
                more = [pieces[q][0] for q in (*allotted[v], p)]
                made = routes_of([(top, rest), (v, more)])
                if made is None:
                    continue
                a, b = made
                if max(a.total_length, b.total_length) < lengths[top] - 1e-6:
                    best = (p, v, a, b)
                    break
            if best is not None:
                break
        if best is None:
            break
        p, v, a, b = best
        allotted[top] = [q for q in allotted[top] if q != p]
        allotted[v] = [*allotted[v], p]
        routes[top], routes[v] = a, b
    mine = tuple(tuple(pieces[p][0] for p in allotted[v]) for v in range(n))
    chis = tuple(
        float(sum(chi(c, starts[v][:2], options.spacing, c2=options.c2) for c in mine[v]))
        for v in range(n)
    )
    fig = _figures(routes)
    return FieldsTeamPlan(
        pieces=mine,
        routes=tuple(routes),
        chi=chis,
        initial=_figures(first),
        makespan_m=fig["makespan_m"],
        balance=fig["balance"],
        range_m=fig["range_m"],
        metrics={"routes_planned": planned, "pieces": len(pieces)},
    )


def _pieces(
    fields: Sequence[Polygon],
    counts: Sequence[int],
    work: Sequence[float],
    cuts: dict[tuple[int, int], tuple[Polygon, ...]],
) -> list[tuple[Polygon, int, float]]:
    """(piece, its field, its estimated work) for fields cut in `counts` area-balanced cells
    (`cuts`: the cells of (field, count), made by `initial_split`)."""
    out = []
    for i, (f, m) in enumerate(zip(fields, counts, strict=True)):
        cells = cuts[i, m] if m > 1 else (f,)
        out += [(c, i, work[i] * c.area / f.area) for c in cells]
    return out


def _drawn(
    fields: Sequence[Polygon],
    drawn: Sequence[Polygon | MultiPolygon],
    work: Sequence[float],
    starts: Sequence[Pose],
    pinned: bool,
) -> tuple[list[tuple[Polygon, int, float]], list[list[int]]]:
    """The pieces of drawn cells and the allotment: cell i to vehicle i if `pinned`, else the
    assignment of the least longest (then least total) estimated load, work plus twice the
    distance from the launch point."""
    pieces: list[tuple[Polygon, int, float]] = []
    of_cell: list[list[int]] = []
    for cell in drawn:
        mine = []
        for part in shapely.get_parts(cell):
            f = max(range(len(fields)), key=lambda k: (fields[k].intersection(part).area, -k))
            mine.append(len(pieces))
            pieces.append((part, f, work[f] * part.area / fields[f].area))
        of_cell.append(mine)
    n = len(starts)
    if pinned:
        return pieces, of_cell
    load = np.array(
        [
            [
                sum(pieces[p][2] for p in of_cell[c])
                + 2.0 * drawn[c].distance(Point(starts[v][:2]))
                for c in range(n)
            ]
            for v in range(n)
        ]
    )
    order = assign_matrix(load)
    return pieces, [of_cell[order[v]] for v in range(n)]


def _of(pieces: Sequence[tuple[Polygon, int, float]], f: int) -> list[int]:
    """The indices of field f's pieces, in sweep order."""
    return [p for p, (_, g, _) in enumerate(pieces) if g == f]


def _allot(
    pieces: Sequence[tuple[Polygon, int, float]], starts: Sequence[Pose], n: int
) -> tuple[list[list[int]], list[float]]:
    """Pieces per vehicle: largest first, each to the vehicle it leaves least loaded (work plus
    twice the distance from the vehicle's launch point or nearest piece to it); a vehicle
    without a piece first while there are such, and a field's pieces to different vehicles
    where that is possible."""
    load = [0.0] * n
    allotted: list[list[int]] = [[] for _ in range(n)]
    for p in sorted(range(len(pieces)), key=lambda p: (-pieces[p][2], p)):
        poly, fld, w = pieces[p]

        def cost(v: int, poly=poly, w=w) -> float:
            near = [Point(starts[v][:2]), *(pieces[q][0] for q in allotted[v])]
            return load[v] + w + 2.0 * min(poly.distance(g) for g in near)

        idle = [v for v in range(n) if not allotted[v]]
        apart = [v for v in range(n) if all(pieces[q][1] != fld for q in allotted[v])]
        free = [v for v in idle if v in apart] or idle or apart or list(range(n))
        v = min(free, key=lambda v: (cost(v), v))
        load[v] = cost(v)
        allotted[v].append(p)
    return allotted, load

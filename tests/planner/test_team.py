"""Team planning: χ by hand, optimal assignment, exact partitions, re-optimisation, team plans."""

from __future__ import annotations

import itertools
import math
import os

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon, box
from shapely.geometry.polygon import orient
from test_decompose import orthogonal_polygon, star_polygon

from geo.errors import InputError
from geo.validate import team_cells
from planner.coverage import coverage_fraction, union_cells
from planner.errors import PlanningError
from planner.plan import PlanOptions
from planner.progress import reporting
from planner.team import (
    ChiTerms,
    TeamPlan,
    TeamSplit,
    anchors,
    assign,
    assign_matrix,
    cell_options,
    chi,
    chi_terms,
    initial_split,
    plan_team,
    refine_by_routes,
    team_split,
)
from planner.team import routes as team_routes
from planner.team.pairwise import _Objective, _Team
from planner.team.refine import _even_enough, _pair_routes, _promise, _settle
from planner.team.route_model import _lane_pieces, _model
from planner.team.routes import _Routes

# Cells partition the field: gaps and overlaps below 0.01 % of its area (the rule).
PARTITION_TOL = 1e-4
# Cut samples per family in the tests that plan real routes (the default 100 only costs time).
K_PLAN = 30


def assert_partition(area: Polygon, cells: tuple[Polygon, ...], n: int) -> None:
    """n valid single-polygon cells, exterior CCW, union = area, no overlaps (0.01 %)."""
    assert len(cells) == n
    for cell in cells:
        assert isinstance(cell, Polygon)
        assert cell.is_valid, shapely.is_valid_reason(cell)
        assert cell.exterior.is_ccw
        assert cell.area > 0.0
    gap = union_cells(cells).symmetric_difference(area).area
    overlap = sum(c.area for c in cells) - union_cells(cells).area
    assert gap < PARTITION_TOL * area.area
    assert overlap < PARTITION_TOL * area.area


# --- χ ---------------------------------------------------------------------------------------


def test_chi_of_a_square_by_hand() -> None:
    # 100 m square, lane spacing 20 m: r = 10 m, alpha_min = 100 m, theta_max = 90° (csc = 1).
    sq = box(0, 0, 100, 100)
    terms = chi_terms(sq, (-30.0, 50.0), 20.0)
    # F1: twice the 30 m from the launch point to the left side.
    assert terms.f1 == pytest.approx(60.0)
    # A_uncovered^max = ceil(100 / 10) * 10² * (4 csc 90° - π) = 1000 (4 - π).
    a_unc = 10 * 100.0 * (4.0 - math.pi)
    assert terms.f2 == pytest.approx((10_000.0 - a_unc) / 10.0)
    # Contours at 10 and 30 m inside (50 m would be the centre point): 2 x 360°.
    assert terms.f3 == pytest.approx(2 * 2.0 * math.pi)
    assert chi(sq, (-30.0, 50.0), 20.0) == pytest.approx(60.0 + 914.159265, abs=1e-5)
    assert chi(sq, (-30.0, 50.0), 20.0, c1=2.0, c2=3.0) == pytest.approx(
        2.0 * (terms.f1 + terms.f2) + 3.0 * terms.f3
    )
    assert terms.value(2.0, 3.0) == pytest.approx(chi(sq, (-30.0, 50.0), 20.0, c1=2.0, c2=3.0))


def test_chi_terms_of_other_shapes() -> None:
    # A launch point inside the cell is no distance away.
    assert chi_terms(box(0, 0, 100, 100), (50.0, 50.0), 20.0).f1 == 0.0
    # 200 x 100: alpha_min is still 100 (ten lane ends' worth of uncovered corners).
    rect = chi_terms(box(0, 0, 200, 100), (0.0, -40.0), 20.0)
    assert rect.f1 == pytest.approx(80.0)
    assert rect.f2 == pytest.approx((20_000.0 - 1000.0 * (4.0 - math.pi)) / 10.0)
    # Right isosceles triangle: edge lines at 0°, 90°, 135°; the widest angle between two is 90°.
    tri = Polygon([(0, 0), (100, 0), (0, 100)])
    alpha = 100.0 / math.sqrt(2.0)  # across the hypotenuse
    want = (tri.area - math.ceil(alpha / 10.0) * 100.0 * (4.0 - math.pi)) / 10.0
    assert chi_terms(tri, (0.0, 0.0), 20.0).f2 == pytest.approx(want)
    # Equilateral triangle: every pair of edge lines meets at 60° (csc 60° = 2 / sqrt 3).
    eq = Polygon([(0, 0), (100, 0), (50, 50 * math.sqrt(3.0))])
    alpha = 50 * math.sqrt(3.0)
    a_unc = math.ceil(alpha / 10.0) * 100.0 * (4.0 * 2.0 / math.sqrt(3.0) - math.pi)
    assert chi_terms(eq, (0.0, 0.0), 20.0).f2 == pytest.approx((eq.area - a_unc) / 10.0)
    # A strip thinner than its uncovered corners: F2 is a lower bound, never below zero.
    assert chi_terms(box(0, 0, 5, 5), (0.0, 0.0), 20.0).f2 == 0.0
    assert isinstance(rect, ChiTerms)
    with pytest.raises(PlanningError, match="spacing"):
        chi(box(0, 0, 1, 1), (0.0, 0.0), 0.0)


# --- assignment ------------------------------------------------------------------------------


def brute_force(cost: np.ndarray) -> tuple[float, float]:
    """(bottleneck, sum) of the best assignment, by enumeration."""
    n = len(cost)
    return min(
        (max(cost[i, p[i]] for i in range(n)), sum(cost[i, p[i]] for i in range(n)))
        for p in itertools.permutations(range(n))
    )


@pytest.mark.parametrize("brute_force_max", [8, 0])
@pytest.mark.parametrize("seed", range(12))
def test_assignment_is_optimal(seed: int, brute_force_max: int) -> None:
    rng = np.random.default_rng(seed)
    n = 2 + seed % 6
    # Integer costs make ties (equal bottlenecks) common: the sum must break them.
    cost = rng.integers(0, 6, (n, n)).astype(float) if seed % 2 else rng.uniform(0, 100, (n, n))
    got = assign_matrix(cost, brute_force_max=brute_force_max)
    assert sorted(got) == list(range(n))
    picked = [cost[i, got[i]] for i in range(n)]
    want = brute_force(cost)
    assert max(picked) == pytest.approx(want[0])
    assert sum(picked) == pytest.approx(want[1])


def test_assignment_by_chi_follows_the_launch_points() -> None:
    cells = [box(0, 0, 100, 100), box(100, 0, 200, 100), box(200, 0, 300, 100)]
    starts = [(350.0, 50.0), (-50.0, 50.0), (150.0, 150.0)]
    assert assign(cells, starts, 20.0) == [2, 0, 1]
    with pytest.raises(PlanningError, match="vehicles"):
        assign(cells, starts[:2], 20.0)


# --- initial split ---------------------------------------------------------------------------


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(5, 24),
    n_holes=st.integers(0, 3),
    vehicles=st.integers(2, 6),
)
def test_initial_split_partitions_random_star_fields(
    seed: int, n: int, n_holes: int, vehicles: int
) -> None:
    poly = star_polygon(seed, n, n_holes)
    cells = initial_split(poly, vehicles, 40.0)
    assert_partition(poly, cells, vehicles)


# found by this test in CI: the floating overlay took the field's rest and the second strip,
# two near-identical triangles, to be disjoint (libgeos/geos#1344)
@example(seed=5, n=5, n_holes=0, cuts=[0.25], angle=2.3140259834834764)
@example(seed=0, n=5, n_holes=0, cuts=[0.0, 4.912416708786957e-12], angle=0.0)
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(5, 24),
    n_holes=st.integers(0, 3),
    cuts=st.lists(st.floats(-0.9, 0.9), min_size=1, max_size=5, unique=True),
    angle=st.floats(0.0, math.pi),
)
def test_drawn_cells_partition_random_fields_or_are_refused(
    seed: int, n: int, n_holes: int, cuts: list[float], angle: float
) -> None:
    # Strips drawn past the field across a random direction, cut at random places: either
    # they come back clipped as a partition the team planner takes, or a strip falls in two
    # pieces of the field (a non-convex field) and is refused by name.
    poly = star_polygon(seed, n, n_holes)
    c, s = math.cos(angle), math.sin(angle)
    edges = [-2000.0, *sorted(1000.0 * x for x in cuts), 2000.0]
    drawn = [
        Polygon(
            [(c * u - s * v, s * u + c * v) for u, v in [(a, -2e3), (b, -2e3), (b, 2e3), (a, 2e3)]]
        )
        for a, b in zip(edges[:-1], edges[1:], strict=True)
    ]
    drawn = [d for d in drawn if d.intersection(poly).area > 0.0]
    wheres = [f"cell {k}" for k in range(len(drawn))]
    try:
        cells = team_cells([poly], drawn, wheres, lambda x, y: (x, y))
    except InputError as e:
        assert "separate parts of the field" in str(e) or "a sliver" in str(e), str(e)
        return
    assert_partition(poly, cells, len(drawn))
    if len(cells) > 1:
        split = team_split(
            poly, [(0.0, 0.0)] * len(cells), 40.0, initial=cells, pinned=True, reopt=False
        )
        assert all(a.equals(b) for a, b in zip(split.cells, cells, strict=True))


# found by this test: the 2 : 3 share left a 10 ha L no chord halves; 3 : 2 does
@example(seed=1000001, n_rects=4, n_holes=0, angle=math.pi / 2, vehicles=5)
@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    n_rects=st.integers(2, 7),
    n_holes=st.integers(0, 3),
    angle=st.sampled_from([0.0, 1e-7, math.pi / 2, 0.3, 2.0]),
    vehicles=st.integers(2, 6),
)
def test_initial_split_partitions_random_orthogonal_fields(
    seed: int, n_rects: int, n_holes: int, angle: float, vehicles: int
) -> None:
    poly = orthogonal_polygon(seed, n_rects, n_holes, angle)
    cells = initial_split(poly, vehicles, 40.0)
    assert_partition(poly, cells, vehicles)


def test_initial_split_is_area_balanced_bands_of_lanes() -> None:
    # 1000 x 400 with a hole: lanes run along x (min altitude 400 m across y), so the bands do.
    field = orient(box(0, 0, 1000, 400).difference(box(450, 150, 550, 250)), 1.0)
    cells = initial_split(field, 4, 40.0)
    assert_partition(field, cells, 4)
    for cell in cells:
        assert cell.area == pytest.approx(field.area / 4, rel=1e-6)
        minx, _, maxx, _ = cell.bounds
        assert (minx, maxx) == pytest.approx((0.0, 1000.0))
    assert initial_split(field, 1, 40.0) == (field,)
    with pytest.raises(PlanningError, match="at least 1"):
        initial_split(field, 0, 40.0)


# --- team split (Algorithms 4-7) -------------------------------------------------------------


def starts_around(poly: Polygon, n: int, seed: int) -> list[tuple[float, float]]:
    """n launch points on a circle around the polygon's bounding box."""
    minx, miny, maxx, maxy = poly.bounds
    cx, cy = (minx + maxx) / 2, (miny + maxy) / 2
    radius = 0.6 * math.hypot(maxx - minx, maxy - miny)
    phase = np.random.default_rng(seed).uniform(0, 2 * math.pi)
    return [
        (cx + radius * math.cos(phase + 2 * math.pi * k / n), cy + radius * math.sin(phase + k))
        for k in range(n)
    ]


# found by this test: despiking a pair's union cascaded into 3059 m² of real area (a gap)
@example(seed=172, n=11, n_holes=3, vehicles=3, search="dfs")
# found by this test: GEOS's unary union dropped a whole cell of this split (`union_cells`)
@example(seed=66674, n=14, n_holes=2, vehicles=3, search="dfs")
# found by this test in CI: a pairwise union dropped a whole cell (libgeos/geos#1344)
@example(seed=284387, n=7, n_holes=2, vehicles=5, search="dfs")
@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(5, 16),
    n_holes=st.integers(0, 3),
    vehicles=st.integers(2, 6),
    search=st.sampled_from(["dfs", "bfs"]),
)
def test_team_split_partitions_and_never_raises_max_chi(
    seed: int, n: int, n_holes: int, vehicles: int, search: str
) -> None:
    poly = star_polygon(seed, n, n_holes)
    starts = starts_around(poly, vehicles, seed)
    split = team_split(poly, starts, 40.0, k_samples=12, search=search, time_budget_s=1.0)
    assert isinstance(split, TeamSplit)
    assert_partition(poly, split.cells, vehicles)
    assert_partition(poly, split.initial_cells, vehicles)
    assert max(split.chi) <= max(split.initial_chi) + 1e-9
    assert split.chi == pytest.approx(
        [chi(c, s, 40.0) for c, s in zip(split.cells, starts, strict=True)]
    )


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    n_rects=st.integers(2, 6),
    n_holes=st.integers(1, 3),
    vehicles=st.integers(2, 5),
)
def test_team_split_partitions_orthogonal_fields_with_holes(
    seed: int, n_rects: int, n_holes: int, vehicles: int
) -> None:
    poly = orthogonal_polygon(seed, n_rects, n_holes, 0.3)
    split = team_split(poly, starts_around(poly, vehicles, seed), 40.0, k_samples=12)
    assert_partition(poly, split.cells, vehicles)
    assert max(split.chi) <= max(split.initial_chi) + 1e-9


def test_reoptimisation_balances_a_rectangle() -> None:
    # All four vehicles from the south-west: the far cells must shrink.
    field = box(0, 0, 1200, 400)
    starts = [(-100.0, -100.0)] * 4
    for search in ("dfs", "bfs"):
        split = team_split(field, starts, 40.0, search=search, k_samples=30)
        assert_partition(field, split.cells, 4)
        assert max(split.chi) < max(split.initial_chi) - 1.0
        # Balanced to within a fraction of a percent of the estimate.
        assert max(split.chi) - min(split.chi) < 0.01 * max(split.chi)


def test_pair_whose_union_encloses_a_hole_is_reoptimised() -> None:
    # The thesis's Figure 5.7 case: two cells meet on both sides of a hole, so their union has
    # the hole inside it. The right cell is far costlier for launch points on the left.
    field = orient(box(0, 0, 300, 100).difference(box(140, 40, 160, 60)), 1.0)
    left = orient(box(0, 0, 150, 100).difference(box(140, 40, 160, 60)), 1.0)
    right = orient(box(150, 0, 300, 100).difference(box(140, 40, 160, 60)), 1.0)
    assert len(shapely.union(left, right).interiors) == 1
    starts = [(-50.0, 50.0), (-50.0, 60.0)]
    split = team_split(field, starts, 20.0, initial=[left, right])
    assert_partition(field, split.cells, 2)
    assert max(split.chi) < max(split.initial_chi) - 100.0
    assert max(split.chi) - min(split.chi) < 0.01 * max(split.chi)


def test_pair_with_a_hole_inside_one_cell_is_reoptimised() -> None:
    # The hole lies wholly inside the costly cell; the new cut may pass through it.
    field = orient(box(0, 0, 300, 100).difference(box(200, 30, 240, 70)), 1.0)
    left = box(0, 0, 100, 100)
    right = orient(box(100, 0, 300, 100).difference(box(200, 30, 240, 70)), 1.0)
    split = team_split(field, [(-50.0, 50.0), (-50.0, 50.0)], 20.0, initial=[left, right])
    assert_partition(field, split.cells, 2)
    assert max(split.chi) < max(split.initial_chi) - 100.0


def test_reoptimisation_terminates() -> None:
    # Strict decrease, a step cap and the time budget all stop the search.
    field = orient(box(0, 0, 600, 300).difference(box(250, 100, 350, 200)), 1.0)
    starts = [(-50.0, -50.0), (650.0, -50.0), (650.0, 350.0)]
    cells = initial_split(field, 3, 30.0)
    team = _Team(field, cells, _Objective(starts, 30.0, 1.0, 0.0), 20)
    steps = team.run("dfs")
    assert 0 < steps <= 60 * 3
    # A second run from the result finds nothing more to do.
    again = _Team(field, team.cells, _Objective(starts, 30.0, 1.0, 0.0), 20)
    assert again.run("dfs") == 0
    # No time at all: the initial split comes back unchanged.
    split = team_split(field, starts, 30.0, time_budget_s=0.0)
    assert all(a.equals(b) for a, b in zip(split.cells, split.initial_cells, strict=True))
    assert split.chi == split.initial_chi


def test_team_split_rejects_bad_input() -> None:
    field = box(0, 0, 100, 100)
    with pytest.raises(PlanningError, match="search"):
        team_split(field, [(0.0, 0.0)] * 2, 20.0, search="best")
    with pytest.raises(PlanningError, match="k_samples"):
        team_split(field, [(0.0, 0.0)] * 2, 20.0, k_samples=0)
    with pytest.raises(PlanningError, match="at least one vehicle"):
        team_split(field, [], 20.0)
    with pytest.raises(PlanningError, match="one Polygon"):
        team_split(shapely.union(box(0, 0, 1, 1), box(5, 5, 6, 6)), [(0.0, 0.0)] * 2, 20.0)
    with pytest.raises(PlanningError, match="partition"):
        team_split(field, [(0.0, 0.0)] * 2, 20.0, initial=[box(0, 0, 50, 100)] * 2)
    one = team_split(field, [(0.0, 0.0)], 20.0)
    assert one.cells == one.initial_cells


# --- team plans (real routes) ----------------------------------------------------------------


@pytest.fixture(scope="module")
def small_team() -> tuple[Polygon, list, PlanOptions, TeamPlan]:
    """Three vehicles from one corner over a 500 x 240 m field with a hole."""
    field = orient(box(0, 0, 500, 240).difference(box(200, 90, 280, 150)), 1.0)
    starts = [(-100.0, -100.0, 0.0)] * 3
    opts = PlanOptions(30.0, 25.0)
    return field, starts, opts, plan_team(field, starts, opts, k_samples=K_PLAN)


def test_team_plan_routes_and_figures(small_team) -> None:
    field, starts, opts, tp = small_team
    assert_partition(field, tp.cells, 3)
    assert len(tp.routes) == len(tp.chi) == 3
    lengths = [r.total_length for r in tp.routes]
    assert tp.lengths == tuple(lengths)
    assert tp.makespan_m == max(lengths)
    assert tp.balance == pytest.approx(max(lengths) / (sum(lengths) / 3))
    assert tp.range_m == pytest.approx(max(lengths) - min(lengths))
    assert tp.max_chi == max(tp.chi) and tp.range_chi == pytest.approx(max(tp.chi) - min(tp.chi))
    assert set(tp.initial) == {"max_chi", "range_chi", "makespan_m", "balance", "range_m"}
    # Never worse than flying the initial split, which reopt=False flies as it is.
    assert tp.makespan_m <= tp.initial["makespan_m"]
    base = plan_team(field, starts, opts, reopt=False, k_samples=K_PLAN)
    assert base.makespan_m == pytest.approx(tp.initial["makespan_m"])
    assert base.balance == pytest.approx(tp.initial["balance"])
    assert base.initial["makespan_m"] == base.makespan_m
    for i, route in enumerate(tp.routes):
        assert route.start == starts[i]
        assert route.transects
    # Together the vehicles' lanes image the field.
    lanes = [(t.entry, t.exit) for r in tp.routes for t in r.transects]
    assert coverage_fraction(field, lanes, opts.spacing) >= 0.995


def test_team_plan_is_deterministic(small_team) -> None:
    field, starts, opts, tp = small_team
    again = plan_team(field, starts, opts, k_samples=K_PLAN)
    assert all(a.equals_exact(b, 0.0) for a, b in zip(tp.cells, again.cells, strict=True))
    assert again.lengths == tp.lengths


def test_team_plan_in_worker_processes_is_the_plan_in_turn(small_team, monkeypatch) -> None:
    # Cell routes planned side by side in forked workers are taken in the order asked for,
    # exactly as if planned then: the same cells, routes and number of routes planned.
    field, starts, opts, tp = small_team
    with team_routes._workers() as pool:
        assert (pool is not None) == (len(os.sched_getaffinity(0)) > 1)
    monkeypatch.setattr(team_routes, "_WORKERS", 0)
    with team_routes._workers() as pool:
        assert pool is None
    alone = plan_team(field, starts, opts, k_samples=K_PLAN)
    assert all(a.equals_exact(b, 0.0) for a, b in zip(tp.cells, alone.cells, strict=True))
    assert alone.lengths == tp.lengths
    assert alone.metrics["routes_planned"] == tp.metrics["routes_planned"]


def test_worker_processes_send_no_progress_reports(tmp_path) -> None:
    # A forked worker inherits the listener of the CLI's progress line; its reports would
    # write over the line from another process.
    log = tmp_path / "reports"

    def listener(step: str, done: int, total: int) -> None:
        with log.open("a") as f:
            f.write(f"{os.getpid()} {step}\n")

    field = orient(box(0, 0, 400, 200), 1.0)
    with reporting(listener):
        plan_team(field, [(-50.0, -50.0, 0.0)] * 2, PlanOptions(30.0, 25.0), k_samples=K_PLAN)
    pids = {line.split()[0] for line in log.read_text().splitlines()}
    assert pids == {str(os.getpid())}


def test_refine_by_routes_never_lengthens_the_longest(small_team) -> None:
    field, starts, opts, _ = small_team
    cells = initial_split(field, 3, opts.spacing)
    base = plan_team(field, starts, opts, reopt=False, initial=cells)
    cells2, routes = refine_by_routes(cells, starts, opts, rounds=2, k_samples=K_PLAN)
    assert_partition(field, cells2, 3)
    assert max(r.total_length for r in routes) <= base.makespan_m + 1e-6
    with pytest.raises(PlanningError, match="vehicles"):
        refine_by_routes(cells, starts[:2], opts)


def test_lane_share_cuts_partition_the_pair() -> None:
    # Two bands of 5 lanes (20 m) over a field with a hole: the cheapest cuts of the pair that
    # share one strip's lanes end to end, each a partition of the pair into two whole cells.
    field = orient(box(0, 0, 400, 200).difference(box(150, 60, 250, 140)), 1.0)
    cells = initial_split(field, 2, 20.0)
    objective = _Objective([(-50.0, -50.0)] * 2, 20.0, 1.0, 0.0, theta=0.5 * math.pi)
    team = _Team(field, cells, objective, K_PLAN)
    shares = team.shares(0, 1, 3)
    assert shares
    for ci, cj in shares:
        assert_partition(field, (ci, cj), 2)
        # a step across one strip: the cut is not parallel to the lanes (along x) throughout
        cut = ci.boundary.intersection(cj.boundary)
        assert cut.length > 0.0
        assert cut.bounds[3] - cut.bounds[1] >= 20.0 - 1e-6
    for ci, _ in team.recuts(0, 1, 2):
        assert abs(ci.area - cells[0].area) > 1e-3 * field.area


def rect_two_holes() -> Polygon:
    """A 400 x 200 m field with two holes across its middle lanes (like thesis-rect-two-holes)."""
    return orient(
        box(-200, -100, 200, 100)
        .difference(box(-140, -40, -60, 40))
        .difference(box(50, -40, 150, 40)),
        1.0,
    )


def test_team_plan_shares_lanes_where_bands_cannot_balance() -> None:
    # Seven lane pieces (two holes across the middle lanes) for two vehicles from one corner:
    # whole bands of lanes leave one vehicle far longer; sharing a strip evens them out.
    field = rect_two_holes()
    starts = [(-300.0, -200.0, 0.0)] * 2
    opts = PlanOptions(40.0, 30.0)
    tp = plan_team(field, starts, opts, k_samples=K_PLAN)
    assert_partition(field, tp.cells, 2)
    assert tp.makespan_m <= tp.initial["makespan_m"]
    assert tp.balance <= 1.10


def test_cell_routes_are_shared_by_vehicles_launched_together() -> None:
    # The same cell with its ring started elsewhere and a vertex in line added is planned once
    # for two vehicles launched from the same pose, and again for a vehicle launched elsewhere.
    cell = orient(box(0, 0, 300, 120), 1.0)
    again = Polygon([(300, 120), (150, 120), (0, 120), (0, 0), (300, 0)])
    starts = [(-50.0, -50.0, 0.0), (-50.0, -50.0, 0.0), (400.0, 200.0, 0.0)]
    planner = _Routes(starts, PlanOptions(30.0, 25.0), [], [None] * 3, [cell])
    first, new = planner.route(0, cell)
    assert new and first is not None and planner.planned == 1
    assert planner.route(1, again) == (first, False)
    assert planner.planned == 1
    other, new = planner.route(2, cell)
    assert new and other is not None and other.start == starts[2]
    assert planner.planned == 2


def test_pair_routes_keep_to_the_cap() -> None:
    # A pair's cut with a route longer than the cap is rejected, its routes planned all the
    # same (they teach the model); under the cap both are given.
    field = orient(box(0, 0, 300, 120), 1.0)
    cells = (orient(box(0, 0, 150, 120), 1.0), orient(box(150, 0, 300, 120), 1.0))
    starts = [(-50.0, -50.0, 0.0), (350.0, -50.0, 0.0)]
    opts = PlanOptions(30.0, 25.0)
    planner = _Routes(starts, opts, [], [None] * 2, [field])
    routes = [planner.route(i, c)[0] for i, c in enumerate(cells)]
    model = _model(starts, [None] * 2, opts.spacing, cells, routes)
    ci, cj = orient(box(0, 0, 200, 120), 1.0), orient(box(200, 0, 300, 120), 1.0)
    planned = planner.planned
    assert _pair_routes(planner, model, (0, ci, 1, cj), 1.0) is None
    assert planner.planned == planned + 2
    got = _pair_routes(planner, model, (0, ci, 1, cj), math.inf)
    assert got is not None and planner.planned == planned + 2
    # lazy: the cell the model rates costlier first, and the other not once that one is over
    ck, cl = orient(box(0, 0, 250, 120), 1.0), orient(box(250, 0, 300, 120), 1.0)
    assert _pair_routes(planner, model, (0, ck, 1, cl), 1.0, lazy=True) is None
    assert planner.planned == planned + 3
    assert planner.route(0, ck)[1] is False and planner.route(1, cl)[1] is True
    assert got[0].start == starts[0] and got[1].start == starts[1]
    # the model estimates what it was fitted to: the lanes of vehicle 1's last cell
    assert model.shape(cj) == _lane_pieces(cj, opts.spacing, (model.theta,))


def test_promise_is_half_way_from_the_longest_to_the_mean(small_team) -> None:
    _, _, _, tp = small_team
    lengths = tp.lengths
    assert _promise(tp.routes) == pytest.approx(0.5 * (max(lengths) + sum(lengths) / 3))


def test_loose_lane_share_cuts_step_where_a_band_cut_leaves_parts() -> None:
    # A comb of three teeth joined at the top (lanes along x, 40 m apart): the band cut at
    # y = 40 leaves the teeth apart, so the strict lane-share cuts skip the strips either side
    # of it; the loose ones step in them too (the teeth stay joined through the strip).
    field = orient(
        box(-200, 0, 200, 120).difference(box(-140, -1, -60, 60)).difference(box(50, -1, 150, 60)),
        1.0,
    )
    low = orient(field.intersection(box(-300, -10, 300, 80)), 1.0)
    cells = (low, orient(box(-200, 80, 200, 120), 1.0))
    objective = _Objective([(-300.0, -100.0)] * 2, 40.0, 1.0, 0.0, theta=0.5 * math.pi)

    def steps(loose: bool) -> list[float]:
        team = _Team(field, cells, objective, K_PLAN, loose_shares=loose)
        out = []
        for ci, cj in team.shares(0, 1, 50):
            assert_partition(field, (ci, cj), 2)
            out.append(ci.boundary.intersection(cj.boundary).bounds[1])
        return out

    assert all(y >= 80.0 - 1e-6 for y in steps(False))
    assert any(y < 80.0 - 1e-6 for y in steps(True))


def test_settle_evens_a_split_and_never_lengthens_the_longest() -> None:
    # thesis-rect-two-holes from one corner: one vehicle flies the bottom lane, the other the
    # four lanes broken by the holes. The further rounds shorten the longest route; a split
    # already even to within _EVEN_ENOUGH is returned as it is, nothing planned.
    field = rect_two_holes()
    cells = (
        orient(box(-200, -100, 200, -60), 1.0),
        orient(field.intersection(box(-300, -60, 300, 200)), 1.0),
    )
    starts = [(-300.0, -200.0, 0.0)] * 2
    opts = PlanOptions(40.0, 30.0)
    planner = _Routes(starts, opts, [], [None] * 2, cells)
    routes = tuple(planner.route(i, c)[0] for i, c in enumerate(cells))
    model = _model(starts, [None] * 2, opts.spacing, cells, routes)
    longest = max(r.total_length for r in routes)
    # what decides whether further rounds are made
    assert not _even_enough(routes) and _even_enough(routes[:1] * 2)
    got_cells, got = _settle(field, (cells, routes), planner, model, K_PLAN, None, plans=12)
    assert_partition(field, got_cells, 2)
    assert max(r.total_length for r in got) < longest - 1.0
    planned = planner.planned
    assert _settle(field, (cells, routes[:1] * 2), planner, model, K_PLAN, None) == (
        cells,
        routes[:1] * 2,
    )
    assert planner.planned == planned


def test_team_cells_are_planned_without_bridges():
    opts = PlanOptions(40.0, 30.0)
    assert opts.lane_rules.bridge > 0.0
    cell = cell_options(opts)
    assert cell.lane_rules.bridge == 0.0 and not cell.bridge
    assert cell.lane_rules.min_gap == opts.lane_rules.min_gap and cell.spacing == opts.spacing


def test_pinned_cells_keep_their_vehicles() -> None:
    # Vehicle 0 launches east of the field, vehicle 1 west: left to itself the assignment gives
    # vehicle 0 the east cell; pinned, vehicle 0 keeps the west cell it was drawn, re-optimised
    # or not, and the re-optimisation moves the cut without swapping the cells.
    field, left, right = box(0, 0, 400, 100), box(0, 0, 200, 100), box(200, 0, 400, 100)
    starts = [(500.0, 50.0), (-300.0, 50.0)]
    free = team_split(field, starts, 20.0, initial=[left, right], reopt=False)
    assert free.initial_cells[0].centroid.x > 200.0
    kept = team_split(field, starts, 20.0, initial=[left, right], reopt=False, pinned=True)
    assert kept.cells[0].equals(left) and kept.cells[1].equals(right)
    moved = team_split(field, starts, 20.0, initial=[left, right], pinned=True, k_samples=30)
    assert moved.initial_cells[0].equals(left)
    assert_partition(field, moved.cells, 2)
    assert moved.cells[0].centroid.x < moved.cells[1].centroid.x
    assert all(c.intersects(a) for c, a in zip(moved.cells, anchors([left, right]), strict=True))
    assert max(moved.chi) < max(kept.chi) - 1.0
    with pytest.raises(PlanningError, match="pinned cells need the initial cells"):
        team_split(field, starts, 20.0, pinned=True)


def test_pinned_cells_keep_their_anchors_through_the_route_steps() -> None:
    # Three strips, each pinned to the vehicle launched farthest from it: re-optimised with
    # real routes, every vehicle's cell still holds its strip's anchor.
    field = orient(box(0, 0, 600, 240).difference(box(260, 90, 340, 150)), 1.0)
    strips = [
        orient(box(x0, 0, x1, 240).intersection(field), 1.0)
        for x0, x1 in ((0, 200), (200, 400), (400, 600))
    ]
    starts = [(700.0, 120.0, math.pi), (300.0, -100.0, 0.5 * math.pi), (-100.0, 120.0, 0.0)]
    opts = PlanOptions(30.0, 25.0)
    tp = plan_team(field, starts, opts, initial=strips, pinned=True, k_samples=K_PLAN)
    assert_partition(field, tp.cells, 3)
    assert all(c.intersects(a) for c, a in zip(tp.cells, anchors(strips), strict=True))
    assert tp.makespan_m <= tp.initial["makespan_m"] + 1e-6

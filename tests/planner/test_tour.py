"""Lane tour: optimal against brute force on small instances (abstract costs and the planner's
Dubins transitions), valid, deterministic, forced edges kept, depots handled."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

import planner.tour as tour
from planner.detour import NoFlyMap
from planner.dubins import dubins_path
from planner.errors import PlanningError
from planner.tour import plan_route, solve_lane_tour

R = 50.0


# --------------------------------------------------------------------------------------------
# Abstract costs for solve_lane_tour: Euclidean distance between the run-out and lead-in poses
# plus R times the heading change. Like Dubins lengths they are flip-symmetric.


def lane_poses(a: np.ndarray, b: np.ndarray, lead_in: float = 30.0, run_out: float = 30.0):
    """Run-out poses (leaving through endpoint u) and lead-in poses (entering through v)."""
    d = b - a
    th = np.arctan2(d[:, 1], d[:, 0])
    u = np.column_stack((np.cos(th), np.sin(th)))
    out = np.empty((2 * len(a), 3))
    inn = np.empty((2 * len(a), 3))
    out[0::2, :2], out[0::2, 2] = a - run_out * u, th + math.pi
    out[1::2, :2], out[1::2, 2] = b + run_out * u, th
    inn[0::2, :2], inn[0::2, 2] = a - lead_in * u, th
    inn[1::2, :2], inn[1::2, 2] = b + lead_in * u, th + math.pi
    return out, inn


def pose_cost(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(N, M) Euclidean distance plus R * |heading change| between poses."""
    dist = np.hypot(p[:, None, 0] - q[None, :, 0], p[:, None, 1] - q[None, :, 1])
    return dist + R * np.abs(np.angle(np.exp(1j * (q[None, :, 2] - p[:, None, 2]))))


def costs(a, b, start, end=None, lead_in=30.0, run_out=30.0):
    """(cost, start_cost, end_cost) for lanes a_i -> b_i."""
    out, inn = lane_poses(np.asarray(a, float), np.asarray(b, float), lead_in, run_out)
    c = pose_cost(out, inn)
    s = pose_cost(np.asarray([start], float), inn)[0]
    e = None if end is None else pose_cost(out, np.asarray([end], float))[:, 0]
    return c, s, e


def tour_cost(c, s, e, order, rev) -> float:
    """Objective of a tour, computed independently of the solver."""
    entry = [2 * i + int(r) for i, r in zip(order, rev, strict=True)]
    total = s[entry[0]]
    for u, v in itertools.pairwise(entry):
        total += c[u ^ 1, v]
    return float(total + (0.0 if e is None else e[entry[-1] ^ 1]))


def brute_force(c, s, e) -> float:
    """Minimum over every order and every orientation."""
    k = len(s) // 2
    return min(
        tour_cost(c, s, e, order, rev)
        for order in itertools.permutations(range(k))
        for rev in itertools.product((False, True), repeat=k)
    )


def random_lanes(rng, k, spread=1000.0):
    a = rng.uniform(0, spread, (k, 2))
    return a, a + rng.uniform(-300, 300, (k, 2))


def parallel_lanes(k, spacing, length=500.0, x0=0.0):
    """Vertical lanes at x = x0 + i * spacing, all drawn south to north."""
    a = np.array([[x0 + i * spacing, 0.0] for i in range(k)])
    return a, a + [0.0, length]


def check_valid(order, rev, k):
    assert sorted(order) == list(range(k))
    assert len(rev) == k and all(isinstance(r, bool) for r in rev)


@pytest.fixture
def heuristic(monkeypatch):
    """Send even tiny instances through fast_tsp + polish instead of enumeration."""
    monkeypatch.setattr(tour, "_BRUTE_FORCE_MAX_LANES", 0)


# --------------------------------------------------------------------------------------------
# solve_lane_tour


@pytest.mark.parametrize("seed", range(12))
def test_tiny_cases_are_optimal(seed):
    rng = np.random.default_rng(seed)
    k = 1 + seed % 5
    a, b = random_lanes(rng, k)
    end = None if seed % 2 else (500.0, -400.0, 1.0)
    c, s, e = costs(a, b, (-300.0, 200.0, 0.3), end)
    order, rev = solve_lane_tour(c, s, e)
    check_valid(order, rev, k)
    assert tour_cost(c, s, e, order, rev) == pytest.approx(brute_force(c, s, e), abs=1e-9)


@pytest.mark.parametrize("seed", range(12))
def test_tiny_cases_are_optimal_through_fast_tsp_and_polish(seed, heuristic):
    rng = np.random.default_rng(100 + seed)
    k = 2 + seed % 4
    a, b = random_lanes(rng, k)
    end = None if seed % 2 else (0.0, 0.0, 0.0)
    c, s, e = costs(a, b, (-300.0, 200.0, 0.3), end)
    order, rev = solve_lane_tour(c, s, e, time_budget_s=0.05)
    check_valid(order, rev, k)
    assert tour_cost(c, s, e, order, rev) == pytest.approx(brute_force(c, s, e), rel=1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_random_symmetric_costs_are_optimal(seed, heuristic):
    rng = np.random.default_rng(200 + seed)
    k = 3 + seed % 3
    m = rng.uniform(1, 100, (2 * k, 2 * k))
    c = m + m.T
    s = rng.uniform(1, 100, 2 * k)
    e = rng.uniform(1, 100, 2 * k) if seed % 2 else None
    order, rev = solve_lane_tour(c, s, e, time_budget_s=0.05)
    assert tour_cost(c, s, e, order, rev) == pytest.approx(brute_force(c, s, e), rel=1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_asymmetric_costs_are_priced_exactly(seed, monkeypatch):
    # lead-in != run-out breaks flip symmetry; the polish must use the directed entries.
    rng = np.random.default_rng(300 + seed)
    k = 3 + seed % 3
    a, b = random_lanes(rng, k)
    c, s, e = costs(a, b, (-200.0, 0.0, 0.0), (900.0, 900.0, 2.0), lead_in=5.0, run_out=120.0)
    c = c + rng.uniform(0, 40, c.shape)
    best = brute_force(c, s, e)
    order, rev = solve_lane_tour(c, s, e)
    assert tour_cost(c, s, e, order, rev) == pytest.approx(best, rel=1e-9)
    monkeypatch.setattr(tour, "_BRUTE_FORCE_MAX_LANES", 0)
    order, rev = solve_lane_tour(c, s, e, time_budget_s=0.05)
    check_valid(order, rev, k)
    # fast_tsp sees only the symmetric part: the polished tour is close, not always optimal.
    assert tour_cost(c, s, e, order, rev) <= best * 1.05


def test_local_search_alone_is_valid_and_close_to_fast_tsp():
    rng = np.random.default_rng(7)
    a, b = random_lanes(rng, 60, spread=3000.0)
    c, s, e = costs(a, b, (-500.0, 0.0, 0.0))
    order, rev = solve_lane_tour(c, s, e, time_budget_s=0)
    check_valid(order, rev, 60)
    dx, k = tour._extended_matrix(c, s, e)
    local = tour_cost(c, s, e, order, rev)
    assert local < tour_cost(c, s, e, *tour._greedy(dx, k))
    assert local <= 1.05 * tour_cost(c, s, e, *solve_lane_tour(c, s, e, time_budget_s=0.1))


def test_polish_never_worsens_fast_tsp():
    rng = np.random.default_rng(8)
    a, b = random_lanes(rng, 80, spread=3000.0)
    c, s, e = costs(a, b, (-500.0, 0.0, 0.0))
    dx, k = tour._extended_matrix(c, s, e)
    sym = tour._symmetric(dx, tour._asymmetric(dx))
    search = tour._LocalSearch(dx, sym, k, asym=False)
    for seq in tour._fast_tsp_tours(sym, k, 0.1):
        before = tour._sequence_cost(dx, seq)
        assert tour._sequence_cost(dx, search.polish(seq)) <= before + 1e-9


def test_every_lane_exactly_once():
    rng = np.random.default_rng(9)
    a, b = random_lanes(rng, 45, spread=2000.0)
    c, s, e = costs(a, b, (0.0, 0.0, 0.0), (100.0, 100.0, 0.0))
    order, rev = solve_lane_tour(c, s, e, time_budget_s=0.1)
    check_valid(order, rev, 45)


@pytest.mark.parametrize("k", [6, 9, 30])
def test_same_input_same_output(k):
    a, b = parallel_lanes(k, 2 * R)
    a[::3] += [0.0, 40.0]  # ragged ends: one best tour, not a family of mirror images
    c, s, e = costs(a, b, (-800.0, 250.0, 0.0))
    first = solve_lane_tour(c, s, e, time_budget_s=0.1)
    assert solve_lane_tour(c, s, e, time_budget_s=0.1) == first


def test_local_search_is_deterministic():
    rng = np.random.default_rng(10)
    a, b = random_lanes(rng, 120, spread=4000.0)
    c, s, e = costs(a, b, (-500.0, 0.0, 0.0))
    first = solve_lane_tour(c, s, e, time_budget_s=0)
    assert solve_lane_tour(c, s, e, time_budget_s=0) == first


def test_fast_tsp_matrix_forces_lane_edges():
    import fast_tsp

    rng = np.random.default_rng(11)
    a, b = random_lanes(rng, 40, spread=2000.0)
    c, s, e = costs(a, b, (-500.0, 0.0, 0.0))
    dx, k = tour._extended_matrix(c, s, e)
    q = tour._quantise(tour._symmetric(dx, False), k)
    assert q.dtype == np.uint16 and (q == q.T).all()
    idx = np.arange(2 * k + 2)
    assert (q[idx, idx ^ 1] == 0).all() and (q[idx, idx] == 0).all()
    cycle = fast_tsp.find_tour(q, 0.1)
    where = {node: i for i, node in enumerate(cycle)}
    size = len(cycle)
    for u in range(0, 2 * k + 2, 2):  # lanes and the start-end pair are adjacent in the cycle
        assert (where[u] - where[u + 1]) % size in (1, size - 1)


@pytest.mark.parametrize("seed", range(20))
def test_any_cycle_reads_as_a_tour_of_every_lane(seed):
    # fast_tsp may drop a forced edge: whatever cycle it returns reads as a valid tour
    rng = np.random.default_rng(400 + seed)
    k = 1 + seed % 6
    cycle = [int(x) for x in rng.permutation(2 * k + 2)]
    seq = tour._cycle_to_sequence(cycle, k)
    assert seq is not None and seq[0] == 2 * k and seq[-1] == 2 * k + 1
    body = seq[1:-1]
    assert sorted(body) == list(range(2 * k))
    assert all(body[j] ^ 1 == body[j + 1] for j in range(0, 2 * k, 2))
    assert tour._cycle_to_sequence(cycle[:-1], k) is None


def test_start_far_left_enters_the_nearest_lane():
    a, b = parallel_lanes(20, 80.0, x0=0.0)
    c, s, e = costs(a, b, (-5000.0, 250.0, 0.0))
    order, rev = solve_lane_tour(c, s, e)
    assert order[0] == 0
    # and with the end far to the right the tour finishes on the rightmost lane
    c, s, e = costs(a, b, (-5000.0, 250.0, 0.0), (9000.0, 250.0, 0.0))
    order, _ = solve_lane_tour(c, s, e)
    assert order[0] == 0 and order[-1] == 19


@pytest.mark.parametrize("budget", [0.2, 0.0])
@pytest.mark.parametrize("k", [5, 16, 40])
def test_u_turn_spacing_gives_boustrophedon(k, budget):
    a, b = parallel_lanes(k, 2 * R)
    c, s, e = costs(a, b, (-1000.0, -30.0, 0.0))
    order, rev = solve_lane_tour(c, s, e, time_budget_s=budget)
    assert order == list(range(k))
    assert rev == [bool(i % 2) for i in range(k)]


def test_forbidden_transitions_are_avoided():
    a, b = parallel_lanes(10, 2 * R)
    c, s, e = costs(a, b, (-1000.0, -30.0, 0.0))
    c[1, 2] = c[2, 1] = np.inf  # no U-turn at the top between lanes 0 and 1
    order, rev = solve_lane_tour(c, s, e, time_budget_s=0.1)
    check_valid(order, rev, 10)
    assert math.isfinite(tour_cost(c, s, e, order, rev))


def test_two_hundred_lanes_run():
    rng = np.random.default_rng(12)
    blocks = []
    for cell in range(4):
        a, b = parallel_lanes(50, 40.0, length=rng.uniform(300, 900), x0=cell * 2500.0)
        blocks.append((a + [0.0, cell * 300.0], b + [0.0, cell * 300.0]))
    a = np.vstack([x for x, _ in blocks])
    b = np.vstack([y for _, y in blocks])
    c, s, e = costs(a, b, (-500.0, 0.0, 0.0))
    order, rev = solve_lane_tour(c, s, e)
    check_valid(order, rev, 200)


def test_input_validation():
    with pytest.raises(ValueError, match="2K, 2K"):
        solve_lane_tour(np.zeros((3, 3)), np.zeros(3), None)
    with pytest.raises(ValueError, match="start_cost"):
        solve_lane_tour(np.zeros((4, 4)), np.zeros(3), None)
    with pytest.raises(ValueError, match="NaN"):
        solve_lane_tour(np.full((4, 4), np.nan), np.zeros(4), None)
    assert solve_lane_tour(np.zeros((0, 0)), np.zeros(0), None) == ([], [])


# --------------------------------------------------------------------------------------------
# plan_route


def _near(p, q, tol=1e-6):
    return math.hypot(p[0] - q[0], p[1] - q[1]) < tol


def _check_route(route, lanes_n, lead_in, run_out, start, end):
    assert len(route.transects) == lanes_n
    assert len(route.transitions) == lanes_n + 1
    assert sorted(t.lane for t in route.transects) == list(range(lanes_n))
    here = start
    for t, path in zip(route.transects, route.transitions, strict=False):
        h = t.heading
        lead = (t.entry[0] - lead_in * math.cos(h), t.entry[1] - lead_in * math.sin(h))
        assert path and _near(path[0].start, here) and _near(path[-1].end, lead)
        here = (t.exit[0] + run_out * math.cos(h), t.exit[1] + run_out * math.sin(h))
    if end is None:
        assert route.transitions[-1] == ()
    else:
        assert _near(route.transitions[-1][0].start, here)
        assert _near(route.transitions[-1][-1].end, end)


def test_plan_route_boustrophedon_at_u_turn_spacing():
    a, b = parallel_lanes(12, 2 * R)
    lanes = [(tuple(a[i]), tuple(b[i]), i, 0) for i in range(12)]
    start = (-600.0, -30.0, 0.0)
    route = plan_route(lanes, start, R, lead_in=30.0, run_out=30.0)
    _check_route(route, 12, 30.0, 30.0, start, None)
    assert [t.lane for t in route.transects] == list(range(12))
    m = route.metrics
    assert m["lanes"] == 12 and m["turns"] == 11
    assert m["solver"] in ("exact", "fast_tsp", "local")
    # 11 half-circle U-turns of radius R plus the approach from the start
    assert route.transition_length == pytest.approx(m["transition_length_m"])
    assert m["tour_cost"] == pytest.approx(m["transition_length_m"], rel=1e-9)
    approach = sum(s.length for s in route.transitions[0])
    assert m["transition_length_m"] - approach == pytest.approx(11 * math.pi * R, rel=1e-9)
    assert m["total_length_m"] == pytest.approx(route.total_length)
    assert m["lane_length_m"] == pytest.approx(12 * 500.0)
    assert m["runtime_s"] >= 0


def test_plan_route_accepts_lane_objects_and_an_end_pose():
    from planner.sweep import Lane

    rng = np.random.default_rng(13)
    a, b = random_lanes(rng, 14, spread=1500.0)
    lanes = [Lane(tuple(a[i]), tuple(b[i]), i % 3, 0.0) for i in range(14)]
    start, end = (-300.0, 0.0, 0.0), (2000.0, 0.0, math.pi)
    route = plan_route(lanes, start, R, lead_in=20.0, run_out=45.0, end=end, time_budget_s=0.1)
    _check_route(route, 14, 20.0, 45.0, start, end)
    assert {t.cell for t in route.transects} == {0, 1, 2}
    assert route.metrics["tour_cost"] == pytest.approx(route.transition_length, rel=1e-9)


def test_plan_route_c2_counts_heading_change():
    a, b = parallel_lanes(4, 2 * R)
    lanes = [(tuple(a[i]), tuple(b[i]), i, 0) for i in range(4)]
    route = plan_route(lanes, (-600.0, -30.0, 0.0), R, c2=10.0)
    # start heading 0 to lead-in heading pi/2, then three U-turns of pi
    assert route.metrics["tour_cost"] == pytest.approx(
        route.transition_length + 10.0 * (math.pi / 2 + 3 * math.pi), rel=1e-9
    )


def test_plan_route_is_deterministic_and_handles_no_lanes():
    rng = np.random.default_rng(14)
    a, b = random_lanes(rng, 8, spread=1500.0)
    lanes = [(tuple(a[i]), tuple(b[i]), i, 0) for i in range(8)]
    r1 = plan_route(lanes, (0.0, 0.0, 0.0), R)
    r2 = plan_route(lanes, (0.0, 0.0, 0.0), R)
    assert r1 == r2
    empty = plan_route([], (0.0, 0.0, 0.0), R, end=(500.0, 0.0, 0.0))
    assert empty.transects == () and len(empty.transitions) == 1
    assert empty.metrics["turns"] == 0 and empty.metrics["lanes"] == 0
    with pytest.raises(PlanningError, match="turn radius"):
        plan_route(lanes, (0.0, 0.0, 0.0), 0.0)


def test_plan_route_keeps_transitions_out_of_no_fly_zones():
    from shapely.geometry import LineString, box

    from planner.path import sample_path

    # A wall between the start (and end) and three lanes: the way in and out goes around it.
    a, b = parallel_lanes(3, 2 * R)
    zone = box(-350.0, -100.0, -250.0, 600.0)
    lanes = [(tuple(a[i]), tuple(b[i]), i, 0) for i in range(3)]
    start, end = (-600.0, 250.0, 0.0), (-600.0, 100.0, math.pi)
    route = plan_route(lanes, start, R, end=end, nofly=NoFlyMap([zone], R))
    _check_route(route, 3, 30.0, 30.0, start, end)
    for path in route.transitions:
        if path:
            assert not LineString(sample_path(path, 1.0)).intersects(zone.buffer(-1e-6))
    assert route.metrics["tour_cost"] == pytest.approx(route.transition_length, rel=1e-6)


def _dubins_length(q0, q1, radius):
    return sum(seg.length for seg in dubins_path(tuple(q0), tuple(q1), radius))


def _brute_force_route(a, b, start, end, radius, lead_in, run_out):
    """Shortest transitions over every order and direction of the lanes, each transition the
    length of the Dubins path (`dubins_path`) from a run-out pose to the next lead-in pose."""
    k = len(a)
    th = [math.atan2(b[i][1] - a[i][1], b[i][0] - a[i][0]) for i in range(k)]

    def ahead(p, h, dist):
        return (p[0] + dist * math.cos(h), p[1] + dist * math.sin(h))

    # (lane, reversed) -> lead-in pose entering it and run-out pose leaving it
    enter, leave = {}, {}
    for i in range(k):
        for r in (False, True):
            h = th[i] + (math.pi if r else 0.0)
            p, q = (b[i], a[i]) if r else (a[i], b[i])
            enter[i, r] = (*ahead(p, h, -lead_in), h)
            leave[i, r] = (*ahead(q, h, run_out), h)
    keys = list(enter)
    between = {
        (u, v): _dubins_length(leave[u], enter[v], radius) for u in keys for v in keys if u != v
    }
    first = {v: _dubins_length(start, enter[v], radius) for v in keys}
    last = {u: 0.0 if end is None else _dubins_length(leave[u], end, radius) for u in keys}
    best = math.inf
    for order in itertools.permutations(range(k)):
        for rev in itertools.product((False, True), repeat=k):
            flown = list(zip(order, rev, strict=True))
            total = first[flown[0]] + last[flown[-1]]
            for u, v in itertools.pairwise(flown):
                total += between[u, v]
            best = min(best, total)
    return best


def _random_instance(seed):
    rng = np.random.default_rng(500 + seed)
    k = 3 + seed % 4
    if seed % 2:  # survey-like: parallel lanes closer than 2R (loops), ragged ends
        spacing = rng.uniform(0.4, 1.6) * R
        lo = rng.uniform(-80.0, 80.0, k)
        hi = rng.uniform(350.0, 550.0, k)
        a = [(i * spacing, float(lo[i])) for i in range(k)]
        b = [(i * spacing, float(hi[i])) for i in range(k)]
    else:  # scattered lanes in every direction
        p = rng.uniform(0.0, 800.0, (k, 2))
        d = rng.uniform(-300.0, 300.0, (k, 2))
        a = [tuple(map(float, p[i])) for i in range(k)]
        b = [tuple(map(float, p[i] + d[i])) for i in range(k)]
    start = (float(rng.uniform(-400, 0)), float(rng.uniform(-400, 0)), float(rng.uniform(-3, 3)))
    end = (
        None if seed % 3 == 0 else (*map(float, rng.uniform(-400, 0, 2)), float(rng.uniform(-3, 3)))
    )
    lead_in, run_out = (30.0, 30.0) if seed % 4 < 2 else (15.0, 60.0)
    return a, b, start, end, lead_in, run_out


@pytest.mark.parametrize("solver", ["exact", "fast-tsp", "local"])
@pytest.mark.parametrize("seed", range(12))
def test_plan_route_is_the_brute_force_optimum(seed, solver, monkeypatch):
    """3-6 lanes: the route's transitions are as short as the best of every order and direction
    of the lanes, on Dubins paths built pair by pair (not the solver's cost matrix)."""
    a, b, start, end, lead_in, run_out = _random_instance(seed)
    budget = 0.0 if solver == "local" else 0.05
    if solver != "exact":  # through the heuristic's search rather than enumeration
        monkeypatch.setattr(tour, "_BRUTE_FORCE_MAX_LANES", 0)
    lanes = [(a[i], b[i], i, 0) for i in range(len(a))]
    route = plan_route(
        lanes, start, R, lead_in=lead_in, run_out=run_out, end=end, time_budget_s=budget
    )
    _check_route(route, len(a), lead_in, run_out, start, end)
    best = _brute_force_route(a, b, start, end, R, lead_in, run_out)
    assert route.transition_length == pytest.approx(best, rel=1e-9, abs=1e-6)
    assert route.metrics["tour_cost"] == pytest.approx(best, rel=1e-9, abs=1e-6)

"""No-fly detours: plain when clear, around zones otherwise, never inside; sound screening."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely import affinity
from shapely.geometry import LineString, Point, Polygon, box

from planner.detour import (
    NoFlyMap,
    _Planner,
    _screen,
    detour_lengths,
    safe_transition,
    transition_length,
)
from planner.dubins import dubins_lengths, dubins_path
from planner.errors import PlanningError
from planner.path import Arc, Straight, path_length, sample_path

R = 50.0
GAP = 1e-6 * (1 + 1e-9)  # pieces shorter than LENGTH_EPS are dropped


def assert_flyable(path, q0, q1) -> None:
    """Continuous in position and heading, from q0 to q1."""
    point, head = q0[:2], q0[2]
    for s in path:
        h_in, h_out = (
            (s.heading, s.heading)
            if isinstance(s, Straight)
            else (
                s.start_heading,
                s.end_heading,
            )
        )
        assert math.dist(s.start, point) <= GAP
        assert abs((h_in - head + math.pi) % (2 * math.pi) - math.pi) < 1e-6
        if isinstance(s, Arc):
            assert s.radius == pytest.approx(R)
        point, head = s.end, h_out
    assert math.dist(point, q1[:2]) <= GAP


def assert_outside(path, q0, zones, keep: float = 0.0) -> None:
    """The flown path (finely sampled) keeps more than `keep` from every zone."""
    pts = sample_path(path, 0.5) if path else np.asarray([q0[:2]])
    line = LineString(pts) if len(pts) > 1 else Point(pts[0])
    for zone in zones:
        assert not line.intersects(zone.buffer(-1e-9))  # never the interior
        assert line.distance(zone) > keep


def test_no_zones_is_plain_dubins():
    nofly = NoFlyMap([], R)
    q0, q1 = (0.0, 0.0, 0.3), (400.0, -120.0, 2.0)
    assert safe_transition(q0, q1, R, nofly) == dubins_path(q0, q1, R)
    rng = np.random.default_rng(0)
    a = np.column_stack((rng.uniform(-500, 500, (20, 2)), rng.uniform(-4, 4, 20)))
    plain = dubins_lengths(a, a, R)
    np.testing.assert_array_equal(detour_lengths(a, a, R, nofly, plain), plain)


def test_clear_plain_path_is_kept():
    zone = box(100.0, 300.0, 200.0, 400.0)  # well away from the straight line
    nofly = NoFlyMap([zone], R)
    q0, q1 = (0.0, 0.0, 0.0), (600.0, 0.0, 0.0)
    assert safe_transition(q0, q1, R, nofly) == dubins_path(q0, q1, R)


def test_square_in_the_way_is_flown_round():
    zone = box(250.0, -100.0, 450.0, 100.0)
    nofly = NoFlyMap([zone], R)
    q0, q1 = (0.0, 0.0, 0.0), (700.0, 0.0, 0.0)
    assert LineString(sample_path(dubins_path(q0, q1, R), 1.0)).intersects(zone)
    path = safe_transition(q0, q1, R, nofly)
    assert_flyable(path, q0, q1)
    assert_outside(path, q0, [zone], keep=0.9 * nofly.margin)
    length = path_length(path)
    assert 700.0 < length < 850.0
    assert transition_length(q0, q1, R, nofly) == pytest.approx(length)
    # The same answer again (deterministic) and from the matrix.
    assert safe_transition(q0, q1, R, nofly) == path
    q = np.array([q0]), np.array([q1])
    got = detour_lengths(*q, R, nofly, dubins_lengths(*q, R))
    assert got[0, 0] == pytest.approx(length, rel=1e-12)


def test_margin_and_clearance_are_parameters():
    zone = box(250.0, -100.0, 450.0, 100.0)
    q0, q1 = (0.0, 0.0, 0.0), (700.0, 0.0, 0.0)
    wide = NoFlyMap([zone], R, clearance=2 * R, margin=10.0)
    # Inflated by clearance + margin, less the corners cut by the coarse buffer arcs (8 %).
    assert wide.inflated.contains(zone.buffer(0.9 * (2 * R + 10.0)))
    assert not wide.inflated.contains(zone.buffer(2 * R + 11.0))
    path = safe_transition(q0, q1, R, wide)
    assert_outside(path, q0, [zone], keep=9.0)


def test_wall_with_a_gap_goes_through_the_gap_or_round():
    # Two blocks leave a 400 m gap: wide enough for turns of radius 50 m.
    zones = [box(300.0, 220.0, 340.0, 1000.0), box(300.0, -1000.0, 340.0, -180.0)]
    nofly = NoFlyMap(zones, R)
    q0, q1 = (0.0, 500.0, 0.0), (700.0, 500.0, 0.0)
    path = safe_transition(q0, q1, R, nofly)
    assert_flyable(path, q0, q1)
    assert_outside(path, q0, zones, keep=0.9)
    assert path_length(path) < 1700.0  # through the gap, not round a kilometre of wall


def test_pose_inside_a_zone_raises():
    zone = box(0.0, 0.0, 100.0, 100.0)
    nofly = NoFlyMap([box(-500.0, -500.0, -400.0, -400.0), zone], R)
    with pytest.raises(PlanningError, match=r"start pose \(50.0, 50.0\) is inside no-fly zone 1"):
        safe_transition((50.0, 50.0, 0.0), (500.0, 0.0, 0.0), R, nofly)
    with pytest.raises(PlanningError, match="end pose"):
        safe_transition((500.0, 0.0, 0.0), (50.0, 50.0, 0.0), R, nofly)
    q0 = np.array([[500.0, 0.0, 0.0], [50.0, 50.0, 0.0]])
    q1 = np.array([[800.0, 0.0, 0.0]])
    with pytest.raises(PlanningError, match=r"q0s\[1\]"):
        detour_lengths(q0, q1, R, nofly, dubins_lengths(q0, q1, R))


def test_pose_within_the_margin_raises_and_is_inf_in_the_matrix():
    zone = box(0.0, 0.0, 100.0, 100.0)
    nofly = NoFlyMap([zone], R, margin=2.0)
    near = (101.0, 50.0, 0.0)  # 1 m from the zone, heading away
    with pytest.raises(PlanningError, match="1.00 m from no-fly zone 0"):
        safe_transition(near, (600.0, 50.0, 0.0), R, nofly)
    q0 = np.array([near, (300.0, 300.0, 0.0)])
    q1 = np.array([(600.0, 50.0, 0.0)])
    got = detour_lengths(q0, q1, R, nofly, dubins_lengths(q0, q1, R))
    assert got[0, 0] == np.inf and np.isfinite(got[1, 0])


def test_enclosed_pose_is_unreachable():
    ring = Point(0.0, 0.0).buffer(600.0).difference(Point(0.0, 0.0).buffer(400.0))
    nofly = NoFlyMap([ring], R)
    with pytest.raises(PlanningError, match="no safe transition from"):
        safe_transition((0.0, 0.0, 0.0), (900.0, 0.0, 0.0), R, nofly)
    q0, q1 = np.array([(0.0, 0.0, 0.0)]), np.array([(900.0, 0.0, 0.0)])
    assert detour_lengths(q0, q1, R, nofly, dubins_lengths(q0, q1, R))[0, 0] == np.inf


def test_bad_zones_are_reported_by_index():
    bowtie = Polygon([(0, 0), (10, 10), (10, 0), (0, 10)])
    with pytest.raises(PlanningError, match="no-fly zone 1 is not a valid polygon"):
        NoFlyMap([box(0, 0, 1, 1), bowtie], R)
    with pytest.raises(PlanningError, match="no-fly zone 0 is a LineString"):
        NoFlyMap([LineString([(0, 0), (1, 1)])], R)
    with pytest.raises(PlanningError, match="turn radius"):
        NoFlyMap([box(0, 0, 1, 1)], 0.0)


# --- random maps ----------------------------------------------------------------------------


def random_zone(rng: np.random.Generator) -> Polygon:
    """A box, a convex blob, a star or a U, rotated and placed at random."""
    s = rng.uniform(40.0, 250.0)
    kind = rng.integers(0, 4)
    if kind == 0:
        zone = box(-s / 2, -s / 4, s / 2, s / 4)
    elif kind == 1:
        zone = shapely.MultiPoint(rng.uniform(-s, s, (8, 2))).convex_hull
    elif kind == 2:
        ang = np.linspace(0.0, 2 * math.pi, 10, endpoint=False)
        rad = np.where(np.arange(10) % 2 == 0, s, 0.4 * s)
        zone = Polygon(np.column_stack((rad * np.cos(ang), rad * np.sin(ang))))
    else:
        zone = box(0, 0, s, 0.3 * s).union(box(0, 0, 0.3 * s, s)).union(box(0.7 * s, 0, s, s))
    zone = affinity.rotate(zone, rng.uniform(0.0, 360.0), origin=(0, 0))
    return affinity.translate(zone, *rng.uniform(-500.0, 500.0, 2))


def random_poses(rng, nofly: NoFlyMap, n: int, min_dist: float) -> np.ndarray:
    out = []
    while len(out) < n:
        p = rng.uniform(-800.0, 800.0, 2)
        if nofly.distance(p[None])[0] > min_dist:
            out.append((p[0], p[1], rng.uniform(-math.pi, math.pi)))
    return np.asarray(out)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_random_maps_transitions_never_enter(seed):
    rng = np.random.default_rng(seed)
    zones = [random_zone(rng) for _ in range(rng.integers(1, 4))]
    nofly = NoFlyMap(zones, R)
    # Poses 2R + margin away from every zone can always turn, so a transition must be found.
    far = random_poses(rng, nofly, 6, 2 * R + nofly.margin)
    for q0, q1 in zip(far[:3], far[3:], strict=True):
        q0, q1 = tuple(q0), tuple(q1)
        path = safe_transition(q0, q1, R, nofly)
        assert_flyable(path, q0, q1)
        assert_outside(path, q0, zones, keep=0.9 * nofly.margin)
    # Near a zone a pose may be trapped (heading into it); then it must say so, never enter.
    near = random_poses(rng, nofly, 4, nofly.margin)
    for q0, q1 in ((near[0], near[1]), (near[2], far[0]), (far[1], near[3])):
        q0, q1 = tuple(q0), tuple(q1)
        try:
            path = safe_transition(q0, q1, R, nofly)
        except PlanningError as e:
            assert "no safe transition" in str(e)
            continue
        assert_flyable(path, q0, q1)
        assert_outside(path, q0, zones, keep=0.9 * nofly.margin)


@pytest.mark.parametrize("seed", range(4))
def test_screening_never_clears_an_entering_path(seed):
    rng = np.random.default_rng(100 + seed)
    zones = [random_zone(rng) for _ in range(3)]
    nofly = NoFlyMap(zones, R)
    # Many poses near the zones, where the screening has to be careful.
    q0 = np.vstack((random_poses(rng, nofly, 25, 1.0), random_poses(rng, nofly, 15, 2 * R)))
    q1 = np.vstack((random_poses(rng, nofly, 25, 1.0), random_poses(rng, nofly, 15, 2 * R)))
    lengths = dubins_lengths(q0, q1, R)
    planner = _Planner(nofly, R)
    d0, d1 = nofly.distance(q0[:, :2]), nofly.distance(q1[:, :2])
    ii, jj = _screen(planner, q0, q1, d0, d1, lengths)
    unproven = set(zip(ii.tolist(), jj.tolist(), strict=True))
    assert len(unproven) < lengths.size  # it does clear something
    blocked = 0
    for i in range(len(q0)):
        for j in range(len(q1)):
            a, b = tuple(q0[i]), tuple(q1[j])
            if not planner.clear(dubins_path(a, b, R), a):
                blocked += 1
                assert (i, j) in unproven, (a, b)
    assert blocked > 0  # the case is not trivial


def random_matrix(seed: int, n: int) -> tuple[NoFlyMap, np.ndarray, np.ndarray, np.ndarray]:
    """Three random zones, n x n random poses clear of them, and their plain Dubins lengths."""
    rng = np.random.default_rng(seed)
    nofly = NoFlyMap([random_zone(rng) for _ in range(3)], R)
    q0 = random_poses(rng, nofly, n, 5.0)
    q1 = random_poses(rng, nofly, n, 5.0)
    return nofly, q0, q1, dubins_lengths(q0, q1, R)


def test_matrix_agrees_with_transitions():
    nofly, q0, q1, plain = random_matrix(5, 20)
    got = detour_lengths(q0, q1, R, nofly, plain)
    assert np.all(got >= plain - 1e-9)
    changed = np.argwhere(got != plain)
    assert len(changed) > 0
    for i, j in changed[:25]:
        a, b = tuple(q0[i]), tuple(q1[j])
        try:
            length = transition_length(a, b, R, nofly)
        except PlanningError:
            assert got[i, j] == np.inf
            continue
        assert got[i, j] == pytest.approx(length, rel=1e-12)
    for i, j in np.argwhere(got == plain)[:25]:
        a, b = tuple(q0[i]), tuple(q1[j])
        assert safe_transition(a, b, R, nofly) == dubins_path(a, b, R)


def test_detours_in_a_worker_are_the_detours_in_turn(monkeypatch):
    # Half of a matrix's detours planned in a worker process give the same lengths as all
    # planned here, bit for bit.
    import planner.detour as detour
    from planner.workers import cores

    nofly, q0, q1, plain = random_matrix(11, 40)
    jobs = []
    real = detour.submit

    def spy(pool, fn, *args):
        jobs.append(real(pool, fn, *args))
        return jobs[-1]

    monkeypatch.setattr(detour, "submit", spy)
    monkeypatch.setattr(detour, "_SIDE_BY_SIDE", 2)
    split = detour_lengths(q0, q1, R, nofly, plain)
    monkeypatch.setattr(detour, "_SIDE_BY_SIDE", 10**9)
    alone = detour_lengths(q0, q1, R, nofly, plain)
    assert np.array_equal(split, alone)
    assert np.count_nonzero(split != plain) > 20  # detours on both sides of the split
    if cores() > 1 and sys.platform.startswith("linux"):
        assert jobs[0] is not None and jobs[0].done() and jobs[0].exception() is None
    assert jobs[1] is None

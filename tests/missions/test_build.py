"""Mission builder: PX4 items for a hand-made route, checked with the project's own geometry."""

import math

import numpy as np
import pytest
from shapely.geometry import LineString, box

from geo.frame import LocalFrame
from missions import rules
from missions.aircraft.vehicle import MissionSettings
from missions.build.geometry import (
    circumscribed_vertices,
    fillet_tangents,
    fillet_violations,
    flown_length,
    imaging_in_fillets,
    imaging_spans,
    mission_polyline,
    path_vertices,
    point_at,
)
from missions.build.mission import build_mission, build_sorties, landing_pattern, takeoff_pose
from missions.build.timing import flight_time
from missions.errors import MissionError
from missions.item import (
    DO_CHANGE_SPEED,
    DO_LAND_START,
    DO_SET_CAM_TRIGG_DIST,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_MISSION,
    NAV_LAND,
    NAV_LOITER_TO_ALT,
    NAV_RETURN_TO_LAUNCH,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
)
from planner.path import Arc, Straight
from planner.route import Route, Transect

R = 40.0
FRAME = LocalFrame(47.4, 8.5)
LAUNCH = (-300.0, -150.0, 0.0)


def u_turn(p: tuple[float, float], h: float, side: float) -> tuple[Arc, ...]:
    """A 180 degree arc of radius R from point p on heading h, to the left (side 1) or right."""
    c = (p[0] - side * R * math.sin(h), p[1] + side * R * math.cos(h))
    return (Arc(c, R, math.atan2(p[1] - c[1], p[0] - c[0]), side * math.pi),)


def make_route(
    n: int = 4,
    length: float = 400.0,
    spacing: float = 80.0,
    lead_in: float = 30.0,
    run_out: float = 30.0,
) -> Route:
    """n parallel transects flown back and forth, joined by hand-made turns.

    spacing 2R: one semicircle; wider: quarter circle, straight, quarter circle.
    """
    transects = []
    for k in range(n):
        y = spacing * k
        t = Transect((0.0, y), (length, y), k, 0)
        transects.append(t if k % 2 == 0 else t.reversed())
    transitions: list[tuple] = [()]
    for k in range(1, n):
        t = transects[k - 1]
        h = t.heading
        u = np.array([math.cos(h), math.sin(h)])
        p = np.asarray(t.exit) + run_out * u
        side = 1.0 if k % 2 == 1 else -1.0
        if abs(spacing - 2 * R) < 1e-9:
            transitions.append(u_turn(tuple(p), h, side))
        else:
            c1 = (p[0] - side * R * math.sin(h), p[1] + side * R * math.cos(h))
            a1 = Arc(c1, R, math.atan2(p[1] - c1[1], p[0] - c1[0]), side * math.pi / 2)
            s0 = a1.end
            s1 = (s0[0], s0[1] + spacing - 2 * R)
            c2 = (c1[0], c1[1] + spacing - 2 * R)
            a2 = Arc(c2, R, a1.start_angle + a1.sweep, side * math.pi / 2)
            transitions.append((a1, Straight(s0, s1), a2))
        # The turn ends at the next transect's lead-in point (it flies back along -u).
        assert (
            math.dist(transitions[-1][-1].end, np.asarray(transects[k].entry) + lead_in * u) < 1e-9
        )
    transitions.append(())
    return Route(
        start=LAUNCH,
        transects=tuple(transects),
        transitions=tuple(transitions),
        lead_in=lead_in,
        run_out=run_out,
        turn_radius=R,
    )


def settings(**kw) -> MissionSettings:
    # the builder with a fixed switch distance (the switch model in wind: test_wind_plan.py)
    return MissionSettings(
        **{"trigger_distance_m": 20.0, "switch_distance_m": rules.SWITCH_DISTANCE_M, **kw}
    )


def polyline(items):
    return mission_polyline(items, FRAME)


def assert_images_exactly(route: Route, items, switch: float, cascade: bool = True) -> None:
    pts, flags = polyline(items)
    spans = imaging_spans(pts, flags, switch, cascade=cascade)
    assert len(spans) == len(route.transects)
    for (s0, s1), t in zip(spans, route.transects, strict=True):
        assert math.dist(point_at(pts, s0), t.entry) < 1e-3
        assert math.dist(point_at(pts, s1), t.exit) < 1e-3
        assert s1 - s0 == pytest.approx(t.length, abs=1e-3)


# -- the synthetic survey -------------------------------------------------------------------------


def test_mission_structure() -> None:
    route = make_route()
    items = build_mission(route, FRAME, settings(), LAUNCH)
    cmds = [it.command for it in items]
    assert cmds[0] == NAV_TAKEOFF and cmds.count(NAV_TAKEOFF) == 1
    assert cmds[1] == DO_CHANGE_SPEED and items[1].params == (0.0, 15.0, -1.0, 0.0)
    assert cmds.count(DO_LAND_START) == 1
    assert cmds[-3:] == [DO_LAND_START, NAV_LOITER_TO_ALT, NAV_LAND]
    cam = [it.params[0] for it in items if it.command == DO_SET_CAM_TRIGG_DIST]
    assert cam == [20.0, 0.0] * len(route.transects)
    assert all(it.params[2] == 1.0 for it in items if it.command == DO_SET_CAM_TRIGG_DIST)
    for it in items:
        if it.positional:
            assert it.frame == FRAME_GLOBAL_RELATIVE_ALT
        else:
            assert it.frame == FRAME_MISSION and (it.lat, it.lon, it.alt) == (0, 0, 0)
    # Deterministic: the same input gives the same items.
    assert build_mission(route, FRAME, settings(), LAUNCH) == items


def test_every_camera_item_follows_a_waypoint_on_its_transect_line() -> None:
    route = make_route()
    items = build_mission(route, FRAME, settings(), LAUNCH)
    k = 0
    for i, it in enumerate(items):
        if it.command != DO_SET_CAM_TRIGG_DIST:
            continue
        wp = items[i - 1]
        assert wp.command == NAV_WAYPOINT and wp.alt == 120.0
        t = route.transects[k // 2]
        x, y = FRAME.to_local(np.array([wp.lon]), np.array([wp.lat]))
        target = t.entry if k % 2 == 0 else t.exit
        u = np.array([math.cos(t.heading), math.sin(t.heading)])
        assert np.hypot(x[0] - target[0] - 25 * u[0], y[0] - target[1] - 25 * u[1]) < 1e-3
        k += 1


def test_zero_fillet_violations_and_straight_imaging_legs() -> None:
    route = make_route()
    items = build_mission(route, FRAME, settings(), LAUNCH)
    pts, flags = polyline(items)
    assert fillet_violations(pts, R) == []
    spans = imaging_spans(pts, flags, 25.0)
    assert imaging_in_fillets(pts, spans, R) == []


def test_camera_on_exactly_over_each_transect_as_px4_flies_it() -> None:
    route = make_route()
    items = build_mission(route, FRAME, settings(), LAUNCH)
    assert_images_exactly(route, items, 25.0)
    # With every leg longer than S the per-leg model of verify_plan.py agrees.
    assert_images_exactly(route, items, 25.0, cascade=False)


def test_naive_placement_loses_the_last_switch_distance() -> None:
    # Modelled as PX4 flies, the mission built for S = 0 (items right after E and X) images
    # from E - 25 to X - 25: the 95 % of the measured SITL flights.
    route = make_route()
    items = build_mission(route, FRAME, settings(switch_distance_m=0.0), LAUNCH)
    assert_images_exactly(route, items, 0.0)
    pts, flags = polyline(items)
    spans = imaging_spans(pts, flags, 25.0)
    for (s0, s1), t in zip(spans, route.transects, strict=True):
        assert math.dist(point_at(pts, s1), t.exit) == pytest.approx(25.0, abs=1e-3)
        assert s1 - s0 == pytest.approx(t.length, abs=1e-3)


def test_items_per_turn_and_per_transect() -> None:
    route = make_route()
    items = build_mission(route, FRAME, settings(), LAUNCH)
    cmds = [it.command for it in items]
    cam = [i for i, c in enumerate(cmds) if c == DO_SET_CAM_TRIGG_DIST]
    # A transect costs 4 items: waypoint, camera on, waypoint, camera off.
    for on, off in zip(cam[0::2], cam[1::2], strict=True):
        assert off - on == 2
    # A 180 degree U-turn at delta = 60 costs 3 waypoints between camera-off and the next
    # transect's first waypoint.
    for off, on in zip(cam[1:-1:2], cam[2::2], strict=True):
        turn = cmds[off + 1 : on - 1]
        assert turn == [NAV_WAYPOINT] * 3
    # Arc - straight - arc (spacing 3R): 2 + 2 waypoints.
    wide = make_route(spacing=3 * R)
    cmds = [it.command for it in build_mission(wide, FRAME, settings(), LAUNCH)]
    cam = [i for i, c in enumerate(cmds) if c == DO_SET_CAM_TRIGG_DIST]
    for off, on in zip(cam[1:-1:2], cam[2::2], strict=True):
        assert on - 1 - (off + 1) == 4
    # delta = 45: 4 waypoints per U-turn.
    cmds = [
        it.command for it in build_mission(make_route(), FRAME, settings(turn_step_deg=45), LAUNCH)
    ]
    cam = [i for i, c in enumerate(cmds) if c == DO_SET_CAM_TRIGG_DIST]
    assert cam[2] - 1 - (cam[1] + 1) == 4


def test_turn_vertices_are_the_circumscribed_polygon() -> None:
    route = make_route()
    items = build_mission(route, FRAME, settings(), LAUNCH)
    pts, _ = polyline(items)
    arc = route.transitions[1][0]
    verts = circumscribed_vertices(arc, math.radians(60))
    # Those vertices appear in the mission, right after transect 0's camera-off waypoint.
    i = int(np.argmin(np.hypot(*(pts - verts[0]).T)))
    assert np.allclose(pts[i : i + 3], verts, atol=1e-6)
    assert np.allclose(np.hypot(*(verts - arc.center).T), R / math.cos(math.radians(30)))


def test_altitudes() -> None:
    route = make_route()
    s = settings(altitude_m=100.0, transit_altitude_m=150.0, takeoff_altitude_m=60.0)
    items = build_mission(route, FRAME, s, LAUNCH)
    assert items[0].alt == 60.0
    pos = [it for it in items if it.positional]
    assert pos[-2].command == NAV_LOITER_TO_ALT and pos[-2].alt == 30.0
    assert pos[-1].command == NAV_LAND and pos[-1].alt == 0.0
    cam_idx = [i for i, it in enumerate(items) if it.command == DO_SET_CAM_TRIGG_DIST]
    first, last = cam_idx[0] - 1, cam_idx[-1] - 1
    survey = [it.alt for it in items[first : last + 1] if it.positional]
    assert set(survey) == {100.0}
    # Launch transit at transit altitude except its last vertex, on the first lead-in line.
    transit = [it.alt for it in items[2:first] if it.positional]
    assert transit[-1] == 100.0 and set(transit[:-1]) <= {150.0}
    landing = [it.alt for it in items[last + 2 : -3] if it.positional]
    assert set(landing) == {150.0}


def test_takeoff_lies_ahead_on_the_launch_heading() -> None:
    s = settings(takeoff_altitude_m=50.0)
    items = build_mission(make_route(), FRAME, s, LAUNCH)
    x, y = FRAME.to_local(np.array([items[0].lon]), np.array([items[0].lat]))
    d = 50.0 / math.tan(math.radians(10.0))
    assert (x[0], y[0]) == pytest.approx((LAUNCH[0] + d, LAUNCH[1]), abs=1e-6)
    assert items[0].params[0] == 15.0
    assert takeoff_pose(LAUNCH, s) == pytest.approx((LAUNCH[0] + d, LAUNCH[1], 0.0))


def test_route_transit_from_the_takeoff_pose_is_used_as_planned() -> None:
    s = settings()
    base = make_route()
    launch = (-300.0, -160.0, 0.0)
    q0 = takeoff_pose(launch, s)
    # Takeoff pose -> first lead-in (-30, 0, 0): a loop built by hand, left, west, right.
    a1 = Arc((q0[0], -120.0), R, -math.pi / 2, math.pi)
    s1 = Straight(a1.end, (-30.0, -80.0))
    a2 = Arc((-30.0, -40.0), R, -math.pi / 2, -math.pi)
    path = (a1, s1, a2)
    assert math.dist(a2.end, (-30.0, 0.0)) < 1e-9
    route = Route(q0, base.transects, (path, *base.transitions[1:]), 30.0, 30.0, R)
    items = build_mission(route, FRAME, s, launch)
    pts, _ = polyline(items)
    expect = path_vertices(path, math.radians(60))
    assert len(expect) == 6
    assert np.allclose(pts[1:7], expect, atol=1e-6)
    assert fillet_violations(pts, R) == []


def test_landing_pattern_geometry() -> None:
    route = make_route()
    s = settings()
    items = build_mission(route, FRAME, s, LAUNCH)
    pts, _ = polyline(items)
    loiter = items[-2]
    assert loiter.params[0] == 1.0 and loiter.params[3] == 1.0
    assert abs(loiter.params[1]) == 80.0
    c, p = pts[-2], pts[-1]
    assert tuple(p) == pytest.approx(LAUNCH[:2], abs=1e-6)
    # PX4's feasibility check: glide over the tangent from the orbit to the land point.
    tangent = math.sqrt(float(np.hypot(*(c - p))) ** 2 - 80.0**2)
    assert math.degrees(math.atan2(30.0, tangent)) == pytest.approx(5.0, abs=1e-6)
    # The orbit's tangent exit lies on the landing line, behind the land point.
    pat = landing_pattern(LAUNCH, s, came_from=tuple(pts[-3]))
    assert pat.exit_point == pytest.approx((LAUNCH[0] - tangent, LAUNCH[1]), abs=1e-6)
    # Orbit direction: centre left of the landing heading -> counter-clockwise -> negative.
    left = (c[1] - LAUNCH[1]) > 0
    assert (loiter.params[1] < 0) == left
    # The transit arrives on the line through the orbit centre towards the land point.
    assert fillet_tangents(pts, R)[-2] == pytest.approx(0.0, abs=1e-6)


def test_landing_point_and_direction_can_be_given() -> None:
    s = settings(landing=(600.0, 300.0, math.pi / 2))
    items = build_mission(make_route(), FRAME, s, LAUNCH)
    pts, _ = polyline(items)
    assert tuple(pts[-1]) == pytest.approx((600.0, 300.0), abs=1e-6)
    d = 30.0 / math.tan(math.radians(5.0))
    assert abs(pts[-2][1] - (300.0 - d)) < 1e-6 and abs(abs(pts[-2][0] - 600.0) - 80.0) < 1e-6
    assert fillet_violations(pts, R) == []


def test_rtl_end() -> None:
    items = build_mission(make_route(), FRAME, settings(end="rtl"), LAUNCH)
    cmds = [it.command for it in items]
    assert cmds[-1] == NAV_RETURN_TO_LAUNCH
    assert DO_LAND_START not in cmds and NAV_LAND not in cmds


def test_photos_in_turns_keeps_the_camera_on() -> None:
    route = make_route()
    items = build_mission(route, FRAME, settings(photos_in_turns=True), LAUNCH)
    cam = [it.params[0] for it in items if it.command == DO_SET_CAM_TRIGG_DIST]
    assert cam == [20.0, 0.0]
    pts, flags = polyline(items)
    spans = imaging_spans(pts, flags, 25.0)
    assert len(spans) == 1
    assert math.dist(point_at(pts, spans[0][0]), route.transects[0].entry) < 1e-3
    assert math.dist(point_at(pts, spans[0][1]), route.transects[-1].exit) < 1e-3


# -- edge cases of the camera placement ----------------------------------------------------------


def test_transect_shorter_than_the_switch_distance() -> None:
    route = make_route(length=10.0)
    items = build_mission(route, FRAME, settings(), LAUNCH)
    assert_images_exactly(route, items, 25.0)
    pts, _ = polyline(items)
    assert fillet_violations(pts, R) == []


def test_short_run_out_is_extended_to_the_switch_distance() -> None:
    route = make_route(run_out=5.0, lead_in=5.0)
    items = build_mission(route, FRAME, settings(), LAUNCH)
    assert_images_exactly(route, items, 25.0)
    pts, flags = polyline(items)
    assert fillet_violations(pts, R) == []
    assert imaging_in_fillets(pts, imaging_spans(pts, flags, 25.0), R) == []


@pytest.mark.parametrize("switch", [0.0, 10.0, 40.0])
def test_other_switch_distances(switch: float) -> None:
    route = make_route()
    items = build_mission(route, FRAME, settings(switch_distance_m=switch), LAUNCH)
    assert_images_exactly(route, items, switch)
    pts, flags = polyline(items)
    assert fillet_violations(pts, R) == []
    assert imaging_in_fillets(pts, imaging_spans(pts, flags, switch), R) == []


def test_collinear_transects_need_no_turn() -> None:
    # Two pieces of one lane split by a 20 m gap (a narrow hole): fly straight on.
    t0 = Transect((0.0, 0.0), (200.0, 0.0), 0, 0)
    t1 = Transect((220.0, 0.0), (400.0, 0.0), 0, 1)
    route = Route(LAUNCH, (t0, t1), ((), (), ()), 30.0, 30.0, R)
    items = build_mission(route, FRAME, settings(), LAUNCH)
    pts, flags = polyline(items)
    cam = [i for i, it in enumerate(items) if it.command == DO_SET_CAM_TRIGG_DIST]
    assert cam[2] - cam[1] == 2  # next transect's camera waypoint right after camera-off
    assert_images_exactly(route, items, 25.0)
    assert fillet_violations(pts, R) == []


# -- sorties ---------------------------------------------------------------------------------------


def test_sorties_split_within_the_item_budget() -> None:
    route = make_route(n=8)
    whole = build_sorties(route, FRAME, settings(), LAUNCH)
    assert len(whole) == 1 and whole[0] == build_mission(route, FRAME, settings(), LAUNCH)
    s = settings(max_items=40)
    with pytest.raises(MissionError, match="max_items"):
        build_mission(route, FRAME, s, LAUNCH)
    sorties = build_sorties(route, FRAME, s, LAUNCH)
    assert len(sorties) > 1
    done = []
    for items in sorties:
        cmds = [it.command for it in items]
        assert len(items) <= 40
        assert cmds[0] == NAV_TAKEOFF and cmds.count(NAV_TAKEOFF) == 1
        assert cmds[-3:] == [DO_LAND_START, NAV_LOITER_TO_ALT, NAV_LAND]
        pts, flags = polyline(items)
        assert fillet_violations(pts, R) == []
        spans = imaging_spans(pts, flags, 25.0)
        assert imaging_in_fillets(pts, spans, R) == []
        done += [(point_at(pts, a), point_at(pts, b)) for a, b in spans]
    # Every transect imaged exactly once, in order, across the sorties.
    assert len(done) == len(route.transects)
    for (e, x), t in zip(done, route.transects, strict=True):
        assert math.dist(e, t.entry) < 1e-3 and math.dist(x, t.exit) < 1e-3


def test_sorties_fill_each_mission() -> None:
    route = make_route(n=8)
    sorties = build_sorties(route, FRAME, settings(max_items=40), LAUNCH)
    # Greedy: no sortie could have taken the next transect too.
    counts = [sum(1 for it in s if it.command == DO_SET_CAM_TRIGG_DIST) // 2 for s in sorties]
    assert sum(counts) == 8
    for k in range(len(sorties) - 1):
        grown = Route(
            LAUNCH,
            route.transects[sum(counts[:k]) : sum(counts[: k + 1]) + 1],
            (),
            30.0,
            30.0,
            R,
        )
        with pytest.raises(MissionError):
            build_mission(grown, FRAME, settings(max_items=40), LAUNCH)


def test_max_items_too_small() -> None:
    with pytest.raises(MissionError, match="too small"):
        build_sorties(make_route(), FRAME, settings(max_items=8), LAUNCH)


# -- no-fly zones -----------------------------------------------------------------------------------


def test_nofly_far_away_changes_nothing() -> None:
    route = make_route()
    far = [box(5000.0, 5000.0, 5100.0, 5100.0)]
    assert build_mission(route, FRAME, settings(), LAUNCH, nofly=far) == build_mission(
        route, FRAME, settings(), LAUNCH
    )


def test_nofly_over_the_landing_pattern_is_refused() -> None:
    zone = [box(LAUNCH[0] - 200.0, LAUNCH[1] - 5.0, LAUNCH[0] - 100.0, LAUNCH[1] + 5.0)]
    with pytest.raises(MissionError, match="no-fly"):
        build_mission(make_route(), FRAME, settings(), LAUNCH, nofly=zone)


def test_transit_legs_clear_a_zone_the_arcs_clear() -> None:
    # A zone just outside a U-turn arc but inside its circumscribed polygon: the legs are
    # pulled onto the arc by a finer step.
    route = make_route()
    arc = route.transitions[1][0]
    cx, cy = arc.center
    zone = box(cx + R + 3.0, cy - 2.0, cx + R + 10.0, cy + 2.0)
    assert not zone.intersects(LineString(arc.sample(0.5)))
    assert zone.intersects(LineString(circumscribed_vertices(arc, math.radians(60))))
    items = build_mission(route, FRAME, settings(), LAUNCH, nofly=[zone])
    pts, _ = polyline(items)
    assert zone.intersection(LineString(pts)).length < 1e-3
    assert fillet_violations(pts, R) == []


# -- the geometry functions on their own ----------------------------------------------------------


def test_circumscribed_polygon_of_a_u_turn() -> None:
    arc = Arc((0.0, 40.0), R, -math.pi / 2, math.pi)
    v = circumscribed_vertices(arc, math.radians(60))
    assert len(v) == 3
    # First vertex on the start tangent (y = 0), last on the end tangent (y = 80).
    assert v[0][1] == pytest.approx(0.0, abs=1e-9) and v[0][0] == pytest.approx(
        R * math.tan(math.pi / 6)
    )
    assert v[-1][1] == pytest.approx(80.0, abs=1e-9)
    poly = np.vstack(([(-30.0, 0.0)], v, [(-30.0, 80.0)]))
    assert fillet_violations(poly, R) == []
    # Each leg between vertices is exactly the two fillets: a larger radius does not fit.
    assert fillet_violations(poly, R * 1.01) != []


def test_s_curves_with_short_or_no_straight_fit() -> None:
    for gap in (0.0, 1e-3, 0.5, 5.0):
        a1 = Arc((0.0, R), R, -math.pi / 2, math.pi / 2)  # left quarter
        s0 = a1.end
        s1 = (s0[0], s0[1] + gap)
        a2 = Arc((2 * R, s1[1]), R, math.pi, -math.pi / 2)  # right quarter
        path = (a1, Straight(s0, s1), a2)
        v = path_vertices(path, math.radians(60))
        assert len(v) == 4
        poly = np.vstack(([(-30.0, 0.0)], v, [(a2.end[0] + 30.0, a2.end[1])]))
        assert fillet_violations(poly, R) == [], gap


def test_contiguous_arcs_on_one_circle_are_merged() -> None:
    a = Arc((0.0, R), R, -math.pi / 2, math.pi / 2)
    b = Arc((0.0, R), R, 0.0, math.pi / 2)
    whole = Arc((0.0, R), R, -math.pi / 2, math.pi)
    assert np.allclose(path_vertices((a, b), 1.0), circumscribed_vertices(whole, 1.0))


def test_fillet_violations_detects_tight_corners() -> None:
    # A right angle takes R of each leg: a 30 m leg is too short for R = 40, and the 60 m leg
    # between two right angles too (40 + 40 > 60).
    zigzag = np.array([(0.0, 0.0), (100.0, 0.0), (100.0, 60.0), (200.0, 60.0), (200.0, 90.0)])
    assert fillet_violations(zigzag, R) == [1, 3]
    assert fillet_violations(zigzag * 2, R) == []
    # A reversal never fits; duplicate points are ignored.
    rev = np.array([(0.0, 0.0), (100.0, 0.0), (100.0, 0.0), (0.0, 0.0), (0.0, 100.0)])
    assert fillet_violations(rev, R) != []
    assert fillet_violations(np.array([(0.0, 0.0), (50.0, 0.0)]), R) == []


def test_imaging_spans_model() -> None:
    # Straight line, camera on after the vertex at 100 and off after the one at 300: on 75..275.
    pts = np.array([(0.0, 0.0), (100.0, 0.0), (300.0, 0.0), (400.0, 0.0)])
    assert imaging_spans(pts, [None, True, False, None], 25.0) == [(75.0, 275.0)]
    assert imaging_spans(pts, [None, True, False, None], 0.0) == [(100.0, 300.0)]
    # Camera left on: the span runs to the end.
    assert imaging_spans(pts, [None, True, None, None], 25.0) == [(75.0, 400.0)]
    # A 10 m leg: PX4 switches past the vertex at 110 as soon as it is the target (at 75 + ...):
    # off at 110 - 25 = 85 in the cascade model, at the leg's start (100) in the per-leg one.
    pts = np.array([(0.0, 0.0), (100.0, 0.0), (110.0, 0.0), (400.0, 0.0)])
    assert imaging_spans(pts, [None, True, False, None], 25.0) == [(75.0, 85.0)]
    assert imaging_spans(pts, [None, True, False, None], 25.0, cascade=False) == [(75.0, 100.0)]


def test_imaging_in_fillets() -> None:
    pts = np.array([(0.0, 0.0), (200.0, 0.0), (200.0, 200.0)])
    # The corner's fillet takes the last 40 m of the first leg.
    assert imaging_in_fillets(pts, [(10.0, 150.0)], R) == []
    assert imaging_in_fillets(pts, [(10.0, 170.0)], R) == [0]
    assert imaging_in_fillets(pts, [(230.0, 300.0)], R) == [0]
    assert imaging_in_fillets(pts, [(250.0, 300.0)], R) == []


def _flown(items) -> float:
    return flown_length(items, FRAME, LAUNCH)


def _time(items, s: MissionSettings) -> float:
    return flight_time(items, FRAME, LAUNCH, s.airspeed_ms, s.wind)


@pytest.mark.parametrize("end", ["land", "rtl"])
def test_sorties_split_within_the_endurance(end: str) -> None:
    route = make_route(n=8)
    whole = build_sorties(route, FRAME, settings(end=end), LAUNCH)
    assert len(whole) == 1
    # 70 % of the whole mission per sortie (a sortie's takeoff, transits and landing are half
    # of it)
    s = settings(end=end, endurance_s=0.7 * _time(whole[0], settings(end=end)))
    sorties = build_sorties(route, FRAME, s, LAUNCH)
    assert len(sorties) >= 2
    counts = []
    done = []
    for items in sorties:
        cmds = [it.command for it in items]
        assert cmds[0] == NAV_TAKEOFF and cmds.count(NAV_TAKEOFF) == 1
        assert _time(items, s) <= s.endurance_s + 1e-6
        pts, flags = polyline(items)
        spans = imaging_spans(pts, flags, 25.0)
        counts.append(len(spans))
        done += [(point_at(pts, a), point_at(pts, b)) for a, b in spans]
    # every transect imaged once, in order
    assert len(done) == len(route.transects)
    for (e, x), t in zip(done, route.transects, strict=True):
        assert math.dist(e, t.entry) < 1e-3 and math.dist(x, t.exit) < 1e-3
    # greedy: a sortie with the next transect too would fly too far
    for k in range(len(sorties) - 1):
        first = sum(counts[:k])
        grown = Route(LAUNCH, route.transects[first : first + counts[k] + 1], (), 30.0, 30.0, R)
        (items,) = build_sorties(grown, FRAME, settings(end=end), LAUNCH)
        assert _time(items, s) > s.endurance_s


def test_flown_length_counts_the_landing_orbit_by_hand() -> None:
    # 120 m transit, 80 m orbit down to 30 m, 5 degree glide: the descent is flown on the
    # orbit at the glide's slope, 90 / tan 5° = 1028.7 m, plus one orbit (2π 80 = 502.7 m)
    # until PX4 heads for the land point.
    s = settings(altitude_m=120.0)
    items = build_mission(make_route(), FRAME, s, LAUNCH)
    pts, _ = polyline(items)
    straight = float(np.hypot(*np.diff(np.vstack([[LAUNCH[:2]], pts]), axis=0).T).sum())
    orbit = 2 * math.pi * 80.0 + 90.0 / math.tan(math.radians(5.0))
    assert _flown(items) - straight == pytest.approx(orbit, abs=0.01)
    # an RTL mission has no orbit: back to launch in a straight line
    rtl = build_mission(make_route(), FRAME, settings(altitude_m=120.0, end="rtl"), LAUNCH)
    pts, _ = polyline(rtl)
    there = np.vstack([[LAUNCH[:2]], pts, [LAUNCH[:2]]])
    assert _flown(rtl) == pytest.approx(float(np.hypot(*np.diff(there, axis=0).T).sum()))


def test_endurance_too_short_for_one_transect() -> None:
    with pytest.raises(MissionError, match=r"the endurance \(1\.0 min\) is too short: transect 0"):
        build_sorties(make_route(), FRAME, settings(endurance_s=60.0), LAUNCH)
    with pytest.raises(MissionError, match="endurance_s must be a number > 0"):
        settings(endurance_s=0.0)

"""Planner invariants end to end on random fields with holes (hypothesis)."""

from __future__ import annotations

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely import affinity
from shapely.geometry import LineString, Polygon, box
from shapely.ops import unary_union
from test_decompose import orthogonal_polygon, star_polygon

from planner.coverage import coverage_fraction, length_over
from planner.path import sample_path
from planner.plan import PlanOptions, plan_coverage

SPACING, RADIUS = 40.0, 35.0


def _check(field: Polygon, nofly: list[Polygon], strategy: str) -> None:
    opts = PlanOptions(SPACING, RADIUS, strategy=strategy, min_lane_length=25.0)
    minx, miny = field.bounds[:2]
    start = (minx - 300.0, miny - 300.0, 0.3)
    cover, route = plan_coverage([field], start, opts, nofly=nofly)
    holes = unary_union([Polygon(r) for r in field.interiors])
    # every lane flown exactly once
    assert sorted(t.lane for t in route.transects) == list(range(len(cover.lanes)))
    assert coverage_fraction(field, cover.lanes, SPACING) >= 0.995
    if not holes.is_empty:
        assert length_over(cover.lanes, holes) < 1e-6
    if nofly:
        zones = unary_union(nofly)
        for path in route.transitions:
            if path:
                assert LineString(sample_path(path, 2.0)).intersection(zones).length < 1e-6
        for t in route.transects:
            u = ((t.exit[0] - t.entry[0]) / t.length, (t.exit[1] - t.entry[1]) / t.length)
            a = (t.entry[0] - route.lead_in * u[0], t.entry[1] - route.lead_in * u[1])
            b = (t.exit[0] + route.run_out * u[0], t.exit[1] + route.run_out * u[1])
            assert LineString([a, b]).intersection(zones).length < 1e-6
    # transitions start at the run-out pose and end at the lead-in pose: straight transects
    for k, t in enumerate(route.transects):
        path = route.transitions[k]
        if path:
            end = path[-1].end
            h = t.heading
            lead = (
                t.entry[0] - route.lead_in * math.cos(h),
                t.entry[1] - route.lead_in * math.sin(h),
            )
            assert math.dist(end, lead) < 1e-6


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 10_000),
    n=st.integers(5, 14),
    holes=st.integers(0, 3),
    strategy=st.sampled_from(["min-turn", "boustrophedon"]),
)
def test_random_star_fields(seed, n, holes, strategy):
    _check(star_polygon(seed, n, holes), [], strategy)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 10_000),
    rects=st.integers(2, 5),
    holes=st.integers(0, 2),
    angle=st.floats(0, math.pi),
)
def test_random_orthogonal_fields_with_a_no_fly_zone_beside(seed, rects, holes, angle):
    field = orthogonal_polygon(seed, rects, holes, angle)
    minx, miny, maxx, maxy = field.bounds
    # a no-fly zone 200 m east of the field, as tall as it
    zone = box(maxx + 200.0, miny, maxx + 400.0, maxy)
    _check(field, [affinity.rotate(zone, 0.0)], "min-turn")


def test_no_fly_zone_inside_the_field_is_flown_around():
    field = box(0, 0, 1000, 800)
    zone = box(400, 300, 600, 500)
    opts = PlanOptions(SPACING, RADIUS, min_lane_length=25.0)
    cover, route = plan_coverage([field], (-200.0, -200.0, 0.0), opts, nofly=[zone])
    flown = [LineString(sample_path(p, 2.0)) for p in route.transitions if p]
    assert all(ln.intersection(zone).length < 1e-6 for ln in flown)
    assert all(
        LineString([t.entry, t.exit]).intersection(zone).length < 1e-6 for t in route.transects
    )
    # what the zone and the room to turn before it leave unimaged is all that is lost
    assert (
        coverage_fraction(field.difference(zone.buffer(RADIUS + 40 + 30)), cover.lanes, SPACING)
        > 0.99
    )


def _lane(a, b, cell=0):
    from planner.sweep import Lane

    return Lane(a=a, b=b, cell=cell, theta=0.0)


def _imaged(lanes, field):
    from planner.coverage import lane_footprint

    return lane_footprint(lanes, SPACING).intersection(field).area


def test_trim_pulls_ends_in_where_the_next_cell_images_the_ground():
    from planner.plan import trim_imaged_ends

    # Below the diagonal, vertical lanes up to it; above it, horizontal lanes up to it: each
    # lane's strip overshoots the cut by a triangle the other cell's lanes image as well.
    field = box(0.0, 0.0, 400.0, 400.0)
    vertical = [_lane((x, 0.0), (x, x + 20.0)) for x in range(20, 400, 40)]
    horizontal = [_lane((0.0, y), (y + 20.0, y), cell=1) for y in range(20, 400, 40)]
    lanes = [*vertical, *horizontal]
    before = _imaged(lanes, field)
    trimmed = trim_imaged_ends(lanes, SPACING, field)
    # the corner's vertical lane lies within the first horizontal one's strip: dropped
    assert [ln.a for ln in trimmed if ln.cell == 0][0] == (60.0, 0.0)
    assert len(trimmed) == len(lanes) - 1
    saved = sum(ln.length for ln in lanes) - sum(ln.length for ln in trimmed)
    assert saved > 100.0  # about 20 m for each lane trimmed first
    assert before - _imaged(trimmed, field) <= 2.0 * len(lanes) * 0.5


def test_trim_keeps_lanes_edge_to_edge_and_drops_a_lane_imaged_whole():
    from planner.plan import trim_imaged_ends

    c, s = math.cos(math.radians(30.0)), math.sin(math.radians(30.0))

    def rot(x: float, y: float) -> tuple[float, float]:
        return (c * x - s * y, s * x + c * y)

    field = affinity.rotate(box(0.0, 0.0, 1400.0, 700.0), 30.0, origin=(0.0, 0.0))
    ys = [30.0 + 60.0 * k for k in range(12)]  # 12 strips of 60 m over 700 m
    lanes = [_lane(rot(0.0, y), rot(1400.0, y)) for y in ys]
    # strips exactly edge to edge (the rotation makes their shared edges inexact): no lane
    # is imaged by its neighbours, nothing is trimmed
    assert trim_imaged_ends(lanes, 60.0, field) == tuple(lanes)
    # a lane half a metre beside the fourth lies within it and the fifth: dropped
    extra = _lane(rot(0.0, ys[3] + 0.5), rot(1400.0, ys[3] + 0.5))
    got = trim_imaged_ends([*lanes, extra], 60.0, field)
    assert got == tuple(lanes)

"""DESIGN.md's rules on the missions themselves, for random fields with holes and a no-fly zone.

The planner's own property tests check lanes and routes; these check what an autopilot flies:
the waypoints with their circumscribed turns and the camera switched where PX4 switches it.
Run once with 40 examples per change of the planner (about 5 min); 8 here keep CI short.
Found so far: a short lane between two holes dropped unpatched (orthogonal, seed 600, 2 holes,
2 vehicles: 99.0 % coverage), fixed by planner.plan.patch_dropped.
"""

from __future__ import annotations

from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon, box

from geo.frame import LocalFrame
from geo.job import LocalJob
from missions.aircraft.vehicle import MissionSettings
from missions.build.check import violations
from missions.job import JobPlan, plan_job, summary
from planner.coverage import union_cells
from planner.plan import LEAD_IN_M, PlanOptions
from tests.planner.test_decompose import orthogonal_polygon, star_polygon

# random fields (stars, unions of rectangles, with holes) for one or two vehicles
JOBS = {
    "seed": st.integers(0, 10_000),
    "shape": st.sampled_from(["star", "orthogonal"]),
    "holes": st.integers(0, 2),
    "vehicles": st.integers(1, 2),
}


def _field(seed: int, shape: str, holes: int) -> Polygon:
    if shape == "star":
        return star_polygon(seed, 5 + seed % 8, holes)
    return orthogonal_polygon(seed, 2 + seed % 4, holes, (seed % 314) / 100.0)


def _plan(field: Polygon, zone: Polygon, launch: tuple, vehicles: int) -> JobPlan:
    job = LocalJob(LocalFrame(45.0, 7.0), (field,), ("random",), ({},), (zone,), ())
    mission = MissionSettings(trigger_distance_m=30.0)
    switch = mission.max_switch_distance
    # as missions.settings resolves them: the run-out reaches the camera-off item's waypoint
    options = PlanOptions(60.0, 40.0, run_out=max(LEAD_IN_M, switch), min_lane_length=switch)
    return plan_job(job, options, mission, [launch], vehicles=vehicles)


@example(seed=600, shape="orthogonal", holes=2, vehicles=2)
# found by `make fuzz`: the floating union of a pair dropped one cell, whose neighbour alone
# was re-cut as the pair: the team flew 54 % of the field (libgeos/geos#1344)
@example(seed=259, shape="star", holes=2, vehicles=2)
# found by `make fuzz`: a snap-rounded union was refused for 1.1e-3 m² more than its two cells
# (snapping 7 km of outline to 1 µm adds that much)
@example(seed=463, shape="star", holes=1, vehicles=2)
# found by CI's derandomized draw: a corridor between two holes swept across, not along it
# (98.89 %), and a team cell's ground beside a hole no lane reached (99.08 %)
@example(seed=6000, shape="orthogonal", holes=2, vehicles=1)
@example(seed=3632, shape="orthogonal", holes=1, vehicles=2)
@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**JOBS)
def test_random_field_missions_pass_the_rules(
    seed: int, shape: str, holes: int, vehicles: int
) -> None:
    field = _field(seed, shape, holes)
    minx, miny, maxx, maxy = field.bounds
    # beside the field, across the way from the launch point to part of it
    zone = box(maxx + 150.0, miny, maxx + 350.0, (miny + maxy) / 2.0)
    plan = _plan(field, zone, (maxx + 500.0, miny, None), vehicles)
    assert violations(plan.check) == []  # coverage, holes, no-fly, fillets, imaging, landing
    assert len(plan.vehicles) == vehicles
    if vehicles > 1:
        cells = plan.cover.cells
        union = union_cells(cells)
        assert abs(union.area - field.area) < 1e-4 * field.area
        assert sum(c.area for c in cells) - union.area < 1e-4 * field.area


# found by this test: a patch lane collinear with a main lane across the zone's corner was
# flown straight on (20.4 m inside the zone); a patch lane 1.2 m beside a zone was out of the
# tour's reach ("no tour avoids the no-fly zones"); so was a short lane grown to within a turn
# radius of the zone (156)
@example(seed=1, shape="star", holes=1, vehicles=2)
@example(seed=10, shape="star", holes=1, vehicles=1)
@example(seed=0, shape="orthogonal", holes=0, vehicles=1)
@example(seed=156, shape="orthogonal", holes=0, vehicles=1)
# found by `make fuzz`: a team cell's lane boxed in beside the zone refused the whole team; it
# is left out (and reported), and a cut that strands a lane is no candidate
@example(seed=0, shape="orthogonal", holes=2, vehicles=2)
# a snap-rounded overlay of the zone's neighbourhood refused a mixed-dimension input
@example(seed=486, shape="orthogonal", holes=0, vehicles=1)
@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**JOBS)
def test_a_nofly_zone_over_a_corner_of_random_fields(
    seed: int, shape: str, holes: int, vehicles: int
) -> None:
    # The zone takes a corner of the field: its ground cannot be imaged, the rest is held to
    # the coverage rule like any field, and every other rule holds.
    field = _field(seed, shape, holes)
    minx, miny, maxx, maxy = field.bounds
    w, h = maxx - minx, maxy - miny
    zone = box(maxx - 0.25 * w, miny - 100.0, maxx + 100.0, miny + 0.3 * h)
    plan = _plan(field, zone, (minx - 300.0, miny, None), vehicles)
    assert "coverage_outside_nofly_fraction" in plan.check
    assert violations(plan.check) == []  # coverage of the rest, no-fly, holes, fillets, landing


def test_a_lane_boxed_in_beside_a_zone_is_left_out_and_reported() -> None:
    # Random star field 74 with a zone over its corner: one lane lies where no turn onto it
    # clears the zone. The plan was refused ("no tour avoids the no-fly zones"); the lane is
    # now left out and counted, its ground swept again along the zone's edge, and every rule
    # holds, coverage included.
    field = _field(74, "star", 2)
    minx, miny, maxx, maxy = field.bounds
    w, h = maxx - minx, maxy - miny
    zone = box(maxx - 0.25 * w, miny - 100.0, maxx + 100.0, miny + 0.3 * h)
    plan = _plan(field, zone, (minx - 300.0, miny, None), 1)
    (vehicle,) = plan.vehicles
    assert vehicle.route.metrics["unreachable_lanes"] == 1
    assert summary(plan)["vehicles"][0]["unreachable_lanes"] == 1
    assert violations(plan.check) == []

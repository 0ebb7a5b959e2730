"""Layouts: the min-turn layout flies no more lanes than the baseline, covers and avoids holes."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely import affinity
from shapely.geometry import LineString, Polygon, box
from shapely.geometry.polygon import orient
from shapely.ops import unary_union

from geo.read import load
from planner.coverage import coverage_fraction, length_over, union_cells
from planner.decompose import decompose, decompositions
from planner.layout import Layout, baseline_layout, flown, main_directions, min_turn_layout
from planner.plan import PlanOptions, plan_coverage
from planner.sweep import (
    LaneCounter,
    baseline_directions,
    best_direction,
    single_direction_sweep,
)
from planner.sweep.baseline import _main_cost
from planner.sweep.holes import _Holes

DATA = Path(__file__).resolve().parents[1] / "data"
RULE = 0.995  # DESIGN.md: imaged legs widened by d/2 cover >= 99.5 % of the field
HOLE_TOL = 1e-6


def holes_of(field: Polygon) -> Polygon:
    """The field's holes as one geometry."""
    return unary_union([Polygon(r) for r in field.interiors])


def assert_flyable(field: Polygon, lay: Layout, d: float) -> None:
    """The layout images the field to the rule and flies no imaging lane over a hole."""
    holes = holes_of(field)
    assert holes.is_empty or length_over(lay.lanes, holes) <= HOLE_TOL
    assert coverage_fraction(field, lay.lanes, d) >= RULE
    # Lanes point at cells of the layout, and the cells cover the field.
    assert all(0 <= ln.cell < len(lay.cells) for ln in lay.lanes)
    assert union_cells(lay.cells).symmetric_difference(field).area < 1e-3 * field.area


def bench(name: str) -> tuple[Polygon, float, Polygon | None]:
    """A bench field in local metres, its lane spacing and its no-fly zones (if any)."""
    job = load([DATA / f"{name}.geojson"])
    keep_out = unary_union(job.nofly) if job.nofly else None
    return job.fields[0], float(job.field_properties[0]["lane_spacing_m"]), keep_out


# --------------------------------------------------------------------------------------------
# random fields


@st.composite
def nonconvex_fields(draw):
    """A union of 1-3 rotated rectangles (an L, a T, a cross...) with 0-2 small holes."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    spin = float(rng.uniform(0.0, 180.0))
    parts = [box(0.0, 0.0, float(rng.uniform(300.0, 700.0)), float(rng.uniform(150.0, 400.0)))]
    for _ in range(int(rng.integers(0, 3))):
        x0, y0 = rng.uniform(0.0, 400.0, 2)
        w, h = rng.uniform(60.0, 350.0, 2)
        tilt = float(rng.choice([0.0, 0.0, 35.0]))
        parts.append(affinity.rotate(box(x0, y0, x0 + w, y0 + h), tilt, origin=(x0, y0)))
    outer = unary_union(parts)
    if outer.geom_type != "Polygon" or outer.interiors:
        outer = parts[0]
    outer = affinity.rotate(outer.simplify(0.01), spin, origin=(0, 0))
    inner = outer.buffer(-15.0)
    holes: list[Polygon] = []
    for _ in range(int(rng.integers(0, 3))):
        if inner.is_empty:
            break
        minx, miny, maxx, maxy = inner.bounds
        cx, cy = rng.uniform(minx, maxx), rng.uniform(miny, maxy)
        hw, hh = rng.uniform(8.0, 50.0, 2)
        hole = affinity.rotate(box(cx - hw, cy - hh, cx + hw, cy + hh), float(rng.uniform(0, 180)))
        if inner.contains(hole) and all(hole.distance(o) > 10.0 for o in holes):
            holes.append(hole)
    field = orient(Polygon(outer.exterior.coords, [h.exterior.coords for h in holes]))
    return field, float(draw(st.sampled_from([25.0, 40.0])))


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(nonconvex_fields())
def test_random_fields_are_covered_avoid_holes_and_fly_no_more_than_the_baseline(case):
    field, d = case
    if not field.is_valid or field.area < 10 * d * d:
        return
    lay = min_turn_layout(field, d, None)
    assert_flyable(field, lay, d)
    assert flown(lay.lanes) <= flown(baseline_layout(field, d, None).lanes)


# --------------------------------------------------------------------------------------------
# bench fields


@pytest.mark.parametrize("name", ["thesis-spiral", "vm25-03", "ac300-ac5-0000"])
def test_bench_fields_fly_no_more_lanes_than_the_baseline(name):
    field, d, keep_out = bench(name)
    lay = min_turn_layout(field, d, keep_out)
    base = baseline_layout(field, d, keep_out)
    assert_flyable(field, lay, d)
    assert len(lay.lanes) <= len(base.lanes)


def test_a_comb_of_slanted_holes_flies_fewer_lanes_than_the_baseline():
    field, d, _ = bench("thesis-comb-holes")
    lay = min_turn_layout(field, d, None)
    assert_flyable(field, lay, d)
    # 53 for the baseline: cells along the slanted holes need fewer patch lanes.
    assert len(lay.lanes) < len(baseline_layout(field, d, None).lanes)
    assert lay.msa == pytest.approx(decompose(field).msa)


def test_no_lane_crosses_a_no_fly_zone():
    # The farm's airstrip zone lies beside the field (lanes may reach past its edge); a zone
    # over a corner of an L-shaped field and one over the middle of a hole-free one.
    field, d, keep_out = bench("farm-150ha-u-two-holes")
    cases = [(field, d, keep_out)]
    ell = orient(Polygon([(0, 0), (800, 0), (800, 300), (300, 300), (300, 700), (0, 700)]))
    cases.append((ell, 30.0, box(650.0, 200.0, 900.0, 400.0)))
    cases.append((box(0, 0, 600, 400), 25.0, box(250.0, 150.0, 330.0, 260.0)))
    for field, d, keep_out in cases:
        lay = min_turn_layout(field, d, keep_out)
        assert not any(LineString([ln.a, ln.b]).intersects(keep_out) for ln in lay.lanes)
        assert len(lay.lanes) <= len(baseline_layout(field, d, keep_out).lanes)
        # What the zone leaves of the field is still imaged.
        assert coverage_fraction(field.difference(keep_out), lay.lanes, d) >= RULE


def test_an_x_flies_each_arm_along_its_length():
    d = 30.0
    arm = box(-600.0, -60.0, 600.0, 60.0)
    field = orient(unary_union([arm, affinity.rotate(arm, 90.0, origin=(0, 0))]))
    lay = min_turn_layout(field, d, None)
    assert_flyable(field, lay, d)
    # One direction needs 1200 / 30 = 40 lanes; the arms each along their length need 4 + 4
    # and the overlap nothing more.
    assert len(baseline_layout(field, d, None).lanes) >= 40
    assert len(lay.lanes) <= 12
    assert len({round(ln.theta % math.pi, 6) for ln in lay.lanes}) == 2


def test_cells_of_one_direction_are_flown_as_one():
    # A U: the decomposition's cells are the two arms and the base; flown in one direction
    # across the arms, their lanes run on through the base.
    d = 25.0
    field = orient(Polygon([(0, 0), (600, 0), (600, 500), (450, 500), (450, 150), (150, 150),
                            (150, 500), (0, 500)]))  # fmt: skip
    lay = min_turn_layout(field, d, None)
    assert_flyable(field, lay, d)
    assert len(lay.lanes) <= len(baseline_layout(field, d, None).lanes)
    assert len(lay.cells) <= len(decompose(field).cells)


def test_the_same_field_gives_the_same_layout():
    field, d, _ = bench("thesis-spiral")
    a, b = min_turn_layout(field, d, None), min_turn_layout(field, d, None)
    assert a.lanes == b.lanes
    assert [c.wkt for c in a.cells] == [c.wkt for c in b.cells]


@pytest.mark.parametrize("name", ["thesis-comb-holes", "farm-150ha-u-two-holes"])
def test_the_layout_with_a_worker_is_the_layout_in_turn(name, monkeypatch):
    # The decompositions and the single directions' sweeps made in a worker process while
    # this one ranks directions and searches give the layout made all here, bit for bit.
    import contextlib
    import sys

    import planner.layout as layout
    import planner.workers as workers
    from planner.workers import cores

    field, d, keep_out = bench(name)
    rules = PlanOptions(d, 45.0).lane_rules
    jobs = []
    real = layout.submit

    def spy(pool, fn, *args, **kwargs):
        jobs.append((fn.__name__, real(pool, fn, *args, **kwargs)))
        return jobs[-1][1]

    monkeypatch.setattr(layout, "submit", spy)
    monkeypatch.setattr(workers, "submit", spy)  # shares of steps
    side = min_turn_layout(field, d, keep_out, rules)
    made = len(jobs)
    monkeypatch.setattr(layout, "workers", lambda n: contextlib.nullcontext(None))
    alone = min_turn_layout(field, d, keep_out, rules)
    assert side.lanes == alone.lanes and side.msa == alone.msa
    assert [c.wkb for c in side.cells] == [c.wkb for c in alone.cells]
    assert all(job is None for _, job in jobs[made:])
    side_jobs = [job for _, job in jobs[:made]]
    if cores() > 1 and sys.platform.startswith("linux"):
        assert all(job is not None and job.done() for job in side_jobs)
        assert not any(job.exception() for job in side_jobs if not job.cancelled())
        names = [name for name, _ in jobs[:made]]
        # the minimum-altitude partitions, the partitions along the main directions and the
        # single directions' sweeps (none shared where this process swept all but one while
        # the worker found the partitions: timing)
        assert names[0] == "minimum_altitude_partitions" and 1 <= names.count("_take_front") <= 2
        # a partition searched in the worker, its counts taken here
        searched = [job for name, job in jobs[:made] if name == "_partition_counts"]
        assert any(not job.cancelled() and job.result() for job in searched)


def test_the_baseline_layout_is_the_single_direction_sweep():
    field, d, _ = bench("vm25-03")
    theta, lanes = single_direction_sweep(field, d)
    base = baseline_layout(field, d, None)
    assert base.lanes == lanes and base.cells == (field,)


# --------------------------------------------------------------------------------------------
# the pieces


def test_main_directions_weigh_edges_by_length():
    rect = affinity.rotate(box(0, 0, 900, 100), 30.0, origin=(0, 0))
    dirs = main_directions(rect, 3)
    assert len(dirs) == 2  # a rectangle has two edge directions
    # The long edges' normal first (1800 m of edges along it against 200 m).
    assert math.degrees(dirs[0]) == pytest.approx(120.0)
    assert math.degrees(dirs[1]) == pytest.approx(30.0)
    assert main_directions(rect, 0) == []


def test_decompositions_start_with_the_decomposition_and_are_partitions():
    field, _, _ = bench("thesis-comb-holes")
    decs = decompositions(field, directions=main_directions(field, 3))
    first = decompose(field)
    assert decs[0].cells == first.cells and decs[0].msa == pytest.approx(first.msa)
    assert len(decs) > 2
    keys = set()
    for dec in decs:
        union = unary_union(dec.cells)
        assert union.symmetric_difference(field).area < 1e-3
        assert sum(c.area for c in dec.cells) == pytest.approx(field.area, rel=1e-9)
        assert dec.msa >= first.msa - 1e-6  # the first has the least altitude
        keys.add(tuple(sorted(round(c.area, 3) for c in dec.cells)))
    assert len(keys) == len(decs)


def test_lane_counter_counts_the_main_lanes():
    field, d, _ = bench("thesis-comb-holes")
    for fit in (True, False):
        counter = LaneCounter(field, d, fit=fit)
        for theta in (0.0, 0.7, math.pi / 2):
            lanes = counter.lanes(field, theta)
            count, length = counter.count(field, theta)
            assert count == len(lanes)
            assert length == pytest.approx(sum(ln.length for ln in lanes), rel=1e-9)


def test_best_direction_skips_only_directions_that_cannot_fly_few_enough():
    field, d, _ = bench("vm25-03")
    thetas = baseline_directions(field, d)
    assert 1 <= len(thetas) <= 5
    theta, lanes = best_direction(field, d, thetas)
    assert (theta, lanes) == single_direction_sweep(field, d)
    assert best_direction(field, d, thetas, at_most=len(lanes)) == (theta, lanes)
    assert best_direction(field, d, thetas, at_most=len(lanes) - 1) is None


# A team cell as a cut left it (thesis-x-shape, 4 vehicles): a spike 0.03 m wide and 800 m
# long along its west side, which no lane flies.
SPIKED = shapely.from_wkt(
    "POLYGON ((311.7068895977827 -211.69341407904173, 304.923444327614 -204.90997239135316, "
    "277.9708277588885 -177.95737005687155, 270.1761832210187 -170.16272963551748, "
    "238.62708121690918 -138.61364429315253, 225.8354264282182 -125.82199626000357, "
    "181.436627690271 -81.42322096999612, 0.0002927448364858 100.01301815509254, "
    "-400.00024716730724 500.01334681853524, -400.03411718835747 500.01334694779143, "
    "-400.00011719587013 -499.9863102891648, -399.99971117989315 300.0141788865678, "
    "-18.562573619834154 -81.42327374023898, 311.7068895977827 -211.69341407904173))"
)


@pytest.mark.parametrize(
    ("name", "bridge"),
    [
        ("thesis-comb-holes", False),
        ("vm25-03", False),
        ("farm-60ha-convex", False),
        ("farm-150ha-u-two-holes", True),
    ],
)
def test_baseline_directions_bound_skips_no_direction_that_ranks(name, bridge):
    # The width bound only skips directions that could not rank among the best few: the same
    # answer as ranking every direction (a team cell too, with the field's holes kept out).
    field, d, keep_out = bench(name)
    rules = PlanOptions(d, 40.0, bridge=bridge).lane_rules
    half = field.intersection(box(*field.bounds[:2], field.centroid.x, field.bounds[3]))
    for poly in (field, max(getattr(half, "geoms", [half]), key=lambda g: g.area), SPIKED):
        holes = _Holes(poly, keep_out)
        every = sorted(_main_cost(poly, math.radians(k), d, holes, rules) for k in range(180))
        got = baseline_directions(poly, d, keep_out=keep_out, rules=rules)
        assert got == tuple(theta for _, _, theta in every[: len(got)])
        assert len(got) == 5


def test_bridging_layout_flies_a_comb_across_its_notches_with_fewer_lanes_and_path():
    # A comb of four teeth 200 m wide and 300 m long with 60 m gaps between them: clipped to
    # the field every lane across the teeth is four transects; bridged, one.
    teeth = [box(x, 200, x + 200, 500) for x in (0, 260, 520, 780)]
    field = orient(unary_union([box(0, 0, 980, 200), *teeth]))
    opts = PlanOptions(40.0, 30.0)
    assert opts.lane_rules.bridge == pytest.approx(60.0 + math.pi * 30.0)
    assert PlanOptions(40.0, 30.0, bridge=False).lane_rules.bridge == 0.0
    assert PlanOptions(40.0, 30.0, strategy="boustrophedon").lane_rules.bridge == 0.0
    bridged = min_turn_layout(field, 40.0, None, opts.lane_rules)
    clipped = min_turn_layout(field, 40.0, None, PlanOptions(40.0, 30.0, bridge=False).lane_rules)
    assert_flyable(field, bridged, 40.0)
    assert len(bridged.lanes) < len(clipped.lanes)
    start = (-300.0, -300.0, 0.0)
    ours = plan_coverage([field], start, opts)[1]
    kept_in = plan_coverage([field], start, PlanOptions(40.0, 30.0, bridge=False))[1]
    assert len(ours.transects) < len(kept_in.transects)
    assert ours.total_length < kept_in.total_length


def test_lane_rules_keep_lanes_two_radii_apart_only_where_the_spacing_allows():
    assert PlanOptions(60.0, 28.0).lane_rules.min_gap == 56.0
    assert PlanOptions(50.0, 40.0).lane_rules.min_gap == 0.0  # d < 2R: the tour skips lanes

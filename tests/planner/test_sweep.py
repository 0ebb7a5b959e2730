"""Sweep lanes: lane counts, coverage to the edges, no lane over a hole, merging, the baseline."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely import affinity
from shapely.geometry import LineString, Polygon, box, shape
from shapely.geometry.polygon import orient
from shapely.ops import unary_union

from geo.frame import LocalFrame
from planner.coverage import coverage_fraction, lane_footprint, lane_segments, length_over
from planner.errors import PlanningError
from planner.sweep import Lane, LaneRules, single_direction_sweep, sweep

DATA = Path(__file__).resolve().parents[1] / "data"
RULE = 0.995  # DESIGN.md: imaged legs widened by d/2 cover >= 99.5 % of the field
HOLE_TOL = 1e-6


def holes_of(field: Polygon) -> Polygon:
    """The field's holes as one geometry."""
    return unary_union([Polygon(r) for r in field.interiors])


def over_holes(field: Polygon, lanes) -> float:
    """Lane length over the field's holes (0 without holes)."""
    holes = holes_of(field)
    return 0.0 if holes.is_empty else length_over(lanes, holes)


def load_field(name: str) -> tuple[Polygon, float]:
    """A bench field in local metres and its lane spacing."""
    doc = json.loads((DATA / f"{name}.geojson").read_text())
    feat = next(f for f in doc["features"] if f["properties"].get("role") == "field")
    geom = shape(feat["geometry"])
    lons, lats = np.asarray(geom.exterior.coords).T
    frame = LocalFrame.around(lons, lats)
    return orient(frame.geometry_to_local(geom)), float(feat["properties"]["lane_spacing_m"])


# --------------------------------------------------------------------------------------------
# coverage helpers


def test_footprint_has_flat_ends_and_half_spacing_each_side():
    fp = lane_footprint([((0.0, 0.0), (100.0, 0.0))], 20.0)
    assert fp.area == pytest.approx(100.0 * 20.0)
    assert fp.bounds == pytest.approx((0.0, -10.0, 100.0, 10.0))


def test_coverage_fraction_excludes_holes_and_accepts_arrays():
    field = box(0, 0, 100, 100).difference(box(10, 40, 90, 60))
    lanes = np.array([[[0.0, 20.0], [100.0, 20.0]]])
    # 100 x 40 of the 100*100 - 80*20 = 8400 m² imaged.
    assert coverage_fraction(field, lanes, 40.0) == pytest.approx(4000.0 / 8400.0)
    assert coverage_fraction(field, [], 40.0) == 0.0


def test_length_over_counts_only_the_part_inside():
    region = box(40, -10, 60, 10)
    assert length_over([((0.0, 0.0), (100.0, 0.0))], region) == pytest.approx(20.0)
    assert length_over([((0.0, 50.0), (100.0, 50.0))], region) == 0.0
    assert lane_segments([]).shape == (0, 2, 2)


def test_lane_length_and_validation():
    assert Lane((0.0, 0.0), (3.0, 4.0), 0, 0.0).length == pytest.approx(5.0)
    with pytest.raises(PlanningError):
        sweep(box(0, 0, 10, 10), [box(0, 0, 10, 10)], [], 5.0)
    with pytest.raises(PlanningError):
        sweep(box(0, 0, 10, 10), [box(0, 0, 10, 10)], [0.0], 0.0)
    with pytest.raises(PlanningError):
        single_direction_sweep(box(0, 0, 10, 10), 5.0, step_deg=0.0)


# --------------------------------------------------------------------------------------------
# one cell


@pytest.mark.parametrize("width", [230.0, 240.0, 29.0, 30.0])
def test_rectangle_along_short_side_needs_ceil_w_over_d_lanes(width):
    d = 30.0
    rect = box(0, 0, 1000, width)
    # theta = pi/2: the width is measured along y, lanes run along x.
    lanes = sweep(rect, [rect], [math.pi / 2], d)
    assert len(lanes) == math.ceil(width / d)
    assert coverage_fraction(rect, lanes, d) >= RULE
    for ln in lanes:
        assert ln.a[1] == pytest.approx(ln.b[1])  # along x
        assert ln.cell == 0 and ln.theta == pytest.approx(math.pi / 2)


def test_rotated_rectangle_is_covered_to_the_corners():
    d = 25.0
    rect = affinity.rotate(box(0, 0, 600, 190), 33.0, origin=(0, 0))
    theta = math.radians(33.0) + math.pi / 2
    lanes = sweep(rect, [rect], [theta], d, target=0.0)
    assert len(lanes) == math.ceil(190 / d)
    assert coverage_fraction(rect, lanes, d) > 0.9999


def test_slanted_cell_is_covered_to_its_edges_without_patches():
    # A trapezoid whose ends slant: centreline chords would leave corners; the extents do not.
    d = 40.0
    trap = Polygon([(0, 0), (1000, 0), (800, 400), (150, 400)])
    lanes = sweep(trap, [trap], [math.pi / 2], d, target=0.0)
    assert len(lanes) == 10
    assert coverage_fraction(trap, lanes, d) > 0.9999


def _offsets(lanes) -> list[float]:
    """Lane offsets across lanes running along x (their y), sorted."""
    return sorted(round(ln.a[1], 6) for ln in lanes)


def test_min_gap_spaces_lanes_for_half_circle_turns_and_keeps_coverage():
    # Width 460 at d = 60 needs 8 strips; tiled flush with both edges they would be
    # (460 - 60) / 7 = 57.1 m apart, closer than 2R = 58: every U-turn would be a loop.
    d, gap = 60.0, 58.0
    rect = box(0, 0, 1000, 460)
    plain = _offsets(sweep(rect, [rect], [math.pi / 2], d))
    assert min(np.diff(plain)) < gap
    lanes = sweep(rect, [rect], [math.pi / 2], d, rules=LaneRules(min_gap=gap))
    ys = _offsets(lanes)
    assert len(ys) == len(plain) == 8
    assert np.diff(ys) == pytest.approx([gap] * 7)
    assert (ys[0] + ys[-1]) / 2.0 == pytest.approx(230.0)  # centred: both edges overhang
    assert ys[0] > 0.0 and ys[-1] < 460.0
    assert coverage_fraction(rect, lanes, d) > 0.9999


def test_min_gap_holds_where_offsets_are_fitted_to_a_slanted_hole():
    # The hole's slanted edges make the sweep move spare overlap to the lanes stopping there;
    # the gap floor must hold there too, and the cell stays imaged.
    d, gap = 60.0, 58.0
    hole = Polygon([(400, 150), (600, 120), (650, 300), (420, 330)])
    field = Polygon(box(0, 0, 1000, 460).exterior.coords, [hole.exterior.coords])
    plain = sorted(set(_offsets(sweep(field, [field], [math.pi / 2], d, target=0.0))))
    assert min(np.diff(plain)) < gap
    # The main lanes keep the floor; patch lanes over what the hole leaves come on top.
    main = sweep(field, [field], [math.pi / 2], d, target=0.0, rules=LaneRules(min_gap=gap))
    assert min(np.diff(sorted(set(_offsets(main))))) >= gap - 1e-6
    lanes = sweep(field, [field], [math.pi / 2], d, rules=LaneRules(min_gap=gap))
    assert over_holes(field, lanes) <= HOLE_TOL
    assert coverage_fraction(field, lanes, d) >= RULE


def _u_field(notch_width: float, hole: Polygon | None = None) -> Polygon:
    """A 600 x 400 field with a notch from the top, `notch_width` wide and 250 deep."""
    lo, hi = 300.0 - notch_width / 2.0, 300.0 + notch_width / 2.0
    outline = [(0, 0), (600, 0), (600, 400), (hi, 400), (hi, 150), (lo, 150), (lo, 400), (0, 400)]
    return Polygon(outline, [] if hole is None else [hole.exterior.coords])


def test_bridge_flies_lanes_across_a_narrow_notch_and_not_across_a_hole_or_a_wide_one():
    d = 40.0
    rules = LaneRules(bridge=150.0)
    lanes_across = [math.pi / 2]  # lanes along x, across the notch
    field = _u_field(100.0)
    clipped = sweep(field, [field], lanes_across, d, target=0.0)
    bridged = sweep(field, [field], lanes_across, d, target=0.0, rules=rules)
    # 10 strips; the 6 above the notch's bottom come in two pieces unless bridged.
    assert len(clipped) == 16 and len(bridged) == 10
    assert coverage_fraction(field, bridged, d) > 0.9999
    # a notch wider than the bridge splits lanes as before
    wide = _u_field(200.0)
    assert len(sweep(wide, [wide], lanes_across, d, target=0.0, rules=rules)) == 16
    # a hole in a bridged span still splits its lanes, and nothing is imaged over it
    hole = box(100, 250, 180, 330)
    holed = _u_field(100.0, hole)
    lanes = sweep(holed, [holed], lanes_across, d, rules=rules)
    assert over_holes(holed, lanes) <= HOLE_TOL
    beside = [ln for ln in lanes if 250 < ln.a[1] < 330 and ln.length > 300]
    assert beside  # right of the hole, across the notch: one lane each
    assert all(min(ln.a[0], ln.b[0]) >= 180 and max(ln.a[0], ln.b[0]) >= 590 for ln in beside)
    assert coverage_fraction(holed, lanes, d) >= RULE


def test_lanes_are_split_at_a_hole_and_never_cross_it():
    d = 30.0
    field = Polygon(box(0, 0, 900, 600).exterior.coords, [box(300, 200, 500, 350).exterior.coords])
    lanes = sweep(field, [field], [math.pi / 2], d)
    assert over_holes(field, lanes) <= HOLE_TOL
    assert coverage_fraction(field, lanes, d) >= RULE
    # Lanes whose line crosses the hole come in two pieces, one on each side.
    crossing = [ln for ln in lanes if 200 < ln.a[1] < 350]
    assert crossing and all(
        max(ln.a[0], ln.b[0]) <= 300 or min(ln.a[0], ln.b[0]) >= 500 for ln in crossing
    )


def test_lane_along_a_hole_edge_is_moved_off_it():
    # Width 200 = 5 strips of 40: lanes at y = 20, 60, ... 180 run exactly along the hole's
    # edges at y = 60 and y = 140; they are moved a little instead of being cut away.
    d = 40.0
    field = Polygon(box(-200, 0, 200, 200).exterior.coords, [box(-40, 60, 40, 140).exterior.coords])
    lanes = sweep(field, [field], [math.pi / 2], d, target=0.0)
    assert over_holes(field, lanes) <= HOLE_TOL
    assert coverage_fraction(field, lanes, d) > 0.999
    assert len(lanes) == 6  # only the middle lane is split by the hole


def test_keep_out_is_never_crossed():
    d = 30.0
    field = Polygon([(0, 0), (600, 0), (600, 300), (0, 400)])
    # Just past the slanted top edge, where lanes reach to image the corners of their strips.
    nofly = Polygon([(0, 400.5), (600, 300.5), (600, 500), (0, 500)])
    assert length_over(sweep(field, [field], [0.0], d), nofly) > 1.0
    lanes = sweep(field, [field], [0.0], d, keep_out=nofly)
    assert length_over(lanes, nofly) <= HOLE_TOL
    assert coverage_fraction(field, lanes, d) >= RULE


def test_sweep_is_deterministic():
    field, d = load_field("thesis-spiral")
    first = sweep(field, [field], [0.3], d)
    assert first == sweep(field, [field], [0.3], d)


# --------------------------------------------------------------------------------------------
# random polygons with holes


@st.composite
def fields_with_holes(draw):
    """A random star-shaped polygon (or rectangle) with 0-3 small rectangular holes."""
    rng_seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(rng_seed)
    if draw(st.booleans()):
        n = draw(st.integers(5, 12))
        # Gaps under pi keep the polygon star-shaped around the origin, hence simple.
        gaps = rng.uniform(1.0, 3.0, n)
        ang = np.cumsum(gaps) / gaps.sum() * 2 * math.pi
        r = rng.uniform(150.0, 500.0, n)
        outer = Polygon(np.column_stack((r * np.cos(ang), r * np.sin(ang))))
        r_in = float(r.min())
    else:
        w, h = rng.uniform(200.0, 900.0, 2)
        outer = affinity.rotate(box(-w / 2, -h / 2, w / 2, h / 2), float(rng.uniform(0, 180)))
        r_in = float(min(w, h)) / 2
    holes: list[Polygon] = []
    inner = outer.buffer(-5.0)
    for _ in range(draw(st.integers(0, 3))):
        a, f = rng.uniform(0, 2 * math.pi), rng.uniform(0.0, 0.6)
        cx, cy = f * r_in * math.cos(a), f * r_in * math.sin(a)
        hw, hh = rng.uniform(5.0, 0.15 * r_in, 2)
        hole = affinity.rotate(box(cx - hw, cy - hh, cx + hw, cy + hh), float(rng.uniform(0, 180)))
        if inner.contains(hole) and all(hole.distance(o) > 5.0 for o in holes):
            holes.append(hole)
    field = orient(Polygon(outer.exterior.coords, [h.exterior.coords for h in holes]))
    spacing = draw(st.sampled_from([20.0, 30.0, 45.0]))
    return field, spacing


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fields_with_holes(), st.sampled_from([0.0, 0.4, math.pi / 2, 2.3]))
def test_random_fields_one_cell_are_covered_and_holes_avoided(case, theta):
    field, d = case
    if not field.is_valid or field.area < 10 * d * d:
        return
    lanes = sweep(field, [field], [theta], d)
    assert over_holes(field, lanes) <= HOLE_TOL
    assert coverage_fraction(field, lanes, d) >= RULE
    assert all(ln.length >= 1.0 for ln in lanes)


# --------------------------------------------------------------------------------------------
# several cells


def test_adjacent_cells_with_the_same_direction_merge_across_their_cut():
    d = 30.0
    left = box(0, 0, 500, 200)
    right = box(500, -40, 1000, 230)  # wider: its lanes need not line up by themselves
    field = left.union(right)
    theta = math.pi / 2
    both = sweep(field, [left, right], [theta, theta], d)
    alone = sweep(field, [left], [theta], d) + sweep(field, [right], [theta], d)
    assert len(both) < len(alone)
    assert any(min(ln.a[0], ln.b[0]) < 400 and max(ln.a[0], ln.b[0]) > 600 for ln in both)
    assert coverage_fraction(field, both, d) >= RULE
    # Directions equal modulo pi are the same sweep direction.
    flipped = sweep(field, [left, right], [theta, theta + math.pi], d)
    assert len(flipped) == len(both)


def test_cells_around_a_hole_are_covered_and_no_lane_crosses_it():
    d = 25.0
    hole = Polygon([(400, 250), (600, 220), (640, 380), (420, 400)])
    field = Polygon(box(0, 0, 1000, 600).exterior.coords, [hole.exterior.coords])
    cells = [
        Polygon([(0, 0), (1000, 0), (600, 220), (400, 250)]),
        Polygon([(1000, 0), (1000, 600), (640, 380), (600, 220)]),
        Polygon([(1000, 600), (0, 600), (420, 400), (640, 380)]),
        Polygon([(0, 600), (0, 0), (400, 250), (420, 400)]),
    ]
    assert unary_union(cells).symmetric_difference(field).area < 1e-6
    lanes = sweep(field, cells, [math.pi / 2, 0.0, math.pi / 2, 0.0], d)
    assert over_holes(field, lanes) <= HOLE_TOL
    assert coverage_fraction(field, lanes, d) >= RULE
    assert {ln.cell for ln in lanes} == {0, 1, 2, 3}


# --------------------------------------------------------------------------------------------
# the single-direction baseline


def test_baseline_sweeps_a_long_rectangle_along_its_long_side():
    d = 30.0
    rect = affinity.rotate(box(0, 0, 1200, 200), 20.0, origin=(0, 0))
    theta, lanes = single_direction_sweep(rect, d)
    # The width is measured across the short side: theta is the long side's normal.
    assert math.degrees(theta) == pytest.approx(110.0)
    assert len(lanes) == math.ceil(200 / d)
    assert coverage_fraction(rect, lanes, d) >= RULE


@pytest.mark.parametrize("name", ["thesis-comb-holes", "thesis-spiral", "farm-150ha-u-two-holes"])
def test_baseline_covers_bench_fields_and_avoids_their_holes(name):
    field, d = load_field(name)
    theta, lanes = single_direction_sweep(field, d)
    assert 0.0 <= theta < math.pi
    assert over_holes(field, lanes) <= HOLE_TOL
    assert coverage_fraction(field, lanes, d) >= RULE
    # Lanes are clipped to the field: none runs wholly outside it.
    assert all(LineString([ln.a, ln.b]).intersects(field) for ln in lanes)


@pytest.mark.parametrize("name", ["thesis-comb-holes", "ac300-ac5-0000"])
def test_patching_stops_early_only_where_measuring_again_would_stop(monkeypatch, name):
    """A patch round whose lanes clear the target by _SURE_SURPLUS skips the next footprint:
    the lanes are those of measuring every round."""
    import planner.sweep.patch as patch_module

    field, d = load_field(name)
    theta = single_direction_sweep(field, d)[0]
    rounds = []
    real = patch_module.lane_footprint
    monkeypatch.setattr(patch_module, "lane_footprint", lambda *a: rounds.append(1) or real(*a))
    early = sweep(field, [field], [theta], d)
    assert len(rounds) == 1  # one round of patches cleared the target for sure
    monkeypatch.setattr(patch_module, "_SURE_SURPLUS", math.inf)  # never sure: measure again
    measured = sweep(field, [field], [theta], d)
    assert [(ln.a, ln.b) for ln in measured] == [(ln.a, ln.b) for ln in early]
    assert len(rounds) == 3  # it took a second footprint to see what the first round knew


def test_shared_holes_are_one_plan_long_and_change_no_lane():
    from planner.sweep import shared_holes
    from planner.sweep.holes import _holes_of

    field, d = load_field("farm-150ha-u-two-holes")
    assert _holes_of(field) is not _holes_of(field)  # outside a block: made afresh
    with shared_holes():
        first = _holes_of(field)
        assert _holes_of(Polygon(field.exterior, field.interiors)) is first  # same geometry
        with shared_holes():  # nested: the outer block's
            assert _holes_of(field) is first
        inside = sweep(field, [field], [0.3], d)
    assert _holes_of(field) is not first
    assert [(ln.a, ln.b) for ln in sweep(field, [field], [0.3], d)] == [
        (ln.a, ln.b) for ln in inside
    ]

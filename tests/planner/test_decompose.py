"""Minimum-altitude decomposition: exact partitions, never worse than the start, bench shapes."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely import affinity
from shapely.geometry import MultiPolygon, Polygon, box, shape
from shapely.geometry.polygon import orient

from geo.frame import LocalFrame
from planner.altitude import min_altitude
from planner.coverage import union_cells
from planner.decompose import Decomposition, decompose
from planner.errors import PlanningError

DATA = Path(__file__).resolve().parents[1] / "data"
# Partition checks: areas in m² (cells share exact vertices, so the error is rounding only).
AREA_TOL = 1e-3
# Altitude comparisons in metres.
TOL = 1e-4
# The trapezoidal start equals the whole polygon's minimum altitude up to cut ends snapped to
# vertices within a millimetre (projected fields): allow a centimetre.
SNAP_SLACK = 1e-2


def load_field(name: str) -> Polygon:
    """A bench field from tests/data, projected to local metres."""
    doc = json.loads((DATA / f"{name}.geojson").read_text())
    feature = next(f for f in doc["features"] if f["properties"].get("role") == "field")
    geom = shape(feature["geometry"])
    lons, lats = np.asarray(geom.exterior.coords).T
    return orient(LocalFrame.around(lons, lats).geometry_to_local(geom), 1.0)


def star_polygon(seed: int, n: int, n_holes: int) -> Polygon:
    """A random star-shaped polygon around the origin with up to `n_holes` small convex holes."""
    rng = np.random.default_rng(seed)
    # One vertex per angular sector: increasing angles make the ring simple.
    angles = 2.0 * math.pi * (np.arange(n) + rng.uniform(0.0, 0.8, n)) / n
    radii = rng.uniform(300.0, 1000.0, n)
    outer = Polygon(np.column_stack((radii * np.cos(angles), radii * np.sin(angles))))
    return _with_holes(outer, rng, n_holes)


def orthogonal_polygon(seed: int, n_rects: int, n_holes: int, angle: float) -> Polygon:
    """A random union of grid rectangles (largest part), rotated, with small square holes."""
    rng = np.random.default_rng(seed)
    rects = []
    for _ in range(n_rects):
        x0, y0 = rng.integers(0, 8, 2) * 100.0
        w, h = rng.integers(1, 5, 2) * 100.0
        rects.append(box(x0, y0, x0 + w, y0 + h))
    union = shapely.union_all(rects)
    parts = list(union.geoms) if isinstance(union, MultiPolygon) else [union]
    base = max(parts, key=lambda p: p.area)
    base = _with_holes(Polygon(base.exterior), rng, n_holes, square=True)
    return orient(affinity.rotate(base, angle, origin=(0, 0), use_radians=True), 1.0)


def _with_holes(outer: Polygon, rng: np.random.Generator, n_holes: int, square: bool = False):
    """`outer` with up to `n_holes` small holes placed at random, clear of everything else."""
    holes: list[Polygon] = []
    minx, miny, maxx, maxy = outer.bounds
    for _ in range(40 * n_holes):
        if len(holes) == n_holes:
            break
        cx, cy = rng.uniform(minx, maxx), rng.uniform(miny, maxy)
        r = rng.uniform(20.0, 60.0)
        if square:
            hole = box(cx - r, cy - r, cx + r, cy + r)
        else:
            k = int(rng.integers(3, 7))
            a = np.sort(rng.uniform(0.0, 2.0 * math.pi, k))
            hole = shapely.convex_hull(
                shapely.multipoints(np.column_stack((cx + r * np.cos(a), cy + r * np.sin(a))))
            )
            if not isinstance(hole, Polygon) or hole.area < 10.0:
                continue
        clear = hole.buffer(15.0)
        if outer.contains(clear) and all(clear.disjoint(h) for h in holes):
            holes.append(hole)
    poly = Polygon(outer.exterior, [h.exterior for h in holes])
    return orient(poly, 1.0)


def assert_partition(poly: Polygon, dec: Decomposition) -> None:
    """Cells are valid, hole-free, cover `poly` exactly and do not overlap."""
    assert len(dec.cells) == len(dec.thetas) >= 1
    for cell in dec.cells:
        assert isinstance(cell, Polygon)
        assert cell.is_valid, shapely.is_valid_reason(cell)
        assert not cell.interiors
        assert cell.exterior.is_ccw
        assert cell.area > 0.0
        xy = np.asarray(cell.exterior.coords)[:-1]
        e_in, e_out = xy - np.roll(xy, 1, axis=0), np.roll(xy, -1, axis=0) - xy
        cos = (e_in * e_out).sum(axis=1) / np.hypot(*e_in.T) / np.hypot(*e_out.T)
        assert cos.min() > -1.0 + 1e-9, "a cell has a spike (an edge doubling back)"
    assert abs(sum(c.area for c in dec.cells) - poly.area) < AREA_TOL * len(dec.cells)
    assert union_cells(dec.cells).symmetric_difference(poly).area < AREA_TOL * len(dec.cells)


def assert_costs(poly: Polygon, dec: Decomposition) -> None:
    """msa and thetas are the cells' own minimum altitudes; never worse than the start."""
    found = [min_altitude(c) for c in dec.cells]
    assert dec.thetas == tuple(theta for _, theta in found)
    assert dec.msa == pytest.approx(sum(alpha for alpha, _ in found), abs=TOL)
    # Merging cells of equal cost may add up to a millimetre in all (projected fields' skew).
    assert dec.msa <= dec.initial_msa + 1e-3 + TOL
    # The trapezoidal start costs the whole polygon's minimum altitude, so we never do worse.
    assert dec.msa <= min_altitude(poly)[0] + SNAP_SLACK
    assert dec.initial_cells >= 1


def l_shape() -> Polygon:
    """Two 20 m wide arms of 100 m."""
    return Polygon([(0, 0), (100, 0), (100, 20), (20, 20), (20, 100), (0, 100)])


def u_shape() -> Polygon:
    """A 100 x 100 U with 20 m wide walls and base."""
    return Polygon(
        [(0, 0), (100, 0), (100, 100), (80, 100), (80, 20), (20, 20), (20, 100), (0, 100)]
    )


def test_l_shape_beats_one_cell() -> None:
    poly = l_shape()
    dec = decompose(poly)
    assert_partition(poly, dec)
    assert_costs(poly, dec)
    assert min_altitude(poly)[0] == pytest.approx(100.0)
    assert dec.msa == pytest.approx(40.0, abs=TOL)
    assert len(dec.cells) == 2


def test_u_shape_beats_one_cell() -> None:
    poly = u_shape()
    dec = decompose(poly)
    assert_partition(poly, dec)
    assert_costs(poly, dec)
    assert dec.msa < min_altitude(poly)[0] - 1.0
    assert dec.msa == pytest.approx(60.0, abs=TOL)  # three 20 m strips


def test_convex_polygon_stays_one_cell() -> None:
    poly = orient(Polygon([(0, 0), (300, -20), (420, 150), (200, 260), (-30, 120)]), 1.0)
    dec = decompose(poly)
    assert_partition(poly, dec)
    assert len(dec.cells) == 1
    assert dec.msa == pytest.approx(min_altitude(poly)[0], abs=TOL)


def test_square_with_hole_has_no_holed_cells() -> None:
    poly = box(0, 0, 100, 100).difference(box(40, 40, 60, 60))
    dec = decompose(poly)
    assert_partition(poly, dec)
    assert_costs(poly, dec)
    # Lines across the hole need two passes: 100 + 20, whichever cells carry them.
    assert dec.msa == pytest.approx(120.0, abs=TOL)


@pytest.mark.parametrize(
    "holes",
    [
        [[(0, 50), (30, 40), (30, 60)]],  # a hole touching the boundary inside an edge
        [[(20, 20), (50, 20), (50, 50), (20, 50)], [(50, 50), (80, 50), (80, 80), (50, 80)]],
    ],
    ids=["hole-touches-boundary", "holes-touch"],
)
def test_touching_rings(holes) -> None:
    poly = orient(Polygon(box(0, 0, 100, 100).exterior, holes), 1.0)
    assert poly.is_valid
    dec = decompose(poly)
    assert_partition(poly, dec)
    assert_costs(poly, dec)


def test_accepts_clockwise_input_and_repeated_points() -> None:
    ring = [(0, 0), (0, 100), (20, 100), (20, 20), (20, 20), (100, 20), (100, 0)]
    poly = Polygon(ring)
    assert not poly.exterior.is_ccw
    dec = decompose(poly)
    assert_partition(poly, dec)
    assert dec.msa == pytest.approx(40.0, abs=TOL)


def test_is_deterministic() -> None:
    poly = star_polygon(7, 24, 3)
    a, b = decompose(poly), decompose(poly)
    assert a.msa == b.msa and a.thetas == b.thetas
    assert [c.wkb for c in a.cells] == [c.wkb for c in b.cells]


@pytest.mark.parametrize(
    "bad",
    [
        Polygon([(0, 0), (10, 10), (10, 0), (0, 10)]),  # bow tie
        Polygon(),
        MultiPolygon([box(0, 0, 1, 1), box(2, 0, 3, 1)]),
    ],
)
def test_rejects_unusable_input(bad) -> None:
    with pytest.raises(PlanningError):
        decompose(bad)


# Upper bounds on the bench fields' MSA in metres: Agarwal & Akella's published final MSA
# (anchors.csv, scaled to metres) where we match or beat it, else our current result + 1 %.
BENCH = {
    "thesis-spiral": 1600.0 * 1.01,
    "thesis-comb-holes": 1850.0 * 1.01,
    "ac300-ac5-0000": 1864.28 * 1.001,
    "vm25-03": 545.0 * 1.01,
}


@pytest.mark.parametrize("name", sorted(BENCH))
def test_bench_fields(name: str) -> None:
    poly = load_field(name)
    t0 = time.perf_counter()
    dec = decompose(poly)
    elapsed = time.perf_counter() - t0
    assert_partition(poly, dec)
    assert_costs(poly, dec)
    assert dec.msa <= BENCH[name]
    assert dec.msa < dec.initial_msa or dec.initial_cells == len(dec.cells)
    assert elapsed < 5.0  # well under a second on a laptop; generous for slow CI


def test_time_budget_stops_early_with_a_valid_partition() -> None:
    poly = load_field("ac300-ac5-0000")
    t0 = time.perf_counter()
    dec = decompose(poly, time_budget_s=0.01)
    assert time.perf_counter() - t0 < 1.0
    assert_partition(poly, dec)
    assert dec.msa <= dec.initial_msa + 1e-3 + TOL


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(5, 28),
    n_holes=st.integers(0, 3),
)
def test_random_star_polygons_partition(seed: int, n: int, n_holes: int) -> None:
    poly = star_polygon(seed, n, n_holes)
    dec = decompose(poly)
    assert_partition(poly, dec)
    assert_costs(poly, dec)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    n_rects=st.integers(2, 7),
    n_holes=st.integers(0, 3),
    angle=st.sampled_from([0.0, 1e-7, math.pi / 2, 0.3, 2.0]),
)
def test_random_orthogonal_polygons_partition(
    seed: int, n_rects: int, n_holes: int, angle: float
) -> None:
    poly = orthogonal_polygon(seed, n_rects, n_holes, angle)
    dec = decompose(poly)
    assert_partition(poly, dec)
    assert_costs(poly, dec)


def test_a_ring_visilibity_rejects_is_none_and_prints_nothing(capfd) -> None:
    from planner.decompose.cut_space import _environment

    bow_tie = np.array([[0.0, 0.0], [10.0, 10.0], [10.0, 0.0], [0.0, 10.0]])
    assert _environment(bow_tie) is None
    assert _environment(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]]))
    out = capfd.readouterr()
    assert out.out == "" and out.err == ""

"""Altitude with multiplicity (Algorithm 1), candidate directions and minimum altitude."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely import affinity
from shapely.geometry import Polygon, box
from shapely.geometry.polygon import orient

from planner.altitude import altitude, altitudes, candidate_directions, min_altitude
from planner.errors import PlanningError

TOL = 1e-6


def algorithm_1(poly: Polygon, theta: float) -> float:
    """The thesis's Algorithm 1, literally: sweep the sorted vertices, count the open intervals.

    Works for polygons with holes whose vertices have distinct positions along theta.
    """
    c, s = math.cos(theta), math.sin(theta)
    events = []
    for ring in [poly.exterior, *poly.interiors]:
        xy = np.asarray(ring.coords)[:-1]
        x = xy[:, 0] * c + xy[:, 1] * s
        n = len(x)
        for i in range(n):
            before, after = x[i - 1], x[(i + 1) % n]
            if before > x[i] and after > x[i]:
                events.append((x[i], +1))  # both neighbours on the right: an interval opens
            elif before < x[i] and after < x[i]:
                events.append((x[i], -1))
            else:
                events.append((x[i], 0))
    events.sort()
    alpha, counter, last = 0.0, 0, events[0][0]
    for x, step in events:
        alpha += counter * (x - last)
        counter += step
        last = x
    return alpha


def width(points: np.ndarray, theta: float) -> float:
    """Extent of the points along direction theta."""
    proj = points @ np.array([math.cos(theta), math.sin(theta)])
    return float(proj.max() - proj.min())


coords = st.floats(-1000.0, 1000.0, allow_nan=False, allow_infinity=False)
angles = st.floats(0.0, 2.0 * math.pi, allow_nan=False)


def test_rectangle_widths() -> None:
    rect = box(0, 0, 100, 20)
    assert altitude(rect, 0.0) == pytest.approx(100.0)
    assert altitude(rect, math.pi / 2) == pytest.approx(20.0)
    assert altitude(rect, math.pi) == pytest.approx(100.0)  # directions are modulo pi
    assert altitude(rect, math.pi / 4) == pytest.approx(120.0 / math.sqrt(2.0))


def test_hole_counts_twice() -> None:
    # Lines crossing the hole cross four edges: two intervals over the hole's 20 m.
    poly = box(0, 0, 100, 100).difference(box(40, 40, 60, 60))
    assert altitude(poly, 0.0) == pytest.approx(120.0)
    assert altitude(poly, math.pi / 2) == pytest.approx(120.0)
    tilted = Polygon(box(0, 0, 100, 100).exterior, [box(10, 10, 30, 50).exterior])
    assert altitude(tilted, 0.0) == pytest.approx(120.0)
    assert altitude(tilted, math.pi / 2) == pytest.approx(140.0)


def test_nonconvex_multiplicity() -> None:
    # A U: lines through both arms count twice over the arms' height.
    u = Polygon([(0, 0), (100, 0), (100, 100), (80, 100), (80, 20), (20, 20), (20, 100), (0, 100)])
    assert altitude(u, math.pi / 2) == pytest.approx(20.0 + 2 * 80.0)
    assert altitude(u, 0.0) == pytest.approx(100.0)


def test_altitudes_vectorised_matches_scalar() -> None:
    poly = box(0, 0, 100, 100).difference(box(40, 40, 60, 70))
    thetas = np.linspace(0.0, math.pi, 17)
    got = altitudes(poly, thetas)
    assert got.shape == thetas.shape
    np.testing.assert_allclose(got, [altitude(poly, t) for t in thetas])
    grid = thetas.reshape(1, -1).repeat(2, axis=0)
    assert altitudes(poly, grid).shape == grid.shape


def test_candidate_directions_are_edge_normals_modulo_pi() -> None:
    np.testing.assert_allclose(candidate_directions(box(0, 0, 100, 20)), [0.0, math.pi / 2])
    hexagon = Polygon([(math.cos(a), math.sin(a)) for a in np.arange(6) * math.pi / 3])
    np.testing.assert_allclose(
        candidate_directions(hexagon), [math.pi / 6, math.pi / 2, 5 * math.pi / 6]
    )
    # A hole's edges add their normals.
    poly = Polygon(box(0, 0, 100, 100).exterior, [[(40, 40), (60, 50), (40, 60)]])
    dirs = candidate_directions(poly)
    assert np.all((dirs >= 0.0) & (dirs < math.pi))
    assert len(dirs) == 4  # 0 and pi/2 from the square, two more from the triangle
    assert np.all(np.diff(dirs) > 0.0)


def test_min_altitude_of_rectangle_is_short_side() -> None:
    alpha, theta = min_altitude(box(0, 0, 100, 20))
    assert alpha == pytest.approx(20.0)
    assert theta == pytest.approx(math.pi / 2)
    rotated = affinity.rotate(box(0, 0, 100, 20), 30.0, origin=(0, 0))
    alpha, theta = min_altitude(rotated)
    assert alpha == pytest.approx(20.0)
    assert theta == pytest.approx(math.radians(120.0))


def test_min_altitude_tie_break_is_deterministic() -> None:
    # A square ties between 0 and pi/2: the smaller direction wins, whatever the start vertex.
    for ring in ([(0, 0), (10, 0), (10, 10), (0, 10)], [(10, 10), (0, 10), (0, 0), (10, 0)]):
        assert min_altitude(Polygon(ring)) == (pytest.approx(10.0), 0.0)


def test_min_altitude_rejects_empty() -> None:
    with pytest.raises(PlanningError):
        min_altitude(Polygon())


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(coords, coords), min_size=3, max_size=40), angles)
def test_convex_altitude_is_width(points: list[tuple[float, float]], theta: float) -> None:
    hull = shapely.convex_hull(shapely.multipoints(points))
    if not isinstance(hull, Polygon) or hull.area < 1.0:
        return
    xy = np.asarray(hull.exterior.coords)
    assert altitude(hull, theta) == pytest.approx(width(xy, theta), rel=1e-9, abs=1e-6)
    # Huang: the minimum width of a convex polygon is across one of its edges.
    alpha, best = min_altitude(hull)
    dense = np.linspace(0.0, math.pi, 721)
    assert alpha <= altitudes(hull, dense).min() + 1e-6
    assert alpha == pytest.approx(width(xy, best), rel=1e-9, abs=1e-6)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(6, 30), angles)
def test_matches_algorithm_1_on_polygons_with_holes(seed: int, n: int, theta: float) -> None:
    rng = np.random.default_rng(seed)
    a = 2.0 * math.pi * (np.arange(n) + rng.uniform(0.0, 0.8, n)) / n
    r = rng.uniform(400.0, 1000.0, n)
    outer = Polygon(np.column_stack((r * np.cos(a), r * np.sin(a))))
    # At least six sectors with radii >= 400 keep the origin 200 m inside: room for the hole.
    hole = affinity.rotate(box(-50, -25, 50, 25), float(rng.uniform(0, 180)), origin=(0, 0))
    poly = orient(Polygon(outer.exterior, [hole.exterior]), 1.0)
    assert poly.is_valid
    assert altitude(poly, theta) == pytest.approx(algorithm_1(poly, theta), rel=1e-9, abs=1e-6)
    # The minimum over the candidates is the minimum over all directions (Proposition 4.1.1).
    alpha, _ = min_altitude(poly)
    assert alpha <= altitudes(poly, np.linspace(0.0, math.pi, 361)).min() + 1e-6

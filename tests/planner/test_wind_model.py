"""The wind model: ground speeds, crab, flight times of ground paths, the bank a turn needs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.path import Arc, Straight
from planner.wind import (
    CALM,
    G,
    arc_time,
    crab_angle,
    ground_speed,
    min_radius,
    orbit_time,
    path_time,
    polyline_time,
    turn_bank,
    wind_vector,
)


def test_wind_from_the_west_blows_east_and_from_the_north_south() -> None:
    assert wind_vector(8.0, 270.0) == pytest.approx((8.0, 0.0), abs=1e-12)
    assert wind_vector(5.0, 0.0) == pytest.approx((0.0, -5.0), abs=1e-12)
    assert wind_vector(5.0, 90.0) == pytest.approx((-5.0, 0.0), abs=1e-12)


def test_ground_speed_up_down_and_across_the_wind() -> None:
    w = (8.0, 0.0)  # blowing east
    assert ground_speed(15.0, w, 0.0) == pytest.approx(23.0)  # downwind
    assert ground_speed(15.0, w, math.pi) == pytest.approx(7.0)  # upwind
    # across: the air's velocity has to cancel the wind, sqrt(15^2 - 8^2) over the ground
    assert ground_speed(15.0, w, math.pi / 2) == pytest.approx(math.sqrt(15**2 - 8**2))
    assert ground_speed(15.0, CALM, np.linspace(0, 6, 7)) == pytest.approx(np.full(7, 15.0))


@given(
    v=st.floats(8.0, 30.0),
    w=st.floats(0.0, 0.95),
    wd=st.floats(-math.pi, math.pi),
    c=st.floats(-math.pi, math.pi),
)
def test_the_wind_triangle_closes(v: float, w: float, wd: float, c: float) -> None:
    """Air velocity (heading = course + crab, at the airspeed) plus the wind is the ground
    velocity (along the course, at the ground speed)."""
    wind = (w * v * math.cos(wd), w * v * math.sin(wd))
    vg = float(ground_speed(v, wind, c))
    h = c + float(crab_angle(v, wind, c))
    air = np.array([v * math.cos(h), v * math.sin(h)])
    ground = air + np.asarray(wind)
    assert vg > 0
    assert ground == pytest.approx([vg * math.cos(c), vg * math.sin(c)], abs=1e-9 * v)


def test_crab_angle_is_asin_of_the_crosswind_over_the_airspeed() -> None:
    # flying north in a wind blowing east: the nose turns west, counter-clockwise of north
    beta = float(crab_angle(15.0, (8.0, 0.0), math.pi / 2))
    assert beta == pytest.approx(math.asin(8.0 / 15.0))
    assert float(crab_angle(15.0, (8.0, 0.0), 0.0)) == pytest.approx(0.0)


def test_polyline_time_counts_each_leg_at_its_ground_speed() -> None:
    pts = np.array([(0.0, 0.0), (230.0, 0.0), (0.0, 0.0)])
    assert polyline_time(pts, 15.0, (8.0, 0.0)) == pytest.approx(10.0 + 230.0 / 7.0)
    assert polyline_time(pts, 15.0) == pytest.approx(460.0 / 15.0)


def _numeric_arc_time(r: float, h0: float, sweep: float, v: float, w: tuple) -> float:
    """Flight time of a ground arc by a fine midpoint sum of ds / vg."""
    n = 200_000
    psi = h0 + (np.arange(n) + 0.5) * sweep / n
    return float(np.sum(r * abs(sweep) / n / ground_speed(v, w, psi)))


@pytest.mark.parametrize(
    ("h0", "sweep", "w"),
    [
        (0.0, math.pi, (8.0, 0.0)),
        (1.0, -2.5, (0.0, -7.0)),
        (-2.0, 2 * math.pi, (5.0, 5.0)),
        (0.3, 0.2, (-3.0, 1.0)),
    ],
)
def test_arc_time_against_numeric_integration(h0: float, sweep: float, w: tuple) -> None:
    got = arc_time(60.0, h0, sweep, 15.0, w)
    assert got == pytest.approx(_numeric_arc_time(60.0, h0, sweep, 15.0, w), rel=1e-8)


def test_a_full_orbit_takes_longer_in_wind_than_in_calm() -> None:
    calm = orbit_time(80.0, 15.0)
    assert calm == pytest.approx(2 * math.pi * 80.0 / 15.0)
    windy = orbit_time(80.0, 15.0, (8.0, 0.0))
    # upwind is slow and costs more than downwind saves (1/vg is convex)
    assert windy > calm * 1.2


def test_path_time_of_straights_and_arcs() -> None:
    path = (Straight((0.0, 0.0), (100.0, 0.0)), Arc((100.0, 50.0), 50.0, -math.pi / 2, math.pi))
    w = (0.0, 6.0)
    want = 100.0 / float(ground_speed(15.0, w, 0.0)) + arc_time(50.0, 0.0, math.pi, 15.0, w)
    assert path_time(path, 15.0, w) == pytest.approx(want)
    assert path_time(path, 15.0) == pytest.approx((100.0 + 50.0 * math.pi) / 15.0)


def test_downwind_needs_the_classic_bank() -> None:
    """On a ground circle the most bank is needed flying downwind: tan(bank) = (V+w)^2/(gR)."""
    v, w, r = 15.0, 8.0, 90.0
    want = math.atan((v + w) ** 2 / (G * r))
    assert turn_bank(r, v, (w, 0.0)) == pytest.approx(want, rel=1e-3)
    assert turn_bank(r, v, CALM) == pytest.approx(math.atan(v**2 / (G * r)), rel=1e-6)


@settings(max_examples=60, deadline=None)
@given(
    v=st.floats(10.0, 25.0),
    ratio=st.floats(0.0, 0.6),
    wd=st.floats(-math.pi, math.pi),
    bank_deg=st.floats(15.0, 45.0),
)
def test_turns_at_the_planned_radius_never_exceed_the_bank(
    v: float, ratio: float, wd: float, bank_deg: float
) -> None:
    """The radius swathwing plans in wind, (V + w)^2 / (g tan bank), keeps every course of
    the turn within the bank limit, and no smaller radius does (min_radius is tight)."""
    w = ratio * v
    wind = (w * math.cos(wd), w * math.sin(wd))
    bank = math.radians(bank_deg)
    planned = (v + w) ** 2 / (G * math.tan(bank))
    assert turn_bank(planned, v, wind) <= bank + 1e-3
    tight = min_radius(v, bank, wind)
    assert tight <= planned * (1 + 1e-6)
    assert turn_bank(tight * 0.98, v, wind) > bank

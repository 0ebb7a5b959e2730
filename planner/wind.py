"""Steady wind over the field: ground speeds, crab angles and flight times of ground paths.

Local frame: x east, y north. `wind` is the air's velocity (wx, wy) in m/s, the way it blows.
An aircraft holding airspeed V along a ground course with unit vector u in wind w flies over the
ground at

    vg = w.u + sqrt(V^2 - (w x u)^2)

with its nose turned into the wind by the crab angle beta = asin((w x u) / V) (positive: the
heading lies counter-clockwise of the course). PX4 tracks ground paths (NPFG), so a path's
flight time is the integral of ds / vg over its ground track: straights at one ground speed,
arcs (and a turn's trochoid-like air-frame path) at the ground speed of each course they pass.
In calm air every time is length / airspeed: the same objective as path length.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from planner.path import Arc, Segment, Straight

Wind = tuple[float, float]
CALM: Wind = (0.0, 0.0)

G = 9.80665  # standard gravity, m/s^2
# Gauss-Legendre points per radian of an arc's sweep: a full orbit's flight time in a wind of
# half the airspeed to better than 1e-9 relative.
_ARC_NODES = 16


def wind_vector(speed_ms: float, from_deg: float) -> Wind:
    """The air's velocity (east, north) of a wind of `speed_ms` blowing FROM `from_deg`
    (degrees clockwise from north, as a forecast gives it): from the west (270) it blows east."""
    a = math.radians(from_deg)
    return (-speed_ms * math.sin(a), -speed_ms * math.cos(a))


def ground_speed(airspeed: float, wind: Wind, course: np.ndarray | float) -> np.ndarray:
    """Ground speed along each course (radians CCW from east) at this airspeed in this wind.

    The wind must be slower than the airspeed (headway on every course)."""
    c = np.asarray(course, dtype=float)
    ux, uy = np.cos(c), np.sin(c)
    along = wind[0] * ux + wind[1] * uy
    cross = wind[0] * uy - wind[1] * ux
    return along + np.sqrt(np.maximum(airspeed * airspeed - cross * cross, 0.0))


def crab_angle(airspeed: float, wind: Wind, course: np.ndarray | float) -> np.ndarray:
    """Heading minus course (radians) of an aircraft holding this ground course in this wind."""
    c = np.asarray(course, dtype=float)
    cross = wind[0] * np.sin(c) - wind[1] * np.cos(c)
    return np.arcsin(np.clip(cross / airspeed, -1.0, 1.0))


def polyline_time(points: np.ndarray, airspeed: float, wind: Wind = CALM) -> float:
    """Flight time (s) along a polyline (k, 2) of ground legs."""
    d = np.diff(np.asarray(points, dtype=float).reshape(-1, 2), axis=0)
    return float(np.sum(leg_times(d, airspeed, wind)))


def leg_times(deltas: np.ndarray, airspeed: float, wind: Wind = CALM) -> np.ndarray:
    """Flight time (s) of each ground leg given as its vector (k, 2)."""
    d = np.asarray(deltas, dtype=float).reshape(-1, 2)
    length = np.hypot(d[:, 0], d[:, 1])
    if wind == CALM:
        return length / airspeed
    vg = ground_speed(airspeed, wind, np.arctan2(d[:, 1], d[:, 0]))
    return length / vg


def arc_time(
    radius: float, start_heading: float, sweep: float, airspeed: float, wind: Wind
) -> float:
    """Flight time (s) of a ground arc of `radius` from `start_heading`, turning by `sweep`
    (radians, > 0 left): the integral of radius d(psi) / vg(psi)."""
    if wind == CALM or sweep == 0.0:
        return abs(sweep) * radius / airspeed
    pieces = max(1, math.ceil(abs(sweep)))  # one piece per radian
    x, w = np.polynomial.legendre.leggauss(_ARC_NODES)
    edges = np.linspace(0.0, sweep, pieces + 1)
    total = 0.0
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        psi = start_heading + 0.5 * (a + b) + 0.5 * (b - a) * x
        total += 0.5 * abs(b - a) * float(np.sum(w / ground_speed(airspeed, wind, psi)))
    return radius * total


def orbit_time(radius: float, airspeed: float, wind: Wind = CALM) -> float:
    """Flight time (s) of one full ground circle of `radius`."""
    return arc_time(radius, 0.0, 2.0 * math.pi, airspeed, wind)


def segment_time(seg: Segment, airspeed: float, wind: Wind = CALM) -> float:
    """Flight time (s) of one path segment."""
    if isinstance(seg, Straight):
        d = np.asarray(seg.end) - np.asarray(seg.start)
        return float(leg_times(d, airspeed, wind)[0])
    assert isinstance(seg, Arc)
    return arc_time(seg.radius, seg.start_heading, seg.sweep, airspeed, wind)


def path_time(path: Sequence[Segment], airspeed: float, wind: Wind = CALM) -> float:
    """Flight time (s) of a path of straights and arcs."""
    return float(sum(segment_time(s, airspeed, wind) for s in path))


def turn_bank(radius: float, airspeed: float, wind: Wind) -> float:
    """The largest bank (radians) a coordinated turn of ground `radius` needs at this airspeed
    in this wind, over every course: at ground speed vg the ground track's curvature asks for a
    lateral acceleration vg^2 / R, of which the air-relative turn supplies V (d heading / dt) =
    V vg / R * (d heading / d course); at most (V + |w|)^2 / R, flown downwind."""
    psi = np.linspace(0.0, 2.0 * math.pi, 721)
    vg = ground_speed(airspeed, wind, psi)
    beta = crab_angle(airspeed, wind, psi)
    # heading = course + beta: d heading / d course = 1 + d beta / d course
    dbeta = np.gradient(np.unwrap(beta), psi)
    rate = vg / radius * (1.0 + dbeta)  # heading rate, rad/s
    return float(np.max(np.arctan(np.abs(airspeed * rate) / G)))


def min_radius(airspeed: float, bank: float, wind: Wind) -> float:
    """The smallest ground radius whose turn needs at most `bank` (radians) on every course in
    this wind: (V + |w|)^2 / (g tan bank) without a direction is an upper bound of it."""
    lo, hi = 0.0, (airspeed + math.hypot(*wind)) ** 2 / (G * math.tan(bank))
    if turn_bank(hi, airspeed, wind) > bank:
        return hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if turn_bank(mid, airspeed, wind) > bank:
            lo = mid
        else:
            hi = mid
    return hi

"""How long a mission flies, takeoff to touchdown, as PX4 v1.16 flies it, in calm air or wind.

Every leg is flown at the ground speed its course has at the airspeed in the planned wind
(`planner.wind`: PX4's NPFG tracks ground paths); the phases that are not level cruise follow
what PX4 SITL logs show (rules: TAKEOFF_CLIMB_RATE_MS, CLIMB_ANGLE_DEG, LANDING_*):

- Takeoff: PX4 climbs along the line from the launch point to the NAV_TAKEOFF item and completes
  the item at its altitude, wherever that is reached (not at the item's position): the climb
  takes altitude / TAKEOFF_CLIMB_RATE_MS and ends altitude / tan(CLIMB_ANGLE_DEG) out along
  that line; the next leg starts there.
- Landing (DO_LAND_START, NAV_LOITER_TO_ALT, NAV_LAND): straight to the orbit, round it while it
  sinks to the approach altitude at LANDING_SINK_RATE_MS, on round to the tangent exit towards
  the land point (param1 = 1), then the glide and roll-out (glide + LANDING_ROLLOUT_M) at
  LANDING_AIRSPEED_MS.
- A return to launch flies straight back to the launch point.

Measured on the 8.8 ha test field in calm air at 13 m/s (the SIH airframe's full-throttle level
speed is 13.7 m/s, so 15 m/s, PX4's trim, is never reached there): the path-length model
(length / airspeed, orbit and glide counted as path) planned 510.7 s for 472.8 s flown, 8 % long:
the climb ends 257 m out, not at the takeoff item 680 m out, and the landing orbit is left as
soon as the approach altitude is reached and the exit comes round, not after a full extra orbit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from geo.frame import LocalFrame
from missions import rules
from missions.build.geometry import mission_polyline
from missions.item import (
    NAV_LAND,
    NAV_LOITER_TO_ALT,
    NAV_RETURN_TO_LAUNCH,
    NAV_TAKEOFF,
    MissionItem,
)
from planner.path import Point, Pose
from planner.wind import CALM, Wind, arc_time, ground_speed

Place = tuple[int, Sequence[float], Point, float]
"""A positional mission item in local metres: (command, params, (x, y), altitude)."""


class Clock:
    """Flight time of a mission walked item by item: `time` so far, `at` and `alt` where the
    aircraft is. `walk` adds positional items (and a landing pattern) as PX4 flies them."""

    def __init__(self, launch: Point, airspeed: float, wind: Wind = CALM, alt: float = 0.0):
        self.time = 0.0
        self.at: Point = (float(launch[0]), float(launch[1]))
        self.alt = float(alt)
        self.airspeed = float(airspeed)
        self.wind = wind
        self.launch: Point = self.at
        self._loiter: Place | None = None

    def copy(self) -> Clock:
        """An independent clock at the same state."""
        c = Clock(self.launch, self.airspeed, self.wind, self.alt)
        c.time, c.at, c._loiter = self.time, self.at, self._loiter
        return c

    def _leg(self, to: Point, airspeed: float | None = None) -> None:
        dx, dy = to[0] - self.at[0], to[1] - self.at[1]
        length = math.hypot(dx, dy)
        if length > 0.0:
            vg = ground_speed(airspeed or self.airspeed, self.wind, math.atan2(dy, dx))
            self.time += length / float(vg)
        self.at = (float(to[0]), float(to[1]))

    def walk(self, places: Sequence[Place]) -> Clock:
        """Fly on through these positional items; returns self."""
        for place in places:
            command, params, xy, alt = place
            if self._loiter is not None:
                loiter, self._loiter = self._loiter, None
                if command == NAV_LAND:
                    self._land(loiter, xy)
                    continue
                self._orbit_down(loiter, None)
            if command == NAV_TAKEOFF:
                self._climb(xy, alt)
            elif command == NAV_LOITER_TO_ALT:
                self._loiter = place  # its exit depends on what follows
            elif command == NAV_LAND:
                self._leg(xy, rules.LANDING_AIRSPEED_MS)
                self._leg(_beyond(self.at, xy, rules.LANDING_ROLLOUT_M), rules.LANDING_AIRSPEED_MS)
                self.alt = alt
            else:
                self._leg(xy)
                self.alt = alt
        return self

    def finish(self) -> float:
        """The flight time, a loiter left open counted as one descent."""
        if self._loiter is not None:
            loiter, self._loiter = self._loiter, None
            self._orbit_down(loiter, None)
        return self.time

    def return_to_launch(self) -> None:
        """Fly straight back to the launch point."""
        self._leg(self.launch)

    def _climb(self, item: Point, alt: float) -> None:
        climb = max(0.0, alt - self.alt)
        dx, dy = item[0] - self.at[0], item[1] - self.at[1]
        length = math.hypot(dx, dy)
        out = min(length, climb / math.tan(math.radians(rules.CLIMB_ANGLE_DEG)))
        self.time += climb / rules.TAKEOFF_CLIMB_RATE_MS
        if length > 0.0:
            self.at = (self.at[0] + dx * out / length, self.at[1] + dy * out / length)
        self.alt = alt

    def _orbit_down(self, loiter: Place, land: Point | None) -> float:
        """Fly to the loiter circle and round it down to its altitude (and on to the tangent
        exit towards `land`); returns the heading of the exit."""
        _, params, centre, alt = loiter
        r = abs(float(params[1])) or rules.LOITER_RADIUS_M
        cw = float(params[1]) > 0
        c = np.asarray(centre, dtype=float)
        p = np.asarray(self.at, dtype=float)
        d = float(np.hypot(*(p - c)))
        if d > r:  # straight to where the line from here to the centre meets the circle
            entry = c + (p - c) * r / d
            self._leg((float(entry[0]), float(entry[1])))
        else:
            entry = c + (p - c) * r / d if d > 0 else c + np.array([r, 0.0])
            self.at = (float(entry[0]), float(entry[1]))
        a0 = math.atan2(entry[1] - c[1], entry[0] - c[0])
        sign = -1.0 if cw else 1.0
        heading0 = a0 + sign * math.pi / 2
        sink = max(0.0, self.alt - alt) / rules.LANDING_SINK_RATE_MS
        # the sweep round the orbit that the sink takes, then on to the exit
        swept = _sweep_for(sink, r, heading0, sign, self.airspeed, self.wind)
        if land is not None:
            q = np.asarray(land, dtype=float)
            dq = float(np.hypot(*(q - c)))
            if dq > r:
                # tangent point from which the aircraft (turning `sign`) heads for q
                base = math.atan2(q[1] - c[1], q[0] - c[0])
                a_exit = base - sign * math.acos(r / dq)
                to_exit = (sign * (a_exit - a0)) % (2.0 * math.pi)
                turns = max(0.0, math.ceil((swept - to_exit) / (2.0 * math.pi) - 1e-9))
                swept = to_exit + 2.0 * math.pi * turns
        self.time += arc_time(r, heading0, sign * swept, self.airspeed, self.wind)
        end = a0 + sign * swept
        self.at = (float(c[0] + r * math.cos(end)), float(c[1] + r * math.sin(end)))
        self.alt = alt
        return end + sign * math.pi / 2

    def _land(self, loiter: Place, land: Point) -> None:
        self._orbit_down(loiter, land)
        self._leg(land, rules.LANDING_AIRSPEED_MS)
        self._leg(_beyond(self.at, land, rules.LANDING_ROLLOUT_M), rules.LANDING_AIRSPEED_MS)
        self.alt = 0.0


def _beyond(a: Point, b: Point, by: float) -> Point:
    """The point `by` metres past b on the line from a through b (b itself if a == b)."""
    d = math.hypot(b[0] - a[0], b[1] - a[1])
    if d == 0.0:
        return b
    return (b[0] + (b[0] - a[0]) * by / d, b[1] + (b[1] - a[1]) * by / d)


def _sweep_for(
    seconds: float, radius: float, heading0: float, sign: float, v: float, w: Wind
) -> float:
    """The angle (>= 0) an orbit of `radius` sweeps in `seconds` from `heading0`."""
    if seconds <= 0.0:
        return 0.0
    if w == CALM:
        return seconds * v / radius
    lo, hi = 0.0, seconds * (v + math.hypot(*w)) / radius
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        if arc_time(radius, heading0, sign * mid, v, w) < seconds:
            lo = mid
        else:
            hi = mid
    return hi


def places(items: Sequence[MissionItem], frame: LocalFrame) -> tuple[list[Place], bool]:
    """A mission's positional items in local metres, up to a return to launch, and whether it
    ends with one."""
    pts, _ = mission_polyline(items, frame)
    out: list[Place] = []
    rtl = False
    for it in items:
        if it.command == NAV_RETURN_TO_LAUNCH:
            rtl = True
            break
        if it.positional:
            k = len(out)
            out.append((it.command, it.params, (float(pts[k][0]), float(pts[k][1])), it.alt))
    return out, rtl


def flight_time(
    items: Sequence[MissionItem],
    frame: LocalFrame,
    launch: Pose,
    airspeed: float,
    wind: Wind = CALM,
) -> float:
    """Seconds a mission flies from the launch point to touchdown (or back at the launch point
    after a return to launch) at `airspeed` in `wind`."""
    pl, rtl = places(items, frame)
    clock = Clock(launch[:2], airspeed, wind).walk(pl)
    if rtl:
        clock.finish()
        clock.return_to_launch()
    return clock.finish()

"""The aircraft side of a mission: turn radius and every knob of the mission builder."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from numbers import Real
from typing import TYPE_CHECKING

from missions import rules
from missions.errors import MissionError
from planner.path import Pose
from planner.wind import ground_speed

if TYPE_CHECKING:
    from missions.terrain import Terrain

G = 9.80665  # standard gravity, m/s^2
MAX_BANK_DEG = 60.0  # beyond this a small fixed wing loses too much lift margin to hold height
# PX4 refuses a takeoff item below NAV_ACC_RAD + 1 m (FeasibilityChecker::checkTakeoff);
# NAV_ACC_RAD is 10 m by default.
MIN_TAKEOFF_ALT_M = 11.0
ENDS = ("land", "rtl")


def _finite(value: float) -> bool:
    return isinstance(value, Real) and not isinstance(value, bool) and math.isfinite(value)


def _positive(name: str, value: float) -> None:
    if not _finite(value) or value <= 0:
        raise MissionError(f"{name} must be a number > 0, got {value!r}")


def turn_radius(airspeed_ms: float, bank_deg: float, wind_ms: float = 0.0) -> float:
    """Minimum turn radius R = (V + w)^2 / (g tan(bank)), in metres.

    The wind margin w enters as ground speed: downwind, a turn at airspeed V and bank phi is
    flown at up to V + w over the ground, and the ground track is what must fit the field.
    """
    _positive("airspeed", airspeed_ms)
    if not _finite(bank_deg) or not 0.0 < bank_deg <= MAX_BANK_DEG:
        raise MissionError(f"bank must be in (0, {MAX_BANK_DEG:g}] degrees, got {bank_deg!r}")
    if not _finite(wind_ms) or wind_ms < 0:
        raise MissionError(f"wind must be a number >= 0, got {wind_ms!r}")
    return (airspeed_ms + wind_ms) ** 2 / (G * math.tan(math.radians(bank_deg)))


def parse_wind(text: object, where: str = "--wind") -> tuple[float, float | None]:
    """(speed m/s, direction it blows from in degrees true, or None) of 'SPEED[/FROM_DEG]' (a
    number: a speed of unknown direction); MissionError naming `where` and what is wrong."""
    if isinstance(text, int | float) and not isinstance(text, bool):
        speed, frm = float(text), None
    elif isinstance(text, str):
        head, sep, tail = text.strip().partition("/")
        try:
            speed = float(head)
            frm = float(tail) if sep else None
        except ValueError:
            raise MissionError(
                f"{where} '{text}': expected SPEED[/FROM_DEG] in m/s and degrees, e.g. 8/270"
            ) from None
    else:
        raise MissionError(f"{where}: expected SPEED[/FROM_DEG], e.g. 8/270, got {text!r}")
    if not math.isfinite(speed) or speed < 0:
        raise MissionError(f"{where}: wind speed must be a number >= 0 m/s, got {speed:g}")
    if frm is not None and not (math.isfinite(frm) and 0.0 <= frm <= 360.0):
        off = f", {frm - 360:g} degrees past 360" if frm > 360 else ""
        raise MissionError(
            f"{where}: wind direction (where it blows from) must be 0-360 degrees, got {frm:g}{off}"
        )
    return speed, frm


def check_wind(
    speed_ms: float, airspeed_ms: float, bank_deg: float, radius_m: float, where: str = "--wind"
) -> None:
    """MissionError unless the aircraft has headway against this wind and its turns of
    `radius_m` stay within `bank_deg` on every course (downwind they need the most)."""
    if speed_ms >= airspeed_ms:
        raise MissionError(
            f"{where}: wind {speed_ms:g} m/s is at or above the airspeed {airspeed_ms:g} m/s "
            f"({speed_ms - airspeed_ms:g} m/s over): no headway upwind"
        )
    need = math.degrees(math.atan((airspeed_ms + speed_ms) ** 2 / (G * radius_m)))
    if need > bank_deg + 1e-6:
        raise MissionError(
            f"{where}: turns of radius {radius_m:g} m in {speed_ms:g} m/s of wind need "
            f"{need:.1f} degrees of bank downwind, {need - bank_deg:.1f} more than the bank "
            f"limit {bank_deg:g}: give a larger --turn-radius or drop it"
        )


@dataclass(frozen=True)
class MissionSettings:
    """Everything the mission builder needs besides the route; validated on creation.

    Altitudes are metres above home (MAV_FRAME_GLOBAL_RELATIVE_ALT); with `terrain`, metres
    above the ground under the aircraft, and the items are sent AMSL (MAV_FRAME_GLOBAL).
    `landing` is a pose in the job's local frame (x, y metres, heading of the landing run in
    radians CCW from east); None lands at the launch point into the launch heading (a launch
    into the wind lands into it).
    """

    altitude_m: float = rules.ALTITUDE_M  # survey altitude: transects, lead-ins, run-outs and turns
    transit_altitude_m: float | None = None  # launch transit and landing transit; None: survey
    takeoff_altitude_m: float | None = None  # takeoff clearance altitude; None: survey altitude
    takeoff_pitch_deg: float = rules.TAKEOFF_PITCH_DEG
    # The takeoff waypoint lies ahead on the launch heading where a climb at this angle reaches
    # the clearance altitude: PX4 climbs along the line from the launch point to it.
    takeoff_climb_deg: float = rules.TAKEOFF_CLIMB_DEG
    airspeed_ms: float = rules.AIRSPEED_MS  # DO_CHANGE_SPEED after takeoff
    trigger_distance_m: float | None = None  # camera trigger distance; required to build
    # how far before a waypoint PX4 switches past it on a straight leg; None: by the ground
    # speed in a planned wind, else rules.SWITCH_DISTANCE_M (`switch_distance`)
    switch_distance_m: float | None = None
    turn_step_deg: float = rules.TURN_STEP_DEG
    end: str = "land"  # 'land' (DO_LAND_START, loiter, land) or 'rtl' (MIS_TKO_LAND_REQ = 0)
    loiter_radius_m: float = rules.LOITER_RADIUS_M  # NAV_LOITER_TO_ALT orbit of the landing pattern
    approach_altitude_m: float = rules.APPROACH_ALTITUDE_M
    glide_slope_deg: float = rules.GLIDE_SLOPE_DEG
    landing: Pose | None = None
    photos_in_turns: bool = False  # keep the camera on from the first transect to the last
    max_items: int = rules.MAX_ITEMS
    # flight time of one sortie (the endurance less the operator's reserve), flown at
    # airspeed_ms in `wind`; a longer mission is split into sorties. None: no limit
    endurance_s: float | None = None
    # terrain following (--dem): altitudes become heights above the DEM's ground, sent AMSL
    terrain: Terrain | None = None
    # the steady wind planned for: the air's velocity (east, north) in the local frame, m/s
    # (planner.wind); (0, 0): calm, or a wind of unknown direction (a turn radius margin only)
    wind: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        _positive("altitude_m", self.altitude_m)
        if self.transit_altitude_m is not None:
            _positive("transit_altitude_m", self.transit_altitude_m)
        tko = self.clearance_altitude
        if not _finite(tko) or tko <= MIN_TAKEOFF_ALT_M:
            raise MissionError(
                f"takeoff_altitude_m (default altitude_m) must be > {MIN_TAKEOFF_ALT_M:g} m "
                f"(PX4 refuses a takeoff below NAV_ACC_RAD + 1 m), got {tko!r}"
            )
        if not _finite(self.takeoff_pitch_deg) or not 0 < self.takeoff_pitch_deg <= 45:
            raise MissionError(
                f"takeoff_pitch_deg must be in (0, 45], got {self.takeoff_pitch_deg!r}"
            )
        if not _finite(self.takeoff_climb_deg) or not 0 < self.takeoff_climb_deg <= 45:
            raise MissionError(
                f"takeoff_climb_deg must be in (0, 45], got {self.takeoff_climb_deg!r}"
            )
        _positive("airspeed_ms", self.airspeed_ms)
        if self.trigger_distance_m is not None:
            _positive("trigger_distance_m", self.trigger_distance_m)
        if self.switch_distance_m is not None and (
            not _finite(self.switch_distance_m) or self.switch_distance_m < 0
        ):
            raise MissionError(
                f"switch_distance_m must be a number >= 0, got {self.switch_distance_m!r}"
            )
        if not _finite(self.turn_step_deg) or not 0 < self.turn_step_deg <= 90:
            raise MissionError(f"turn_step_deg must be in (0, 90], got {self.turn_step_deg!r}")
        if self.end not in ENDS:
            raise MissionError(f"end must be one of {', '.join(ENDS)}, got {self.end!r}")
        _positive("loiter_radius_m", self.loiter_radius_m)
        _positive("approach_altitude_m", self.approach_altitude_m)
        if not _finite(self.glide_slope_deg) or not 0 < self.glide_slope_deg <= 30:
            raise MissionError(f"glide_slope_deg must be in (0, 30], got {self.glide_slope_deg!r}")
        if self.landing is not None and (
            len(self.landing) != 3 or not all(_finite(v) for v in self.landing)
        ):
            raise MissionError(f"landing must be (x, y, heading) numbers, got {self.landing!r}")
        if (
            not isinstance(self.max_items, int)
            or isinstance(self.max_items, bool)
            or self.max_items < 1
        ):
            raise MissionError(f"max_items must be an integer >= 1, got {self.max_items!r}")
        if self.endurance_s is not None:
            _positive("endurance_s", self.endurance_s)
        if len(self.wind) != 2 or not all(_finite(v) for v in self.wind):
            raise MissionError(f"wind must be (east, north) numbers in m/s, got {self.wind!r}")
        if math.hypot(*self.wind) >= self.airspeed_ms:
            raise MissionError(
                f"wind {math.hypot(*self.wind):g} m/s is at or above the airspeed "
                f"{self.airspeed_ms:g} m/s: no headway upwind"
            )

    def raised(self, metres: float) -> MissionSettings:
        """These settings with the survey, transit and takeoff altitudes `metres` higher (a
        team's vehicle stacked above another); the landing approach stays as it is."""
        if not _finite(metres) or metres < 0:
            raise MissionError(f"altitude raise must be a number >= 0, got {metres!r}")
        return replace(
            self,
            altitude_m=self.altitude_m + metres,
            transit_altitude_m=None
            if self.transit_altitude_m is None
            else self.transit_altitude_m + metres,
            takeoff_altitude_m=None
            if self.takeoff_altitude_m is None
            else self.takeoff_altitude_m + metres,
        )

    @property
    def transit_altitude(self) -> float:
        """Altitude of the launch and landing transits."""
        return self.altitude_m if self.transit_altitude_m is None else self.transit_altitude_m

    @property
    def clearance_altitude(self) -> float:
        """Altitude of the takeoff item."""
        return self.altitude_m if self.takeoff_altitude_m is None else self.takeoff_altitude_m

    def ground_speed(self, course: float) -> float:
        """Ground speed (m/s) along a course (radians CCW from east) in the planned wind."""
        return float(ground_speed(self.airspeed_ms, self.wind, course))

    @property
    def max_switch_distance(self) -> float:
        """The longest switch distance on any course (downwind): the shortest lane the camera
        can be switched on and off in (a shorter one would image past its end)."""
        if self.switch_distance_m is not None or self.wind == (0.0, 0.0):
            return self.switch_distance(0.0)
        return rules.SWITCH_TIME_S * (self.airspeed_ms + math.hypot(*self.wind))

    def switch_distance(self, course: float) -> float:
        """How far before a waypoint PX4 switches past it (and runs the items after it) on a
        straight leg flown along `course`: `switch_distance_m` if the settings fix one; in a
        planned wind rules.SWITCH_TIME_S at the leg's ground speed; in calm air
        rules.SWITCH_DISTANCE_M, the figure calm missions have always been built with."""
        if self.switch_distance_m is not None:
            return self.switch_distance_m
        if self.wind == (0.0, 0.0):
            return rules.SWITCH_DISTANCE_M
        return rules.SWITCH_TIME_S * self.ground_speed(course)

    @property
    def turn_step(self) -> float:
        """Turn polygon step delta in radians."""
        return math.radians(self.turn_step_deg)

    @property
    def approach_distance(self) -> float:
        """Length of the final glide, approach altitude / tan(glide slope)."""
        return self.approach_altitude_m / math.tan(math.radians(self.glide_slope_deg))

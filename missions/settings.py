"""The settings of a planning job, resolved once: each value from the first of the user's
choice, the --vehicle/--camera profile, the field's properties and the default, with where it
came from.

The CLI fills `Choices` from its flags (a None is a flag not given) and prints what `resolve`
returns; the sources are named by the flags a user types (`--airspeed`), as `plan` prints them
and `summary.json` keeps them under `settings`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from missions import rules
from missions.aircraft.camera import (
    DEFAULT_FRONT_OVERLAP,
    DEFAULT_SIDE_OVERLAP,
    crabbed_overlaps,
    hold_overlaps,
)
from missions.aircraft.profile import Vehicle, load_profile
from missions.aircraft.vehicle import MissionSettings, check_wind, parse_wind, turn_radius
from missions.errors import MissionError
from missions.terrain import Dem, Terrain
from planner.plan import PlanOptions
from planner.wind import wind_vector


@dataclass(frozen=True)
class Choices:
    """What the user chose for a planning job; None: not chosen (a profile, the field or the
    default decides)."""

    profile: str | None = None  # TOML file added to the bundled profiles
    vehicle: str | None = None  # vehicle profile name
    camera: str | None = None  # camera profile name
    spacing_m: float | None = None
    gsd_cm: float | None = None
    front_overlap: float | None = None  # percent
    side_overlap: float | None = None  # percent
    trigger_distance_m: float | None = None
    altitude_m: float | None = None
    transit_altitude_m: float | None = None
    endurance_min: float | None = None
    turn_radius_m: float | None = None
    airspeed_ms: float | None = None
    bank_deg: float | None = None
    wind: str | None = None  # 'SPEED[/FROM_DEG]', m/s and degrees true it blows from
    vehicles: int | None = None  # team size; None: one per drawn cell, else 1
    altitude_step_m: float = 0.0
    strategy: str = "min-turn"
    bridge: bool = True
    tour_solver: str = "local"
    lead_in_m: float = rules.LEAD_IN_M  # and run-out
    switch_distance_m: float | None = None  # None: rules.SWITCH_TIME_S at the ground speed
    turn_step_deg: float = rules.TURN_STEP_DEG
    end: str = "land"
    glide_slope_deg: float = rules.GLIDE_SLOPE_DEG
    max_items: int = rules.MAX_ITEMS
    photos_in_turns: bool = False
    dem: str | None = None  # terrain following: a GeoTIFF DEM
    terrain_tolerance_m: float | None = None


@dataclass(frozen=True)
class Resolved:
    """Plan options, mission settings (the endurance too, if any), the team size, and `used`:
    per setting {"value", "source"}, in the order `plan` prints them."""

    options: PlanOptions
    settings: MissionSettings
    vehicles: int
    used: dict[str, dict[str, Any]]


def resolve(
    c: Choices,
    field_properties: Mapping[str, Any],
    drawn_cells: int = 0,
    field_dir: str | Path | None = None,
) -> Resolved:
    """Resolve the user's choices against the profiles, the (first) field's properties and the
    defaults; `drawn_cells` is how many team cells the input files draw, `field_dir` where a
    field property's relative path (`dem`) starts.

    With a DEM (`--dem`, or the field's `dem` property) the altitudes are heights above the
    ground, and the lane spacing and trigger distance are those at the lowest height the band
    allows (altitude - terrain tolerance): a camera's are computed there, and a given spacing is
    the strip imaged there, so that the footprint never shrinks below it."""
    props = field_properties
    used: dict[str, dict[str, Any]] = {}

    def pick(name: str, *candidates: tuple[Any, Any]) -> Any:
        for value, source in candidates:
            if value is not None:
                used[name] = {"value": value, "source": source}
                return value
        return None

    prof = load_profile(c.profile)
    veh = prof.vehicle(c.vehicle) if c.vehicle else None
    vsrc = f"vehicle '{c.vehicle}'"
    airspeed = pick(
        "airspeed_ms",
        (c.airspeed_ms, "--airspeed"),
        (veh and veh.airspeed_ms, vsrc),
        (rules.AIRSPEED_MS, "default"),
    )
    bank = pick(
        "bank_deg",
        (c.bank_deg, "--bank"),
        (veh and veh.max_bank_deg, vsrc),
        (rules.BANK_DEG, "default"),
    )
    wind_text = pick(
        "wind",
        (c.wind, "--wind"),
        (props.get("wind"), "field property wind"),
        (veh and veh.wind_ms or None, vsrc),
        (0.0, "default"),
    )
    where = used["wind"]["source"]
    wind, wind_from = parse_wind(wind_text, where)
    used["wind"]["value"] = wind_text if isinstance(wind_text, str) else wind
    if c.turn_radius_m is not None or (veh and veh.turn_radius_m):
        radius = pick(
            "turn_radius_m",
            (c.turn_radius_m, "--turn-radius"),
            (veh and veh.turn_radius_m, vsrc),
        )
    elif c.airspeed_ms is not None or c.bank_deg is not None or wind > 0 or veh:
        src = "from airspeed, bank and wind"
        radius = pick("turn_radius_m", (turn_radius(airspeed, bank, wind), src))
    else:
        radius = pick(
            "turn_radius_m",
            (props.get("turn_radius_m"), "field property turn_radius_m"),
            (turn_radius(airspeed, bank, wind), "default airspeed and bank"),
        )
    if wind > 0:
        check_wind(wind, airspeed, bank, float(radius), where)
    cam = None
    csrc = None
    if c.camera:
        camera = prof.camera(c.camera)
        front = DEFAULT_FRONT_OVERLAP if c.front_overlap is None else c.front_overlap
        side = DEFAULT_SIDE_OVERLAP if c.side_overlap is None else c.side_overlap
        cam = camera.plan(
            altitude_m=None if c.gsd_cm else (c.altitude_m or rules.ALTITUDE_M),
            gsd_cm=c.gsd_cm,
            front_overlap=front,
            side_overlap=side,
        )
        csrc = f"camera '{camera.name}', {cam.gsd_cm:.2f} cm/px, overlaps {front:g}/{side:g} %"
        if wind_from is not None and wind > 0 and not (veh and veh.camera_yaw_gimbal):
            # lanes across the wind fly crabbed by asin(w / V): the footprint yaws with the
            # airframe; spacing and trigger narrowed where the overlaps would not hold
            beta = math.asin(wind / airspeed)
            held = hold_overlaps(cam, beta)
            eff = crabbed_overlaps(cam, beta)
            used["crab_deg"] = {
                "value": round(math.degrees(beta), 2),
                "source": f"asin(wind / airspeed), lanes across the wind: overlaps "
                f"{eff[0]:.1f}/{eff[1]:.1f} % with the calm-air spacing"
                + (
                    ""
                    if held == cam
                    else f", {held.lane_spacing_m:.1f} m spacing, {held.trigger_distance_m:.1f} "
                    "m trigger to keep them"
                ),
            }
            cam = held
    elif c.gsd_cm or c.front_overlap is not None or c.side_overlap is not None:
        raise MissionError("--gsd, --front-overlap and --side-overlap need --camera")
    altitude = pick(
        "altitude_m",
        (c.altitude_m, "--altitude"),
        (cam and cam.altitude_m, cam and csrc),
        (rules.ALTITUDE_M, "default"),
    )
    terrain = _terrain(c, props, field_dir, veh, vsrc, pick)
    if terrain is not None:
        floor = altitude - terrain.tolerance_m
        if floor <= 0:
            raise MissionError(
                f"--terrain-tolerance ({terrain.tolerance_m:g} m) must be below the altitude "
                f"({altitude:g} m above the ground)"
            )
        if cam is not None:
            assert c.camera is not None
            used["gsd_cm"] = {"value": cam.gsd_cm, "source": f"camera at {altitude:g} m"}
            cam = prof.camera(c.camera).plan(
                altitude_m=floor,
                gsd_cm=None,
                front_overlap=DEFAULT_FRONT_OVERLAP if c.front_overlap is None else c.front_overlap,
                side_overlap=DEFAULT_SIDE_OVERLAP if c.side_overlap is None else c.side_overlap,
            )
            csrc = f"{csrc}, at the terrain band's floor {floor:g} m above the ground"
    spacing = pick(
        "lane_spacing_m",
        (c.spacing_m, "--spacing"),
        (cam and cam.lane_spacing_m, cam and csrc),
        (props.get("lane_spacing_m"), "field property lane_spacing_m"),
    )
    if spacing is None:
        raise MissionError(
            "no lane spacing: give --spacing M or --camera NAME (the field has no lane_spacing_m)"
        )
    trigger = pick(
        "trigger_distance_m",
        (c.trigger_distance_m, "--trigger-distance"),
        (cam and cam.trigger_distance_m, cam and csrc),
        # a 3:2 sensor in landscape with equal front and side overlap triggers every 2/3 lane
        (float(spacing) * 2.0 / 3.0, "default: 2/3 of the lane spacing"),
    )
    endurance = pick(
        "endurance_min", (c.endurance_min, "--endurance"), (veh and veh.endurance_min, vsrc)
    )
    settings = MissionSettings(
        altitude_m=altitude,
        transit_altitude_m=c.transit_altitude_m,
        airspeed_ms=airspeed,
        trigger_distance_m=trigger,
        switch_distance_m=c.switch_distance_m,
        turn_step_deg=c.turn_step_deg,
        end=c.end,
        glide_slope_deg=c.glide_slope_deg,
        photos_in_turns=c.photos_in_turns,
        max_items=c.max_items,
        endurance_s=None if endurance is None else endurance * 60.0,
        terrain=terrain,
        wind=(0.0, 0.0) if wind_from is None else wind_vector(wind, wind_from),
        # the landing orbit must be flyable at the turn radius (a wide one in strong wind)
        loiter_radius_m=max(rules.LOITER_RADIUS_M, float(radius)),
    )
    options = PlanOptions(
        spacing=float(spacing),
        turn_radius=float(radius),
        lead_in=c.lead_in_m,
        # the mission flies on straight to the camera-off item's waypoint, the switch distance
        # past the exit (`build.mission`): the planner's run-out, its room before a no-fly zone
        # and its turns start there
        run_out=max(c.lead_in_m, settings.max_switch_distance),
        strategy=c.strategy,
        tour_solver=c.tour_solver,
        min_lane_length=settings.max_switch_distance,
        bridge=c.bridge,
    )
    # drawn team cells say how many vehicles, unless the user does
    vehicles = c.vehicles or drawn_cells or 1
    if vehicles > 1:
        used["altitude_step_m"] = {
            "value": c.altitude_step_m,
            "source": "--altitude-step" if c.altitude_step_m else "default: one altitude",
        }
    return Resolved(options, settings, vehicles, used)


def _terrain(
    c: Choices,
    props: Mapping[str, Any],
    field_dir: str | Path | None,
    veh: Vehicle | None,
    vsrc: str,
    pick: Callable[..., Any],
) -> Terrain | None:
    """The terrain following settings (None: no DEM given)."""
    given = props.get("dem")
    if given is not None and not isinstance(given, str):
        raise MissionError(f"field property dem must be a file name, got {given!r}")
    from_field = None if given is None else str(Path(field_dir or ".") / given)
    path = pick("dem", (c.dem, "--dem"), (from_field, "field property dem"))
    if path is None:
        if c.terrain_tolerance_m is not None:
            raise MissionError("--terrain-tolerance needs a DEM: give --dem FILE")
        return None
    tol = pick(
        "terrain_tolerance_m",
        (c.terrain_tolerance_m, "--terrain-tolerance"),
        (props.get("terrain_tolerance_m"), "field property terrain_tolerance_m"),
        (rules.TERRAIN_TOLERANCE_M, "default"),
    )
    limits = {}
    for key, default in (
        ("climb_rate_ms", rules.CLIMB_RATE_MS),
        ("sink_rate_ms", rules.SINK_RATE_MS),
        ("max_landing_slope_deg", rules.LANDING_SLOPE_MAX_DEG),
    ):
        limits[key] = pick(key, (veh and getattr(veh, key), vsrc), (default, "default"))
    return Terrain(Dem.open(path), float(tol), **limits)

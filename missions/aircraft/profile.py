"""Vehicle and camera profiles: a TOML file of named airframes and cameras."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path

from missions.aircraft.camera import PRESETS, Camera
from missions.errors import MissionError


@dataclass(frozen=True)
class Vehicle:
    """An airframe: cruise airspeed, bank limit, endurance, optional turn radius override, and
    for terrain following its climb and sink rates and the steepest ground it lands on."""

    name: str
    airspeed_ms: float
    max_bank_deg: float
    endurance_min: float
    turn_radius_m: float | None = None
    wind_ms: float = 0.0
    climb_rate_ms: float | None = None
    sink_rate_ms: float | None = None
    max_landing_slope_deg: float | None = None
    camera_yaw_gimbal: bool = False  # the camera is held to the track: no crab in its footprint


@dataclass(frozen=True)
class Profile:
    """The vehicles and cameras a profile file names (bundled presets included)."""

    vehicles: dict[str, Vehicle]
    cameras: dict[str, Camera]
    source: str

    def vehicle(self, name: str) -> Vehicle:
        """The vehicle called `name`; MissionError listing the known ones otherwise."""
        if name not in self.vehicles:
            raise MissionError(
                f"unknown vehicle '{name}' in {self.source}; known: {', '.join(self.vehicles)}"
            )
        return self.vehicles[name]

    def camera(self, name: str) -> Camera:
        """The camera called `name`; MissionError listing the known ones otherwise."""
        key = name.lower()
        if key not in self.cameras:
            raise MissionError(
                f"unknown camera '{name}' in {self.source}; known: {', '.join(self.cameras)}"
            )
        return self.cameras[key]


def _number(table: dict, key: str, where: str, required: bool = True) -> float | None:
    if key not in table:
        if required:
            raise MissionError(f"{where}: missing '{key}'")
        return None
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
        raise MissionError(f"{where}: '{key}' must be a number >= 0, got {v!r}")
    return float(v)


def _flag(table: dict, key: str, where: str) -> bool:
    v = table.get(key, False)
    if not isinstance(v, bool):
        raise MissionError(f"{where}: '{key}' must be true or false, got {v!r}")
    return v


def _parse(doc: dict, source: str) -> tuple[dict[str, Vehicle], dict[str, Camera]]:
    vehicles: dict[str, Vehicle] = {}
    cameras: dict[str, Camera] = {}
    unknown = set(doc) - {"vehicles", "cameras"}
    if unknown:
        raise MissionError(f"{source}: unknown section(s) {', '.join(sorted(unknown))}")
    for name, t in (doc.get("vehicles") or {}).items():
        where = f"{source}: [vehicles.{name}]"
        if not isinstance(t, dict):
            raise MissionError(f"{where}: must be a table")
        extra = set(t) - {f.name for f in fields(Vehicle)}
        if extra:
            raise MissionError(f"{where}: unknown key(s) {', '.join(sorted(extra))}")
        v = Vehicle(
            name,
            _number(t, "airspeed_ms", where),
            _number(t, "max_bank_deg", where),
            _number(t, "endurance_min", where),
            _number(t, "turn_radius_m", where, required=False),
            _number(t, "wind_ms", where, required=False) or 0.0,
            *(
                _number(t, k, where, required=False) or None
                for k in ("climb_rate_ms", "sink_rate_ms", "max_landing_slope_deg")
            ),
            _flag(t, "camera_yaw_gimbal", where),
        )
        if not (v.airspeed_ms > 0 and 0 < v.max_bank_deg <= 60 and v.endurance_min > 0):
            raise MissionError(
                f"{where}: needs airspeed_ms > 0, max_bank_deg in (0, 60] and endurance_min > 0"
            )
        vehicles[name] = v
    keys = ("sensor_width_mm", "sensor_height_mm", "image_width_px", "image_height_px")
    for name, t in (doc.get("cameras") or {}).items():
        where = f"{source}: [cameras.{name}]"
        if not isinstance(t, dict):
            raise MissionError(f"{where}: must be a table")
        vals = [_number(t, k, where) for k in (*keys, "focal_length_mm")]
        if not all(vals):
            raise MissionError(f"{where}: sensor, image and focal length values must be > 0")
        landscape = t.get("landscape", True)
        if not isinstance(landscape, bool):
            raise MissionError(f"{where}: 'landscape' must be true or false")
        cameras[name.lower()] = Camera(
            name.lower(), *vals[:2], int(vals[2]), int(vals[3]), vals[4], landscape
        )
    return vehicles, cameras


def load_profile(path: str | Path | None = None) -> Profile:
    """The bundled presets, overlaid with the profile file at `path` if given."""
    bundled = resources.files("missions.aircraft").joinpath("data/profiles.toml").read_text()
    vehicles, cameras = _parse(tomllib.loads(bundled), "bundled profiles")
    cameras = {**PRESETS, **cameras}
    source = "bundled profiles"
    if path is not None:
        p = Path(path)
        try:
            doc = tomllib.loads(p.read_text())
        except FileNotFoundError:
            raise MissionError(f"{p}: no such profile file") from None
        except tomllib.TOMLDecodeError as e:
            raise MissionError(f"{p}: not valid TOML ({e})") from None
        more_v, more_c = _parse(doc, str(p))
        vehicles = {**vehicles, **more_v}
        cameras = {**cameras, **more_c}
        source = f"{p} and the bundled profiles"
    return Profile(vehicles, cameras, source)

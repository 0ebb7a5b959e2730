"""Heights above the ground along what a mission flies: the imaged strip at the flown height,
and the figures summary.json reports (height and GSD along imaging legs)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from shapely.geometry import Polygon

from geo.frame import LocalFrame
from missions.item import NAV_RETURN_TO_LAUNCH, MissionItem
from missions.terrain.dem import Ground


def positional_alts(items: Sequence[MissionItem]) -> np.ndarray:
    """The altitude of each positional item, in the order `mission_polyline` gives them."""
    out = []
    for it in items:
        if it.command == NAV_RETURN_TO_LAUNCH:
            break
        if it.positional:
            out.append(it.alt)
    return np.asarray(out, dtype=float)


def span_heights(
    pts: np.ndarray, alts: np.ndarray, s0: float, s1: float, ground: Ground, step: float
) -> tuple[np.ndarray, np.ndarray]:
    """Stations (k, 2) along the polyline from s0 to s1 (at most `step` apart, every vertex
    among them) and the height above the ground flown at each (straight lines between the
    waypoints' altitudes)."""
    d = np.hypot(*np.diff(pts, axis=0).T)
    pos = np.concatenate(([0.0], np.cumsum(d)))
    k = max(2, int(np.ceil((s1 - s0) / step)) + 1)
    s = np.union1d(np.linspace(s0, s1, k), pos[(pos > s0) & (pos < s1)])
    x = np.interp(s, pos, pts[:, 0])
    y = np.interp(s, pos, pts[:, 1])
    z = np.interp(s, pos, alts)
    return np.column_stack((x, y)), z - ground.heights(x, y, "an imaging leg")


def strip(stations: np.ndarray, half_widths: np.ndarray) -> list[Polygon]:
    """The ground imaged along stations with these half widths: one polygon per straight
    piece, each edge offset by the width at its stations (flat ends)."""
    out: list[Polygon] = []
    d = np.diff(stations, axis=0)
    length = np.hypot(d[:, 0], d[:, 1])
    good = length > 1e-9
    if not good.any():
        return out
    heading = np.arctan2(d[:, 1], d[:, 0])
    # pieces: runs of segments with one heading
    breaks = np.flatnonzero(np.abs(np.diff(np.unwrap(heading[good]))) > 1e-6) + 1
    idx = np.flatnonzero(good)
    for run in np.split(idx, breaks):
        if len(run) == 0:
            continue
        a, b = run[0], run[-1] + 1
        p = stations[a : b + 1]
        w = half_widths[a : b + 1]
        u = d[run[0]] / length[run[0]]
        n = np.array([-u[1], u[0]])
        left = p + w[:, None] * n
        right = p - w[:, None] * n
        out.append(Polygon(np.vstack((left, right[::-1]))))
    return out


def flight_profile(
    items: Sequence[MissionItem], frame: LocalFrame, launch: tuple[float, float], ground: Ground
) -> dict:
    """A mission's profile: distance along its path from the launch point, the ground under
    it and the altitude flown (AMSL), at most 2000 stations; the waypoints' distances."""
    from missions.build.geometry import mission_polyline

    pts, _ = mission_polyline(items, frame)
    alts = positional_alts(items)
    g0 = ground.height(launch[0], launch[1], "the launch point")
    pts = np.vstack((np.asarray([launch]), pts))
    alts = np.concatenate(([g0], alts))
    pos = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))))
    s = np.union1d(np.linspace(0.0, float(pos[-1]), 2000), pos)
    x, y = np.interp(s, pos, pts[:, 0]), np.interp(s, pos, pts[:, 1])
    return {
        "distance_m": np.round(s, 1).tolist(),
        "ground_m": np.round(ground.heights(x, y, "the mission's path"), 2).tolist(),
        "altitude_m": np.round(np.interp(s, pos, alts), 2).tolist(),
        "waypoints_m": np.round(pos, 1).tolist(),
    }


def terrain_profile(vehicles: Sequence[Any], frame: LocalFrame, ground: Ground) -> dict:
    """profile.json: each vehicle's (each sortie's) flight profile for the previews."""
    out = []
    for v in vehicles:
        for j, items in enumerate(v.sorties):
            vid = v.id if len(v.sorties) == 1 else f"{v.id}.{j + 1}"
            out.append({"id": vid, **flight_profile(items, frame, v.launch[:2], ground)})
    return {"vehicles": out}


def terrain_summary(
    settings: Any, check: dict, vehicles: Sequence[Any], entries: Sequence[dict], used: dict
) -> dict:
    """summary.json's `terrain`: the DEM and datum, the band, what it cost in items, the
    height above the ground and GSD along imaging legs, the worst height error and gradients;
    adds a `terrain` entry to each vehicle's summary entry (`entries`). `settings` are the
    job's MissionSettings, `vehicles` its VehiclePlans (their profiles and launch points)."""
    terrain = settings.terrain
    assert terrain is not None and terrain.ground is not None
    climb, sink = terrain.gradients(settings.airspeed_ms)
    lo, hi = check.get("imaging_height_m", (settings.altitude_m, settings.altitude_m))
    t: dict = {
        "dem": terrain.dem.path,
        "vertical_datum": terrain.dem.datum,
        "altitude_frame": "AMSL (MAV_FRAME_GLOBAL): ground height from the DEM + height above it",
        "resolution_m": round(terrain.dem.resolution_m, 3),
        "step_m": round(terrain.step_m, 3),
        "height_above_ground_m": round(settings.altitude_m, 2),
        "tolerance_m": round(terrain.tolerance_m, 2),
        "climb_gradient_limit": round(climb, 4),
        "sink_gradient_limit": round(sink, 4),
        "imaging_height_m": [round(lo, 2), round(hi, 2)],
    }
    if "gsd_cm" in used:
        gsd = used["gsd_cm"]["value"] / settings.altitude_m
        t["gsd_cm"] = [round(lo * gsd, 3), round(hi * gsd, 3)]
    profiles = [p for v in vehicles for p in v.profiles]
    t["items_added"] = sum(len(p.added) for p in profiles)
    # against ground + height (larger than the tolerance only where the limits raised it)
    t["worst_height_error_m"] = round(max(p.worst_error_m for p in profiles), 2)
    # against the rate-limited profile: the band
    t["worst_band_error_m"] = round(max(p.worst_band_m for p in profiles), 2)
    t["lowest_below_wanted_m"] = round(min(p.lowest_m for p in profiles), 2)
    t["max_climb_gradient"] = round(max(p.climb for p in profiles), 4)
    t["max_sink_gradient"] = round(max(p.sink for p in profiles), 4)
    g = terrain.ground
    for v, entry in zip(vehicles, entries, strict=True):
        entry["terrain"] = {
            "items_added": sum(len(p.added) for p in v.profiles),
            "worst_height_error_m": round(max(p.worst_error_m for p in v.profiles), 2),
            "launch_ground_m": round(g.height(v.launch[0], v.launch[1], "the launch point"), 2),
        }
    return t

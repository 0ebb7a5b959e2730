"""The files operators load: QGroundControl .plan, Mission Planner .waypoints, GeoJSON and KML.

Formats followed to the letter:
- .plan: QGroundControl's JSON plan (``MissionItem::save`` / ``SimpleMissionItem::save`` in
  QGC's MissionManager; https://docs.qgroundcontrol.com/master/en/qgc-dev-guide/file_formats/plan.html),
  as read by MAVSDK's ``mission_raw.import_qgroundcontrol_mission``.
- .waypoints: ``QGC WPL 110`` (https://mavlink.io/en/file_formats/), line 0 the home position.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from missions.errors import MissionError
from missions.files.atomic import write_text_atomic
from missions.item import (
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    NAV_WAYPOINT,
    MissionItem,
)

Home = tuple[float, float, float]
"""(lat, lon, alt): degrees, degrees, metres AMSL."""

# QGroundControl's values: MAV_AUTOPILOT_PX4, MAV_TYPE_FIXED_WING, QGroundControlQmlGlobal::AltMode.
FIRMWARE_PX4 = 12
VEHICLE_FIXED_WING = 1
ALT_MODE_RELATIVE = 1
ALT_MODE_AMSL = 2
ALT_MODE_TERRAIN_FRAME = 4
MAV_FRAME_GLOBAL = 0
MAV_FRAME_GLOBAL_INT = 5
MAV_FRAME_GLOBAL_TERRAIN_ALT = 10
MAV_FRAME_GLOBAL_TERRAIN_ALT_INT = 11

# The altitude mode QGC saves with an item of each frame; items of other frames (DO_ commands
# in MAV_FRAME_MISSION) carry no altitude, and QGC writes no altitude keys for them.
_ALT_MODE_OF_FRAME = {
    FRAME_GLOBAL_RELATIVE_ALT: ALT_MODE_RELATIVE,
    FRAME_GLOBAL_RELATIVE_ALT_INT: ALT_MODE_RELATIVE,
    MAV_FRAME_GLOBAL: ALT_MODE_AMSL,
    MAV_FRAME_GLOBAL_INT: ALT_MODE_AMSL,
    MAV_FRAME_GLOBAL_TERRAIN_ALT: ALT_MODE_TERRAIN_FRAME,
    MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: ALT_MODE_TERRAIN_FRAME,
}

WAYPOINTS_HEADER = "QGC WPL 110"

PathLike = str | os.PathLike[str]


# ----------------------------------------------------------------------------- numbers, coordinates


def _finite_or_none(value: float, what: str) -> float | None:
    # QGC saves a NaN param as JSON null (QJsonValue has no NaN) and reads null back as NaN.
    v = float(value)
    if math.isnan(v):
        return None
    if math.isinf(v):
        raise MissionError(f"{what} is infinite; a mission file cannot hold it")
    return v


def _lat(value: float, what: str) -> float:
    v = float(value)
    if not -90.0 <= v <= 90.0:
        raise MissionError(f"{what}: latitude {v!r} is outside [-90, 90]")
    return v


def _lon(value: float, what: str) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise MissionError(f"{what}: longitude {v!r} is not a number")
    # Longitudes unwrapped across the antimeridian (e.g. 180.2) go back into [-180, 180);
    # values already in range are kept bit for bit.
    if not -180.0 <= v <= 180.0:
        v = (v + 180.0) % 360.0 - 180.0
    return v


def _item_position(item: MissionItem, where: str) -> tuple[float, float]:
    if math.isnan(item.lat) and math.isnan(item.lon):
        return item.lat, item.lon
    return _lat(item.lat, where), _lon(item.lon, where)


# ----------------------------------------------------------------------------- QGroundControl .plan


def _plan_item(item: MissionItem, jump_id: int) -> dict[str, Any]:
    where = f"mission item {jump_id}"
    lat, lon = _item_position(item, where)
    params = [_finite_or_none(p, f"{where} param{i + 1}") for i, p in enumerate(item.params)]
    params += [
        _finite_or_none(lat, f"{where} latitude"),
        _finite_or_none(lon, f"{where} longitude"),
        _finite_or_none(item.alt, f"{where} altitude"),
    ]
    out: dict[str, Any] = {
        "autoContinue": bool(item.autocontinue),
        "command": int(item.command),
        "doJumpId": jump_id,
        "frame": int(item.frame),
        "params": params,
        "type": "SimpleItem",
    }
    alt_mode = _ALT_MODE_OF_FRAME.get(int(item.frame))
    if alt_mode is not None:
        # What SimpleMissionItem::save adds for items that specify an altitude.
        out["AMSLAltAboveTerrain"] = None
        out["Altitude"] = params[6]
        out["AltitudeMode"] = alt_mode
    return out


def _fence_ring(ring: Sequence[Sequence[float]], index: int) -> list[list[float]]:
    pts = [[_lat(p[0], f"no-fly zone {index}"), _lon(p[1], f"no-fly zone {index}")] for p in ring]
    # QGC's polygons list each vertex once; a closed ring repeats its first vertex.
    if len(pts) > 1 and pts[0] == pts[-1]:
        pts.pop()
    if len(pts) < 3:
        raise MissionError(f"no-fly zone {index} has {len(pts)} distinct vertices; at least 3")
    return pts


def plan_json(
    items: Sequence[MissionItem],
    *,
    home: Home,
    cruise_speed: float,
    hover_speed: float = 5.0,
    nofly_polygons: Iterable[Sequence[Sequence[float]]] = (),
) -> dict[str, Any]:
    """The QGroundControl .plan document (SimpleItems only) for these items, as a dict."""
    if not items:
        raise MissionError("a .plan needs at least one mission item")
    for name, speed in (("cruise speed", cruise_speed), ("hover speed", hover_speed)):
        if not (math.isfinite(speed) and speed > 0):
            raise MissionError(f"{name} must be a positive number of m/s, not {speed!r}")
    home_lat = _lat(home[0], "home position")
    home_lon = _lon(home[1], "home position")
    home_alt = _finite_or_none(home[2], "home altitude")
    polygons = [
        {"inclusion": False, "polygon": _fence_ring(ring, k), "version": 1}
        for k, ring in enumerate(nofly_polygons)
    ]
    return {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": polygons, "version": 2},
        "groundStation": "swathwing",
        "mission": {
            "cruiseSpeed": float(cruise_speed),
            "firmwareType": FIRMWARE_PX4,
            "globalPlanAltitudeMode": ALT_MODE_RELATIVE,
            "hoverSpeed": float(hover_speed),
            "items": [_plan_item(it, k + 1) for k, it in enumerate(items)],
            "plannedHomePosition": [home_lat, home_lon, home_alt],
            "vehicleType": VEHICLE_FIXED_WING,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


def plan_text(
    items: Sequence[MissionItem],
    *,
    home: Home,
    cruise_speed: float,
    hover_speed: float = 5.0,
    nofly_polygons: Iterable[Sequence[Sequence[float]]] = (),
) -> str:
    """The .plan file's text: sorted keys and 4-space indents like QGC, floats at full precision."""
    doc = plan_json(
        items,
        home=home,
        cruise_speed=cruise_speed,
        hover_speed=hover_speed,
        nofly_polygons=nofly_polygons,
    )
    # json writes floats with repr: the shortest text that reads back to the same double.
    return json.dumps(doc, indent=4, sort_keys=True, allow_nan=False) + "\n"


def write_plan(
    path: PathLike,
    items: Sequence[MissionItem],
    *,
    home: Home,
    cruise_speed: float,
    hover_speed: float = 5.0,
    nofly_polygons: Iterable[Sequence[Sequence[float]]] = (),
) -> None:
    """Write a QGroundControl .plan file atomically."""
    text = plan_text(
        items,
        home=home,
        cruise_speed=cruise_speed,
        hover_speed=hover_speed,
        nofly_polygons=nofly_polygons,
    )
    write_text_atomic(path, text)


def _num(value: Any, where: str) -> float:
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise MissionError(f"{where}: expected a number or null, found {value!r}")
    return float(value)


def _int(value: Any, where: str) -> int:
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not math.isfinite(value)
        or value != int(value)
    ):
        raise MissionError(f"{where}: expected an integer, found {value!r}")
    return int(value)


def _item_from_plan(obj: Any, where: str) -> MissionItem:
    if not isinstance(obj, Mapping):
        raise MissionError(f"{where}: expected an object")
    for key in ("command", "params"):
        if key not in obj:
            raise MissionError(f"{where}: missing {key!r}")
    params = obj["params"]
    if not isinstance(params, list):
        raise MissionError(f"{where}: 'params' is not a list")
    if len(params) == 4 and isinstance(obj.get("coordinate"), list):
        # Older QGC plans keep param5..7 apart, in "coordinate".
        params = params + obj["coordinate"]
    if len(params) != 7:
        raise MissionError(f"{where}: 'params' has {len(params)} values, expected 7")
    p = [_num(v, f"{where} param{i + 1}") for i, v in enumerate(params)]
    return MissionItem(
        command=_int(obj["command"], f"{where} command"),
        params=(p[0], p[1], p[2], p[3]),
        lat=p[4],
        lon=p[5],
        alt=p[6],
        frame=_int(obj.get("frame", FRAME_GLOBAL_RELATIVE_ALT), f"{where} frame"),
        autocontinue=bool(obj.get("autoContinue", True)),
    )


def read_plan_items(path: PathLike) -> tuple[list[MissionItem], dict[str, Any]]:
    """A .plan's mission items and its whole parsed document (home, speeds, geofence).

    SimpleItems are read as they are; a ComplexItem (a QGC survey) contributes the explicit
    items QGC stores inside it.
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as e:
        raise MissionError(f"{path}: cannot read: {e}") from e
    except json.JSONDecodeError as e:
        raise MissionError(f"{path}: not JSON: {e}") from e
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise MissionError(f"{path}: not a QGroundControl plan (fileType is not 'Plan')")
    mission = doc.get("mission")
    if not isinstance(mission, dict) or not isinstance(mission.get("items"), list):
        raise MissionError(f"{path}: no mission items")
    items: list[MissionItem] = []
    for k, obj in enumerate(mission["items"]):
        where = f"{path}: mission item {k + 1}"
        kind = obj.get("type") if isinstance(obj, dict) else None
        if kind == "SimpleItem":
            items.append(_item_from_plan(obj, where))
        elif kind == "ComplexItem":
            transect = obj.get("TransectStyleComplexItem")
            sub = transect.get("Items") if isinstance(transect, dict) else None
            if not isinstance(sub, list):
                raise MissionError(
                    f"{where}: ComplexItem {obj.get('complexItemType')!r} without explicit items"
                )
            items.extend(_item_from_plan(s, f"{where}.{j + 1}") for j, s in enumerate(sub))
        else:
            raise MissionError(f"{where}: unknown item type {kind!r}")
    return items, doc


# ----------------------------------------------------------------------------- .waypoints


def _fmt(value: float, min_digits: int) -> str:
    v = float(value)
    if math.isnan(v):
        return "NaN"  # what Mission Planner (.NET) writes; pymavlink, QGC and MAVSDK read it
    if math.isinf(v):
        raise MissionError("an infinite value cannot be written to a .waypoints file")
    # Shortest digits that read back to the same double, never in exponent notation, with
    # at least `min_digits` decimals (pymavlink's own save keeps 6, about 0.1 m).
    return np.format_float_positional(v, unique=True, trim="k", min_digits=min_digits)


def _wp_line(seq: int, current: int, item: MissionItem, lat: float, lon: float) -> str:
    fields = [str(seq), str(current), str(int(item.frame)), str(int(item.command))]
    fields += [_fmt(p, 6) for p in item.params]
    fields += [_fmt(lat, 8), _fmt(lon, 8), _fmt(item.alt, 6), str(int(bool(item.autocontinue)))]
    return "\t".join(fields)


def waypoints_text(items: Sequence[MissionItem], home: Home) -> str:
    """A ``QGC WPL 110`` file: line 0 the home position, then the items, tab-separated."""
    home_item = MissionItem(
        command=NAV_WAYPOINT, alt=float(home[2]), frame=MAV_FRAME_GLOBAL, autocontinue=True
    )
    lines = [WAYPOINTS_HEADER]
    lines.append(
        _wp_line(0, 1, home_item, _lat(home[0], "home position"), _lon(home[1], "home position"))
    )
    for k, item in enumerate(items, start=1):
        lat, lon = _item_position(item, f"mission item {k}")
        lines.append(_wp_line(k, 0, item, lat, lon))
    return "\n".join(lines) + "\n"


def write_waypoints(path: PathLike, items: Sequence[MissionItem], home: Home) -> None:
    """Write a Mission Planner / MAVProxy .waypoints file atomically."""
    write_text_atomic(path, waypoints_text(items, home))


def read_waypoints(path: PathLike) -> tuple[list[MissionItem], Home]:
    """A ``QGC WPL 110`` file's items (line 0, the home position, excluded) and its home."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise MissionError(f"{path}: cannot read: {e}") from e
    if not lines or lines[0].strip() != WAYPOINTS_HEADER:
        raise MissionError(f"{path}: line 1: expected {WAYPOINTS_HEADER!r}")
    rows: list[tuple[int, list[str]]] = []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        fields = line.split()
        if len(fields) != 12:
            raise MissionError(f"{path}: line {n}: {len(fields)} fields, expected 12")
        rows.append((n, fields))
    if not rows:
        raise MissionError(f"{path}: no home line")
    items: list[MissionItem] = []
    home: Home | None = None
    for n, f in rows:
        try:
            frame, command = int(f[2]), int(f[3])
            p1, p2, p3, p4, lat, lon, alt = (float(v) for v in f[4:11])
            autocontinue = bool(int(f[11]))
        except ValueError as e:
            raise MissionError(f"{path}: line {n}: {e}") from e
        if home is None:
            home = (lat, lon, alt)
            continue
        items.append(MissionItem(command, (p1, p2, p3, p4), lat, lon, alt, frame, autocontinue))
    assert home is not None
    return items, home


# ----------------------------------------------------------------------------- an output directory


def fence_from_plan(doc: Mapping[str, Any]) -> list[list[tuple[float, float]]]:
    """The exclusion polygons ((lat, lon) rings) of a parsed QGroundControl .plan's geoFence."""
    fence = doc.get("geoFence") or {}
    rings = []
    for k, poly in enumerate(fence.get("polygons") or []):
        if not isinstance(poly, Mapping) or poly.get("inclusion", False):
            continue  # inclusion fences are not no-fly zones
        pts = poly.get("polygon")
        if not isinstance(pts, list) or not all(isinstance(p, list) and len(p) >= 2 for p in pts):
            raise MissionError(f"geoFence polygon {k}: 'polygon' is not a list of [lat, lon]")
        rings.append([(float(p[0]), float(p[1])) for p in pts])
    return rings


_VEHICLE_PLAN = re.compile(r"vehicle-(\d+)(?:-sortie-(\d+))?\.plan")


def load_plans(
    out_dir: str | os.PathLike[str],
    sysids: Mapping[int, int] | None = None,
    sortie: int | None = None,
) -> tuple[dict[int, list[MissionItem]], dict[int, list[list[tuple[float, float]]]]]:
    """Read OUT_DIR/vehicle-<k>.plan for every k: (sysid -> items, sysid -> no-fly rings).

    Vehicle k goes to sysid k unless `sysids` maps k to another id. A vehicle whose work was
    split takes vehicle-<k>-sortie-<sortie>.plan; without `sortie` that is an error.
    """
    sysids = dict(sysids or {})
    root = Path(out_dir)
    if not root.is_dir():
        raise MissionError(f"{root}: not a directory")
    matches = [
        (int(m.group(1)), None if m.group(2) is None else int(m.group(2)), p)
        for p in root.iterdir()
        if (m := _VEHICLE_PLAN.fullmatch(p.name)) and p.is_file()
    ]
    split = sorted({k for k, j, _ in matches if j is not None})
    if split and sortie is None:
        raise MissionError(
            f"{root}: vehicle {split[0]}'s work is split into sorties; upload one with --sortie J"
        )
    # a vehicle flown in one sortie takes part in sortie 1 only
    found = sorted(
        (k, p) for k, j, p in matches if j == sortie or (j is None and sortie in (None, 1))
    )
    if not found:
        what = f"sortie {sortie}" if sortie is not None else "vehicle-<k>.plan files"
        raise MissionError(f"{root}: no {what}")
    unknown = sorted(set(sysids) - {k for k, _ in found})
    if unknown:
        raise MissionError(f"--sysid names vehicle {unknown[0]}, but {root} has no such plan")
    plans: dict[int, list[MissionItem]] = {}
    fences: dict[int, list[list[tuple[float, float]]]] = {}
    for k, path in found:
        sysid = sysids.get(k, k)
        if not 1 <= sysid <= 254:
            raise MissionError(f"vehicle {k}: sysid {sysid} is not in 1..254")
        if sysid in plans:
            raise MissionError(f"two plans go to sysid {sysid}")
        items, doc = read_plan_items(path)
        plans[sysid] = items
        fences[sysid] = fence_from_plan(doc)
    return plans, fences

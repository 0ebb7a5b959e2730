"""What `swathwing plan` wrote into its output directory, read back in one local frame.

The field (holes included) and the no-fly zones come from plan.geojson (roles ``field`` and
``nofly``, lon/lat); the frame is the job's own (`geo.read.job_frame`: centred on the bounding
box of the field's outline); the missions from vehicle-K.plan or vehicle-K-sortie-J.plan; the
planned figures (lane spacing, photos, flight time, coverage) from summary.json.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Polygon, shape
from shapely.geometry.base import BaseGeometry

from geo.frame import LocalFrame
from missions import rules
from missions.aircraft.vehicle import MissionSettings
from missions.build.geometry import Switch, imaging_spans, mission_polyline, span_polyline
from missions.errors import MissionError
from missions.files.mission import fence_from_plan, read_plan_items
from missions.flight.errors import FlightError
from missions.item import DO_SET_CAM_TRIGG_DIST, MissionItem

_PLAN_FILE = re.compile(r"vehicle-(\d+)(?:-sortie-(\d+))?\.plan")


@dataclass(frozen=True)
class Sortie:
    """One mission file of a vehicle."""

    vehicle: int
    number: int  # from 1
    path: Path
    items: tuple[MissionItem, ...]
    home: tuple[float, float, float]  # lat, lon, alt (plannedHomePosition): the launch point
    planned_time_s: float | None
    legs: tuple[LineString, ...]  # planned imaging legs (local metres)
    trigger_m: float | None
    fence: tuple[tuple[tuple[float, float], ...], ...] = ()  # no-fly rings (lat, lon)


@dataclass(frozen=True)
class Vehicle:
    """One vehicle's sorties, in order, and its planned figures."""

    id: int
    sorties: tuple[Sortie, ...]
    planned_time_s: float | None
    planned_photos: int | None


@dataclass(frozen=True)
class PlanDir:
    """A plan's output directory in local metres."""

    path: Path
    frame: LocalFrame
    field: Polygon | MultiPolygon  # holes are its interiors
    nofly: tuple[Polygon, ...]
    area: Polygon | MultiPolygon  # what is to be imaged: the field outside the no-fly zones
    cells: dict[int, BaseGeometry]  # vehicle id -> its part of `area` (plan.geojson's cells)
    spacing_m: float
    trigger_m: float
    planned_coverage: float | None
    vehicles: tuple[Vehicle, ...]
    summary: dict


def _json(path: Path) -> dict:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FlightError(
            f"{path}: missing: is {path.parent} an output of swathwing plan?"
        ) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise FlightError(f"{path}: cannot read: {e}") from None
    if not isinstance(doc, dict):
        raise FlightError(f"{path}: not a JSON object")
    return doc


def _areas(path: Path) -> tuple[list[Polygon], list[Polygon], dict[int, list[Polygon]]]:
    doc = _json(path)
    fields: list[Polygon] = []
    nofly: list[Polygon] = []
    cells: dict[int, list[Polygon]] = {}
    for k, feat in enumerate(doc.get("features") or []):
        props = feat.get("properties") or {}
        role = props.get("role")
        if role not in ("field", "nofly", "cell"):
            continue
        try:
            geom = shape(feat["geometry"])
        except (KeyError, TypeError, ValueError, AttributeError) as e:
            raise FlightError(f"{path}: feature {k} ({role}): bad geometry: {e}") from None
        polys = list(geom.geoms) if isinstance(geom, MultiPolygon) else [geom]
        if not all(isinstance(p, Polygon) for p in polys):
            raise FlightError(f"{path}: feature {k} ({role}) is not a polygon")
        if role == "cell":
            if isinstance(props.get("vehicle"), int):
                cells.setdefault(props["vehicle"], []).extend(polys)
        else:
            (fields if role == "field" else nofly).extend(polys)
    if not fields:
        raise FlightError(f"{path}: no feature with role 'field'")
    return fields, nofly, cells


def _local(frame: LocalFrame, poly: Polygon) -> Polygon:
    return shapely.make_valid(frame.geometry_to_local(poly))


def imaging_legs(items: list[MissionItem], frame: LocalFrame, switch: Switch) -> list[LineString]:
    """The legs of a mission imaged as PX4 flies it (`imaging_spans`: a camera item after
    waypoint k takes effect `switch` before k), one straight piece per leg: collinear pieces
    (a transect through its camera waypoint) are one."""
    pts, camera = mission_polyline(items, frame)
    legs = []
    for s0, s1 in imaging_spans(pts, camera, switch, cascade=False):
        line = span_polyline(pts, s0, s1)
        keep = [line[0]]
        for a, b, c in zip(line[:-2], line[1:-1], line[2:], strict=True):
            u, v = b - a, c - b
            if abs(u[0] * v[1] - u[1] * v[0]) > 1e-9 * np.hypot(*u) * np.hypot(*v) or u @ v <= 0:
                keep.append(b)
        keep.append(line[-1])
        for a, b in zip(keep[:-1], keep[1:], strict=True):
            if np.hypot(*(b - a)) > 0:
                legs.append(LineString([a, b]))
    return legs


def _trigger(items: list[MissionItem]) -> float | None:
    dist = [it.params[0] for it in items if it.command == DO_SET_CAM_TRIGG_DIST]
    dist = [d for d in dist if d > 0]
    return float(dist[0]) if dist else None


def planned_wind(summary: dict) -> tuple[float, float]:
    """The wind a plan was made for (summary.json `wind`: east, north m/s); calm if none."""
    wind = summary.get("wind") or {}
    try:
        return (float(wind.get("east_ms", 0.0)), float(wind.get("north_ms", 0.0)))
    except (TypeError, ValueError):
        raise FlightError(f"summary.json: wind is not numbers: {wind!r}") from None


def _switch(summary: dict) -> Switch:
    """The plan's camera switch model (summary.json: airspeed, wind, a fixed switch distance);
    a plan written before the wind was planned for: the fixed distance of its day."""
    if "airspeed_ms" not in summary:
        return rules.SWITCH_DISTANCE_M
    try:
        settings = MissionSettings(
            airspeed_ms=float(summary["airspeed_ms"]),
            wind=planned_wind(summary),
            switch_distance_m=summary.get("switch_distance_m"),
        )
    except (TypeError, ValueError, MissionError) as e:
        raise FlightError(f"summary.json: airspeed_ms, wind or switch_distance_m: {e}") from None
    return settings.switch_distance


def read_plan_dir(path: str | Path) -> PlanDir:
    """Read a `swathwing plan` output directory; FlightError if something is missing."""
    root = Path(path)
    if not root.is_dir():
        raise FlightError(f"{root}: not a directory")
    summary = _json(root / "summary.json")
    fields_ll, nofly_ll, cells_ll = _areas(root / "plan.geojson")
    coords = np.vstack([np.asarray(p.exterior.coords) for p in fields_ll])
    frame = LocalFrame.around(coords[:, 0], coords[:, 1])
    field = shapely.union_all([_local(frame, p) for p in fields_ll])
    nofly = tuple(_local(frame, p) for p in nofly_ll)
    area = field.difference(shapely.union_all(nofly)) if nofly else field
    cells = {
        v: shapely.intersection(shapely.union_all([_local(frame, p) for p in ps]), area)
        for v, ps in cells_ll.items()
    }
    try:
        spacing = float(summary["lane_spacing_m"])
    except (KeyError, TypeError, ValueError):
        raise FlightError(f"{root / 'summary.json'}: no lane_spacing_m") from None

    planned = {int(v["id"]): v for v in summary.get("vehicles") or [] if "id" in v}
    switch = _switch(summary)
    found: dict[int, list[tuple[int, Path]]] = {}
    for p in root.iterdir():
        if (m := _PLAN_FILE.fullmatch(p.name)) and p.is_file():
            found.setdefault(int(m.group(1)), []).append((int(m.group(2) or 1), p))
    if not found:
        raise FlightError(f"{root}: no vehicle-K.plan files")
    vehicles = []
    for vid in sorted(found):
        times = {
            s.get("plan"): s.get("flight_time_s") for s in planned.get(vid, {}).get("sorties", [])
        }
        sorties = []
        for number, p in sorted(found[vid]):
            items, doc = read_plan_items(p)
            home = (doc.get("mission") or {}).get("plannedHomePosition")
            if not isinstance(home, list) or len(home) < 2:
                raise FlightError(f"{p}: no plannedHomePosition (the launch point)")
            alt = float(home[2]) if len(home) > 2 and home[2] is not None else 0.0
            sorties.append(
                Sortie(
                    vehicle=vid,
                    number=number,
                    path=p,
                    items=tuple(items),
                    home=(float(home[0]), float(home[1]), alt),
                    planned_time_s=times.get(p.name),
                    legs=tuple(imaging_legs(items, frame, switch)),
                    trigger_m=_trigger(items),
                    fence=tuple(tuple(r) for r in fence_from_plan(doc)),
                )
            )
        v = planned.get(vid, {})
        vehicles.append(
            Vehicle(
                vid,
                tuple(sorties),
                v.get("flight_time_s"),
                int(v["photos"]) if v.get("photos") is not None else None,
            )
        )
    triggers = [s.trigger_m for v in vehicles for s in v.sorties if s.trigger_m]
    # the missions carry it exactly; summary.json rounds it
    trigger = triggers[0] if triggers else summary.get("trigger_distance_m")
    if not trigger:
        raise FlightError(f"{root}: no camera trigger distance in summary.json or the missions")
    return PlanDir(
        path=root,
        frame=frame,
        field=field,
        nofly=nofly,
        area=area,
        cells=cells,
        spacing_m=spacing,
        trigger_m=float(trigger),
        planned_coverage=summary.get(
            "coverage_outside_nofly_fraction", summary.get("coverage_fraction")
        ),
        vehicles=tuple(vehicles),
        summary=summary,
    )

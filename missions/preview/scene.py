"""The one scene both previews draw: layers in local metres, their colours, and their labels.

A scene is built once from an output directory's ``plan.geojson`` and ``summary.json``
(:func:`load_scene`), or from those two documents in memory (:func:`build_scene`). Coordinates
are projected to local metres around the plan (azimuthal equidistant, ``scene.frame`` goes back
to lon/lat), so distances on the map are true. What both drawings need beyond the files — the
imaged ground, the gaps it leaves, take-off climbs, vehicle colours, titles and figures — is
worked out here, once per scene; the PNG and the HTML renderer only translate it to their medium.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon, shape
from shapely.geometry.base import BaseGeometry
from shapely.ops import unary_union

from geo.frame import LocalFrame
from missions import rules
from missions.errors import MissionError

# ----------------------------------------------------------------------------- styles

# Vehicle colours: matplotlib's tab10 without its red (no-fly zones), green (field) and pink
# (too near the magenta of ground left unimaged).
VEHICLE_COLOURS = (
    "#1f77b4",
    "#ff7f0e",
    "#9467bd",
    "#17becf",
    "#8c564b",
    "#bcbd22",
    "#7f7f7f",
)
FIELD_FILL = "#e4efd2"
FIELD_EDGE = "#3f6b1f"
HOLE_EDGE = "#555555"
NOFLY_COLOUR = "#d62728"
LANE_COLOUR = "#333333"
GAP_COLOUR = "#ff00cc"
NO_VEHICLE_COLOUR = "#888888"  # a cell no vehicle flies
COVERAGE_TARGET = rules.COVERAGE_MIN  # DESIGN.md: imaging legs cover >= 99.5 % of the field


def shade(colour: str, sortie: int) -> str:
    """A vehicle's colour for one of its sorties: the first as is, then darker, lighter, ..."""
    rgb = [int(colour[i : i + 2], 16) for i in (1, 3, 5)]
    step = (sortie - 1) % 5
    if step in (1, 3):  # darker
        f = 0.55 if step == 1 else 0.3
        rgb = [round(c * f) for c in rgb]
    elif step in (2, 4):  # lighter
        f = 0.45 if step == 2 else 0.7
        rgb = [round(c + (255 - c) * f) for c in rgb]
    return "#" + "".join(f"{c:02x}" for c in rgb)


# ----------------------------------------------------------------------------- the scene


@dataclass(frozen=True)
class Launch:
    """A launch point in local metres; heading radians CCW from +x (east), or None."""

    x: float
    y: float
    heading: float | None
    id: str | None
    vehicle: Any


@dataclass(frozen=True)
class FlightProfile:
    """A vehicle's (or sortie's) profile along its path from the launch point: distance (m),
    the ground under it and the altitude flown (m AMSL), from profile.json (terrain following)."""

    vehicle: Any
    distance: np.ndarray
    ground: np.ndarray
    altitude: np.ndarray


@dataclass(frozen=True)
class Scene:
    """What a preview draws, in local metres: the plan.geojson layers and summary.json.

    The fields are the layers as the files give them; the cached properties below are what
    the drawings derive from them (imaged ground, gaps, climbs, colours, labels), each
    computed once however many renderers read it.
    """

    frame: LocalFrame
    fields: tuple[Polygon, ...]
    nofly: tuple[Polygon, ...]
    cells: tuple[tuple[Polygon, Any], ...]  # (cell, vehicle id or None)
    lanes: tuple[LineString, ...]
    paths: tuple[tuple[Any, LineString], ...]  # (vehicle or "vehicle.sortie" id, path)
    imaging: tuple[tuple[Any, tuple[LineString, ...]], ...]
    launches: tuple[Launch, ...]
    summary: dict
    name: str
    profiles: tuple[FlightProfile, ...] = ()  # with terrain following: ground and altitude

    # --- layers derived from the files

    @cached_property
    def holes(self) -> tuple[Polygon, ...]:
        """The fields' holes (areas not to be imaged) as polygons."""
        return tuple(Polygon(r) for f in self.fields for r in f.interiors)

    @cached_property
    def field_area(self) -> float:
        """The fields' area in square metres, holes excluded."""
        return sum(f.area for f in self.fields)

    @cached_property
    def swaths(self) -> tuple[tuple[Any, BaseGeometry], ...]:
        """(path id, ground its imaging legs image), for each imaging feature with legs."""
        spacing = self.summary.get("lane_spacing_m")
        out = []
        for vid, legs in self.imaging:
            if spacing and legs:
                # half a lane spacing either side of each leg, flat ends (DESIGN.md)
                sw = unary_union([leg.buffer(spacing / 2.0, cap_style="flat") for leg in legs])
                out.append((vid, sw))
        return tuple(out)

    @cached_property
    def gaps(self) -> tuple[Polygon, ...]:
        """The parts of the fields (holes excluded) that no swath images."""
        if not self.swaths or not self.fields:
            return ()
        # A grid-snapped difference: slivers of float noise along swath edges are not gaps.
        imaged = unary_union([sw for _, sw in self.swaths])
        missed = shapely.set_precision(unary_union(self.fields).difference(imaged), 0.01)
        return tuple(p for p in polygons(missed) if p.area > 1.0)

    @cached_property
    def gap_area(self) -> float:
        """Square metres of the fields that no swath images."""
        return sum(g.area for g in self.gaps)

    @cached_property
    def climbs(self) -> tuple[tuple[Any, LineString, Launch], ...]:
        """(path id, path, launch) for each path that starts away from its vehicle's launch."""
        out = []
        for vid, line in self.paths:
            for q in self.launches:
                if q.vehicle is not None and q.vehicle == base_vehicle(vid):
                    x, y = line.coords[0][:2]
                    if math.hypot(x - q.x, y - q.y) > 1.0:
                        out.append((vid, line, q))
                    break
        return tuple(out)

    @cached_property
    def flights(self) -> tuple[Any, ...]:
        """The ids of the paths drawn (vehicles, or "vehicle.sortie"), in order, once each."""
        ids = tuple(dict.fromkeys(v for v, _ in self.paths))
        return ids or self.vehicles

    @cached_property
    def bounds(self) -> tuple[float, float, float, float]:
        """(minx, miny, maxx, maxy) of everything drawn."""
        geoms: list[BaseGeometry] = [*self.fields, *self.nofly, *(c for c, _ in self.cells)]
        geoms += [p for _, p in self.paths] + list(self.lanes)
        geoms += [shapely.Point(q.x, q.y) for q in self.launches]
        if not geoms:
            raise MissionError("plan.geojson has nothing to draw")
        return tuple(shapely.total_bounds(geoms).tolist())  # type: ignore[return-value]

    @cached_property
    def extent(self) -> float:
        """The larger side of the bounds in metres (at least 1): the scale of marks and arrows."""
        x0, y0, x1, y1 = self.bounds
        return max(x1 - x0, y1 - y0, 1.0)

    # --- vehicles and their colours

    @cached_property
    def vehicles(self) -> tuple[Any, ...]:
        """Vehicle ids in summary order, then any others the layers name."""
        ids = [v.get("id") for v in self.summary.get("vehicles", [])]
        named = [base_vehicle(v) for v, _ in self.paths]
        named += [v for _, v in self.cells if v is not None]
        named += [q.vehicle for q in self.launches if q.vehicle is not None]
        for v in named:
            if v not in ids:
                ids.append(v)
        return tuple(ids)

    def vehicle_ids(self) -> list[Any]:
        """Vehicle ids in summary order, then any others the layers name."""
        return list(self.vehicles)

    @property
    def team(self) -> bool:
        """More than one vehicle: cells are filled and outlined in their vehicle's colour."""
        return len(self.vehicles) > 1

    @cached_property
    def first_colour(self) -> str:
        """The first vehicle's colour: the swatch of a layer that all vehicles share."""
        return self.colour(self.vehicles[0]) if self.vehicles else NO_VEHICLE_COLOUR

    def colour(self, vehicle: Any) -> str:
        """The colour of a vehicle (or of one of its sorties)."""
        base = base_vehicle(vehicle)
        k = self.vehicles.index(base) if base in self.vehicles else 0
        return VEHICLE_COLOURS[k % len(VEHICLE_COLOURS)]

    def path_colour(self, vid: Any) -> str:
        """The colour of a path or imaging feature's vehicle id ("1", or "1.2" for a sortie)."""
        return shade(self.colour(vid), sortie_of(vid))

    def cell_vehicle(self, vehicle: Any) -> Any:
        """A cell's vehicle; with one vehicle, cells without one belong to it."""
        if vehicle is not None:
            return vehicle
        return self.vehicles[0] if len(self.vehicles) == 1 else None

    def cell_colour(self, vehicle: Any) -> str:
        """The colour of a cell flown by `vehicle` (its cell_vehicle), grey if none."""
        return self.colour(vehicle) if vehicle is not None else NO_VEHICLE_COLOUR

    @cached_property
    def cells_by_vehicle(self) -> dict[Any, list[Polygon]]:
        """The cells grouped by the vehicle that flies them, in first-seen order."""
        out: dict[Any, list[Polygon]] = {}
        for cell, v in self.cells:
            out.setdefault(self.cell_vehicle(v), []).append(cell)
        return out

    # --- labels

    @cached_property
    def title(self) -> str:
        """The field's name, the strategy and the coverage, as a heading."""
        info = self.summary
        parts = [self.name]
        if info.get("strategy"):
            parts.append(str(info["strategy"]))
        cov = info.get("coverage_fraction")
        if cov is not None:
            parts.append(f"coverage {100 * cov:.2f} %")
        return " — ".join(parts)

    @cached_property
    def subtitle(self) -> str:
        """The plan's settings and sizes on one line."""
        info = self.summary
        bits = []
        for key, label, unit in (
            ("lane_spacing_m", "lane spacing", "m"),
            ("turn_radius_m", "turn radius", "m"),
            ("altitude_m", "altitude", "m"),
            ("trigger_distance_m", "trigger every", "m"),
        ):
            if info.get(key) is not None:
                bits.append(f"{label} {round(float(info[key]), 1):g} {unit}")
                if key == "altitude_m" and "terrain" in info:
                    bits[-1] += " above the ground (DEM)"
        if info.get("cells") is not None:
            bits.append(f"{info['cells']} cell{'s' if info['cells'] != 1 else ''}")
        if self.field_area:
            bits.append(f"field {self.field_area / 1e4:.1f} ha")
        n = len(info.get("vehicles", []))
        bits.append(f"{n} vehicle{'s' if n != 1 else ''}")
        return ", ".join(bits)

    @cached_property
    def checks(self) -> tuple[tuple[bool, str], ...]:
        """(passed, text) for each of the DESIGN checks summary.json reports."""
        return tuple(checks(self.summary))

    @cached_property
    def rows(self) -> tuple[tuple[str, list[str]], ...]:
        """Per-vehicle figures as (label, one value per vehicle)."""
        return tuple(vehicle_rows(self.summary))


def base_vehicle(vid: Any) -> Any:
    """The vehicle of a path id: sorties are written "vehicle.sortie" ("1.2" is vehicle 1)."""
    if isinstance(vid, str) and "." in vid:
        head = vid.split(".", 1)[0]
        return int(head) if head.isdigit() else head
    return vid


def sortie_of(vid: Any) -> int:
    """The sortie number of a path id ("1.2" is sortie 2; a plain vehicle id, sortie 1)."""
    if isinstance(vid, str) and "." in vid:
        tail = vid.split(".", 1)[1]
        return int(tail) if tail.isdigit() else 1
    return 1


def polygons(geom: BaseGeometry) -> list[Polygon]:
    """The polygons of a geometry, collections and multi-parts flattened."""
    if isinstance(geom, Polygon):
        return [geom]
    return [p for g in getattr(geom, "geoms", ()) for p in polygons(g)]


def _lines(geom: BaseGeometry) -> list[LineString]:
    if isinstance(geom, LineString):
        return [geom] if len(geom.coords) >= 2 else []
    return [p for g in getattr(geom, "geoms", ()) for p in _lines(g)]


# ----------------------------------------------------------------------------- building


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MissionError(
            f"{path}: missing; preview needs an output directory of `swathwing plan`"
        ) from None
    except (OSError, UnicodeDecodeError) as e:
        raise MissionError(f"{path}: cannot read: {e}") from e
    except json.JSONDecodeError as e:
        raise MissionError(f"{path}: not JSON: {e}") from e


def load_scene(out_dir: Path) -> Scene:
    """The scene of an output directory, from its plan.geojson and summary.json."""
    out_dir = Path(out_dir)
    doc = _read_json(out_dir / "plan.geojson")
    info = _read_json(out_dir / "summary.json")
    scene = build_scene(doc, info, out_dir.resolve().name, where=out_dir)
    if (out_dir / "profile.json").is_file():
        scene = replace(scene, profiles=read_profiles(out_dir / "profile.json"))
    return scene


def read_profiles(path: Path) -> tuple[FlightProfile, ...]:
    """The flight profiles of a profile.json (written by `plan` with a DEM)."""
    doc = _read_json(path)
    out = []
    try:
        for v in doc["vehicles"]:
            keys = ("distance_m", "ground_m", "altitude_m")
            arrays = [np.asarray(v[k], dtype=float) for k in keys]
            if len({len(a) for a in arrays}) != 1 or len(arrays[0]) < 2:
                raise ValueError("arrays of different lengths")
            out.append(FlightProfile(v["id"], *arrays))
    except (KeyError, TypeError, ValueError) as e:
        raise MissionError(f"{path}: not a flight profile document ({e})") from None
    return tuple(out)


def build_scene(doc: Any, info: Any, name: str, where: Path | None = None) -> Scene:
    """The scene of a plan.geojson document and its summary.json object (`name` if unnamed)."""
    gj = Path(where or ".") / "plan.geojson"
    if not isinstance(doc, dict) or not isinstance(doc.get("features"), list):
        raise MissionError(f"{gj}: not a GeoJSON FeatureCollection")
    if not isinstance(info, dict):
        raise MissionError(f"{Path(where or '.') / 'summary.json'}: not a JSON object")
    feats: list[tuple[dict, BaseGeometry]] = []
    for k, f in enumerate(doc["features"]):
        try:
            props = f.get("properties") or {}
            feats.append((props, shape(f["geometry"])))
        except (AttributeError, KeyError, TypeError, ValueError, shapely.errors.GEOSException):
            raise MissionError(f"{gj}: feature {k} is not valid") from None
    coords = [shapely.get_coordinates(g) for _, g in feats if not g.is_empty]
    if not coords:
        raise MissionError(f"{gj}: no features to draw")
    ll = np.concatenate(coords)
    frame = LocalFrame.around(ll[:, 0], ll[:, 1])

    fields: list[Polygon] = []
    nofly: list[Polygon] = []
    cells: list[tuple[Polygon, Any]] = []
    lanes: list[LineString] = []
    paths: list[tuple[Any, LineString]] = []
    imaging: list[tuple[Any, tuple[LineString, ...]]] = []
    launches: list[Launch] = []
    title = info.get("field") or info.get("name")
    for props, g in feats:
        role = props.get("role")
        if role == "launch":
            x, y = frame.to_local(np.array([g.x]), np.array([g.y]))
            hd = props.get("heading_deg")
            heading = None if hd is None else math.radians(90.0 - float(hd))
            ident = props.get("id")
            launches.append(
                Launch(
                    float(x[0]),
                    float(y[0]),
                    heading,
                    None if ident is None else str(ident),
                    props.get("vehicle"),
                )
            )
            continue
        local = frame.geometry_to_local(g)
        if role == "field":
            # Pieces cut at the antimeridian join again in local metres.
            fields += polygons(unary_union(polygons(local)))
            title = title or props.get("name")
        elif role == "nofly":
            nofly += polygons(unary_union(polygons(local)))
        elif role == "cell":
            cells += [(p, props.get("vehicle")) for p in polygons(unary_union(polygons(local)))]
        elif role == "lane":
            lanes += _lines(local)
        elif role == "path":
            paths += [(props.get("vehicle"), ln) for ln in _lines(local)]
        elif role == "imaging":
            imaging.append((props.get("vehicle"), tuple(_lines(local))))
    if not fields and cells:
        # A field of several parts may have been left out of plan.geojson: its cells make it.
        fields = polygons(unary_union([c for c, _ in cells]))
    return Scene(
        frame=frame,
        fields=tuple(fields),
        nofly=tuple(nofly),
        cells=tuple(cells),
        lanes=tuple(lanes),
        paths=tuple(paths),
        imaging=tuple(imaging),
        launches=tuple(launches),
        summary=info,
        name=str(title or name),
    )


# ----------------------------------------------------------------------------- figures


def fmt_num(value: Any, digits: int = 0) -> str:
    """A number with thin thousands separators ("12 345.6"), or a dash for None."""
    if value is None:
        return "–"
    return f"{float(value):,.{digits}f}".replace(",", " ")


def vehicle_rows(info: dict) -> list[tuple[str, list[str]]]:
    """Per-vehicle figures as (label, one value per vehicle), as the CLI prints them."""
    vs = info.get("vehicles", [])

    def col(key: str, scale: float = 1.0, digits: int = 0) -> list[str]:
        out = []
        for v in vs:
            x = v.get(key)
            out.append("–" if x is None else fmt_num(float(x) * scale, digits))
        return out

    rows = [
        ("altitude m", col("altitude_m")),
        ("transects", col("transects")),
        ("turns", col("turns")),
        ("path km", col("path_length_m", 1e-3, 2)),
        ("imaging km", col("imaging_length_m", 1e-3, 2)),
        ("flight min", col("flight_time_s", 1 / 60, 1)),
        ("photos", col("photos")),
        ("items", col("items")),
        ("sorties", [str(len(v.get("sorties", [])) or 1) for v in vs]),
    ]
    return rows


def checks(info: dict) -> list[tuple[bool, str]]:
    """(passed, text) for the coverage, no-fly and hole figures of a summary.json."""
    out = []
    cov = info.get("coverage_fraction")
    rest = info.get("coverage_outside_nofly_fraction")
    if rest is not None:
        # the ground under no-fly zones cannot be imaged: the rule holds for the rest
        out.append(
            (
                rest >= COVERAGE_TARGET,
                f"coverage {100 * rest:.2f} % off no-fly (≥ {100 * COVERAGE_TARGET:g} %)",
            )
        )
    elif cov is not None:
        out.append(
            (cov >= COVERAGE_TARGET, f"coverage {100 * cov:.2f} % (≥ {100 * COVERAGE_TARGET:g} %)")
        )
    nofly = info.get("nofly_m")
    if nofly is not None:
        out.append((nofly == 0, f"{nofly:g} m flown in no-fly zones"))
    holes = info.get("hole_imaging_m")
    if holes is not None:
        out.append((holes == 0, f"{holes:g} m imaged over holes"))
    return out

"""Drawings of a plan for a GIS: GeoJSON (RFC 7946) and KML, in lon/lat."""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import shapely
from lxml import etree
from shapely.affinity import translate
from shapely.geometry import (
    LineString,
    MultiLineString,
    MultiPolygon,
    Point,
    Polygon,
    box,
    mapping,
)
from shapely.geometry.base import BaseGeometry
from shapely.geometry.polygon import orient

from geo.frame import LocalFrame
from missions.errors import MissionError

# ----------------------------------------------------------------------------- GeoJSON, KML

_WORLD = box(-180.0, -90.0, 180.0, 90.0)


def _flatten(geom: BaseGeometry) -> list[BaseGeometry]:
    if hasattr(geom, "geoms"):
        return [p for g in geom.geoms for p in _flatten(g)]
    return [] if geom.is_empty else [geom]


def _to_lonlat(frame: LocalFrame, geom: BaseGeometry) -> BaseGeometry:
    """A local geometry in lon/lat, cut at the antimeridian (RFC 7946 section 3.1.9)."""
    g = frame.geometry_to_geo(geom, unwrap=True)
    minx, _, maxx, _ = g.bounds
    if minx >= -180.0 and maxx <= 180.0:
        return g
    # Unwrapped, the geometry is continuous; cut it into the copies of the world it touches
    # and bring each piece back into [-180, 180].
    polygonal = g.geom_type in ("Polygon", "MultiPolygon")
    parts: list[BaseGeometry] = []
    for shift in (-360.0, 0.0, 360.0):
        piece = shapely.intersection(translate(g, xoff=shift), _WORLD)
        # Keep the pieces of g's own dimension (a cut can leave stray points or edges).
        for part in _flatten(piece):
            if part.geom_type == ("Polygon" if polygonal else "LineString"):
                parts.append(part)
    return MultiPolygon(parts) if polygonal else MultiLineString(parts)


def _oriented(geom: BaseGeometry) -> BaseGeometry:
    # RFC 7946: exterior rings counter-clockwise, holes clockwise.
    if isinstance(geom, Polygon):
        return orient(geom, 1.0)
    if isinstance(geom, MultiPolygon):
        return MultiPolygon([orient(p, 1.0) for p in geom.geoms])
    return geom


def _geometry_json(geom: BaseGeometry) -> dict[str, Any]:
    # 8 decimals of a degree is about 1 mm: plenty for a map, and smaller files.
    rounded = shapely.transform(_oriented(geom), lambda c: np.round(c, 8))
    return json.loads(json.dumps(mapping(rounded)))


def _line(points: Any) -> LineString:
    return LineString(np.asarray(points, dtype=float).reshape(-1, 2))


def _plan_features(
    frame: LocalFrame,
    cells: Sequence[BaseGeometry],
    lanes: Sequence[Any],
    vehicles: Sequence[Mapping[str, Any]],
    nofly: Sequence[BaseGeometry],
    field: BaseGeometry | None,
    launches: Sequence[Mapping[str, Any]] = (),
    cell_vehicles: Sequence[Any] = (),
) -> list[tuple[dict[str, Any], BaseGeometry]]:
    """(properties, lon/lat geometry) of every feature of the plan, in drawing order."""
    if cell_vehicles and len(cell_vehicles) != len(cells):
        raise MissionError(f"{len(cell_vehicles)} cell vehicles given for {len(cells)} cells")
    out: list[tuple[dict[str, Any], BaseGeometry]] = []
    if field is not None:
        out.append(({"role": "field"}, _to_lonlat(frame, field)))
    for k, zone in enumerate(nofly):
        out.append(({"role": "nofly", "index": k}, _to_lonlat(frame, zone)))
    for k, cell in enumerate(cells):
        props: dict[str, Any] = {"role": "cell", "index": k}
        if cell_vehicles:
            props["vehicle"] = cell_vehicles[k]
        out.append((props, _to_lonlat(frame, cell)))
    for k, lane in enumerate(lanes):
        out.append(({"role": "lane", "index": k}, _to_lonlat(frame, _line(lane))))
    for v in vehicles:
        vid = v["id"]
        path = np.asarray(v["path"], dtype=float).reshape(-1, 2)
        if len(path) >= 2:
            out.append(({"role": "path", "vehicle": vid}, _to_lonlat(frame, _line(path))))
        segments = [_line(s) for s in v.get("imaging", ())]
        segments = [s for s in segments if len(s.coords) >= 2]
        if segments:
            imaging = _to_lonlat(frame, MultiLineString(segments))
            out.append(({"role": "imaging", "vehicle": vid}, imaging))
    for k, q in enumerate(launches):
        lon, lat = frame.to_geo(np.array([float(q["x"])]), np.array([float(q["y"])]))
        heading = q.get("heading")
        props = {
            "role": "launch",
            "index": k,
            "id": q.get("id"),
            "vehicle": q.get("vehicle"),
            # Degrees clockwise from north, as launch points are given in field files.
            "heading_deg": None
            if heading is None
            else round((90.0 - math.degrees(float(heading))) % 360.0, 3),
        }
        out.append((props, Point(float(lon[0]), float(lat[0]))))
    return out


def plan_geojson(
    frame: LocalFrame,
    *,
    cells: Sequence[BaseGeometry] = (),
    lanes: Sequence[Any] = (),
    vehicles: Sequence[Mapping[str, Any]] = (),
    nofly: Sequence[BaseGeometry] = (),
    field: BaseGeometry | None = None,
    launches: Sequence[Mapping[str, Any]] = (),
    cell_vehicles: Sequence[Any] = (),
) -> dict[str, Any]:
    """The plan as a GeoJSON FeatureCollection in lon/lat; each feature's ``role`` says what it is.

    Inputs are in `frame`'s local metres: shapely polygons for `cells`, `nofly` and `field`,
    ((x, y), (x, y)) segments for `lanes`, per vehicle a dict ``{"id", "path": (k, 2)
    array, "imaging": [segments or (m, 2) arrays]}``, and per launch point a dict ``{"x", "y",
    "heading" (radians CCW from +x, or None), "id", "vehicle"}``. Roles: field, nofly, cell,
    lane (these with an ``index``), path and imaging (with ``vehicle``, the vehicle's id) and
    launch (a Point with ``index``, ``id``, ``vehicle`` and ``heading_deg``, clockwise from
    north). `cell_vehicles`, if given, holds each cell's vehicle id (the cell's ``vehicle``).
    """
    feats = _plan_features(frame, cells, lanes, vehicles, nofly, field, launches, cell_vehicles)
    return _collection(feats)


def feature_collection(
    frame: LocalFrame, feats: Sequence[tuple[Mapping[str, Any], BaseGeometry]]
) -> dict[str, Any]:
    """A GeoJSON FeatureCollection of (properties, local geometry) pairs, in lon/lat as
    `plan_geojson` writes them (cut at the antimeridian, RFC 7946 ring order, about 1 mm)."""
    return _collection([(props, _to_lonlat(frame, geom)) for props, geom in feats])


def _collection(feats: Sequence[tuple[Mapping[str, Any], BaseGeometry]]) -> dict[str, Any]:
    features = [
        {"type": "Feature", "properties": dict(props), "geometry": _geometry_json(geom)}
        for props, geom in feats
    ]
    return {"type": "FeatureCollection", "features": features}


KML_NS = "http://www.opengis.net/kml/2.2"

# Vehicle colours (matplotlib's tab10, RGB) so that a team's paths are told apart at a glance.
_PALETTE = ["1f77b4", "ff7f0e", "2ca02c", "d62728", "9467bd", "8c564b", "e377c2", "17becf"]


def _kml_color(rgb: str, alpha: int = 0xFF) -> str:
    # KML colours are aabbggrr.
    return f"{alpha:02x}{rgb[4:6]}{rgb[2:4]}{rgb[0:2]}"


def _sub(parent: etree._Element, tag: str, text: str | None = None) -> etree._Element:
    el = etree.SubElement(parent, f"{{{KML_NS}}}{tag}")
    if text is not None:
        el.text = text
    return el


def _style(doc: etree._Element, sid: str, line: str, width: float, fill: str | None = None) -> None:
    style = _sub(doc, "Style")
    style.set("id", sid)
    ls = _sub(style, "LineStyle")
    _sub(ls, "color", line)
    _sub(ls, "width", f"{width:g}")
    ps = _sub(style, "PolyStyle")
    if fill is None:
        _sub(ps, "fill", "0")
    else:
        _sub(ps, "color", fill)


def _kml_coords(coords: Iterable[Sequence[float]]) -> str:
    return " ".join(f"{x:.8f},{y:.8f}" for x, y, *_ in coords)


def _kml_geometry(parent: etree._Element, geom: BaseGeometry) -> None:
    if isinstance(geom, Polygon):
        poly = _sub(parent, "Polygon")
        _sub(poly, "tessellate", "1")
        rings = [("outerBoundaryIs", geom.exterior)]
        rings += [("innerBoundaryIs", r) for r in geom.interiors]
        for tag, ring in rings:
            lr = _sub(_sub(poly, tag), "LinearRing")
            _sub(lr, "coordinates", _kml_coords(ring.coords))
    elif isinstance(geom, LineString):
        ls = _sub(parent, "LineString")
        _sub(ls, "tessellate", "1")
        _sub(ls, "coordinates", _kml_coords(geom.coords))
    elif isinstance(geom, Point):
        _sub(_sub(parent, "Point"), "coordinates", _kml_coords(geom.coords))
    elif hasattr(geom, "geoms"):
        multi = _sub(parent, "MultiGeometry")
        for g in geom.geoms:
            _kml_geometry(multi, g)


def plan_kml(
    frame: LocalFrame,
    *,
    cells: Sequence[BaseGeometry] = (),
    lanes: Sequence[Any] = (),
    vehicles: Sequence[Mapping[str, Any]] = (),
    nofly: Sequence[BaseGeometry] = (),
    field: BaseGeometry | None = None,
    launches: Sequence[Mapping[str, Any]] = (),
    cell_vehicles: Sequence[Any] = (),
) -> str:
    """The plan_geojson content as KML 2.2 for Google Earth, styled by role and vehicle."""
    features = _plan_features(frame, cells, lanes, vehicles, nofly, field, launches, cell_vehicles)
    kml = etree.Element(f"{{{KML_NS}}}kml", nsmap={None: KML_NS})
    doc = _sub(kml, "Document")
    _sub(doc, "name", "swathwing plan")
    _style(doc, "field", _kml_color("ffff00"), 3)
    _style(doc, "nofly", _kml_color("ff0000"), 2, fill=_kml_color("ff0000", 0x66))
    _style(doc, "cell", _kml_color("ffffff", 0xB0), 1)
    _style(doc, "lane", _kml_color("c0c0c0", 0x80), 1)
    _style(doc, "launch", _kml_color("000000"), 2)
    # Path colours follow the flown paths only, so that cells and launches do not shift them.
    vehicle_ids = list(
        dict.fromkeys(p["vehicle"] for p, _ in features if p["role"] in ("path", "imaging"))
    )
    style_of = {}
    for k, vid in enumerate(vehicle_ids):
        rgb = _PALETTE[k % len(_PALETTE)]
        _style(doc, f"path-{k}", _kml_color(rgb, 0xC0), 2)
        _style(doc, f"imaging-{k}", _kml_color(rgb), 5)
        style_of[vid] = k
    folders: dict[str, etree._Element] = {}
    titles = {
        "field": "Field",
        "nofly": "No-fly zones",
        "cell": "Cells",
        "lane": "Lanes",
        "path": "Flight paths",
        "imaging": "Imaging legs",
        "launch": "Launch points",
    }
    for props, geom in features:
        role = props["role"]
        if role not in folders:
            folders[role] = _sub(doc, "Folder")
            _sub(folders[role], "name", titles[role])
        mark = _sub(folders[role], "Placemark")
        if role in ("path", "imaging"):
            _sub(mark, "name", f"vehicle {props['vehicle']} {role}")
            _sub(mark, "styleUrl", f"#{role}-{style_of[props['vehicle']]}")
        elif role == "launch":
            _sub(mark, "name", f"launch {props['id'] or props['index']}")
            _sub(mark, "styleUrl", "#launch")
        else:
            _sub(mark, "name", f"{role} {props['index']}" if "index" in props else role)
            _sub(mark, "styleUrl", f"#{role}")
        data = _sub(mark, "ExtendedData")
        for key, value in props.items():
            d = _sub(data, "Data")
            d.set("name", key)
            _sub(d, "value", "" if value is None else str(value))
        _kml_geometry(mark, geom)
    return etree.tostring(kml, xml_declaration=True, encoding="UTF-8", pretty_print=True).decode(
        "utf-8"
    )

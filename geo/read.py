"""Read fields, no-fly zones, launch points and drawn team cells from GeoJSON, KML,
QGroundControl .plan and WKT."""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.polygon import orient

from geo.errors import InputError
from geo.frame import LocalFrame, unwrap_longitudes
from geo.job import Area, Job, Launch, LocalJob, LocalLaunch
from geo.validate import (
    MAX_EXTENT_M,
    check_coordinate,
    check_polygon,
    check_ring_simple,
    clean_ring,
    team_cells,
    union_pieces,
)

ROLES = ("field", "nofly", "launch", "cell")
SUFFIXES = {
    ".geojson": "geojson",
    ".json": "geojson",
    ".kml": "kml",
    ".plan": "plan",
    ".wkt": "wkt",
}


@dataclass
class _RawArea:
    name: str
    role: str
    where: str
    rings: list  # [exterior, hole, ...], each a sequence of (lon, lat)
    properties: dict = field(default_factory=dict)
    feature: str = ""  # where its whole feature came from (one MultiPolygon's parts share it)


@dataclass
class _Raw:
    areas: list[_RawArea] = field(default_factory=list)
    launches: list[Launch] = field(default_factory=list)


def _role(value: object, where: str, default: str) -> str:
    if value is None:
        return default
    role = str(value).strip().lower().replace("-", "").replace("_", "").replace(" ", "")
    if role == "nfz":
        role = "nofly"
    if role not in ROLES:
        raise InputError(f"{where}: unknown role '{value}' (expected one of {', '.join(ROLES)})")
    return role


def _launch(lon: object, lat: object, heading: object, ident: object, where: str) -> Launch:
    try:
        x, y = float(lon), float(lat)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"{where}: coordinates must be numbers") from None
    check_coordinate(x, y, where)
    hd = None
    if heading is not None:
        try:
            hd = float(heading)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise InputError(f"{where}: heading_deg '{heading}' is not a number") from None
        if not math.isfinite(hd):
            raise InputError(f"{where}: heading_deg is not finite")
    return Launch(x, y, hd, None if ident is None else str(ident), where)


# --- GeoJSON -----------------------------------------------------------------------------


def _geojson(path: Path, raw: _Raw) -> None:
    try:
        doc = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: not valid JSON ({e})") from None
    if not isinstance(doc, dict) or "type" not in doc:
        raise InputError(f"{path}: not a GeoJSON object (no 'type')")
    if doc["type"] == "FeatureCollection":
        feats = doc.get("features")
        if not isinstance(feats, list):
            raise InputError(f"{path}: FeatureCollection without a 'features' list")
    elif doc["type"] == "Feature":
        feats = [doc]
    else:
        feats = [{"type": "Feature", "properties": {}, "geometry": doc}]
    for i, ft in enumerate(feats):
        props = (ft.get("properties") or {}) if isinstance(ft, dict) else {}
        name = str(props.get("name") or props.get("id") or f"{path.stem} #{i}")
        where = f"{path}: feature {i} '{name}'"
        geom = ft.get("geometry") if isinstance(ft, dict) else None
        if not isinstance(geom, dict):
            raise InputError(f"{where}: has no geometry")
        _geojson_geometry(geom, props, name, where, raw)


def _geojson_geometry(geom: dict, props: dict, name: str, where: str, raw: _Raw) -> None:
    kind, coords = geom.get("type"), geom.get("coordinates")
    if kind == "GeometryCollection":
        for k, g in enumerate(geom.get("geometries") or []):
            _geojson_geometry(g, props, f"{name} #{k}", f"{where}, geometry {k}", raw)
        return
    if kind == "Point":
        if _role(props.get("role"), where, "launch") != "launch":
            raise InputError(f"{where}: a Point can only be a launch point")
        if not isinstance(coords, list) or len(coords) < 2:
            raise InputError(f"{where}: a Point needs [lon, lat]")
        raw.launches.append(
            _launch(coords[0], coords[1], props.get("heading_deg"), props.get("id"), where)
        )
        return
    polys: object  # the file's coordinates, checked below
    if kind == "Polygon":
        polys = [coords]
    elif kind == "MultiPolygon":
        polys = coords
    else:
        raise InputError(f"{where}: geometry type '{kind}' is not supported (Polygon, Point)")
    role = _role(props.get("role"), where, "field")
    if role == "launch":
        raise InputError(f"{where}: role 'launch' needs a Point geometry")
    if not isinstance(polys, list) or not polys:
        raise InputError(f"{where}: empty {kind}")
    for k, rings in enumerate(polys):
        if not isinstance(rings, list) or not rings:
            raise InputError(f"{where}: empty polygon")
        sub = f"{where}, polygon {k}" if kind == "MultiPolygon" else where
        nm = f"{name} #{k}" if kind == "MultiPolygon" else name
        raw.areas.append(_RawArea(nm, role, sub, rings, dict(props), where))


# --- KML ---------------------------------------------------------------------------------


def _kml_coords(text: str | None, where: str) -> list:
    out = []
    for tok in (text or "").split():
        parts = tok.split(",")
        if len(parts) < 2:
            raise InputError(f"{where}: malformed KML coordinate '{tok}'")
        out.append(parts[:2])
    return out


def _kml(path: Path, raw: _Raw) -> None:
    from lxml import etree

    try:
        tree = etree.parse(str(path), etree.XMLParser(resolve_entities=False, no_network=True))
    except etree.XMLSyntaxError as e:
        raise InputError(f"{path}: not valid KML/XML ({e})") from None

    def q(node, expr: str):
        return node.xpath(expr)

    marks = q(tree, "//*[local-name()='Placemark']")
    for i, pm in enumerate(marks):
        names = q(pm, "./*[local-name()='name']/text()")
        name = names[0].strip() if names else f"{path.stem} #{i}"
        where = f"{path}: placemark {i} '{name}'"

        def data(key: str, pm=pm) -> list:
            return q(
                pm,
                f".//*[local-name()='Data'][@name='{key}']/*[local-name()='value']/text()"
                f" | .//*[local-name()='SimpleData'][@name='{key}']/text()",
            )

        role_vals = data("role")
        explicit = role_vals[0] if role_vals else None
        if explicit is None:
            low = name.lower().replace("-", "").replace(" ", "")
            explicit = next((r for r in ROLES if low.startswith(r)), None)
        heading, vehicle = data("heading_deg"), data("vehicle")
        props = {"name": name} | ({"vehicle": vehicle[0]} if vehicle else {})
        for k, poly in enumerate(q(pm, ".//*[local-name()='Polygon']")):
            sub = f"{where}, polygon {k}"
            role = _role(explicit, sub, "field")
            if role == "launch":
                raise InputError(f"{sub}: role 'launch' needs a Point")
            outer = q(poly, "./*[local-name()='outerBoundaryIs']//*[local-name()='coordinates']")
            inner = q(poly, "./*[local-name()='innerBoundaryIs']//*[local-name()='coordinates']")
            if not outer:
                raise InputError(f"{sub}: Polygon without outerBoundaryIs")
            rings = [_kml_coords(outer[0].text, sub)] + [_kml_coords(r.text, sub) for r in inner]
            raw.areas.append(_RawArea(name, role, sub, rings, props, where))
        for k, pt in enumerate(q(pm, ".//*[local-name()='Point']/*[local-name()='coordinates']")):
            sub = f"{where}, point {k}"
            if _role(explicit, sub, "launch") != "launch":
                raise InputError(f"{sub}: a Point can only be a launch point")
            c = _kml_coords(pt.text, sub)
            if len(c) != 1:
                raise InputError(f"{sub}: a Point needs exactly one coordinate")
            raw.launches.append(
                _launch(c[0][0], c[0][1], heading[0] if heading else None, name, sub)
            )


# --- QGroundControl .plan -----------------------------------------------------------------


def _circle_ring(lat: float, lon: float, radius: float) -> list:
    import pyproj

    az = np.linspace(0.0, 360.0, 64, endpoint=False)
    lons, lats, _ = pyproj.Geod(ellps="WGS84").fwd(
        np.full(64, lon), np.full(64, lat), az, np.full(64, radius)
    )
    return list(zip(lons[::-1], lats[::-1], strict=True))


def _plan(path: Path, raw: _Raw) -> None:
    try:
        doc = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: not valid JSON ({e})") from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise InputError(f"{path}: not a QGroundControl plan (fileType is not 'Plan')")
    mission = doc.get("mission") or {}
    for i, item in enumerate(mission.get("items") or []):
        if item.get("type") == "ComplexItem" and item.get("complexItemType") == "survey":
            where = f"{path}: mission item {i} (survey)"
            poly = item.get("polygon") or []
            ring = [(p[1], p[0]) for p in poly if isinstance(p, list) and len(p) >= 2]
            raw.areas.append(_RawArea(f"{path.stem} survey {i}", "field", where, [ring], {}))
    fence = doc.get("geoFence") or {}
    for i, fp in enumerate(fence.get("polygons") or []):
        if fp.get("inclusion", True) is False:
            where = f"{path}: geofence polygon {i}"
            ring = [(p[1], p[0]) for p in fp.get("polygon") or []]
            raw.areas.append(_RawArea(f"no-fly {i}", "nofly", where, [ring], {}))
    for i, fc in enumerate(fence.get("circles") or []):
        if fc.get("inclusion", True) is False:
            where = f"{path}: geofence circle {i}"
            c = fc.get("circle") or {}
            center, radius = c.get("center"), c.get("radius") or 0
            if not (isinstance(center, list) and len(center) >= 2 and radius > 0):
                raise InputError(f"{where}: needs a center [lat, lon] and a positive radius")
            ring = _circle_ring(float(center[0]), float(center[1]), float(radius))
            raw.areas.append(_RawArea(f"no-fly circle {i}", "nofly", where, [ring], {}))
    home = mission.get("plannedHomePosition")
    if isinstance(home, list) and len(home) >= 2:
        raw.launches.append(_launch(home[1], home[0], None, "home", f"{path}: plannedHomePosition"))


# --- WKT ---------------------------------------------------------------------------------


def _wkt(path: Path, raw: _Raw) -> None:
    import shapely.wkt
    from shapely.errors import GEOSException

    text = path.read_text().strip()
    chunks = [c for c in text.splitlines() if c.strip()] if text else []
    if not chunks:
        raise InputError(f"{path}: empty WKT file")
    try:
        geoms = [shapely.wkt.loads(text)]
    except (GEOSException, ValueError):
        geoms = []
        for n, line in enumerate(chunks):
            try:
                geoms.append(shapely.wkt.loads(line))
            except (GEOSException, ValueError):
                raise InputError(f"{path}, line {n + 1}: not valid WKT") from None
    k = 0
    for g in geoms:
        parts = getattr(g, "geoms", [g])
        for p in parts:
            where = f"{path}: geometry {k}"
            if p.geom_type != "Polygon":
                raise InputError(f"{where}: {p.geom_type} is not supported (POLYGON, MULTIPOLYGON)")
            if p.is_empty:
                raise InputError(f"{where}: empty polygon")
            rings = [list(p.exterior.coords)] + [list(r.coords) for r in p.interiors]
            raw.areas.append(_RawArea(f"{path.stem} #{k}", "field", where, rings, {}))
            k += 1


READERS = {"geojson": _geojson, "kml": _kml, "plan": _plan, "wkt": _wkt}


def read_job(paths: Sequence[str | Path]) -> Job:
    """Read and validate the input files of one job (geographic coordinates)."""
    raw = _Raw()
    if not paths:
        raise InputError("no input file given")
    for p in paths:
        path = Path(p)
        kind = SUFFIXES.get(path.suffix.lower())
        if kind is None:
            raise InputError(
                f"{path}: unknown file type '{path.suffix or '(none)'}' "
                f"(expected {', '.join(sorted(SUFFIXES))})"
            )
        if not path.is_file():
            raise InputError(f"{path}: no such file")
        READERS[kind](path, raw)
    if not any(a.role == "field" for a in raw.areas):
        raise InputError(f"{', '.join(map(str, paths))}: no field polygon found")
    areas = _clean_areas(raw.areas)
    fields = tuple(a for a, r in zip(areas, raw.areas, strict=True) if r.role == "field")
    nofly = tuple(a for a, r in zip(areas, raw.areas, strict=True) if r.role == "nofly")
    cells = tuple(a for a, r in zip(areas, raw.areas, strict=True) if r.role == "cell")
    ref = float(fields[0].polygon.exterior.coords[0][0])
    launches = tuple(
        Launch(
            float(unwrap_longitudes(np.array([q.lon]), ref)[0]), q.lat, q.heading_deg, q.id, q.where
        )
        for q in raw.launches
    )
    return Job(fields, nofly, launches, cells)


def _clean_areas(raws: Iterable[_RawArea]) -> list[Area]:
    raws = list(raws)
    ref = None
    out = []
    for r in raws:
        rings = []
        for k, ring in enumerate(r.rings):
            label = r.where if k == 0 else f"{r.where}, hole {k}"
            lonlat, idx = clean_ring(ring, label)
            if ref is None:
                ref = float(lonlat[0, 0])
            lonlat[:, 0] = unwrap_longitudes(lonlat[:, 0], ref)
            rings.append((lonlat, idx))
        poly = Polygon(rings[0][0], [h[0] for h in rings[1:]])
        out.append(
            Area(r.name, poly, r.where, dict(r.properties), tuple(i for _, i in rings), r.feature)
        )
    return out


def job_frame(job: Job) -> LocalFrame:
    """The job's local frame, centred on its fields."""
    xs = np.concatenate([np.asarray(a.polygon.exterior.coords)[:, 0] for a in job.fields])
    ys = np.concatenate([np.asarray(a.polygon.exterior.coords)[:, 1] for a in job.fields])
    return LocalFrame.around(xs, ys)


def _local_polygon(area: Area, frame: LocalFrame) -> Polygon:
    rings_xy = []
    rings = [area.polygon.exterior, *area.polygon.interiors]
    for k, (ring, idx) in enumerate(zip(rings, area.vertex_indices, strict=True)):
        label = area.where if k == 0 else f"{area.where}, hole {k}"
        lonlat = np.asarray(ring.coords)[:-1]
        x, y = frame.to_local(lonlat[:, 0], lonlat[:, 1])
        xy = np.column_stack((x, y))
        check_ring_simple(xy, idx, label, frame.to_geo)
        rings_xy.append(xy)
    exterior = orient(Polygon(rings_xy[0]), 1.0)
    holes = [Polygon(h) for h in rings_xy[1:]]
    poly = check_polygon(exterior, holes, area.where)
    return orient(poly, 1.0)


def localize(job: Job, frame: LocalFrame | None = None) -> LocalJob:
    """The job in its local frame, every polygon checked in metres."""
    frame = frame or job_frame(job)
    fields = tuple(_local_polygon(a, frame) for a in job.fields)
    for j in range(len(fields)):
        for i in range(j):
            shared = fields[i].intersection(fields[j]).area
            if shared > 1e-6 * min(fields[i].area, fields[j].area):
                here, there = job.fields[j].where, job.fields[i].where
                path = here.split(": ")[0] + ": "
                raise InputError(
                    f"{here}: overlaps {there.removeprefix(path)} by "
                    f"{shared / 1e4:.2f} ha (its lanes would image that ground twice): merge "
                    "them into one field, or draw them apart"
                )
    nofly = tuple(_local_polygon(a, frame) for a in job.nofly)
    everything = [*fields, *nofly]
    minx = min(p.bounds[0] for p in everything)
    miny = min(p.bounds[1] for p in everything)
    maxx = max(p.bounds[2] for p in everything)
    maxy = max(p.bounds[3] for p in everything)
    span = math.hypot(maxx - minx, maxy - miny)
    if span > MAX_EXTENT_M:
        raise InputError(
            f"the job's fields and no-fly zones span {span / 1000:.1f} km, more than "
            f"{MAX_EXTENT_M / 1000:g} km: swathwing's local plane assumes smaller jobs; split it"
        )
    launches = []
    for q in job.launches:
        x, y = frame.to_local(np.array([q.lon]), np.array([q.lat]))
        if math.hypot(float(x[0]), float(y[0])) > MAX_EXTENT_M:
            raise InputError(f"{q.where}: launch point is more than 50 km from the field")
        heading = None if q.heading_deg is None else math.radians(90.0 - q.heading_deg)
        launches.append(LocalLaunch(float(x[0]), float(y[0]), heading, q.id))
    props = tuple(a.properties for a in job.fields)
    cells: tuple[Polygon | MultiPolygon, ...] = ()
    pins: tuple[int, ...] = ()
    cell_names: tuple[str, ...] = ()
    if job.cells:
        # the polygons of one feature (a MultiPolygon) are one cell
        groups: dict[str, list[Area]] = {}
        for a in job.cells:
            groups.setdefault(a.feature or a.where, []).append(a)
        heads = [g[0] for g in groups.values()]
        drawn = [union_pieces([_local_polygon(a, frame) for a in g]) for g in groups.values()]
        wheres = [a.feature or a.where for a in heads]
        names = [a.name for a in job.fields]
        cells = team_cells(fields, drawn, wheres, frame.to_geo, names)
        pins = cell_vehicles(heads)
        cell_names = tuple(str(a.properties.get("name") or a.name) for a in heads)
    return LocalJob(
        frame,
        fields,
        tuple(a.name for a in job.fields),
        props,
        nofly,
        tuple(launches),
        cells,
        cell_names,
        pins,
    )


def cell_vehicles(cells: Sequence[Area]) -> tuple[int, ...]:
    """The vehicle (from 1) each drawn cell is for, from its "vehicle" property: all cells say,
    each a different vehicle of 1..len(cells), or none does (empty)."""
    given = [a.properties.get("vehicle") for a in cells]
    if all(v is None for v in given):
        return ()
    out = []
    for a, v in zip(cells, given, strict=True):
        if v is None:
            raise InputError(
                f"{a.where}: has no 'vehicle' property while other cells have one (give all "
                "cells a vehicle, or none)"
            )
        try:
            x = float(str(v).strip())
        except ValueError:
            x = math.nan
        if not x.is_integer():
            raise InputError(f"{a.where}: vehicle '{v}' is not a whole number")
        k = int(x)
        if not 1 <= k <= len(cells):
            raise InputError(
                f"{a.where}: vehicle {k} is not one of 1..{len(cells)} (one per drawn cell)"
            )
        if k in out:
            raise InputError(f"{a.where}: vehicle {k} is given to two cells")
        out.append(k)
    return tuple(out)


def load(paths: Sequence[str | Path]) -> LocalJob:
    """Read, validate and project a job's files."""
    return localize(read_job(paths))

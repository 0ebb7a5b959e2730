"""Mission files checked with the tools operators use: MAVSDK, pymavlink, GeoJSON and KML readers."""

from __future__ import annotations

import json
import math
import os
import stat
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest
from lxml import etree
from mavsdk.plugins.mission_raw import MissionRaw
from pymavlink import mavwp
from shapely.geometry import Polygon, box, shape

from geo.frame import LocalFrame
from missions.errors import MissionError
from missions.files.atomic import OutputDir, write_text_atomic
from missions.files.drawing import KML_NS, plan_geojson, plan_kml
from missions.files.mission import (
    plan_json,
    plan_text,
    read_plan_items,
    read_waypoints,
    waypoints_text,
    write_plan,
    write_waypoints,
)
from missions.item import (
    DO_CHANGE_SPEED,
    DO_LAND_START,
    DO_SET_CAM_TRIGG_DIST,
    FRAME_MISSION,
    NAV_LAND,
    NAV_LOITER_TO_ALT,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    MissionItem,
)

NAN = math.nan
HOME = (47.397742, 8.545594, 488.0)
MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002


def _survey(lat0: float, lon0: float) -> list[MissionItem]:
    """A hand-built fixed-wing survey: takeoff, speed, two imaging legs, landing sequence."""

    def at(dn: float, de: float) -> tuple[float, float]:
        # Small offsets in metres; longitudes deliberately not wrapped here.
        lat = lat0 + dn / 111_320.0
        lon = lon0 + de / (111_320.0 * math.cos(math.radians(lat0)))
        return lat, lon

    def wp(dn: float, de: float, alt: float = 80.0) -> MissionItem:
        lat, lon = at(dn, de)
        return MissionItem(NAV_WAYPOINT, (0.0, 0.0, 0.0, NAN), lat, lon, alt)

    def cam(dist: float) -> MissionItem:
        return MissionItem(
            DO_SET_CAM_TRIGG_DIST, (dist, 0.0, 1.0 if dist else 0.0, 0.0), frame=FRAME_MISSION
        )

    loiter_lat, loiter_lon = at(-300.0, -250.0)
    land_lat, land_lon = at(0.0, 0.0)
    return [
        MissionItem(NAV_TAKEOFF, (15.0, 0.0, 0.0, NAN), *at(150.0, 0.0), 40.0),
        MissionItem(DO_CHANGE_SPEED, (0.0, 18.0, -1.0, 0.0), frame=FRAME_MISSION),
        wp(300.0, -30.0),
        wp(300.0, 0.0),
        cam(12.34567),
        wp(300.0, 500.0),
        wp(300.0, 540.0),
        cam(0.0),
        wp(340.0, 560.0),
        wp(380.0, 540.0),
        wp(380.0, 500.0),
        cam(12.34567),
        wp(380.0, 0.0),
        wp(380.0, -40.0),
        cam(0.0),
        MissionItem(DO_LAND_START, frame=FRAME_MISSION),
        MissionItem(NAV_LOITER_TO_ALT, (1.0, 80.0, 0.0, 0.0), loiter_lat, loiter_lon, 30.0),
        MissionItem(NAV_LAND, (0.0, 0.0, 0.0, NAN), land_lat, land_lon, 0.0),
    ]


NOFLY = [[(47.401, 8.552), (47.402, 8.552), (47.402, 8.554), (47.401, 8.554), (47.401, 8.552)]]

# (name, items, home, no-fly rings): every file we write in these tests.
CASES = [
    ("zurich", _survey(47.397742, 8.545594), HOME, NOFLY),
    ("southern", _survey(-35.363262, 149.165237), (-35.363262, 149.165237, 584.0), []),
    # Centred on the antimeridian; the builder's longitudes run past 180 and must come back.
    ("antimeridian", _survey(-16.5, 179.9985), (-16.5, 179.9985, 10.0), []),
    ("many-items", _survey(47.397742, 8.545594) * 30, HOME, NOFLY),
]
CASE_IDS = [c[0] for c in CASES]


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


def _same_item(a: MissionItem, b: MissionItem) -> bool:
    fa = a.params + (a.lat, a.lon, a.alt)
    fb = b.params + (b.lat, b.lon, b.alt)
    return (a.command, a.frame, a.autocontinue) == (b.command, b.frame, b.autocontinue) and all(
        _same(x, y) for x, y in zip(fa, fb, strict=True)
    )


def _wrapped(lon: float) -> float:
    return lon if -180.0 <= lon <= 180.0 else (lon + 180.0) % 360.0 - 180.0


def _expected(items: Sequence[MissionItem]) -> list[MissionItem]:
    """What a file should hold for these items: longitudes back in [-180, 180]."""
    return [
        MissionItem(i.command, i.params, i.lat, _wrapped(i.lon), i.alt, i.frame, i.autocontinue)
        for i in items
    ]


def _deg_e7(value: float) -> int:
    # std::round: half away from zero, as MAVSDK converts .plan coordinates.
    return int(math.copysign(math.floor(abs(value) * 1e7 + 0.5), value))


def _f32(value: float) -> float:
    return float(np.float32(value))


# ----------------------------------------------------------------------------- MAVSDK


@pytest.mark.parametrize(("name", "items", "home", "nofly"), CASES, ids=CASE_IDS)
def test_mavsdk_imports_every_plan(
    tmp_path: Path, mission_raw: MissionRaw, name: str, items, home, nofly
) -> None:
    path = tmp_path / f"{name}.plan"
    write_plan(path, items, home=home, cruise_speed=18.0, nofly_polygons=nofly)
    imported = mission_raw.import_qgroundcontrol_mission(str(path))

    ours = _expected(items)
    got = imported.mission_items
    assert len(got) == len(ours)
    for k, (g, o) in enumerate(zip(got, ours, strict=True)):
        assert g.seq == k
        assert (g.command, g.frame, g.autocontinue) == (o.command, o.frame, int(o.autocontinue))
        for theirs, mine in zip((g.param1, g.param2, g.param3, g.param4), o.params, strict=True):
            assert _same(theirs, _f32(mine)), (k, theirs, mine)
        if o.frame == FRAME_MISSION:
            assert (g.x, g.y) == (int(o.lat), int(o.lon))
        else:
            assert (g.x, g.y) == (_deg_e7(o.lat), _deg_e7(o.lon)), k
            assert -1_800_000_000 <= g.y <= 1_800_000_000
        assert _same(g.z, _f32(o.alt))

    fence = imported.geofence_items
    assert len(fence) == sum(len(r) - 1 for r in nofly)  # closed rings: last vertex repeated
    for g in fence:
        assert g.command == MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
        assert g.param1 == 4
    if nofly:
        assert (fence[0].x, fence[0].y) == (_deg_e7(nofly[0][0][0]), _deg_e7(nofly[0][0][1]))
    assert imported.rally_items == []


# ----------------------------------------------------------------------------- pymavlink


@pytest.mark.parametrize(("name", "items", "home", "nofly"), CASES, ids=CASE_IDS)
def test_pymavlink_loads_every_waypoints_file(tmp_path: Path, name: str, items, home, nofly):
    path = tmp_path / f"{name}.waypoints"
    write_waypoints(path, items, home)
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == len(items) + 1

    w0 = loader.wp(0)
    assert (w0.seq, w0.current, w0.frame, w0.command) == (0, 1, 0, NAV_WAYPOINT)
    assert (w0.x, w0.y, w0.z) == home
    for k, o in enumerate(_expected(items), start=1):
        w = loader.wp(k)
        assert (w.seq, w.current, w.frame, w.command) == (k, 0, o.frame, o.command)
        assert w.autocontinue == int(o.autocontinue)
        theirs = (w.param1, w.param2, w.param3, w.param4, w.x, w.y, w.z)
        mine = o.params + (o.lat, o.lon, o.alt)
        assert all(_same(a, b) for a, b in zip(theirs, mine, strict=True)), k


def test_waypoints_layout() -> None:
    items = CASES[0][1]
    lines = waypoints_text(items, HOME).splitlines()
    assert lines[0] == "QGC WPL 110"
    assert len(lines) == len(items) + 2
    for line in lines[1:]:
        fields = line.split("\t")
        assert len(fields) == 12
        for coord in fields[8:10]:
            assert len(coord.split(".")[1]) >= 8, coord  # more than pymavlink's 6 decimals
            assert "e" not in coord.lower()
    assert lines[1].split("\t")[:4] == ["0", "1", "0", "16"]


# ----------------------------------------------------------------------------- round trips, NaN


@pytest.mark.parametrize(("name", "items", "home", "nofly"), CASES, ids=CASE_IDS)
def test_plan_round_trip(tmp_path: Path, name: str, items, home, nofly) -> None:
    path = tmp_path / f"{name}.plan"
    write_plan(path, items, home=home, cruise_speed=17.5, hover_speed=4.0, nofly_polygons=nofly)
    back, doc = read_plan_items(path)
    ours = _expected(items)
    assert len(back) == len(ours)
    assert all(_same_item(a, b) for a, b in zip(back, ours, strict=True))
    assert doc["mission"]["plannedHomePosition"] == list(home)
    assert doc["mission"]["cruiseSpeed"] == 17.5
    for item in back:
        assert -180.0 <= item.lon <= 180.0


@pytest.mark.parametrize(("name", "items", "home", "nofly"), CASES, ids=CASE_IDS)
def test_waypoints_round_trip(tmp_path: Path, name: str, items, home, nofly) -> None:
    path = tmp_path / f"{name}.waypoints"
    write_waypoints(path, items, home)
    back, back_home = read_waypoints(path)
    assert back_home == home
    ours = _expected(items)
    assert len(back) == len(ours)
    assert all(_same_item(a, b) for a, b in zip(back, ours, strict=True))


def test_plan_structure_follows_qgc() -> None:
    items = CASES[0][1]
    doc = plan_json(items, home=HOME, cruise_speed=18.0, nofly_polygons=NOFLY)
    assert (doc["fileType"], doc["version"], doc["groundStation"]) == ("Plan", 1, "swathwing")
    m = doc["mission"]
    assert (m["version"], m["firmwareType"], m["vehicleType"]) == (2, 12, 1)
    assert (m["cruiseSpeed"], m["hoverSpeed"], m["globalPlanAltitudeMode"]) == (18.0, 5.0, 1)
    assert m["plannedHomePosition"] == list(HOME)
    assert [it["doJumpId"] for it in m["items"]] == list(range(1, len(items) + 1))
    for it, item in zip(m["items"], items, strict=True):
        assert it["type"] == "SimpleItem"
        assert len(it["params"]) == 7
        if item.frame == FRAME_MISSION:
            assert "AltitudeMode" not in it
        else:
            assert (it["AltitudeMode"], it["AMSLAltAboveTerrain"]) == (1, None)
            assert it["Altitude"] == item.alt
    fence = doc["geoFence"]
    assert (fence["version"], fence["circles"]) == (2, [])
    assert fence["polygons"] == [
        {"inclusion": False, "polygon": [list(p) for p in NOFLY[0][:-1]], "version": 1}
    ]
    assert doc["rallyPoints"] == {"points": [], "version": 2}


def test_nan_is_written_as_null_and_read_back_as_nan(tmp_path: Path) -> None:
    item = MissionItem(NAV_WAYPOINT, (0.0, NAN, 0.0, NAN), 47.1, 8.2, NAN)
    text = plan_text([item], home=HOME, cruise_speed=15.0)
    assert "NaN" not in text  # not JSON; QGC writes null
    it = json.loads(text)["mission"]["items"][0]
    assert it["params"] == [0.0, None, 0.0, None, 47.1, 8.2, None]
    assert it["Altitude"] is None
    path = tmp_path / "nan.plan"
    path.write_text(text)
    (back,), _ = read_plan_items(path)
    assert _same_item(back, item)
    wpath = tmp_path / "nan.waypoints"
    write_waypoints(wpath, [item], HOME)
    (wback,), _ = read_waypoints(wpath)
    assert _same_item(wback, item)


def test_values_a_file_cannot_hold_are_refused() -> None:
    with pytest.raises(MissionError, match="infinite"):
        plan_json(
            [MissionItem(NAV_WAYPOINT, (math.inf, 0, 0, 0), 1.0, 2.0, 3.0)],
            home=HOME,
            cruise_speed=15.0,
        )
    with pytest.raises(MissionError, match="latitude"):
        plan_json([MissionItem(NAV_WAYPOINT, lat=91.0, lon=0.0)], home=HOME, cruise_speed=15.0)
    with pytest.raises(MissionError, match="no-fly zone 0"):
        plan_json(CASES[0][1], home=HOME, cruise_speed=15.0, nofly_polygons=[[(1, 2), (1, 3)]])
    with pytest.raises(MissionError, match="at least one"):
        plan_json([], home=HOME, cruise_speed=15.0)
    with pytest.raises(MissionError, match="cruise speed"):
        plan_json(CASES[0][1], home=HOME, cruise_speed=0.0)


def test_reader_takes_the_items_of_a_qgc_survey(tmp_path: Path) -> None:
    # The shape QGC saves a survey in: explicit items inside TransectStyleComplexItem.
    wp = {"autoContinue": True, "command": 16, "doJumpId": 2, "frame": 3, "type": "SimpleItem"}
    survey = {
        "type": "ComplexItem",
        "complexItemType": "survey",
        "version": 5,
        "TransectStyleComplexItem": {
            "Items": [
                {**wp, "params": [0, 0, 0, None, 47.1, 8.1, 50]},
                {**wp, "params": [0, 0, 0, None, 47.2, 8.2, 50]},
            ]
        },
    }
    doc = plan_json(CASES[0][1][:1], home=HOME, cruise_speed=15.0)
    doc["mission"]["items"].append(survey)
    path = tmp_path / "survey.plan"
    path.write_text(json.dumps(doc))
    items, _ = read_plan_items(path)
    assert [(i.command, i.lat, i.lon) for i in items[1:]] == [(16, 47.1, 8.1), (16, 47.2, 8.2)]


def test_antimeridian_longitudes_stay_in_range(tmp_path: Path) -> None:
    items = [
        MissionItem(NAV_WAYPOINT, lat=-16.5, lon=179.99999, alt=80.0),
        MissionItem(NAV_WAYPOINT, lat=-16.5, lon=180.00002, alt=80.0),  # unwrapped past 180
        MissionItem(NAV_WAYPOINT, lat=-16.5, lon=-180.0, alt=80.0),
        MissionItem(NAV_WAYPOINT, lat=-16.5, lon=-539.99998, alt=80.0),
    ]
    path = tmp_path / "am.plan"
    write_plan(path, items, home=(-16.5, 180.5, 0.0), cruise_speed=15.0)
    back, doc = read_plan_items(path)
    lons = [i.lon for i in back]
    assert lons[0] == 179.99999 and lons[2] == -180.0
    assert lons[1] == pytest.approx(-179.99998, abs=1e-9)
    assert lons[3] == pytest.approx(-179.99998, abs=1e-9)
    assert doc["mission"]["plannedHomePosition"][1] == pytest.approx(-179.5)
    wback, whome = _write_and_read_waypoints(tmp_path, items)
    assert [i.lon for i in wback] == pytest.approx(lons, abs=1e-12)
    assert all(-180.0 <= lon <= 180.0 for lon in lons + [whome[1]])


def _write_and_read_waypoints(tmp_path: Path, items: list[MissionItem]):
    path = tmp_path / "am.waypoints"
    write_waypoints(path, items, (-16.5, 180.5, 0.0))
    return read_waypoints(path)


def test_readers_say_what_is_wrong(tmp_path: Path) -> None:
    bad = tmp_path / "bad.plan"
    bad.write_text('{"fileType": "Plan", "mission": {"items": [{"type": "Nonsense"}]}}')
    with pytest.raises(MissionError, match=r"bad\.plan: mission item 1: unknown item type"):
        read_plan_items(bad)
    bad.write_text("{not json")
    with pytest.raises(MissionError, match="not JSON"):
        read_plan_items(bad)
    wp = tmp_path / "bad.waypoints"
    wp.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n1\t0\t3\t16\t0\n")
    with pytest.raises(MissionError, match=r"bad\.waypoints: line 3: 5 fields"):
        read_waypoints(wp)


# ----------------------------------------------------------------------------- GeoJSON, KML


def _plan_layers(frame: LocalFrame) -> dict:
    field = Polygon(
        [(-400, -300), (400, -300), (400, 300), (-400, 300)],
        [[(-50, -50), (-50, 50), (50, 50), (50, -50)]],
    )
    cells = [box(-400, -300, 0, 300), box(0, -300, 400, 300)]
    lanes = [((-380.0, y), (380.0, y)) for y in (-280.0, -240.0, -200.0)]
    path1 = np.array([[-500.0, -280.0], [500.0, -280.0], [520.0, -260.0], [500.0, -240.0]])
    path2 = np.array([[500.0, 200.0], [-500.0, 200.0]])
    vehicles = [
        {"id": 1, "path": path1, "imaging": [((-400.0, -280.0), (400.0, -280.0))]},
        {"id": 2, "path": path2, "imaging": [np.array([[400.0, 200.0], [-400.0, 200.0]])]},
    ]
    nofly = [box(150, 100, 250, 200)]
    return {"cells": cells, "lanes": lanes, "vehicles": vehicles, "nofly": nofly, "field": field}


@pytest.mark.parametrize("lon0", [8.545594, 179.999, -179.9995])
def test_geojson_features(lon0: float) -> None:
    frame = LocalFrame(47.0, lon0)
    layers = _plan_layers(frame)
    doc = json.loads(json.dumps(plan_geojson(frame, **layers)))  # plain JSON all the way
    assert doc["type"] == "FeatureCollection"
    roles = [f["properties"]["role"] for f in doc["features"]]
    assert roles.count("field") == 1 and roles.count("nofly") == 1
    assert roles.count("cell") == 2 and roles.count("lane") == 3
    assert roles.count("path") == 2 and roles.count("imaging") == 2
    vehicles = {f["properties"]["vehicle"] for f in doc["features"] if "vehicle" in f["properties"]}
    assert vehicles == {1, 2}
    field_area = 0.0
    for f in doc["features"]:
        geom = shape(f["geometry"])
        assert geom.is_valid
        minx, miny, maxx, maxy = geom.bounds
        assert -180.0 <= minx <= maxx <= 180.0 and -90.0 <= miny <= maxy <= 90.0
        # Nothing spans the globe: pieces cut at the antimeridian stay small.
        for part in getattr(geom, "geoms", [geom]):
            assert part.bounds[2] - part.bounds[0] < 0.1
        if f["properties"]["role"] == "field":
            field_area = geom.area
            for poly in getattr(geom, "geoms", [geom]):
                assert poly.exterior.is_ccw  # RFC 7946 right-hand rule
                assert all(not hole.is_ccw for hole in poly.interiors)
    # The field's area in degrees matches the local one (800 m x 600 m less a 100 m square).
    m_per_deg_lon = 111_320.0 * math.cos(math.radians(47.0))
    assert field_area * m_per_deg_lon * 111_320.0 == pytest.approx(470_000, rel=0.01)


@pytest.mark.parametrize("lon0", [8.545594, 179.999])
def test_kml_is_styled_kml_22(lon0: float) -> None:
    frame = LocalFrame(47.0, lon0)
    layers = _plan_layers(frame)
    text = plan_kml(frame, **layers)
    root = etree.fromstring(text.encode("utf-8"))
    ns = {"k": KML_NS}
    assert root.tag == f"{{{KML_NS}}}kml"
    marks = root.findall(".//k:Placemark", ns)
    assert len(marks) == len(plan_geojson(frame, **layers)["features"])
    styles = {s.get("id"): s for s in root.findall(".//k:Style", ns)}
    assert {"field", "nofly", "cell", "lane", "path-0", "path-1", "imaging-0"} <= set(styles)
    assert styles["nofly"].findtext("k:LineStyle/k:color", namespaces=ns) == "ff0000ff"  # red
    path_colours = {
        styles[f"path-{k}"].findtext("k:LineStyle/k:color", namespaces=ns) for k in (0, 1)
    }
    assert len(path_colours) == 2
    for mark in marks:
        assert mark.findtext("k:styleUrl", namespaces=ns).lstrip("#") in styles
        for coords in mark.iterfind(".//k:coordinates", ns):
            for pair in coords.text.split():
                lon, lat = map(float, pair.split(","))
                assert -180.0 <= lon <= 180.0 and -90.0 <= lat <= 90.0


# ----------------------------------------------------------------------------- atomic output


def _snapshot(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def test_write_text_atomic(tmp_path: Path) -> None:
    target = tmp_path / "a.plan"
    write_text_atomic(target, "first\n")
    write_text_atomic(target, "second\n")
    assert target.read_text() == "second\n"
    assert sorted(os.listdir(tmp_path)) == ["a.plan"]
    assert stat.S_IMODE(target.stat().st_mode) & 0o044  # readable by others, not mkstemp's 0600
    # A write that fails halfway (text that cannot be encoded) leaves the old file, no temp.
    with pytest.raises(UnicodeEncodeError):
        write_text_atomic(target, "ok so far \udc00")
    assert target.read_text() == "second\n"
    assert sorted(os.listdir(tmp_path)) == ["a.plan"]


def test_output_dir_commits_on_success(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "vehicle-1.plan").write_text("old")
    with OutputDir(out) as stage:
        assert stage.parent == tmp_path and not (out / "vehicle-2.plan").exists()
        write_text_atomic(stage / "vehicle-1.plan", "new 1")
        write_text_atomic(stage / "vehicle-2.plan", "new 2")
        (stage / "sub").mkdir()
        write_text_atomic(stage / "sub" / "x.json", "{}")
        assert _snapshot(out) == {"notes.txt": b"mine", "vehicle-1.plan": b"old"}
    assert _snapshot(out) == {
        "notes.txt": b"mine",
        "sub/x.json": b"{}",
        "vehicle-1.plan": b"new 1",
        "vehicle-2.plan": b"new 2",
    }
    assert sorted(os.listdir(tmp_path)) == ["out"]  # staging and backup removed


def test_output_dir_created_when_missing(tmp_path: Path) -> None:
    out = tmp_path / "deep" / "out"
    with OutputDir(out) as stage:
        write_text_atomic(stage / "summary.json", "{}")
    assert _snapshot(out) == {"summary.json": b"{}"}
    assert stat.S_IMODE(out.stat().st_mode) & 0o055  # not mkdtemp's 0700
    assert sorted(os.listdir(out.parent)) == ["out"]


def test_output_dir_failure_in_the_run_leaves_dir_as_it_was(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "vehicle-1.plan").write_text("old")
    before = _snapshot(out)
    with pytest.raises(RuntimeError, match="planner failed"), OutputDir(out) as stage:
        write_text_atomic(stage / "vehicle-1.plan", "half of a run")
        write_text_atomic(stage / "vehicle-2.plan", "half of a run")
        raise RuntimeError("planner failed")
    assert _snapshot(out) == before
    assert sorted(os.listdir(tmp_path)) == ["out"]
    with pytest.raises(MissionError), OutputDir(tmp_path / "never") as stage:
        write_plan(stage / "v.plan", [], home=HOME, cruise_speed=15.0)
    assert sorted(os.listdir(tmp_path)) == ["out"]


def test_output_dir_failure_while_moving_rolls_back(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "a.plan").write_text("old a")
    (out / "notes.txt").write_text("mine")
    (out / "z.plan").mkdir()  # a directory where the run's last file should go
    (out / "z.plan" / "keep").write_text("k")
    before = _snapshot(out)
    with pytest.raises(IsADirectoryError), OutputDir(out) as stage:
        # Moved in name order: b/, then a.plan and m.plan replace or join DIR's files, then
        # z.plan fails; everything already moved must go back.
        (stage / "b").mkdir()
        write_text_atomic(stage / "b" / "c.txt", "new c")
        write_text_atomic(stage / "a.plan", "new a")
        write_text_atomic(stage / "m.plan", "new m")
        write_text_atomic(stage / "z.plan", "new z")
    assert _snapshot(out) == before
    assert sorted(os.listdir(out)) == ["a.plan", "notes.txt", "z.plan"]
    assert sorted(os.listdir(tmp_path)) == ["out"]

import json
from pathlib import Path

import pytest
import shapely

from geo.errors import InputError
from geo.read import load, read_job
from planner.coverage import union_cells

DATA = Path(__file__).resolve().parents[1] / "data"
SQUARE = [[7.0, 45.0], [7.01, 45.0], [7.01, 45.01], [7.0, 45.01], [7.0, 45.0]]
HOLE = [[7.004, 45.004], [7.006, 45.004], [7.006, 45.006], [7.004, 45.006], [7.004, 45.004]]


def write(tmp_path: Path, name: str, content) -> Path:
    p = tmp_path / name
    p.write_text(content if isinstance(content, str) else json.dumps(content))
    return p


def feature(coords, **props):
    return {
        "type": "Feature",
        "properties": props,
        "geometry": {"type": "Polygon", "coordinates": coords},
    }


def fc(*features):
    return {"type": "FeatureCollection", "features": list(features)}


@pytest.mark.parametrize("path", sorted(DATA.glob("*.geojson")), ids=lambda p: p.stem)
def test_bench_field_areas_match_within_0_1_percent(path):
    doc = json.loads(path.read_text())
    expected = doc["features"][0]["properties"]["area_m2"]
    job = load([path])
    assert abs(job.fields[0].area / expected - 1) < 1e-3


def test_roles_holes_nofly_and_launches():
    job = load([DATA / "farm-150ha-u-two-holes.geojson"])
    assert len(job.fields) == 1 and len(job.fields[0].interiors) == 2
    assert len(job.nofly) == 1 and len(job.launches) == 3
    poly = job.fields[0]
    assert poly.exterior.is_ccw and all(not r.is_ccw for r in poly.interiors)


def test_bare_polygon_multipolygon_and_feature(tmp_path):
    bare = write(tmp_path, "a.geojson", {"type": "Polygon", "coordinates": [SQUARE, HOLE]})
    job = load([bare])
    assert len(job.fields) == 1 and len(job.fields[0].interiors) == 1
    shifted = [[[x + 0.02, y] for x, y in SQUARE]]
    multi = write(tmp_path, "b.json", {"type": "MultiPolygon", "coordinates": [[SQUARE], shifted]})
    assert len(load([multi]).fields) == 2
    single = write(tmp_path, "c.geojson", feature([SQUARE], name="North"))
    assert load([single]).field_names == ("North",)


def test_several_files_form_one_job(tmp_path):
    a = write(tmp_path, "a.geojson", fc(feature([SQUARE])))
    b = write(tmp_path, "b.geojson", fc(feature([HOLE], role="nofly")))
    job = load([a, b])
    assert len(job.fields) == 1 and len(job.nofly) == 1


def test_launch_heading_is_converted_to_local_radians(tmp_path):
    pt = {
        "type": "Feature",
        "properties": {"role": "launch", "heading_deg": 90, "id": "w1"},
        "geometry": {"type": "Point", "coordinates": [7.0, 44.999]},
    }
    job = load([write(tmp_path, "a.geojson", fc(feature([SQUARE]), pt))])
    (q,) = job.launches
    assert q.id == "w1" and abs(q.heading) < 1e-12  # east is 0 rad


def test_duplicate_and_closing_vertices_are_normalised(tmp_path):
    ring = [SQUARE[0], SQUARE[0], SQUARE[1], SQUARE[2], SQUARE[2], SQUARE[3], SQUARE[0], SQUARE[0]]
    job = load([write(tmp_path, "a.geojson", feature([ring]))])
    assert len(job.fields[0].exterior.coords) == 5


def test_antimeridian_field(tmp_path):
    ring = [[179.995, -17.0], [-179.995, -17.0], [-179.995, -16.99], [179.995, -16.99]]
    job = load([write(tmp_path, "a.geojson", feature([ring]))])
    area = job.fields[0].area
    assert 1.1e6 < area < 1.2e6  # about 1.06 km x 1.11 km, not a 360-degree band
    assert abs(abs(job.frame.lon0) - 180) < 1e-6


def test_kml_placemarks(tmp_path):
    kml = """<?xml version="1.0" encoding="UTF-8"?>
<kml xmlns="http://www.opengis.net/kml/2.2"><Document>
<Placemark><name>Block A</name><Polygon>
 <outerBoundaryIs><LinearRing><coordinates>7,45 7.01,45 7.01,45.01 7,45.01 7,45</coordinates></LinearRing></outerBoundaryIs>
 <innerBoundaryIs><LinearRing><coordinates>7.004,45.004 7.006,45.004 7.006,45.006 7.004,45.006 7.004,45.004</coordinates></LinearRing></innerBoundaryIs>
</Polygon></Placemark>
<Placemark><name>Tower</name><ExtendedData><Data name="role"><value>nofly</value></Data></ExtendedData>
<Polygon><outerBoundaryIs><LinearRing><coordinates>7.02,45 7.03,45 7.03,45.01 7.02,45</coordinates></LinearRing></outerBoundaryIs></Polygon></Placemark>
<Placemark><name>launch west</name><Point><coordinates>6.999,45.005,0</coordinates></Point></Placemark>
</Document></kml>"""
    job = load([write(tmp_path, "f.kml", kml)])
    assert job.field_names == ("Block A",)
    assert len(job.fields[0].interiors) == 1 and len(job.nofly) == 1
    assert job.launches[0].id == "launch west"


def test_qgc_plan_survey_fence_and_home(tmp_path):
    plan = {
        "fileType": "Plan",
        "version": 1,
        "geoFence": {
            "version": 2,
            "polygons": [
                {"inclusion": False, "polygon": [[45.002, 7.02], [45.002, 7.03], [45.008, 7.03]]},
                {"inclusion": True, "polygon": [[45, 7], [45, 8], [46, 8]]},
            ],
            "circles": [{"inclusion": False, "circle": {"center": [45.02, 7.005], "radius": 50}}],
        },
        "mission": {
            "plannedHomePosition": [44.999, 7.0, 100],
            "items": [
                {"type": "SimpleItem", "command": 22},
                {
                    "type": "ComplexItem",
                    "complexItemType": "survey",
                    "polygon": [[lat, lon] for lon, lat in SQUARE[:-1]],
                },
            ],
        },
        "rallyPoints": {"points": []},
    }
    job = load([write(tmp_path, "m.plan", plan)])
    assert len(job.fields) == 1 and len(job.nofly) == 2 and len(job.launches) == 1
    assert abs(job.nofly[1].area - 3.14159 * 2500) < 40
    assert (
        abs(
            job.fields[0].area
            - load([write(tmp_path, "s.geojson", feature([SQUARE]))]).fields[0].area
        )
        < 1e-3
    )


def test_wkt(tmp_path):
    wkt = "POLYGON ((7 45, 7.01 45, 7.01 45.01, 7 45.01, 7 45), (7.004 45.004, 7.006 45.004, 7.006 45.006, 7.004 45.004))"
    job = load([write(tmp_path, "f.wkt", wkt)])
    assert len(job.fields[0].interiors) == 1
    multi = "MULTIPOLYGON (((7 45, 7.01 45, 7.01 45.01, 7 45)), ((7.02 45, 7.03 45, 7.03 45.01, 7.02 45)))"
    assert len(load([write(tmp_path, "g.wkt", multi)]).fields) == 2


BAD = {
    "self-intersection": (
        feature([[[7, 45], [7.01, 45.01], [7.01, 45], [7, 45.01]]], name="bow"),
        "feature 0 'bow': self-intersection: edges 0-1 and 2-3 cross near lat 45.00",
    ),
    "two vertices": (feature([[[7, 45], [7.01, 45], [7, 45]]]), "at least 3 distinct vertices"),
    "collinear": (feature([[[7, 45], [7.01, 45], [7.02, 45]]]), "too small to survey"),
    "tiny": (
        feature([[[7, 45], [7.00001, 45], [7.00001, 45.00001], [7, 45.00001]]]),
        "area 0.9 m² is too small to survey",
    ),
    "swapped": (
        feature([[[45, 7], [45, 100.0], [45.01, 7.01]]]),
        "vertex 1: latitude 100 is out of range (the pair looks swapped",
    ),
    "longitude range": (
        feature([[[190, 45], [191, 45], [191, 46]]]),
        "longitude 190 is out of range",
    ),
    "polar": (feature([[[7, 86], [8, 86], [8, 87]]]), "beyond ±85°"),
    "hole outside": (
        feature([SQUARE, [[x + 0.05, y] for x, y in HOLE]]),
        "hole 1: lies outside the field's exterior",
    ),
    "hole crossing": (
        feature([SQUARE, [[7.008, 45.004], [7.012, 45.004], [7.012, 45.006], [7.008, 45.006]]]),
        "hole 1: extends outside the field's exterior",
    ),
    "hole touching": (
        feature([SQUARE, [[7.0, 45.004], [7.006, 45.004], [7.006, 45.006], [7.0, 45.006]]]),
        "hole 1: touches the field's exterior",
    ),
    "wide": (feature([[[7, 45], [7.8, 45], [7.8, 45.1], [7, 45.1]]]), "wider than 50 km"),
    "unknown role": (feature([SQUARE], role="pond"), "unknown role 'pond'"),
    "no geometry": ({"type": "Feature", "properties": {}, "geometry": None}, "has no geometry"),
    "line": (
        {
            "type": "Feature",
            "properties": {},
            "geometry": {"type": "LineString", "coordinates": [[7, 45], [8, 45]]},
        },
        "geometry type 'LineString' is not supported",
    ),
    "text coordinates": (feature([[["a", "b"], [1, 2], [3, 4]]]), "coordinates must be [lon, lat]"),
    "only nofly": (feature([SQUARE], role="nofly"), "no field polygon found"),
}


@pytest.mark.parametrize("case", sorted(BAD), ids=str)
def test_malformed_geojson_names_the_problem(tmp_path, case):
    doc, message = BAD[case]
    path = write(tmp_path, "bad.geojson", doc)
    with pytest.raises(InputError) as err:
        load([path])
    assert message in str(err.value)
    assert str(path) in str(err.value) or "no field" in str(err.value)
    assert "\n" not in str(err.value)


def test_unknown_file_type_and_missing_file(tmp_path):
    with pytest.raises(InputError, match=r"unknown file type '\.shp'"):
        read_job([tmp_path / "field.shp"])
    with pytest.raises(InputError, match="no such file"):
        read_job([tmp_path / "nope.geojson"])


def test_invalid_json_kml_wkt(tmp_path):
    with pytest.raises(InputError, match="not valid JSON"):
        read_job([write(tmp_path, "a.geojson", "{nope")])
    with pytest.raises(InputError, match="not valid KML"):
        read_job([write(tmp_path, "a.kml", "<kml><unclosed></kml>")])
    with pytest.raises(InputError, match="not valid WKT"):
        read_job([write(tmp_path, "a.wkt", "POLYGON ((7 45, 8")])
    with pytest.raises(InputError, match="not a QGroundControl plan"):
        read_job([write(tmp_path, "a.plan", {"fileType": "Other"})])


# --- drawn team cells ----------------------------------------------------------------------

# Strips drawn past the field's edges (the 0.01° SQUARE), meeting at lon 7.005.
WEST = [[6.99, 44.99], [7.005, 44.99], [7.005, 45.02], [6.99, 45.02], [6.99, 44.99]]
EAST = [[7.005, 44.99], [7.02, 44.99], [7.02, 45.02], [7.005, 45.02], [7.005, 44.99]]


def strip(lon0, lon1):
    return [[lon0, 44.99], [lon1, 44.99], [lon1, 45.02], [lon0, 45.02], [lon0, 44.99]]


def test_drawn_team_cells_are_clipped_to_the_field(tmp_path):
    path = write(
        tmp_path,
        "cells.geojson",
        fc(
            feature([SQUARE, HOLE], name="field"),
            feature([WEST], role="cell", name="W", vehicle=2),
            feature([EAST], role="cell", name="E", vehicle="1"),
        ),
    )
    job = load([path])
    field = job.fields[0]
    assert job.cell_names == ("W", "E") and job.cell_vehicles == (2, 1)
    assert abs(sum(c.area for c in job.cells) - field.area) < 1e-6 * field.area
    assert union_cells(job.cells).symmetric_difference(field).area < 1e-6 * field.area
    # the hole (it straddles lon 7.005) stays out of both cells, and each cell is west or east
    west, east = job.cells
    assert west.centroid.x < 0.0 < east.centroid.x
    assert all(c.exterior.is_ccw for c in job.cells)
    # without vehicle properties the cells are not tied to vehicles
    plain = fc(feature([SQUARE]), feature([WEST], role="cell"), feature([EAST], role="cell"))
    assert load([write(tmp_path, "plain.geojson", plain)]).cell_vehicles == ()


def test_drawn_team_cells_from_kml(tmp_path):
    def mark(name, ring, vehicle):
        coords = " ".join(f"{x},{y}" for x, y in ring)
        return (
            f"<Placemark><name>{name}</name><ExtendedData>"
            f'<Data name="vehicle"><value>{vehicle}</value></Data></ExtendedData>'
            "<Polygon><outerBoundaryIs><LinearRing><coordinates>"
            f"{coords}</coordinates></LinearRing></outerBoundaryIs></Polygon></Placemark>"
        )

    kml = (
        '<kml xmlns="http://www.opengis.net/kml/2.2"><Document>'
        + mark("Field", SQUARE, 1)
        + mark("Cell west", WEST, 1)
        + mark("Cell east", EAST, 2)
        + "</Document></kml>"
    )
    job = load([write(tmp_path, "a.kml", kml)])
    assert len(job.fields) == 1 and job.cell_names == ("Cell west", "Cell east")
    assert job.cell_vehicles == (1, 2)


BAD_CELLS = {
    "outside": ([strip(7.05, 7.06), EAST], "does not overlap the field"),
    # a U drawn round the south of the field: its two arms reach into it apart
    "two pieces": (
        [
            [
                [6.99, 44.99],
                [7.02, 44.99],
                [7.02, 45.02],
                [7.008, 45.02],
                [7.008, 44.995],
                [7.002, 44.995],
                [7.002, 45.02],
                [6.99, 45.02],
                [6.99, 44.99],
            ],
            strip(7.002, 7.008),
        ],
        "covers 2 separate parts of the field",
    ),
    "overlap": ([strip(6.99, 7.006), EAST], "overlaps"),
    "gap": ([strip(6.99, 7.004), EAST], "in no cell, e.g. near lat 45.00"),
    "sliver": ([strip(6.99, 7.00000001), strip(7.00000001, 7.005), EAST], "a sliver"),
}


@pytest.mark.parametrize("case", sorted(BAD_CELLS), ids=str)
def test_drawn_team_cells_that_do_not_split_the_field_are_named(tmp_path, case):
    rings, message = BAD_CELLS[case]
    cells = [feature([r], role="cell", name=f"c{k}") for k, r in enumerate(rings)]
    path = write(tmp_path, "bad.geojson", fc(feature([SQUARE]), *cells))
    with pytest.raises(InputError) as err:
        load([path])
    assert message in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize(
    ("vehicles", "message"),
    [
        ((1, None), "has no 'vehicle' property while other cells have one"),
        ((1, 3), "vehicle 3 is not one of 1..2"),
        ((1, "two"), "vehicle 'two' is not a whole number"),
        ((1, 1.5), "vehicle '1.5' is not a whole number"),
        ((2, 2), "vehicle 2 is given to two cells"),
    ],
)
def test_drawn_team_cells_name_their_vehicles_right(tmp_path, vehicles, message):
    a, b = vehicles
    cells = [
        feature([WEST], role="cell", **({} if a is None else {"vehicle": a})),
        feature([EAST], role="cell", **({} if b is None else {"vehicle": b})),
    ]
    path = write(tmp_path, "bad.geojson", fc(feature([SQUARE]), *cells))
    with pytest.raises(InputError, match=message):
        load([path])


def test_drawn_team_cells_over_several_fields(tmp_path):
    # Two fields apart; a north and a south cell, each across both: two pieces each.
    other = [[[x + 0.02, y] for x, y in SQUARE]]
    north = [[6.99, 45.005], [7.04, 45.005], [7.04, 45.02], [6.99, 45.02], [6.99, 45.005]]
    south = [[6.99, 44.99], [7.04, 44.99], [7.04, 45.005], [6.99, 45.005], [6.99, 44.99]]
    doc = fc(
        feature([SQUARE], name="a"),
        feature(other, name="b"),
        feature([north], role="cell", name="N", vehicle=2),
        feature([south], role="cell", name="S", vehicle=1),
    )
    job = load([write(tmp_path, "two.geojson", doc)])
    assert job.cell_vehicles == (2, 1)
    assert [len(shapely.get_parts(c)) for c in job.cells] == [2, 2]
    whole = union_cells(list(job.fields))
    assert union_cells(list(job.cells)).symmetric_difference(whole).area < 1e-6 * whole.area
    # a cell that takes two separate parts of one field is refused, naming that field
    u = [[6.99, 44.99], [7.04, 44.99], [7.04, 45.02], [7.008, 45.02], [7.008, 44.995]]
    u += [[7.002, 44.995], [7.002, 45.02], [6.99, 45.02], [6.99, 44.99]]
    middle = [[7.002, 44.995], [7.008, 44.995], [7.008, 45.02], [7.002, 45.02], [7.002, 44.995]]
    doc = fc(feature([SQUARE], name="a"), feature(other, name="b"))
    doc["features"] += [feature([u], role="cell"), feature([middle], role="cell")]
    with pytest.raises(InputError, match="covers 2 separate parts of the field 'a'"):
        load([write(tmp_path, "u.geojson", doc)])


def test_overlapping_fields_are_refused(tmp_path):
    moved = [[[x + 0.005, y] for x, y in SQUARE]]
    doc = fc(feature([SQUARE], name="a"), feature(moved, name="b"))
    with pytest.raises(
        InputError, match=r"two.geojson: feature 1 'b': overlaps feature 0 'a' by \d+\.\d\d ha"
    ):
        load([write(tmp_path, "two.geojson", doc)])
    # fields that only touch are two fields
    beside = [[[x + 0.01, y] for x, y in SQUARE]]
    assert (
        len(
            load([write(tmp_path, "beside.geojson", fc(feature([SQUARE]), feature(beside)))]).fields
        )
        == 2
    )


def test_a_multipolygon_cell_is_one_cell(tmp_path):
    other = [[[x + 0.02, y] for x, y in SQUARE]]
    west, east = strip(6.99, 7.015), strip(7.015, 7.04)
    doc = fc(feature([SQUARE], name="a"), feature(other, name="b"))
    doc["features"].append(
        {
            "type": "Feature",
            "properties": {"role": "cell", "name": "both", "vehicle": 1},
            "geometry": {"type": "MultiPolygon", "coordinates": [[west], [east]]},
        }
    )
    job = load([write(tmp_path, "multi.geojson", doc)])
    assert job.cell_names == ("both",) and job.cell_vehicles == (1,)
    (cell,) = job.cells
    assert len(shapely.get_parts(cell)) == 2

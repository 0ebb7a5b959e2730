"""Preview maps: the PNG and the offline HTML page drawn from an output directory alone."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import lxml.html
import numpy as np
import pytest
from lxml import etree
from PIL import Image
from shapely.geometry import Polygon, box

from geo.frame import LocalFrame
from geo.read import load
from missions.aircraft.vehicle import MissionSettings
from missions.errors import MissionError
from missions.files.drawing import KML_NS, plan_geojson, plan_kml
from missions.job import plan_job, write_outputs
from missions.preview import (
    FIELD_FILL,
    PNG_SIZE_PX,
    VEHICLE_COLOURS,
    load_scene,
    render_html,
    render_png,
)
from planner.plan import PlanOptions

DATA = Path(__file__).resolve().parents[1] / "data"
FIELD = "farm-150ha-u-two-holes"  # holes, a no-fly zone and a launch point


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An output directory of `swathwing plan`, as write_outputs leaves it."""
    job = load([DATA / f"{FIELD}.geojson"])
    props = job.field_properties[0]
    settings = MissionSettings(trigger_distance_m=20.0)
    options = PlanOptions(
        props["lane_spacing_m"],
        props["turn_radius_m"],
        min_lane_length=settings.max_switch_distance,
    )
    out = tmp_path_factory.mktemp("preview") / "out"
    write_outputs(plan_job(job, options, settings), out)
    return out


def _rgb(hex_colour: str) -> tuple[int, int, int]:
    return tuple(int(hex_colour[i : i + 2], 16) for i in (1, 3, 5))  # type: ignore[return-value]


def _pixels(path: Path) -> np.ndarray:
    with Image.open(path) as im:
        assert im.format == "PNG"
        assert im.size == PNG_SIZE_PX
        return np.asarray(im.convert("RGB")).reshape(-1, 3)


def _count(pixels: np.ndarray, hex_colour: str) -> int:
    return int(np.all(pixels == _rgb(hex_colour), axis=1).sum())


def _check_html(path: Path) -> tuple[str, etree._Element]:
    text = path.read_text(encoding="utf-8")
    assert "<svg" in text
    # Offline: no resource from anywhere; the SVG namespace is a name, not a fetch.
    refs = re.findall(r"https?://[^\s\"'<>)]*", text)
    assert set(refs) <= {"http://www.w3.org/2000/svg"}, refs
    assert not re.search(r"<(link|img|iframe)\b|\bsrc=|@import|url\((?!#)", text)
    doc = lxml.html.fromstring(text)
    assert doc.find(".//svg") is not None
    root = etree.fromstring(text.encode("utf-8"))  # well-formed XML as well
    return text, root


# ----------------------------------------------------------------------------- a planned field


def test_png_of_a_planned_field(planned: Path, tmp_path: Path) -> None:
    out = render_png(planned)
    assert out == planned / "preview.png"
    again = render_png(planned, tmp_path / "again.png")
    assert again.read_bytes() == out.read_bytes()  # deterministic, no timestamps
    px = _pixels(out)
    assert len(np.unique(px, axis=0)) > 200  # a map, not a blank canvas
    assert _count(px, FIELD_FILL) > 50  # the field's colour
    assert _count(px, VEHICLE_COLOURS[0]) > 5000  # the vehicle's imaging legs
    assert _count(px, "#ffffff") < 0.8 * len(px)
    # the map's metadata carries no version or date
    with Image.open(out) as im:
        assert not {k for k in im.info if k.lower() in ("software", "creation time")}


def test_html_of_a_planned_field(planned: Path) -> None:
    out = render_html(planned)
    assert out == planned / "preview.html"
    text, root = _check_html(out)
    info = json.loads((planned / "summary.json").read_text())
    (v,) = info["vehicles"]
    cells = [
        "".join(td.itertext()).strip() for td in root.iter("{*}td", "td") if td.text is not None
    ]
    for expected in (
        str(v["transects"]),
        str(v["turns"]),
        f"{v['path_length_m'] / 1000:.2f}",
        f"{v['flight_time_s'] / 60:.1f}",
        f"{v['photos']:,}".replace(",", " "),
        str(v["items"]),
    ):
        assert expected in cells, expected
    assert f"coverage {100 * info['coverage_fraction']:.2f} %" in text
    # hover titles on every lane and on the flight path; layer toggles
    geo = json.loads((planned / "plan.geojson").read_text())
    lanes = sum(f["properties"]["role"] == "lane" for f in geo["features"])
    titles = ["".join(t.itertext()) for t in root.iter("{*}title")]
    assert sum(t.startswith("lane ") for t in titles) == lanes
    assert any(t.startswith("vehicle 1 flight path") for t in titles)
    toggles = {i.get("data-layer") for i in root.iter("{*}input", "input")}
    assert {"field", "holes", "nofly", "lanes", "paths", "imaging"} <= toggles
    assert render_html(planned).read_bytes() == out.read_bytes()


def test_scene_is_read_back_in_local_metres(planned: Path) -> None:
    scene = load_scene(planned)
    info = scene.summary
    # the field's name from summary.json; without one there, the directory's name
    assert scene.name == info.get("field", planned.name)
    assert len(scene.fields) == 1 and len(scene.holes) == 2 and len(scene.nofly) == 1
    assert sum(f.area for f in scene.fields) == pytest.approx(1_503_850, rel=0.005)
    assert len(scene.lanes) == info["vehicles"][0]["transects"]


# ----------------------------------------------------------------------------- launches, teams


def _layers() -> dict:
    field = Polygon(
        [(-400, -300), (400, -300), (400, 300), (-400, 300)],
        [[(-50, -50), (-50, 50), (50, 50), (50, -50)]],
    )
    cells = [box(-400, -300, 0, 300), box(0, -300, 400, 300)]
    lanes = [((x, -290.0), (x, 290.0)) for x in np.arange(-380.0, 400.0, 40.0)]
    left = [np.array(lane) if k % 2 else np.array(lane[::-1]) for k, lane in enumerate(lanes[:10])]
    right = [np.array(lane) if k % 2 else np.array(lane[::-1]) for k, lane in enumerate(lanes[10:])]

    def path(legs: list[np.ndarray], start: tuple[float, float]) -> np.ndarray:
        return np.vstack([start, *legs, start])

    vehicles = [
        {"id": 1, "path": path(left, (-450, -350)), "imaging": left},
        {"id": "2.1", "path": path(right[:5], (450, -350)), "imaging": right[:5]},
        {"id": "2.2", "path": path(right[5:], (450, -350)), "imaging": right[5:]},
    ]
    launches = [
        {"x": -450.0, "y": -350.0, "heading": math.pi / 2, "id": "west", "vehicle": 1},
        {"x": 450.0, "y": -350.0, "heading": 0.0, "id": "east", "vehicle": 2},
    ]
    return {
        "cells": cells,
        "lanes": lanes,
        "vehicles": vehicles,
        "nofly": [box(150, 320, 250, 420)],
        "field": field,
        "launches": launches,
        "cell_vehicles": [1, 2],
    }


def _vehicle_summary(vid: int, sorties: int) -> dict:
    return {
        "id": vid,
        "plan": f"vehicle-{vid}.plan",
        "sorties": [
            {"plan": f"vehicle-{vid}-sortie-{j + 1}.plan", "items": 40 + j, "path_length_m": 6000.0}
            for j in range(sorties)
        ],
        "transects": 10,
        "turns": 9,
        "path_length_m": 12345.6,
        "imaging_length_m": 5800.0,
        "flight_time_s": 617.3,
        "photos": 290 + vid,
        "items": 83 + vid,
    }


def test_launch_and_cell_vehicle_features() -> None:
    frame = LocalFrame(47.0, 8.5)
    doc = plan_geojson(frame, **_layers())
    launches = [f for f in doc["features"] if f["properties"]["role"] == "launch"]
    assert [f["geometry"]["type"] for f in launches] == ["Point", "Point"]
    # headings in files are degrees clockwise from north: north is 0, east is 90
    assert [f["properties"]["heading_deg"] for f in launches] == [0.0, 90.0]
    assert [(f["properties"]["id"], f["properties"]["vehicle"]) for f in launches] == [
        ("west", 1),
        ("east", 2),
    ]
    cells = [f["properties"] for f in doc["features"] if f["properties"]["role"] == "cell"]
    assert [c["vehicle"] for c in cells] == [1, 2]
    root = etree.fromstring(plan_kml(frame, **_layers()).encode("utf-8"))
    points = root.findall(f".//{{{KML_NS}}}Point")
    assert len(points) == 2
    # callers that pass neither get what they got before
    plain = plan_geojson(frame, cells=_layers()["cells"])
    assert all("vehicle" not in f["properties"] for f in plain["features"])
    with pytest.raises(MissionError, match="3 cell vehicles given for 2 cells"):
        plan_geojson(frame, cells=_layers()["cells"], cell_vehicles=[1, 2, 2])


def test_team_with_sorties_and_launches(tmp_path: Path) -> None:
    frame = LocalFrame(-31.95, 115.86)
    out = tmp_path / "team"
    out.mkdir()
    (out / "plan.geojson").write_text(json.dumps(plan_geojson(frame, **_layers())))
    info = {
        "field": "two-cell test field",
        "strategy": "min-turn",
        "lane_spacing_m": 40.0,
        "turn_radius_m": 30.0,
        "cells": 2,
        "coverage_fraction": 0.9981,
        "nofly_m": 0.0,
        "hole_imaging_m": 0.0,
        "vehicles": [_vehicle_summary(1, 1), _vehicle_summary(2, 2)],
    }
    (out / "summary.json").write_text(json.dumps(info))

    scene = load_scene(out)
    assert scene.name == "two-cell test field"
    assert [(q.id, q.vehicle) for q in scene.launches] == [("west", 1), ("east", 2)]
    assert scene.launches[0].heading == pytest.approx(math.pi / 2)
    west, east = scene.launches  # the preview's own frame: same distances, another origin
    assert (east.x - west.x, east.y - west.y) == pytest.approx((900, 0), abs=0.05)
    assert [v for _, v in scene.cells] == [1, 2]
    assert scene.colour(1) != scene.colour(2) == scene.colour("2.2")
    assert scene.path_colour("2.1") != scene.path_colour("2.2")

    px = _pixels(render_png(out))
    for k in (0, 1):
        assert _count(px, VEHICLE_COLOURS[k]) > 1000  # each vehicle in its own colour

    text, root = _check_html(render_html(out))
    assert "two-cell test field" in text
    headers = ["".join(th.itertext()).strip() for th in root.iter("{*}th")]
    assert "vehicle 1" in headers and "vehicle 2" in headers
    assert "vehicle-2-sortie-2.plan" in text
    titles = ["".join(t.itertext()) for t in root.iter("{*}title")]
    assert any(t.startswith("launch east, heading 90") for t in titles)
    assert any(t.startswith("cell 2, vehicle 2") for t in titles)


def test_preview_needs_an_output_directory(tmp_path: Path) -> None:
    with pytest.raises(MissionError, match=r"plan\.geojson: missing"):
        render_png(tmp_path)
    (tmp_path / "plan.geojson").write_text('{"type": "FeatureCollection", "features": []}')
    (tmp_path / "summary.json").write_text("{}")
    with pytest.raises(MissionError, match="no features to draw"):
        render_html(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.geojson", "summary.json"]

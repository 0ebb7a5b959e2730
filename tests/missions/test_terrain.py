"""Terrain following (--dem): the band, the gradients, takeoff and landing, and the errors, on
DEMs built here with rasterio (tests/missions/dems.py). Heights are checked against the
surfaces themselves, not against the planner's own sampling of the raster."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyproj
import pytest
from dems import E0, N0, UTM, pit, ramp, ridge, write_dem, write_field

from geo.read import load
from missions import rules
from missions.build.check import enforce
from missions.cli.main import main
from missions.item import (
    DO_SET_CAM_TRIGG_DIST,
    FRAME_GLOBAL,
    NAV_LAND,
    NAV_LOITER_TO_ALT,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
)
from missions.job import plan_job, summary
from missions.link.contract import to_wire
from missions.link.readback import compare, px4_stored
from missions.settings import Choices, resolve

ROOT = Path(__file__).resolve().parents[2]
H, TOL = rules.ALTITUDE_M, rules.TERRAIN_TOLERANCE_M
_to_utm = pyproj.Transformer.from_crs("EPSG:4326", UTM, always_xy=True)
# lengths on the ellipsoid: UTM's scale (0.9996 on the central meridian) would steepen gradients
_geod = pyproj.Geod(ellps="WGS84")


def _plan(field: Path, dem: Path | None, **choices):
    job = load([field])
    r = resolve(
        Choices(dem=None if dem is None else str(dem), **choices),
        job.field_properties[0],
        field_dir=field.parent,
    )
    plan = plan_job(job, r.options, r.settings, vehicles=r.vehicles)
    enforce(plan.check, landing=r.settings.end == "land")
    return plan, summary(plan, r.used)


def _legs(items, surface, step: float = 2.0):
    """Per straight leg between consecutive waypoints (after the takeoff, up to the landing
    orbit): its horizontal length, climb, and the flown height above the true surface at
    stations `step` apart."""
    pos = [it for it in items if it.positional and it.command in (NAV_TAKEOFF, NAV_WAYPOINT)]
    e, n = _to_utm.transform([it.lon for it in pos], [it.lat for it in pos])
    z = np.array([it.alt for it in pos])
    out = []
    for k in range(1, len(pos) - 1):
        a, b = np.array([e[k], n[k]]), np.array([e[k + 1], n[k + 1]])
        length = float(_geod.inv(pos[k].lon, pos[k].lat, pos[k + 1].lon, pos[k + 1].lat)[2])
        if length < 1e-3:
            continue
        f = np.linspace(0.0, 1.0, max(2, math.ceil(length / step) + 1))
        p = a + f[:, None] * (b - a)
        flown = z[k] + f * (z[k + 1] - z[k])
        out.append((length, z[k + 1] - z[k], flown - surface(p[:, 0], p[:, 1])))
    return out


def _imaging_runs(items):
    """The waypoints from each camera-on to its camera-off, as UTM (east, north)."""
    runs, current, last = [], None, None
    for it in items:
        if it.positional:
            last = it
            if current is not None:
                current.append(it)
        elif it.command == DO_SET_CAM_TRIGG_DIST:
            if it.params[0] > 0:
                current = [last]
            elif current is not None:
                runs.append(current)
                current = None
    return [
        np.column_stack(_to_utm.transform([w.lon for w in r], [w.lat for w in r])) for r in runs
    ]


@pytest.fixture
def field(tmp_path: Path) -> Path:
    return write_field(tmp_path / "field.geojson")


def test_slope_under_the_limits_is_flown_in_the_band_at_amsl(tmp_path: Path, field: Path) -> None:
    surface = ramp(0.08)
    dem = write_dem(tmp_path / "slope.tif", surface)
    plan, info = _plan(field, dem)
    (items,) = plan.vehicles[0].sorties
    assert {it.frame for it in items if it.positional} == {FRAME_GLOBAL}
    legs = _legs(items, surface)
    heights = np.concatenate([h for _, _, h in legs])
    # within the limits: every straight leg in the band, both sides
    assert heights.min() >= H - TOL - 0.1 and heights.max() <= H + TOL + 0.1
    climb, sink = 3.0 / 15.0, 2.0 / 15.0
    for length, dz, _ in legs:
        assert -sink - 1e-6 <= dz / length <= climb + 1e-6
    t = info["terrain"]
    assert t["tolerance_m"] == TOL and t["height_above_ground_m"] == H
    assert "mean sea level" in t["vertical_datum"] and t["altitude_frame"].startswith("AMSL")
    assert H - TOL - 0.1 <= t["imaging_height_m"][0] <= t["imaging_height_m"][1] <= H + TOL + 0.1
    # the ground under the launch point, and the landing at its ground
    launch_e, launch_n = E0 - 700.0, N0
    assert (
        abs(info["vehicles"][0]["terrain"]["launch_ground_m"] - surface(launch_e, launch_n)) < 0.05
    )
    land = next(it for it in items if it.command == NAV_LAND)
    orbit = next(it for it in items if it.command == NAV_LOITER_TO_ALT)
    le, ln = _to_utm.transform(land.lon, land.lat)
    assert abs(land.alt - surface(le, ln)) < 0.05
    assert abs(orbit.alt - land.alt - rules.APPROACH_ALTITUDE_M) < 1e-6


def test_ridge_adds_waypoints_transects_stay_straight(tmp_path: Path, field: Path) -> None:
    surface = ridge(40.0, 300.0)  # steepest 11 %: within both limits
    dem = write_dem(tmp_path / "ridge.tif", surface)
    plan, info = _plan(field, dem)
    flat, _ = _plan(field, None)
    (items,) = plan.vehicles[0].sorties
    (flat_items,) = flat.vehicles[0].sorties
    added = info["terrain"]["items_added"]
    assert added > 0 and len(items) == len(flat_items) + added
    # the same route: the same camera items, at the same places
    assert [it.params for it in items if it.command == DO_SET_CAM_TRIGG_DIST] == [
        it.params for it in flat_items if it.command == DO_SET_CAM_TRIGG_DIST
    ]
    heights = np.concatenate([h for _, _, h in _legs(items, surface)])
    assert heights.min() >= H - TOL - 0.3 and heights.max() <= H + TOL + 0.3
    # added points on imaging legs lie on the transect's line
    runs = _imaging_runs(items)
    assert any(len(r) > 2 for r in runs)
    for r in runs:
        a, b = r[0], r[-1]
        u = (b - a) / np.hypot(*(b - a))
        cross = (r[:, 0] - a[0]) * u[1] - (r[:, 1] - a[1]) * u[0]
        assert np.abs(cross).max() < 0.01
    # coverage with the footprint at the flown height
    assert plan.check["coverage_fraction"] >= rules.COVERAGE_MIN


def test_steep_ridge_climbs_early_within_the_limits(tmp_path: Path, field: Path) -> None:
    surface = ridge(70.0, 120.0)  # 50 % flanks: steeper than both limits
    dem = write_dem(tmp_path / "steep.tif", surface)
    plan, info = _plan(field, dem)
    (items,) = plan.vehicles[0].sorties
    legs = _legs(items, surface)
    climb, sink = 3.0 / 15.0, 2.0 / 15.0
    for length, dz, h in legs:
        assert -sink - 1e-6 <= dz / length <= climb + 1e-6
        # raised, never lowered: never below the band
        assert h.min() >= H - TOL - 0.5
    t = info["terrain"]
    assert t["max_climb_gradient"] <= climb + 1e-6 and t["max_sink_gradient"] <= sink + 1e-6
    # the limits bind: somewhere it flies well above the band to clear the ridge in time
    assert max(h.max() for _, _, h in legs) > H + TOL + 5.0


def test_pit_is_bridged_not_dived_into(tmp_path: Path, field: Path) -> None:
    surface = pit(80.0, 60.0)
    dem = write_dem(tmp_path / "pit.tif", surface, pixel=5.0)
    plan, info = _plan(field, dem)
    (items,) = plan.vehicles[0].sorties
    lowest = min(it.alt for it in items if it.command == NAV_WAYPOINT)
    assert lowest >= 300.0 + H - TOL - 1e-6  # no waypoint goes down into the pit
    for length, dz, h in _legs(items, surface):
        assert dz / length >= -2.0 / 15.0 - 1e-6
        assert h.min() >= H - TOL - 0.5
    assert info["terrain"]["imaging_height_m"][1] > H + 60.0  # over the pit's floor


def test_geographic_dem_gives_the_same_heights(tmp_path: Path, field: Path) -> None:
    surface = ramp(0.05)
    utm, _ = _plan(field, write_dem(tmp_path / "utm.tif", surface))
    geo, info = _plan(field, write_dem(tmp_path / "geo.tif", surface, crs="EPSG:4326"))
    a = [it.alt for it in utm.vehicles[0].sorties[0] if it.positional]
    b = [it.alt for it in geo.vehicles[0].sorties[0] if it.positional]
    assert len(a) == len(b) and np.abs(np.array(a) - np.array(b)).max() < 0.5
    assert 8.0 < info["terrain"]["resolution_m"] < 12.0


def _cli(capsys, *args) -> tuple[int, str]:
    code = main(["plan", *map(str, args), "--no-preview", "--quiet"])
    return code, capsys.readouterr().err


def test_nodata_under_the_path_is_refused_naming_where(tmp_path: Path, field: Path, capsys) -> None:
    dem = write_dem(
        tmp_path / "holes.tif", ramp(0.02), nodata_box=(E0 + 200, N0 - 50, E0 + 300, N0 + 50)
    )
    out = tmp_path / "out"
    code, err = _cli(capsys, field, "-o", out, "--dem", dem)
    assert code == 2 and err.count("\n") == 1
    assert "nodata under the mission's path" in err and str(dem) in err and "first at 45." in err
    assert not out.exists()


def test_dem_too_small_is_refused(tmp_path: Path, field: Path, capsys) -> None:
    dem = write_dem(tmp_path / "small.tif", ramp(0.02), half=300.0)
    code, err = _cli(capsys, field, "-o", tmp_path / "out", "--dem", dem)
    assert code == 2 and err.count("\n") == 1
    assert "does not cover" in err and "outside it, the first at" in err
    assert not (tmp_path / "out").exists()


def test_dem_without_crs_is_refused(tmp_path: Path, field: Path, capsys) -> None:
    dem = write_dem(tmp_path / "nocrs.tif", ramp(0.02), crs=None)
    code, err = _cli(capsys, field, "-o", tmp_path / "out", "--dem", dem)
    assert code == 2 and "has no CRS" in err and err.count("\n") == 1


def test_missing_dem_and_tolerance_without_dem(tmp_path: Path, field: Path, capsys) -> None:
    code, err = _cli(capsys, field, "-o", tmp_path / "out", "--dem", tmp_path / "none.tif")
    assert code == 2 and "no such DEM file" in err
    code, err = _cli(capsys, field, "-o", tmp_path / "out", "--terrain-tolerance", "5")
    assert code == 2 and "--terrain-tolerance needs a DEM" in err


def test_landing_on_steep_ground_is_refused(tmp_path: Path, field: Path, capsys) -> None:
    # gentle over the field, 8 % where the aircraft launches and lands
    dem = write_dem(
        tmp_path / "steep-landing.tif",
        lambda e, n: 300.0 + np.where(e < E0 - 500, 0.08 * (e - E0 + 500), 0.0),
    )
    code, err = _cli(capsys, field, "-o", tmp_path / "out", "--dem", dem)
    assert code == 2 and err.count("\n") == 1
    assert "landing at" in err and "steeper than the aircraft lands on (3 deg)" in err
    assert "4.6 deg along the landing run" in err


def test_field_property_dem_and_tolerance(tmp_path: Path) -> None:
    write_dem(tmp_path / "ridge.tif", ridge(40.0, 300.0))
    field = write_field(tmp_path / "field.geojson", dem="ridge.tif")
    _, wide = _plan(field, None, terrain_tolerance_m=20.0)
    _, narrow = _plan(field, None, terrain_tolerance_m=3.0)
    assert wide["settings"]["dem"]["source"] == "field property dem"
    assert wide["terrain"]["items_added"] < narrow["terrain"]["items_added"]
    assert narrow["terrain"]["worst_band_error_m"] <= 3.0 + 1e-6


def test_camera_spacing_is_for_the_band_floor(tmp_path: Path, field: Path) -> None:
    dem = write_dem(tmp_path / "slope.tif", ramp(0.05))
    _, flat = _plan(field, None, camera="sony-rx100-iii", altitude_m=120.0)
    _, info = _plan(field, dem, camera="sony-rx100-iii", altitude_m=120.0)
    ratio = (120.0 - TOL) / 120.0
    assert abs(info["lane_spacing_m"] - flat["lane_spacing_m"] * ratio) < 0.01
    assert abs(info["trigger_distance_m"] - flat["trigger_distance_m"] * ratio) < 0.01
    lo, hi = info["terrain"]["gsd_cm"]
    gsd = info["settings"]["gsd_cm"]["value"]
    assert lo <= gsd <= hi + 1e-9


def test_amsl_items_read_back_as_px4_stores_them(tmp_path: Path, field: Path) -> None:
    plan, _ = _plan(field, write_dem(tmp_path / "slope.tif", ramp(0.05)))
    wire = to_wire(plan.vehicles[0].sorties[0])
    assert {w.frame for w in wire if w.command == NAV_WAYPOINT} == {5}  # MAV_FRAME_GLOBAL_INT
    kept = [px4_stored(w) for w in wire]
    assert [w.frame for w in kept] == [w.frame for w in wire]
    assert compare(wire, kept) is None
    # a relative frame read back is a real difference
    moved = [w._replace(frame=6) if w.frame == 5 else w for w in kept]
    assert "frame sent 5" in (compare(wire, moved) or "")


def test_plan_file_says_amsl(tmp_path: Path, field: Path, capsys) -> None:
    dem = write_dem(tmp_path / "slope.tif", ramp(0.05))
    out = tmp_path / "out"
    code, err = _cli(capsys, field, "-o", out, "--dem", dem)
    assert code == 0, err
    doc = json.loads((out / "vehicle-1.plan").read_text())
    wps = [i for i in doc["mission"]["items"] if i["command"] == NAV_WAYPOINT]
    assert {i["AltitudeMode"] for i in wps} == {2} and {i["frame"] for i in wps} == {0}
    home = doc["mission"]["plannedHomePosition"]
    assert abs(home[2] - ramp(0.05)(E0 - 700.0, N0)) < 0.05
    profile = json.loads((out / "profile.json").read_text())
    (v,) = profile["vehicles"]
    assert len(v["distance_m"]) == len(v["ground_m"]) == len(v["altitude_m"])


HIDDEN = (
    "import sys; sys.modules['rasterio'] = None; "
    "from missions.cli.main import main; sys.exit(main(sys.argv[1:]))"
)


def test_dem_without_rasterio_names_the_extra(tmp_path: Path, field: Path) -> None:
    dem = write_dem(tmp_path / "slope.tif", ramp(0.05))
    r = subprocess.run(
        [
            sys.executable,
            "-c",
            HIDDEN,
            "plan",
            str(field),
            "-o",
            str(tmp_path / "o"),
            "--dem",
            str(dem),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr == (
        "swathwing: error: --dem (terrain following) needs rasterio, an optional extra: "
        "pip install 'swathwing[terrain]'\n"
    )


def test_shipped_example_dem_is_what_its_script_makes(tmp_path: Path) -> None:
    import rasterio

    r = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "make_hilly.py")],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "SWATHWING_EXAMPLE_DIR": str(tmp_path)},
    )
    assert r.returncode == 0, r.stderr
    with (
        rasterio.open(ROOT / "examples" / "hilly-dem.tif") as a,
        rasterio.open(tmp_path / "hilly-dem.tif") as b,
    ):
        assert a.crs == b.crs and a.transform == b.transform
        assert np.array_equal(a.read(1), b.read(1))
    assert (ROOT / "examples" / "hilly.geojson").read_text() == (
        tmp_path / "hilly.geojson"
    ).read_text()
    assert (ROOT / "examples" / "hilly-dem.tif").stat().st_size < 300_000


def test_preview_draws_each_vehicles_profile(tmp_path: Path, field: Path, capsys) -> None:
    from missions.preview import render_html
    from missions.preview.scene import load_scene

    surface = ridge(40.0, 300.0)
    dem = write_dem(tmp_path / "ridge.tif", surface)
    out = tmp_path / "out"
    code, err = _cli(capsys, field, "-o", out, "--dem", dem, "--vehicles", "2")
    assert code == 0, err
    scene = load_scene(out)
    assert [p.vehicle for p in scene.profiles] == [1, 2]
    for p in scene.profiles:
        assert np.all(np.diff(p.distance) >= 0)
        # the ground drawn is the DEM's under the path, the altitude above it in the air
        assert p.ground.max() <= 300.0 + 40.0 + 0.5 and p.ground.min() >= 300.0 - 0.5
        assert np.all(p.altitude >= p.ground - 0.5)
    page = render_html(out).read_text()
    assert page.count('stroke="#8c6d46"') == 2 and '<svg id="profile"' in page
    flat = tmp_path / "flat"
    code, err = _cli(capsys, field, "-o", flat)
    assert code == 0 and not (flat / "profile.json").exists()
    assert load_scene(flat).profiles == ()


def test_amsl_mission_to_a_stand_in_reads_back_verified(tmp_path: Path, field: Path) -> None:
    import socket
    import threading

    from missions.link.mavlink import upload_team
    from missions.link.standin import serve

    plan, _ = _plan(field, write_dem(tmp_path / "ridge.tif", ridge(40.0, 300.0)))
    items = list(plan.vehicles[0].sorties[0])
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    stop = threading.Event()
    got: list[dict] = []
    th = threading.Thread(target=lambda: got.append(serve(1, port, quiet=True, stop=stop)))
    th.start()
    try:
        (result,) = upload_team({1: items}, [f"udpin:127.0.0.1:{port}"], timeout_s=10.0)
    finally:
        stop.set()
        th.join(timeout=10.0)
    assert result.ok, result
    (mission,) = got[0][1][0]
    # the stand-in keeps what PX4 keeps: AMSL items in frame 5, altitudes as sent
    wps = [it for it in mission if it.command == NAV_WAYPOINT]
    assert {int(it.frame) for it in wps} == {5}
    sent = [it.alt for it in items if it.command == NAV_WAYPOINT]
    assert np.allclose([it.z for it in wps], sent, atol=1e-3)


def test_vehicle_profile_sets_the_limits(tmp_path: Path, field: Path) -> None:
    prof = tmp_path / "fleet.toml"
    prof.write_text(
        "[vehicles.slow-climber]\nairspeed_ms = 16.0\nmax_bank_deg = 30.0\n"
        "endurance_min = 60.0\nclimb_rate_ms = 1.6\nsink_rate_ms = 0.8\n"
        "max_landing_slope_deg = 2.0\n"
    )
    surface = ridge(70.0, 120.0)
    dem = write_dem(tmp_path / "steep.tif", surface)
    plan, info = _plan(field, dem, profile=str(prof), vehicle="slow-climber")
    t = info["terrain"]
    assert t["climb_gradient_limit"] == 0.1 and t["sink_gradient_limit"] == 0.05
    assert t["max_climb_gradient"] <= 0.1 + 1e-6 and t["max_sink_gradient"] <= 0.05 + 1e-6
    assert info["settings"]["climb_rate_ms"]["source"] == "vehicle 'slow-climber'"
    for length, dz, h in _legs(plan.vehicles[0].sorties[0], surface):
        assert -0.05 - 1e-6 <= dz / length <= 0.1 + 1e-6
        assert h.min() >= H - TOL - 0.5


def test_sorties_count_the_added_waypoints(tmp_path: Path, field: Path) -> None:
    dem = write_dem(tmp_path / "ridge.tif", ridge(40.0, 100.0))
    plan, info = _plan(field, dem, max_items=45)
    sorties = plan.vehicles[0].sorties
    assert len(sorties) > 1
    assert all(len(s) <= 45 for s in sorties)
    assert sum(len(p.added) for p in plan.vehicles[0].profiles) == info["terrain"]["items_added"]
    assert info["terrain"]["items_added"] > 0
    for items in sorties:
        assert [it.command for it in items].count(NAV_TAKEOFF) == 1
        assert items[-1].command == NAV_LAND
    # every transect flown once, over the sorties
    assert sum(len(_imaging_runs(s)) for s in sorties) == len(plan.vehicles[0].route.transects)


def test_return_to_launch_end_follows_the_terrain_to_the_end(tmp_path: Path, field: Path) -> None:
    surface = ramp(0.08)
    plan, _ = _plan(field, write_dem(tmp_path / "slope.tif", surface), end="rtl")
    (items,) = plan.vehicles[0].sorties
    heights = np.concatenate([h for _, _, h in _legs(items, surface)])
    assert heights.min() >= H - TOL - 0.1 and heights.max() <= H + TOL + 0.1

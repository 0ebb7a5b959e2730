"""Planning for the day's wind: --wind input, ground-speed flight time, sorties and camera
switching by ground speed."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from missions import rules
from missions.aircraft.camera import PRESETS, crabbed_overlaps, hold_overlaps
from missions.aircraft.vehicle import MissionSettings
from missions.build.geometry import imaging_spans, mission_polyline, span_polyline
from missions.build.mission import build_mission, build_sorties
from missions.build.timing import flight_time
from missions.cli.main import main as swathwing
from missions.item import DO_SET_CAM_TRIGG_DIST
from planner.wind import ground_speed, wind_vector
from tests.missions.test_build import FRAME, LAUNCH, make_route

FIELD = Path(__file__).resolve().parents[1] / "data" / "flight-small" / "field.geojson"
WEST_8 = wind_vector(8.0, 270.0)  # blowing east, along the test route's lanes


def _plan(out: Path, *more: str) -> int:
    return swathwing(["plan", str(FIELD), "-o", str(out), "--no-preview", "--spacing", "50", *more])


def _camera_waypoints(items) -> list[tuple[np.ndarray, float]]:
    """(position, trigger distance) of the waypoint before every camera item, local metres."""
    out = []
    for i, it in enumerate(items):
        if it.command == DO_SET_CAM_TRIGG_DIST:
            wp = items[i - 1]
            x, y = FRAME.to_local(np.array([wp.lon]), np.array([wp.lat]))
            out.append((np.array([x[0], y[0]]), it.params[0]))
    return out


def test_camera_items_follow_the_ground_speed_of_each_transect() -> None:
    """Downwind PX4 switches earlier (2.2 s at 23 m/s: 50.6 m), upwind later (15.4 m): each
    camera waypoint stands that far past its transect's entry or exit."""
    route = make_route()
    s = MissionSettings(trigger_distance_m=20.0, wind=WEST_8)
    items = build_mission(route, FRAME, s, LAUNCH)
    cams = _camera_waypoints(items)
    assert len(cams) == 2 * len(route.transects)
    for k, t in enumerate(route.transects):
        u = np.array([math.cos(t.heading), math.sin(t.heading)])
        ahead = rules.SWITCH_TIME_S * float(ground_speed(15.0, WEST_8, t.heading))
        assert ahead == pytest.approx(50.6 if u[0] > 0 else 15.4)
        for (wp, _), end in zip(cams[2 * k : 2 * k + 2], (t.entry, t.exit), strict=True):
            assert np.hypot(*(wp - np.asarray(end) - ahead * u)) < 1e-3


def test_in_wind_the_camera_is_on_exactly_over_each_transect_as_px4_flies_it() -> None:
    route = make_route()
    s = MissionSettings(trigger_distance_m=20.0, wind=WEST_8)
    items = build_mission(route, FRAME, s, LAUNCH)
    pts, flags = mission_polyline(items, FRAME)
    spans = imaging_spans(pts, flags, s.switch_distance, cascade=False)
    assert len(spans) == len(route.transects)
    for (a, b), t in zip(spans, route.transects, strict=True):
        line = span_polyline(pts, a, b)
        assert math.dist(line[0], t.entry) < 1e-3 and math.dist(line[-1], t.exit) < 1e-3
    # had PX4 switched 25 m early as in calm air, the downwind transects would be imaged
    # 25.6 m late at both ends, the upwind ones 9.6 m early
    calm = imaging_spans(pts, flags, rules.SWITCH_DISTANCE_M, cascade=False)
    for (a, b), t in zip(calm, route.transects, strict=True):
        line = span_polyline(pts, a, b)
        shift = 25.6 if t.heading == pytest.approx(0.0, abs=1e-9) else 9.6
        assert math.dist(line[0], t.entry) == pytest.approx(shift, abs=1e-3)


def test_flight_time_counts_the_ground_speed_of_every_leg() -> None:
    route = make_route()
    calm_s = MissionSettings(trigger_distance_m=20.0)
    windy_s = MissionSettings(trigger_distance_m=20.0, wind=WEST_8)
    calm = flight_time(build_mission(route, FRAME, calm_s, LAUNCH), FRAME, LAUNCH, 15.0)
    items = build_mission(route, FRAME, windy_s, LAUNCH)
    windy = flight_time(items, FRAME, LAUNCH, 15.0, WEST_8)
    # up and down the wind a lane takes L/7 + L/23 instead of 2L/15: 32 % more
    assert windy > calm * 1.15
    # the same mission flown in calm air is quicker than in the wind it was planned for
    assert flight_time(items, FRAME, LAUNCH, 15.0) < windy


def test_sorties_are_split_by_the_flight_time_in_the_wind() -> None:
    route = make_route(n=8)
    calm_s = MissionSettings(trigger_distance_m=20.0)
    (whole,) = build_sorties(route, FRAME, calm_s, LAUNCH)
    endurance = 1.05 * flight_time(whole, FRAME, LAUNCH, 15.0)
    assert (
        len(
            build_sorties(
                route,
                FRAME,
                MissionSettings(trigger_distance_m=20.0, endurance_s=endurance),
                LAUNCH,
            )
        )
        == 1
    )
    windy = MissionSettings(trigger_distance_m=20.0, endurance_s=endurance, wind=WEST_8)
    sorties = build_sorties(route, FRAME, windy, LAUNCH)
    assert len(sorties) >= 2  # the calm-air mission would run out of battery in the wind
    for items in sorties:
        assert flight_time(items, FRAME, LAUNCH, 15.0, WEST_8) <= endurance + 1e-6


def test_plan_in_wind_writes_it_and_times_it(tmp_path: Path) -> None:
    calm, windy = tmp_path / "calm", tmp_path / "windy"
    assert _plan(calm, "--airspeed", "13") == 0
    assert _plan(windy, "--airspeed", "13", "--wind", "8/270") == 0
    a = json.loads((calm / "summary.json").read_text())
    b = json.loads((windy / "summary.json").read_text())
    assert a["wind"] == {"speed_ms": 0.0, "from_deg": None, "east_ms": 0.0, "north_ms": 0.0}
    assert b["wind"]["from_deg"] == pytest.approx(270.0)
    assert b["wind"]["east_ms"] == pytest.approx(8.0) and b["airspeed_ms"] == 13.0
    assert b["settings"]["wind"] == {"value": "8/270", "source": "--wind"}
    # the radius grows for the downwind ground speed: (13 + 8)^2 / (g tan 30)
    want = 21.0**2 / (9.80665 * math.tan(math.radians(30)))
    assert b["turn_radius_m"] == pytest.approx(want, abs=1e-3)
    assert b["vehicles"][0]["flight_time_s"] > a["vehicles"][0]["flight_time_s"] * 1.2


def test_a_wind_without_direction_is_only_a_radius_margin(tmp_path: Path) -> None:
    assert _plan(tmp_path / "m", "--wind", "5") == 0
    s = json.loads((tmp_path / "m" / "summary.json").read_text())
    assert s["wind"]["speed_ms"] == 0.0  # no direction: times and camera as in calm air
    want = 20.0**2 / (9.80665 * math.tan(math.radians(30)))
    assert s["turn_radius_m"] == pytest.approx(want, abs=1e-3)


def test_the_field_can_carry_the_wind(tmp_path: Path) -> None:
    doc = json.loads(FIELD.read_text())
    doc["features"][0]["properties"]["wind"] = "6/180"
    field = tmp_path / "field.geojson"
    field.write_text(json.dumps(doc))
    out = tmp_path / "out"
    args = ["plan", str(field), "-o", str(out), "--no-preview", "--spacing", "50"]
    assert swathwing(args) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["wind"]["north_ms"] == pytest.approx(6.0)  # from the south: blowing north
    assert s["settings"]["wind"]["source"] == "field property wind"


@pytest.mark.parametrize(
    ("more", "words"),
    [
        (["--wind", "-3/270"], ["wind speed must be", ">= 0", "-3"]),
        (["--wind", "8/400"], ["0-360", "400", "40 degrees past 360"]),
        (["--wind", "eight"], ["expected SPEED[/FROM_DEG]"]),
        (["--wind", "16/90"], ["at or above the airspeed 15", "1 m/s over", "no headway"]),
        (
            ["--wind", "8/90", "--turn-radius", "45"],
            ["radius 45 m", "50.", "degrees of bank", "more than the bank limit 30"],
        ),
    ],
)
def test_bad_wind_is_one_line_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture, more: list[str], words: list[str]
) -> None:
    out = tmp_path / "out"
    assert _plan(out, *more) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("swathwing: error: --wind")
    for w in words:
        assert w in err
    assert not out.exists()


def test_a_crabbed_footprint_keeps_its_overlaps_or_the_lanes_close_up() -> None:
    cam = PRESETS["sony-rx100-iii"].plan(altitude_m=120.0, front_overlap=30.0, side_overlap=60.0)
    assert crabbed_overlaps(cam, 0.0) == pytest.approx((30.0, 60.0))
    beta = math.asin(8.0 / 15.0)  # lanes across 8 m/s at 15 m/s
    front, side = crabbed_overlaps(cam, beta)
    assert side < 55.0  # the yawed footprint's corners open the seams between lanes
    held = hold_overlaps(cam, beta)
    assert held.lane_spacing_m < cam.lane_spacing_m
    f2, s2 = crabbed_overlaps(held, beta)
    assert f2 >= 30.0 - 1e-6 and s2 >= 60.0 - 1e-6
    # a high front overlap widens the band a lane's photos cover: nothing to narrow
    high = PRESETS["sony-rx100-iii"].plan(altitude_m=120.0, front_overlap=70.0, side_overlap=60.0)
    assert hold_overlaps(high, beta) == high


def _crab_plan(tmp_path: Path, profile: str | None) -> dict:
    out = tmp_path / ("gimbal" if profile else "fixed")
    more = ["--profile", profile, "--vehicle", "wing"] if profile else ["--airspeed", "15"]
    args = ["plan", str(FIELD), "-o", str(out), "--no-preview", "--camera", "sony-rx100-iii"]
    assert (
        swathwing([*args, "--front-overlap", "30", "--side-overlap", "60", *more, "--wind", "8/0"])
        == 0
    )
    return json.loads((out / "summary.json").read_text())


def test_plan_narrows_the_lanes_for_the_crab_unless_the_camera_is_gimballed(
    tmp_path: Path,
) -> None:
    fixed = _crab_plan(tmp_path, None)
    assert fixed["settings"]["crab_deg"]["value"] == pytest.approx(32.23, abs=0.01)
    toml = tmp_path / "p.toml"
    toml.write_text(
        "[vehicles.wing]\nairspeed_ms = 15.0\nmax_bank_deg = 30.0\nendurance_min = 60.0\n"
        "camera_yaw_gimbal = true\n"
    )
    gimbal = _crab_plan(tmp_path, str(toml))
    assert "crab_deg" not in gimbal["settings"]
    assert fixed["lane_spacing_m"] < gimbal["lane_spacing_m"] * 0.85
    # the landing orbit widens to the turn radius the wind asks for: (15 + 8)^2 / (g tan 30)
    assert fixed["turn_radius_m"] > 80.0

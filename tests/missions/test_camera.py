"""Camera calculator (QGroundControl's formulas), presets, and the vehicle's turn radius."""

import math

import pytest

from missions.aircraft.camera import PRESETS, Camera, preset
from missions.aircraft.vehicle import G, MissionSettings, turn_radius
from missions.errors import MissionError

ONE_INCH = Camera("one-inch", 13.2, 8.8, 5472, 3648, 8.8)


def test_gsd_matches_hand_computation() -> None:
    # GSD = sensor width * altitude / (focal length * image width) = 13.2 * 100 / (8.8 * 5472) m.
    assert ONE_INCH.gsd_cm(100.0) == pytest.approx(13.2 * 100 / (8.8 * 5472) * 100, rel=1e-12)
    assert ONE_INCH.gsd_cm(100.0) == pytest.approx(2.741, abs=1e-3)


def test_footprint_spacing_and_trigger_landscape() -> None:
    plan = ONE_INCH.plan(altitude_m=100.0, front_overlap=70, side_overlap=60)
    # The footprint is the sensor scaled by altitude / focal length: 150 m x 100 m.
    assert plan.footprint_side_m == pytest.approx(150.0)
    assert plan.footprint_front_m == pytest.approx(100.0)
    assert plan.lane_spacing_m == pytest.approx(150.0 * 0.4)
    assert plan.trigger_distance_m == pytest.approx(100.0 * 0.3)
    assert plan.altitude_m == 100.0


def test_portrait_puts_image_height_across_track() -> None:
    portrait = Camera("p", 13.2, 8.8, 5472, 3648, 8.8, landscape=False)
    plan = portrait.plan(altitude_m=100.0, front_overlap=0, side_overlap=0)
    assert plan.footprint_side_m == pytest.approx(100.0)
    assert plan.footprint_front_m == pytest.approx(150.0)
    assert plan.lane_spacing_m == pytest.approx(100.0)
    assert plan.trigger_distance_m == pytest.approx(150.0)
    assert plan.gsd_cm == pytest.approx(ONE_INCH.gsd_cm(100.0))


def test_target_gsd_gives_the_altitude_back() -> None:
    plan = ONE_INCH.plan(gsd_cm=2.0)
    assert plan.gsd_cm == pytest.approx(2.0)
    assert plan.altitude_m == pytest.approx(2.0 / 100 * 8.8 * 5472 / 13.2)


def test_rededge_mx_matches_its_spec_sheet() -> None:
    # MicaSense: 8 cm/px at 120 m (the sheet rounds 8.3 down).
    assert preset("micasense-rededge-mx").gsd_cm(120.0) == pytest.approx(8.33, abs=0.01)


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"altitude_m": 100.0, "front_overlap": 100}, "front overlap"),
        ({"altitude_m": 100.0, "side_overlap": -1}, "side overlap"),
        ({"altitude_m": 100.0, "side_overlap": float("nan")}, "side overlap"),
        ({"altitude_m": -5.0}, "altitude"),
        ({"gsd_cm": 0.0}, "gsd"),
        ({"gsd_cm": float("inf")}, "gsd"),
        ({}, "either"),
        ({"altitude_m": 100.0, "gsd_cm": 2.0}, "either"),
    ],
)
def test_plan_refuses_impossible_values(kwargs: dict, word: str) -> None:
    with pytest.raises(MissionError, match=word) as exc:
        ONE_INCH.plan(**kwargs)
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize(
    "field", ["sensor_width_mm", "sensor_height_mm", "image_width_px", "focal_length_mm"]
)
def test_camera_refuses_non_positive_specs(field: str) -> None:
    spec = {
        "name": "x",
        "sensor_width_mm": 13.2,
        "sensor_height_mm": 8.8,
        "image_width_px": 5472,
        "image_height_px": 3648,
        "focal_length_mm": 8.8,
    }
    spec[field] = 0
    with pytest.raises(MissionError, match=field):
        Camera(**spec)


def test_presets() -> None:
    assert preset("Sony-RX100-III") is PRESETS["sony-rx100-iii"]
    for name, cam in PRESETS.items():
        assert cam.name == name
        plan = cam.plan(altitude_m=120.0)
        assert 0 < plan.trigger_distance_m < plan.lane_spacing_m * 2
    with pytest.raises(MissionError, match="sony-rx1r-ii") as exc:
        preset("hasselblad")
    assert "hasselblad" in str(exc.value)


def test_turn_radius_formula() -> None:
    assert turn_radius(15.0, 30.0) == pytest.approx(15.0**2 / (G * math.tan(math.radians(30))))
    assert turn_radius(15.0, 30.0) == pytest.approx(39.74, abs=0.01)
    # The wind margin adds to the speed before squaring.
    assert turn_radius(15.0, 45.0, wind_ms=5.0) == pytest.approx(400.0 / G)


@pytest.mark.parametrize(
    ("args", "word"),
    [
        ((0.0, 30.0), "airspeed"),
        ((-15.0, 30.0), "airspeed"),
        ((15.0, 0.0), "bank"),
        ((15.0, 61.0), "bank"),
        ((15.0, 30.0, -1.0), "wind"),
    ],
)
def test_turn_radius_refuses(args: tuple, word: str) -> None:
    with pytest.raises(MissionError, match=word):
        turn_radius(*args)


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"altitude_m": 0}, "altitude_m"),
        ({"transit_altitude_m": -10}, "transit_altitude_m"),
        ({"takeoff_altitude_m": 5}, "takeoff_altitude_m"),
        ({"altitude_m": 8}, "takeoff_altitude_m"),
        ({"airspeed_ms": 0}, "airspeed_ms"),
        ({"trigger_distance_m": 0}, "trigger_distance_m"),
        ({"switch_distance_m": -1}, "switch_distance_m"),
        ({"turn_step_deg": 0}, "turn_step_deg"),
        ({"turn_step_deg": 120}, "turn_step_deg"),
        ({"end": "crash"}, "end"),
        ({"loiter_radius_m": 0}, "loiter_radius_m"),
        ({"approach_altitude_m": -1}, "approach_altitude_m"),
        ({"glide_slope_deg": 0}, "glide_slope_deg"),
        ({"landing": (0.0, 0.0)}, "landing"),
        ({"max_items": 0}, "max_items"),
        ({"max_items": 2.5}, "max_items"),
    ],
)
def test_settings_refuse_bad_values(kwargs: dict, word: str) -> None:
    with pytest.raises(MissionError, match=word) as exc:
        MissionSettings(**kwargs)
    assert "\n" not in str(exc.value)


def test_settings_defaults() -> None:
    s = MissionSettings()
    assert (s.altitude_m, s.transit_altitude, s.clearance_altitude) == (120.0, 120.0, 120.0)
    assert (s.switch_distance_m, s.turn_step_deg, s.end, s.max_items) == (None, 60.0, "land", 500)
    assert s.switch_distance(0.0) == s.max_switch_distance == 25.0  # calm: as it always was
    assert s.approach_distance == pytest.approx(30.0 / math.tan(math.radians(5.0)))

"""Flight logs read offline: a committed SITL log of the small field, and broken files."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from pyulog import ULog
from shapely.geometry import shape

from missions.errors import MissionError
from missions.flight import FlightError, flown, measure
from missions.flight.plandir import read_plan_dir
from missions.flight.ulog import TOPICS, read_flight

DATA = Path(__file__).resolve().parents[2] / "tests" / "data" / "flight-small"
LOG = DATA / "vehicle-1-wind-5-from-west.ulg"  # PX4 v1.16 SITL, 5 m/s from the west, 12x


@pytest.fixture
def plan_dir(tmp_path: Path) -> Path:
    """A copy of the small field's plan directory (flown writes into it)."""
    out = tmp_path / "plan"
    out.mkdir()
    for name in ("summary.json", "plan.geojson", "vehicle-1.plan"):
        shutil.copy(DATA / name, out / name)
    return out


def test_the_committed_log_reads() -> None:
    log = read_flight(LOG)
    assert log.sysid == 21  # PX4 SITL instance 20
    assert log.armed and log.landed and log.mission_finished
    assert log.photo_source == "camera_capture"
    assert len(log.photo_t) == 65
    assert 480 < log.flight_time_s < 510
    # five transects: five camera-on items, each followed by its camera-off
    assert [d > 0 for _, d in log.camera] == [True, False] * 5


def test_flown_measures_the_committed_log(plan_dir: Path) -> None:
    report = flown([LOG], plan_dir)
    assert report["matched"].startswith("by MAV_SYS_ID in ascending order")
    assert report["imaged_fraction_tolerant"] >= 0.999
    assert 0.99 < report["imaged_fraction"] <= report["imaged_fraction_tolerant"]
    assert report["imaged_fraction_track"] <= report["imaged_fraction"]
    assert 0.5 < report["xte_rms_m"] < 2.0 and report["xte_max_m"] < 6.0
    assert report["photos"] == 65 and report["planned_photos"] == 60
    (v,) = report["vehicles"]
    assert v["id"] == 1 and v["sysid"] == 21 and v["armed"] and v["landed"]
    assert v["planned_flight_time_s"] == pytest.approx(442.6)
    assert v["flight_time_s"] > v["planned_flight_time_s"]  # 5 m/s of wind costs time
    assert 5000 < v["distance_m"] < 6500
    on_disk = json.loads((plan_dir / "flown.json").read_text())
    assert on_disk["imaged_fraction"] == report["imaged_fraction"]
    doc = json.loads((plan_dir / "flown.geojson").read_text())
    roles = {f["properties"]["role"] for f in doc["features"]}
    assert {"track", "camera_on", "photos", "gap"} <= roles
    lon, lat = doc["features"][0]["geometry"]["coordinates"][0]
    assert 5.5 < lon < 5.7 and 52.0 < lat < 52.2  # lon/lat, not metres


def test_logs_matched_by_given_sysids(plan_dir: Path) -> None:
    report = flown([LOG], plan_dir, sysids={1: 21}, write=False)
    assert report["matched"] == "by MAV_SYS_ID, as given"
    with pytest.raises(FlightError, match="vehicle 1: 2 logs for 1 sortie"):
        flown([LOG, LOG], plan_dir, write=False)


def test_logs_without_sysids_go_by_order(tmp_path: Path, plan_dir: Path) -> None:
    log = ULog(str(LOG), message_name_filter_list=list(TOPICS))
    del log.initial_parameters["MAV_SYS_ID"]
    anonymous = tmp_path / "anonymous.ulg"
    log.write_ulog(str(anonymous))
    assert read_flight(anonymous).sysid is None
    report = flown([anonymous], plan_dir, write=False)
    assert report["matched"].startswith("by order")
    assert report["imaged_fraction"] == flown([LOG], plan_dir, write=False)["imaged_fraction"]


def _expect_one_line(exc: pytest.ExceptionInfo, path: Path, words: str) -> None:
    msg = str(exc.value)
    assert "\n" not in msg and str(path) in msg and words in msg
    assert isinstance(exc.value, MissionError)


def test_a_file_that_is_not_a_ulog(tmp_path: Path, plan_dir: Path) -> None:
    bad = tmp_path / "notes.ulg"
    bad.write_text("not a flight log\n")
    with pytest.raises(FlightError) as exc:
        flown([bad], plan_dir)
    _expect_one_line(exc, bad, "not a ULog")
    assert not (plan_dir / "flown.json").exists()  # nothing half-written
    empty = tmp_path / "empty.ulg"
    empty.write_bytes(b"")
    with pytest.raises(FlightError) as exc:
        read_flight(empty)
    _expect_one_line(exc, empty, "not a ULog")


def test_a_truncated_log(tmp_path: Path, plan_dir: Path) -> None:
    data = LOG.read_bytes()
    cut = tmp_path / "cut.ulg"
    cut.write_bytes(data[: len(data) // 2 + 7])
    with pytest.raises(FlightError) as exc:
        flown([cut], plan_dir)
    _expect_one_line(exc, cut, "truncated")
    assert not (plan_dir / "flown.json").exists()
    head = tmp_path / "head.ulg"
    head.write_bytes(data[:300])  # cut inside the definitions
    with pytest.raises(FlightError) as exc:
        read_flight(head)
    _expect_one_line(exc, head, "truncated")


def test_a_log_without_camera_events(tmp_path: Path) -> None:
    log = ULog(str(LOG), message_name_filter_list=[t for t in TOPICS if "camera" not in t])
    blind = tmp_path / "blind.ulg"
    log.write_ulog(str(blind))
    with pytest.raises(FlightError) as exc:
        read_flight(blind)
    _expect_one_line(exc, blind, "no camera events")


def test_missing_plan_files(tmp_path: Path) -> None:
    with pytest.raises(FlightError, match="summary.json"):
        flown([LOG], tmp_path)


def _without_photos(tmp_path: Path, drop: slice) -> Path:
    """The committed log with some photos taken out (a camera that failed for a while)."""
    log = ULog(str(LOG), message_name_filter_list=list(TOPICS))
    for d in log.data_list:
        if d.name in ("camera_capture", "camera_trigger"):
            keep = np.ones(len(d.data["timestamp"]), dtype=bool)
            keep[drop] = False
            d.data = {k: v[keep] for k, v in d.data.items()}
    out = tmp_path / "fewer-photos.ulg"
    log.write_ulog(str(out))
    return out


def test_refly_images_the_gaps(tmp_path: Path, plan_dir: Path) -> None:
    fewer = _without_photos(tmp_path, slice(20, 27))
    report = flown([fewer], plan_dir, refly_dir=tmp_path / "refly")
    assert report["gaps_tolerant"]["count"] >= 1
    assert report["imaged_fraction_tolerant"] < 0.97
    refly = report["refly"]
    assert refly["written"] and refly["coverage_fraction"] >= 0.995
    # the refly mission's imaging legs (as PX4 flies them) cover what the flight left
    again = read_plan_dir(tmp_path / "refly")
    (sortie,) = again.vehicles[0].sorties
    doc = json.loads((plan_dir / "flown.geojson").read_text())
    gaps = [
        shape(f["geometry"])
        for f in doc["features"]
        if f["properties"]["role"] == "gap" and f["properties"]["strip_factor"] > 1
    ]
    imaged = measure.footprint(list(sortie.legs), again.spacing_m)
    for g in gaps:
        local = again.frame.geometry_to_local(g)
        assert imaged.intersection(local).area >= 0.99 * local.area


def test_no_refly_without_gaps(tmp_path: Path, plan_dir: Path) -> None:
    report = flown([LOG], plan_dir, refly_dir=tmp_path / "refly", write=False)
    assert report["refly"] == {"written": False, "reason": "no gaps to image"}
    assert not (tmp_path / "refly").exists()


def test_px4_parameters_asked_for_are_checked_against_the_log() -> None:
    from missions.flight.report import _param_errors

    log = read_flight(LOG)
    assert log.parameters["NPFG_PERIOD"] == pytest.approx(10.0)  # PX4's own: nothing was set
    assert _param_errors(log, {"NPFG_PERIOD": "10"}, None) is None
    assert _param_errors(log, {"NPFG_PERIOD": "5"}, None) == (
        "PX4 flew with NPFG_PERIOD = 10, not 5"
    )
    assert _param_errors(log, {"NPFG_PERIODX": "5"}, "stopped") == (
        "stopped; PX4 has no parameter NPFG_PERIODX"
    )


def test_the_transects_of_the_committed_flight() -> None:
    plan = read_plan_dir(DATA)
    log = read_flight(LOG)
    lines = measure.transects(plan.vehicles[0].sorties[0].legs)
    assert len(lines) == 5  # the plan's five lanes, each one straight imaging leg
    x, y = plan.frame.to_local(log.track_lon, log.track_lat)
    errors = measure.transect_errors(log.track_t, np.column_stack((x, y)), lines)
    assert all(e is not None for e in errors)
    # 5 m/s from the west, PX4's own tuning: within 4 m of every line from its first metre
    assert all(abs(e["xte_first_m"]) <= e["xte_max_m"] + 1e-9 < 4.0 for e in errors)
    # in the order flown
    assert [e["t_first_s"] for e in errors] == sorted(e["t_first_s"] for e in errors)


def test_imaging_legs_follow_the_plans_switch_distance(tmp_path: Path) -> None:
    from missions.cli.main import main as swathwing

    legs = {}
    for switch in (25, 15):
        out = tmp_path / f"s{switch}"
        args = ["plan", str(DATA / "field.geojson"), "-o", str(out), "--no-preview", "--quiet"]
        assert swathwing([*args, "--spacing", "50", "--switch-distance", str(switch)]) == 0
        plan = read_plan_dir(out)
        assert plan.summary["switch_distance_m"] == switch
        legs[switch] = measure.transects(plan.vehicles[0].sorties[0].legs)
    # the camera items sit 10 m closer to the transects' ends: the imaging legs do not move
    assert len(legs[25]) == len(legs[15]) == 5
    for a, b in zip(legs[25], legs[15], strict=True):
        assert np.allclose(np.asarray(a.coords), np.asarray(b.coords), atol=0.01)

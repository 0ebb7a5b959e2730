"""Real PX4 v1.16 SITL in the loop: a short survey flight, what its log shows, refusals.

Skipped without a PX4 SITL build ($SWATHWING_PX4, or ../shared/px4-sitl beside the
repository). PX4 instances 20-29 only; about a minute of wall time at 12x.
"""

from __future__ import annotations

import json
import socket
from pathlib import Path

import pytest
from flight_helpers import FIRST_INSTANCE, plan_small

from missions.files.mission import read_plan_items
from missions.flight import FlightError, flown, simulate
from missions.flight.fly import fly_sortie
from missions.flight.sitl import Sitl, find_px4
from missions.item import DO_LAND_START, NAV_RETURN_TO_LAUNCH, MissionItem


def test_a_short_flight_in_wind_images_the_field(small_flight: tuple[Path, dict]) -> None:
    out, report = small_flight
    (v,) = report["vehicles"]
    assert v["armed"] and v["landed"], v["error"]
    assert v["sorties"][0]["mission_finished"]
    assert report["imaged_fraction_tolerant"] >= 0.999
    assert report["imaged_fraction"] >= 0.99
    assert v["photos"] >= v["planned_photos"] * 0.95
    assert v["flight_time_s"] > v["planned_flight_time_s"]  # the plan assumes calm air
    assert v["xte_max_m"] < 8.0
    assert report["simulation"]["wind"]["east_mps"] == pytest.approx(5.0)
    written = json.loads((out / "flown.json").read_text())
    for key in ("imaged_fraction", "imaged_fraction_tolerant", "vehicles"):
        assert written[key] == report[key]
    for key in ("id", "armed", "landed", "imaged_fraction", "xte_max_m", "flight_time_s"):
        assert key in written["vehicles"][0]
    assert "planned_flight_time_s" in written["vehicles"][0]
    assert (out / "flown.geojson").is_file()
    assert (out / "logs" / "vehicle-1.ulg").is_file()


def test_the_plans_predicted_figure_is_what_the_flight_images(
    small_flight: tuple[Path, dict],
) -> None:
    # the plan's own prediction of the photos' figure (strips one spacing wide: PX4's tracking
    # error opens thin seams where adjacent strips only touch) holds within 0.3 %; the file's
    # geometry (coverage_fraction) claims 100 %
    out, report = small_flight
    summary = json.loads((out / "summary.json").read_text())
    predicted = summary["predicted_imaged_fraction"]
    assert report["predicted_imaged_fraction"] == predicted
    assert predicted < summary["coverage_fraction"]
    assert report["imaged_fraction"] == pytest.approx(predicted, abs=0.003)
    # in 5 m/s of wind 3.4 m was flown (calm: 2.0 m here, 2.7 m over farm-u-pond: PX4 wanders
    # +-1-2.6 m along every leg, lead-in or not; px4-facts.md)
    assert report["xte_max_m"] <= 4.5


def test_flown_on_the_flights_log_agrees_with_simulate(small_flight: tuple[Path, dict]) -> None:
    out, report = small_flight
    again = flown([out / "logs" / "vehicle-1.ulg"], out, write=False)
    for key in ("imaged_fraction", "imaged_fraction_tolerant", "imaged_fraction_track"):
        assert again[key] == pytest.approx(report[key], abs=0.002)
    assert again["photos"] == report["photos"]
    assert again["vehicles"][0]["flight_time_s"] == report["vehicles"][0]["flight_time_s"]


def test_a_team_flies_its_sorties_in_order_all_at_once(px4: Path, tmp_path: Path) -> None:
    # two vehicles, each with two sorties (a 5.5 min endurance): about 65 s wall
    out = plan_small(
        tmp_path / "team", "--vehicles", "2", "--endurance", "5.5", "--altitude-step", "20"
    )
    report = simulate(out, px4=px4, speed_factor=12, first_instance=FIRST_INSTANCE + 3)
    assert [v["id"] for v in report["vehicles"]] == [1, 2]
    for v in report["vehicles"]:
        assert v["sysid"] == FIRST_INSTANCE + 3 + v["id"]
        assert [s["sortie"] for s in v["sorties"]] == [1, 2]
        assert v["armed"] and v["landed"], v["error"]
        assert all(s["mission_finished"] for s in v["sorties"])
    assert report["imaged_fraction_tolerant"] >= 0.999
    logs = sorted((out / "logs").glob("*.ulg"))
    assert [p.name for p in logs] == [f"vehicle-{k}-sortie-{j}.ulg" for k in (1, 2) for j in (1, 2)]
    # vehicle 2's logs first: matched by their sysids, each vehicle's in the order given
    again = flown([logs[2], logs[0], logs[3], logs[1]], out, write=False)
    assert again["imaged_fraction"] == pytest.approx(report["imaged_fraction"], abs=0.002)
    assert [v["photos"] for v in again["vehicles"]] == [v["photos"] for v in report["vehicles"]]


def test_a_mission_without_landing_is_refused_with_px4s_reason(px4: Path, tmp_path: Path) -> None:
    out = plan_small(tmp_path / "small")
    items, doc = read_plan_items(out / "vehicle-1.plan")
    cut = next(k for k, it in enumerate(items) if it.command == DO_LAND_START)
    rtl = MissionItem(command=NAV_RETURN_TO_LAUNCH, frame=2)
    home = tuple(doc["mission"]["plannedHomePosition"])
    with Sitl([home], px4=px4, first=FIRST_INSTANCE + 1, speed_factor=12, timeout_s=120) as sitl:
        r = fly_sortie(
            sitl.instances[0],
            items[:cut] + [rtl],
            1,
            tmp_path / "x.ulg",
            sim_limit_s=60,
            arm_wait_s=10,
        )
    assert r.uploaded and not r.armed and r.log is None, r.error
    # PX4 accepts the upload; its feasibility check says why on its console only
    assert "PX4 refused to arm" in r.error
    assert "Landing waypoint/pattern required" in r.error


def test_busy_ports_are_refused(px4: Path) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 14580 + FIRST_INSTANCE + 2))
        sitl = Sitl([(52.0, 5.0, 0.0)], px4=px4, first=FIRST_INSTANCE + 2)
        with pytest.raises(FlightError, match="port 14602 on 127.0.0.1 is in use"), sitl:
            pass


def test_a_missing_px4_build(tmp_path: Path) -> None:
    with pytest.raises(FlightError, match="not a PX4 SITL build"):
        find_px4(tmp_path)


def test_every_px4_is_bounded_and_leaves_nothing_behind(px4: Path) -> None:
    sitl = Sitl([(52.0, 5.0, 0.0)], px4=px4, first=FIRST_INSTANCE + 4, timeout_s=8)
    with sitl:
        (inst,) = sitl.instances
        assert inst.alive() and (inst.workdir / "px4.out").is_file()
        # loopback only: every port PX4 opened is on 127.0.0.1
        assert "MAVLink only on localhost" in inst.console()
        inst.process.wait(30)  # `timeout` ends it (SIGINT, then SIGKILL 10 s later)
        assert inst.process.returncode == 124
    assert not inst.workdir.exists()

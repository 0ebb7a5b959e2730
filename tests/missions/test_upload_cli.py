"""`swathwing upload` as an operator runs it, against MAVSDK's MissionRawServer as the vehicle."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

# peer quiets MAVSDK in this process (the stand-in's log is kept in MAVSDK_LOG, not printed).
from peer import MAVSDK_LOG, TcpHangUp

from missions.files.mission import read_plan_items, write_plan
from missions.item import NAV_LAND, NAV_TAKEOFF, NAV_WAYPOINT, MissionItem
from missions.link.contract import to_wire
from missions.link.standin import StandInVehicle

DATA = Path(__file__).resolve().parents[1] / "data"
EXE = Path(sys.executable).with_name("swathwing")


def run(*args, timeout=120):
    return subprocess.run(
        [str(EXE), *map(str, args)], capture_output=True, text=True, timeout=timeout
    )


def test_plan_then_upload_to_the_peer(tmp_path, capfd):
    out = tmp_path / "out"
    assert run("plan", DATA / "thesis-spiral.geojson", "-o", out, "--no-preview").returncode == 0
    peer = StandInVehicle(1, "udpin")
    try:
        r = run("upload", out, "--connect", peer.gcs_url, "--timeout", "10")
        assert r.returncode == 0, r.stdout + r.stderr + "\n".join(MAVSDK_LOG)
        assert "verified" in r.stdout
        sent = to_wire(read_plan_items(out / "vehicle-1.plan")[0])
        got = peer.received()
        assert len(got) == len(sent)
        for a, b in zip(got, sent, strict=True):
            assert (a.command, a.frame, a.x, a.y) == (b.command, b.frame, b.x, b.y)
    finally:
        peer.close()
    out, err = capfd.readouterr()
    assert "MAVSDK" not in out + err  # the in-process stand-in's MAVSDK stayed quiet


def test_upload_to_nobody_fails_in_bounded_time(tmp_path):
    out = tmp_path / "out"
    assert run("plan", DATA / "thesis-spiral.geojson", "-o", out, "--no-preview").returncode == 0
    r = run("upload", out, "--connect", "udpout:127.0.0.1:9", "--timeout", "2", timeout=60)
    assert r.returncode != 0
    assert "not verified" in r.stderr and "FAILED" in r.stdout


def test_upload_over_a_tcp_link_the_vehicle_closes_fails_naming_it(tmp_path):
    items = [
        MissionItem(NAV_TAKEOFF, (15.0, 0.0, 0.0, 0.0), 47.3977, 8.5456, 60.0),
        MissionItem(NAV_WAYPOINT, lat=47.3987, lon=8.5456, alt=80.0),
        MissionItem(NAV_LAND, lat=47.3977, lon=8.5456, alt=0.0),
    ]
    write_plan(tmp_path / "vehicle-1.plan", items, home=(47.3977, 8.5456, 488.0), cruise_speed=15)
    server = TcpHangUp()
    try:
        t0 = time.monotonic()
        r = run("upload", tmp_path, "--connect", server.gcs_url, "--timeout", "30", timeout=60)
        assert time.monotonic() - t0 < 20  # not the 30 s heartbeat timeout
    finally:
        server.close()
    assert r.returncode == 1, r.stdout + r.stderr
    assert f"link {server.gcs_url} closed by the vehicle" in r.stdout
    assert "1 of 1 vehicles not verified" in r.stderr
    assert "TCP socket" not in r.stdout + r.stderr  # pymavlink's own messages about it


def test_upload_errors_are_one_line(tmp_path):
    r = run("upload", tmp_path, "--connect", "udpout:127.0.0.1:9")
    assert r.returncode == 2 and "no vehicle-<k>.plan files" in r.stderr
    assert r.stderr.count("\n") == 1
    r = run("upload", tmp_path, "--connect", "udpout:127.0.0.1:9", "--sysid", "one=2")
    assert r.returncode == 2 and "expected K=ID" in r.stderr

"""`swathwing upload` as an operator runs it, against MAVSDK's MissionRawServer as the vehicle."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from missions.formats import read_plan_items
from missions.standin import StandInVehicle
from missions.upload import to_wire

DATA = Path(__file__).resolve().parents[1] / "data"
EXE = Path(sys.executable).with_name("swathwing")


def run(*args, timeout=120):
    return subprocess.run(
        [str(EXE), *map(str, args)], capture_output=True, text=True, timeout=timeout
    )


def test_plan_then_upload_to_the_peer(tmp_path):
    out = tmp_path / "out"
    assert run("plan", DATA / "thesis-spiral.geojson", "-o", out, "--no-preview").returncode == 0
    peer = StandInVehicle(1, "udpin")
    try:
        r = run("upload", out, "--connect", peer.gcs_url, "--timeout", "10")
        assert r.returncode == 0, r.stdout + r.stderr
        assert "verified" in r.stdout
        sent = to_wire(read_plan_items(out / "vehicle-1.plan")[0])
        got = peer.received()
        assert len(got) == len(sent)
        for a, b in zip(got, sent, strict=True):
            assert (a.command, a.frame, a.x, a.y) == (b.command, b.frame, b.x, b.y)
    finally:
        peer.close()


def test_upload_to_nobody_fails_in_bounded_time(tmp_path):
    out = tmp_path / "out"
    assert run("plan", DATA / "thesis-spiral.geojson", "-o", out, "--no-preview").returncode == 0
    r = run("upload", out, "--connect", "udpout:127.0.0.1:9", "--timeout", "2", timeout=60)
    assert r.returncode != 0
    assert "not verified" in r.stderr and "FAILED" in r.stdout


def test_upload_errors_are_one_line(tmp_path):
    r = run("upload", tmp_path, "--connect", "udpout:127.0.0.1:9")
    assert r.returncode == 2 and "no vehicle-<k>.plan files" in r.stderr
    assert r.stderr.count("\n") == 1
    r = run("upload", tmp_path, "--connect", "udpout:127.0.0.1:9", "--sysid", "one=2")
    assert r.returncode == 2 and "expected K=ID" in r.stderr

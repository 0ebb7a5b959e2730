"""Stand-in vehicles for a rehearsal: `missions.link.standin.serve`, uploaded to as an operator would.

All on 127.0.0.1, on free ports (never 14540, which a simulator may hold), bounded in time, and
every stand-in stopped at the end.
"""

from __future__ import annotations

import io
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from mavsdk import Configuration, Mavsdk
from peer import HOST, MAVSDK_LOG, _wire

from missions.errors import MissionError
from missions.item import (
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    NAV_LAND,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    MissionItem,
)
from missions.link.contract import fence_items, to_wire
from missions.link.mavlink import upload_team
from missions.link.mavsdk_log import quiet_mavsdk
from missions.link.readback import compare
from missions.link.standin import serve

ROOT = Path(__file__).resolve().parents[2]
NOFLY = [[(47.3990, 8.5460), (47.3995, 8.5460), (47.3995, 8.5468), (47.3990, 8.5468)]]


def lanes(n: int, shift: float = 0.0) -> list[MissionItem]:
    """n items: a takeoff, waypoints zig-zagging north, a landing."""
    lat0, lon0 = 47.397742 + shift, 8.545594
    items = [MissionItem(NAV_TAKEOFF, (15.0, 0.0, 0.0, float("nan")), lat0, lon0, 60.0)]
    for k in range(n - 2):
        lon = lon0 + (0.004 if k % 4 in (1, 2) else 0.0)
        items.append(MissionItem(NAV_WAYPOINT, (0.0, 10.0, 0.0, 0.0), lat0 + 1e-4 * k, lon, 80.0))
    items.append(MissionItem(NAV_LAND, lat=lat0, lon=lon0, alt=0.0))
    return items


def free_port_pair() -> int:
    """P such that UDP ports P and P + 1 on 127.0.0.1 were both free a moment ago."""
    for _ in range(100):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as a:
            a.bind((HOST, 0))
            port = a.getsockname()[1]
            if port >= 65535:
                continue
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as b:
                try:
                    b.bind((HOST, port + 1))
                except OSError:
                    continue
                return port
    raise RuntimeError("no two consecutive free UDP ports")


@pytest.fixture
def base_port() -> int:
    return free_port_pair()


@pytest.fixture
def stop() -> Iterator[threading.Event]:
    """Set at the end whatever happens, so that a serve() thread never outlives its test."""
    event = threading.Event()
    try:
        yield event
    finally:
        event.set()


def urls(base_port: int, count: int) -> list[str]:
    """How the ground station listens for stand-ins base_port.. (as for PX4 SITL)."""
    return [f"udpin:{HOST}:{base_port + i}" for i in range(count)]


def test_serve_takes_a_team_upload_and_returns_what_it_got(
    base_port: int, stop: threading.Event
) -> None:
    out = io.StringIO()
    got: list[dict] = []
    th = threading.Thread(
        target=lambda: got.append(serve(2, base_port, out=out, quiet=False, stop=stop)),
        daemon=True,
    )
    th.start()
    plans = {1: lanes(183), 2: lanes(40, 0.01)}
    results = upload_team(plans, urls(base_port, 2), fence={2: NOFLY}, timeout_s=10.0)
    assert [r.ok for r in results] == [True, True], results
    stop.set()
    th.join(timeout=10.0)
    assert not th.is_alive() and len(got) == 1
    received = got[0]
    assert sorted(received) == [1, 2]
    assert sorted(received[1]) == [MISSION_TYPE_MISSION]
    (mission,) = received[1][MISSION_TYPE_MISSION]
    assert compare(to_wire(plans[1]), [_wire(it) for it in mission]) is None
    (fence,) = received[2][MISSION_TYPE_FENCE]
    fence_wire = to_wire(fence_items(NOFLY), MISSION_TYPE_FENCE)
    assert compare(fence_wire, [_wire(it) for it in fence], "fence") is None
    lines = out.getvalue().splitlines()
    assert "sysid 1: received mission, 183 items" in lines
    assert "sysid 2: received mission, 40 items" in lines
    assert "sysid 2: received fence, 4 items" in lines
    assert lines[-1].startswith("stopped after")
    # Stopped means silent: no stand-in heartbeat (1 Hz) reaches its port any more.
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((HOST, base_port))
        s.settimeout(1.5)
        with pytest.raises(TimeoutError):
            s.recvfrom(65535)


def test_serve_ends_after_its_seconds(base_port: int) -> None:
    out = io.StringIO()
    t0 = time.monotonic()
    assert serve(1, base_port, seconds=0.3, out=out, quiet=False) == {1: {}}
    assert time.monotonic() - t0 < 5.0
    assert out.getvalue().splitlines()[0] == (
        f"sysid 1: stand-in vehicle sending to udp {HOST}:{base_port}"
    )


def test_serve_as_a_process_stops_on_sigterm(base_port: int) -> None:
    code = "import sys; from missions.link.standin import serve; serve(2, int(sys.argv[1]), seconds=60)"
    proc = subprocess.Popen(
        [sys.executable, "-c", code, str(base_port)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    lines: queue.SimpleQueue[str] = queue.SimpleQueue()
    reader = threading.Thread(target=lambda: [lines.put(ln) for ln in proc.stdout], daemon=True)
    reader.start()

    def wait_for(text: str, timeout_s: float = 15.0) -> None:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                line = lines.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                raise AssertionError(f"serve() never printed {text!r}") from None
            if text in line:
                return

    try:
        wait_for("ready")
        results = upload_team({1: lanes(30), 2: lanes(20)}, urls(base_port, 2), timeout_s=10.0)
        assert [r.ok for r in results] == [True, True], results
        wait_for("received mission")
        wait_for("received mission")
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10.0) == 0, proc.stderr.read()
        wait_for("stopped after", 5.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        reader.join(timeout=5.0)
        proc.stdout.close()
        proc.stderr.close()


def test_serve_refuses_what_cannot_be_laid_out() -> None:
    with pytest.raises(MissionError, match="1 to 254"):
        serve(0)
    with pytest.raises(MissionError, match="not all UDP ports"):
        serve(3, 65534)


def mavsdk_error() -> None:
    """Make MAVSDK log one error ("Unknown protocol") from this thread."""
    cfg = Configuration.create_manual(245, 190, False)
    mavsdk = Mavsdk(cfg)
    cfg.destroy()
    try:
        assert int(mavsdk.add_any_connection("bogus://nowhere")) != 0
    finally:
        mavsdk.destroy()


def test_quiet_mavsdk_adds_to_the_one_hook_and_overrides_nobody(
    base_port: int, capfd: pytest.CaptureFixture[str]
) -> None:
    mine: list[str] = []
    quiet_mavsdk(mine)
    quiet_mavsdk(mine)  # the same list again: kept once
    serve(1, base_port, seconds=0.1, out=io.StringIO())  # quiet: quiet_mavsdk() once more
    MAVSDK_LOG.clear()
    mavsdk_error()
    assert mine == ["ERROR: Unknown protocol"]
    assert MAVSDK_LOG == ["ERROR: Unknown protocol"]  # the tests' own list still keeps it
    out, err = capfd.readouterr()
    assert "Unknown protocol" not in out + err

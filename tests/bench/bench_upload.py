"""Upload benchmark: missions.link.mavlink.upload_team against stand-in vehicles in their own processes.

    .venv/bin/python tests/bench/bench_upload.py [--reps 5] [--profile] [--only NAME]

Each stand-in (missions.link.standin.StandInVehicle: MAVSDK's MissionRawServer as an autopilot, PX4's
0.25 s retry) runs in a process of its own, as a real vehicle does, and sends its MAVLink to a
UDP port on 127.0.0.1 where we listen (udpin, as for PX4 SITL); one link per vehicle.

- "2000 items": one vehicle, 2000 items uploaded and read back, pymavlink and MAVSDK backends.
- "team": 1 vehicle, then 5 vehicles in parallel, 500 items each (a realistic PX4 mission).
  The issue's bar: 5 vehicles take <= 2x one vehicle's time.

Per case, the median over --reps runs of:
- wall: the whole upload_team call given URLs, heartbeat discovery included (up to 1 s: the
  stand-ins beat at 1 Hz);
- no-disc: the upload_team call given links that have already heard every vehicle (pymavlink;
  for MAVSDK, which takes URLs only, the longest per-vehicle time after its heartbeat);
- our CPU and the stand-ins' CPU (all their processes) during the call, per item moved (one
  item uploaded or read back), and the 1-minute load average after the case: the machine may
  be shared, and another process on a core changes every figure.

--profile: cProfile of our side (every thread) for the 5-vehicle pymavlink case.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import math
import os
import pstats
import socket
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from missions.item import (  # noqa: E402
    DO_SET_CAM_TRIGG_DIST,
    NAV_LAND,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    MissionItem,
)
from missions.link.contract import UploadResult  # noqa: E402
from missions.link.mavlink import Link, upload_team  # noqa: E402

HOST = "127.0.0.1"
TICKS = os.sysconf("SC_CLK_TCK")
# One stand-in per process; it runs until its stdin closes.
STANDIN = (
    "import sys\n"
    "from missions.link.mavsdk_log import quiet_mavsdk\n"
    "from missions.link.standin import StandInVehicle\n"
    "quiet_mavsdk([])\n"
    "v = StandInVehicle(int(sys.argv[1]), 'udpout', int(sys.argv[2]))\n"
    "print('ready', flush=True)\n"
    "sys.stdin.read()\n"
    "v.close()\n"
)


def survey(n: int, shift: float = 0.0) -> list[MissionItem]:
    """A fixed-wing survey of n items: takeoff, lanes with the camera on and off, landing."""
    lat0, lon0 = 47.397742 + shift, 8.545594
    items = [MissionItem(NAV_TAKEOFF, (15.0, 0.0, 0.0, math.nan), lat0, lon0, 60.0)]
    k = 0
    while len(items) < n - 1:
        lane, step = divmod(k, 4)
        lat, lon = lat0 + 0.0003 * lane, lon0 + (0.004 if step in (1, 2) else 0.0)
        if step in (1, 3):
            trigger = 22.5 if step == 1 else 0.0
            items.append(MissionItem(DO_SET_CAM_TRIGG_DIST, (trigger, 0.0, 1.0, 0.0), frame=2))
        else:
            items.append(MissionItem(NAV_WAYPOINT, (0.0, 10.0, 0.0, math.nan), lat, lon, 80.0))
        k += 1
    items.append(MissionItem(NAV_LAND, (0.0, 0.0, 0.0, math.nan), lat0, lon0, 0.0))
    return items


def free_ports(n: int) -> list[int]:
    """n UDP ports on 127.0.0.1 that were free a moment ago."""
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    try:
        for s in socks:
            s.bind((HOST, 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of process `pid` so far (all its threads)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS


@contextmanager
def standins(count: int) -> Iterator[tuple[list[int], list[subprocess.Popen[str]]]]:
    """`count` stand-ins (sysid 1..count), each in its own process: their ports and processes."""
    ports = free_ports(count)
    procs = []
    try:
        for i, port in enumerate(ports):
            procs.append(
                subprocess.Popen(
                    [sys.executable, "-c", STANDIN, str(i + 1), str(port)],
                    cwd=ROOT,
                    stdin=subprocess.PIPE,
                    stdout=subprocess.PIPE,
                    text=True,
                )
            )
        for p in procs:
            assert p.stdout is not None and p.stdout.readline().strip() == "ready"
        yield ports, procs
    finally:
        for p in procs:
            if p.stdin is not None:
                p.stdin.close()
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            if p.stdout is not None:
                p.stdout.close()


def measure(
    call: Callable[[], list[UploadResult]], procs: list[subprocess.Popen[str]]
) -> tuple[float, float, float, list[UploadResult]]:
    """(wall s, our CPU s, the stand-ins' CPU s, results) of one call."""
    peers0 = sum(cpu_s(p.pid) for p in procs)
    cpu0, t0 = time.process_time(), time.perf_counter()
    results = call()
    wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    peers = sum(cpu_s(p.pid) for p in procs) - peers0
    bad = [r for r in results if not r.ok]
    if bad:
        raise SystemExit(f"upload failed: {bad}")
    return wall, cpu, peers, results


def run_case(name: str, count: int, n: int, via: str, reps: int) -> dict[str, float]:
    """Median figures of `reps` uploads of n items to each of `count` stand-ins."""
    plans = {s: survey(n, 0.01 * s) for s in range(1, count + 1)}
    moved = 2 * n * count
    rows: dict[str, list[float]] = {"wall": [], "no-disc": [], "cpu": [], "peer cpu": []}
    with standins(count) as (ports, procs):
        urls = [f"udpin:{HOST}:{p}" for p in ports]
        for _ in range(reps):
            wall, cpu, peer_cpu, results = measure(
                lambda: upload_team(plans, urls, via=via),
                procs,  # type: ignore[arg-type]
            )
            rows["wall"].append(wall)
            if via == "pymavlink":
                links = [Link(u) for u in urls]
                try:
                    for s, link in enumerate(links, 1):
                        assert link.wait_vehicle(s, 5.0) is not None, f"no heartbeat from {s}"
                    nodisc, cpu, peer_cpu, _ = measure(
                        lambda ls=links: upload_team(plans, ls), procs
                    )
                finally:
                    for link in links:
                        link.close()
            else:
                nodisc = max(r.seconds for r in results)
            rows["no-disc"].append(nodisc)
            rows["cpu"].append(cpu)
            rows["peer cpu"].append(peer_cpu)
    load = os.getloadavg()[0]
    med = {k: statistics.median(v) for k, v in rows.items()}
    spread = {k: (min(v), max(v)) for k, v in rows.items()}
    print(
        f"{name:<24} wall {med['wall']:6.3f} s ({spread['wall'][0]:.3f}-{spread['wall'][1]:.3f})"
        f"  no-disc {med['no-disc']:6.3f} s ({spread['no-disc'][0]:.3f}-"
        f"{spread['no-disc'][1]:.3f})"
        f"  CPU ours {1e6 * med['cpu'] / moved:5.0f} us/item"
        f"  stand-ins {1e6 * med['peer cpu'] / moved:5.0f} us/item  (load {load:.1f})",
        flush=True,
    )
    return med


@contextmanager
def profiling_threads(profiles: list[cProfile.Profile]) -> Iterator[None]:
    """Every thread started inside runs under a cProfile of its own, appended to `profiles`."""
    original = threading.Thread.run

    def run(self: threading.Thread) -> None:
        prof = cProfile.Profile(time.thread_time)
        profiles.append(prof)
        prof.runcall(original, self)

    threading.Thread.run = run  # type: ignore[method-assign]
    try:
        yield
    finally:
        threading.Thread.run = original  # type: ignore[method-assign]


def profile_team(count: int, n: int) -> None:
    """cProfile of upload_team (all our threads) for `count` stand-ins, n items each."""
    plans = {s: survey(n, 0.01 * s) for s in range(1, count + 1)}
    with standins(count) as (ports, _):
        profiles: list[cProfile.Profile] = []
        with profiling_threads(profiles):
            links = [Link(f"udpin:{HOST}:{p}") for p in ports]
            try:
                for s, link in enumerate(links, 1):
                    assert link.wait_vehicle(s, 5.0) is not None
                main = cProfile.Profile(time.thread_time)
                profiles.append(main)
                results = main.runcall(upload_team, plans, links)
            finally:
                for link in links:
                    link.close()
        assert all(r.ok for r in results), results
    buf = io.StringIO()
    stats = pstats.Stats(profiles[0], stream=buf)
    for prof in profiles[1:]:
        stats.add(prof)
    stats.sort_stats("tottime").print_stats(25)
    print(buf.getvalue())


def main() -> None:
    """Run the cases and print their figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--profile", action="store_true", help="profile the 5-vehicle case only")
    ap.add_argument("--only", choices=["2000", "team"], help="run one group of cases")
    args = ap.parse_args()
    if args.profile:
        profile_team(5, 500)
        return
    print(f"{os.cpu_count()} CPUs; median of {args.reps} runs (min-max)")
    if args.only in (None, "2000"):
        for via in ("pymavlink", "mavsdk"):
            run_case(f"2000 items, {via}", 1, 2000, via, args.reps)
    if args.only in (None, "team"):
        for via in ("pymavlink", "mavsdk"):
            one = run_case(f"1 x 500 items, {via}", 1, 500, via, args.reps)
            five = run_case(f"5 x 500 items, {via}", 5, 500, via, args.reps)
            print(
                f"{'':<24} 5 vehicles / 1: wall {five['wall'] / one['wall']:.2f}x, "
                f"no-disc {five['no-disc'] / one['no-disc']:.2f}x (bar: <= 2x)",
                flush=True,
            )


if __name__ == "__main__":
    main()

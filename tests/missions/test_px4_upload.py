"""Upload to a real PX4 v1.16 autopilot (SITL): accepted, read back and verified.

The readback rules of `missions.link.readback` are checked against what PX4 really keeps, a team
of three is uploaded to three PX4 instances with its no-fly fences, and one mission goes through
a relay that loses, duplicates and reorders datagrams both ways. PX4 comes from $SWATHWING_PX4
or ../shared/px4-sitl; without one these tests skip. PX4 instances 30-33 are this module's.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from peer import UdpProxy

from missions.cli.main import main as swathwing
from missions.errors import MissionError
from missions.files.mission import load_plans
from missions.item import MISSION_TYPE_MISSION, MissionItem
from missions.link.contract import Timing, to_wire
from missions.link.mavlink import Link, _Vehicle, upload_team
from missions.link.readback import HEADING_TOL_DEG, compare, px4_stored

FIRST = 30
EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "farm-u-pond.geojson"


def _sitl(homes: list[tuple[float, float, float]]) -> object:
    from missions.flight.sitl import Sitl, find_px4

    try:
        find_px4()
    except MissionError as e:
        pytest.skip(f"no PX4 SITL build: {e}")
    return Sitl(homes, first=FIRST, speed_factor=1.0, timeout_s=300.0)


def _url(inst: object) -> str:
    # PX4 instances from 10 on send their API link to 14549 until a ground station writes to
    # them: we write first, to the port PX4 listens on
    return f"udpout:127.0.0.1:{inst.px4_port}"  # type: ignore[attr-defined]


def _homes(out: Path) -> list[tuple[float, float, float]]:
    plans = sorted(out.glob("vehicle-*.plan"))
    return [tuple(json.loads(p.read_text())["mission"]["plannedHomePosition"]) for p in plans]


@pytest.fixture(scope="module")
def team_plan(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("px4-team") / "out"
    code = swathwing(
        [
            "plan",
            str(EXAMPLE),
            "-o",
            str(out),
            "--spacing",
            "50",
            "--turn-radius",
            "45",
            "--vehicles",
            "3",
            "--no-preview",
            "--quiet",
        ]
    )
    assert code == 0
    return out


def _every_slot() -> list[MissionItem]:
    """Items of the commands a survey mission uses, with a value in every param slot."""
    lat, lon = -31.95, 115.85
    values = [(1.5, 2.5, 3.5, -45.0), (0.3, 7.25, 400.0, 725.0), (math.nan,) * 4]
    items = [MissionItem(22, (15.0, 0.0, 0.0, 0.0), lat, lon, 50.0)]
    for k, command in enumerate((22, 16, 31, 21, 17, 19)):  # takeoff .. loiter time
        for p in values:
            items.append(MissionItem(command, p, lat + 1e-3 * k, lon + 1e-4, 77.7))
    for command in (178, 189, 206, 177):  # speed, land start, camera, jump
        for p in values:
            items.append(MissionItem(command, p, frame=2))
    return items + [MissionItem(21, (0.0, 0.0, 0.0, 0.0), lat, lon, 0.0)]


def test_px4_keeps_what_the_readback_rules_say() -> None:
    items = _every_slot()
    with _sitl([(-31.95, 115.85, 0.0)]) as sitl:
        inst = sitl.instances[0]
        with Link(_url(inst)) as link:
            compid = link.wait_vehicle(inst.sysid, 20.0)
            assert compid is not None
            v = _Vehicle(link, inst.sysid, compid, Timing())
            wire = to_wire(items)
            assert v.upload(wire, lambda k: None)
            got = v.download(MISSION_TYPE_MISSION, lambda k: None)
    assert compare(wire, got) is None
    changed = 0
    for s, g in zip(wire, got, strict=True):
        k = px4_stored(s)
        for name in ("param1", "param2", "param3", "param4", "z"):
            a, b = getattr(k, name), getattr(g, name)
            same = a == b or (math.isnan(a) and math.isnan(b))
            heading = abs((a - b + 180.0) % 360.0 - 180.0) <= HEADING_TOL_DEG
            assert same or heading, (s.seq, s.command, name, getattr(s, name), a, b)
            changed += not (getattr(s, name) == b or (math.isnan(b) and math.isnan(a)))
        assert (g.x, g.y, g.command) == (s.x, s.y, s.command)
    assert changed > 20  # PX4 really does normalise: an echo would not pass the loop above


def test_team_of_three_uploaded_to_three_px4_with_fences(
    team_plan: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    homes = _homes(team_plan)
    assert len(homes) == 3
    with _sitl(homes) as sitl:
        args = ["upload", str(team_plan), "--fence", "--quiet"]
        for k, inst in enumerate(sitl.instances):
            args += ["--connect", _url(inst), "--sysid", f"{k + 1}={inst.sysid}"]
        code = swathwing(args)
    out = capsys.readouterr().out
    assert code == 0, out
    rows = [line.split() for line in out.splitlines() if line.strip().endswith("verified")]
    assert len(rows) == 3
    assert all(int(r[1]) > 50 and int(r[2]) > 0 for r in rows)  # mission and fence items


def test_upload_through_a_lossy_relay_to_px4(team_plan: Path) -> None:
    plans, _ = load_plans(team_plan)
    items = plans[1]
    with _sitl(_homes(team_plan)[:1]) as sitl:
        inst = sitl.instances[0]
        proxy = UdpProxy(
            seed=16, loss=0.2, dup=0.1, reorder=0.1, vehicle=("127.0.0.1", inst.px4_port)
        )
        try:
            results = upload_team({inst.sysid: items}, [proxy.gcs_url], timeout_s=20.0)
        finally:
            proxy.close()
    assert results[0].ok, results[0].error
    assert proxy.stats["lost"] > 50 and proxy.stats["dup"] > 20 and proxy.stats["held"] > 20

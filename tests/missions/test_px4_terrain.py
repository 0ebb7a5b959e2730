"""A terrain-following (AMSL) mission uploaded to a real PX4 v1.16 (SITL) and read back.

PX4 comes from $SWATHWING_PX4 or ../shared/px4-sitl; without one the test skips. PX4 instance
60 is this module's. Home is the launch point at its ground height from the DEM, as
`plannedHomePosition` says.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from missions.cli.main import main as swathwing
from missions.errors import MissionError
from missions.files.mission import load_plans
from missions.item import MISSION_TYPE_MISSION, NAV_WAYPOINT
from missions.link.contract import Timing, to_wire
from missions.link.mavlink import Link, _Vehicle
from missions.link.readback import compare

FIRST = 60
EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "hilly.geojson"


def test_px4_keeps_amsl_items_as_sent(tmp_path: Path) -> None:
    from missions.flight.sitl import Sitl, find_px4

    try:
        find_px4()
    except MissionError as e:
        pytest.skip(f"no PX4 SITL build: {e}")
    out = tmp_path / "out"
    assert swathwing(["plan", str(EXAMPLE), "-o", str(out), "--no-preview", "--quiet"]) == 0
    plans, _ = load_plans(out)
    (items,) = plans.values()
    home = tuple(json.loads((out / "vehicle-1.plan").read_text())["mission"]["plannedHomePosition"])
    wire = to_wire(items)
    with Sitl([home], first=FIRST, speed_factor=1.0, timeout_s=120.0) as sitl:
        inst = sitl.instances[0]
        with Link(f"udpout:127.0.0.1:{inst.px4_port}") as link:
            compid = link.wait_vehicle(inst.sysid, 20.0)
            assert compid is not None
            v = _Vehicle(link, inst.sysid, compid, Timing())
            assert v.upload(wire, lambda k: None)
            got = v.download(MISSION_TYPE_MISSION, lambda k: None)
    assert compare(wire, got) is None
    # AMSL in, AMSL out: frame 5 (MAV_FRAME_GLOBAL_INT), the altitudes as sent (float32)
    wps = [(s, g) for s, g in zip(wire, got, strict=True) if s.command == NAV_WAYPOINT]
    assert {g.frame for _, g in wps} == {5}
    assert all(abs(s.z - g.z) < 1e-3 for s, g in wps)
    assert min(s.z for s, _ in wps) > home[2] + 100.0  # above the launch ground, in AMSL

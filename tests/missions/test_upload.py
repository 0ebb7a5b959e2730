"""Uploading missions over MAVLink, against real peers on 127.0.0.1.

The vehicle side is MAVSDK's MissionRawServer (missions.link.standin.StandInVehicle) unless a test
needs a vehicle that misbehaves on purpose (silent, NACK, tampered readback): a small pymavlink
fake. Both backends run the same tests. Faults come from a UDP proxy between us and the peer.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import socket
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from peer import MAVSDK_LOG, FakeVehicle, TcpHangUp, UdpProxy, received
from pymavlink.dialects.v20 import common as mavlink2

from missions.errors import MissionError
from missions.files.mission import fence_from_plan, load_plans
from missions.item import (
    DO_LAND_START,
    DO_SET_CAM_TRIGG_DIST,
    FRAME_GLOBAL,
    FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_MISSION,
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    NAV_LAND,
    NAV_LOITER_TO_ALT,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    MissionItem,
)
from missions.link.contract import (
    Timing,
    UploadError,
    UploadResult,
    WireItem,
    fence_items,
    from_wire,
    to_wire,
)
from missions.link.mavlink import Link, download, upload_team
from missions.link.mavsdk_backend import _Gcs, mavsdk_url
from missions.link.readback import PX4_STORES, compare, px4_stored
from missions.link.standin import StandInVehicle

VIAS = ["pymavlink", "mavsdk"]
HOME = (47.397742, 8.545594, 488.0)
NOFLY = [[(47.3990, 8.5460), (47.3995, 8.5460), (47.3995, 8.5468), (47.3990, 8.5468)]]
# Short protocol timeouts for tests that wait for a dead link to be declared dead.
FAST = Timing(first_s=0.3, item_s=0.1, retries=5)


def survey(n: int, shift: float = 0.0) -> list[MissionItem]:
    """A fixed-wing survey of n items: takeoff, lanes with camera on/off, landing sequence."""
    lat0, lon0 = HOME[0] + shift, HOME[1]
    items = [MissionItem(NAV_TAKEOFF, (15.0, 0.0, 0.0, math.nan), lat0, lon0, 60.0)]
    k = 0
    while len(items) < n - 3:
        lane, step = divmod(k, 4)
        lat = lat0 + 0.0003 * lane + 1.234e-7 * k
        lon = lon0 + (0.004 if step in (1, 2) else 0.0) + 0.000123456 * (lane % 3)
        if step == 1:
            items.append(MissionItem(DO_SET_CAM_TRIGG_DIST, (22.5, 0.0, 1.0, 0.0), frame=2))
        elif step == 3:
            items.append(MissionItem(DO_SET_CAM_TRIGG_DIST, (0.0, 0.0, 1.0, 0.0), frame=2))
        else:
            items.append(MissionItem(NAV_WAYPOINT, (0.0, 10.0, 0.0, math.nan), lat, lon, 80.1))
        k += 1
    items += [
        MissionItem(DO_LAND_START, frame=FRAME_MISSION),
        MissionItem(NAV_LOITER_TO_ALT, (1.0, 80.0, 0.0, 1.0), lat0 - 0.001, lon0, 30.0),
        MissionItem(NAV_LAND, (0.0, 0.0, 0.0, math.nan), lat0, lon0, 0.0),
    ]
    return items[:n]


def same_fields(got: list[WireItem], items: list[MissionItem], mtype: int = 0) -> None:
    """What the peer holds equals what was planned as PX4 stores it, field by field (current
    aside)."""
    sent = [px4_stored(w) for w in to_wire(items, mtype)]
    assert len(got) == len(sent)
    for g, s in zip(got, sent, strict=True):
        for field in WireItem._fields:
            if field == "current":
                continue
            a, b = getattr(g, field), getattr(s, field)
            assert a == b or (math.isnan(a) and math.isnan(b)), (s.seq, field, a, b)


def assert_ok(results: list[UploadResult]) -> None:
    bad = [r for r in results if not r.ok]
    assert not bad, bad


def native_threads() -> set[int]:
    """The ids of this process's threads, Python's and MAVSDK's alike (Linux)."""
    return {int(tid) for tid in os.listdir("/proc/self/task")}


def open_sockets() -> set[str]:
    """The sockets this process holds ("socket:[inode]"), Python's and MAVSDK's alike (Linux)."""
    out = set()
    for fd in os.listdir("/proc/self/fd"):
        with contextlib.suppress(OSError):  # the listing's own fd, closed by now
            target = os.readlink(f"/proc/self/fd/{fd}")
            if target.startswith("socket:"):
                out.add(target)
    return out


# ----------------------------------------------------------------------------- fixtures


@pytest.fixture
def closing() -> Iterator[Callable[[Any], Any]]:
    """Register peers, proxies and links; all are closed at the end, whatever happens."""
    things: list[Any] = []

    def add(thing: Any) -> Any:
        things.append(thing)
        return thing

    try:
        yield add
    finally:
        for thing in reversed(things):
            thing.close()


def peer_and_url(
    closing: Callable[[Any], Any], sysid: int, mode: str
) -> tuple[StandInVehicle, Any]:
    """A MAVSDK peer and what to connect to: a URL (peer listens), or an open Link (we do)."""
    if mode == "udpin":
        peer = closing(StandInVehicle(sysid, "udpin"))
        return peer, peer.gcs_url
    link = closing(Link("udpin:127.0.0.1:0"))
    peer = closing(StandInVehicle(sysid, "udpout", link.address[1]))
    return peer, link


def connect(closing: Callable[[Any], Any], sysid: int, via: str) -> tuple[StandInVehicle, Any]:
    """A peer for `via`: the MAVSDK backend dials a listening peer; pymavlink listens itself, so
    that the peer's heartbeats come at once instead of a second after ours reached it."""
    return peer_and_url(closing, sysid, "udpin" if via == "mavsdk" else "udpout")


# ----------------------------------------------------------------------------- wire values


def test_to_wire_converts_frames_positions_and_floats() -> None:
    items = [
        MissionItem(NAV_WAYPOINT, (0.0, 10.0, 0.1, math.nan), 47.12345678, -8.98765432, 80.1),
        MissionItem(DO_SET_CAM_TRIGG_DIST, (22.5, 0.0, 1.0, 0.0), frame=FRAME_MISSION),
        MissionItem(NAV_WAYPOINT, lat=-33.0, lon=151.0, alt=5.0, frame=FRAME_GLOBAL),
        MissionItem(NAV_WAYPOINT, lat=1.0, lon=2.0, alt=3.0, frame=FRAME_GLOBAL_RELATIVE_ALT_INT),
    ]
    w = to_wire(items)
    assert [x.frame for x in w] == [6, FRAME_MISSION, FRAME_GLOBAL_INT, 6]
    assert (w[0].x, w[0].y) == (471234568, -89876543)
    assert w[0].param3 == pytest.approx(0.1) and w[0].param3 != 0.1  # float32 on the wire
    assert math.isnan(w[0].param4)
    assert w[0].z == pytest.approx(80.1, abs=1e-5)
    assert (w[1].x, w[1].y, w[1].z) == (0, 0, 0.0)
    assert [x.seq for x in w] == [0, 1, 2, 3] and [x.current for x in w] == [1, 0, 0, 0]
    back = [from_wire(x) for x in w]
    assert back[0].frame == FRAME_GLOBAL_RELATIVE_ALT and back[2].frame == FRAME_GLOBAL
    assert back[0].lat == pytest.approx(47.1234568, abs=1e-9)
    assert compare(w, to_wire(back)) is None


def test_to_wire_rejects_what_the_wire_cannot_carry() -> None:
    with pytest.raises(MissionError, match="item 0 latitude"):
        to_wire([MissionItem(NAV_WAYPOINT, lat=math.nan, lon=8.0, alt=50.0)])
    with pytest.raises(MissionError, match="item 0 param1"):
        to_wire([MissionItem(NAV_WAYPOINT, (1e39, 0, 0, 0), 47.0, 8.0, 50.0)])


def test_compare_names_the_item_and_field() -> None:
    sent = to_wire(survey(12))
    assert compare(sent, list(sent)) is None
    # The vehicle may answer in the plain frame of the _INT one it got: same meaning.
    assert compare(sent, [w._replace(frame=3) if w.frame == 6 else w for w in sent]) is None
    bad = list(sent)
    bad[5] = bad[5]._replace(z=bad[5].z + 0.5, param2=3.0)
    err = compare(sent, bad)
    assert err is not None and "item 5" in err and "z sent" in err and "param2 sent" in err
    assert "readback has 11 items, 12 were sent" in compare(sent, sent[:-1])
    assert "x sent" in compare(sent, [sent[0]._replace(x=sent[0].x + 1), *sent[1:]])


# What PX4 v1.16 SITL read back of items with a value in every slot (measured 2026-12-22):
# (command, sent param1-4, read param1-4).
PX4_READBACK = [
    (NAV_TAKEOFF, (15.0, 0.0, 0.0, math.nan), (0.0, 0.0, 0.0, math.nan)),
    (NAV_TAKEOFF, (1.5, 2.5, 3.5, -45.0), (0.0, 0.0, 0.0, 315.0)),
    (NAV_WAYPOINT, (0.3, 7.25, 400.0, 725.0), (0.3, 7.25, 0.0, 4.999971389770508)),
    (NAV_WAYPOINT, (math.nan,) * 4, (math.nan, math.nan, 0.0, math.nan)),
    (NAV_LOITER_TO_ALT, (1.5, 2.5, 3.5, -45.0), (1.0, 2.5, 0.0, 0.0)),
    (NAV_LOITER_TO_ALT, (-1.0, 0.0, 1.0, 180.0), (0.0, 0.0, 0.0, 1.0)),
    (NAV_LAND, (0.3, 7.25, 400.0, 725.0), (0.0, 7.0, 0.0, 4.999971389770508)),
    (17, (1.5, 2.5, 3.5, -45.0), (0.0, 0.0, 3.5, 315.0)),  # NAV_LOITER_UNLIM
    (19, (0.3, 7.25, 400.0, 725.0), (0.3, 1.0, 400.0, 1.0)),  # NAV_LOITER_TIME
    (177, (1.5, 2.5, 3.5, -45.0), (1.0, 2.0, 3.5, -45.0)),  # DO_JUMP
    (DO_SET_CAM_TRIGG_DIST, (0.3, 7.25, 400.0, 725.0), (0.3, 7.25, 400.0, 725.0)),
]


@pytest.mark.parametrize(("command", "sent", "read"), PX4_READBACK)
def test_px4_storage_as_measured_and_compare_accepts_it(
    command: int, sent: tuple[float, ...], read: tuple[float, ...]
) -> None:
    positional = command not in (177, DO_SET_CAM_TRIGG_DIST)
    item = MissionItem(command, sent, 47.39, 8.54, 55.5, 3 if positional else 2)
    (w,) = to_wire([item])
    got = w._replace(param1=read[0], param2=read[1], param3=read[2], param4=read[3])
    kept = px4_stored(w)
    for name in ("param1", "param2", "param3", "param4"):
        a, b = getattr(kept, name), getattr(got, name)
        assert a == pytest.approx(b, abs=1e-4) or (math.isnan(a) and math.isnan(b)), name
    assert compare([w], [got]) is None  # what PX4 keeps
    assert compare([w], [w]) is None  # what an echo keeps
    # A real difference still shows, in a field PX4 keeps as in one it normalises.
    assert "z sent" in compare([w], [got._replace(z=got.z + 0.5)])
    assert "param4 sent" in compare([w], [got._replace(param4=123.0)])


def test_compare_px4_fence_and_dropped_fields() -> None:
    fence = to_wire(fence_items(NOFLY), MISSION_TYPE_FENCE)
    # PX4 reads fence vertices back in the global frame, without autocontinue or params 2-4.
    px4 = [w._replace(frame=5, autocontinue=0) for w in fence]
    assert compare(fence, px4, "fence") is None
    assert "x sent" in compare(fence, [px4[0]._replace(x=px4[0].x + 1), *px4[1:]], "fence")
    assert "param1 sent" in compare(fence, [px4[0]._replace(param1=5.0), *px4[1:]], "fence")
    # A takeoff whose pitch came back as neither what was sent nor what PX4 keeps.
    (t,) = to_wire([MissionItem(NAV_TAKEOFF, (15.0, 0.0, 0.0, 0.0), 47.39, 8.54, 60.0)])
    err = compare([t], [t._replace(param1=7.0)])
    assert err is not None and "param1 sent 15.0 (PX4 keeps 0.0), read 7.0" in err
    # Order matters: two items swapped are a difference.
    sent = to_wire(survey(12))
    assert compare(sent, [sent[1], sent[0], *sent[2:]]) is not None


def test_fence_items_and_plan_fences() -> None:
    ring = [*NOFLY[0], NOFLY[0][0]]  # closed: the repeated vertex is dropped
    items = fence_items([ring])
    assert len(items) == 4
    assert {it.command for it in items} == {NAV_FENCE_POLYGON_VERTEX_EXCLUSION}
    assert {it.params[0] for it in items} == {4.0}
    assert to_wire(items, MISSION_TYPE_FENCE)[0].frame == FRAME_GLOBAL_INT
    with pytest.raises(MissionError, match="no-fly zone 0 has 2 distinct vertices"):
        fence_items([[(47.0, 8.0), (47.1, 8.0), (47.0, 8.0)]])
    doc = {
        "geoFence": {
            "polygons": [
                {"inclusion": True, "polygon": [[1, 2], [3, 4], [5, 6]]},
                {"inclusion": False, "polygon": [list(p) for p in NOFLY[0]]},
            ]
        }
    }
    assert fence_from_plan(doc) == NOFLY
    assert fence_from_plan({}) == []


def test_load_plans_reads_vehicle_files(tmp_path: Path) -> None:
    from missions.files.mission import write_plan

    write_plan(tmp_path / "vehicle-1.plan", survey(10), home=HOME, cruise_speed=15.0)
    write_plan(
        tmp_path / "vehicle-2.plan",
        survey(14, 0.01),
        home=HOME,
        cruise_speed=15.0,
        nofly_polygons=NOFLY,
    )
    (tmp_path / "notes.txt").write_text("not a plan")
    plans, fences = load_plans(tmp_path)
    assert sorted(plans) == [1, 2] and len(plans[2]) == 14
    assert compare(to_wire(survey(14, 0.01)), to_wire(plans[2])) is None
    assert fences == {1: [], 2: NOFLY}
    plans, _ = load_plans(tmp_path, {1: 11, 2: 12})
    assert sorted(plans) == [11, 12]
    with pytest.raises(MissionError, match="--sysid names vehicle 3"):
        load_plans(tmp_path, {3: 5})
    with pytest.raises(MissionError, match="two plans go to sysid 2"):
        load_plans(tmp_path, {1: 2})
    with pytest.raises(MissionError, match="not a directory"):
        load_plans(tmp_path / "vehicle-1.plan")
    (tmp_path / "empty").mkdir()
    with pytest.raises(MissionError, match="no vehicle-<k>.plan"):
        load_plans(tmp_path / "empty")


def test_mavsdk_urls() -> None:
    assert mavsdk_url("udpin:0.0.0.0:14540") == "udpin://0.0.0.0:14540"
    assert mavsdk_url("udpout:127.0.0.1:14580") == "udpout://127.0.0.1:14580"
    assert mavsdk_url("tcp:127.0.0.1:5760") == "tcpout://127.0.0.1:5760"
    assert mavsdk_url("/dev/ttyUSB0,57600") == "serial:///dev/ttyUSB0:57600"
    assert mavsdk_url("/dev/ttyACM0") == "serial:///dev/ttyACM0:57600"
    with pytest.raises(MissionError):
        mavsdk_url("bogus:thing")


def test_bad_input_fails_before_any_link() -> None:
    with pytest.raises(MissionError, match="no connection"):
        upload_team({1: survey(5)}, [])
    with pytest.raises(MissionError, match="has no items"):
        upload_team({1: []}, ["udpout:127.0.0.1:9"])
    with pytest.raises(MissionError, match="sysid 0"):
        upload_team({0: survey(5)}, ["udpout:127.0.0.1:9"])
    with pytest.raises(MissionError, match="unknown upload backend"):
        upload_team({1: survey(5)}, ["udpout:127.0.0.1:9"], via="qgc")  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- real peer


@pytest.mark.parametrize("mode", ["udpin", "udpout"])
@pytest.mark.parametrize("via", VIAS)
def test_upload_plan_to_peer_and_verify(
    closing: Callable[[Any], Any], tmp_path: Path, via: str, mode: str
) -> None:
    from missions.files.mission import read_plan_items, write_plan

    path = tmp_path / "vehicle-1.plan"
    write_plan(path, survey(60), home=HOME, cruise_speed=15.0)
    items, _ = read_plan_items(path)
    if via == "mavsdk" and mode == "udpout":
        pytest.skip("the MAVSDK backend takes URLs: a listening link is tested with udpin")
    peer, url = peer_and_url(closing, 1, mode)
    seen: list[tuple[str, int, int]] = []
    results = upload_team(
        {1: items}, [url], via=via, progress=lambda s, st, d, t: seen.append((st, d, t))
    )
    assert_ok(results)
    assert results[0].items == 60 and results[0].sysid == 1
    same_fields(received(peer), items)
    # Everything in the .plan, compared with what the peer got, field by field.
    doc = json.loads(path.read_text())
    for g, obj in zip(received(peer), doc["mission"]["items"], strict=True):
        p = [math.nan if v is None else v for v in obj["params"]]
        assert g.command == obj["command"] and g.autocontinue == int(obj["autoContinue"])
        rules = PX4_STORES.get(g.command, (lambda v: v,) * 4)
        for k, name in enumerate(("param1", "param2", "param3", "param4")):
            assert getattr(g, name) == pytest.approx(rules[k](p[k]), nan_ok=True, rel=1e-7)
        if obj["frame"] == FRAME_GLOBAL_RELATIVE_ALT:
            assert (g.x, g.y) == (round(p[4] * 1e7), round(p[5] * 1e7))
            assert g.frame == FRAME_GLOBAL_RELATIVE_ALT_INT
        assert g.z == pytest.approx(p[6], abs=1e-5)
    stages = [s for s, _, _ in seen]
    assert stages[0] == "connect" and stages[-1] == "done"
    assert ("upload", 60, 60) in seen and ("verify", 60, 60) in seen


@pytest.mark.parametrize("via", VIAS)
def test_download_from_peer(closing: Callable[[Any], Any], via: str) -> None:
    peer, url = connect(closing, 2, via)
    items = survey(40)
    assert_ok(upload_team({2: items}, [url], via=via))
    got = download(url, 2, via=via)
    assert compare(to_wire(items), to_wire(got)) is None
    assert got[1].frame == items[1].frame and got[0].lat == pytest.approx(items[0].lat, abs=1e-7)
    with pytest.raises(UploadError, match="no heartbeat from sysid 9"):
        download(url, 9, via=via, timeout_s=1.0)


@pytest.mark.parametrize("via", VIAS)
def test_clear_fence_and_set_current(closing: Callable[[Any], Any], via: str) -> None:
    peer, url = connect(closing, 3, via)
    items = survey(25)
    results = upload_team({3: items}, [url], via=via, fence=NOFLY, clear=True, set_current=True)
    assert_ok(results)
    assert results[0].fence_items == 4
    same_fields(received(peer), items)
    same_fields(received(peer, MISSION_TYPE_FENCE), fence_items(NOFLY), MISSION_TYPE_FENCE)
    fence = download(url, 3, mission_type=MISSION_TYPE_FENCE, via=via)
    assert compare(to_wire(fence_items(NOFLY), 1), to_wire(fence, 1), "fence") is None


@pytest.mark.parametrize("via", VIAS)
def test_team_one_link_per_vehicle_by_sysid_not_port_order(
    closing: Callable[[Any], Any], via: str
) -> None:
    conns = {s: connect(closing, s, via) for s in (1, 2, 3)}
    peers = {s: peer for s, (peer, _) in conns.items()}
    plans = {s: survey(30 + 5 * s, 0.01 * s) for s in peers}
    urls = [conns[3][1], conns[1][1], conns[2][1]]
    results = upload_team(plans, urls, via=via)
    assert_ok(results)
    assert [r.sysid for r in results] == [1, 2, 3]
    for s, peer in peers.items():
        same_fields(received(peer), plans[s])


def test_team_on_one_shared_link(closing: Callable[[Any], Any]) -> None:
    link = closing(Link("udpin:127.0.0.1:0"))
    port = link.address[1]
    peers = {s: closing(StandInVehicle(s, "udpout", port)) for s in (4, 5, 6)}
    plans = {s: survey(50, 0.01 * s) for s in peers}
    assert_ok(upload_team(plans, [link]))
    for s, peer in peers.items():
        same_fields(received(peer), plans[s])


@pytest.mark.parametrize("via", VIAS)
def test_missing_vehicle_fails_alone(closing: Callable[[Any], Any], via: str) -> None:
    _, url = connect(closing, 1, via)
    results = upload_team({1: survey(10), 7: survey(10)}, [url], via=via, timeout_s=1.5)
    assert results[0].ok
    assert not results[1].ok and "no heartbeat from sysid 7" in results[1].error
    assert "heard: 1" in results[1].error


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="counts threads in /proc")
@pytest.mark.parametrize("via", VIAS)
def test_upload_team_leaves_no_thread_or_socket_behind(
    closing: Callable[[Any], Any], via: str
) -> None:
    peer, url = connect(closing, 1, via)
    nack = closing(FakeVehicle(2, nack_count=True))
    hang_up = closing(TcpHangUp())
    assert_ok(upload_team({1: survey(10)}, [url], via=via))  # the peer starts its own threads
    python_before, native_before = set(threading.enumerate()), native_threads()
    sockets_before = open_sockets()
    plans = {1: survey(30), 2: survey(10), 7: survey(5)}
    results = upload_team(plans, [url, nack.gcs_url], via=via, timeout_s=1.0)
    assert [r.ok for r in results] == [True, False, False], results
    assert not upload_team({1: survey(5)}, [hang_up.gcs_url], via=via, timeout_s=1.0)[0].ok
    assert open_sockets() <= sockets_before
    # A joined thread may take a moment to leave the kernel's list; one left running does not.
    deadline = time.monotonic() + 2.0
    while (left := native_threads() - native_before) and time.monotonic() < deadline:
        time.sleep(0.02)
    named = [
        t.name for t in threading.enumerate() if t not in python_before and t.native_id in left
    ]
    assert not left, named


def test_link_closed_by_a_tcp_vehicle_is_over_at_once(closing: Callable[[Any], Any]) -> None:
    server = closing(TcpHangUp())
    link = closing(Link(server.gcs_url))
    t0 = time.monotonic()
    assert link.wait_vehicle(1, 5.0) is None
    assert time.monotonic() - t0 < 2.0
    # closed, or reset if our heartbeat was still unread there
    assert link.failure.startswith(f"link {server.gcs_url} closed by the vehicle")
    # No busy loop on the dead socket: the link takes (next to) no CPU time from now on.
    cpu0 = time.process_time()
    time.sleep(0.5)
    assert time.process_time() - cpu0 < 0.2
    with pytest.raises(UploadError, match=re.escape(f"link {server.gcs_url} closed by the")):
        download(link, 1, timeout_s=5.0)


def test_mavsdk_finds_an_autopilot_that_joins_a_system_it_knows() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    gcs = _Gcs([f"udpin:127.0.0.1:{port}"])
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:

            def beat(compid: int, mav_type: int, autopilot: int) -> None:
                msg = mavlink2.MAVLink_heartbeat_message(mav_type, autopilot, 0, 0, 3, 3)
                sock.sendto(msg.pack(mavlink2.MAVLink(None, 7, compid)), ("127.0.0.1", port))

            # MAVSDK's new-system callback comes for the camera; none comes for the autopilot.
            beat(100, mavlink2.MAV_TYPE_CAMERA, mavlink2.MAV_AUTOPILOT_INVALID)
            assert gcs.system(7, time.monotonic() + 0.3) is None
            beat(1, mavlink2.MAV_TYPE_FIXED_WING, mavlink2.MAV_AUTOPILOT_PX4)
            t0 = time.monotonic()
            assert gcs.system(7, t0 + 5.0) is not None
            assert time.monotonic() - t0 < 2.0
    finally:
        gcs.close()


def test_refused_tcp_link_fails_at_once_and_quietly(capfd: pytest.CaptureFixture[str]) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # bound, never listening: a connect is refused
        with pytest.raises(
            MissionError, match=rf"cannot open link 'tcp:127.0.0.1:{port}'.*refused"
        ):
            upload_team({1: survey(5)}, [f"tcp:127.0.0.1:{port}"])
    out, err = capfd.readouterr()
    assert "sleeping" not in out + err  # pymavlink's own retries print and sleep 1 s each


def test_mavsdk_log_is_still_kept_after_a_mavsdk_upload(
    closing: Callable[[Any], Any], capfd: pytest.CaptureFixture[str]
) -> None:
    _, url = connect(closing, 1, "mavsdk")
    assert_ok(upload_team({1: survey(10)}, [url], via="mavsdk"))
    MAVSDK_LOG.clear()
    with pytest.raises(MissionError, match="cannot open link"):
        upload_team({1: survey(5)}, ["bogus://nowhere"], via="mavsdk")  # MAVSDK logs an error
    assert "ERROR: Unknown protocol" in MAVSDK_LOG
    out, err = capfd.readouterr()
    assert "Unknown protocol" not in out + err  # kept, not printed


def test_link_decodes_several_messages_per_datagram_and_split_ones(
    closing: Callable[[Any], Any],
) -> None:
    link = closing(Link("udpin:127.0.0.1:0"))
    beats = [
        mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_FIXED_WING, mavlink2.MAV_AUTOPILOT_PX4, 0, 0, 3, 3
        ).pack(mavlink2.MAVLink(None, srcSystem=s, srcComponent=1))
        for s in (11, 12, 13)
    ]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        # Two whole messages and half of a third in one datagram, its other half in the next
        # (as bytes come off a serial line).
        sock.sendto(beats[0] + beats[1] + beats[2][:7], link.address)
        time.sleep(0.05)
        sock.sendto(beats[2][7:], link.address)
        for s in (11, 12, 13):
            assert link.wait_vehicle(s, 2.0) == 1, s


def test_ground_stations_and_cameras_are_not_vehicles(closing: Callable[[Any], Any]) -> None:
    gcs = closing(FakeVehicle(8, mav_type=mavlink2.MAV_TYPE_GCS))
    cam = closing(FakeVehicle(9, autopilot=mavlink2.MAV_AUTOPILOT_INVALID))
    real = closing(FakeVehicle(10))
    results = upload_team(
        {8: survey(5), 9: survey(5), 10: survey(5)},
        [gcs.gcs_url, cam.gcs_url, real.gcs_url],
        timeout_s=2.0,
    )
    assert [r.ok for r in results] == [False, False, True]
    assert "no heartbeat from sysid 8" in results[0].error


@pytest.mark.parametrize("via", VIAS)
def test_readback_that_differs_is_a_failure(closing: Callable[[Any], Any], via: str) -> None:
    def tamper(items: list[Any]) -> list[Any]:
        items = list(items)
        m = items[3]
        items[3] = mavlink2.MAVLink_mission_item_int_message(
            255, 190, m.seq, m.frame, m.command, m.current, m.autocontinue,
            m.param1, m.param2, m.param3, m.param4, m.x, m.y, m.z + 1.0, m.mission_type,
        )  # fmt: skip
        return items

    fake = closing(FakeVehicle(1, tamper=tamper))
    results = upload_team({1: survey(8)}, [fake.gcs_url], via=via)
    assert not results[0].ok
    assert "readback differs at item 3" in results[0].error and "z sent" in results[0].error
    assert len(fake.stored[MISSION_TYPE_MISSION]) == 8  # it did accept the upload


def test_count_resent_and_legacy_requests_answered_with_int_items(
    closing: Callable[[Any], Any],
) -> None:
    fake = closing(FakeVehicle(1, ignore_counts=1, legacy_requests=True))
    items = survey(9)
    results = upload_team({1: items}, [fake.gcs_url])
    assert_ok(results)
    assert fake.received.count("MISSION_COUNT") == 2
    assert "MISSION_REQUEST" not in fake.received  # we never ask with the legacy message
    stored = fake.stored[MISSION_TYPE_MISSION]
    assert {m.get_type() for m in stored} == {"MISSION_ITEM_INT"}
    assert stored[0].frame == FRAME_GLOBAL_RELATIVE_ALT_INT
    assert (stored[0].x, stored[0].y) == (round(items[0].lat * 1e7), round(items[0].lon * 1e7))


def test_set_current_by_command_or_not_at_all(closing: Callable[[Any], Any]) -> None:
    by_command = closing(FakeVehicle(1, answer_set_current=False, answer_command=True))
    assert_ok(upload_team({1: survey(6)}, [by_command.gcs_url], set_current=True))
    assert "COMMAND_LONG" in by_command.received and "MISSION_SET_CURRENT" in by_command.received
    deaf = closing(FakeVehicle(2, answer_set_current=False))
    results = upload_team({2: survey(6)}, [deaf.gcs_url], set_current=True, timing=FAST)
    assert not results[0].ok and "setting the current item to 0" in results[0].error
    assert len(deaf.stored[MISSION_TYPE_MISSION]) == 6  # uploaded, yet not a success


def test_two_thousand_items(closing: Callable[[Any], Any]) -> None:
    peer, url = connect(closing, 1, "pymavlink")
    items = survey(2000)
    results = upload_team({1: items}, [url])
    assert_ok(results)
    same_fields(received(peer), items)
    assert results[0].seconds < 30  # generous: about 0.3 s on loopback


def test_five_vehicles_in_parallel(closing: Callable[[Any], Any]) -> None:
    conns = {s: connect(closing, s, "pymavlink") for s in range(1, 6)}
    peers = {s: peer for s, (peer, _) in conns.items()}
    plans = {s: survey(500, 0.01 * s) for s in peers}
    results = upload_team(plans, [url for _, url in conns.values()])
    assert_ok(results)
    for s, peer in peers.items():
        same_fields(received(peer), plans[s])


# ----------------------------------------------------------------------------- faults


@pytest.mark.parametrize("via", VIAS)
def test_fault_packet_loss(closing: Callable[[Any], Any], via: str) -> None:
    proxy = closing(UdpProxy(seed=20, loss=0.2))
    peer = closing(StandInVehicle(1, "udpout", proxy.vehicle_port))
    items = survey(8)
    results = upload_team({1: items}, [proxy.gcs_url], via=via)
    assert_ok(results)
    assert proxy.stats["lost"] > 0
    same_fields(received(peer), items)


@pytest.mark.parametrize("via", VIAS)
def test_fault_duplicates_and_reordering(closing: Callable[[Any], Any], via: str) -> None:
    proxy = closing(UdpProxy(seed=7, dup=0.2, reorder=0.2))
    peer = closing(StandInVehicle(1, "udpout", proxy.vehicle_port))
    items = survey(60)
    results = upload_team({1: items}, [proxy.gcs_url], via=via, fence=NOFLY)
    assert_ok(results)
    assert proxy.stats["dup"] > 0 and proxy.stats["held"] > 0
    same_fields(received(peer), items)


@pytest.mark.parametrize("via", VIAS)
def test_fault_silent_vehicle_times_out(closing: Callable[[Any], Any], via: str) -> None:
    fake = closing(FakeVehicle(1, silent=True))
    # pymavlink with MAVLink's timeouts (gives up after 9 s); MAVSDK has its own, and FAST only
    # shortens our retries of its transfers (with the defaults it gives up after about 10 s).
    timing = None if via == "pymavlink" else FAST
    t0 = time.monotonic()
    results = upload_team({1: survey(10)}, [fake.gcs_url], via=via, timing=timing)
    elapsed = time.monotonic() - t0
    assert not results[0].ok and "timeout" in results[0].error
    assert elapsed < 15
    assert "MISSION_COUNT" in fake.received


@pytest.mark.parametrize("via", VIAS)
def test_fault_nack_is_named(closing: Callable[[Any], Any], via: str) -> None:
    fake = closing(FakeVehicle(1, nack_count=True, nack=mavlink2.MAV_MISSION_NO_SPACE))
    results = upload_team({1: survey(600)}, [fake.gcs_url], via=via)
    assert not results[0].ok
    assert "MAV_MISSION_NO_SPACE" in results[0].error
    if via == "pymavlink":
        assert "at MISSION_COUNT (600 items)" in results[0].error


def test_fault_nack_names_the_item(closing: Callable[[Any], Any]) -> None:
    fake = closing(FakeVehicle(1, nack_item=4, nack=mavlink2.MAV_MISSION_INVALID_PARAM5_X))
    results = upload_team({1: survey(10)}, [fake.gcs_url])
    assert not results[0].ok
    assert "MAV_MISSION_INVALID_PARAM5_X" in results[0].error
    assert "at item 4 (DO_SET_CAM_TRIGG_DIST)" in results[0].error


@pytest.mark.parametrize("via", VIAS)
def test_fault_link_dies_mid_upload(closing: Callable[[Any], Any], via: str) -> None:
    proxy = closing(UdpProxy(seed=3))
    peer = closing(StandInVehicle(1, "udpout", proxy.vehicle_port))
    items = survey(400)

    def progress(sysid: int, stage: str, done: int, total: int) -> None:
        if stage == "upload" and done >= total // 2:
            proxy.cut()

    t0 = time.monotonic()
    results = upload_team({1: items}, [proxy.gcs_url], via=via, progress=progress, timing=FAST)
    assert not results[0].ok and "timeout" in results[0].error
    assert time.monotonic() - t0 < 30
    assert proxy.stats["cut"] > 0
    assert peer.uploads() == 0  # the peer never got the whole mission


def test_fault_tcp_vehicle_hangs_up_mid_upload(
    closing: Callable[[Any], Any], capfd: pytest.CaptureFixture[str]
) -> None:
    fake = closing(FakeVehicle(1, tcp=True, hang_up_at=5))
    t0 = time.monotonic()
    results = upload_team({1: survey(20)}, [fake.gcs_url])  # gives up after 9 s of silence
    assert time.monotonic() - t0 < 3.0
    assert fake.hung_up.is_set()
    assert not results[0].ok and results[0].link == fake.gcs_url
    assert results[0].error.startswith(f"link {fake.gcs_url} closed by the vehicle")
    out, err = capfd.readouterr()
    assert "TCP socket" not in out + err  # pymavlink's own messages about it


@pytest.mark.parametrize("via", VIAS)
def test_fault_tcp_vehicle_hangs_up_at_once(closing: Callable[[Any], Any], via: str) -> None:
    server = closing(TcpHangUp())
    t0 = time.monotonic()
    results = upload_team({1: survey(10)}, [server.gcs_url], via=via, timeout_s=3.0)
    assert not results[0].ok and "no heartbeat from sysid 1" in results[0].error
    assert server.accepted >= 1
    if via == "mavsdk":
        return  # MAVSDK reconnects, and waits for a heartbeat until the timeout
    assert time.monotonic() - t0 < 1.5
    assert f"link {server.gcs_url} closed by the vehicle" in results[0].error

"""Fly one uploaded mission on a PX4: AUTO.MISSION, arm, watch until it has landed.

The link is a UDP socket of our own (not pymavlink's reader): a 12x SITL sends several
thousand messages a second, so the socket gets a large receive buffer and only the few
messages we need are decoded (their ids read from the MAVLink 2 header). Arming is read from
HEARTBEAT base_mode, not from one COMMAND_ACK that may be lost. PX4 does not say why it
refuses to arm over MAVLink (no STATUSTEXT: the reason goes to its console and its events),
so the reason is read from the console output of the SITL.
"""

from __future__ import annotations

import contextlib
import re
import select
import shutil
import socket
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

from missions.flight.errors import FlightError
from missions.flight.sitl import LOG_CLOSED, Instance
from missions.item import MissionItem
from missions.link.mavlink import upload_team

RCVBUF = 32 << 20  # the kernel may cap it (net.core.rmem_max)
GCS_SYSID, GCS_COMPID = 255, 190
PX4_AUTO, PX4_AUTO_MISSION = 4, 4  # PX4 custom main mode and sub mode
ARMED_FLAG = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
_WANT = {
    mavlink2.MAVLINK_MSG_ID_HEARTBEAT,
    mavlink2.MAVLINK_MSG_ID_SYSTEM_TIME,
    mavlink2.MAVLINK_MSG_ID_COMMAND_ACK,
    mavlink2.MAVLINK_MSG_ID_STATUSTEXT,
    mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    mavlink2.MAVLINK_MSG_ID_MISSION_CURRENT,
}
# console lines that say why PX4 refused (commander's and the health checks' messages)
_REFUSAL = re.compile(r"(WARN|ERROR|CRITICAL)\s*\[|denied|fail|reject|not ready|resolve", re.I)
_ANSI = re.compile(r"\x1b\[[0-9;]*m")

Progress = Callable[[int, int, float, float], None]
"""progress(sysid, sortie, simulated seconds since arming, planned seconds of the sortie)."""


class VehicleLink:
    """Our end of one PX4's API link: a loopback socket bound to `port`, writing to `peer`."""

    def __init__(self, sysid: int, port: int, peer: int, host: str = "127.0.0.1") -> None:
        self.sysid = sysid
        self.peer = (host, peer)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.sock.bind((host, port))
        except OSError as e:
            self.sock.close()
            raise FlightError(f"cannot listen on {host}:{port}: {e.strerror}") from None
        self.sock.setblocking(False)
        self.mav = mavlink2.MAVLink(None, srcSystem=GCS_SYSID, srcComponent=GCS_COMPID)
        self.base_mode = 0
        self.custom_mode = 0
        self.heard = 0.0  # wall time of its last heartbeat
        self.boot_ms = 0  # its simulated time
        self.landed_state = 0
        self.acks: dict[int, int] = {}  # command -> last result
        self.texts: list[str] = []
        self.mission_seq = -1
        self._text_id = 0
        self._next_beat = 0.0

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()

    @property
    def armed(self) -> bool:
        """Armed, by its last heartbeat."""
        return bool(self.base_mode & ARMED_FLAG)

    @property
    def in_mission(self) -> bool:
        """In AUTO.MISSION, by its last heartbeat."""
        main, sub = (self.custom_mode >> 16) & 0xFF, (self.custom_mode >> 24) & 0xFF
        return (main, sub) == (PX4_AUTO, PX4_AUTO_MISSION)

    def send(self, msg: mavlink2.MAVLink_message) -> None:
        """Send one message to the vehicle."""
        with contextlib.suppress(OSError):
            self.sock.sendto(msg.pack(self.mav), self.peer)

    def beat(self) -> None:
        """Our ground-station heartbeat (PX4 counts a GCS as lost without it)."""
        self.send(
            mavlink2.MAVLink_heartbeat_message(
                mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3
            )
        )

    def command(self, command: int, *params: float) -> None:
        """COMMAND_LONG to the autopilot."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        self.send(mavlink2.MAVLink_command_long_message(self.sysid, 1, command, 0, *p))

    def poll(self, timeout_s: float) -> None:
        """Read what arrives for up to `timeout_s` (and beat once a second)."""
        deadline = time.monotonic() + timeout_s
        while True:
            now = time.monotonic()
            if now >= self._next_beat:
                self.beat()
                self._next_beat = now + 1.0
            left = min(deadline, self._next_beat) - now
            if left <= 0 and now >= deadline:
                return
            ready, _, _ = select.select([self.sock], [], [], max(0.0, left))
            if not ready:
                if time.monotonic() >= deadline:
                    return
                continue
            # drain the socket: at 12x it fills faster than one datagram per select
            for _ in range(1000):
                try:
                    data = self.sock.recv(65536)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    return
                self._take(data)

    def _take(self, data: bytes) -> None:
        i, n = 0, len(data)
        while i + 12 <= n:
            if data[i] != 0xFD:  # MAVLink 2 only (PX4 speaks it once it has heard it)
                i += 1
                continue
            size = 12 + data[i + 1] + (13 if data[i + 2] & 1 else 0)
            msgid = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
            if msgid in _WANT and data[i + 5] == self.sysid:
                try:
                    msg = self.mav.decode(bytearray(data[i : i + size]))
                except Exception:  # a damaged message: the next one will do
                    msg = None
                if msg is not None:
                    self._handle(msg)
            i += size

    def _handle(self, msg: mavlink2.MAVLink_message) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            if msg.get_srcComponent() == 1:
                self.base_mode, self.custom_mode = msg.base_mode, msg.custom_mode
                self.heard = time.monotonic()
        elif kind == "SYSTEM_TIME":
            self.boot_ms = max(self.boot_ms, msg.time_boot_ms)
        elif kind == "COMMAND_ACK":
            self.acks[msg.command] = msg.result
        elif kind == "STATUSTEXT":
            text = msg.text.rstrip("\x00")
            if msg.id and msg.chunk_seq and self._text_id == msg.id and self.texts:
                self.texts[-1] += text  # a long text comes in chunks of 50 characters
            else:
                self.texts.append(text)
            self._text_id = msg.id
        elif kind == "EXTENDED_SYS_STATE":
            self.landed_state = msg.landed_state
        elif kind == "MISSION_CURRENT":
            self.mission_seq = msg.seq


@dataclass
class SortieResult:
    """What one sortie did on the vehicle."""

    sysid: int
    sortie: int
    uploaded: bool = False
    armed: bool = False
    landed: bool = False
    sim_s: float = 0.0  # simulated seconds from arming to disarming (or to the limit)
    wall_s: float = 0.0
    log: Path | None = None  # the flight log, copied out of the working directory
    error: str | None = None
    texts: list[str] = field(default_factory=list)


def _result_name(result: int) -> str:
    entry = mavlink2.enums["MAV_RESULT"].get(result)
    return entry.name if entry else f"result {result}"


def _refusal(inst: Instance, offset: int) -> str:
    lines = [_ANSI.sub("", ln).strip() for ln in inst.console(offset).splitlines()]
    said = [ln for ln in lines if ln and _REFUSAL.search(ln)]
    return "; ".join(dict.fromkeys(said)) if said else ""


def open_link(inst: Instance, timeout_s: float = 20.0) -> VehicleLink:
    """Our link to instance `inst`, once its heartbeat arrives there.

    Writing first from our port makes PX4 answer to it: instances from 10 on send elsewhere
    until a ground station writes to them (see `sitl`).
    """
    link = VehicleLink(inst.sysid, inst.api_port, inst.px4_port)
    deadline = time.monotonic() + timeout_s
    while link.heard == 0.0:
        if time.monotonic() > deadline or not inst.alive():
            link.close()
            raise FlightError(
                f"no heartbeat from PX4 instance {inst.index} (sysid {inst.sysid}) on "
                f"127.0.0.1:{inst.api_port} in {timeout_s:g} s"
            )
        link.poll(0.2)
    return link


def fly_sortie(
    inst: Instance,
    items: Sequence[MissionItem],
    sortie: int,
    log_to: Path,
    *,
    sim_limit_s: float,
    planned_s: float = 0.0,
    progress: Progress | None = None,
    arm_wait_s: float = 60.0,
) -> SortieResult:
    """Upload `items` to instance `inst` (swathwing's own upload), fly them and copy the
    flight's ULog to `log_to`. Gives up `sim_limit_s` simulated seconds after arming (forcing
    a disarm, so that PX4 closes its log). Never raises for what the vehicle does: that is in
    the result."""
    res = SortieResult(inst.sysid, sortie)
    t0 = time.monotonic()
    # PX4 checks a mission right after its upload and says why it rejects one on its console
    # only ("Mission rejected: Landing waypoint/pattern required."): read from here on
    offset = inst.console_size()
    open_link(inst).close()  # PX4 answers our port from now on: upload_team listens there
    up = upload_team({inst.sysid: list(items)}, [inst.url], set_current=True, timeout_s=20.0)[0]
    if not up.ok:
        res.error = f"mission not accepted: {up.error}"
        return res
    res.uploaded = True
    link = open_link(inst)
    closed_before = inst.console().count(LOG_CLOSED)
    try:
        _fly(inst, link, res, offset, sim_limit_s, planned_s, progress, arm_wait_s)
        res.texts = link.texts
    finally:
        link.close()
    if res.armed:
        res.log = _take_log(inst, res, log_to, closed_before)
    res.wall_s = time.monotonic() - t0
    return res


def _fly(
    inst: Instance,
    link: VehicleLink,
    res: SortieResult,
    offset: int,
    sim_limit_s: float,
    planned_s: float,
    progress: Progress | None,
    arm_wait_s: float,
) -> None:
    # ---- into AUTO.MISSION, then armed (a vehicle just landed may take a while to agree)
    deadline = time.monotonic() + arm_wait_s
    while not link.armed:
        if time.monotonic() > deadline or not inst.alive():
            why = _refusal(inst, offset)
            ack = link.acks.get(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM)
            if not why and ack is not None:
                why = f"arming answered {_result_name(ack)}"
            texts = "; ".join(dict.fromkeys(t.strip() for t in link.texts[-6:]))
            res.error = (
                "PX4 refused to arm: "
                + (why or "no reason given")
                + (f" (vehicle said: {texts})" if texts else "")
                + ("" if inst.alive() else " (PX4 exited)")
            )
            return
        if not link.in_mission:
            link.command(mavlink2.MAV_CMD_DO_SET_MODE, 1, PX4_AUTO, PX4_AUTO_MISSION)
        else:
            link.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        link.poll(0.5)
    res.armed = True
    # ---- watch until disarmed after the landing, or the simulated-time limit
    armed_ms = link.boot_ms
    while True:
        link.poll(0.25)
        res.sim_s = (link.boot_ms - armed_ms) / 1e3
        if progress is not None:
            progress(inst.sysid, res.sortie, res.sim_s, planned_s)
        if not link.armed:
            res.landed = link.landed_state in (0, mavlink2.MAV_LANDED_STATE_ON_GROUND)
            if not res.landed:
                res.error = f"disarmed in the air (landed state {link.landed_state})"
            return
        if not inst.alive():
            res.error = f"PX4 exited in flight ({inst.process.returncode})"
            return
        if time.monotonic() - link.heard > 20.0:
            res.error = "PX4 stopped sending heartbeats in flight"
            return
        if res.sim_s > sim_limit_s:
            res.error = f"not landed after {sim_limit_s:.0f} s (simulated): stopped"
            # a forced disarm makes PX4 close the flight log
            for _ in range(40):
                link.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)
                link.poll(0.25)
                if not link.armed:
                    break
            return


def _take_log(
    inst: Instance,
    res: SortieResult,
    log_to: Path,
    closed: int,
    wait_s: float = 30.0,
) -> Path | None:
    """Wait until PX4 has closed this flight's log (one more "closed logfile" on its console
    than `closed`), then copy it (the newest log: the first flight's began at boot) to
    `log_to`."""
    deadline = time.monotonic() + wait_s
    while inst.console().count(LOG_CLOSED) <= closed and time.monotonic() < deadline:
        if not inst.alive():
            break
        time.sleep(0.1)
    new = sorted(inst.logs(), key=lambda p: p.stat().st_mtime)
    if not new:
        res.error = (res.error + "; " if res.error else "") + "PX4 wrote no flight log"
        return None
    log_to.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(new[-1], log_to)
    return log_to

"""Vehicles and links for the upload tests, all on 127.0.0.1 and all closed by their owners.

- `missions.link.standin.StandInVehicle` (the package's): a real mission server, MAVSDK's
  MissionRawServer on a Mavsdk configured as an autopilot; `received` gives what it accepted as
  wire items, converted here on purpose (not with missions.link.mavsdk_backend's mapping, which the
  tests check).
- `FakeVehicle`: a minimal pymavlink vehicle on a plain UDP socket (or a TCP server) that sends
  heartbeats and answers the mission protocol as told: silently, with a NACK, with a tampered
  readback, or by hanging up mid-upload.
- `TcpHangUp`: a TCP server that closes each connection it accepts.
- `UdpProxy`: sits between the ground station and a vehicle and loses (seeded), duplicates and
  reorders datagrams, or stops forwarding altogether.
"""

from __future__ import annotations

import contextlib
import heapq
import itertools
import random
import select
import socket
import threading
import time
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from missions.link.contract import WireItem
from missions.link.mavsdk_log import quiet_mavsdk
from missions.link.readback import px4_stored
from missions.link.standin import StandInVehicle

HOST = "127.0.0.1"
MAVSDK_LOG: list[str] = []  # MAVSDK's warnings and errors, kept for failing tests to show

# MAVSDK's own printing would garble pytest's output.
quiet_mavsdk(MAVSDK_LOG)


def _wire(it: Any) -> WireItem:
    return WireItem(
        seq=it.seq,
        frame=it.frame,
        command=it.command,
        current=it.current,
        autocontinue=it.autocontinue,
        param1=it.param1,
        param2=it.param2,
        param3=it.param3,
        param4=it.param4,
        x=it.x,
        y=it.y,
        z=it.z,
        mission_type=it.mission_type,
    )


def _px4_stored(m: Any) -> Any:
    """The MISSION_ITEM_INT as PX4 keeps it (and serves it on a readback)."""
    k = px4_stored(_wire(m))
    return mavlink2.MAVLink_mission_item_int_message(
        m.target_system, m.target_component, *k[:-1], k.mission_type
    )


def received(
    vehicle: StandInVehicle, mission_type: int = 0, timeout_s: float = 5.0
) -> list[WireItem]:
    """The last plan of `mission_type` the stand-in accepted, as wire items; waits for one."""
    return [_wire(it) for it in vehicle.received(mission_type, timeout_s)]


class FakeVehicle:
    """A minimal vehicle on a plain UDP socket bound to 127.0.0.1:`port` (ground station:
    udpout:127.0.0.1:port), or with `tcp` a TCP server there that takes one ground station
    (tcp:127.0.0.1:port). It stores uploaded missions as PX4 does (`px4_stored`) and serves them
    back, unless told:

    silent: heartbeats only; nack_count: answer MISSION_COUNT with MISSION_ACK `nack`;
    nack_item=k: answer item k with `nack`; tamper(items) -> items: what the readback returns;
    mav_type / autopilot: what its heartbeat claims to be; ignore_counts=k: ignore the first k
    MISSION_COUNTs; legacy_requests: ask with MISSION_REQUEST; answer_set_current /
    answer_command: confirm MISSION_SET_CURRENT / MAV_CMD_DO_SET_MISSION_CURRENT;
    hang_up_at=k (tcp): close the connection when item k of an upload comes, and take no other.
    """

    def __init__(
        self,
        sysid: int,
        *,
        silent: bool = False,
        nack_count: bool = False,
        nack_item: int | None = None,
        nack: int = mavlink2.MAV_MISSION_NO_SPACE,
        tamper: Callable[[list[Any]], list[Any]] | None = None,
        answer_set_current: bool = True,
        mav_type: int = mavlink2.MAV_TYPE_FIXED_WING,
        autopilot: int = mavlink2.MAV_AUTOPILOT_PX4,
        ignore_counts: int = 0,
        legacy_requests: bool = False,
        answer_command: bool = False,
        tcp: bool = False,
        hang_up_at: int | None = None,
    ) -> None:
        self.sysid = sysid
        self.hang_up_at = hang_up_at
        self.hung_up = threading.Event()
        self.ignore_counts = ignore_counts
        self.legacy_requests = legacy_requests
        self.answer_command = answer_command
        self.mav_type = mav_type
        self.autopilot = autopilot
        self.silent = silent
        self.nack_count = nack_count
        self.nack_item = nack_item
        self.nack = nack
        self.tamper = tamper
        self.answer_set_current = answer_set_current
        self.stored: dict[int, list[Any]] = {}  # mission_type -> MISSION_ITEM_INT messages
        self.received: list[str] = []  # types of the mission messages received
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM if tcp else socket.SOCK_DGRAM)
        self._sock.bind((HOST, 0))
        self.port = self._sock.getsockname()[1]
        self.gcs_url = f"{'tcp' if tcp else 'udpout'}:{HOST}:{self.port}"
        if tcp:
            self._sock.listen(1)
        self._tcp = tcp
        self._stream: socket.socket | None = None  # the ground station's TCP connection
        self._mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self._mav.robust_parsing = True
        self._peer: tuple[str, int] | None = None
        self._upload: dict[str, Any] | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"fake {sysid}", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop and close the sockets."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._hang_up()
        self._sock.close()

    def _hang_up(self) -> None:
        if self._stream is not None:
            self.hung_up.set()  # first: the ground station may notice the close at once
            self._peer = None
            self._stream.close()
            self._stream = None

    def _send(self, msg: Any) -> None:
        if self._peer is None:
            return
        buf = msg.pack(self._mav)
        self._mav.seq = (self._mav.seq + 1) % 256
        with contextlib.suppress(OSError):
            if self._stream is not None:
                self._stream.sendall(buf)
            else:
                self._sock.sendto(buf, self._peer)

    def _receive(self) -> tuple[bytes, tuple[str, int]] | None:
        """What came, and from where; None if nothing did. A TCP vehicle takes its one ground
        station here (b"" from it at first), and hangs up when that one leaves."""
        if self.hung_up.is_set():
            self._stop.wait(0.02)  # one ground station only
            return None
        sock = self._stream or self._sock
        ready, _, _ = select.select([sock], [], [], 0.02)
        if not ready:
            return None
        try:
            if not self._tcp:
                return sock.recvfrom(65535)
            if self._stream is None:
                self._stream, addr = self._sock.accept()
                return b"", addr
            data = self._stream.recv(65535)
        except OSError:
            return None
        if not data:
            self._hang_up()
            return None
        return data, self._peer or (HOST, 0)

    def _heartbeat(self) -> None:
        self._send(
            mavlink2.MAVLink_heartbeat_message(
                self.mav_type,
                self.autopilot,
                0,
                0,
                mavlink2.MAV_STATE_STANDBY,
                3,
            )
        )

    def _run(self) -> None:
        next_hb = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_hb and self._peer is not None:
                self._heartbeat()
                next_hb = now + 1.0
            got = self._receive()
            if got is None:
                continue
            data, addr = got
            first = self._peer is None
            self._peer = addr
            if first:
                self._heartbeat()  # be found at once, not a second later
                next_hb = time.monotonic() + 1.0
            for msg in self._mav.parse_buffer(data) or []:
                if msg.get_type() != "BAD_DATA" and getattr(msg, "target_system", 0) in (
                    0,
                    self.sysid,
                ):
                    self._handle(msg)

    def _ack(self, result: int, mission_type: int) -> None:
        self._send(mavlink2.MAVLink_mission_ack_message(255, 190, result, mission_type))

    def _handle(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind.startswith("MISSION") or kind == "COMMAND_LONG":
            self.received.append(kind)
        if self.silent:
            return
        if kind == "MISSION_COUNT":
            if self.ignore_counts > 0:
                self.ignore_counts -= 1
                return
            if self.nack_count:
                self._ack(self.nack, msg.mission_type)
                return
            self._upload = {"count": msg.count, "type": msg.mission_type, "items": []}
            self._request(0)
        elif kind == "MISSION_ITEM_INT" and self._upload is not None:
            up = self._upload
            if msg.seq != len(up["items"]):
                return
            if self.hang_up_at is not None and msg.seq == self.hang_up_at:
                self._hang_up()
                return
            if self.nack_item is not None and msg.seq == self.nack_item:
                self._upload = None
                self._ack(self.nack, msg.mission_type)
                return
            up["items"].append(_px4_stored(msg))
            if len(up["items"]) < up["count"]:
                self._request(len(up["items"]))
            else:
                self.stored[up["type"]] = up["items"]
                self._upload = None
                self._ack(mavlink2.MAV_MISSION_ACCEPTED, up["type"])
        elif kind == "MISSION_CLEAR_ALL":
            self.stored.pop(msg.mission_type, None)
            self._ack(mavlink2.MAV_MISSION_ACCEPTED, msg.mission_type)
        elif kind == "MISSION_REQUEST_LIST":
            items = self._readback(msg.mission_type)
            self._send(
                mavlink2.MAVLink_mission_count_message(255, 190, len(items), msg.mission_type)
            )
        elif kind == "MISSION_REQUEST_INT":
            items = self._readback(msg.mission_type)
            if msg.seq < len(items):
                m = items[msg.seq]
                self._send(
                    mavlink2.MAVLink_mission_item_int_message(
                        255,
                        190,
                        m.seq,
                        m.frame,
                        m.command,
                        m.current,
                        m.autocontinue,
                        m.param1,
                        m.param2,
                        m.param3,
                        m.param4,
                        m.x,
                        m.y,
                        m.z,
                        m.mission_type,
                    )
                )
        elif kind == "MISSION_SET_CURRENT" and self.answer_set_current:
            self._send(mavlink2.MAVLink_mission_current_message(msg.seq))
        elif (
            kind == "COMMAND_LONG"
            and msg.command == mavlink2.MAV_CMD_DO_SET_MISSION_CURRENT
            and self.answer_command
        ):
            self._send(
                mavlink2.MAVLink_command_ack_message(msg.command, mavlink2.MAV_RESULT_ACCEPTED)
            )

    def _request(self, seq: int) -> None:
        assert self._upload is not None
        ask = (
            mavlink2.MAVLink_mission_request_message
            if self.legacy_requests
            else mavlink2.MAVLink_mission_request_int_message
        )
        self._send(ask(255, 190, seq, self._upload["type"]))

    def _readback(self, mission_type: int) -> list[Any]:
        items = list(self.stored.get(mission_type, []))
        return self.tamper(items) if self.tamper else items


class TcpHangUp:
    """A TCP server on 127.0.0.1 that closes every connection as soon as it accepts it: a
    vehicle that hangs up before saying anything (ground station: tcp:127.0.0.1:port)."""

    def __init__(self) -> None:
        self._sock = socket.create_server((HOST, 0))
        self.port = self._sock.getsockname()[1]
        self.gcs_url = f"tcp:{HOST}:{self.port}"
        self.accepted = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="tcp hang-up", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop and close the server socket."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._sock.close()

    def _run(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self._sock], [], [], 0.02)
            if ready:
                conn, _ = self._sock.accept()
                conn.close()
                self.accepted += 1


class UdpProxy:
    """A UDP relay: the ground station sends to `gcs_port` (udpout:127.0.0.1:gcs_port), the
    vehicle to `vehicle_port` (MAVSDK udpout://127.0.0.1:vehicle_port). Each datagram is lost
    with probability `loss`, sent twice with `dup`, held back behind later ones with `reorder`,
    and delivered `delay_s` late (a link's latency); `cut()` stops all forwarding. The random
    choices come from `seed`. `vehicle`: the address of a vehicle that listens (PX4 SITL: 14580 +
    instance), for a relay that speaks first."""

    def __init__(
        self,
        *,
        seed: int = 0,
        loss: float = 0.0,
        dup: float = 0.0,
        reorder: float = 0.0,
        hold_s: float = 0.02,
        delay_s: float = 0.0,
        vehicle: tuple[str, int] | None = None,
    ) -> None:
        self.loss, self.dup, self.reorder, self.hold_s = loss, dup, reorder, hold_s
        self.delay_s = delay_s
        self._late: list[tuple[float, int, socket.socket, tuple[str, int], bytes]] = []
        self._count = itertools.count()  # keeps the heap stable for equal due times
        self._rng = random.Random(seed)
        self._gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._veh = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._gcs.bind((HOST, 0))
        self._veh.bind((HOST, 0))
        self.gcs_port = self._gcs.getsockname()[1]
        self.vehicle_port = self._veh.getsockname()[1]
        self.gcs_url = f"udpout:{HOST}:{self.gcs_port}"
        self._gcs_addr: tuple[str, int] | None = None
        self._veh_addr: tuple[str, int] | None = vehicle
        self._held: list[tuple[float, socket.socket, tuple[str, int], bytes]] = []
        self._cut = threading.Event()
        self._stop = threading.Event()
        self.stats = {"in": 0, "lost": 0, "dup": 0, "held": 0, "cut": 0}
        self._thread = threading.Thread(target=self._run, name="udp proxy", daemon=True)
        self._thread.start()

    def cut(self) -> None:
        """Stop forwarding, both ways, from now on (the link dies)."""
        self._cut.set()

    def close(self) -> None:
        """Stop and close both sockets."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._gcs.close()
        self._veh.close()

    def _out(self, sock: socket.socket, addr: tuple[str, int], data: bytes) -> None:
        if self.delay_s > 0:
            due = time.monotonic() + self.delay_s
            heapq.heappush(self._late, (due, next(self._count), sock, addr, data))
            return
        self._send(sock, addr, data)

    def _send(self, sock: socket.socket, addr: tuple[str, int], data: bytes) -> None:
        with contextlib.suppress(OSError):
            sock.sendto(data, addr)

    def _deliver_late(self) -> float:
        """Send what is due; the time until the next one (or a default tick)."""
        now = time.monotonic()
        while self._late and self._late[0][0] <= now:
            _, _, sock, addr, data = heapq.heappop(self._late)
            if not self._cut.is_set():
                self._send(sock, addr, data)
        return max(0.0, min(0.005, self._late[0][0] - now)) if self._late else 0.005

    def _forward(self, sock: socket.socket, addr: tuple[str, int] | None, data: bytes) -> None:
        self.stats["in"] += 1
        if self._cut.is_set():
            self.stats["cut"] += 1
            return
        if addr is None:
            return
        rng = self._rng
        if rng.random() < self.loss:
            self.stats["lost"] += 1
            return
        copies = 2 if rng.random() < self.dup else 1
        self.stats["dup"] += copies - 1
        for _ in range(copies):
            if rng.random() < self.reorder:
                # Held back: released after the next datagram, or after hold_s at the latest.
                self.stats["held"] += 1
                self._held.append((time.monotonic() + self.hold_s, sock, addr, data))
            else:
                self._out(sock, addr, data)
                self._release(force=True)

    def _release(self, force: bool) -> None:
        now = time.monotonic()
        keep = []
        for due, sock, addr, data in self._held:
            if (force or due <= now) and not self._cut.is_set():
                self._out(sock, addr, data)
            elif not self._cut.is_set():
                keep.append((due, sock, addr, data))
        self._held = keep

    def _run(self) -> None:
        while not self._stop.is_set():
            wait = self._deliver_late()
            ready, _, _ = select.select([self._gcs, self._veh], [], [], wait)
            self._release(force=False)
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(65535)
                except OSError:
                    continue
                if sock is self._gcs:
                    self._gcs_addr = addr
                    self._forward(self._veh, self._veh_addr, data)
                else:
                    self._veh_addr = addr
                    self._forward(self._gcs, self._gcs_addr, data)

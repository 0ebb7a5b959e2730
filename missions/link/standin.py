"""Stand-in vehicles: MAVSDK's mission server acting as autopilots, for rehearsing an upload.

A `StandInVehicle` is MAVSDK's MissionRawServer on a Mavsdk configured as an AUTOPILOT component:
it sends 1 Hz heartbeats as its sysid, takes mission and fence uploads, serves them back for the
readback, and keeps what it accepted. Like PX4 it keeps each item as PX4 v1.16 stores it (a
takeoff's pitch dropped, headings wrapped: `missions.link.readback.px4_stored`): MAVSDK's server
keeps items as received, so a small relay in front of it hands it the items so, and a readback
from a stand-in differs from what was sent exactly where one from PX4 does. `serve` runs a team
of them laid out like PX4 SITL's multi-vehicle setup, so that `swathwing upload` can be tried
without an aircraft or a simulator.

MAVSDK prints its log to stdout on its own; `missions.link.mavsdk_log.quiet_mavsdk` is the
caller's choice to stop that.
"""

from __future__ import annotations

import contextlib
import ctypes
import select
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator
from types import FrameType
from typing import Literal, TextIO

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.cmavsdk_loader import _cmavsdk_lib
from mavsdk.plugins.mission_raw_server import MissionItem as ServerItem
from mavsdk.plugins.mission_raw_server import (
    MissionPlan,
    MissionRawServer,
    MissionRawServerResult,
)
from pymavlink.dialects.v20 import common as mavlink2

from missions.errors import MissionError
from missions.link.contract import wire_item
from missions.link.mavsdk_log import quiet_mavsdk
from missions.link.readback import px4_stored

HOST = "127.0.0.1"
PX4_SITL_PORT = 14540  # PX4 SITL instance i sends its API link to UDP 14540 + i
# MAVSDK re-requests a missing item after 0.5 s; PX4 after 0.25 s (MAVLINK_MISSION_RETRY_TIMEOUT_
# DEFAULT). A stand-in acts like PX4 by default.
PX4_RETRY_S = 0.25

Plans = dict[int, list[list[ServerItem]]]
"""What a stand-in accepted: mission_type -> every plan of that type, in the order received, each
as MAVSDK's MissionRawServer items (the MISSION_ITEM_INT fields as received)."""

_KIND = {0: "mission", 1: "fence", 2: "rally points"}


def _set_timeout(mavsdk: Mavsdk, seconds: float) -> None:
    # Mavsdk::set_timeout_s, which the Python binding does not wrap (yet): call the C API.
    lib = _cmavsdk_lib
    lib.mavsdk_set_timeout_s.argtypes = [ctypes.c_void_p, ctypes.c_double]
    lib.mavsdk_set_timeout_s.restype = None
    lib.mavsdk_set_timeout_s(mavsdk._handle, seconds)


class _Px4Storage:
    """A UDP relay between the ground station and MAVSDK's mission server that rewrites each
    uploaded MISSION_ITEM_INT to what PX4 stores of it (same sender, sequence number and
    fields otherwise); every other datagram passes as it came.

    The ground station talks to `outer` (bound to `listen`, or sending to `gcs`); the server
    talks to `inner` (MAVSDK connects udpout to `inner_port`).
    """

    def __init__(
        self, host: str, listen: int | None = None, gcs: tuple[str, int] | None = None
    ) -> None:
        self._outer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._inner = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._outer.bind((host, listen or 0))
            self._inner.bind((host, 0))
        except OSError as e:
            self._outer.close()
            self._inner.close()
            raise MissionError(f"stand-in cannot bind UDP {host}:{listen}: {e}") from e
        self.port = self._outer.getsockname()[1]
        self.inner_port = self._inner.getsockname()[1]
        self._gcs = gcs
        self._server: tuple[str, int] | None = None
        self._parser = mavlink2.MAVLink(None)
        self._parser.robust_parsing = True
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="px4 storage", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop relaying and close both sockets. Idempotent."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self._outer.close()
        self._inner.close()

    def _stored(self, data: bytes) -> bytes:
        msgs = self._parser.parse_buffer(data) or []
        if not any(m.get_type() == "MISSION_ITEM_INT" for m in msgs):
            return data
        out = []
        for m in msgs:
            if m.get_type() != "MISSION_ITEM_INT":
                out.append(bytes(m.get_msgbuf()))
                continue
            k = px4_stored(wire_item(m))
            enc = mavlink2.MAVLink(
                None, srcSystem=m.get_srcSystem(), srcComponent=m.get_srcComponent()
            )
            enc.seq = m.get_seq()
            kept = mavlink2.MAVLink_mission_item_int_message(
                m.target_system, m.target_component, *k[:-1], k.mission_type
            )
            out.append(bytes(kept.pack(enc)))
        return b"".join(out)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._outer, self._inner], [], [], 0.05)
                for sock in ready:
                    data, addr = sock.recvfrom(65536)
                    if sock is self._inner:
                        self._server = addr
                        if self._gcs is not None:
                            self._outer.sendto(data, self._gcs)
                    else:
                        self._gcs = addr
                        if self._server is not None:
                            self._inner.sendto(self._stored(data), self._server)
            except OSError:
                if self._stop.is_set():
                    return


class StandInVehicle:
    """MAVSDK's MissionRawServer as the autopilot (compid 1) of vehicle `sysid`.

    mode "udpin": it listens on host:`port` (a free port if None); the ground station connects
    with `gcs_url` = udpout:host:port. mode "udpout": it sends to host:`port`, where the ground
    station listens (udpin:host:port), as PX4 SITL does. `retry_s`: how long it waits before
    asking again for an item it missed (PX4's 0.25 s; None for MAVSDK's own 0.5 s). `on_plan`:
    called with (sysid, plan items) for every plan accepted, from a MAVSDK thread.
    """

    def __init__(
        self,
        sysid: int,
        mode: Literal["udpin", "udpout"] = "udpin",
        port: int | None = None,
        *,
        host: str = HOST,
        retry_s: float | None = PX4_RETRY_S,
        on_plan: Callable[[int, list[ServerItem]], None] | None = None,
    ) -> None:
        if not 1 <= sysid <= 254:
            raise MissionError(f"sysid {sysid} is not in 1..254")
        if mode == "udpin":
            self._relay = _Px4Storage(host, listen=port)
            self.port = self._relay.port
            self.gcs_url = f"udpout:{host}:{self.port}"
        elif mode == "udpout":
            if port is None:
                raise MissionError("a udpout stand-in needs the port to send to")
            self._relay = _Px4Storage(host, gcs=(host, port))
            self.port = port
            self.gcs_url = f"udpin:{host}:{port}"
        else:
            raise MissionError(f"unknown stand-in mode {mode!r} (udpin or udpout)")
        url = f"udpout://{host}:{self._relay.inner_port}"
        self.sysid = sysid
        self._on_plan = on_plan
        self._plans: Plans = {}
        self._got = threading.Condition()
        cfg = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
        cfg.system_id = sysid
        self._mavsdk = Mavsdk(cfg)
        cfg.destroy()
        try:
            if retry_s is not None:
                _set_timeout(self._mavsdk, retry_s)
            result = self._mavsdk.add_any_connection(url)
            if int(result) != 0:  # ConnectionResult.SUCCESS
                raise MissionError(f"MAVSDK cannot open {url}: {result!r}")
            self._server = MissionRawServer(self._mavsdk.server_component())
            self._server.subscribe_incoming_mission(self._incoming)
        except BaseException:
            self._mavsdk.destroy()
            self._relay.close()
            raise

    def __enter__(self) -> StandInVehicle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _incoming(self, result: MissionRawServerResult, plan: MissionPlan, _user: object) -> None:
        if result != MissionRawServerResult.SUCCESS:
            return
        items = list(plan.mission_items)
        # MAVSDK reports fence uploads here too; an empty plan has no type to file it under.
        mtype = items[0].mission_type if items else 0
        with self._got:
            self._plans.setdefault(mtype, []).append(items)
            self._got.notify_all()
        if self._on_plan is not None:
            self._on_plan(self.sysid, items)

    def received(self, mission_type: int = 0, timeout_s: float = 5.0) -> list[ServerItem]:
        """The last plan of `mission_type` (0 mission, 1 fence) accepted; waits for one."""
        deadline = time.monotonic() + timeout_s
        with self._got:
            while not self._plans.get(mission_type):
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(
                        f"stand-in {self.sysid} received no plan of type {mission_type}"
                    )
                self._got.wait(left)
            return self._plans[mission_type][-1]

    def uploads(self, mission_type: int = 0) -> int:
        """How many plans of `mission_type` have been accepted."""
        with self._got:
            return len(self._plans.get(mission_type, []))

    def plans(self) -> Plans:
        """Everything accepted so far (a copy)."""
        with self._got:
            return {t: list(p) for t, p in self._plans.items()}

    def close(self) -> None:
        """Stop MAVSDK and the relay: their threads and sockets. Idempotent."""
        self._mavsdk.destroy()
        self._relay.close()


def _describe(sysid: int, items: list[ServerItem]) -> str:
    kind = _KIND.get(items[0].mission_type, f"type {items[0].mission_type}") if items else "plan"
    return f"sysid {sysid}: received {kind}, {len(items)} items"


@contextlib.contextmanager
def _stop_on_sigterm(stop: threading.Event) -> Iterator[None]:
    """SIGTERM sets `stop` while inside (only the main thread can catch signals)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def serve(
    count: int,
    base_port: int = PX4_SITL_PORT,
    host: str = HOST,
    seconds: float | None = None,
    out: TextIO = sys.stdout,
    *,
    quiet: bool = True,
    stop: threading.Event | None = None,
) -> dict[int, Plans]:
    """Run `count` stand-in vehicles the way PX4 SITL runs several: instance i is sysid i + 1 and
    sends its MAVLink (1 Hz heartbeats, mission answers) to UDP host:base_port + i, where the
    ground station listens (`swathwing upload --connect udpin:HOST:PORT` per vehicle).

    Prints one line to `out` per plan received ("sysid 2: received mission, 183 items"), runs
    until `seconds` have passed (None: forever), Ctrl-C, SIGTERM or `stop` is set, then stops
    every MAVSDK instance and returns sysid -> what that vehicle accepted. `quiet`: drop MAVSDK's
    debug and info lines (`quiet_mavsdk()`), which would bury these lines.
    """
    if not 1 <= count <= 254:
        raise MissionError(f"{count} vehicles: 1 to 254 stand-ins (one sysid each)")
    if not 1 <= base_port <= 65536 - count:
        raise MissionError(f"ports {base_port}..{base_port + count - 1} are not all UDP ports")
    if quiet:
        quiet_mavsdk()
    stop = stop or threading.Event()
    printing = threading.Lock()

    def say(line: str) -> None:
        with printing:
            print(line, file=out, flush=True)

    vehicles: list[StandInVehicle] = []
    t0 = time.monotonic()
    try:
        for i in range(count):
            vehicles.append(
                StandInVehicle(
                    i + 1,
                    "udpout",
                    base_port + i,
                    host=host,
                    on_plan=lambda s, items: say(_describe(s, items)),
                )
            )
            say(f"sysid {i + 1}: stand-in vehicle sending to udp {host}:{base_port + i}")
        say(
            f"{count} stand-in vehicle{'s' * (count > 1)} ready"
            + (f" for {seconds:g} s" if seconds is not None else "")
            + " (Ctrl-C to stop)"
        )
        with _stop_on_sigterm(stop), contextlib.suppress(KeyboardInterrupt):
            stop.wait(seconds)
    finally:
        for v in vehicles:
            v.close()
    say(f"stopped after {time.monotonic() - t0:.1f} s")
    return {v.sysid: v.plans() for v in vehicles}

"""Stand-in vehicles: MAVSDK's mission server acting as autopilots, for rehearsing an upload.

A `StandInVehicle` is MAVSDK's MissionRawServer on a Mavsdk configured as an AUTOPILOT component:
it sends 1 Hz heartbeats as its sysid, takes mission and fence uploads, serves them back for the
readback, and keeps what it accepted. `serve` runs a team of them laid out like PX4 SITL's
multi-vehicle setup, so that `swathwing upload` can be tried without an aircraft or a simulator.

MAVSDK prints its log to stdout on its own; `quiet_mavsdk` is the caller's choice to stop that
(and the one place in the package that installs MAVSDK's process-wide log hook).
"""

from __future__ import annotations

import contextlib
import ctypes
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from types import FrameType
from typing import Literal, TextIO

from mavsdk import ComponentType, Configuration, LogLevel, Mavsdk, log_subscribe
from mavsdk.cmavsdk_loader import _cmavsdk_lib
from mavsdk.plugins.mission_raw_server import MissionItem as ServerItem
from mavsdk.plugins.mission_raw_server import (
    MissionPlan,
    MissionRawServer,
    MissionRawServerResult,
)

from missions.errors import MissionError

HOST = "127.0.0.1"
PX4_SITL_PORT = 14540  # PX4 SITL instance i sends its API link to UDP 14540 + i
# MAVSDK re-requests a missing item after 0.5 s; PX4 after 0.25 s (MAVLINK_MISSION_RETRY_TIMEOUT_
# DEFAULT). A stand-in acts like PX4 by default.
PX4_RETRY_S = 0.25

Plans = dict[int, list[list[ServerItem]]]
"""What a stand-in accepted: mission_type -> every plan of that type, in the order received, each
as MAVSDK's MissionRawServer items (the MISSION_ITEM_INT fields as received)."""

_KIND = {0: "mission", 1: "fence", 2: "rally points"}


_log_lock = threading.Lock()  # taken by the hook, so never while calling into MAVSDK
_install_lock = threading.Lock()
_keeps: list[list[str]] = []
_hidden: set[str] = set()
_hooked = False


def _log_hook(level: LogLevel, message: str, file: str | None, line: int) -> bool:
    """MAVSDK's log callback (from any thread): True stops MAVSDK printing the line itself."""
    if level < LogLevel.WARN:
        return True
    with _log_lock:
        for keep in _keeps:
            keep.append(f"{level.name}: {message}")
            del keep[:-200]
        return bool(_keeps) or message.startswith(tuple(_hidden))


def quiet_mavsdk(keep: list[str] | None = None, *, hide: Sequence[str] = ()) -> None:
    """Stop MAVSDK's own printing of its debug and info lines, process-wide.

    MAVSDK has one log hook per process: this is the one place that installs it (once), and
    every call adds to what it does, undoing nothing an earlier call asked for, so callers do
    not override each other (the stand-ins, the MAVSDK upload backend, the tests).

    Warnings and errors are still printed by MAVSDK, but not those that start with one of the
    `hide` prefixes. With `keep`, none is printed: each is appended to `keep` instead (its last
    200 kept), e.g. for a test to show when it fails. Several lists may keep them, each gets
    every line; passing the same list again changes nothing.
    """
    global _hooked
    with _log_lock:
        if keep is not None and all(k is not keep for k in _keeps):
            _keeps.append(keep)
        _hidden.update(hide)
    with _install_lock:
        if not _hooked:
            log_subscribe(_log_hook)
            _hooked = True


def _set_timeout(mavsdk: Mavsdk, seconds: float) -> None:
    # Mavsdk::set_timeout_s, which the Python binding does not wrap (yet): call the C API.
    lib = _cmavsdk_lib
    lib.mavsdk_set_timeout_s.argtypes = [ctypes.c_void_p, ctypes.c_double]
    lib.mavsdk_set_timeout_s.restype = None
    lib.mavsdk_set_timeout_s(mavsdk._handle, seconds)


def _free_udp_port(host: str) -> int:
    """A UDP port on `host` that was free a moment ago (bind port 0, read it back)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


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
            self.port = _free_udp_port(host) if port is None else port
            url = f"udpin://{host}:{self.port}"
            self.gcs_url = f"udpout:{host}:{self.port}"
        elif mode == "udpout":
            if port is None:
                raise MissionError("a udpout stand-in needs the port to send to")
            self.port = port
            url = f"udpout://{host}:{port}"
            self.gcs_url = f"udpin:{host}:{port}"
        else:
            raise MissionError(f"unknown stand-in mode {mode!r} (udpin or udpout)")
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
        """Stop MAVSDK: its threads and sockets. Idempotent."""
        self._mavsdk.destroy()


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

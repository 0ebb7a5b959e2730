"""The second upload backend: MAVSDK's MissionRaw (mavsdk 4.x native binding).

Same contract (`missions.link.contract`) as the pymavlink backend (`missions.link.mavlink`):
every vehicle found by its heartbeat sysid, mission (and fence) uploaded, read back and compared
on the wire values; a vehicle is ok only if the readback matches what was sent. MAVSDK runs the
protocol itself (its own timeouts and retries); it reports a vehicle's NACK as a
MissionRawResult, named here after the MAV_MISSION_* result it stands for.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar

from mavsdk import Configuration, Mavsdk
from mavsdk.plugins.mission_raw import (
    MissionItem as RawItem,
)
from mavsdk.plugins.mission_raw import (
    MissionPlan,
    MissionRaw,
    MissionRawError,
    MissionRawResult,
)

from missions.errors import MissionError
from missions.item import MISSION_TYPE_FENCE, MISSION_TYPE_MISSION
from missions.link.contract import (
    GCS_COMPID,
    GCS_SYSID,
    UploadError,
    UploadResult,
    WireItem,
    per_vehicle,
    wire_item,
)
from missions.link.mavsdk_log import quiet_mavsdk
from missions.link.readback import compare

# What MAVSDK makes of the vehicle's MAV_MISSION_* NACKs (MAVSDK's mission transfer code).
_NACK_OF = {
    MissionRawResult.TOO_MANY_MISSION_ITEMS: "MAV_MISSION_NO_SPACE",
    MissionRawResult.DENIED: "MAV_MISSION_DENIED",
    MissionRawResult.UNSUPPORTED: "MAV_MISSION_UNSUPPORTED",
    MissionRawResult.INVALID_SEQUENCE: "MAV_MISSION_INVALID_SEQUENCE",
    MissionRawResult.CURRENT_INVALID: "MAV_MISSION_ERROR",
    MissionRawResult.MISSION_TYPE_NOT_CONSISTENT: "MAV_MISSION_INVALID",
    MissionRawResult.PROTOCOL_ERROR: "MAV_MISSION_ERROR",
    MissionRawResult.TRANSFER_CANCELLED: "MAV_MISSION_OPERATION_CANCELLED",
}
_KIND = {MISSION_TYPE_MISSION: "mission", MISSION_TYPE_FENCE: "fence"}
# MAVSDK answers on its own timeouts; this only guards against a callback that never comes.
_GUARD_S = 60.0
_TRANSFERS = 6  # like the pymavlink backend: the first try and 5 retries
_RETRY_ON = frozenset({MissionRawResult.TIMEOUT})
# MAVSDK calls back when it first hears from a system (and when one times out), but not when an
# autopilot joins a system it already knows from another component (a camera or companion whose
# heartbeat came first): between callbacks the systems are looked at again this often.
_RESCAN_S = 0.5
T = TypeVar("T")


def mavsdk_url(url: str) -> str:
    """The MAVSDK spelling of a pymavlink connection string (udpin:H:P -> udpin://H:P, ...)."""
    if "://" in url:
        return url
    scheme, sep, rest = url.partition(":")
    if sep and scheme in ("udpin", "udp"):
        return f"udpin://{rest}"
    if sep and scheme == "udpout":
        return f"udpout://{rest}"
    if sep and scheme == "tcp":
        return f"tcpout://{rest}"
    if sep and scheme == "tcpin":
        return f"tcpin://{rest}"
    if url.startswith("/dev/") or url.upper().startswith("COM"):
        dev, _, baud = url.partition(",")
        return f"serial://{dev}:{baud or 57600}"
    raise MissionError(f"cannot use {url!r} with MAVSDK (udpin:, udpout:, tcp:, tcpin:, DEVICE)")


def _nack_text(e: MissionRawError, what: str) -> str:
    result = e.result
    if result in _NACK_OF:
        return f"vehicle rejected the {what}: {_NACK_OF[result]} (MAVSDK: {result.name})"
    if result == MissionRawResult.TIMEOUT:
        return f"timeout: {what} (MAVSDK gave up after its retries)"
    return f"{what} failed: MAVSDK {result.name}"


def _raw(w: WireItem) -> RawItem:
    return RawItem(
        seq=w.seq,
        frame=w.frame,
        command=w.command,
        current=w.current,
        autocontinue=w.autocontinue,
        param1=w.param1,
        param2=w.param2,
        param3=w.param3,
        param4=w.param4,
        x=w.x,
        y=w.y,
        z=w.z,
        mission_type=w.mission_type,
    )


class _Gcs:
    """One Mavsdk ground station with every link added; finds vehicles by heartbeat sysid."""

    def __init__(self, urls: Sequence[str]) -> None:
        # MAVSDK prints its debug and info chatter to stdout, which would garble the progress
        # bars; warnings and errors still go through its own printing (or a caller's `keep`),
        # but not dropped progress callbacks (MAVSDK's queue is bounded): they only thin out
        # the bar's updates.
        quiet_mavsdk(hide=("Dropping subscription callbacks",))
        # Manual configuration: sysid 255 / compid 190 like the pymavlink backend, and heartbeats
        # from the start so that a vehicle listening on udpin learns where we are.
        cfg = Configuration.create_manual(GCS_SYSID, GCS_COMPID, True)
        self.mavsdk = Mavsdk(cfg)
        cfg.destroy()
        self._lock = threading.Lock()
        self._systems: dict[int, Any] = {}
        self._news = 0  # new-system callbacks so far
        self._changed = threading.Condition()
        try:
            self.mavsdk.subscribe_on_new_system(self._on_new_system)
            for url in urls:
                murl = mavsdk_url(url)
                result = self.mavsdk.add_any_connection(murl)
                if int(result) != 0:  # ConnectionResult.SUCCESS
                    raise MissionError(f"cannot open link {url!r} ({murl}): {result!r}")
        except BaseException:
            self.mavsdk.destroy()
            raise

    def close(self) -> None:
        """Destroy the Mavsdk instance: its threads, sockets and systems."""
        self.mavsdk.destroy()

    def _on_new_system(self, _user: object) -> None:
        # From MAVSDK's callback thread: only wake the waiters, who look at the systems.
        with self._changed:
            self._news += 1
            self._changed.notify_all()

    def _known(self, sysid: int) -> Any | None:
        """The autopilot system `sysid` if MAVSDK has heard it (keeping every autopilot seen)."""
        with self._lock:
            if sysid not in self._systems:
                for s in self.mavsdk.get_systems():
                    sid = s.get_system_id()
                    if s.has_autopilot() and sid not in self._systems:
                        self._systems[sid] = s
                    else:
                        s.destroy()
            return self._systems.get(sysid)

    def system(self, sysid: int, deadline: float) -> Any | None:
        """The autopilot system `sysid` once its heartbeat is heard; None at the deadline."""
        while True:
            with self._changed:
                news = self._news
            if (system := self._known(sysid)) is not None:
                return system
            with self._changed:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                if self._news == news:  # else a system came while looking: look again
                    self._changed.wait(min(left, _RESCAN_S))

    def heard(self) -> list[int]:
        """The sysids of the autopilots found so far."""
        with self._lock:
            return sorted(self._systems)


def _upload(raw: MissionRaw, wire: Sequence[WireItem], report: Any, offset: int) -> None:
    if wire[0].mission_type == MISSION_TYPE_FENCE:
        raw.upload_geofence([_raw(w) for w in wire])  # no progress for fences in MAVSDK
        report("upload", offset + len(wire))
        return
    done = threading.Event()
    outcome: list[MissionRawResult] = []

    def on_progress(result: MissionRawResult, data: Any, _user: Any) -> None:
        if result == MissionRawResult.NEXT:
            report("upload", offset + round(data.progress * len(wire)))
            return
        outcome.append(result)
        done.set()

    raw.upload_mission_with_progress_async(MissionPlan([_raw(w) for w in wire]), on_progress)
    if not done.wait(_GUARD_S):
        raw.cancel_mission_upload()
        raise UploadError(f"timeout: MAVSDK did not finish the mission upload in {_GUARD_S:g} s")
    if outcome[0] != MissionRawResult.SUCCESS:
        raise MissionRawError(outcome[0], "upload_mission_with_progress_async()")
    report("upload", offset + len(wire))


def _download(raw: MissionRaw, mission_type: int) -> list[WireItem]:
    if mission_type == MISSION_TYPE_FENCE:
        return [wire_item(it, mission_type) for it in raw.download_geofence()]
    return [wire_item(it, mission_type) for it in raw.download_mission()]


def _retrying(what: Callable[[], T], budget_s: float) -> T:
    """Run a MAVSDK transfer, again after a timeout while `budget_s` lasts: MAVSDK gives up after
    5 retries of one item (0.5 s each), which a lossy link reaches; a new transfer starts clean.
    A vehicle that stays silent is given up when the budget is spent, like the pymavlink backend
    does after Timing.give_up_s."""
    end = time.monotonic() + budget_s
    for _ in range(_TRANSFERS - 1):
        try:
            return what()
        except MissionRawError as e:
            if e.result not in _RETRY_ON or time.monotonic() >= end:
                raise
    return what()


def _serve(
    gcs: _Gcs,
    sysid: int,
    wire: list[WireItem],
    fence_wire: list[WireItem],
    *,
    clear: bool,
    set_current: bool,
    deadline: float,
    budget: float,
    report: Any,
) -> UploadResult:
    n, nf = len(wire), len(fence_wire)
    report("connect", 0, 0)
    system = gcs.system(sysid, deadline)
    if system is None:
        heard = ", ".join(map(str, gcs.heard())) or "no vehicle"
        error = f"no heartbeat from sysid {sysid} on any link (heard: {heard})"
        return UploadResult(sysid, False, n, 0.0, error, nf)
    report("connect", 1, 1)
    t0 = time.monotonic()
    raw = MissionRaw(system)
    step = "mission"
    try:
        if clear:
            step = "mission clear"
            _retrying(raw.clear_mission, budget)
        step = "mission"
        report("upload", 0)
        _retrying(lambda: _upload(raw, wire, report, 0), budget)
        if fence_wire:
            step = "fence"
            _retrying(lambda: _upload(raw, fence_wire, report, n), budget)
        report("verify", 0)
        step = "mission readback"
        got = _retrying(lambda: _download(raw, MISSION_TYPE_MISSION), budget)
        if (err := compare(wire, got, "mission")) is not None:
            raise UploadError(err)
        report("verify", n)
        if fence_wire:
            step = "fence readback"
            got = _retrying(lambda: _download(raw, MISSION_TYPE_FENCE), budget)
            if (err := compare(fence_wire, got, "fence")) is not None:
                raise UploadError(err)
            report("verify", n + nf)
        if set_current:
            step = "set current item 0"
            _retrying(lambda: raw.set_current_mission_item(0), budget)
    except MissionRawError as e:
        report("failed", 0)
        return UploadResult(sysid, False, n, time.monotonic() - t0, _nack_text(e, step), nf)
    except MissionError as e:
        report("failed", 0)
        return UploadResult(sysid, False, n, time.monotonic() - t0, str(e), nf)
    finally:
        raw.destroy()
    report("done", n + nf)
    return UploadResult(sysid, True, n, time.monotonic() - t0, None, nf)


def upload_team_mavsdk(
    wires: Mapping[int, list[WireItem]],
    fences: Mapping[int, list[WireItem]],
    urls: Sequence[str],
    *,
    clear: bool,
    set_current: bool,
    timeout_s: float,
    reporters: Mapping[int, Any],
    give_up_s: float,
) -> list[UploadResult]:
    """`upload_team` of `missions.link.mavlink` with via="mavsdk" (this takes checked input)."""
    gcs = _Gcs(urls)
    try:
        deadline = time.monotonic() + timeout_s
        return per_vehicle(
            wires,
            lambda s: _serve(
                gcs,
                s,
                wires[s],
                fences.get(s, []),
                clear=clear,
                set_current=set_current,
                deadline=deadline,
                budget=give_up_s,
                report=reporters[s],
            ),
        )
    finally:
        gcs.close()


def download_mavsdk(
    url: str, sysid: int, mission_type: int, timeout_s: float, give_up_s: float
) -> list[WireItem]:
    """The wire items vehicle `sysid` holds, read with MAVSDK over `url`."""
    gcs = _Gcs([url])
    try:
        system = gcs.system(sysid, time.monotonic() + timeout_s)
        if system is None:
            raise UploadError(f"no heartbeat from sysid {sysid} on {url} in {timeout_s:g} s")
        raw = MissionRaw(system)
        try:
            return _retrying(lambda: _download(raw, mission_type), give_up_s)
        except MissionRawError as e:
            raise UploadError(_nack_text(e, f"{_KIND[mission_type]} readback")) from None
        finally:
            raw.destroy()
    finally:
        gcs.close()

"""The wire contract both upload backends keep: mission items as MISSION_ITEM_INT carries them,
the results and timeouts of a transfer, and the ground station's identity.

Everything here is plain values: no link, no thread, no MAVLink library state. The pymavlink
backend (`missions.link.mavlink`) and the MAVSDK backend (`missions.link.mavsdk_backend`) build
on it; `missions.link.readback` says when a readback matches what was sent.
"""

from __future__ import annotations

import math
import struct
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

from pymavlink.dialects.v20 import common as mavlink2

from missions.errors import MissionError
from missions.item import (
    FRAME_GLOBAL,
    FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_GLOBAL_TERRAIN_ALT,
    FRAME_GLOBAL_TERRAIN_ALT_INT,
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    MissionItem,
)

GCS_SYSID = 255
GCS_COMPID = mavlink2.MAV_COMP_ID_MISSIONPLANNER  # 190
Ring = Sequence[tuple[float, float]]
"""A polygon ring as (lat, lon) vertices in degrees, listed once or closed."""

Progress = Callable[[int, str, int, int], None]
"""progress(sysid, stage, done, total). Stages, in order: "connect" (0/0 until the vehicle's
heartbeat, then 1/1), "upload" and "verify" (items done of mission + fence items), then "done" or
"failed". Calls are serialised (never two at once), so a renderer need not be thread-safe."""

# frame -> its _INT variant (x/y as degE7 integers); other frames go on the wire unchanged.
INT_FRAME = {
    FRAME_GLOBAL: FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT: FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_GLOBAL_TERRAIN_ALT: FRAME_GLOBAL_TERRAIN_ALT_INT,
    FRAME_GLOBAL_INT: FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT_INT: FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_GLOBAL_TERRAIN_ALT_INT: FRAME_GLOBAL_TERRAIN_ALT_INT,
}
# _INT frame -> the frame MissionItem and the .plan use.
PLAIN_FRAME = {
    FRAME_GLOBAL_INT: FRAME_GLOBAL,
    FRAME_GLOBAL_RELATIVE_ALT_INT: FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_TERRAIN_ALT_INT: FRAME_GLOBAL_TERRAIN_ALT,
}

KIND = {MISSION_TYPE_MISSION: "mission", MISSION_TYPE_FENCE: "fence"}


class UploadError(MissionError):
    """A mission transfer failed: timeout, a vehicle's NACK, or a readback that differs."""


@dataclass(frozen=True)
class Timing:
    """Mission protocol timeouts (MAVLink's defaults) and when to give up on a silent vehicle.

    MISSION_COUNT waits `first_s` for the first request (the vehicle may be preparing its
    storage) and is resent up to `retries` times: a vehicle that never answers fails after
    `give_up_s` = (retries + 1) * first_s. Every other request (REQUEST_LIST, REQUEST_INT,
    CLEAR_ALL, SET_CURRENT: cheap and idempotent for the vehicle) is resent every `item_s` until
    the vehicle answers or has been silent for `give_up_s`. During an upload the vehicle drives:
    it asks again for what it missed, on its own timer (PX4 every 0.25 s, MAVSDK 0.5 s); resending
    items there would only restart that timer, so we wait, and restart the transfer with a new
    MISSION_COUNT after 2 * first_s of silence (the vehicle has likely given up: PX4 does at 5 s).
    A lost final ACK is waited for (retries + 1) * item_s, resending the last item (PX4 acks a
    repeated last item again); after that the readback decides. A readback the vehicle drops
    (MAVSDK's server gives up after 5 requests of one item) is started again after 2 * first_s
    of silence, at most `retries` times.
    """

    first_s: float = 1.5
    item_s: float = 0.25
    retries: int = 5

    @property
    def give_up_s(self) -> float:
        """Silence after which an exchange fails."""
        return (self.retries + 1) * self.first_s


@dataclass(frozen=True)
class UploadResult:
    """What happened to one vehicle: `ok` only if its whole mission (and fence) read back equal."""

    sysid: int
    ok: bool
    items: int  # mission items in the plan
    seconds: float  # clear + upload + readback + set current, after the heartbeat was heard
    error: str | None = None
    fence_items: int = 0
    link: str = ""  # the connection the vehicle was found on


class WireItem(NamedTuple):
    """A mission item as MISSION_ITEM_INT carries it (params and z float32, x/y int32)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int


# ----------------------------------------------------------------------------- wire values

FLOATS = struct.Struct("<5f")  # param1-4 and z as float32


def f32(value: float, what: str) -> float:
    """`value` rounded to float32, as MAVLink carries params and z; MissionError if it overflows."""
    try:
        return struct.unpack("<f", struct.pack("<f", float(value)))[0]
    except (OverflowError, struct.error) as e:
        raise MissionError(f"{what} = {value!r} does not fit a float32") from e


def _int32(value: float, scale: float, seq: int, name: str) -> int:
    v = round(value * scale)
    if not -(2**31) <= v < 2**31:
        raise MissionError(
            f"item {seq} {name} = {value!r} does not fit the int32 of MISSION_ITEM_INT"
        )
    return v


def _xy(value: float, frame: int, seq: int, name: str) -> int:
    if frame in INT_FRAME:
        if not math.isfinite(value):
            raise MissionError(
                f"item {seq} {name} is {value!r}: a global-frame item needs a position"
            )
        return _int32(value, 1e7, seq, name)
    # Non-global frames (MAV_FRAME_MISSION: DO_ items) carry param5/6 as plain integers; NaN is
    # "unused" there and int32 has no NaN, so it goes as 0.
    return _int32(value, 1.0, seq, name) if math.isfinite(value) else 0


def to_wire(
    items: Sequence[MissionItem], mission_type: int = MISSION_TYPE_MISSION
) -> list[WireItem]:
    """The MISSION_ITEM_INT values for these items (frames as their _INT variants)."""
    out = []
    for seq, it in enumerate(items):
        frame = INT_FRAME.get(int(it.frame), int(it.frame))
        try:
            p1, p2, p3, p4, z = FLOATS.unpack(FLOATS.pack(*it.params, it.alt))
        except (OverflowError, struct.error):
            # One of them does not fit: name it (the error message is only built here).
            for k, v in enumerate(it.params):
                f32(v, f"item {seq} param{k + 1}")
            f32(it.alt, f"item {seq} altitude")
            raise
        out.append(
            WireItem(
                seq=seq,
                frame=frame,
                command=int(it.command),
                # The first item is marked current, as QGroundControl does (MAVSDK insists).
                current=int(seq == 0),
                autocontinue=int(bool(it.autocontinue)),
                param1=p1,
                param2=p2,
                param3=p3,
                param4=p4,
                x=_xy(it.lat, frame, seq, "latitude"),
                y=_xy(it.lon, frame, seq, "longitude"),
                z=z,
                mission_type=mission_type,
            )
        )
    return out


def from_wire(w: WireItem) -> MissionItem:
    """The MissionItem a wire item stands for (frames back to the plain variants of the .plan)."""
    frame = PLAIN_FRAME.get(w.frame, w.frame)
    scale = 1e-7 if w.frame in INT_FRAME else 1.0
    return MissionItem(
        command=w.command,
        params=(w.param1, w.param2, w.param3, w.param4),
        lat=w.x * scale,
        lon=w.y * scale,
        alt=w.z,
        frame=frame,
        autocontinue=bool(w.autocontinue),
    )


def wire_item(item: object, mission_type: int | None = None) -> WireItem:
    """The WireItem of anything with MISSION_ITEM_INT's field names (a pymavlink message, a
    MAVSDK mission item); `mission_type` where the source carries none or another."""
    w = WireItem(*(getattr(item, f) for f in WireItem._fields))
    return w if mission_type is None else w._replace(mission_type=mission_type)


def command_name(command: int) -> str:
    """MAV_CMD_NAV_TAKEOFF -> "NAV_TAKEOFF" (the number for a command MAVLink does not name)."""
    entry = mavlink2.enums["MAV_CMD"].get(command)
    return entry.name.removeprefix("MAV_CMD_") if entry else f"command {command}"


# ----------------------------------------------------------------------------- fences


def fence_items(polygons: Sequence[Ring]) -> list[MissionItem]:
    """FENCE items for no-fly polygons: one NAV_FENCE_POLYGON_VERTEX_EXCLUSION per vertex."""
    out = []
    for k, ring in enumerate(polygons):
        pts = [(float(p[0]), float(p[1])) for p in ring]
        if len(pts) > 1 and pts[0] == pts[-1]:
            pts.pop()  # the protocol lists each vertex once
        if len(pts) < 3:
            raise MissionError(f"no-fly zone {k} has {len(pts)} distinct vertices; at least 3")
        for lat, lon in pts:
            if not (-90 <= lat <= 90 and -180 <= lon <= 180):
                raise MissionError(f"no-fly zone {k}: vertex ({lat}, {lon}) is not a lat/lon")
            out.append(
                MissionItem(
                    command=NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
                    params=(float(len(pts)), 0.0, 0.0, 0.0),
                    lat=lat,
                    lon=lon,
                    alt=0.0,
                    frame=FRAME_GLOBAL,
                )
            )
    return out


# ----------------------------------------------------------------------------- a team


class Reporter:
    """Throttled, serialised progress calls for one vehicle (both backends report through it)."""

    _lock = threading.Lock()

    def __init__(self, sysid: int, total: int, progress: Progress | None) -> None:
        self.sysid = sysid
        self.total = total
        self.progress = progress
        self.step = max(1, total // 100)
        self._last = (None, -1)

    def __call__(self, stage: str, done: int, total: int | None = None) -> None:
        if self.progress is None:
            return
        total = self.total if total is None else total
        prev_stage, prev_done = self._last
        if stage == prev_stage and done != total and done - prev_done < self.step:
            return
        self._last = (stage, done)
        with Reporter._lock:
            self.progress(self.sysid, stage, done, total)


def per_vehicle(
    wires: Mapping[int, Sequence[WireItem]], serve: Callable[[int], UploadResult]
) -> list[UploadResult]:
    """serve(sysid) for every vehicle, each in its own thread; results in sysid order.

    A vehicle whose serve raises fails alone, with the error as its result: a bug must never
    pass for a vehicle's success.
    """
    results: dict[int, UploadResult] = {}

    def work(s: int) -> None:
        try:
            results[s] = serve(s)
        except Exception as e:
            results[s] = UploadResult(s, False, len(wires[s]), 0.0, f"internal error: {e!r}")

    threads = [
        threading.Thread(target=work, args=(s,), name=f"vehicle {s}", daemon=True)
        for s in sorted(wires)
    ]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    return [results[s] for s in sorted(wires)]

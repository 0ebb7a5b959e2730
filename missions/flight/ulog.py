"""What a PX4 flight log (ULog) says about a survey flight: photos, track, camera, landing.

The same topics are logged by PX4 SITL and by real aircraft (PX4 v1.16 measured):

- ``camera_capture``: one record per photo with the vehicle's lat/lon/alt and attitude ``q``
  (published by ``camera_feedback`` from the trigger, or from the camera's hot shoe with
  CAM_CAP_FBACK = 1); ``camera_trigger`` holds the trigger times and sequence numbers, and
  also one record at time 0 when the driver starts, which is not a photo;
- ``vehicle_command`` with DO_SET_CAM_TRIGG_DIST (206): when the navigator switched the camera
  on (param1 > 0, the trigger distance) and off, as it ran the mission's items;
- ``vehicle_global_position``: the track; ``vehicle_land_detected``: takeoff and landing;
  ``vehicle_status``: arming; the parameter MAV_SYS_ID: which vehicle flew.

Times are seconds since the autopilot booted (the log's own microsecond timestamps / 1e6).
"""

from __future__ import annotations

import math
import mmap
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from missions.flight.errors import FlightError

ULOG_MAGIC = b"ULog\x01\x12\x35"
_HEADER_BYTES = 16  # magic (7), version (1), timestamp (8)
CMD_DO_SET_CAM_TRIGG_DIST = 206
ARMING_STATE_ARMED = 2  # vehicle_status.arming_state

TOPICS = (
    "camera_capture",
    "camera_trigger",
    "vehicle_command",
    "vehicle_global_position",
    "vehicle_land_detected",
    "vehicle_status",
    "mission_result",
)
"""The topics read; a trimmed log (tests/data) keeps only these."""


@dataclass(frozen=True)
class FlightLog:
    """One flight as its log saw it. Arrays are numpy, times in seconds since boot."""

    path: str
    sysid: int | None  # MAV_SYS_ID, if the log has parameters
    track_t: np.ndarray
    track_lat: np.ndarray
    track_lon: np.ndarray
    track_alt: np.ndarray
    photo_t: np.ndarray
    photo_lat: np.ndarray
    photo_lon: np.ndarray
    photo_alt: np.ndarray
    photo_source: str  # "camera_capture" or "camera_trigger" (positions from the track)
    camera: tuple[tuple[float, float], ...]  # (time, trigger distance): 0 = camera off
    armed: bool
    airborne: tuple[tuple[float, float | None], ...]  # (takeoff, touchdown or None) per flight
    mission_finished: bool
    messages: tuple[str, ...] = field(default=(), repr=False)
    parameters: dict[str, float] = field(default_factory=dict, repr=False)  # at boot

    @property
    def takeoff_s(self) -> float | None:
        """The first takeoff (None: it never flew)."""
        return self.airborne[0][0] if self.airborne else None

    @property
    def landing_s(self) -> float | None:
        """The last touchdown (None: it never flew, or the log ends in the air)."""
        return self.airborne[-1][1] if self.airborne else None

    @property
    def landed(self) -> bool:
        """It took off and came down again (after its last flight, if the log holds several)."""
        return self.landing_s is not None

    @property
    def flight_time_s(self) -> float | None:
        """Time in the air, takeoff to touchdown, summed over the log's flights (None if it
        did not fly and land)."""
        if not self.landed:
            return None
        return sum(t1 - t0 for t0, t1 in self.airborne if t1 is not None)

    def camera_on(self) -> list[tuple[float, float]]:
        """Intervals (t0, t1) while a camera-on item was in force (until the log's end)."""
        out, since = [], None
        for t, dist in self.camera:
            if dist > 0 and since is None:
                since = t
            elif dist <= 0 and since is not None:
                out.append((since, t))
                since = None
        if since is not None:
            end = float(self.track_t[-1]) if len(self.track_t) else since
            out.append((since, end))
        return out


def check_complete(path: Path) -> None:
    """Raise FlightError unless `path` is a ULog whose every message is complete.

    pyulog stops quietly at a message cut short, so a file cut off in the middle of a flight
    would read as a short flight: walking the message headers finds it.
    """
    try:
        with open(path, "rb") as f:
            head = f.read(_HEADER_BYTES)
            if len(head) < _HEADER_BYTES or not head.startswith(ULOG_MAGIC):
                raise FlightError(f"{path}: not a ULog (PX4 flight log): no ULog header")
            # mapped, not read: a real aircraft's log can be gigabytes
            with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as data:
                n, off = len(data), _HEADER_BYTES
                unpack = struct.Struct("<H").unpack_from
                while off + 3 <= n:
                    off += 3 + unpack(data, off)[0]
    except OSError as e:
        raise FlightError(f"{path}: cannot read: {e.strerror or e}") from None
    if off != n:
        raise FlightError(
            f"{path}: truncated ULog: its last message ends {off - n} bytes past the end of the "
            f"file ({n} bytes)"
        )


def _topics(path: Path) -> tuple[dict[str, dict[str, np.ndarray]], object]:
    from pyulog import ULog

    try:
        log = ULog(str(path), message_name_filter_list=list(TOPICS), disable_str_exceptions=True)
    except Exception as e:  # pyulog raises whatever its parser hits on a broken file
        raise FlightError(f"{path}: not a readable ULog: {e}") from None
    out: dict[str, dict[str, np.ndarray]] = {}
    for d in log.data_list:
        if d.multi_id == 0:
            out[d.name] = d.data
    return out, log


def _sysid(log: object) -> int | None:
    value = getattr(log, "initial_parameters", {}).get("MAV_SYS_ID")
    return int(value) if value is not None else None


def _finite_fix(lat: np.ndarray, lon: np.ndarray) -> np.ndarray:
    # (0, 0) is what an unset position looks like in these topics
    return np.isfinite(lat) & np.isfinite(lon) & ~((lat == 0) & (lon == 0))


def _airborne(ld: dict[str, np.ndarray] | None) -> tuple[tuple[float, float | None], ...]:
    """(takeoff, touchdown) of every flight in the log, from vehicle_land_detected.landed (a
    touchdown of None: still in the air when the log ends)."""
    if ld is None or not len(ld["timestamp"]):
        return ()
    t = ld["timestamp"] / 1e6
    landed = ld["landed"].astype(bool)
    up = np.flatnonzero(landed[:-1] & ~landed[1:]) + 1
    down = np.flatnonzero(~landed[:-1] & landed[1:]) + 1
    out = []
    for k in up:
        later = down[down > k]
        out.append((float(t[k]), float(t[later[0]]) if len(later) else None))
    return tuple(out)


def read_flight(path: str | os.PathLike[str], *, need_photos: bool = True) -> FlightLog:
    """Read one flight log; FlightError (one line, naming the file) if it is not a ULog, is
    truncated, or (with `need_photos`) holds no camera events."""
    path = Path(path)
    check_complete(path)
    topics, log = _topics(path)
    gp = topics.get("vehicle_global_position")
    if gp is None or not len(gp["timestamp"]):
        raise FlightError(f"{path}: no vehicle_global_position: the log has no track")
    ok = _finite_fix(gp["lat"], gp["lon"])
    if "lat_lon_valid" in gp:
        ok &= gp["lat_lon_valid"].astype(bool)
    track_t = gp["timestamp"][ok] / 1e6
    track_lat, track_lon = gp["lat"][ok].astype(float), gp["lon"][ok].astype(float)
    track_alt = gp["alt"][ok].astype(float)

    cc, ct = topics.get("camera_capture"), topics.get("camera_trigger")
    source = "camera_capture"
    if cc is not None and len(cc["timestamp"]):
        fix = _finite_fix(cc["lat"], cc["lon"])
        photo_t = cc["timestamp"][fix] / 1e6
        photo_lat, photo_lon = cc["lat"][fix].astype(float), cc["lon"][fix].astype(float)
        photo_alt = cc["alt"][fix].astype(float)
    elif ct is not None and len(ct["timestamp"]):
        source = "camera_trigger"
        # the trigger driver publishes one record at start-up (timestamp 0): not a photo
        photo_t = ct["timestamp"][ct["timestamp"] > 0] / 1e6
        photo_lat = np.interp(photo_t, track_t, track_lat)
        photo_lon = np.interp(photo_t, track_t, track_lon)
        photo_alt = np.interp(photo_t, track_t, track_alt)
    else:
        photo_t = photo_lat = photo_lon = photo_alt = np.empty(0)
    if need_photos and not len(photo_t):
        raise FlightError(
            f"{path}: no camera events (no camera_capture or camera_trigger records): was the "
            "camera trigger on (TRIG_MODE, TRIG_INTERFACE)?"
        )

    camera: list[tuple[float, float]] = []
    vc = topics.get("vehicle_command")
    if vc is not None:
        for k in np.flatnonzero(vc["command"] == CMD_DO_SET_CAM_TRIGG_DIST):
            dist = float(vc["param1"][k])
            camera.append((float(vc["timestamp"][k]) / 1e6, dist if math.isfinite(dist) else 0.0))

    vs = topics.get("vehicle_status")
    armed = bool(vs is not None and np.any(vs["arming_state"] == ARMING_STATE_ARMED))
    mr = topics.get("mission_result")
    finished = bool(mr is not None and len(mr["timestamp"]) and mr["finished"][-1])
    messages = tuple(m.message for m in getattr(log, "logged_messages", ()))
    return FlightLog(
        path=str(path),
        sysid=_sysid(log),
        track_t=track_t,
        track_lat=track_lat,
        track_lon=track_lon,
        track_alt=track_alt,
        photo_t=photo_t,
        photo_lat=photo_lat,
        photo_lon=photo_lon,
        photo_alt=photo_alt,
        photo_source=source,
        camera=tuple(camera),
        armed=armed,
        airborne=_airborne(topics.get("vehicle_land_detected")),
        mission_finished=finished,
        messages=messages,
        parameters=dict(getattr(log, "initial_parameters", {})),
    )


def trim(
    src: str | os.PathLike[str], dst: str | os.PathLike[str], track_hz: float | None = None
) -> None:
    """Write a smaller copy of a ULog: only `TOPICS` (the measures read the same figures from
    it), the track thinned to `track_hz` if given."""
    from pyulog import ULog

    src = Path(src)
    check_complete(src)
    log = ULog(str(src), message_name_filter_list=list(TOPICS))
    for d in log.data_list:
        if d.name == "vehicle_global_position" and track_hz:
            t = d.data["timestamp"]
            keep = np.concatenate(([True], np.diff(np.floor(t / (1e6 / track_hz))) > 0))
            d.data = {k: v[keep] for k, v in d.data.items()}
    log.write_ulog(str(dst))

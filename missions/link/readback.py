"""When a mission read back from a vehicle is the mission that was sent.

An autopilot stores a mission item in its own struct, not MAVLink's, and a readback returns what
it stored. PX4 v1.16 (`src/modules/mavlink/mavlink_mission.cpp`) drops some params, keeps some
as yes/no or as integers and wraps headings to [0, 360); `PX4_STORES` says which, per command,
as measured by reading back from PX4 SITL a mission with a value in every slot (the SITL tests
do it again). Of a geofence it keeps positions, altitudes and param1 only, in the global frame.
Everything else (positions as 1e7 integers, altitudes and other params as float32, every DO_
command) comes back exactly; so does the frame of a positional item, AMSL (0, read back over
MISSION_ITEM_INT as 5: terrain following) or relative to home (3, as 6), its altitude a float32.
An autopilot that keeps everything (an echo) matches too.

`compare` takes a field as matching when it reads back as sent or as PX4 keeps what was sent,
so it still catches every real difference: a coordinate, an altitude, a trigger distance, a
command, a frame, the order, the count.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Sequence

from missions.item import (
    FRAME_GLOBAL_INT,
    MISSION_TYPE_MISSION,
    NAV_LAND,
    NAV_LOITER_TO_ALT,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
)
from missions.link.contract import FLOATS, INT_FRAME, WireItem, command_name, f32

NAV_LOITER_UNLIM = 17
NAV_LOITER_TIME = 19
NAV_VTOL_TAKEOFF = 84
NAV_VTOL_LAND = 85
DO_JUMP = 177

HEADING_TOL_DEG = 1e-3
"""PX4 keeps a heading in radians (float32): 725° reads back as 4.99997°, not 5°."""


def _exact(v: float) -> float:
    return v


def _dropped(v: float) -> float:
    return 0.0


def _yes_no(v: float) -> float:
    # a bool in PX4's struct: set by a positive value only (NaN and negatives are "no")
    return 1.0 if v > 0 else 0.0


def _integer(v: float) -> float:
    return float(math.trunc(v)) if math.isfinite(v) else 0.0


def _heading(v: float) -> float:
    return v if math.isnan(v) else v % 360.0


Rule = Callable[[float], float]
_TAKEOFF: tuple[Rule, Rule, Rule, Rule] = (_dropped, _dropped, _dropped, _heading)

PX4_STORES: dict[int, tuple[Rule, Rule, Rule, Rule]] = {
    NAV_WAYPOINT: (_exact, _exact, _dropped, _heading),  # hold time, accept radius kept
    NAV_LOITER_UNLIM: (_dropped, _dropped, _exact, _heading),  # loiter radius kept
    NAV_LOITER_TIME: (_exact, _yes_no, _exact, _yes_no),  # heading required, exit xtrack
    NAV_LAND: (_dropped, _integer, _dropped, _heading),  # precision-land mode an integer
    NAV_TAKEOFF: _TAKEOFF,
    NAV_LOITER_TO_ALT: (_yes_no, _exact, _dropped, _yes_no),
    NAV_VTOL_TAKEOFF: _TAKEOFF,
    NAV_VTOL_LAND: _TAKEOFF,
    DO_JUMP: (_integer, _integer, _exact, _exact),
}
"""command -> how PX4 v1.16 stores param1..param4 (commands not listed: every param exactly)."""

_PARAMS = ("param1", "param2", "param3", "param4")


def px4_stored(w: WireItem) -> WireItem:
    """The item as a PX4 v1.16 readback returns it (what its mission storage keeps)."""
    if w.mission_type != MISSION_TYPE_MISSION:
        # A geofence or rally point keeps its position, altitude and param1 (vertex count or
        # radius), in the global frame; nothing of autocontinue.
        return w._replace(
            frame=FRAME_GLOBAL_INT, autocontinue=0, param2=0.0, param3=0.0, param4=0.0
        )
    rules = PX4_STORES.get(w.command)
    if rules is None:
        return w
    kept = FLOATS.unpack(
        FLOATS.pack(*(rule(getattr(w, p)) for rule, p in zip(rules, _PARAMS, strict=True)), w.z)
    )
    return w._replace(param1=kept[0], param2=kept[1], param3=kept[2], param4=kept[3])


def _same(a: float, b: float, heading: bool = False) -> bool:
    if a == b or (math.isnan(a) and math.isnan(b)):
        return True
    if heading and math.isfinite(a) and math.isfinite(b):
        return abs((a - b + 180.0) % 360.0 - 180.0) <= HEADING_TOL_DEG
    return False


def _identical(s: WireItem, g: WireItem) -> bool:
    """A quick yes: the same fields and float bits (a no is left to the field-by-field check,
    which also takes -0.0 for 0.0, any NaN for NaN and what PX4 makes of a field)."""
    try:
        return (
            g.command == s.command
            and g.x == s.x
            and g.y == s.y
            and g.autocontinue == s.autocontinue
            and INT_FRAME.get(g.frame, g.frame) == s.frame
            and FLOATS.pack(s.param1, s.param2, s.param3, s.param4, s.z)
            == FLOATS.pack(g.param1, g.param2, g.param3, g.param4, g.z)
        )
    except (OverflowError, struct.error):
        return False


def _differences(s: WireItem, g: WireItem) -> list[str]:
    k = px4_stored(s)
    rules = PX4_STORES.get(s.command) if s.mission_type == MISSION_TYPE_MISSION else None
    diffs = []
    read_frame = INT_FRAME.get(g.frame, g.frame)
    if read_frame not in (s.frame, k.frame):
        px4 = "" if k.frame == s.frame else f" (PX4 keeps {k.frame})"
        diffs.append(f"frame sent {s.frame}{px4}, read {g.frame}")
    for field in ("command", "autocontinue", "x", "y"):
        sent, kept, read = getattr(s, field), getattr(k, field), getattr(g, field)
        if read not in (sent, kept):
            px4 = "" if kept == sent else f" (PX4 keeps {kept})"
            diffs.append(f"{field} sent {sent}{px4}, read {read}")
    for i, field in enumerate((*_PARAMS, "z")):
        heading = rules is not None and i < 4 and rules[i] is _heading
        sent, kept, read = getattr(s, field), getattr(k, field), f32(getattr(g, field), field)
        if _same(sent, read, heading) or _same(kept, read, heading):
            continue
        px4 = "" if _same(sent, kept) else f" (PX4 keeps {kept!r})"
        diffs.append(f"{field} sent {sent!r}{px4}, read {read!r}")
    return diffs


def compare(sent: Sequence[WireItem], got: Sequence[WireItem], what: str = "mission") -> str | None:
    """None if the vehicle holds what was sent (as sent, or as PX4 stores it), else where and
    how it differs."""
    if len(got) != len(sent):
        return f"{what} readback has {len(got)} items, {len(sent)} were sent"
    for s, g in zip(sent, got, strict=True):
        if _identical(s, g):
            continue
        if diffs := _differences(s, g):
            return (
                f"{what} readback differs at item {s.seq} ({command_name(s.command)}): "
                + "; ".join(diffs)
            )
    return None

"""A MAVLink mission item as swathwing writes it (files, upload)."""

from __future__ import annotations

from dataclasses import dataclass

# MAV_CMD
NAV_WAYPOINT = 16
NAV_RETURN_TO_LAUNCH = 20
NAV_LAND = 21
NAV_TAKEOFF = 22
NAV_LOITER_TO_ALT = 31
DO_LAND_START = 189
DO_CHANGE_SPEED = 178
DO_SET_CAM_TRIGG_DIST = 206
NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
# MAV_FRAME
FRAME_MISSION = 2
FRAME_GLOBAL_RELATIVE_ALT = 3
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
FRAME_GLOBAL = 0
FRAME_GLOBAL_INT = 5
FRAME_GLOBAL_TERRAIN_ALT = 10
FRAME_GLOBAL_TERRAIN_ALT_INT = 11
# MAV_MISSION_TYPE
MISSION_TYPE_MISSION = 0
MISSION_TYPE_FENCE = 1


@dataclass(frozen=True)
class MissionItem:
    """One mission item. Positional items carry lat/lon (degrees) and alt (m above home).

    `params` are param1..param4; lat, lon, alt are param5..param7 (x, y, z).
    Non-positional (DO_) items have lat = lon = alt = 0 and frame FRAME_MISSION.
    """

    command: int
    params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    lat: float = 0.0
    lon: float = 0.0
    alt: float = 0.0
    frame: int = FRAME_GLOBAL_RELATIVE_ALT
    autocontinue: bool = True

    @property
    def positional(self) -> bool:
        """True for items the vehicle flies to (waypoints, takeoff, loiter, land)."""
        return self.command in (NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF, NAV_LOITER_TO_ALT)

"""A planned route -> PX4 fixed-wing mission items (one mission, or sorties within an item budget).

What the items look like and why (measured PX4 behaviour in ../shared/px4-facts.md):

- NAV_TAKEOFF. PX4 fixed wing takes off along the course from the launch point to the takeoff
  item's horizontal position and completes the item at its altitude (PX4 user guide, "Mission
  Mode (Fixed-Wing)", Mission Takeoff). So the item stands ahead of the launch point on the launch
  heading, where a climb of `takeoff_climb_deg` reaches the clearance altitude, and the transit
  to the survey is planned from that pose. param1 = pitch (QGC's 15 degree default).
- DO_CHANGE_SPEED (param1 0 = airspeed, param2 speed, param3 -1 = throttle unchanged).
- Transects. PX4 runs the items after waypoint k when it switches past k, about S before k on a
  straight continuation. For a transect E -> X on heading u the mission has waypoint A = E + S u
  followed by camera on (DO_SET_CAM_TRIGG_DIST d, param3 = 1: one picture at once) and waypoint
  B = X + S u followed by camera off (distance 0, param3 = 1: a last picture at the end), so the
  camera is on exactly over [E, X] as PX4 flies it. No lead-in or run-out waypoint is needed:
  the turn polygon's last vertex already lies on the transect's line before the lead-in, and
  the next turn's first vertex on the line after the run-out; a waypoint between them would be
  collinear. B must not lie past the start of the next turn: where the run-out (plus any
  straight the transition starts with) is shorter than S, the run-out is extended to S and the
  turn is re-planned from there. A transect shorter than S is handled too: PX4 cannot switch past
  B before B is its target, which it becomes at E, so it switches at max(X, E) = X. (The simpler
  model of ../shared/tools/verify_plan.py clips the shift to the start of the leg into B and so
  sees such a transect imaged over [E, E + S]; the two models agree on legs longer than S.)
- Turns: each arc becomes the polygon circumscribed about it (`geometry.path_vertices`);
  a radius-R fillet at every vertex is exactly the planned arc, so the polyline is flyable with
  radius R by construction and no fillet reaches into an imaging leg (the fillets of a turn end
  where its arcs end: at the run-out and lead-in points, outside [E, X]).
- End 'land': DO_LAND_START, NAV_LOITER_TO_ALT, NAV_LAND into the landing heading. The orbit centre
  C is offset by the loiter radius from the approach line so that the orbit's tangent exit lies on
  the line at D = approach altitude / tan(glide slope) before the land point: PX4's feasibility
  check measures the glide over sqrt(|C - P|^2 - r^2) = D (FeasibilityChecker::
  checkFixedWindLandApproach). The transit ends on the line through C towards P, entering the
  orbit where that line meets the circle, so the polyline has no corner at C.
- Terrain (`settings.terrain`, `--dem`): the sortie's entries go through `follow_terrain`:
  altitudes AMSL (MAV_FRAME_GLOBAL) that keep the heights above the DEM's ground, waypoints added
  on the legs where the line would leave the band (missions.terrain.follow), the takeoff item
  where the climb reaches its clearance above the ground, the orbit and the land point at the
  land point's ground. The item limit counts the added waypoints.
- End 'rtl': NAV_RETURN_TO_LAUNCH (only for vehicles with MIS_TKO_LAND_REQ = 0: PX4 fixed wing
  refuses to arm on a mission without a landing by default).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from shapely.geometry import LineString, Polygon
from shapely.geometry import Point as ShapelyPoint
from shapely.geometry.base import BaseGeometry
from shapely.ops import unary_union

from geo.frame import LocalFrame
from missions.aircraft.vehicle import MissionSettings
from missions.build.geometry import (
    POSE_TOL_M,
    POSE_TOL_RAD,
    fillet_tangents,
    leading_straight,
    path_end_pose,
    path_start_pose,
    path_vertices,
    same_pose,
    wrap_angle,
)
from missions.build.timing import Clock, Place
from missions.errors import MissionError
from missions.item import (
    DO_CHANGE_SPEED,
    DO_LAND_START,
    DO_SET_CAM_TRIGG_DIST,
    FRAME_GLOBAL,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_MISSION,
    NAV_LAND,
    NAV_LOITER_TO_ALT,
    NAV_RETURN_TO_LAUNCH,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    MissionItem,
)
from missions.terrain.follow import Profile, follow
from planner.detour import NoFlyMap, safe_transition
from planner.dubins import dubins_path
from planner.path import Point, Pose, Segment, sample_path
from planner.route import Route

# Items of a landing pattern after the last survey waypoint: DO_LAND_START, loiter, land.
LANDING_ITEMS = 3
# Sampling step (m) when testing a transit against no-fly zones: a 2 m chord of a 40 m arc
# strays 1.3 cm from it.
_NOFLY_SAMPLE_M = 2.0
# Where a turn polygon's legs (outside the arcs) clip a no-fly zone, the step is halved up to
# this many times: the polygon then hugs the arc within R (1 / cos(delta / 32) - 1), 0.2 mm at R 40.
_DENSIFY_STEPS = 4

NoFly = Sequence[Polygon] | BaseGeometry | None


@dataclass(frozen=True)
class _Entry:
    """A mission item in local metres (xy None for DO items)."""

    command: int
    params: tuple[float, float, float, float]
    xy: Point | None = None
    alt: float = 0.0


@dataclass(frozen=True)
class LandingPattern:
    """A PX4 fixed-wing landing: orbit down to the approach altitude, glide into `heading`."""

    land: Point
    heading: float
    loiter_center: Point
    loiter_radius: float  # MAVLink sign: > 0 clockwise, < 0 counter-clockwise
    exit_point: Point  # where the orbit's tangent leaves for the land point
    entry: Pose  # where and how the transit meets the orbit: on the line C -> land, towards it


def _unit(h: float) -> np.ndarray:
    return np.array([math.cos(h), math.sin(h)])


def takeoff_pose(launch: Pose, settings: MissionSettings) -> Pose:
    """Pose at the NAV_TAKEOFF item: ahead on the launch heading, at the end of the climb (with
    terrain: where the climb reaches the clearance above the ground under it)."""
    if settings.terrain is not None:
        d = settings.terrain.takeoff(
            launch, settings.clearance_altitude, settings.takeoff_climb_deg
        )[0]
    else:
        d = settings.clearance_altitude / math.tan(math.radians(settings.takeoff_climb_deg))
    p = np.asarray(launch[:2], dtype=float) + d * _unit(launch[2])
    return (float(p[0]), float(p[1]), float(launch[2]))


def landing_pattern(
    launch: Pose, settings: MissionSettings, came_from: Point | None = None
) -> LandingPattern:
    """The landing pattern for these settings; the orbit lies on the side nearer `came_from`."""
    land_pose = settings.landing if settings.landing is not None else launch
    p = np.asarray(land_pose[:2], dtype=float)
    h = float(land_pose[2])
    u, n = _unit(h), _unit(h + math.pi / 2)
    r = settings.loiter_radius_m
    exit_pt = p - settings.approach_distance * u
    left, right = exit_pt + r * n, exit_pt - r * n
    side = 1.0
    if came_from is not None:
        q = np.asarray(came_from, dtype=float)
        # Ties go left, so the choice is deterministic.
        side = 1.0 if np.hypot(*(q - left)) <= np.hypot(*(q - right)) else -1.0
    c = left if side > 0 else right
    # Centre on the left of the final heading: the aircraft leaves the orbit turning left (CCW).
    signed = -r if side > 0 else r
    to_land = p - c
    psi = math.atan2(to_land[1], to_land[0])
    entry = c - r * to_land / np.hypot(*to_land)
    return LandingPattern(
        land=(float(p[0]), float(p[1])),
        heading=h,
        loiter_center=(float(c[0]), float(c[1])),
        loiter_radius=signed,
        exit_point=(float(exit_pt[0]), float(exit_pt[1])),
        entry=(float(entry[0]), float(entry[1]), psi),
    )


def _polygons(nofly: NoFly) -> list[Polygon]:
    """No-fly zones as a list of polygons (from a sequence or one shapely geometry)."""
    if nofly is None:
        return []
    geoms = [nofly] if isinstance(nofly, BaseGeometry) else list(nofly)
    out: list[Polygon] = []
    for g in geoms:
        out.extend(p for p in getattr(g, "geoms", [g]) if not p.is_empty)
    return out


def _enters(line_pts: np.ndarray, zones: BaseGeometry) -> bool:
    """True if the polyline runs inside the zones for more than a millimetre."""
    if len(line_pts) < 2:
        return False
    return zones.intersection(LineString(line_pts)).length > POSE_TOL_M


class _Builder:
    """Mission pieces for one route, in local metres; sorties are assembled from them."""

    def __init__(
        self,
        route: Route,
        settings: MissionSettings,
        launch: Pose,
        nofly: NoFly,
    ) -> None:
        if not route.transects:
            raise MissionError("the route has no transects: nothing to survey")
        if settings.trigger_distance_m is None:
            raise MissionError("trigger_distance_m is not set: give a camera or a trigger distance")
        if not (math.isfinite(route.turn_radius) and route.turn_radius > 0):
            raise MissionError(f"turn radius must be > 0, got {route.turn_radius!r}")
        if settings.end == "land" and settings.loiter_radius_m < route.turn_radius - POSE_TOL_M:
            raise MissionError(
                f"loiter_radius_m ({settings.loiter_radius_m:g} m) is below the turn radius "
                f"({route.turn_radius:g} m): the aircraft cannot fly that orbit"
            )
        for k, t in enumerate(route.transects):
            if t.length <= POSE_TOL_M:
                raise MissionError(f"transect {k} has zero length")
        self.route = route
        self.settings = settings
        self.launch = (float(launch[0]), float(launch[1]), float(launch[2]))
        self.nofly_polygons = _polygons(nofly)
        self.zones = unary_union(self.nofly_polygons) if self.nofly_polygons else None
        self._detour_map = None  # planner.detour.NoFlyMap, built on first need
        self.radius = float(route.turn_radius)
        self.step = settings.turn_step
        self.n = len(route.transects)
        self._turns: dict[int, np.ndarray] = {}
        self.last_profile: Profile | None = None  # of the last sortie built with terrain
        self.last_items: Counter[int] = Counter()

    # -- geometry of the route ------------------------------------------------------------

    def transition(self, i: int) -> tuple[Segment, ...]:
        """route.transitions[i], or () where the route has none."""
        trs = self.route.transitions
        return tuple(trs[i]) if i < len(trs) else ()

    def lead_in_pose(self, j: int) -> Pose:
        """Pose at the start of transect j's lead-in."""
        t = self.route.transects[j]
        p = np.asarray(t.entry) - self.route.lead_in * _unit(t.heading)
        return (float(p[0]), float(p[1]), t.heading)

    def switch(self, j: int) -> float:
        """How far before a waypoint on transect j's line PX4 switches past it (by the ground
        speed along it in the planned wind)."""
        return self.settings.switch_distance(self.route.transects[j].heading)

    def run_out_pose(self, j: int, extended: bool = True) -> Pose:
        """Pose at the end of transect j's run-out (extended to the switch distance if shorter)."""
        t = self.route.transects[j]
        length = max(self.route.run_out, self.switch(j)) if extended else self.route.run_out
        p = np.asarray(t.exit) + length * _unit(t.heading)
        return (float(p[0]), float(p[1]), t.heading)

    def _usable(self, path: tuple[Segment, ...], j: int, end: Pose) -> bool:
        """True if `path` starts at transect j's planned run-out, ends at `end`, and stays
        straight for at least the switch distance after the transect's exit."""
        p0, p1 = path_start_pose(path), path_end_pose(path)
        if p0 is None or p1 is None:
            return False
        room = self.route.run_out + leading_straight(path)
        start = self.run_out_pose(j, False)
        return same_pose(p0, start) and same_pose(p1, end) and self.switch(j) <= room + POSE_TOL_M

    def _collinear_ahead(self, a: Pose, b: Pose) -> bool:
        """True if pose b lies on a's line, same heading: the aircraft just flies on."""
        if abs(wrap_angle(a[2] - b[2])) > POSE_TOL_RAD:
            return False
        d = np.asarray(b[:2]) - np.asarray(a[:2])
        u = _unit(a[2])
        return abs(float(u[0] * d[1] - u[1] * d[0])) <= POSE_TOL_M

    def transit(self, q0: Pose, q1: Pose) -> tuple[Segment, ...]:
        """Shortest radius-R path q0 -> q1, routed around no-fly zones if it would enter one."""
        path = tuple(dubins_path(q0, q1, self.radius))
        if self.zones is not None and _enters(sample_path(path, _NOFLY_SAMPLE_M), self.zones):
            if self._detour_map is None:
                self._detour_map = NoFlyMap(self.nofly_polygons, self.radius)
            path = tuple(safe_transition(q0, q1, self.radius, self._detour_map))
        return path

    def encode(self, path: Sequence[Segment], q0: Point, q1: Point) -> np.ndarray:
        """Waypoints of `path` flown from q0 to q1; denser where its legs would clip a no-fly zone.

        The circumscribed polygon lies outside its arcs, so a path that clears a zone can still
        have a leg across the zone's corner; halving the step pulls the legs onto the arcs.
        """
        step = self.step
        for _ in range(_DENSIFY_STEPS + 1):
            verts = path_vertices(path, step)
            if self.zones is None or not _enters(np.vstack(([q0], verts, [q1])), self.zones):
                return verts
            step /= 2.0
        raise MissionError(
            f"the path from ({q0[0]:.1f}, {q0[1]:.1f}) to ({q1[0]:.1f}, {q1[1]:.1f}) "
            "enters a no-fly zone"
        )

    def turn(self, j: int) -> np.ndarray:
        """Waypoints (k, 2) of the turn from transect j-1's run-out to transect j's lead-in."""
        if j not in self._turns:
            prev = self.route.transects[j - 1]
            nxt = self.route.transects[j]
            lead_in = self.lead_in_pose(j)
            path = self.transition(j)
            gap = np.asarray(nxt.entry) - np.asarray(prev.exit)
            ahead = float(np.dot(gap, _unit(prev.heading)))
            straight_on = np.array([prev.exit, lead_in[:2]])
            if (
                self._collinear_ahead(self.run_out_pose(j - 1, False), lead_in)
                and ahead >= 0
                and (self.zones is None or not _enters(straight_on, self.zones))
            ):
                # The next transect continues this one's line: fly straight on, no waypoint
                # (unless that line crosses a no-fly zone: the planned path goes round it).
                verts = np.empty((0, 2))
            else:
                start = self.run_out_pose(j - 1)
                if not self._usable(path, j - 1, lead_in):
                    path = self.transit(start, lead_in)
                verts = self.encode(path, start[:2], lead_in[:2])
            self._turns[j] = verts
        return self._turns[j]

    # -- mission pieces ----------------------------------------------------------------------

    def head(self, i: int) -> list[_Entry]:
        """Takeoff, speed, and the transit to transect i's lead-in."""
        s = self.settings
        q0 = takeoff_pose(self.launch, s)
        target = self.lead_in_pose(i)
        path = self.transition(0) if i == 0 else ()
        p0, p1 = path_start_pose(path), path_end_pose(path)
        if p0 is None or p1 is None or not (same_pose(p0, q0) and same_pose(p1, target)):
            path = self.transit(q0, target)
        verts = self.encode(path, q0[:2], target[:2])
        out = [
            _Entry(NAV_TAKEOFF, (s.takeoff_pitch_deg, 0.0, 0.0, 0.0), q0[:2], s.clearance_altitude),
            _Entry(DO_CHANGE_SPEED, (0.0, s.airspeed_ms, -1.0, 0.0)),
        ]
        for k, v in enumerate(verts):
            # The last vertex lies on the lead-in line: reach survey altitude there, so that the
            # lead-in and the transect are flown level.
            alt = s.altitude_m if k == len(verts) - 1 else s.transit_altitude
            out.append(_Entry(NAV_WAYPOINT, (0.0, 0.0, 0.0, 0.0), (v[0], v[1]), alt))
        return out

    def transect(self, j: int, first: bool, last: bool) -> list[_Entry]:
        """The camera waypoints of transect j (the turn into it not included)."""
        s = self.settings
        t = self.route.transects[j]
        u = _unit(t.heading)
        a = np.asarray(t.entry) + self.switch(j) * u
        b = np.asarray(t.exit) + self.switch(j) * u
        on = not s.photos_in_turns or first
        off = not s.photos_in_turns or last
        out: list[_Entry] = []
        if on:
            out.append(_Entry(NAV_WAYPOINT, (0.0, 0.0, 0.0, 0.0), (a[0], a[1]), s.altitude_m))
            out.append(_Entry(DO_SET_CAM_TRIGG_DIST, (s.trigger_distance_m, 0.0, 1.0, 0.0)))
        if off:
            out.append(_Entry(NAV_WAYPOINT, (0.0, 0.0, 0.0, 0.0), (b[0], b[1]), s.altitude_m))
            out.append(_Entry(DO_SET_CAM_TRIGG_DIST, (0.0, 0.0, 1.0, 0.0)))
        return out

    def turn_entries(self, j: int) -> list[_Entry]:
        """The turn into transect j as waypoints at survey altitude."""
        alt = self.settings.altitude_m
        return [_Entry(NAV_WAYPOINT, (0.0, 0.0, 0.0, 0.0), (v[0], v[1]), alt) for v in self.turn(j)]

    def tail(self, j: int) -> list[_Entry]:
        """From transect j's run-out to the end: landing pattern or return to launch."""
        s = self.settings
        start = self.run_out_pose(j)
        planned = self.transition(self.n) if j == self.n - 1 else ()
        out: list[_Entry] = []
        if s.end == "rtl":
            end = path_end_pose(planned)
            if end is not None and self._usable(planned, j, end):
                for v in self.encode(planned, start[:2], end[:2]):
                    alt = s.transit_altitude
                    out.append(_Entry(NAV_WAYPOINT, (0.0, 0.0, 0.0, 0.0), (v[0], v[1]), alt))
            out.append(_Entry(NAV_RETURN_TO_LAUNCH, (0.0, 0.0, 0.0, 0.0)))
            return out
        pat = landing_pattern(self.launch, s, start[:2])
        self._check_pattern(pat)
        if planned and self._usable(planned, j, pat.entry):
            path = planned
        else:
            path = self.transit(start, pat.entry)
        for v in self.encode(path, start[:2], pat.loiter_center):
            out.append(_Entry(NAV_WAYPOINT, (0.0, 0.0, 0.0, 0.0), (v[0], v[1]), s.transit_altitude))
        out.append(_Entry(DO_LAND_START, (0.0, 0.0, 0.0, 0.0)))
        out.append(
            _Entry(
                NAV_LOITER_TO_ALT,
                # param1 1: leave only when heading for the land point; param4 1: exit tangent.
                (1.0, pat.loiter_radius, 0.0, 1.0),
                pat.loiter_center,
                s.approach_altitude_m,
            )
        )
        out.append(_Entry(NAV_LAND, (0.0, 0.0, 0.0, 0.0), pat.land, 0.0))
        return out

    def _check_pattern(self, pat: LandingPattern) -> None:
        if self.zones is None:
            return
        orbit = ShapelyPoint(pat.loiter_center).buffer(abs(pat.loiter_radius)).exterior
        approach = LineString([pat.loiter_center, pat.exit_point, pat.land])
        if (
            self.zones.intersection(orbit).length > POSE_TOL_M
            or self.zones.intersection(approach).length > POSE_TOL_M
        ):
            raise MissionError(
                "the landing pattern (orbit or final approach) enters a no-fly zone: "
                "give another landing point or direction"
            )

    def sortie(self, i: int, j: int) -> list[_Entry]:
        """Entries of the sortie that flies transects i..j (inclusive); with terrain, at
        altitudes AMSL and with the waypoints the terrain needs (`follow_terrain`)."""
        out = self.head(i)
        part = [i] * len(out)  # the transect each entry is flown for
        for k in range(i, j + 1):
            more = (self.turn_entries(k) if k > i else []) + self.transect(k, k == i, k == j)
            out += more
            part += [k] * len(more)
        tail = self.tail(j)
        out += tail
        part += [j] * len(tail)
        return out if self.settings.terrain is None else self.follow_terrain(out, part)

    def follow_terrain(self, entries: list[_Entry], part: list[int]) -> list[_Entry]:
        """The entries at altitudes AMSL that keep their heights above the DEM's ground, with
        waypoints added on legs whose straight line would leave the band (missions.terrain).

        `part[k]` is the transect entry k is flown for: `last_items` counts the items (the
        added ones too) per transect, so that a sortie over the item limit knows how many
        transects to leave to the next."""
        s = self.settings
        terrain = s.terrain
        assert terrain is not None
        pos = [k for k, e in enumerate(entries) if e.xy is not None]
        chain = [k for k in pos if entries[k].command in (NAV_TAKEOFF, NAV_WAYPOINT)]
        pts = np.array([entries[k].xy for k in chain], dtype=float)
        heights = np.array([entries[k].alt for k in chain], dtype=float)
        fixed = np.full(len(chain), np.nan)
        _, z_takeoff, _ = terrain.takeoff(self.launch, s.clearance_altitude, s.takeoff_climb_deg)
        fixed[0] = z_takeoff
        # no point inside a turn's fillet, nor within the switch distance before a waypoint
        # whose items PX4 runs early (the camera items, the speed after takeoff)
        t = fillet_tangents(pts, self.radius) if len(pts) > 2 else np.zeros(len(pts))
        runs_items = np.array(
            [k + 1 < len(entries) and entries[k + 1].xy is None for k in chain], dtype=bool
        )
        keep_from = t[:-1] + POSE_TOL_M
        keep_to = (
            np.maximum(t[1:], np.where(runs_items[1:], s.max_switch_distance, 0.0)) + POSE_TOL_M
        )
        keep_to[-1] += self.radius  # the last leg ends where the landing orbit (or RTL) begins
        prof = follow(pts, heights, fixed, keep_from, keep_to, terrain, s.airspeed_ms)
        self.last_profile = prof
        self.last_items = Counter(part)
        for leg, *_ in prof.added:
            self.last_items[part[chain[leg]]] += 1
        added: dict[int, list[_Entry]] = {}
        for leg, x, y, z in prof.added:
            added.setdefault(chain[leg], []).append(
                _Entry(NAV_WAYPOINT, (0.0, 0.0, 0.0, 0.0), (x, y), z)
            )
        alt = dict(zip(chain, prof.alts.tolist(), strict=True))
        land = next((e for e in entries if e.command == NAV_LAND), None)
        orbit = next((e for e in entries if e.command == NAV_LOITER_TO_ALT), None)
        if land is not None and orbit is not None:
            assert land.xy is not None and orbit.xy is not None
            pose = s.landing if s.landing is not None else self.launch
            u = _unit(pose[2])
            exit_pt = np.asarray(land.xy) - s.approach_distance * u
            g_land, z_orbit = terrain.landing(
                land.xy,
                pose[2],
                orbit.xy,
                abs(orbit.params[1]),
                (float(exit_pt[0]), float(exit_pt[1])),
                s.approach_altitude_m,
            )
        out: list[_Entry] = []
        pending: list[_Entry] = []  # the points added on the leg after the last waypoint
        for k, e in enumerate(entries):
            if e.xy is None:
                out.append(e)  # a waypoint's DO items stay right after it
                continue
            out.extend(pending)
            pending = added.get(k, [])
            if e.command == NAV_LOITER_TO_ALT:
                z = z_orbit
            elif e.command == NAV_LAND:
                z = g_land
            else:
                z = alt[k]
            out.append(_Entry(e.command, e.params, e.xy, z))
        out.extend(pending)
        return out


def _items(
    entries: Sequence[_Entry], frame: LocalFrame, amsl: bool = False
) -> tuple[MissionItem, ...]:
    """Entries -> MissionItems, positions converted to lat/lon in one call; `amsl`: altitudes
    above mean sea level (MAV_FRAME_GLOBAL), else above home."""
    pos = [e.xy for e in entries if e.xy is not None]
    lon, lat = frame.to_geo(np.array([p[0] for p in pos]), np.array([p[1] for p in pos]))
    out = []
    k = 0
    for e in entries:
        params = tuple(float(v) for v in e.params)
        if e.xy is None:
            out.append(MissionItem(e.command, params, frame=FRAME_MISSION))
        else:
            out.append(
                MissionItem(
                    e.command,
                    params,
                    lat=float(lat[k]),
                    lon=float(lon[k]),
                    alt=float(e.alt),
                    frame=FRAME_GLOBAL if amsl else FRAME_GLOBAL_RELATIVE_ALT,
                )
            )
            k += 1
    return tuple(out)


def build_mission(
    route: Route,
    frame: LocalFrame,
    settings: MissionSettings,
    launch: Pose,
    nofly: NoFly = None,
) -> tuple[MissionItem, ...]:
    """The whole route as one PX4 fixed-wing mission; MissionError if over settings.max_items.

    `launch` is the launch pose in the route's local frame; `nofly` holds no-fly polygons in
    local metres: transits that would enter one are routed around it (planner.detour), and a
    landing pattern inside one is refused.
    """
    b = _Builder(route, settings, launch, nofly)
    entries = b.sortie(0, b.n - 1)
    if len(entries) > settings.max_items:
        raise MissionError(
            f"the mission needs {len(entries)} items, more than max_items = "
            f"{settings.max_items}: split it into sorties"
        )
    return _items(entries, frame, amsl=settings.terrain is not None)


def build_sorties(
    route: Route,
    frame: LocalFrame,
    settings: MissionSettings,
    launch: Pose,
    nofly: NoFly = None,
    profiles: list[Profile] | None = None,
) -> list[tuple[MissionItem, ...]]:
    """The route as consecutive missions of at most settings.max_items items each, each flying
    at most settings.endurance_s (as `timing.flight_time` measures it: at the ground speeds of
    the planned wind) if the settings give an endurance.

    Each sortie takes off, flies as many consecutive transects as fit, and lands; the next one
    resumes at the following transect, so no lane is imaged twice. Arguments as build_mission;
    with terrain, each sortie's altitude profile (`missions.terrain.Profile`) is appended to
    `profiles` if given.
    """
    b = _Builder(route, settings, launch, nofly)
    cap, limit = settings.max_items, settings.endurance_s
    min_tail = 1 if settings.end == "rtl" else LANDING_ITEMS
    sorties: list[tuple[MissionItem, ...]] = []
    i = 0
    while i < b.n:
        body = b.head(i)  # the sortie so far, without transect j's end and the tail
        walked = _clock(b).walk(_places(body))  # its flight time so far, where it ends
        best: int | None = None
        for j in range(i, b.n):
            if j > i:
                turn = b.turn_entries(j)
                body += turn
                walked.walk(_places(turn))
            closing = b.transect(j, j == i, True)
            if len(body) + len(closing) + min_tail > cap:
                break
            upto = walked.copy().walk(_places(closing))
            if limit is not None and upto.time > limit:
                break  # flying on only adds to it
            tail = b.tail(j)
            fits = limit is None or _finish(upto, tail) <= limit
            if len(body) + len(closing) + len(tail) <= cap and fits:
                best = j
            more = b.transect(j, j == i, False)
            body += more
            walked.walk(_places(more))
        if best is None:
            alone = b.sortie(i, i)
            if len(alone) > cap:
                raise MissionError(
                    f"max_items = {cap} is too small: transect {i} alone needs {len(alone)} "
                    "items with its takeoff and landing"
                )
            need = _finish(_clock(b), alone)
            raise MissionError(
                f"the endurance ({settings.endurance_s / 60:.1f} min) is too short: transect "
                f"{i} alone needs {need / 60:.1f} min of flight with its takeoff and landing"
            )
        entries = b.sortie(i, best)
        # the waypoints the terrain adds count too: fly fewer transects if they overflow
        while len(entries) > cap and best > i:
            over = len(entries) - cap
            while over > 0 and best > i:
                over -= b.last_items[best]
                best -= 1
            entries = b.sortie(i, best)
        if len(entries) > cap:
            raise MissionError(
                f"max_items = {cap} is too small: transect {i} alone needs {len(entries)} "
                "items with its takeoff, landing and terrain-following waypoints"
            )
        if profiles is not None and b.last_profile is not None:
            profiles.append(b.last_profile)
        sorties.append(_items(entries, frame, amsl=settings.terrain is not None))
        i = best + 1
    return sorties


def _clock(b: _Builder) -> Clock:
    """A flight-time clock at the launch point, at the airspeed in the planned wind."""
    return Clock(b.launch[:2], b.settings.airspeed_ms, b.settings.wind)


def _places(entries: Sequence[_Entry]) -> list[Place]:
    """The positional entries as `timing.Place`s."""
    return [(e.command, e.params, e.xy, e.alt) for e in entries if e.xy is not None]


def _finish(clock: Clock, tail: Sequence[_Entry]) -> float:
    """Flight time of a sortie flown so far (`clock`, left as it is) and then its tail: what
    `timing.flight_time` gives its items, made as the sortie grows."""
    c = clock.copy().walk(_places(tail))
    if tail and tail[-1].command == NAV_RETURN_TO_LAUNCH:
        c.finish()
        c.return_to_launch()
    return c.finish()

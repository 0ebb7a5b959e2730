"""Mission geometry in local metres: turn polygons, the fillet rule, and where PX4 images.

Three facts shape PX4 fixed-wing missions (../shared/px4-facts.md):

- PX4 flies straight legs between waypoints, so a turn of radius R is encoded as the polygon
  circumscribed about its arcs (`path_vertices`): legs tangent to the radius-R circle, so that a
  radius-R fillet at each vertex is exactly the planned arc.
- A polyline is flyable with radius R when a radius-R fillet fits at every vertex: for a heading
  change dpsi the fillet takes R tan(dpsi / 2) of each adjacent leg, and the two fillets on a leg
  must fit in its length (`fillet_violations`). Imaging must not reach into a fillet
  (`imaging_in_fillets`): the aircraft would be banking while it takes pictures.
- PX4 runs the DO items that follow waypoint k when it switches past k, which on a straight
  continuation happens S = 2.2 s x ground speed before k (about 30 m at 14 m/s in calm air;
  `imaging_spans`, rules.SWITCH_TIME_S).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from geo.frame import LocalFrame
from missions.item import (
    DO_SET_CAM_TRIGG_DIST,
    NAV_LAND,
    NAV_LOITER_TO_ALT,
    NAV_RETURN_TO_LAUNCH,
    MissionItem,
)
from planner.path import Arc, Point, Pose, Segment, Straight
from planner.tolerance import ANGLE_EPS, LENGTH_EPS

# Two poses are the same when positions agree to a millimetre and headings to a microradian
# (1 mm over 1 km): looser than float noise, far tighter than anything PX4 can fly.
POSE_TOL_M = 1e-3
POSE_TOL_RAD = 1e-6
# Slack of the fillet rule: 1 mm, a tenth of the 1e-7 degree resolution of MAVLink's integer
# lat/lon, so exact tangent polygons pass after a round trip through geographic coordinates.
FILLET_TOL_M = 1e-3


def wrap_angle(a: float) -> float:
    """An angle in [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def same_pose(a: Pose, b: Pose) -> bool:
    """True when two poses coincide within POSE_TOL_M and POSE_TOL_RAD."""
    return (
        math.hypot(a[0] - b[0], a[1] - b[1]) <= POSE_TOL_M
        and abs(wrap_angle(a[2] - b[2])) <= POSE_TOL_RAD
    )


def _start_heading(seg: Segment) -> float:
    return seg.heading if isinstance(seg, Straight) else seg.start_heading


def _end_heading(seg: Segment) -> float:
    return seg.heading if isinstance(seg, Straight) else seg.end_heading


def _significant(seg: Segment) -> bool:
    if isinstance(seg, Straight):
        return seg.length > LENGTH_EPS
    return abs(seg.sweep) * seg.radius > LENGTH_EPS


def path_start_pose(path: Sequence[Segment]) -> Pose | None:
    """Pose at the start of a path (None for an empty or degenerate path)."""
    segs = [s for s in path if _significant(s)]
    if not segs:
        return None
    return (*segs[0].start, _start_heading(segs[0]))


def path_end_pose(path: Sequence[Segment]) -> Pose | None:
    """Pose at the end of a path (None for an empty or degenerate path)."""
    segs = [s for s in path if _significant(s)]
    if not segs:
        return None
    return (*segs[-1].end, _end_heading(segs[-1]))


def leading_straight(path: Sequence[Segment]) -> float:
    """Length of the straight flown at the start of a path before its first turn."""
    total = 0.0
    for seg in path:
        if not _significant(seg):
            continue
        if not isinstance(seg, Straight):
            break
        total += seg.length
    return total


def _merge_arcs(path: Sequence[Segment]) -> list[Segment]:
    """Significant segments, consecutive arcs on one circle and in one direction merged.

    A merged arc costs ceil(sweep / step) vertices instead of one set per piece.
    """
    out: list[Segment] = []
    for seg in path:
        if not _significant(seg):
            continue
        prev = out[-1] if out else None
        if (
            isinstance(seg, Arc)
            and isinstance(prev, Arc)
            and math.hypot(seg.center[0] - prev.center[0], seg.center[1] - prev.center[1])
            <= POSE_TOL_M
            and abs(seg.radius - prev.radius) <= POSE_TOL_M
            and (seg.sweep > 0) == (prev.sweep > 0)
            and abs(wrap_angle(seg.start_angle - (prev.start_angle + prev.sweep))) <= POSE_TOL_RAD
        ):
            out[-1] = Arc(prev.center, prev.radius, prev.start_angle, prev.sweep + seg.sweep)
        else:
            out.append(seg)
    return out


def circumscribed_vertices(arc: Arc, step: float) -> np.ndarray:
    """Vertices (m, 2) of the polygon circumscribed about `arc`, m = ceil(|sweep| / step).

    The arc is split into m equal parts of d = |sweep| / m; vertex j is where the tangents at the
    ends of part j meet: at radius / cos(d / 2) from the centre, at the part's mid-angle. The
    first vertex lies on the tangent at the arc's start, the last on the tangent at its end, and
    a radius fillet at each vertex (heading change d) is exactly the arc's part.
    """
    if not 0.0 < step <= math.pi / 2:
        raise ValueError(f"step must be in (0, pi/2], got {step}")
    # The allowance keeps a 180 degree arc at step 60 degrees to 3 parts despite rounding.
    m = max(1, math.ceil(abs(arc.sweep) / step - ANGLE_EPS))
    part = arc.sweep / m
    angles = arc.start_angle + (np.arange(m) + 0.5) * part
    rho = arc.radius / math.cos(part / 2.0)
    return np.column_stack(
        (arc.center[0] + rho * np.cos(angles), arc.center[1] + rho * np.sin(angles))
    )


def path_vertices(path: Sequence[Segment], step: float) -> np.ndarray:
    """Waypoints (k, 2) that make PX4 fly `path` with straight legs and radius fillets.

    Each arc becomes its circumscribed polygon; straights need no vertex of their own, since
    their ends lie on the tangent lines of the neighbouring arcs (or on the lines of the legs
    before and after the path). A kink between segments (a heading jump) becomes a vertex.
    The caller flies in along the path's start heading and out along its end heading.
    """
    segs = _merge_arcs(path)
    parts: list[np.ndarray] = []
    for k, seg in enumerate(segs):
        if k > 0 and abs(wrap_angle(_start_heading(seg) - _end_heading(segs[k - 1]))) > (
            POSE_TOL_RAD
        ):
            parts.append(np.asarray([seg.start], dtype=float))
        if isinstance(seg, Arc):
            parts.append(circumscribed_vertices(seg, step))
    if not parts:
        return np.empty((0, 2))
    return np.vstack(parts)


def _distinct(points: np.ndarray) -> np.ndarray:
    """Indices of the points that differ from their predecessor (zero-length legs dropped)."""
    keep = [0]
    for i in range(1, len(points)):
        if math.hypot(*(points[i] - points[keep[-1]])) > LENGTH_EPS:
            keep.append(i)
    return np.asarray(keep, dtype=int)


def fillet_tangents(points: np.ndarray, radius: float) -> np.ndarray:
    """Per vertex, the length R tan(dpsi / 2) a radius-R fillet takes of each adjacent leg.

    Ends of the polyline take nothing; a full reversal takes infinity. Zero-length legs are
    ignored (the heading change is measured across them).
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    t = np.zeros(len(pts))
    idx = _distinct(pts)
    if len(idx) < 3:
        return t
    q = pts[idx]
    d = np.diff(q, axis=0)
    hdg = np.arctan2(d[:, 1], d[:, 0])
    dpsi = np.abs((hdg[1:] - hdg[:-1] + math.pi) % (2.0 * math.pi) - math.pi)
    with np.errstate(over="ignore"):
        tan = np.where(dpsi >= math.pi - ANGLE_EPS, np.inf, radius * np.tan(dpsi / 2.0))
    t[idx[1:-1]] = tan
    return t


def fillet_violations(points: np.ndarray, radius: float, tol: float = FILLET_TOL_M) -> list[int]:
    """Legs (index of their first point) on which the two radius-R fillets do not fit.

    With t_k = R tan(dpsi_k / 2) at vertex k, leg k -> k+1 of length L_k violates when
    t_k + t_(k+1) > L_k + tol.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    idx = _distinct(pts)
    if len(idx) < 3:
        return []
    t = fillet_tangents(pts, radius)[idx]
    q = pts[idx]
    length = np.hypot(*np.diff(q, axis=0).T)
    bad = np.flatnonzero(t[:-1] + t[1:] > length + tol)
    return [int(idx[k]) for k in bad]


def _cumulative(points: np.ndarray) -> np.ndarray:
    d = np.diff(points, axis=0)
    return np.concatenate(([0.0], np.cumsum(np.hypot(d[:, 0], d[:, 1]))))


Switch = float | Callable[[float], float]
"""How far before a waypoint PX4 switches past it: metres, or metres for the course (radians
CCW from east) of the leg into it (`MissionSettings.switch_distance`: by ground speed in wind)."""


def switch_distances(points: np.ndarray, switch: Switch) -> np.ndarray:
    """Per vertex of a polyline (k, 2), the switch distance on the leg into it (0 at the first)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if not callable(switch):
        out = np.full(len(pts), float(switch))
    else:
        d = np.diff(pts, axis=0)
        out = np.array([0.0] + [switch(math.atan2(v[1], v[0])) for v in d])
    if len(out):
        out[0] = 0.0
    return out


def imaging_spans(
    points: np.ndarray,
    camera_after: Sequence[bool | None],
    switch: Switch,
    cascade: bool = True,
) -> list[tuple[float, float]]:
    """Stretches (s0, s1), in metres along the polyline, flown with the camera on, as PX4 does.

    `camera_after[k]` is the camera state set by the items that follow vertex k (None: no camera
    item there). PX4 runs those items when it switches past vertex k: `switch` metres (of the
    leg into k) before reaching it, but not before vertex k is the current target, i.e. not
    before the switch past vertex k-1 (`cascade`: a leg shorter than `switch` passes the early
    switch on). With `cascade=False` the switch is only clipped to the start of the leg into
    k, the simpler model of ../shared/tools/verify_plan.py; the two agree wherever legs are
    longer than `switch`.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(pts) != len(camera_after):
        raise ValueError("points and camera_after differ in length")
    if len(pts) == 0:
        return []
    pos = _cumulative(pts)
    total = float(pos[-1])
    ahead = switch_distances(pts, switch)
    at = np.empty(len(pts))
    at[0] = 0.0
    for k in range(1, len(pts)):
        floor = at[k - 1] if cascade else pos[k - 1]
        at[k] = max(pos[k] - ahead[k], floor)
    spans: list[tuple[float, float]] = []
    on_since: float | None = None
    for k, state in enumerate(camera_after):
        if state is None:
            continue
        s = float(at[k])
        if state and on_since is None:
            on_since = s
        elif not state and on_since is not None:
            if s - on_since > LENGTH_EPS:
                spans.append((on_since, s))
            on_since = None
    if on_since is not None and total - on_since > LENGTH_EPS:
        spans.append((on_since, total))
    return spans


def point_at(points: np.ndarray, s: float) -> Point:
    """The point `s` metres along the polyline (clamped to its ends)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    pos = _cumulative(pts)
    s = min(max(s, 0.0), float(pos[-1]))
    k = int(np.searchsorted(pos, s, side="right")) - 1
    k = min(max(k, 0), len(pts) - 2)
    seg = pos[k + 1] - pos[k]
    f = 0.0 if seg <= 0 else (s - pos[k]) / seg
    p = pts[k] + f * (pts[k + 1] - pts[k])
    return (float(p[0]), float(p[1]))


def span_polyline(points: np.ndarray, s0: float, s1: float) -> np.ndarray:
    """The piece of the polyline between s0 and s1 metres along it, shape (k, 2)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    pos = _cumulative(pts)
    inner = pts[(pos > s0) & (pos < s1)]
    return np.vstack(([point_at(pts, s0)], inner, [point_at(pts, s1)]))


def imaging_in_fillets(
    points: np.ndarray,
    spans: Sequence[tuple[float, float]],
    radius: float,
    tol: float = FILLET_TOL_M,
) -> list[int]:
    """Indices of the imaging spans that reach into a radius-R fillet (imaging while turning).

    A span is straight end to end when it crosses no vertex with a heading change and keeps
    t_k clear of every vertex k it comes near.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(pts) < 2:
        return []
    pos = _cumulative(pts)
    legs = np.diff(pos)
    # A fillet reaches at most over its two legs (longer ones are fillet violations anyway).
    reach = np.minimum(np.concatenate(([0.0], legs)), np.concatenate((legs, [0.0])))
    t = np.minimum(fillet_tangents(pts, radius), reach)
    bad = []
    for i, (s0, s1) in enumerate(spans):
        # Every vertex's fillet covers [pos_k - t_k, pos_k + t_k] along the path.
        hit = (t > tol) & (pos + t > s0 + tol) & (pos - t < s1 - tol)
        if np.any(hit):
            bad.append(i)
    return bad


def flown_length(items: Sequence[MissionItem], frame: LocalFrame, launch: Pose) -> float:
    """Path a mission flies: from the launch point through its positional items, with the
    landing orbit's descent (`landing_orbit`), and back to the launch point after a return to
    launch."""
    pts, _ = mission_polyline(items, frame)
    xy = [np.asarray([launch[:2]], dtype=float), pts]
    if items and items[-1].command == NAV_RETURN_TO_LAUNCH:
        xy.append(np.asarray([launch[:2]], dtype=float))
    length = float(np.hypot(*np.diff(np.vstack(xy), axis=0).T).sum())
    # the positional items `pts` holds, in order (mission_polyline stops at a return to launch)
    places = []
    for it in items:
        if it.command == NAV_RETURN_TO_LAUNCH:
            break
        if it.positional:
            places.append(it)
    if not any(it.command == NAV_LOITER_TO_ALT for it in places):
        return length
    return length + landing_orbits(
        [
            (it.command, it.params, tuple(p), it.alt)
            for it, p in zip(places, pts.tolist(), strict=True)
        ]
    )


def landing_orbits(
    places: Sequence[tuple[int, Sequence[float], Point, float]], alt: float | None = None
) -> float:
    """What the landing orbits among a mission's positional items (command, params, local
    position, altitude) add to its straight path (`landing_orbit`); `alt`: the altitude flown
    before the first item (default: its own)."""
    extra = 0.0
    for k, (command, params, centre, to) in enumerate(places):
        if command != NAV_LOITER_TO_ALT or k + 1 == len(places):
            continue
        before = places[k - 1][3] if k else (to if alt is None else alt)
        after, land = places[k + 1][0], places[k + 1][2]
        extra += landing_orbit(
            centre, abs(params[1]), before - to, land if after == NAV_LAND else None, to
        )
    return extra


def landing_orbit(
    centre: Point, radius: float, descent: float, land: Point | None, approach_alt: float
) -> float:
    """What a landing orbit adds to the straight path through its centre: PX4 orbits while
    it descends to the approach altitude, counted here at the final glide's slope (shallower
    than PX4's default sink of 5 m/s at survey airspeeds, so never short), then up to one more
    orbit until it heads for the land point (NAV_LOITER_TO_ALT param1 = 1).

    The glide slope is read off the pattern: the glide runs from the orbit's tangent exit to
    the land point, sqrt(|C - P|^2 - r^2) long, and descends `approach_alt` over it.
    """
    if radius <= 0.0:
        return 0.0
    orbit = 2.0 * math.pi * radius
    if land is None or abs(descent) < LENGTH_EPS:
        return orbit
    glide = math.sqrt(max(0.0, math.dist(centre, land) ** 2 - radius**2))
    if glide < LENGTH_EPS or approach_alt <= 0.0:
        return orbit
    return orbit + abs(descent) * glide / approach_alt


def mission_polyline(
    items: Sequence[MissionItem], frame: LocalFrame
) -> tuple[np.ndarray, list[bool | None]]:
    """Positional vertices (k, 2) of a mission in local metres and the camera state after each.

    Camera items before the first vertex count as following it. Reading stops at a
    NAV_RETURN_TO_LAUNCH, whose path is PX4's to choose.
    """
    lons: list[float] = []
    lats: list[float] = []
    camera_after: list[bool | None] = []
    pending: bool | None = None
    for it in items:
        if it.command == NAV_RETURN_TO_LAUNCH:
            break
        if it.command == DO_SET_CAM_TRIGG_DIST:
            state = it.params[0] > 0
            if camera_after:
                camera_after[-1] = state
            else:
                pending = state
        elif it.positional:
            lons.append(it.lon)
            lats.append(it.lat)
            camera_after.append(pending if not camera_after else None)
    if not lons:
        return np.empty((0, 2)), []
    x, y = frame.to_local(np.asarray(lons), np.asarray(lats))
    return np.column_stack((x, y)), camera_after

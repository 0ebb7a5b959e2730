"""The single-vehicle planner: decomposition, sweep lanes and a lane tour, with metrics."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon
from shapely.geometry.base import BaseGeometry
from shapely.ops import unary_union

from planner.coverage import coverage_fraction, lane_footprint, length_over
from planner.detour import DEFAULT_MARGIN, NoFlyMap
from planner.errors import PlanningError, UnreachableLane
from planner.layout import baseline_layout, min_turn_layout
from planner.path import Pose
from planner.route import Route
from planner.sweep import Lane, LaneRules, polygonal, sweep
from planner.sweep.patch import COVERAGE_TARGET
from planner.tolerance import AREA_EPS, LENGTH_EPS
from planner.tour import plan_route

STRATEGIES = ("min-turn", "boustrophedon")
TOUR_SOLVERS = ("local", "fast-tsp")
# room (m) kept beyond the detours' own margin between a no-fly zone and a turn's circle
NOFLY_MARGIN = 2.0 * DEFAULT_MARGIN
# Rounds of dropping lanes the tour cannot reach beside no-fly zones before giving up.
_UNREACHABLE_ROUNDS = 3
# an area a dropped short lane left unimaged is patched when larger than this times d²
_PATCH_MIN_AREA = 0.01
# Rounds of patching beside no-fly zones (each sweeps what the last one left).
_PATCH_ROUNDS = 3
# Zone and hole edges shorter than this give no direction of their own to patch along (m).
_MIN_EDGE = 10.0
# unimaged pieces smaller than this (m²) do not keep a lane end out (trim_imaged_ends), and
# ends are not pulled in by less than _TRIM_MIN (m)
_TRIM_SLIVER = 0.5
_TRIM_MIN = 1.0

LEAD_IN_M = 30.0
"""Straight flight before and after every transect (`missions.settings` makes the run-out at
least the switch distance, where the mission's camera-off item's waypoint lies). Measured in
PX4 v1.16 SITL (tests/bench/bench_track.py: the 8.8 ha test field, R = 30, 45, 60 m,
circumscribed turn polygons at 60°, calm and 5 m/s crosswind, one flight of 5 transects
each): with PX4's own tuning (NPFG_PERIOD 10 s) 10 m is as good as 30 m at the first imaging
metre (largest error 1.4-2.1 m calm, 1.5-2.2 m in wind, against 1.2-2.2 and 2.3-3.6 m at
30 m), 0 m is not at R >= 45 m (2.6-2.8 m calm, 3.9 m in wind); with NPFG_PERIOD 5 s every
lead-in from 0 to 30 m puts the aircraft within 1.3 m there. Beyond that the error is PX4's
tracking, not the lead-in's (README, "Flying the lines"). The default stays 30 m until the
planner is balanced for 10 m: with 10 m the bench's team splits lose balance (thesis hexagon x4
1.007 -> 1.057, makespan / (single / 4) 1.056 -> 1.140) and fewer gaps are bridged
(thesis-double-notch 13 -> 15 transects); `--lead-in 10` flies the shorter path today."""


@dataclass(frozen=True)
class PlanOptions:
    """What the planner needs to know about the aircraft, the camera and the objective."""

    spacing: float  # lane spacing d (m): each lane images d/2 either side
    turn_radius: float  # minimum turn radius R (m)
    lead_in: float = LEAD_IN_M  # straight flight before imaging starts (m)
    run_out: float = LEAD_IN_M  # straight flight after imaging stops (m)
    c2: float = 0.0  # weight of the heading change (m per radian) in the transition cost
    strategy: str = "min-turn"
    # Lanes shorter than this are lengthened past the field edge (or dropped where a hole or a
    # no-fly zone is in the way): PX4 cannot switch a camera on and off within a shorter leg.
    min_lane_length: float = 0.0
    # 'local': our own seeded tour search, byte-for-byte reproducible (the default);
    # 'fast-tsp': fast_tsp then our polish, about 0.5 % shorter transitions, not reproducible
    # (fast_tsp's random generator cannot be seeded)
    tour_solver: str = "local"
    tour_time_s: float = 1.0  # fast_tsp's budget
    # min-turn: a lane flies on across a gap outside the field (a notch, a bay) when that is
    # shorter than the extra transect the gap would cost (LaneRules.bridge); holes and no-fly
    # zones still split it. The boustrophedon baseline keeps its lanes inside the field.
    bridge: bool = True

    def __post_init__(self) -> None:
        for name in ("spacing", "turn_radius"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise PlanningError(f"{name.replace('_', ' ')} must be a positive number, got {v}")
        for name in ("lead_in", "run_out", "c2", "min_lane_length"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise PlanningError(f"{name.replace('_', ' ')} must be >= 0, got {v}")
        if self.tour_solver not in TOUR_SOLVERS:
            raise PlanningError(
                f"unknown tour solver '{self.tour_solver}' (expected {', '.join(TOUR_SOLVERS)})"
            )
        if self.strategy not in STRATEGIES:
            raise PlanningError(
                f"unknown strategy '{self.strategy}' (expected {', '.join(STRATEGIES)})"
            )

    @property
    def lane_rules(self) -> LaneRules:
        """How the sweep places lanes for this aircraft.

        Lanes at least 2R apart where the spacing allows (a half circle onto the next lane, not
        a loop); with `bridge` (min-turn only), gaps bridged up to the lead-in, the run-out and a
        half circle: the least an extra transect adds to the path.
        """
        d, r = self.spacing, self.turn_radius
        bridge = self.bridge and self.strategy == "min-turn"
        return LaneRules(
            min_gap=2.0 * r if d >= 2.0 * r else 0.0,
            bridge=self.lead_in + self.run_out + math.pi * r if bridge else 0.0,
        )


@dataclass(frozen=True)
class Coverage:
    """The lanes of a job before touring: per-field cells and lanes, the objective's figures."""

    cells: tuple[Polygon, ...]
    lanes: tuple[Lane, ...]
    msa: float  # sum over cells of min altitudes (decomposition) or the baseline's altitude


def lanes_for(
    fields: Sequence[Polygon],
    options: PlanOptions,
    nofly: Sequence[Polygon] = (),
    holes: Sequence[Polygon] = (),
) -> Coverage:
    """Cells and sweep lanes covering every field with the chosen strategy.

    Lanes never cross `nofly`, nor `holes`: areas not to image beyond the fields' own holes (a
    team cell's neighbouring holes of the whole field).
    """
    keep_out = unary_union([*nofly, *holes]) if (nofly or holes) else None
    layout = min_turn_layout if options.strategy == "min-turn" else baseline_layout
    cells: list[Polygon] = []
    lanes: list[Lane] = []
    msa = 0.0
    for field in fields:
        base = len(cells)
        lay = layout(field, options.spacing, keep_out, options.lane_rules)
        cells.extend(lay.cells)
        msa += lay.msa
        ground = field if keep_out is None else polygonal(field.difference(keep_out))
        trimmed = trim_imaged_ends(lay.lanes, options.spacing, ground)
        lanes.extend(replace(ln, cell=ln.cell + base) for ln in trimmed)
    return Coverage(tuple(cells), tuple(lanes), msa)


def trim_imaged_ends(lanes: Sequence[Lane], spacing: float, area: BaseGeometry) -> tuple[Lane, ...]:
    """Lanes shortened at ends whose strip of `area` the other lanes already image.

    Each lane runs the full projection of its cell's part of its strip, so where two cells
    meet at a slanted cut (or a patch lies over a cell's lanes) both image the ground beside
    the cut. Lane by lane (in order), an end is pulled in to the nearest ground of `area` in
    its strip that no other lane (as trimmed so far) images; a lane imaged whole by the others
    is dropped. Uncovered pieces below _TRIM_SLIVER m² are slivers of rounding and do not
    hold an end; a trim is kept only if the ground it gives up is imaged by the others.
    """
    if len(lanes) < 2 or area.is_empty:
        return tuple(lanes)
    out: list[Lane | None] = list(lanes)
    segments = [(ln.a, ln.b) for ln in lanes]
    strips = list(shapely.buffer(shapely.linestrings(segments), spacing / 2.0, cap_style="flat"))
    tree = shapely.STRtree(strips)  # the untrimmed strips: a superset of every trimmed one
    for k, ln in enumerate(lanes):
        near = [
            j
            for j in tree.query(strips[k], predicate="intersects").tolist()
            if j != k and out[j] is not None
        ]
        if not near or ln.length < LENGTH_EPS:
            continue
        try:
            got = _trimmed(ln, strips[k], [strips[j] for j in near], area, spacing / 2.0)
        except shapely.errors.GEOSException:
            continue  # an overlay that fails keeps the lane as it is
        if got is not ln:
            out[k] = got
            strips[k] = Polygon() if got is None else _strip(got, spacing / 2.0)
    return tuple(ln for ln in out if ln is not None)


def _strip(lane: Lane, half: float) -> Polygon:
    """The ground a lane images: `half` either side, flat ends."""
    a, b = np.asarray(lane.a, dtype=float), np.asarray(lane.b, dtype=float)
    u = (b - a) / lane.length
    n = np.array([-u[1], u[0]]) * half
    return Polygon([a + n, b + n, b - n, a - n])


def _trimmed(
    lane: Lane, strip: Polygon, near: list[Polygon], area: BaseGeometry, half: float
) -> Lane | None:
    """`lane` pulled in to what only it images of `area` (None: nothing; `lane`: no trim)."""
    # fixed precision: strips edge to edge defeat the floating overlay (it returned a lane's
    # whole strip as imaged by its two neighbours)
    others = shapely.union_all(near, grid_size=LENGTH_EPS)
    if shapely.intersection(strip, others, grid_size=LENGTH_EPS).area < _TRIM_SLIVER:
        return lane  # neighbours edge to edge: nothing imaged twice (most lanes)
    # the field clipped to the strip's box first: a big field's overlay is slow
    local = shapely.clip_by_rect(area, *strip.bounds)
    mine = polygonal(shapely.intersection(strip, local, grid_size=LENGTH_EPS))
    need = shapely.difference(mine, others, grid_size=LENGTH_EPS)
    parts = [g for g in shapely.get_parts(need) if g.area >= _TRIM_SLIVER]
    a, b = np.asarray(lane.a, dtype=float), np.asarray(lane.b, dtype=float)
    length = lane.length
    u = (b - a) / length
    got: Lane | None = None
    if parts:
        t = np.concatenate([(shapely.get_coordinates(g) - a) @ u for g in parts])
        t0, t1 = max(0.0, float(t.min())), min(length, float(t.max()))
        t0 = 0.0 if t0 < _TRIM_MIN else t0
        t1 = length if t1 > length - _TRIM_MIN else t1
        if t0 == 0.0 and t1 == length:
            return lane
        a2, b2 = a + t0 * u, a + t1 * u
        got = replace(lane, a=(float(a2[0]), float(a2[1])), b=(float(b2[0]), float(b2[1])))
    # what the lane gives up must be imaged by the others (a check on the overlay)
    still = (
        others if got is None else shapely.union(others, _strip(got, half), grid_size=LENGTH_EPS)
    )
    kept = shapely.intersection(mine, still, grid_size=LENGTH_EPS).area
    return got if mine.area - kept <= 2.0 * _TRIM_SLIVER else lane


def clear_straights(
    lanes: Sequence[Lane], zones: BaseGeometry, straight: float
) -> tuple[Lane, ...]:
    """Lanes shortened so that `straight` (+ NOFLY_MARGIN) beyond either end stays out of zones."""
    if zones.is_empty:
        return tuple(lanes)
    out = []
    for ln in lanes:
        a, b = np.asarray(ln.a, dtype=float), np.asarray(ln.b, dtype=float)
        length = float(np.hypot(*(b - a)))
        if length < LENGTH_EPS:
            continue
        u = (b - a) / length
        s0, s1 = 0.0, length
        for sign, end in ((1.0, b), (-1.0, a)):
            ext = LineString([end, end + sign * straight * u])
            hit = ext.intersection(zones)
            if hit.is_empty:
                continue
            # distance from this end to the zone along the line; pull the lane back by the rest
            d = min(float(np.hypot(*(np.asarray(c) - end))) for c in _coords(hit))
            pull = straight - d + NOFLY_MARGIN
            if sign > 0:
                s1 -= pull
            else:
                s0 += pull
        if s1 - s0 > LENGTH_EPS:
            a2, b2 = a + s0 * u, a + s1 * u
            out.append(replace(ln, a=(float(a2[0]), float(a2[1])), b=(float(b2[0]), float(b2[1]))))
    return tuple(out)


def lengthen_short_lanes(
    lanes: Sequence[Lane],
    min_length: float,
    holes: BaseGeometry,
    zones: BaseGeometry,
    clearance: float,
) -> tuple[Lane, ...]:
    """Lanes at least `min_length` long: short ones grow at both ends or at the free one.

    A grown lane may not cross a hole, nor come within `clearance` (+ NOFLY_MARGIN) of a no-fly
    zone beyond either end, as `clear_straights` leaves lanes (grown into a turn's radius of a
    zone, the lane could not be turned onto); a short lane that cannot grow either way is
    dropped.
    """
    out = []
    for ln in lanes:
        a, b = np.asarray(ln.a, dtype=float), np.asarray(ln.b, dtype=float)
        length = float(np.hypot(*(b - a)))
        if length >= min_length:
            out.append(ln)
            continue
        u = (
            (b - a) / length
            if length > LENGTH_EPS
            else np.array([-math.sin(ln.theta), math.cos(ln.theta)])
        )
        grow = min_length - length
        for back, ahead in ((grow / 2, grow / 2), (0.0, grow), (grow, 0.0)):
            a2, b2 = a - back * u, b + ahead * u
            if LineString([a2, b2]).intersection(holes).length > LENGTH_EPS:
                continue
            reach = clearance + NOFLY_MARGIN
            flown = LineString([a2 - reach * u, b2 + reach * u])
            if not zones.is_empty and flown.intersects(zones):
                continue
            out.append(replace(ln, a=(float(a2[0]), float(a2[1])), b=(float(b2[0]), float(b2[1]))))
            break
    return tuple(out)


def patch_dropped(
    fields: Sequence[Polygon],
    before: Sequence[Lane],
    after: Sequence[Lane],
    options: PlanOptions,
    keep_out: BaseGeometry,
    holes: BaseGeometry,
    zones: BaseGeometry,
    straight: float,
    around: BaseGeometry | None = None,
) -> tuple[Lane, ...]:
    """Lanes over what the short lanes dropped by `lengthen_short_lanes` would have imaged,
    and over what no lane images near `around` (default: the zones; lanes stop at them).

    A piece of lane between two holes, too short for the camera to switch on and off and
    unable to grow, leaves its strip unimaged. Each such uncovered piece of the fields is swept
    on its own along one of the axes of its minimum rotated rectangle, the one with fewest lanes
    too short to fly (along a gap between two holes, not across it), then fewest lanes. Patch
    lanes too short to fly are dropped like any other.
    """
    d = options.spacing
    kept = {(ln.a, ln.b) for ln in after}
    dropped = [ln for ln in before if (ln.a, ln.b) not in kept]
    area = unary_union(list(fields)).difference(keep_out)
    # what the dropped lanes imaged, and what no lane images beside a zone (lanes stop at it)
    near = zones if around is None else around
    reach = lane_footprint(dropped, d)
    if not near.is_empty:
        grown = near.buffer(straight + options.turn_radius + d, join_style="mitre")
        reach = shapely.union(reach, grown, grid_size=LENGTH_EPS)
    # snap-rounded overlays refuse mixed dimensions: only the areal parts go on
    inside = polygonal(
        shapely.intersection(polygonal(reach), polygonal(area), grid_size=LENGTH_EPS)
    )
    lost = polygonal(shapely.difference(inside, lane_footprint(after, d), grid_size=LENGTH_EPS))
    clearance = straight + options.turn_radius

    def fly(lanes: Sequence[Lane]) -> list[Lane]:
        cleared = clear_straights(lanes, zones, clearance)
        return list(lengthen_short_lanes(cleared, options.min_lane_length, holes, zones, clearance))

    patches: list[Lane] = []
    for _ in range(_PATCH_ROUNDS):
        found: list[Lane] = []
        for piece in getattr(lost, "geoms", [lost]):
            if not isinstance(piece, Polygon) or piece.area < _PATCH_MIN_AREA * d * d:
                continue

            def rank(lanes: list[Lane], piece: Polygon = piece) -> tuple[float, int]:
                # what a sweep images once its ends are pulled back from the zones and its
                # short lanes grown or dropped (along a zone's edge, not into it; along a
                # corridor between holes, not across it), then fewest lanes
                flown = fly(lanes)
                imaged = lane_footprint(flown, d).intersection(piece).area if flown else 0.0
                return (-round(imaged / (d * d), 1), len(flown))

            thetas = [*_axes(piece), *_edge_axes(near, piece, d)]
            lanes = min(
                (
                    _clear_of(sweep(piece, [piece], [th], d, keep_out=keep_out), zones)
                    for th in thetas
                ),
                key=rank,
            )
            cell = next((ln.cell for ln in dropped if piece.distance(_segment(ln)) < d), 0)
            found += [replace(ln, cell=cell) for ln in lanes]
        found = fly(found)
        if not found:
            break
        patches += found
        # a sweep of a piece reaching round a zone's corner leaves the part its pulled-back
        # lanes do not image: the next round sweeps that along the zone's other edge
        lost = polygonal(shapely.difference(lost, lane_footprint(found, d), grid_size=LENGTH_EPS))
    return tuple(patches)


def _axes(piece: Polygon) -> tuple[float, float]:
    """The directions of the two sides of the piece's minimum rotated rectangle."""
    xy = np.asarray(piece.minimum_rotated_rectangle.exterior.coords)
    e = xy[1:3] - xy[0:2]
    return (math.atan2(e[0, 1], e[0, 0]), math.atan2(e[1, 1], e[1, 0]))


def _imaged(
    fields: Sequence[Polygon], lanes: Sequence[Lane], d: float, keep_out: BaseGeometry
) -> float:
    """Fraction of the fields outside `keep_out` that the lanes image."""
    area = polygonal(
        shapely.difference(unary_union(list(fields)), polygonal(keep_out), grid_size=LENGTH_EPS)
    )
    if area.area <= AREA_EPS:
        return 1.0
    covered = shapely.intersection(lane_footprint(lanes, d), area, grid_size=LENGTH_EPS).area
    return covered / area.area


def _clear_of(lanes: Sequence[Lane], zones: BaseGeometry) -> list[Lane]:
    """The lanes at least the margin from every zone: on a zone's edge, no pose on a lane
    clears the zone and the tour cannot fly it."""
    if zones.is_empty or not lanes:
        return list(lanes)
    far = shapely.distance(shapely.linestrings([[ln.a, ln.b] for ln in lanes]), zones)
    return [ln for ln, f in zip(lanes, far, strict=True) if f > NOFLY_MARGIN]


def _edge_axes(near: BaseGeometry, piece: Polygon, d: float) -> list[float]:
    """The directions of the zone and hole edges beside `piece` (lanes along them run out
    clear of a zone, and fit between two holes)."""
    out: list[float] = []
    for zone in getattr(near, "geoms", [near]):
        if not isinstance(zone, Polygon) or zone.is_empty or zone.distance(piece) > d:
            continue
        xy = np.asarray(zone.exterior.coords)
        for p, q in zip(xy[:-1], xy[1:], strict=True):
            if LineString([p, q]).distance(piece) <= d and np.hypot(*(q - p)) > _MIN_EDGE:
                # a sweep direction is across its lanes: lanes along the edge, and across it
                edge = math.atan2(q[1] - p[1], q[0] - p[0])
                for th in ((edge + math.pi / 2.0) % math.pi, edge % math.pi):
                    if all(abs(th - t) > 1e-6 for t in out):
                        out.append(th)
    return out


def _segment(lane: Lane) -> LineString:
    return LineString([lane.a, lane.b])


def _coords(geom: BaseGeometry) -> list[tuple[float, float]]:
    parts = getattr(geom, "geoms", [geom])
    return [c for g in parts for c in g.coords]


def plan_coverage(
    fields: Sequence[Polygon],
    start: Pose,
    options: PlanOptions,
    *,
    nofly: Sequence[Polygon] = (),
    end: Pose | None = None,
    holes: Sequence[Polygon] = (),
) -> tuple[Coverage, Route]:
    """The lanes over every field and a route flying them from `start` (to `end`).

    Lane ends facing a no-fly zone are pulled back by a run-out and a turn radius, and what
    that leaves is patched (`patch_dropped`); a lane the tour cannot turn onto beside a zone is
    left out (`unreachable_lanes` in the route's metrics). `holes`: more areas not to image
    (transitions may cross them), as in lanes_for.
    """
    t0 = time.perf_counter()
    cover = lanes_for(fields, options, nofly, holes)
    hole_area = unary_union([*holes, *(Polygon(r) for f in fields for r in f.interiors)])
    zones = unary_union(list(nofly))
    straight = max(options.lead_in, options.run_out)
    # a lane end facing a zone needs its straight and then a turn's radius of room
    clearance = straight + options.turn_radius
    lanes = clear_straights(cover.lanes, zones, clearance)
    if options.min_lane_length > 0:
        lanes = lengthen_short_lanes(lanes, options.min_lane_length, hole_area, zones, clearance)
    keep_out = unary_union([hole_area, *nofly])
    if [(ln.a, ln.b) for ln in lanes] != [(ln.a, ln.b) for ln in cover.lanes]:
        # what lane ends pulled back from no-fly zones and dropped short lanes left unimaged
        patches = patch_dropped(
            fields, cover.lanes, lanes, options, keep_out, hole_area, zones, straight
        )
        lanes += patches
    around = unary_union([zones, hole_area])
    if not around.is_empty and _imaged(fields, lanes, options.spacing, keep_out) < COVERAGE_TARGET:
        # ground beside holes and zones no lane reaches (a corridor between two holes, a
        # team cell's corner at a hole): swept along their edges
        lanes += patch_dropped(
            fields, lanes, lanes, options, keep_out, hole_area, zones, straight, around
        )
    nofly_map = NoFlyMap(tuple(nofly), options.turn_radius) if nofly else None
    left_out = 0
    banned: set[tuple[tuple[float, float], tuple[float, float]]] = set()
    for _ in range(_UNREACHABLE_ROUNDS):
        cover = replace(cover, lanes=tuple(lanes))
        if not cover.lanes:
            raise PlanningError("no lane fits in the field at this lane spacing")
        try:
            route = plan_route(
                cover.lanes,
                start,
                options.turn_radius,
                lead_in=options.lead_in,
                run_out=options.run_out,
                end=end,
                c2=options.c2,
                nofly=nofly_map,
                time_budget_s=options.tour_time_s if options.tour_solver == "fast-tsp" else 0.0,
            )
            break
        except UnreachableLane as e:
            # a lane boxed in beside a zone (no turn onto it clears the zone) is not flown
            if not e.lanes or len(e.lanes) == len(lanes):
                raise
            drop = set(e.lanes)
            boxed = [ln for k, ln in enumerate(lanes) if k in drop]
            banned |= {(ln.a, ln.b) for ln in boxed}
            left_out += len(boxed)
            lanes = tuple(ln for k, ln in enumerate(lanes) if k not in drop)
            if not zones.is_empty:
                # their ground swept again along the zones' edges, where a turn may clear
                again = patch_dropped(
                    fields, [*lanes, *boxed], lanes, options, keep_out, hole_area, zones, straight
                )
                lanes += tuple(ln for ln in again if (ln.a, ln.b) not in banned)
    else:
        raise UnreachableLane("no tour avoids the no-fly zones: some lane cannot be reached")
    area = unary_union(list(fields))
    metrics = dict(route.metrics)
    metrics.update(
        strategy=options.strategy,
        cells=len(cover.cells),
        sum_min_altitude_m=cover.msa,
        coverage_fraction=sum(
            coverage_fraction(f, cover.lanes, options.spacing) * f.area for f in fields
        )
        / area.area,
        lane_length_over_holes_m=length_over(cover.lanes, hole_area)
        if not hole_area.is_empty
        else 0.0,
        transects=len(route.transects),
        # lanes left out: no turn onto them clears a no-fly zone beside them
        unreachable_lanes=left_out,
        runtime_s=time.perf_counter() - t0,
    )
    return cover, replace(route, metrics=metrics)

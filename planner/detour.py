"""Transitions that keep out of no-fly zones: the plain Dubins path when it is clear, else a detour.

Terms (m is `NoFlyMap.margin`):

- A path is *clear* when its polyline (straights exact, arcs sampled so that a chord strays at
  most m/10 from its arc) keeps more than m from every zone; the flown path then keeps more
  than 0.9 m. Both end poses must themselves be more than m from every zone.
- A *detour* follows a route on a visibility graph over the convex vertices of the zones
  inflated by `clearance + m` (room for the turning circles between route and zone), flown as
  a chain of Dubins legs through poses at the route's vertices (heading along the route's next
  leg, else the bisector of its two legs). A leg may skip vertices; the chain is the shortest
  one of clear legs (dynamic programming over the vertices).

`safe_transition` tries, in order: the plain path; the canonical detour (the shortest route)
or a shorter clear Dubins word of another kind (turning the other way, a loop); the next best
routes; larger clearances (x1.5, x2, x3). `detour_lengths` screens a whole Dubins length
matrix (sound bounds clear most pairs without sampling) and runs the same search for the pairs
that enter a zone, so that the matrix and the flown transitions agree exactly.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from planner.dubins import dubins_pair_parts, dubins_words
from planner.errors import PlanningError
from planner.path import Pose, Segment, Straight, as_pose, path_length
from planner.workers import result, submit, workers

DEFAULT_MARGIN = 1.0  # metres
# Clearance multipliers tried in turn when no chain of clear legs is found.
_CLEARANCE_STEPS = (1.0, 1.5, 2.0, 3.0)
# Sampled arcs may stray this fraction of the margin inside their chords.
_SAGITTA = 0.1
# Polygonal routes (the best first/last vertex pairs) flown per clearance level.
_ROUTES = 3
# A chain's leg may skip this many route poses (more: better chains, more legs to try).
_SKIP = 4
# Buffer arcs in 45-degree steps: few graph vertices, corners cut by 8 % of the inflation.
_QUAD_SEGS = 2
# Fractions of the inflation distance: the inflated outline is simplified by at most this...
_SIMPLIFY = 0.05
# ...and graph edges are tested against it shrunk by this, so edges along it stay visible.
_SHRINK = 1e-3
# Samples per turning circle for the per-pose arc screening of `detour_lengths`: about one per
# two margins of arc, within these bounds.
_CIRCLE_SAMPLES = (64, 720)
# Ellipse bounds compare Dubins lengths from formulas with built paths, which may be longer
# by rounding (~1e-7 R) and dropped pieces (~1e-6 m): this fraction of the margin covers it.
_ELLIPSE_SLACK = 0.01
# Detours planned for a matrix from which half go to a worker process (each costs about 0.3 ms;
# starting the worker about 10 ms).
_SIDE_BY_SIDE = 128
# Rows of the length matrix screened at once (bounds temporary memory).
_SCREEN_ROWS = 512


@dataclass(frozen=True)
class _Graph:
    """Visibility graph of one inflation level."""

    obstacle: BaseGeometry  # zones inflated by clearance + margin (prepared)
    blocker: BaseGeometry  # the obstacle shrunk a hair (prepared): only crossing edges hit it
    vertices: np.ndarray  # (V, 2) convex vertices of the obstacle
    dist: np.ndarray  # (V, V) shortest route lengths, inf where none
    nxt: np.ndarray  # (V, V) next vertex on that route, -1 where none


@dataclass(frozen=True, eq=False)
class NoFlyMap:
    """No-fly zones (local metres) with the derived geometry that detours need; build once.

    `zones`: polygons (or multipolygons) not to be entered. `radius`: the turn radius the map
    is built for. `clearance`: how far beyond the margin the zones are inflated for the route
    search (default: the turn radius, so that turning circles fit). `margin`: the distance
    every transition keeps from every zone. `union` and `inflated` are derived.
    """

    zones: tuple[Polygon, ...]
    radius: float
    clearance: float | None = None  # inflation beyond the margin; None means the turn radius
    margin: float = DEFAULT_MARGIN
    union: BaseGeometry = field(init=False, repr=False)
    inflated: BaseGeometry = field(init=False, repr=False)
    _core: BaseGeometry = field(init=False, repr=False)
    _graphs: dict = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not (self.radius > 0 and math.isfinite(self.radius)):
            raise PlanningError(f"turn radius must be a positive number of metres: {self.radius}")
        if not (self.margin > 0 and math.isfinite(self.margin)):
            raise PlanningError(f"no-fly margin must be a positive number of metres: {self.margin}")
        clearance = self.radius if self.clearance is None else float(self.clearance)
        if not (clearance >= 0 and math.isfinite(clearance)):
            raise PlanningError(f"no-fly clearance must be >= 0 metres: {self.clearance}")
        polygons: list[Polygon] = []
        for i, zone in enumerate(self.zones):
            if not isinstance(zone, Polygon | MultiPolygon):
                raise PlanningError(f"no-fly zone {i} is a {zone.geom_type}, not a polygon")
            if not zone.is_valid:
                reason = shapely.is_valid_reason(zone)
                raise PlanningError(f"no-fly zone {i} is not a valid polygon: {reason}")
            if zone.is_empty or zone.area <= 0:
                raise PlanningError(f"no-fly zone {i} has no area")
            polygons.extend(zone.geoms if isinstance(zone, MultiPolygon) else [zone])
        union = shapely.union_all(polygons)
        shapely.prepare(union)
        core = union.buffer(0.5 * self.margin)
        shapely.prepare(core)
        sets = object.__setattr__
        sets(self, "zones", tuple(self.zones))
        sets(self, "clearance", clearance)
        sets(self, "union", union)
        sets(self, "_core", core)
        sets(self, "_graphs", {})
        # The flown paths are checked against the zones proper; the inflation only guides.
        sets(self, "inflated", self._graph(0).obstacle if polygons else union)

    @property
    def clearance_m(self) -> float:
        """The clearance in metres (`clearance`, the turn radius where none was given)."""
        return self.radius if self.clearance is None else self.clearance

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Distance from each point (K, 2) to the nearest zone (inf without zones)."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if self.union.is_empty:
            return np.full(len(points), np.inf)
        return shapely.distance(shapely.points(points), self.union)

    def _graph(self, level: int) -> _Graph:
        """The visibility graph of clearance level `level`, built on first use."""
        if level not in self._graphs:
            self._graphs[level] = _build_graph(
                self.union, self.clearance_m * _CLEARANCE_STEPS[level] + self.margin
            )
        return self._graphs[level]


def _build_graph(union: BaseGeometry, inflate: float) -> _Graph:
    """Inflate the zones, keep the convex vertices, connect the mutually visible ones."""
    obstacle = union.buffer(inflate, quad_segs=_QUAD_SEGS).simplify(_SIMPLIFY * inflate)
    obstacle = shapely.orient_polygons(obstacle)  # exteriors CCW, holes CW: inside on the left
    blocker = obstacle.buffer(-_SHRINK * inflate)
    shapely.prepare(obstacle)
    shapely.prepare(blocker)
    vertices = []
    polygons = obstacle.geoms if isinstance(obstacle, MultiPolygon) else [obstacle]
    for poly in polygons:
        for ring in (poly.exterior, *poly.interiors):
            v = np.asarray(ring.coords)[:-1]
            prev, nxt = np.roll(v, 1, axis=0), np.roll(v, -1, axis=0)
            a, b = v - prev, nxt - v
            # Shortest routes only bend round corners where the obstacle is convex.
            vertices.append(v[a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0] > 0])
    verts = np.vstack(vertices) if vertices else np.empty((0, 2))
    n = len(verts)
    dist = np.full((n, n), np.inf)
    i, j = np.triu_indices(n, 1)
    if len(i):
        lines = shapely.linestrings(np.stack((verts[i], verts[j]), axis=1))
        seen = ~shapely.intersects(blocker, lines)
        w = np.hypot(*(verts[j[seen]] - verts[i[seen]]).T)
        dist[i[seen], j[seen]] = w
        dist[j[seen], i[seen]] = w
    np.fill_diagonal(dist, 0.0)
    nxt = np.where(np.isfinite(dist), np.arange(n)[None, :], -1)
    for k in range(n):  # Floyd-Warshall: V is small (tens to a few hundred)
        via = dist[:, k, None] + dist[None, k, :]
        better = via < dist
        dist = np.where(better, via, dist)
        nxt = np.where(better, nxt[:, k, None], nxt)
    return _Graph(obstacle, blocker, verts, dist, nxt)


def _polylines(
    paths: list[tuple[Segment, ...]], starts: list, step: float
) -> tuple[np.ndarray, np.ndarray]:
    """Paths as one array of points and the path index of each point, for shapely.linestrings.

    Straights are given by their ends, arcs by points at most `step` radians apart; each path
    starts with its start point twice, as a linestring needs two points even for an empty path.
    """
    piece_path, kind, params, counts = [], [], [], []
    for k, (path, start) in enumerate(zip(paths, starts, strict=True)):
        piece_path.append(k)
        kind.append(0)
        params.append((start[0], start[1], start[0], start[1], 0.0))
        counts.append(1)
        for s in path:
            piece_path.append(k)
            if isinstance(s, Straight):
                kind.append(0)
                params.append((s.start[0], s.start[1], s.end[0], s.end[1], 0.0))
                counts.append(1)
            else:
                kind.append(1)
                params.append((s.center[0], s.center[1], s.radius, s.start_angle, s.sweep))
                counts.append(max(1, math.ceil(abs(s.sweep) / step)))
    n = np.asarray(counts)
    p = np.asarray(params, dtype=float)
    rep = np.repeat(np.arange(len(n)), n + 1)
    offsets = np.cumsum(n + 1) - (n + 1)
    t = (np.arange(len(rep)) - offsets[rep]) / n[rep]
    p = p[rep]
    arc = np.asarray(kind, dtype=bool)[rep]
    ang = p[:, 3] + p[:, 4] * t
    x = np.where(arc, p[:, 0] + p[:, 2] * np.cos(ang), p[:, 0] + t * (p[:, 2] - p[:, 0]))
    y = np.where(arc, p[:, 1] + p[:, 2] * np.sin(ang), p[:, 1] + t * (p[:, 3] - p[:, 1]))
    return np.column_stack((x, y)), np.asarray(piece_path)[rep]


class _Planner:
    """Detour search for one map and radius, with caches shared by many queries."""

    def __init__(self, nofly: NoFlyMap, radius: float) -> None:
        if not (radius > 0 and math.isfinite(radius)):
            raise PlanningError(f"turn radius must be a positive number of metres: {radius}")
        self.nofly = nofly
        self.radius = float(radius)
        m = nofly.margin
        # Arc sampling step so that chords stray at most _SAGITTA * margin from the arcs.
        self.step = 2.0 * math.acos(max(-1.0, 1.0 - _SAGITTA * m / self.radius))
        self._visible: dict = {}
        self._legs: dict = {}
        self._words: dict = {}

    # --- checks -------------------------------------------------------------------------------

    def clear_many(self, paths: list[tuple[Segment, ...]], starts: list) -> np.ndarray:
        """Which paths are clear (see the module docstring)."""
        if not self.nofly.zones:
            return np.ones(len(paths), dtype=bool)
        if not paths:
            return np.zeros(0, dtype=bool)
        coords, index = _polylines(paths, starts, self.step)
        lines = shapely.linestrings(coords, indices=index)
        return ~shapely.dwithin(lines, self.nofly.union, self.nofly.margin)

    def clear(self, path: tuple[Segment, ...], start: Pose) -> bool:
        """Whether one path is clear."""
        return bool(self.clear_many([path], [start[:2]])[0])

    def check_endpoint(self, q: Pose, name: str) -> None:
        """Raise PlanningError if the pose is inside or within the margin of a zone."""
        if not self.nofly.zones or self.distance(q) > self.nofly.margin:
            return
        point = shapely.Point(q[0], q[1])
        d = shapely.distance(point, np.asarray(self.nofly.zones, dtype=object))
        k = int(np.argmin(d))
        if d[k] <= self.nofly.margin:
            where = "inside" if d[k] == 0 else f"{d[k]:.2f} m from"
            raise PlanningError(
                f"{name} ({q[0]:.1f}, {q[1]:.1f}) is {where} no-fly zone {k}; transitions must "
                f"keep more than the {self.nofly.margin:g} m margin from every zone"
            )

    # --- search -------------------------------------------------------------------------------

    def plan(self, q0: Pose, q1: Pose, plain_known_blocked: bool = False) -> tuple[Segment, ...]:
        """The transition q0 -> q1: the first of these that exists.

        1. The plain Dubins path, if clear.
        2. The shorter of the canonical detour and the shortest clear other Dubins word (one
           turning the other way, a loop) that is shorter than it.
        3. The shortest chain over the next best routes, then over larger clearances.

        Deterministic (caches only save work), so `detour_lengths` and `safe_transition` agree.
        """
        q0, q1 = as_pose(q0), as_pose(q1)
        if not plain_known_blocked:
            self.check_endpoint(q0, "start pose")
            self.check_endpoint(q1, "end pose")
            plain = self._words_of(q0, q1)[0][1]()
            if self.clear(plain, q0):
                return plain
        best = self.detours([(q0, q1)])[0]
        if best is None:
            tried = ", ".join(f"{self.nofly.clearance_m * s:g}" for s in _CLEARANCE_STEPS)
            raise PlanningError(
                f"no safe transition from ({q0[0]:.1f}, {q0[1]:.1f}) to ({q1[0]:.1f}, "
                f"{q1[1]:.1f}) around the no-fly zones with turn radius {self.radius:g} m "
                f"(clearances {tried} m tried)"
            )
        return best

    def detours(self, pairs: Sequence[tuple[Pose, Pose]]) -> list[tuple[Segment, ...] | None]:
        """Steps 2 and 3 of `plan` for pairs whose plain path is blocked (None: no transition).

        The legs of every pair's canonical detour, and then the pairs' other words, are checked
        in batches: the same answers as pair by pair.
        """
        pairs = [(as_pose(q0), as_pose(q1)) for q0, q1 in pairs]
        for q0, q1 in pairs:
            self.check_endpoint(q0, "start pose")
            self.check_endpoint(q1, "end pose")
        routes = [self._canonical_points(q0, q1) for q0, q1 in pairs]
        legs: set[tuple[Pose, Pose]] = set()
        for (q0, q1), pts in zip(pairs, routes, strict=True):
            if pts is not None:
                poses = [q0, *_vertex_poses(pts, False), q1]
                legs.update(
                    (poses[i], poses[j])
                    for j in range(1, len(poses))
                    for i in range(max(0, j - _SKIP), j)
                )
        self._check_legs(legs)
        bests = [
            None if pts is None else self.fly(q0, q1, pts)
            for (q0, q1), pts in zip(pairs, routes, strict=True)
        ]
        # The shortest clear other word shorter than the detour (the plain path is blocked):
        # the pair's leg if a chain asked for it (the first clear word, of any length), else
        # the first clear of its words that are shorter than the detour.
        todo = [n for n, pair in enumerate(pairs) if pair not in self._legs]
        words = []
        for n in todo:
            best_n = bests[n]
            limit = math.inf if best_n is None else path_length(best_n)
            words.append(
                [(length, b) for length, b in self._words_of(*pairs[n])[1:] if length < limit]
            )
        others = dict(zip(todo, self._first_clear([pairs[n] for n in todo], words), strict=True))
        for n, (q0, q1) in enumerate(pairs):
            other = others[n] if n in others else self._legs[(q0, q1)]
            best = bests[n]
            if other is not None and (best is None or other[1] < path_length(best)):
                best = other[0]
            for level in range(len(_CLEARANCE_STEPS)):
                if best is not None:
                    break  # larger clearances only make longer detours
                best = self.detour(q0, q1, level)
            bests[n] = best
        return bests

    def unproven_lengths(
        self, pairs: Sequence[tuple[Pose, Pose]], plain: Sequence[float]
    ) -> list[float]:
        """Per pair (with its plain Dubins length): that length if its plain path is clear,
        else its detour's (inf: none)."""
        out = list(plain)
        pairs = [(as_pose(q0), as_pose(q1)) for q0, q1 in pairs]
        for s in range(0, len(pairs), 4096):
            part = pairs[s : s + 4096]
            paths = [self._words_of(q0, q1)[0][1]() for q0, q1 in part]
            clear = self.clear_many(paths, [q0[:2] for q0, _ in part]).tolist()
            blocked = [s + k for k, ok in enumerate(clear) if not ok]
            for n, path in zip(blocked, self.detours([pairs[n] for n in blocked]), strict=True):
                out[n] = math.inf if path is None else path_length(path)
        return out

    def _canonical_points(self, q0: Pose, q1: Pose) -> np.ndarray | None:
        """The points of the shortest route of the first clearance level (None: no route)."""
        graph = self.nofly._graph(0)
        if len(graph.vertices) == 0:
            return None
        g, first = self.firsts(graph, q0[:2])
        total = g + self.visible(0, graph, q1[:2])
        v = int(np.argmin(total))
        if not math.isfinite(total[v]):
            return None
        return _route_points(graph, q0, q1, int(first[v]), v)

    def firsts(self, graph: _Graph, a: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
        """For each vertex v: the shortest route length from a to v, and its first vertex.

        Cached per start point: a matrix row shares it, and each pair then costs O(V), not V^2.
        """
        key = ("firsts", a)
        if key not in self._visible:
            total = self.visible(0, graph, a)[:, None] + graph.dist
            first = np.argmin(total, axis=0)
            self._visible[key] = (total[first, np.arange(len(first))], first)
        return self._visible[key]

    def visible(self, level: int, graph: _Graph, p: tuple[float, float]) -> np.ndarray:
        """Straight-line distance from p to each graph vertex it sees, inf for the others."""
        key = (level, p)
        if key not in self._visible:
            verts = graph.vertices
            # A point inside the inflated zones (a pose near a zone) may leave through the band
            # as long as it keeps out of the zones proper; the legs are checked anyway.
            inside = graph.obstacle.contains(shapely.Point(p))
            blocker = self.nofly._core if inside else graph.blocker
            lines = shapely.linestrings(np.stack((np.broadcast_to(p, verts.shape), verts), axis=1))
            seen = ~shapely.intersects(blocker, lines) if len(verts) else np.zeros(0, bool)
            d = np.hypot(verts[:, 0] - p[0], verts[:, 1] - p[1])
            self._visible[key] = np.where(seen, d, np.inf)
        return self._visible[key]

    def detour(self, q0: Pose, q1: Pose, level: int) -> tuple[Segment, ...] | None:
        """The shortest chain over the best few routes of one clearance level."""
        graph = self.nofly._graph(level)
        if len(graph.vertices) == 0:
            return None
        total = self.visible(level, graph, q0[:2])[:, None] + graph.dist
        total = total + self.visible(level, graph, q1[:2])[None, :]
        flat = total.ravel()
        k = min(_ROUTES, len(flat))
        top = np.argpartition(flat, k - 1)[:k]
        best, best_len = None, math.inf
        for idx in top[np.lexsort((top, flat[top]))]:
            if not flat[idx] < best_len:
                break  # a chain through the points is never shorter than its polygon
            u, v = divmod(int(idx), len(graph.vertices))
            chain = self.fly(q0, q1, _route_points(graph, q0, q1, u, v))
            if chain is not None and path_length(chain) < best_len:
                best, best_len = chain, path_length(chain)
        return best

    def fly(self, q0: Pose, q1: Pose, pts: np.ndarray) -> tuple[Segment, ...] | None:
        """A clear chain of Dubins legs from q0 via poses at the inner points `pts` to q1."""
        # Heading along the next leg keeps each turn on the outside of a convex corner (and
        # makes the poses independent of q0 and q1, so legs between them are shared); the
        # bisector splits the turn between the two legs when that fails.
        for bisector in (False, True):
            chain = self.chain([q0, *_vertex_poses(pts, bisector), q1])
            if chain is not None:
                return chain
        return None

    def chain(self, poses: list[Pose]) -> tuple[Segment, ...] | None:
        """The shortest chain of clear legs through `poses` in order (dynamic programming).

        A leg may jump up to _SKIP poses ahead, skipping poses the chain need not visit.
        """
        n = len(poses)
        cost = [0.0] + [math.inf] * (n - 1)
        back: list = [None] * n
        for j in range(1, n):
            for i in range(max(0, j - _SKIP), j):
                if cost[i] == math.inf:
                    continue
                leg = self.leg(poses[i], poses[j])
                if leg is not None and cost[i] + leg[1] < cost[j]:
                    cost[j], back[j] = cost[i] + leg[1], (i, leg[0])
        if back[n - 1] is None:
            return None
        legs, j = [], n - 1
        while j > 0:
            j, path = back[j]
            legs.append(path)
        return tuple(s for path in reversed(legs) for s in path)

    def leg(self, p: Pose, q: Pose) -> tuple[tuple[Segment, ...], float] | None:
        """The shortest clear Dubins path p -> q over every word, and its length."""
        key = (p, q)
        if key not in self._legs:
            self._check_legs([key])
        return self._legs[key]

    def _check_legs(self, keys: Iterable[tuple[Pose, Pose]]) -> None:
        """Cache `leg` of every pose pair p -> q, checking the paths in batches."""
        todo = sorted(k for k in keys if k not in self._legs)
        if todo:
            self._distances([x for key in todo for x in key])
            words = [self._words_of(p, q) for p, q in todo]
            self._legs.update(zip(todo, self._first_clear(todo, words), strict=True))

    def _words_of(self, p: Pose, q: Pose) -> list:
        """`dubins_words(p, q)`, solved once per pair."""
        key = (p, q)
        if key not in self._words:
            self._words[key] = dubins_words(p, q, self.radius)
        return self._words[key]

    def _first_clear(
        self, legs: Sequence[tuple[Pose, Pose]], words: Sequence[Sequence[tuple[float, Any]]]
    ) -> list[tuple[tuple[Segment, ...], float] | None]:
        """Per leg p -> q, the first of its `words` ((length, build), in order) whose path is
        clear, and its length; None if none is.

        Word by word in batches: every leg's first word, then the next word of the legs still
        without one, and so on. The ellipse bound of `detour_lengths` clears most paths
        without sampling them.
        """
        out: list[tuple[tuple[Segment, ...], float] | None] = [None] * len(legs)
        bounds = [self._leg_bound(p, q) for p, q in legs]
        left = list(range(len(legs)))
        w = 0
        while left:
            left = [n for n in left if w < len(words[n])]
            paths = [words[n][w][1]() for n in left]
            unproven = [k for k, n in enumerate(left) if not words[n][w][0] < bounds[n]]
            ok = self.clear_many(
                [paths[k] for k in unproven], [legs[left[k]][0][:2] for k in unproven]
            )
            blocked = {k for k, good in zip(unproven, ok.tolist(), strict=True) if not good}
            for k, n in enumerate(left):
                if k not in blocked:
                    out[n] = (paths[k], path_length(paths[k]))
            left = [n for k, n in enumerate(left) if k in blocked]
            w += 1
        return out

    def _leg_bound(self, p: Pose, q: Pose) -> float:
        """Dubins paths p -> q shorter than this keep the margin (the ellipse bound)."""
        return self.distance(p) + self.distance(q) - (2.0 + _ELLIPSE_SLACK) * self.nofly.margin

    def distance(self, p: Pose) -> float:
        """Distance from the point of pose p to the nearest zone."""
        key = ("distance", p[0], p[1])
        if key not in self._visible:
            self._distances([p])
        return self._visible[key]

    def _distances(self, poses: Sequence[Pose]) -> None:
        """Cache `distance` of every pose, measuring the new ones in one batch."""
        keys = list(dict.fromkeys(("distance", p[0], p[1]) for p in poses))
        keys = [k for k in keys if k not in self._visible]
        if keys:
            d = self.nofly.distance(np.array([k[1:] for k in keys], dtype=float))
            self._visible.update(zip(keys, d.tolist(), strict=True))

    # --- screening ----------------------------------------------------------------------------

    def safe_sweeps(self, q: np.ndarray, forward: bool) -> np.ndarray:
        """(K, 2) sweep [right, left] that an arc from (forward) or into q can make and be clear.

        Samples each turning circle; an arc is proven clear when every sample within its sweep
        (and the next one) is farther than margin + sample gap / 2 + sagitta from the zones,
        so that the sampled polyline of the exact check keeps more than the margin.
        """
        r, m = self.radius, self.nofly.margin
        out = np.full((len(q), 2), 2.0 * math.pi)
        n = min(_CIRCLE_SAMPLES[1], max(_CIRCLE_SAMPLES[0], math.ceil(math.pi * r / m)))
        delta = 2.0 * math.pi / n
        need = m + 0.5 * r * delta + _SAGITTA * m
        for side, sign in ((0, -1.0), (1, 1.0)):  # right turns clockwise, left anticlockwise
            # An arc into q is an arc out of the reversed pose on the other circle.
            heading = q[:, 2] if forward else q[:, 2] + math.pi
            turn = sign if forward else -sign
            cx = q[:, 0] - turn * r * np.sin(heading)
            cy = q[:, 1] + turn * r * np.cos(heading)
            near = self.nofly.distance(np.column_stack((cx, cy))) <= r + need
            if not near.any():
                continue
            start = heading[near] - turn * 0.5 * math.pi
            theta = np.arange(n + 1) * delta
            ang = start[:, None] + turn * theta[None, :]
            pts = np.stack((cx[near, None] + r * np.cos(ang), cy[near, None] + r * np.sin(ang)), -1)
            d = self.nofly.distance(pts.reshape(-1, 2)).reshape(pts.shape[:2])
            bad = d <= need
            first_bad = np.where(bad.any(axis=1), bad.argmax(axis=1), n + 1)
            out[near, side] = np.where(first_bad > n, 2.0 * math.pi, (first_bad - 1) * delta)
        return out


def _vertex_poses(pts: np.ndarray, bisector: bool) -> list[Pose]:
    """Poses at the inner points of a polyline (k, 2): along the next leg or the bisector."""
    legs = np.diff(pts, axis=0)
    ahead = np.arctan2(legs[:, 1], legs[:, 0])
    heading = ahead[1:]
    if bisector:
        unit = legs / np.maximum(np.hypot(legs[:, 0], legs[:, 1]), 1e-300)[:, None]
        bis = unit[:-1] + unit[1:]
        # A U-turn at a vertex has no bisector: keep the next leg's heading.
        heading = np.where(
            np.hypot(bis[:, 0], bis[:, 1]) > 1e-9, np.arctan2(bis[:, 1], bis[:, 0]), heading
        )
    return [(float(x), float(y), float(h)) for (x, y), h in zip(pts[1:-1], heading, strict=True)]


def _route_points(graph: _Graph, q0: Pose, q1: Pose, u: int, v: int) -> np.ndarray:
    """The polyline q0, the graph route from vertex u to vertex v, q1 as points (k, 2)."""
    route = [u]
    while route[-1] != v:
        route.append(int(graph.nxt[route[-1], v]))
    return np.vstack((np.asarray(q0[:2], dtype=float), graph.vertices[route], np.asarray(q1[:2])))


def _poses(q: np.ndarray, name: str) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3) of (x, y, heading), got {q.shape}")
    return q


def safe_transition(q0: Pose, q1: Pose, radius: float, nofly: NoFlyMap) -> tuple[Segment, ...]:
    """A flyable path q0 -> q1 that keeps out of every no-fly zone (plain Dubins if clear)."""
    return _Planner(nofly, radius).plan(q0, q1)


def transition_length(q0: Pose, q1: Pose, radius: float, nofly: NoFlyMap) -> float:
    """Length of `safe_transition(q0, q1, radius, nofly)`."""
    return path_length(safe_transition(q0, q1, radius, nofly))


def detour_lengths(
    q0s: np.ndarray, q1s: np.ndarray, radius: float, nofly: NoFlyMap, lengths: np.ndarray
) -> np.ndarray:
    """`lengths` (the Dubins matrix q0s x q1s) with every pair that would enter a zone detoured.

    Returns a new (N, M) array: entries whose plain path is clear are kept, the others are
    `transition_length` (the same computation: the two agree exactly); pairs without a safe
    transition, among them every pair with a pose within the margin of a zone, are inf.
    Raises PlanningError if a pose lies inside a zone.

    Screening, cheapest first, each step sound (it never clears a path the exact check rejects):
    1. Every point p of a path of length L from a to b has |pa| + |pb| <= L (the path is inside
       that ellipse, and so is its sampled polyline: the ellipse is convex), hence
       dist(p, zones) >= (d(a) + d(b) - L) / 2. Pairs with d(a) + d(b) - L > 2 margin are clear.
    2. The rest are split into their pieces: an end arc is clear if its sweep is within the
       pose's sampled safe sweep (`_Planner.safe_sweeps`), a straight if shapely says so, a
       middle arc if its whole circle is clear.
    3. The remainder is sampled and checked exactly, and what enters a zone is planned.
    """
    q0s, q1s = _poses(q0s, "q0s"), _poses(q1s, "q1s")
    out = np.array(lengths, dtype=float, copy=True)
    if out.shape != (len(q0s), len(q1s)):
        raise ValueError(f"lengths must have shape {(len(q0s), len(q1s))}, got {out.shape}")
    planner = _Planner(nofly, radius)
    if not nofly.zones or out.size == 0:
        return out
    m = nofly.margin
    d0, d1 = nofly.distance(q0s[:, :2]), nofly.distance(q1s[:, :2])
    for name, q, d in (("q0s", q0s, d0), ("q1s", q1s, d1)):
        inside = np.flatnonzero(d == 0)
        if len(inside):
            planner.check_endpoint(tuple(q[inside[0]]), f"{name}[{inside[0]}]")
    # Poses within the margin have no transition that keeps the margin.
    out[d0 <= m, :] = np.inf
    out[:, d1 <= m] = np.inf
    ii, jj = _screen(planner, q0s, q1s, d0, d1, out)

    # 3. Exact check of what is left; plan what enters a zone. Many pairs: the second half
    # in a worker process (the same lengths; rows stay together in either half, and share
    # their routes' first legs there).
    pairs = [(q0s[i], q1s[j]) for i, j in zip(ii, jj, strict=True)]
    plain = out[ii, jj].tolist()
    with workers(1 if len(pairs) >= _SIDE_BY_SIDE else 0) as pool:
        half = len(pairs) // 2 if pool is not None else len(pairs)
        job = submit(pool, _unproven_lengths, nofly, radius, pairs[half:], plain[half:])
        got = planner.unproven_lengths(pairs[:half], plain[:half])
        if half < len(pairs):
            got += result(job, _unproven_lengths, nofly, radius, pairs[half:], plain[half:])
    out[ii, jj] = got
    return out


def _unproven_lengths(
    nofly: NoFlyMap, radius: float, pairs: list[tuple[Pose, Pose]], plain: list[float]
) -> list[float]:
    """`_Planner.unproven_lengths` on a planner of its own."""
    return _Planner(nofly, radius).unproven_lengths(pairs, plain)


def _screen(
    planner: _Planner,
    q0s: np.ndarray,
    q1s: np.ndarray,
    d0: np.ndarray,
    d1: np.ndarray,
    lengths: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of the finite pairs that screening steps 1 and 2 cannot prove clear.

    `d0`, `d1`: distances of the poses to the zones.
    """
    nofly, m = planner.nofly, planner.nofly.margin

    # 1. The ellipse bound, a few rows at a time.
    rows, cols = [np.empty(0, np.intp)], [np.empty(0, np.intp)]
    for s in range(0, len(q0s), _SCREEN_ROWS):
        part = lengths[s : s + _SCREEN_ROWS]
        block = d0[s : s + _SCREEN_ROWS, None] + d1[None, :] - part
        # inf lengths (poses within the margin) have no transition to look for
        i, j = np.nonzero((block <= (2.0 + _ELLIPSE_SLACK) * m) & np.isfinite(part))
        rows.append(i + s)
        cols.append(j)
    ii, jj = np.concatenate(rows), np.concatenate(cols)
    if len(ii) == 0:
        return ii, jj

    # 2. Piecewise: end arcs against per-pose safe sweeps, straights, middle circles.
    safe0 = planner.safe_sweeps(q0s, forward=True)
    safe1 = planner.safe_sweeps(q1s, forward=False)
    unproven = []
    for s in range(0, len(ii), 1 << 16):
        i, j = ii[s : s + (1 << 16)], jj[s : s + (1 << 16)]
        parts = dubins_pair_parts(q0s[i], q1s[j], planner.radius)
        ok = parts.first_sweep <= safe0[i, parts.first_left.astype(int)]
        ok &= parts.last_sweep <= safe1[j, parts.last_left.astype(int)]
        csc = ~np.isnan(parts.straight[:, 0, 0])
        sel = np.flatnonzero(ok & csc)
        if len(sel):
            lines = shapely.linestrings(parts.straight[sel])
            ok[sel] = ~shapely.dwithin(lines, nofly.union, m)
        sel = np.flatnonzero(ok & ~csc)
        if len(sel):
            ok[sel] = nofly.distance(parts.middle[sel]) - planner.radius > m
        unproven.append(np.flatnonzero(~ok) + s)
    rest = np.concatenate(unproven)
    return ii[rest], jj[rest]

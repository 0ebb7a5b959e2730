"""Cutting a team cell in two by chords of its outline (the geometry under every re-cut).

`_Cutter` holds a polygon's outline as ring positions (edge index + fraction), cuts it by the
chord between two positions, lists the chords on a line, and gives the cut space of a position
(the outline visible from it, by visilibity, Algorithm 7 line 4). Field holes are filled in for
the chord test, so a cut may pass straight through a hole (the hole's area then goes to neither
piece); other cells the polygon encloses are obstacles no chord may cross. A cut that would leave
a piece in two parts is never made. `_clean` despikes the pieces (projected fields have
"straight" edges off by about 1e-4 m) and refuses pinched ones.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import shapely
import visilibity as vis
from shapely.geometry import LineString, Point, Polygon
from shapely.geometry.polygon import orient

from planner.tolerance import ANGLE_EPS, AREA_EPS, EPS, LENGTH_EPS

# Cut endpoints this close to a ring vertex are that vertex (no sliver edges).
_SNAP = 1e3 * LENGTH_EPS
# The visibility observer sits this far inside the union from the cut's endpoint: visilibity is
# unreliable for an observer exactly on the boundary (as in planner.decompose).
_NUDGE = 10.0 * EPS
# A visibility-polygon edge lies on a ring edge when both its ends are this close to its line.
_ON_EDGE = 10.0 * LENGTH_EPS
# A cut's pieces make up the ground cut to this fraction (rounding: at most 5e-9 over the team
# tests); more, and an overlay lost or made ground.
_CONSERVED = 1e-6


def _ring(ring) -> np.ndarray:
    """Coordinates of a closed ring without the repeated point and repeated vertices, (n, 2)."""
    xy = np.asarray(ring.coords, dtype=float)[:-1, :2]
    step = np.hypot(*(np.roll(xy, -1, axis=0) - xy).T)
    return xy[step > LENGTH_EPS]


def _shoelace(xy: np.ndarray) -> float:
    """Signed area of the ring through `xy` (positive counter-clockwise)."""
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _despike(xy: np.ndarray) -> np.ndarray:
    """The ring `xy` without repeated points and spikes: edges doubling back within _SNAP.

    Projected fields have "straight" edges off by about 1e-4 m, so two cuts ending on one such
    edge can leave a needle a tenth of a millimetre wide and hundreds of metres long.
    """
    xy = np.asarray(xy, dtype=float)
    while len(xy) >= 3:
        step = np.hypot(*(np.roll(xy, -1, axis=0) - xy).T)
        if (step <= LENGTH_EPS).any():
            xy = xy[step > LENGTH_EPS]
            continue
        e_in = xy - np.roll(xy, 1, axis=0)
        e_out = np.roll(xy, -1, axis=0) - xy
        cross = np.abs(e_in[:, 0] * e_out[:, 1] - e_in[:, 1] * e_out[:, 0])
        dot = (e_in * e_out).sum(axis=1)
        l_in, l_out = np.hypot(*e_in.T), np.hypot(*e_out.T)
        # a tip: the edges turn back, and the shorter one's far end lies within _SNAP of the
        # longer one's line (cross / longer = that distance)
        tip = (dot < 0.0) & (cross <= _SNAP * np.maximum(l_in, l_out))
        if not tip.any():
            break
        xy = xy[~tip]
    return xy


# Cleaned hole rings by their coordinates: a cut's pieces keep most of the field's holes as
# they were, and every candidate cut of a pair cleans them again.
_HOLES: dict[bytes, np.ndarray | None] = {}
_HOLES_MAX = 20000


def _clean_hole(xy: np.ndarray) -> np.ndarray | None:
    """A hole ring (without its repeated point) despiked, or None if it is a slit."""
    key = xy.tobytes()
    if key in _HOLES:
        return _HOLES[key]
    h = _despike(xy)
    # rounding leaves slits between cells (mean width under _SNAP): not holes of the field
    length = shapely.length(shapely.linearrings(xy))
    got = h if len(h) >= 3 and Polygon(h).area > max(AREA_EPS, _SNAP * length) else None
    if len(_HOLES) >= _HOLES_MAX:
        _HOLES.clear()
    _HOLES[key] = got
    return got


def _clean(poly: Polygon) -> Polygon | None:
    """`poly` oriented, its rings despiked and slivers of holes dropped; None if degenerate
    (invalid, empty or pinched) or if cleaning would change its area by more than needles do."""
    shell = _despike(np.asarray(poly.exterior.coords)[:-1, :2])
    if len(shell) < 3:
        return None
    holes = []
    for ring in poly.interiors:
        h = _clean_hole(np.asarray(ring.coords)[:-1, :2])
        if h is not None:
            holes.append(h)
    out = orient(Polygon(shell, holes), 1.0)
    if not out.is_valid or out.area <= AREA_EPS:
        return None
    # Needles and slits are under _SNAP wide: what they take is at most _SNAP times the rings'
    # length. More means the despiking cascaded into real area (a thin sharp corner): refuse.
    if abs(out.area - poly.area) > _SNAP * poly.length + AREA_EPS:
        return None
    # A neck narrower than this (a chord clipping a hole's corner) makes two cells of one.
    if shapely.minimum_clearance(out) < LENGTH_EPS:
        return None
    return out


class _Cutter:
    """A polygon cut in two by chords of its outline; its passable holes may be crossed.

    Holes in `obstacles` (other cells the polygon encloses) may not be crossed: chords must stay
    inside the polygon with them cut out. Field holes are filled in for the chord test, so a chord
    passes through them; a piece is the chord's side of the outline minus the holes it holds.
    """

    def __init__(self, poly: Polygon, obstacles: Sequence[int] = ()) -> None:
        self.poly = poly
        self.xy = _ring(poly.exterior)
        if _shoelace(self.xy) < 0.0:
            self.xy = self.xy[::-1].copy()
        n = len(self.xy)
        self.edges = np.roll(self.xy, -1, axis=0) - self.xy
        self.lengths = np.hypot(*self.edges.T)
        holes = [_ring(r) for r in poly.interiors]
        holes = [h if _shoelace(h) < 0.0 else h[::-1].copy() for h in holes]  # clockwise
        obstacle_set = set(obstacles)
        self.obstacle_rings = [h for i, h in enumerate(holes) if i in obstacle_set]
        self.hole_rings = [h for i, h in enumerate(holes) if i not in obstacle_set]
        self.obstacles = [Polygon(h) for h in self.obstacle_rings]
        self.holes = [Polygon(h) for h in self.hole_rings]
        for g in (*self.obstacles, *self.holes):
            shapely.prepare(g)
        self._hole_array = np.array(self.holes, dtype=object)
        self._hole_starts = np.array([h[0] for h in self.hole_rings]).reshape(-1, 2)
        self.filled = Polygon(self.xy, self.obstacle_rings)
        shapely.prepare(self.filled)
        self.outline = Polygon(self.xy)
        shapely.prepare(self.outline)
        self.n = n
        self._env: vis.Environment | None | bool = False

    def locate(self, pt: np.ndarray) -> float:
        """Ring position (edge index + fraction) of the ring point nearest to `pt`, snapped."""
        rel = pt[None, :] - self.xy
        ee = np.maximum(self.lengths**2, LENGTH_EPS**2)
        t = np.clip((rel * self.edges).sum(axis=1) / ee, 0.0, 1.0)
        gap = rel - t[:, None] * self.edges
        k = int(np.argmin((gap * gap).sum(axis=1)))
        return self.snap(k, float(t[k]))

    def snap(self, k: int, t: float) -> float:
        """Ring position of edge k at fraction t, moved onto a vertex within _SNAP."""
        if t * self.lengths[k] < _SNAP:
            return float(k)
        if (1.0 - t) * self.lengths[k] < _SNAP:
            return float((k + 1) % self.n)
        return k + t

    def point(self, pos: float) -> np.ndarray:
        """Coordinates of a ring position."""
        k = int(math.floor(pos)) % self.n
        t = pos - math.floor(pos)
        return self.xy[k] + t * self.edges[k]

    def _between(self, a: float, b: float) -> np.ndarray:
        """Ring vertices strictly after position a and before b, going counter-clockwise."""
        n = self.n
        span = (b - a) % n
        offs = (np.arange(n) - a) % n
        sel = np.flatnonzero((offs > 1e-12) & (offs < span - 1e-12))
        return sel[np.argsort(offs[sel])]

    def cut(self, a: float, b: float) -> tuple[Polygon, Polygon] | None:
        """The pieces on either side of the chord between ring positions a and b, or None.

        The first piece runs from a counter-clockwise to b (it lies right of the chord a -> b).
        None if the chord leaves the polygon, runs along its boundary, crosses an obstacle, or a
        piece comes out empty or in two parts.
        """
        pa, pb = self.point(a), self.point(b)
        d = pb - pa
        length = float(np.hypot(*d))
        if length <= _SNAP:
            return None
        inner = shapely.linestrings([pa + d * (_SNAP / length), pb - d * (_SNAP / length)])
        if not self.filled.contains(inner):
            return None
        rings = []
        for u, w in ((a, b), (b, a)):
            xy = np.vstack((self.point(u), self.xy[self._between(u, w)], self.point(w)))
            if len(xy) < 3:
                return None
            rings.append(xy)
        inside: list[list[np.ndarray]] = [[], []]
        crossing = []
        if self.obstacle_rings or self.hole_rings:
            chord = shapely.linestrings([pa, pb])
            first = Polygon(rings[0])
            shapely.prepare(first)
            for ring in self.obstacle_rings:
                inside[0 if shapely.contains_xy(first, *ring[0]) else 1].append(ring)
            if self.hole_rings:
                hits = shapely.intersects(self._hole_array, chord)
                ins = shapely.contains_xy(first, self._hole_starts[:, 0], self._hole_starts[:, 1])
                for k, ring in enumerate(self.hole_rings):
                    if hits[k]:
                        crossing.append(self.holes[k])
                    else:
                        inside[0 if ins[k] else 1].append(ring)
        pieces = []
        crossed = None
        if crossing:
            try:
                crossed = shapely.union_all(crossing)
            except shapely.errors.GEOSException:
                return None
        for side in (0, 1):
            piece = Polygon(rings[side], inside[side])
            if crossed is not None:
                if not piece.is_valid:
                    return None
                try:
                    piece = piece.difference(crossed)
                except shapely.errors.GEOSException:
                    return None
                if not isinstance(piece, Polygon):
                    parts = [g for g in shapely.get_parts(piece) if g.area > AREA_EPS]
                    if len(parts) != 1:
                        return None
                    piece = parts[0]
                piece = orient(piece, 1.0)
                piece = _clean(piece)
                if piece is None:
                    return None
            # The chord lies inside, so both rings run counter-clockwise: no orientation check.
            if piece.is_empty or piece.area <= AREA_EPS:
                return None
            pieces.append(piece)
        if not _conserves(pieces[0].area + pieces[1].area, self.poly.area):
            return None  # an overlay lost or made ground (libgeos/geos#1344)
        return pieces[0], pieces[1]

    def line_chords(self, normal: np.ndarray, t: float) -> list[tuple[float, float, np.ndarray]]:
        """Chords of the outline on the line {x . normal = t}: (a, b, midpoint), a -> b
        oriented so that the first piece of `cut(a, b)` is the one on the -normal side."""
        lane = np.array([-normal[1], normal[0]])
        reach = float(np.abs(self.xy @ lane).max()) + 1.0
        base = normal * t
        line = LineString([base - reach * lane, base + reach * lane])
        out = []
        for g in shapely.get_parts(self.outline.intersection(line)):
            if not isinstance(g, LineString) or g.length <= _SNAP:
                continue
            xy = np.asarray(g.coords, dtype=float)
            mid = 0.5 * (xy[0] + xy[-1])
            if not self.outline.contains(Point(*mid)):
                continue  # along the boundary
            a, b = self.locate(xy[0]), self.locate(xy[-1])
            d = xy[-1] - xy[0]
            if d[1] * normal[0] - d[0] * normal[1] > 0.0:
                a, b = b, a
            out.append((a, b, mid))
        return out

    def env(self) -> vis.Environment | None:
        """The visilibity environment (outline and obstacles), or None if it rejects them."""
        if self._env is False:
            rings = [_drop_straight(self.xy)] + [_drop_straight(h) for h in self.obstacle_rings]
            # visilibity prints to stdout about rings it finds not simple: keep it from seeing
            # rings that nearly touch themselves (the chord check then does without it).
            if shapely.minimum_clearance(self.filled) < 100.0 * EPS:
                self._env = None
                return None
            env = vis.Environment(
                [vis.Polygon([vis.Point(float(x), float(y)) for x, y in r]) for r in rings]
            )
            self._env = env if env.is_valid(EPS) else None
        return self._env

    def cut_space(self, a: float) -> list[tuple[int, float, float]]:
        """Pieces (edge, t0, t1) of the outline visible from ring position a (Algorithm 7, 4).

        Edges at a are left out (a chord along them cuts nothing). Falls back to every other
        edge in full when visilibity cannot be used; `cut` checks each chord anyway.
        """
        n = self.n
        ka = int(math.floor(a))
        at_vertex = a == ka
        skip = {ka, (ka - 1) % n} if at_vertex else {ka}
        everything = [(k, 0.0, 1.0) for k in range(n) if k not in skip]
        env = self.env()
        if env is None:
            return everything
        observer = self.point(a) + _NUDGE * self._inward(a)
        if not self.filled.contains(Point(*observer)):
            return everything
        try:
            vp = vis.Visibility_Polygon(vis.Point(*map(float, observer)), env, EPS)
        except Exception:  # visilibity raises bare C++ errors on degenerate input
            return everything
        m = vp.n()
        if m < 3:
            return everything
        p = np.array([(vp[i].x(), vp[i].y()) for i in range(m)])
        q = np.roll(p, -1, axis=0)
        e = self.edges
        ee = np.maximum(self.lengths**2, LENGTH_EPS**2)
        length = np.maximum(self.lengths, LENGTH_EPS)

        def off_line(pts: np.ndarray) -> np.ndarray:
            rel = pts[:, None, :] - self.xy[None, :, :]
            return np.abs(rel[..., 0] * e[:, 1] - rel[..., 1] * e[:, 0]) / length

        on = (off_line(p) < _ON_EDGE) & (off_line(q) < _ON_EDGE)
        tp = ((p[:, None, :] - self.xy[None]) * e[None]).sum(axis=2) / ee
        tq = ((q[:, None, :] - self.xy[None]) * e[None]).sum(axis=2) / ee
        lo = np.clip(np.minimum(tp, tq), 0.0, 1.0)
        hi = np.clip(np.maximum(tp, tq), 0.0, 1.0)
        on &= (hi - lo) * self.lengths[None, :] > LENGTH_EPS
        out = []
        for i, k in zip(*np.nonzero(on), strict=True):
            if int(k) not in skip:
                out.append((int(k), float(lo[i, k]), float(hi[i, k])))
        out.sort()
        return out or everything

    def _inward(self, a: float) -> np.ndarray:
        """Unit vector into the polygon at ring position a (the angle bisector at a vertex)."""
        k = int(math.floor(a))
        e = self.edges[k] / max(self.lengths[k], LENGTH_EPS)
        if a != k:
            return np.array([-e[1], e[0]])
        prev = self.edges[(k - 1) % self.n]
        d_next, d_prev = e, -prev / max(float(np.hypot(*prev)), LENGTH_EPS)
        # The interior at a vertex of a CCW ring spans from the next edge CCW to the previous.
        phi = math.atan2(
            d_next[0] * d_prev[1] - d_next[1] * d_prev[0],
            d_next[0] * d_prev[0] + d_next[1] * d_prev[1],
        ) % (2.0 * math.pi)
        base = math.atan2(d_next[1], d_next[0]) + phi / 2.0
        return np.array([math.cos(base), math.sin(base)])


def _conserves(area: float, whole: float) -> bool:
    """Whether pieces of `area` in all make up ground of area `whole` (to rounding)."""
    return abs(area - whole) <= _CONSERVED * whole + AREA_EPS


def _drop_straight(xy: np.ndarray) -> np.ndarray:
    """The ring without straight-through vertices (visilibity's simplicity test rejects them)."""
    e_in = xy - np.roll(xy, 1, axis=0)
    e_out = np.roll(xy, -1, axis=0) - xy
    cross = e_in[:, 0] * e_out[:, 1] - e_in[:, 1] * e_out[:, 0]
    scale = np.hypot(*e_in.T) * np.hypot(*e_out.T) * ANGLE_EPS
    keep = np.abs(cross) > scale
    return xy[keep] if keep.sum() >= 3 else xy

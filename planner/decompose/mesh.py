"""Cells over shared point ids: the starts of the decomposition and their re-optimisation.

The mesh is a conforming partition of a polygon into simple cells. Cells are rings of shared
point ids so that neighbours agree exactly on their common boundary: a cut that ends inside an
edge inserts its endpoint into the cell across that edge as well. Cells never get holes: two
cells are merged only when they share one connected chain and touch nowhere else, which keeps
the union simply connected. The starts are a trapezoidal decomposition along one direction
(`_Mesh.from_trapezoids`) and Hertel-Mehlhorn over a constrained Delaunay triangulation
(`_Mesh.from_polygon`, `hertel_mehlhorn`); `reoptimise` takes each cut shared by two adjacent
cells, merges the two cells and either keeps them merged or splits them again by the best cut
from a reflex vertex (`planner.decompose.cut_space`).
"""

from __future__ import annotations

import math
import time
from collections import deque

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from planner.altitude import edges_min_altitude
from planner.decompose.cut_space import _best_cut, _Cut, _environment
from planner.decompose.rings import _GAIN, _PARALLEL, _SNAP, _ccw, _edges, _rolled, _turns
from planner.tolerance import AREA_EPS


def _points_into(d_next: np.ndarray, d_prev: np.ndarray, d: np.ndarray) -> bool:
    """Whether direction d at a vertex points into the interior, clear of both edges there.

    The interior at a vertex of a ring with the domain on its left spans from the next edge
    counter-clockwise to the previous one. Directions within _PARALLEL of an edge do not count:
    that edge already bounds the cell.
    """

    def angle(w: np.ndarray) -> float:
        return math.atan2(w[1], w[0])

    span = (angle(d_prev) - angle(d_next)) % (2.0 * math.pi)
    at = (angle(d) - angle(d_next)) % (2.0 * math.pi)
    return _PARALLEL < at < span - _PARALLEL


def _ray_target(
    xy: np.ndarray,
    a: np.ndarray,
    e: np.ndarray,
    length: np.ndarray,
    heads: np.ndarray,
    tails: np.ndarray,
    v: int,
    d: np.ndarray,
) -> tuple[str, int, float] | None:
    """First boundary point on the ray from point v along unit d, or None if there is none.

    Returns ("vertex", point id, 0.0) or ("edge", edge index, t). A vertex within _SNAP of the
    ray stops it there (so cuts never graze vertices), and a hit within _SNAP of an edge's end
    is that end.
    """
    p = xy[v]
    denom = e[:, 0] * d[1] - e[:, 1] * d[0]
    w = p - a
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[:, 0] * d[1] - w[:, 1] * d[0]) / denom
        s = (w[:, 0] * e[:, 1] - w[:, 1] * e[:, 0]) / denom
    ok = (heads != v) & (tails != v) & (np.abs(denom) > 0) & (s > _SNAP)
    ok &= (t >= 0.0) & (t <= 1.0)
    s_edge = np.where(ok, s, np.inf)
    j = int(s_edge.argmin())
    # Vertices (nearly) on the ray.
    rel = xy - p
    along = rel @ d
    side = np.abs(rel[:, 0] * d[1] - rel[:, 1] * d[0])
    on_ray = (side < _SNAP) & (along > _SNAP)
    on_ray[v] = False
    s_vert = np.where(on_ray, along, np.inf)
    k = int(s_vert.argmin())
    if not np.isfinite(s_edge[j]) and not np.isfinite(s_vert[k]):
        return None
    if s_vert[k] <= s_edge[j] + _SNAP:
        return ("vertex", k, 0.0)
    tj = float(t[j])
    if tj * length[j] < _SNAP:
        return ("vertex", int(heads[j]), 0.0)
    if (1.0 - tj) * length[j] < _SNAP:
        return ("vertex", int(tails[j]), 0.0)
    return ("edge", j, tj)


def _faces(xy: np.ndarray, half: set[tuple[int, int]]) -> list[list[int]] | None:
    """Faces to the left of the half-edges of a planar graph, or None if one is degenerate."""
    around: dict[int, list[int]] = {}
    for u, w in sorted(half | {(w, u) for u, w in half}):
        around.setdefault(u, []).append(w)
    for u, nbrs in around.items():
        nbrs.sort(key=lambda w: math.atan2(xy[w, 1] - xy[u, 1], xy[w, 0] - xy[u, 0]))
    # The next half-edge after u -> w leaves w just clockwise of w -> u.
    position = {(u, w): i for u, nbrs in around.items() for i, w in enumerate(nbrs)}
    faces = []
    seen: set[tuple[int, int]] = set()
    for start in sorted(half):
        if start in seen:
            continue
        face = []
        u, w = start
        while (u, w) not in seen:
            seen.add((u, w))
            face.append(u)
            nbrs = around[w]
            x = nbrs[(position[(w, u)] - 1) % len(nbrs)]
            u, w = w, x
            if (u, w) not in half:
                return None
        if (u, w) != start or len(set(face)) != len(face) or len(face) < 3:
            return None
        if Polygon(xy[face]).area <= AREA_EPS or not _ccw(xy[face]):
            return None
        faces.append(face)
    return faces


class _Mesh:
    """A conforming partition of a polygon into simple cells over shared point ids."""

    def __init__(self) -> None:
        self.xy: list[tuple[float, float]] = []
        self.rings: dict[int, list[int]] = {}
        self.alpha: dict[int, tuple[float, float]] = {}
        # Directed edge (a, b) -> the cell whose CCW ring runs a -> b.
        self.owner: dict[tuple[int, int], int] = {}
        self._next_cell = 0
        # Total cost added by merging cells of (nearly) equal cost, at most _GAIN.
        self.tie_slack = 0.0

    @classmethod
    def _with_points(cls, poly: Polygon) -> tuple[_Mesh, list[list[int]]]:
        """An empty mesh holding the vertices of `poly`, and its rings as point ids."""
        mesh = cls()
        index: dict[tuple[float, float], int] = {}
        rings = []
        for ring in [poly.exterior, *poly.interiors]:
            ids = []
            for x, y in np.asarray(ring.coords, dtype=float)[:-1, :2]:
                key = (float(x), float(y))
                if key not in index:
                    index[key] = len(mesh.xy)
                    mesh.xy.append(key)
                ids.append(index[key])
            rings.append(ids)
        return mesh, rings

    @classmethod
    def from_polygon(cls, poly: Polygon) -> _Mesh:
        """The constrained Delaunay triangulation of `poly`, one cell per triangle."""
        mesh, _ = cls._with_points(poly)
        index = {xy: i for i, xy in enumerate(mesh.xy)}
        pts = np.asarray(mesh.xy)
        tris = shapely.constrained_delaunay_triangles(poly)
        for tri in shapely.get_parts(tris):
            ids = []
            for x, y in np.asarray(orient(tri, 1.0).exterior.coords, dtype=float)[:-1, :2]:
                i = index.get((float(x), float(y)))
                if i is None:
                    # The triangulation adds no points; snap any rounding to the nearest vertex.
                    i = int(np.hypot(pts[:, 0] - x, pts[:, 1] - y).argmin())
                ids.append(i)
            if len(set(ids)) == 3 and tri.area > 0.0:
                mesh.add(ids)
        return mesh

    @classmethod
    def from_trapezoids(cls, poly: Polygon, theta: float) -> _Mesh | None:
        """Trapezoidal decomposition of `poly` with cuts along the lanes of direction `theta`.

        From every vertex a cut runs along +-(lane direction) to the first boundary point,
        wherever that direction points into the polygon. All cells are convex and their widths
        across `theta` sum to alpha(poly, theta). None if the cut graph comes out degenerate.
        """
        mesh, rings = cls._with_points(poly)
        xy = np.asarray(mesh.xy)
        heads = np.concatenate([r for r in rings])
        tails = np.concatenate([r[1:] + r[:1] for r in rings])
        a, e = xy[heads], xy[tails] - xy[heads]
        length = np.hypot(*e.T)
        lane = np.array([-math.sin(theta), math.cos(theta)])
        # Steiner points per boundary edge: edge index -> {t: point id}.
        steiner: dict[int, dict[float, int]] = {}
        cuts: set[tuple[int, int]] = set()
        edge_of = {(int(h), int(t)): i for i, (h, t) in enumerate(zip(heads, tails, strict=True))}
        # A vertex shared by two rings (a hole touching the boundary) sees the domain only
        # where both rings agree.
        corners: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
        for ring in rings:
            n = len(ring)
            for i, v in enumerate(ring):
                d_prev, d_next = xy[ring[i - 1]] - xy[v], xy[ring[(i + 1) % n]] - xy[v]
                corners.setdefault(v, []).append((d_next, d_prev))
        for v, spans in corners.items():
            for d in (lane, -lane):
                if not all(_points_into(d_next, d_prev, d) for d_next, d_prev in spans):
                    continue
                target = _ray_target(xy, a, e, length, heads, tails, v, d)
                if target is None:
                    return None
                kind, j, t = target
                if kind == "vertex":
                    if j != v:
                        cuts.add((min(v, j), max(v, j)))
                    continue
                slot = steiner.setdefault(j, {})
                near = [q for tq, q in slot.items() if abs(tq - t) * length[j] < _SNAP]
                if near:
                    q = near[0]
                else:
                    q = len(mesh.xy)
                    mesh.xy.append((float(a[j, 0] + t * e[j, 0]), float(a[j, 1] + t * e[j, 1])))
                    slot[t] = q
                cuts.add((min(v, q), max(v, q)))
        # Half-edges with the domain on their left: split boundary edges, both ways along cuts.
        half: set[tuple[int, int]] = set()
        for (h, t), j in edge_of.items():
            chain = [h] + [q for _, q in sorted(steiner.get(j, {}).items())] + [t]
            half.update(zip(chain[:-1], chain[1:], strict=True))
        for u, w in cuts:
            if (u, w) in half or (w, u) in half:
                continue  # a cut along the boundary is no cut
            half.add((u, w))
            half.add((w, u))
        faces = _faces(np.asarray(mesh.xy), half)
        if faces is None:
            return None
        area = 0.0
        for face in faces:
            mesh.add(face)
            area += Polygon(mesh.coords(face)).area
        if abs(area - poly.area) > AREA_EPS * len(faces):
            return None
        return mesh

    def coords(self, ring: list[int]) -> np.ndarray:
        """Coordinates of a ring of point ids, shape (n, 2)."""
        return np.array([self.xy[i] for i in ring], dtype=float)

    def add(self, ring: list[int]) -> int:
        """Add a cell with this CCW ring; returns its id."""
        cid = self._next_cell
        self._next_cell += 1
        self.rings[cid] = ring
        self.alpha[cid] = edges_min_altitude(_edges(self.coords(ring)))
        n = len(ring)
        for i in range(n):
            self.owner[(ring[i], ring[(i + 1) % n])] = cid
        return cid

    def remove(self, cid: int) -> None:
        """Remove a cell."""
        ring = self.rings.pop(cid)
        del self.alpha[cid]
        n = len(ring)
        for i in range(n):
            del self.owner[(ring[i], ring[(i + 1) % n])]

    def msa(self) -> float:
        """Sum of the cells' minimum altitudes."""
        return float(sum(a for a, _ in self.alpha.values()))

    def neighbours(self, cid: int) -> list[int]:
        """Cells sharing at least one edge with cell `cid`, sorted."""
        ring = self.rings[cid]
        n = len(ring)
        found = {self.owner.get((ring[(i + 1) % n], ring[i])) for i in range(n)}
        found.discard(None)
        return sorted(found)  # type: ignore[arg-type]

    def merged(self, a: int, b: int) -> tuple[list[int], int, int] | None:
        """Ring of cell a + cell b and the two ends of their shared chain, if simply connected."""
        ra, rb = self.rings[a], self.rings[b]
        na, nb = len(ra), len(rb)
        shared = [i for i in range(na) if self.owner.get((ra[(i + 1) % na], ra[i])) == b]
        if not shared or len(shared) >= min(na, nb):
            return None
        in_chain = set(shared)
        starts = [i for i in shared if (i - 1) % na not in in_chain]
        if len(starts) != 1:
            return None  # two separate chains: the union would enclose a hole
        s, run = starts[0], len(shared)
        p, r = ra[s], ra[(s + run) % na]
        part_a = [ra[(s + run + j) % na] for j in range(na - run + 1)]  # r ... p
        jb = rb.index(p)
        part_b = [rb[(jb + j) % nb] for j in range(nb - run + 1)]  # p ... r
        ring = part_a + part_b[1:-1]
        if len(set(ring)) != len(ring) or len(ring) < 3:
            return None  # the cells also touch at a point: the union would pinch
        return ring, p, r

    def hertel_mehlhorn(self) -> None:
        """Remove triangulation diagonals whose removal leaves a convex cell, longest first."""
        diagonals = sorted(
            {(min(a, b), max(a, b)) for a, b in self.owner if (b, a) in self.owner},
            key=lambda ab: (-math.dist(self.xy[ab[0]], self.xy[ab[1]]), ab),
        )
        for a_pt, b_pt in diagonals:
            a = self.owner.get((a_pt, b_pt))
            b = self.owner.get((b_pt, a_pt))
            if a is None or b is None:
                continue
            found = self.merged(a, b)
            if found is None:
                continue
            ring, p, r = found
            xy = self.coords(ring)
            turns = _turns(xy)
            if turns[ring.index(p)] >= 0 and turns[ring.index(r)] >= 0:
                self.remove(a)
                self.remove(b)
                self.add(ring)

    def reoptimise(self, deadline: float | None, max_steps: int, every_reflex: bool) -> None:
        """Re-optimise shared cuts until none improves, the deadline passes or steps run out.

        Pairs of cells are examined in a queue; every new cell queues its pairs again.
        """
        queue: deque[tuple[int, int]] = deque()
        queued: set[tuple[int, int]] = set()

        def push(cid: int) -> None:
            for other in self.neighbours(cid):
                pair = (min(cid, other), max(cid, other))
                if pair not in queued:
                    queued.add(pair)
                    queue.append(pair)

        for cid in sorted(self.rings):
            push(cid)
        steps = 0
        while queue and steps < max_steps:
            if deadline is not None and time.perf_counter() > deadline:
                break
            pair = queue.popleft()
            queued.discard(pair)
            if pair[0] not in self.rings or pair[1] not in self.rings:
                continue
            steps += 1
            for cid in self.improve(*pair, every_reflex):
                if cid in self.rings:
                    push(cid)

    def improve(self, a: int, b: int, every_reflex: bool) -> list[int]:
        """Merge cells a and b, then keep them merged or re-split them, if that is better.

        The new cut starts at a reflex vertex of the merged cell: one at an end of the removed
        chain, or any one with `every_reflex`. Returns the new cells (none if nothing changed).
        """
        found = self.merged(a, b)
        if found is None:
            return []
        ring, p, r = found
        xy = self.coords(ring)
        current = self.alpha[a][0] + self.alpha[b][0]
        best_cost, _ = edges_min_altitude(_edges(xy))
        merged_cost = best_cost
        best: tuple[int, _Cut] | None = None
        reflex = _turns(xy) < 0
        if every_reflex:
            ends = np.flatnonzero(reflex).tolist()
        else:
            ends = [i for i in (ring.index(p), ring.index(r)) if reflex[i]]
        if ends:
            shape = Polygon(xy)
            shapely.prepare(shape)
            env = _environment(xy)
            for i in ends:
                cut = _best_cut(_rolled(xy, i), shape, env)
                # Ties go to keeping the cells merged: fewer cells, fewer turns between them.
                if cut is not None and cut.cost < best_cost - _GAIN:
                    best_cost, best = cut.cost, (i, cut)
        # Keeping the merged cell at the same cost is also a gain: one cell (and turn-around)
        # fewer. "Same" has to allow a little: the nearly parallel edges of a projected field
        # make equal costs differ by about 1e-5 m. All such increases together stay within
        # _GAIN, so the result never costs more than the start by more than that.
        rise = max(0.0, merged_cost - current)
        merge_ties = best is None and self.tie_slack + rise <= _GAIN
        if best_cost >= current - _GAIN and not merge_ties:
            return []
        if best is None:
            self.tie_slack += rise
        self.remove(a)
        self.remove(b)
        if best is None:
            return [self.add(ring)]
        i, cut = best
        ids = ring[i:] + ring[:i]
        k = cut.k
        if cut.t == 0.0:
            left = ids[: k + 1]
            right = ids[k:] + [ids[0]]
        else:
            a_pt, b_pt = ids[k], ids[(k + 1) % len(ids)]
            x0, y0 = self.xy[a_pt]
            x1, y1 = self.xy[b_pt]
            q = len(self.xy)
            self.xy.append((x0 + cut.t * (x1 - x0), y0 + cut.t * (y1 - y0)))
            self._split_edge(b_pt, a_pt, q)
            left = ids[: k + 1] + [q]
            right = [q] + ids[k + 1 :] + [ids[0]]
        return [self.add(left), self.add(right)]

    def _split_edge(self, a_pt: int, b_pt: int, q: int) -> None:
        """Insert point q into the cell (if any) whose ring runs a_pt -> b_pt."""
        cid = self.owner.pop((a_pt, b_pt), None)
        if cid is None:
            return
        ring = self.rings[cid]
        i = next(
            j for j in range(len(ring)) if ring[j] == a_pt and ring[(j + 1) % len(ring)] == b_pt
        )
        ring.insert(i + 1, q)
        self.owner[(a_pt, q)] = cid
        self.owner[(q, b_pt)] = cid

    def polygons(self) -> list[Polygon]:
        """The cells as shapely polygons (CCW), straight-through vertices dropped."""
        out = []
        for cid in sorted(self.rings):
            xy = self.coords(self.rings[cid])
            xy = xy[_turns(xy) != 0]
            out.append(orient(Polygon(xy), 1.0))
        return out

"""What lanes must not cross: holes and keep-out areas, widened by the clearance, per frame.

Lanes never cross a hole: they are split there and stop HOLE_CLEARANCE short of it (`_Holes`,
`_HoleEdges.clip`, vectorised over many lanes); a lane running along a hole edge is moved a
fraction of a metre instead of being lost (`_clip_nudged`). Within `shared_holes` the sweeps of
one plan share the prepared holes of their field.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from planner.sweep.lanes import HOLE_CLEARANCE, MIN_PIECE, _to_frame
from planner.tolerance import AREA_EPS, LENGTH_EPS

# Offset shifts (m) tried for a lane cut by a hole, at most _NUDGE_MAX * spacing.
_NUDGES = (0.1, 0.25, 0.5, 1.0, 2.0)
_NUDGE_MAX = 0.05


class _HoleEdges:
    """The edges of the (widened) holes in a frame, for cutting vertical lanes fast."""

    def __init__(self, holes_f: BaseGeometry) -> None:
        rings = shapely.get_rings(shapely.get_parts(holes_f)) if not holes_f.is_empty else []
        segs = [np.column_stack((c[:-1], c[1:])) for c in map(shapely.get_coordinates, rings)]
        e = np.concatenate(segs) if segs else np.empty((0, 4))
        self.x1, self.y1, self.x2, self.y2 = e[:, 0], e[:, 1], e[:, 2], e[:, 3]
        # For clip: each edge's offset range and what its crossing point needs.
        self._lo, self._hi = np.minimum(self.x1, self.x2), np.maximum(self.x1, self.x2)
        dx = self.x2 - self.x1
        self._dy, self._dx = self.y2 - self.y1, np.where(dx == 0.0, 1.0, dx)

    @property
    def empty(self) -> bool:
        """No hole at all."""
        return len(self.x1) == 0

    def slopes_at(self, c: np.ndarray, t: np.ndarray) -> np.ndarray:
        """dt/ds of the hole edge crossing each line s = c nearest to t (0 if none)."""
        if self.empty or len(c) == 0:
            return np.zeros(len(c))
        cc = c[:, None]
        cross = ((self.x1 <= cc) & (cc < self.x2)) | ((self.x2 <= cc) & (cc < self.x1))
        dx = self.x2 - self.x1
        safe = np.where(dx == 0.0, 1.0, dx)
        k = (self.y2 - self.y1) / safe
        ty = self.y1 + (cc - self.x1) * k
        dist = np.where(cross, np.abs(ty - t[:, None]), np.inf)
        j = np.argmin(dist, axis=1)
        return np.where(np.isfinite(dist[np.arange(len(c)), j]), k[j], 0.0)

    def clip(
        self, c: np.ndarray, t0: np.ndarray, t1: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Lanes (c, t0..t1) minus the holes: (source index, t0, t1) of the pieces left."""
        idx = np.arange(len(c))
        if self.empty or len(c) == 0:
            return idx, t0, t1
        # Only edges within the lanes' offset range can cross one.
        near = np.flatnonzero((self._hi > c.min()) & (self._lo <= c.max()))
        if len(near) == 0:
            return idx, t0, t1
        cc = c[:, None]
        # Half-open crossing rule: a line through a vertex crosses exactly one of its edges,
        # and edges along the line do not count (even-odd inside/outside stays consistent).
        cross = (self._lo[near] <= cc) & (cc < self._hi[near])
        rows = np.flatnonzero(cross.any(axis=1))
        if len(rows) == 0:
            return idx, t0, t1
        ty = self.y1[near] + (cc[rows] - self.x1[near]) * self._dy[near] / self._dx[near]
        ty = np.sort(np.where(cross[rows], ty, np.inf), axis=1)
        if ty.shape[1] % 2:
            ty = np.column_stack((ty, np.full(len(rows), np.inf)))
        # Sorted crossings pair up into the disjoint stretches inside holes; what is left of
        # [t0, t1] are the gaps between them, clamped to the lane.
        a, b = t0[rows, None], t1[rows, None]
        h0 = np.clip(ty[:, 0::2], a, b)
        h1 = np.clip(ty[:, 1::2], a, b)
        starts = np.column_stack((a, h1))
        ends = np.column_stack((h0, b))
        keep = ends - starts > LENGTH_EPS
        r, k = np.nonzero(keep)
        plain = np.ones(len(c), dtype=bool)
        plain[rows] = False
        src = np.concatenate((idx[plain], rows[r]))
        n0 = np.concatenate((t0[plain], starts[r, k]))
        n1 = np.concatenate((t1[plain], ends[r, k]))
        order = np.lexsort((n0, src))
        return src[order], n0[order], n1[order]


class _Holes:
    """What lanes must not cross (holes, keep-out areas) widened by the clearance, per frame."""

    def __init__(self, field: Polygon, keep_out: BaseGeometry | None = None) -> None:
        areas = [Polygon(r) for r in field.interiors]
        if keep_out is not None and not keep_out.is_empty:
            areas += [g for g in shapely.get_parts(keep_out) if g.area > AREA_EPS]
        self.geom: BaseGeometry = (
            shapely.union_all(shapely.buffer(areas, HOLE_CLEARANCE, join_style="mitre"))
            if areas
            else Polygon()
        )
        self._edges: dict[float, _HoleEdges] = {}

    def edges(self, frame: float) -> _HoleEdges:
        """The hole edges in the frame of direction `frame` (computed once per frame)."""
        if frame not in self._edges:
            geom_f = _to_frame(self.geom, frame) if not self.geom.is_empty else self.geom
            self._edges[frame] = _HoleEdges(geom_f)
        return self._edges[frame]


# Within `shared_holes`: the `_Holes` of each (field, keep-out) swept so far. A layout sweeps
# one field many times (every direction, every finalist), each of which would widen the holes
# again and turn them to the same frames.
_holes_cache: ContextVar[dict[tuple[bytes, bytes | None], _Holes] | None] = ContextVar(
    "swathwing_holes", default=None
)


@contextmanager
def shared_holes() -> Iterator[None]:
    """Sweeps inside this block share the prepared holes of their field (one plan's block:
    the same geometries give the same `_Holes`, so sharing changes no lane)."""
    token = _holes_cache.set({}) if _holes_cache.get() is None else None
    try:
        yield
    finally:
        if token is not None:
            _holes_cache.reset(token)


def _holes_of(field: Polygon, keep_out: BaseGeometry | None = None) -> _Holes:
    """`_Holes(field, keep_out)`, inside `shared_holes` the one made for the same geometries."""
    cache = _holes_cache.get()
    if cache is None:
        return _Holes(field, keep_out)
    key = (field.wkb, None if keep_out is None else keep_out.wkb)
    if key not in cache:
        cache[key] = _Holes(field, keep_out)
    return cache[key]


def _clip_nudged(
    c: np.ndarray, t0: np.ndarray, t1: np.ndarray, edges: _HoleEdges, spacing: float, nudge: bool
) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Offsets, moved a little where that keeps much more of a lane off the holes, and the
    lanes at those offsets minus the holes (edges.clip).

    A lane running along a hole edge (common with rectilinear fields) loses its whole length
    to the hole; a shift of a fraction of a metre keeps it at the price of a thin gap.
    Returns `c` itself if no lane moves (or not `nudge`).
    """
    clipped = edges.clip(c, t0, t1)
    if not nudge or edges.empty or len(c) == 0:
        return c, clipped
    src, a, b = clipped
    whole = np.bincount(src, weights=b - a, minlength=len(c))
    hit = np.flatnonzero(whole < (t1 - t0) - LENGTH_EPS)
    if len(hit) == 0:
        return c, clipped
    shifts = np.array([0.0] + [x for n in _NUDGES if n <= _NUDGE_MAX * spacing for x in (n, -n)])
    m = len(hit)
    # All shifts of all cut lanes in one batch: row r * m + i is lane hit[i] shifted by r.
    bsrc, ba, bb = edges.clip(
        (c[hit][None, :] + shifts[:, None]).ravel(),
        np.tile(t0[hit], len(shifts)),
        np.tile(t1[hit], len(shifts)),
    )
    piece = bb - ba
    useful = np.where(piece >= MIN_PIECE, piece, 0.0)
    kept = np.bincount(bsrc, weights=useful, minlength=m * len(shifts)).reshape(len(shifts), m)
    # Imaged area kept against the gap the shift opens beside the lane; ties keep the order
    # of `shifts` (no shift first, then the smallest).
    score = spacing * kept - np.abs(shifts)[:, None] * (t1[hit] - t0[hit])[None, :]
    score = np.round(score / AREA_EPS) * AREA_EPS
    best = np.argmax(score, axis=0)
    if not best.any():
        return c, clipped
    out = c.copy()
    out[hit] = c[hit] + shifts[best]
    # The moved lanes' pieces are already in the batch, in the row of their shift.
    moved = best != 0
    plain = ~np.isin(src, hit[moved])
    chosen = np.isin(bsrc, (best * m + np.arange(m))[moved])
    src2 = np.concatenate((src[plain], hit[bsrc[chosen] % m]))
    a2 = np.concatenate((a[plain], ba[chosen]))
    b2 = np.concatenate((b[plain], bb[chosen]))
    order = np.lexsort((a2, src2))
    return out, (src2[order], a2[order], b2[order])

"""What a flight imaged, in local metres (../shared/px4-facts.md, "Flying in wind").

- *photos*: the logged photo positions; consecutive photos no more than 1.6 trigger distances
  apart form a run, each run is extended by half the trigger distance at both ends and
  buffered by half the strip width with flat ends;
- *track*: the path flown while a camera-on item was in force, buffered the same way.

Both are counted over the area to image (the field without its holes and no-fly zones), with
strips as wide as the lane spacing or wider (1.1 x: a tolerance that closes the seams where
adjacent strips only just touch).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import shapely
from shapely.geometry import LineString, MultiLineString, Polygon
from shapely.geometry.base import BaseGeometry

from planner.tolerance import LENGTH_EPS

RUN_GAP = 1.6
"""Photos at most this many trigger distances apart belong to one run."""
GAP_MIN_M2 = 1.0
"""Gaps smaller than this (slivers of the overlay) are not reported."""


def photo_runs(xy: np.ndarray, trigger_m: float, gap: float = RUN_GAP) -> list[np.ndarray]:
    """Photos (n, 2), in the order taken, split into runs where consecutive photos are more
    than `gap` trigger distances apart."""
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    if not len(pts):
        return []
    step = np.hypot(*np.diff(pts, axis=0).T)
    cuts = np.flatnonzero(step > gap * trigger_m) + 1
    return np.split(pts, cuts)


def _extend(run: np.ndarray, heading: float | None, by: float) -> np.ndarray:
    """The run's polyline lengthened by `by` at both ends (a lone photo: along `heading`)."""
    if len(run) == 1:
        if heading is None:
            return np.vstack((run, run + [by, 0.0]))  # a lone photo without a heading: any way
        d = np.array([np.cos(heading), np.sin(heading)])
        return np.vstack((run[0] - by * d, run[0] + by * d))
    pts = run[np.concatenate(([True], np.hypot(*np.diff(run, axis=0).T) > LENGTH_EPS))]
    if len(pts) == 1:
        return _extend(pts, heading, by)
    d0 = (pts[1] - pts[0]) / np.hypot(*(pts[1] - pts[0]))
    d1 = (pts[-1] - pts[-2]) / np.hypot(*(pts[-1] - pts[-2]))
    return np.vstack((pts[0] - by * d0, pts, pts[-1] + by * d1))


def photo_lines(
    xy: np.ndarray, trigger_m: float, headings: Sequence[float] | None = None
) -> list[LineString]:
    """The photos' runs as lines, each lengthened by half a trigger distance at both ends.

    `headings` (radians CCW from east, one per photo) orient a run of one photo; without them
    it lies east-west.
    """
    out, k = [], 0
    for run in photo_runs(xy, trigger_m):
        h = None if headings is None else float(headings[k])
        out.append(LineString(_extend(run, h, trigger_m / 2.0)))
        k += len(run)
    return out


def footprint(lines: Sequence[LineString], strip_m: float) -> BaseGeometry:
    """The ground the lines image with a strip `strip_m` wide (flat ends), as one geometry."""
    parts = [ln.buffer(strip_m / 2.0, cap_style="flat") for ln in lines if ln.length > 0]
    if not parts:
        return Polygon()
    # snap-rounded: GEOS 3.14.1's floating overlay can return a wrong union (libgeos/geos#1344)
    return shapely.union_all(parts, grid_size=LENGTH_EPS)


def imaged_fraction(imaged: BaseGeometry, area: BaseGeometry) -> float:
    """The part of `area` that `imaged` covers (0..1)."""
    if area.area <= 0:
        return 1.0
    return float(shapely.intersection(imaged, area, grid_size=LENGTH_EPS).area / area.area)


def gaps(area: BaseGeometry, imaged: BaseGeometry, min_m2: float = GAP_MIN_M2) -> list[Polygon]:
    """The parts of `area` left unimaged, largest first (slivers under `min_m2` left out)."""
    rest = shapely.difference(area, imaged, grid_size=LENGTH_EPS)
    polys = [g for g in shapely.get_parts(rest) if isinstance(g, Polygon) and g.area >= min_m2]
    return sorted(polys, key=lambda p: -p.area)


def cross_track(
    points: np.ndarray, legs: Sequence[LineString], extend_m: float = 50.0
) -> np.ndarray:
    """Distance of each point (n, 2) to the nearest planned imaging leg, each leg's line
    lengthened by `extend_m` at both ends (so that a camera switched on a little early or off
    a little late is measured across the leg, not to its end point)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if not len(pts) or not legs:
        return np.empty(0)
    long_legs = []
    for leg in legs:
        a, b = np.asarray(leg.coords[0]), np.asarray(leg.coords[-1])
        d = (b - a) / max(np.hypot(*(b - a)), LENGTH_EPS)
        long_legs.append(LineString([a - extend_m * d, b + extend_m * d]))
    target = MultiLineString(long_legs)
    return shapely.distance(shapely.points(pts), target)


def path_length(xy: np.ndarray) -> float:
    """Length of a polyline (n, 2)."""
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    return float(np.hypot(*np.diff(pts, axis=0).T).sum()) if len(pts) > 1 else 0.0


def headings(xy: np.ndarray) -> np.ndarray:
    """Direction of travel at each point of a track (n, 2), radians CCW from east."""
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    if len(pts) < 2:
        return np.zeros(len(pts))
    d = np.asarray(np.gradient(pts, axis=0))
    return np.arctan2(d[:, 1], d[:, 0])


def split_by_time(
    t: np.ndarray, xy: np.ndarray, intervals: Sequence[tuple[float, float]]
) -> list[LineString]:
    """The pieces of a track (times t, points xy) flown within the time intervals."""
    out = []
    for t0, t1 in intervals:
        k = (t >= t0) & (t <= t1)
        pts = xy[k]
        # the track's ends at the interval's bounds (interpolated): no piece is cut short
        ends = [np.array([np.interp(s, t, xy[:, 0]), np.interp(s, t, xy[:, 1])]) for s in (t0, t1)]
        piece = np.vstack((ends[0], pts, ends[1]))
        if len(piece) >= 2 and path_length(piece) > LENGTH_EPS:
            out.append(LineString(piece))
    return out


def points_in(t: np.ndarray, intervals: Sequence[tuple[float, float]]) -> np.ndarray:
    """Which of the times fall within any of the intervals."""
    mask = np.zeros(len(t), dtype=bool)
    for t0, t1 in intervals:
        mask |= (t >= t0) & (t <= t1)
    return mask


def transects(legs: Sequence[LineString], tol_m: float = 0.5) -> list[LineString]:
    """Imaging legs joined into transects: a leg that starts where the previous one ends and
    goes on in its direction (within `tol_m` across, over its length) extends it."""
    out: list[np.ndarray] = []
    for leg in legs:
        a, b = np.asarray(leg.coords[0], dtype=float), np.asarray(leg.coords[-1], dtype=float)
        if out:
            p, q = out[-1]
            d = (q - p) / max(float(np.hypot(*(q - p))), LENGTH_EPS)
            across = abs(float(d[0] * (b - p)[1] - d[1] * (b - p)[0]))
            if np.hypot(*(a - q)) <= tol_m and across <= tol_m and float(d @ (b - q)) > 0:
                out[-1] = np.vstack((p, b))
                continue
        out.append(np.vstack((a, b)))
    return [LineString(seg) for seg in out]


def transect_errors(
    t: np.ndarray,
    xy: np.ndarray,
    lines: Sequence[LineString],
    first_m: float = 1.0,
    corridor_m: float = 15.0,
) -> list[dict[str, float] | None]:
    """Cross-track error of a track (times t, points xy) on each straight transect: signed
    (left of the direction of flight positive) at `first_m` metres in (`xte_first_m`), and its
    largest magnitude (`xte_max_m`) and RMS (`xte_rms_m`) from there to the transect's end.

    A transect is flown where the track runs along it within `corridor_m` of its line, between
    its two ends (the longest such stretch in time); None for a transect never flown so.
    """
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    tt = np.asarray(t, dtype=float)
    out: list[dict[str, float] | None] = []
    for line in lines:
        a, b = np.asarray(line.coords[0], dtype=float), np.asarray(line.coords[-1], dtype=float)
        length = float(np.hypot(*(b - a)))
        d = (b - a) / max(length, LENGTH_EPS)
        s = (pts - a) @ d
        c = (pts - a) @ np.array([-d[1], d[0]])
        # from a little before the start: a track logged at a few Hz has a point before it
        k = np.flatnonzero(
            (s >= -corridor_m) & (s <= length + corridor_m) & (np.abs(c) <= corridor_m)
        )
        if not len(k):
            out.append(None)
            continue
        runs = np.split(k, np.flatnonzero(np.diff(k) > 1) + 1)
        run = max(runs, key=lambda r: tt[r[-1]] - tt[r[0]])
        sr, cr = np.maximum.accumulate(s[run]), c[run]
        if sr[0] > first_m or sr[-1] < length:
            # not flown from end to end in its direction
            out.append(None)
            continue
        on = (sr > first_m) & (sr <= length)
        first = float(np.interp(first_m, sr, cr))
        leg = np.concatenate(([first], cr[on]))
        out.append(
            {
                "length_m": round(length, 1),
                "t_first_s": float(np.interp(first_m, sr, tt[run])),
                "xte_first_m": round(first, 3),
                "xte_max_m": round(float(np.abs(leg).max()), 3),
                "xte_rms_m": round(float(np.sqrt(np.mean(leg**2))), 3),
            }
        )
    return out


def photo_ends(
    photos: np.ndarray,
    legs: Sequence[LineString],
    half_width: float,
    headings: np.ndarray | None = None,
) -> np.ndarray:
    """Per planned imaging leg, how far its first photo lies after the leg's start and its
    last photo before the leg's end (m, along the leg; negative: before the start, past the
    end), counting the photos nearer to this leg than to any other and within `half_width`
    of its line (rows of NaN for a leg without one): (k, 2). With the `headings` the photos
    were taken on (radians), a photo only counts for legs flown within 45 degrees of it (not
    for a crossing leg's end)."""
    pts = np.asarray(photos, dtype=float).reshape(-1, 2)
    out = np.full((len(legs), 2), np.nan)
    if not len(pts) or not len(legs):
        return out
    dist = shapely.distance(shapely.points(pts)[:, None], np.asarray(legs, dtype=object)[None, :])
    if headings is not None:
        ends = [(np.asarray(g.coords[0]), np.asarray(g.coords[-1])) for g in legs]
        leg_h = np.array([math.atan2(b[1] - a[1], b[0] - a[0]) for a, b in ends])
        turn = np.abs((np.asarray(headings)[:, None] - leg_h[None, :] + math.pi) % (2 * math.pi))
        dist = np.where(np.abs(turn - math.pi) <= math.pi / 4, dist, np.inf)
    nearest = np.argmin(dist, axis=1)
    usable = np.isfinite(dist[np.arange(len(pts)), nearest])
    for k, leg in enumerate(legs):
        a, b = np.asarray(leg.coords[0]), np.asarray(leg.coords[-1])
        length = float(np.hypot(*(b - a)))
        if length <= LENGTH_EPS:
            continue
        u = (b - a) / length
        own = pts[(nearest == k) & usable]
        along = (own - a) @ u
        near = np.abs((own - a) @ np.array([-u[1], u[0]])) <= half_width
        if np.any(near):
            out[k] = (float(along[near].min()), float(length - along[near].max()))
    return out

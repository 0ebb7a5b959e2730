"""Dubins paths: shortest curvature-bounded paths between poses, vectorised over many pairs.

Derived from the turning-circle geometry. A pose (x, y, h) has a left circle centred at
(x - R sin h, y + R cos h) and a right circle at (x + R sin h, y - R cos h). A shortest path
is one of six words: CSC (LSL, RSR, LSR, RSL), an arc on a start circle, a common tangent and
an arc on an end circle, or CCC (RLR, LRL), two arcs joined by a third circle touching both.
A CCC word has two middle circles (one on each side of the line of centres), so there are
eight candidates; `dubins_paths` offers all of them. The vectorised kernel skips the two whose
middle arc is shorter than pi, which are never shorter than the rest (Dubins 1957).

Arc sweeps are wrapped to [0, 2 pi): an arc of a full turn can always be dropped, so sweeps
that round to 2 pi count as 0. `_kernel` (numpy, many pairs) and `_solve` (plain floats, one
pair) are twins: the same formulas, word order and tolerances.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from functools import partial
from typing import NamedTuple

import numpy as np

from planner.path import Arc, Pose, Segment, Straight
from planner.tolerance import ANGLE_EPS, EPS, LENGTH_EPS

_TWO_PI = 2.0 * math.pi
_HALF_PI = 0.5 * math.pi

# Candidate words in a fixed order: ties resolve to the first, so results are deterministic.
# A CCC word's sign says on which side of the line of centres its middle circle lies.
_WORDS = ("LSL", "RSR", "LSR", "RSL", "LRL+", "LRL-", "RLR+", "RLR-")

# Pairs per tile of the matrix: 32k float64 = 256 kB per temporary, so a tile's temporaries stay
# in cache (measured ~2x faster than 1M-pair tiles) and memory is the output array alone.
_CHUNK_PAIRS = 1 << 15

_INV_TWO_PI = 1.0 / _TWO_PI


def _wrap(t: np.ndarray) -> np.ndarray:
    """In place: t - 2 pi floor(t / 2 pi), in [0, 2 pi).

    Callers add ANGLE_EPS to the angle first, so a sweep that rounds to a full turn (a tiny
    negative number) wraps to ~0 instead of 2 pi; the shift is taken off the total at the end.
    floor is used because np.mod is several times slower.
    """
    k = np.multiply(t, _INV_TWO_PI)
    np.floor(k, out=k)
    k *= _TWO_PI
    t -= k
    return t


def _poses(q: np.ndarray, radius: float) -> tuple[np.ndarray, ...]:
    """Per-pose terms of the kernel: the heading, shifted headings, circle centres.

    Returns (h, h - eps, h + eps, h - pi/2 - eps, h + pi/2 + eps, lx, ly, rx, ry) where
    (lx, ly) and (rx, ry) are the centres of the left and right turning circles.
    """
    x, y, h = q[..., 0], q[..., 1], q[..., 2]
    rs, rc = radius * np.sin(h), radius * np.cos(h)
    e = ANGLE_EPS
    return (h, h - e, h + e, h - (_HALF_PI + e), h + (_HALF_PI + e), x - rs, y + rc, x + rs, y - rc)


def _kernel(
    p0: tuple[np.ndarray, ...],
    p1: tuple[np.ndarray, ...],
    radius: float,
    record: dict | None = None,
) -> np.ndarray:
    """Shortest Dubins length for pose terms p0, p1 (see `_poses`), arrays broadcast together.

    With `record` a dict, also stores the winning word ("word", index into _WORDS) and its
    angles: "a" the heading of the straight (CSC) or a01 (CCC), "b" a12 (CCC only).
    """
    h0, h0m, h0p, h0lm, h0lp, l0x, l0y, r0x, r0y = p0
    h1, h1m, h1p, h1lm, h1lp, l1x, l1y, r1x, r1y = p1
    r = radius
    four_r = 4.0 * r
    shape = np.broadcast_shapes(np.shape(l0x), np.shape(l1x))
    best = np.full(shape, np.inf)
    if record is not None:
        record.update(word=np.zeros(shape, np.int8), a=np.zeros(shape), b=np.zeros(shape))

    def keep(length: np.ndarray, word: int, a: np.ndarray, b: np.ndarray | None = None) -> None:
        if record is not None:
            better = length < best
            record["word"][better] = word
            record["a"][better] = np.broadcast_to(a, shape)[better]
            if b is not None:
                record["b"][better] = np.broadcast_to(b, shape)[better]
        np.minimum(best, length, out=best)

    # Same-side circles: outer tangent (LSL, RSR) and the CCC words that share those centres.
    for k in (0, 1):
        ax, ay, bx, by = (l0x, l0y, l1x, l1y) if k == 0 else (r0x, r0y, r1x, r1y)
        dx = bx - ax
        dy = by - ay
        phi = np.arctan2(dy, dx)
        dx *= dx
        dy *= dy
        dx += dy
        # Circles closer than LENGTH_EPS are one: their tangent is a zero straight whose
        # direction is rounding noise, which would turn a zero sweep into a full circle.
        small = dx < LENGTH_EPS * LENGTH_EPS
        dist = np.sqrt(dx, out=dx)
        if small.any():
            phi[small] = np.broadcast_to(h0, shape)[small]
        if k == 0:
            t1, t2 = _wrap(phi - h0m), _wrap(h1p - phi)
        else:
            t1, t2 = _wrap(h0p - phi), _wrap(phi - h1m)
        t1 += t2
        t1 *= r
        t1 += dist
        keep(t1, k, phi)

        # CCC needs the middle circle 2R from both ends. The middle arc of an optimal CCC path
        # is longer than pi (Dubins 1957), so only that middle circle is tried here: LRL+ and
        # RLR- of `_solve`. Where poses are spread out few pairs qualify: compute those only.
        ok = dist <= four_r
        n_ok = int(np.count_nonzero(ok))
        if n_ok == 0:
            continue
        e0, e1 = (h0lm, h1lp) if k == 0 else (h0lp, h1lm)
        dense = record is not None or 2 * n_ok > ok.size
        if not dense:
            phi, dist = phi[ok], dist[ok]
            e0, e1 = np.broadcast_to(e0, shape)[ok], np.broadcast_to(e1, shape)[ok]
        g = np.arccos(np.minimum(dist * (1.0 / four_r), 1.0))
        if k == 0:  # left; right with sweep pi + 2g; left
            t1, t2 = _wrap(phi + g - e0), _wrap(e1 - phi + g)
        else:  # right; left with sweep pi + 2g; right
            t1, t2 = _wrap(e0 - phi + g), _wrap(phi + g - e1)
        t1 += t2
        g *= 2.0
        t1 += g
        t1 += math.pi
        t1 *= r
        if dense:
            t1[~ok] = np.inf
            g *= 0.5
            if k == 0:
                keep(t1, 4, phi + g, phi - g)
            else:
                keep(t1, 7, phi - g, phi + g)
        else:
            sub = best[ok]
            best[ok] = np.minimum(sub, t1, out=sub)

    # Opposite-side circles: inner tangents (LSR, RSL), need the circles 2R apart.
    touch2 = (2.0 * r - EPS) ** 2
    for k in (2, 3):
        ax, ay, bx, by = (l0x, l0y, r1x, r1y) if k == 2 else (r0x, r0y, l1x, l1y)
        dx = bx - ax
        dy = by - ay
        phi = np.arctan2(dy, dx)
        dx *= dx
        dy *= dy
        dx += dy
        # Circles that touch to within EPS (rounding) still give a tangent of length 0.
        bad = dx < touch2
        dx -= 4.0 * r * r
        np.maximum(dx, 0.0, out=dx)
        s = np.sqrt(dx, out=dx)
        # The centre line is the straight plus 2R across it: psi is phi turned by atan2(2R, s).
        beta = np.arctan2(2.0 * r, s)
        if k == 2:
            psi = np.add(phi, beta, out=phi)
            t1, t2 = _wrap(psi - h0m), _wrap(psi - h1m)
        else:
            psi = np.subtract(phi, beta, out=phi)
            t1, t2 = _wrap(h0p - psi), _wrap(h1p - psi)
        t1 += t2
        t1 *= r
        t1 += s
        t1[bad] = np.inf
        keep(t1, k, psi)

    # Every candidate has exactly two eps-shifted wrapped sweeps: take the shift off.
    best -= 2.0 * ANGLE_EPS * r
    return np.maximum(best, 0.0, out=best)


def _check(q: np.ndarray, name: str) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3) of (x, y, heading), got {q.shape}")
    return q


def _check_radius(radius: float) -> float:
    radius = float(radius)
    if not radius > 0.0 or not math.isfinite(radius):
        raise ValueError(f"turn radius must be a positive finite number of metres, got {radius}")
    return radius


def dubins_lengths(
    q0: np.ndarray, q1: np.ndarray, radius: float, workers: int | None = None
) -> np.ndarray:
    """Shortest Dubins path lengths from every pose in q0 (N, 3) to every pose in q1 (M, 3)."""
    q0, q1 = _check(q0, "q0"), _check(q1, "q1")
    radius = _check_radius(radius)
    n, m = len(q0), len(q1)
    out = np.empty((n, m))
    if n == 0 or m == 0:
        return out
    p0 = _poses(q0, radius)
    p1 = _poses(q1, radius)
    rows = max(1, _CHUNK_PAIRS // m)
    cols = min(m, _CHUNK_PAIRS)
    tiles = [(i, j) for i in range(0, n, rows) for j in range(0, m, cols)]

    def work(tile: tuple[int, int]) -> None:
        si, sj = slice(tile[0], tile[0] + rows), slice(tile[1], tile[1] + cols)
        a = tuple(v[si, None] for v in p0)
        b = tuple(v[None, sj] for v in p1)
        out[si, sj] = _kernel(a, b, radius)

    if workers is None:
        workers = min(len(tiles), os.cpu_count() or 1, 8)
    if workers <= 1:
        for tile in tiles:
            work(tile)
    else:
        # numpy ufuncs release the GIL, so threads over disjoint tiles scale with cores.
        with ThreadPoolExecutor(max_workers=workers) as pool:
            list(pool.map(work, tiles))
    return out


def dubins_pair_lengths(q0: np.ndarray, q1: np.ndarray, radius: float) -> np.ndarray:
    """Shortest Dubins path lengths from q0[k] to q1[k], both (K, 3); returns (K,)."""
    q0, q1 = _check(q0, "q0"), _check(q1, "q1")
    radius = _check_radius(radius)
    if len(q0) != len(q1):
        raise ValueError(f"q0 and q1 must have the same length, got {len(q0)} and {len(q1)}")
    out = np.empty(len(q0))
    for start in range(0, len(q0), _CHUNK_PAIRS):
        sl = slice(start, start + _CHUNK_PAIRS)
        out[sl] = _kernel(_poses(q0[sl], radius), _poses(q1[sl], radius), radius)
    return out


class PairParts(NamedTuple):
    """The pieces of the shortest paths of K pairs, for checks that need no sampling.

    `first_left` / `last_left`: the first / last arc turns left. Sweeps are >= 0. For CSC
    words `straight` holds the tangent points (K, 2, 2) and `middle` is nan; for CCC words
    `middle` is the centre (K, 2) of the middle circle and `straight` is nan.
    """

    length: np.ndarray
    first_left: np.ndarray
    first_sweep: np.ndarray
    last_left: np.ndarray
    last_sweep: np.ndarray
    straight: np.ndarray
    middle: np.ndarray


def dubins_pair_parts(q0: np.ndarray, q1: np.ndarray, radius: float) -> PairParts:
    """Arc sweeps, tangent points and middle circles of the shortest paths q0[k] -> q1[k]."""
    q0, q1 = _check(q0, "q0"), _check(q1, "q1")
    radius = r = _check_radius(radius)
    if len(q0) != len(q1):
        raise ValueError(f"q0 and q1 must have the same length, got {len(q0)} and {len(q1)}")
    rec: dict = {}
    length = _kernel(_poses(q0, r), _poses(q1, r), r, rec)
    word, a, b = rec["word"], rec["a"], rec["b"]
    h0, h1 = q0[:, 2], q1[:, 2]
    first_left = np.isin(word, (0, 2, 4))
    last_left = np.isin(word, (0, 3, 4))
    csc = word < 4

    def sweep(x: np.ndarray) -> np.ndarray:
        return np.maximum(np.mod(x + ANGLE_EPS, _TWO_PI) - ANGLE_EPS, 0.0)

    # CSC: both arcs meet the straight at heading a; CCC: contact points at polar a and b.
    into = np.where(csc, a, np.where(first_left, a + _HALF_PI, a - _HALF_PI))
    outof = np.where(csc, a, np.where(last_left, b - _HALF_PI, b + _HALF_PI))
    first_sweep = sweep(np.where(first_left, into - h0, h0 - into))
    last_sweep = sweep(np.where(last_left, h1 - outof, outof - h1))

    def centre(q: np.ndarray, left: np.ndarray) -> np.ndarray:
        side = np.where(left, 1.0, -1.0)
        return np.column_stack(
            (q[:, 0] - side * r * np.sin(q[:, 2]), q[:, 1] + side * r * np.cos(q[:, 2]))
        )

    c0, c1 = centre(q0, first_left), centre(q1, last_left)
    # A tangent point sits at R from the centre, to the right of travel on a left circle.
    normal = np.column_stack((np.sin(a), -np.cos(a)))
    t0 = c0 + np.where(first_left, r, -r)[:, None] * normal
    t1 = c1 + np.where(last_left, r, -r)[:, None] * normal
    straight = np.where(csc[:, None, None], np.stack((t0, t1), axis=1), np.nan)
    middle = c0 + 2.0 * r * np.column_stack((np.cos(a), np.sin(a)))
    middle[csc] = np.nan
    return PairParts(length, first_left, first_sweep, last_left, last_sweep, straight, middle)


def _build(word: int, q0: Pose, q1: Pose, radius: float, aux) -> tuple[Segment, ...]:
    """Segments of candidate `word` with its `aux` values from `_solve`."""
    r = radius
    x0, y0, h0 = (float(v) for v in q0)
    x1, y1, h1 = (float(v) for v in q1)
    left0 = (x0 - r * math.sin(h0), y0 + r * math.cos(h0))
    right0 = (x0 + r * math.sin(h0), y0 - r * math.cos(h0))
    left1 = (x1 - r * math.sin(h1), y1 + r * math.cos(h1))
    right1 = (x1 + r * math.sin(h1), y1 - r * math.cos(h1))

    def wrap(a: float) -> float:
        return max(0.0, (a + ANGLE_EPS) % _TWO_PI - ANGLE_EPS)

    # A left arc has its start point at polar angle heading - pi/2, a right arc at heading + pi/2.
    def left(c: tuple[float, float], h_in: float, sweep: float) -> Arc:
        return Arc(c, r, h_in - _HALF_PI, sweep)

    def right(c: tuple[float, float], h_in: float, sweep: float) -> Arc:
        return Arc(c, r, h_in + _HALF_PI, -sweep)

    name = _WORDS[word]
    if name[1] == "S":
        psi, s = aux
        first = (
            left(left0, h0, wrap(psi - h0)) if name[0] == "L" else right(right0, h0, wrap(h0 - psi))
        )
        last = (
            left(left1, psi, wrap(h1 - psi))
            if name[2] == "L"
            else right(right1, psi, wrap(psi - h1))
        )
        # Tiny end arcs are dropped and the straight runs on to the pose instead, so that the
        # path stays continuous and keeps its length (the chord of such an arc is its length).
        keep_first, keep_last = first.length >= LENGTH_EPS, last.length >= LENGTH_EPS
        straight = Straight(
            first.end if keep_first else (x0, y0), last.start if keep_last else (x1, y1)
        )
        pieces: list[Segment] = [first] if keep_first else []
        # Decided on the formula's straight length, as the kernel counted it: below
        # LENGTH_EPS its direction may be noise (coincident circles fly it along h0).
        pieces += [straight] if s >= LENGTH_EPS else []
        return tuple(pieces + ([last] if keep_last else []))
    else:
        a01, a12, mid = (float(v) for v in aux)
        c0 = left0 if name[0] == "L" else right0
        c2 = left1 if name[0] == "L" else right1
        cm = (c0[0] + 2.0 * r * math.cos(a01), c0[1] + 2.0 * r * math.sin(a01))
        if name[0] == "L":
            first = left(c0, h0, wrap(a01 + _HALF_PI - h0))
            middle = right(cm, a01 + _HALF_PI, mid)
            last = left(c2, a12 - _HALF_PI, wrap(h1 - a12 + _HALF_PI))
        else:
            first = right(c0, h0, wrap(h0 - a01 + _HALF_PI))
            middle = left(cm, a01 - _HALF_PI, mid)
            last = right(c2, a12 + _HALF_PI, wrap(a12 + _HALF_PI - h1))
        pieces = [first, middle, last]
    return tuple(p for p in pieces if p.length >= LENGTH_EPS)


def _solve(q0: Pose, q1: Pose, radius: float) -> list[tuple[float, int, object]]:
    """All valid candidates (length, word, aux) for one pair, shortest first.

    `aux` is (heading of the straight, its length) for CSC words, and for CCC words the polar
    angles (a01, a12) of the two contact points seen from the first and the middle circle and
    the middle sweep. Plain floats: numpy on one pair costs ~20x more, and detours solve many
    single pairs.
    """
    r = radius
    x0, y0, h0 = (float(v) for v in q0)
    x1, y1, h1 = (float(v) for v in q1)
    s0, c0, s1, c1 = math.sin(h0), math.cos(h0), math.sin(h1), math.cos(h1)
    left0, right0 = (x0 - r * s0, y0 + r * c0), (x0 + r * s0, y0 - r * c0)
    left1, right1 = (x1 - r * s1, y1 + r * c1), (x1 + r * s1, y1 - r * c1)
    e = ANGLE_EPS

    def w(a: float) -> float:
        return (a + e) % _TWO_PI - e

    found: list[tuple[float, int, object]] = []
    for k, (a, b) in enumerate(((left0, left1), (right0, right1))):
        dx, dy = b[0] - a[0], b[1] - a[1]
        d2 = dx * dx + dy * dy
        dist = math.sqrt(d2)
        phi = math.atan2(dy, dx) if d2 >= LENGTH_EPS * LENGTH_EPS else h0
        if k == 0:
            found.append((dist + r * (w(phi - h0) + w(h1 - phi)), 0, (phi, dist)))
        else:
            found.append((dist + r * (w(h0 - phi) + w(phi - h1)), 1, (phi, dist)))
        if dist <= 4.0 * r:
            g = math.acos(min(dist * (1.0 / (4.0 * r)), 1.0))
            for j, sg in enumerate((g, -g)):
                a01, a12 = phi + sg, phi - sg
                if k == 0:
                    mid = math.pi + 2.0 * sg
                    length = w(a01 + _HALF_PI - h0) + mid + w(h1 - a12 + _HALF_PI)
                else:
                    mid = math.pi - 2.0 * sg
                    length = w(h0 - a01 + _HALF_PI) + mid + w(a12 + _HALF_PI - h1)
                found.append((r * length, 4 + 2 * k + j, (a01, a12, mid)))
    for idx, (a, b) in ((2, (left0, right1)), (3, (right0, left1))):
        dx, dy = b[0] - a[0], b[1] - a[1]
        d2 = dx * dx + dy * dy
        if d2 < (2.0 * r - EPS) ** 2:
            continue
        s = math.sqrt(max(d2 - 4.0 * r * r, 0.0))
        phi = math.atan2(dy, dx)
        if idx == 2:
            psi = phi + math.atan2(2.0 * r, s)
            found.append((s + r * (w(psi - h0) + w(psi - h1)), 2, (psi, s)))
        else:
            psi = phi - math.atan2(2.0 * r, s)
            found.append((s + r * (w(h0 - psi) + w(h1 - psi)), 3, (psi, s)))
    found = [(max(length, 0.0), word, aux) for length, word, aux in found]
    found.sort(key=lambda c: (c[0], c[1]))
    return found


def dubins_path(q0: Pose, q1: Pose, radius: float) -> tuple[Segment, ...]:
    """The shortest Dubins path from pose q0 to pose q1 as Arc/Straight segments."""
    radius = _check_radius(radius)
    length, word, aux = _solve(q0, q1, radius)[0]
    return _build(word, q0, q1, radius, aux)


def dubins_words(
    q0: Pose, q1: Pose, radius: float
) -> list[tuple[float, Callable[[], tuple[Segment, ...]]]]:
    """(length, build) for every candidate Dubins path, shortest first; build() makes it.

    For callers that reject most candidates on their length alone.
    """
    radius = _check_radius(radius)
    return [
        (length, partial(_build, w, q0, q1, radius, a)) for length, w, a in _solve(q0, q1, radius)
    ]


def dubins_paths(q0: Pose, q1: Pose, radius: float) -> tuple[tuple[Segment, ...], ...]:
    """Every candidate Dubins path (one per valid word and middle circle), shortest first."""
    return tuple(build() for _, build in dubins_words(q0, q1, radius))

"""Where the lanes of a cell go across it: the tiling of its offset range into strips.

The strips of a cell tile its whole offset range (first and last strip flush with its extremes,
spacing at most d), so that edges are imaged too; a cell's spare overlap can go where its lanes
stop at slanted hole edges (`_fitted_tiling`: they leave triangles unimaged beside their ends);
cells with the same direction share an offset grid where that costs no extra lane, so that
collinear pieces merge across cuts into one lane (`_choose_phases`, `_grid_tiling`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner.sweep.lanes import WIDTH_SLACK, _lane_count


@dataclass(frozen=True)
class _Tiling:
    """Lane offsets `centres` of a cell and the tile [lo, hi] of the offset range each covers."""

    centres: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    keys: tuple[tuple, ...]


def _own_tiling(
    s_min: float, s_max: float, spacing: float, key: tuple, min_gap: float = 0.0
) -> _Tiling:
    """Lanes flush with both extremes (first/last strip edge on them), spaced at most `spacing`.

    Lanes that would be closer than `min_gap` (at most `spacing`) are spaced `min_gap` apart
    instead, centred on the cell: their outer strips then reach past its extremes.
    """
    w = s_max - s_min
    n = _lane_count(w, spacing)
    if n == 1:
        centres = np.array([(s_min + s_max) / 2.0])
    elif (w - spacing) / (n - 1) < min_gap:
        centres = (s_min + s_max) / 2.0 + (np.arange(n) - (n - 1) / 2.0) * min_gap
    else:
        centres = s_min + spacing / 2.0 + np.arange(n) * ((w - spacing) / (n - 1))
    mids = (centres[1:] + centres[:-1]) / 2.0
    # The outer tiles reach past the extremes: nothing is there, and this avoids slivers.
    lo = np.concatenate(([s_min - spacing], mids))
    hi = np.concatenate((mids, [s_max + spacing]))
    return _Tiling(centres, lo, hi, tuple((*key, i) for i in range(n)))


def _fitted_tiling(
    s_min: float,
    s_max: float,
    spacing: float,
    key: tuple,
    w_minus: np.ndarray,
    w_plus: np.ndarray,
    min_gap: float = 0.0,
) -> _Tiling:
    """Like `_own_tiling`, with the spare overlap moved to where lanes stop at slanted holes.

    A lane cut short by a hole edge at slope k (dt/ds) leaves a triangle of about |k|/2 * h²
    unimaged beside its end, h being how far its tile reaches on that side beyond what the
    neighbouring strip covers. `w_minus`/`w_plus` hold those |k|/2 per lane and side. With y
    the part of each gap (and of both ends) beyond half a strip, minimise sum(W * y²) for the
    fixed total the cell's width leaves: water-filling, y = clip(mu / 2W, low, d/2), low
    keeping neighbouring lanes `min_gap` apart.
    """
    d = spacing
    w = s_max - s_min
    n = len(w_plus)
    weights = np.concatenate(([w_minus[0]], w_plus[:-1] + w_minus[1:], [w_plus[-1]]))
    total = w - (n - 1) * d / 2.0
    low = np.full(n + 1, max(0.0, min_gap - d / 2.0))
    low[[0, -1]] = 0.0
    if n == 1 or total >= (n + 1) * d / 2.0 or total <= low.sum() or not weights.any():
        return _own_tiling(s_min, s_max, d, key, min_gap)
    # A little weight everywhere spreads the rest of the slack evenly, as the plain tiling does.
    weights = weights + 1e-6 + 1e-3 * weights.max()
    lo_mu, hi_mu = 0.0, float(weights.max() * d)
    twice, y = 2.0 * weights, np.empty(n + 1)
    for _ in range(60):  # bisection on mu (np.minimum/maximum: np.clip's overhead is most)
        mu = (lo_mu + hi_mu) / 2.0
        np.minimum(np.maximum(np.divide(mu, twice, out=y), low, out=y), d / 2.0, out=y)
        if y.sum() < total:
            lo_mu = mu
        else:
            hi_mu = mu
    y = np.clip(hi_mu / twice, low, d / 2.0)
    y *= total / y.sum()
    centres = s_min + y[0] + np.concatenate(([0.0], np.cumsum(d / 2.0 + y[1:-1])))
    mids = (centres[1:] + centres[:-1]) / 2.0
    lo = np.concatenate(([s_min - d], mids))
    hi = np.concatenate((mids, [s_max + d]))
    return _Tiling(centres, lo, hi, tuple((*key, i) for i in range(n)))


def _phase_window(s_min: float, s_max: float, spacing: float) -> tuple[float, float]:
    """Grid phases g (lanes at g + k*spacing) that cover [s_min, s_max] with no extra lane.

    Returned as an arc (start mod spacing, length). Within it every lane centre also lies in
    [s_min, s_max], so no lane of the cell runs entirely outside it (over a neighbour's hole).
    """
    d = spacing
    n = _lane_count(s_max - s_min, d)
    slack = max(0.0, n * d - (s_max - s_min))
    # phi = how far the first strip starts before s_min.
    phi_lo, phi_hi = max(0.0, slack - d / 2.0), min(slack, d / 2.0)
    return (s_min + d / 2.0 - phi_hi) % d, max(0.0, phi_hi - phi_lo)


def _choose_phases(ranges: Sequence[tuple[float, float]], spacing: float) -> list[float | None]:
    """A shared grid phase for as many cells as possible (greedy); None: the cell tiles alone."""
    d = spacing
    tol = 1e-9 * max(1.0, d)
    windows = [_phase_window(a, b, d) for a, b in ranges]
    phases: list[float | None] = [None] * len(ranges)
    left = list(range(len(ranges)))

    def offset_in(p: float, j: int) -> float | None:
        start, length = windows[j]
        delta = (p - start) % d
        if delta > d - tol:
            delta -= d
        return delta if delta <= length + tol else None

    while len(left) >= 2:
        best: list[int] = []
        best_p = 0.0
        for i in left:
            p = windows[i][0]
            members = [j for j in left if offset_in(p, j) is not None]
            if len(members) > len(best):
                best, best_p = members, p
        if len(best) < 2:
            break
        # Centre the phase in the common window, keeping lanes off the cells' extremes.
        deltas = [offset_in(best_p, j) or 0.0 for j in best]
        room_below = min(deltas)
        room_above = min(windows[j][1] - dj for j, dj in zip(best, deltas, strict=True))
        g = (best_p + (room_above - room_below) / 2.0) % d
        for j in best:
            phases[j] = g
        left = [j for j in left if j not in best]
    return phases


def _grid_tiling(s_min: float, s_max: float, spacing: float, g: float, key: tuple) -> _Tiling:
    """Lanes of a cell on the grid g + k*spacing; keys carry k so grid lines match across cells."""
    d = spacing
    n = _lane_count(s_max - s_min, d)
    # phi: how far the first strip starts before s_min; just below d means just after it.
    phi = (s_min - g + d / 2.0) % d
    if phi > d - 1e-9 * max(1.0, d):
        phi -= d
    k0 = round((s_min - phi + d / 2.0 - g) / d)
    # The phase window guarantees that n grid strips from k0 reach s_max; rounding could not
    # make it fail by more than a lane, and a lane too many is better than a gap.
    while g + (k0 + n - 0.5) * d < s_max - WIDTH_SLACK:
        n += 1
    ks = k0 + np.arange(n)
    centres = g + ks * d
    lo = centres - d / 2.0
    hi = centres + d / 2.0
    lo[0] = min(lo[0], s_min - d)
    hi[-1] = max(hi[-1], s_max + d)
    return _Tiling(centres, lo, hi, tuple((*key, int(k)) for k in ks))

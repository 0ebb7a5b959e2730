"""How far each lane runs: a cell's main lanes, gathered on lane lines, merged and split at holes.

Every lane runs over the full projection of (cell ∩ its tile), so corners are imaged too; lanes
may reach past the field edge for that, never past their tile's projection (`_band_extents`).
The pieces on one lane line, from one cell or several sharing a grid, are merged where closer
than the merge gap (MERGE_GAP, or the bridge length of `LaneRules`: one lane flying across a gap
instead of two turns), then split at holes and tiny pieces dropped (`_pieces`, `_lines_to_lanes`).
`_main_lanes` is the whole step for a set of cells, offsets fitted to their holes where no
neighbour's lanes merge with theirs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from planner.sweep.holes import _clip_nudged, _HoleEdges, _Holes
from planner.sweep.lanes import (
    DIRECTION_TOL,
    MERGE_GAP,
    MIN_PIECE,
    PLAIN_RULES,
    WIDTH_SLACK,
    Lane,
    LaneRules,
    _from_frame,
    _to_frame,
)
from planner.sweep.offsets import _choose_phases, _fitted_tiling, _grid_tiling, _own_tiling, _Tiling
from planner.tolerance import AREA_EPS, LENGTH_EPS

# Hole edges nearly parallel to the lanes leave long thin triangles, but a cell's own extent
# bounds them: cap the slope the offset fitting sees.
_SLOPE_CAP = 10.0
# A lane's source: its extent t0..t1, the cell, and the offsets s0..s1 the piece spans.
_Item = tuple[float, float, int, float, float]
# Per piece of cell ∩ tile: tile index, t0, t1, s0, s1.
_Extents = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
# shapely's own ufunc behind shapely.clip_by_rect, without the wrapper's argument checks
# (a third of the time of the many small clips here).
_CLIP_BY_RECT = getattr(getattr(shapely, "lib", None), "clip_by_rect", shapely.clip_by_rect)


def _clip_rect(geom: BaseGeometry, x0: float, y0: float, x1: float, y1: float) -> BaseGeometry:
    """`geom` clipped to a rectangle: fast rectangle clipping, the general one where it fails."""
    try:
        return _CLIP_BY_RECT(geom, x0, y0, x1, y1)
    except shapely.errors.GEOSException:
        # A polygon with a near-degenerate pinch (seen on unions of many cells) can come out
        # of the rotation slightly self-intersecting, and GEOS's rectangle clipper then
        # fails; the repaired polygon clips with the general intersection.
        return shapely.intersection(shapely.make_valid(geom), shapely.box(x0, y0, x1, y1))


def _band_extents(cell_f: BaseGeometry, lo: np.ndarray, hi: np.ndarray) -> _Extents:
    """(tile index, t0, t1, s0, s1) of every connected piece of cell ∩ tile (rotated frame)."""
    _, t_min, _, t_max = cell_f.bounds
    # Rectangle clipping is an order of magnitude faster than a general intersection; its
    # output may be untidy, but only the pieces' extents are used. All tiles in one call,
    # tile by tile where that fails.
    try:
        inter = _CLIP_BY_RECT(cell_f, lo, t_min - 1.0, hi, t_max + 1.0)
    except shapely.errors.GEOSException:
        inter = np.array(
            [
                _clip_rect(cell_f, a, t_min - 1.0, b, t_max + 1.0)
                for a, b in zip(lo.tolist(), hi.tolist(), strict=True)
            ],
            dtype=object,
        )
    parts, idx = shapely.get_parts(inter, return_index=True)
    b = shapely.bounds(parts).reshape(-1, 4)
    # Slivers left where a tile edge nearly meets a cell edge parallel to the lanes (1e-3 m
    # apart on projected fields) would each cost a lane for nothing.
    keep = (shapely.area(parts) > AREA_EPS) & (b[:, 2] - b[:, 0] > WIDTH_SLACK)
    b = b[keep]
    return idx[keep], b[:, 1], b[:, 3], b[:, 0], b[:, 2]


def _merge_intervals(items: list[_Item], gap: float) -> list[tuple[float, float, list[_Item]]]:
    """Union of the items' intervals t0..t1 closer than `gap`, each with its contributors."""
    out: list[tuple[float, float, list[_Item]]] = []
    for item in sorted(items):
        t0, t1 = item[0], item[1]
        if out and t0 <= out[-1][1] + gap:
            a, b, who = out[-1]
            who.append(item)
            out[-1] = (a, max(b, t1), who)
        else:
            out.append((t0, t1, [item]))
    return out


@dataclass
class _Line:
    """Intervals gathered on one lane line (offset c in the frame of theta)."""

    theta: float
    c: float
    items: list[_Item]


@dataclass(frozen=True)
class _Pieces:
    """Lane pieces of some lines: merged runs split at holes, tiny pieces dropped.

    Piece k lies on offset c[k] from t0[k] to t1[k] and comes from run src[k]; run r merged
    the sorted items items[first[r]:first[r + 1]], rows of (line, t0, t1, cell, s0, s1).
    """

    c: np.ndarray
    t0: np.ndarray
    t1: np.ndarray
    src: np.ndarray
    first: np.ndarray
    items: np.ndarray


def _pieces(
    lines: list[_Line],
    holes: _Holes,
    frame: float,
    spacing: float,
    nudge: bool = True,
    gap: float = MERGE_GAP,
) -> _Pieces:
    """Merge each line's intervals closer than `gap` into runs, split them at holes, drop tiny
    pieces."""
    d = spacing
    rows = [(i, *it) for i, ln in enumerate(lines) for it in ln.items]
    if not rows:
        empty = np.empty(0)
        return _Pieces(empty, empty, empty, empty.astype(int), empty.astype(int), np.empty((0, 6)))
    a = np.array(rows, dtype=float)
    a = a[np.lexsort((a[:, 5], a[:, 4], a[:, 3], a[:, 2], a[:, 1], a[:, 0]))]
    line, t0, t1, s0, s1 = a[:, 0], a[:, 1], a[:, 2], a[:, 4], a[:, 5]
    # Within a line, sorted by start, an item joins the run before it when it starts within
    # `gap` of the furthest end so far (after a break that is the run's own end).
    line_start = np.concatenate(([True], line[1:] != line[:-1]))
    bounds = np.flatnonzero(line_start).tolist() + [len(a)]
    reach = np.concatenate(
        [np.maximum.accumulate(t1[i:j]) for i, j in zip(bounds[:-1], bounds[1:], strict=True)]
    )
    brk = line_start.copy()
    brk[1:] |= t0[1:] > reach[:-1] + gap
    first = np.flatnonzero(brk)
    last = np.concatenate((first[1:], [len(a)])) - 1
    r_t0, r_t1 = t0[first], reach[last]
    s1_max = np.maximum.reduceat(s1, first)
    s0_min = np.minimum.reduceat(s0, first)
    # A piece of a tile off the lane's line (a corridor beside a wall) is imaged from
    # anywhere within half a strip of all its offsets: fly over it, not beside it.
    lo = np.maximum(s1_max - d / 2.0, s0_min)
    hi = np.minimum(s0_min + d / 2.0, s1_max)
    c_line = np.array([ln.c for ln in lines])[line[first].astype(int)]
    c_arr = np.where(lo <= hi, np.minimum(np.maximum(c_line, lo), hi), c_line)
    c_arr, (src, p0, p1) = _clip_nudged(c_arr, r_t0, r_t1, holes.edges(frame), spacing, nudge)
    keep = p1 - p0 >= MIN_PIECE
    src = src[keep]
    return _Pieces(c_arr[src], p0[keep], p1[keep], src, first, a)


def _lines_to_lanes(
    lines: list[_Line],
    holes: _Holes,
    thetas: Sequence[float],
    frame: float,
    spacing: float,
    nudge: bool = True,
    gap: float = MERGE_GAP,
) -> tuple[list[Lane], list[int]]:
    """Merge each line's intervals, split them at holes, drop tiny pieces: the lanes, and the
    index of each lane's line."""
    pc = _pieces(lines, holes, frame, spacing, nudge, gap)
    if len(pc.src) == 0:
        return [], []
    cells = pc.items[:, 3].astype(int)
    ends = np.concatenate((pc.first[1:], [len(pc.items)])).tolist()
    starts = pc.first.tolist()
    # Runs fed by one cell belong to it; a merged one to the cell that contributed most.
    single = np.minimum.reduceat(cells, pc.first) == np.maximum.reduceat(cells, pc.first)
    items = pc.items.tolist()
    lanes = []
    for r, c, t0, t1 in zip(
        pc.src.tolist(), pc.c.tolist(), pc.t0.tolist(), pc.t1.tolist(), strict=True
    ):
        if single[r]:
            cell = int(cells[starts[r]])
        else:
            share: dict[int, float] = {}
            for _, a, b, cl, *_ in items[starts[r] : ends[r]]:
                k = int(cl)
                share[k] = share.get(k, 0.0) + max(0.0, min(b, t1) - max(a, t0))
            cell = max(sorted(share), key=lambda k: share[k])
        lanes.append(Lane(_from_frame(c, t0, frame), _from_frame(c, t1, frame), cell, thetas[cell]))
    return lanes, pc.items[pc.first[pc.src], 0].astype(int).tolist()


def _group_directions(thetas: Sequence[float]) -> list[tuple[float, list[int]]]:
    """Cells grouped by direction modulo pi: (frame angle in [0, pi), cell indices)."""
    groups: list[tuple[float, list[int]]] = []
    for i, th in enumerate(thetas):
        m = th % math.pi
        for rep, members in groups:
            diff = abs(m - rep)
            if min(diff, math.pi - diff) <= DIRECTION_TOL:
                members.append(i)
                break
        else:
            groups.append((m, [i]))
    return groups


def _gather(
    lines: dict[tuple, _Line], frame: float, cell: int, tiling: _Tiling, extents: _Extents
) -> None:
    """Add a cell's lane extents to the lines they lie on (keyed so grid lines are shared)."""
    for i, a, b, s0, s1 in zip(*(x.tolist() for x in extents), strict=True):
        key = tiling.keys[i]
        line = lines.setdefault(key, _Line(frame, float(tiling.centres[i]), []))
        line.items.append((a, b, cell, s0, s1))


def _merging_cells(lines: dict[tuple, _Line], gap: float) -> set[int]:
    """Cells with a lane that merges with another cell's (pieces closer than `gap`)."""
    out: set[int] = set()
    for ln in lines.values():
        for _, _, who in _merge_intervals(ln.items, gap):
            cells = {it[2] for it in who}
            if len(cells) > 1:
                out |= cells
    return out


def _hole_weights(
    tiling: _Tiling, extents: _Extents, edges: _HoleEdges, gap: float
) -> tuple[np.ndarray, np.ndarray]:
    """|k|/2 of the triangles left beside lane ends at holes, per lane: (minus side, plus side)."""
    n = len(tiling.centres)
    w_minus, w_plus = np.zeros(n), np.zeros(n)
    idx, t0, t1 = extents[:3]
    per_tile: dict[int, list[_Item]] = {}
    for i, a, b in zip(idx.tolist(), t0.tolist(), t1.tolist(), strict=True):
        per_tile.setdefault(i, []).append((a, b, 0, 0.0, 0.0))
    tiles, lo, hi = [], [], []
    for i, items in sorted(per_tile.items()):
        for a, b, _ in _merge_intervals(items, gap):
            tiles.append(i)
            lo.append(a)
            hi.append(b)
    if not tiles:
        return w_minus, w_plus
    tile, lo_a, hi_a = np.array(tiles), np.array(lo), np.array(hi)
    c = tiling.centres[tile]
    src, p0, p1 = edges.clip(c, lo_a, hi_a)
    eps = 10.0 * LENGTH_EPS
    # A piece starting above its lane's start begins at a hole's far edge; one ending early
    # stops at a hole's near edge. The triangle lies on the side where the edge recedes.
    for ends, cut, sign in ((p0, p0 > lo_a[src] + eps, -1.0), (p1, p1 < hi_a[src] - eps, 1.0)):
        if not cut.any():
            continue
        k = edges.slopes_at(c[src][cut], ends[cut])
        k = np.clip(k, -_SLOPE_CAP, _SLOPE_CAP)
        side = sign * np.sign(k)
        lane = tile[src][cut]
        np.add.at(w_plus, lane[side > 0], np.abs(k[side > 0]) / 2.0)
        np.add.at(w_minus, lane[side < 0], np.abs(k[side < 0]) / 2.0)
    return w_minus, w_plus


def _main_lanes(
    cells: Sequence[Polygon],
    thetas: Sequence[float],
    spacing: float,
    holes: _Holes,
    fit: bool = True,
    rules: LaneRules = PLAIN_RULES,
) -> list[Lane]:
    """Lanes of all cells before patching: tiled, extended to the edges, merged, split at holes.

    With `fit`, cells whose lanes merge with no neighbour's get offsets fitted to their holes.
    """
    lanes: list[Lane] = []
    for frame, lines in _main_lines(cells, thetas, spacing, holes, fit, rules):
        lanes.extend(_lines_to_lanes(lines, holes, thetas, frame, spacing, gap=rules.gap)[0])
    return lanes


def _main_lines(
    cells: Sequence[Polygon],
    thetas: Sequence[float],
    spacing: float,
    holes: _Holes,
    fit: bool = True,
    rules: LaneRules = PLAIN_RULES,
) -> list[tuple[float, list[_Line]]]:
    """The lines of the main lanes, per direction group: (frame angle, lines)."""
    d = spacing
    min_gap = min(rules.min_gap, d)
    out: list[tuple[float, list[_Line]]] = []
    for gi, (frame, members) in enumerate(_group_directions(thetas)):
        edges = holes.edges(frame)
        cells_f = {j: _to_frame(cells[j], frame) for j in members if cells[j].area > AREA_EPS}
        order = sorted(cells_f)
        ranges = {j: (cells_f[j].bounds[0], cells_f[j].bounds[2]) for j in order}
        phases = _choose_phases([ranges[j] for j in order], d)
        tilings: dict[int, _Tiling] = {}
        for j, g in zip(order, phases, strict=True):
            s_min, s_max = ranges[j]
            if g is None:
                tilings[j] = _own_tiling(s_min, s_max, d, ("own", j), min_gap)
            else:
                tilings[j] = _grid_tiling(s_min, s_max, d, g, ("grid", gi, g))
        extents = {j: _band_extents(cells_f[j], tilings[j].lo, tilings[j].hi) for j in order}
        if fit and not edges.empty:
            merging: set[int] = set()  # a cell alone merges with no other
            if len(order) > 1:
                lines: dict[tuple, _Line] = {}
                for j in order:
                    _gather(lines, frame, j, tilings[j], extents[j])
                merging = _merging_cells(lines, rules.gap)
            for j in order:
                if j in merging:
                    continue
                s_min, s_max = ranges[j]
                if tilings[j].keys[0][0] != "own":
                    tilings[j] = _own_tiling(s_min, s_max, d, ("own", j), min_gap)
                    extents[j] = _band_extents(cells_f[j], tilings[j].lo, tilings[j].hi)
                w_minus, w_plus = _hole_weights(tilings[j], extents[j], edges, rules.gap)
                if w_minus.any() or w_plus.any():
                    tilings[j] = _fitted_tiling(
                        s_min, s_max, d, ("own", j), w_minus, w_plus, min_gap
                    )
                    extents[j] = _band_extents(cells_f[j], tilings[j].lo, tilings[j].hi)
        lines = {}
        for j in order:
            _gather(lines, frame, j, tilings[j], extents[j])
        out.append((frame, list(lines.values())))
    return out

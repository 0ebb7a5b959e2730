"""Patches: extra lanes where holes (and no-fly zones) still leave ground unimaged.

What the main lanes leave unimaged is patched, most area per lane first, with lanes in the
owner cell's direction over each uncovered piece or along hole edges (one lane parallel to a
slanted edge images the saw-tooth of triangles beside it), until COVERAGE_TARGET of the cells is
imaged: a set cover, solved greedily and lazily (gains only shrink).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterable, Sequence

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from planner.coverage import lane_footprint, lane_footprints, union_cells
from planner.sweep.holes import _Holes
from planner.sweep.lanes import MIN_PIECE, Lane, _to_frame
from planner.sweep.lines import _band_extents, _gather, _Line, _lines_to_lanes
from planner.sweep.offsets import _own_tiling
from planner.tolerance import AREA_EPS, LENGTH_EPS

# Patch lanes are added until this fraction of the cells (holes excluded) is imaged; the
# 0.2 % margin over the 99.5 % rule is for what the mission layer loses in flight (each
# 0.1 % more costs about 4 lanes on a 15-hole bench field).
COVERAGE_TARGET = 0.997
# Uncovered pieces smaller than this fraction of spacing² are not worth two turns of a patch
# (on small fields: 5 % of the uncovered area the target allows).
PATCH_MIN_AREA_FRACTION = 0.05
# Uncovered pieces thinner than twice this are slivers (e.g. the hole clearance): cut them off.
_SLIVER = 0.25
_PATCH_ROUNDS = 2
# Patching stops without measuring the footprint again once the lanes added beat the target
# by this share of the cells' area: what each covers of the pieces left tracks the area left
# uncovered to 2e-9 of the cells' (the worst of the bench fields' 229 patch rounds).
_SURE_SURPLUS = 1e-7
_PATCH_CANDIDATES = 5


def _patch_lanes(
    pieces: Sequence[Polygon],
    owners: Sequence[int],
    thetas: Sequence[float],
    spacing: float,
    holes: _Holes,
) -> list[list[Lane]]:
    """Per uncovered piece, lanes in its owner cell's direction that image it as well as the
    holes allow (pieces of one direction made together; each as if made alone)."""
    d = spacing
    out: list[list[Lane]] = [[] for _ in pieces]
    frames: dict[float, list[int]] = {}
    for n, cell in enumerate(owners):
        frames.setdefault(thetas[cell] % math.pi, []).append(n)
    for frame, group in frames.items():
        pieces_f = _to_frame(np.array([pieces[n] for n in group], dtype=object), frame)
        bounds = shapely.bounds(pieces_f).tolist()
        wide: dict[tuple, _Line] = {}
        narrow: list[tuple[int, list[float], float, float]] = []
        narrow_f = []  # their pieces in the frame
        for n, piece_f, (s_min, t_min, s_max, t_max) in zip(group, pieces_f, bounds, strict=True):
            if s_max - s_min > d:
                tiling = _own_tiling(s_min, s_max, d, ("patch", n))
                extents = _band_extents(piece_f, tiling.lo, tiling.hi)
                _gather(wide, frame, owners[n], tiling, extents)
                continue
            # One lane images the piece from anywhere in [s_max - d/2, s_min + d/2]; holes
            # cut some positions shorter than others (a slanted hole edge), so try a few,
            # centre first.
            lo, hi = s_max - d / 2.0, s_min + d / 2.0
            mid = (lo + hi) / 2.0
            cands = sorted(
                np.linspace(lo, hi, _PATCH_CANDIDATES).tolist(), key=lambda s: abs(s - mid)
            )
            narrow.append((n, cands, t_min, t_max))
            narrow_f.append(piece_f)
        keys = list(wide)
        _lanes_to(out, wide.values(), [key[1] for key in keys], holes, thetas, frame, d, True)
        if not narrow:
            continue
        # Every narrow piece's candidate positions at once: index k * m + j is position j
        # of the piece narrow[k].
        m = _PATCH_CANDIDATES
        c_all = np.array([c for _, cands, _, _ in narrow for c in cands])
        t0_all = np.repeat([t for _, _, t, _ in narrow], m)
        t1_all = np.repeat([t for _, _, _, t in narrow], m)
        src, p0, p1 = holes.edges(frame).clip(c_all, t0_all, t1_all)
        keep = p1 - p0 >= MIN_PIECE
        # In the frame a lane's footprint is a box: score each position by what it images.
        c = c_all[src[keep]]
        strips = shapely.box(c - d / 2.0, p0[keep], c + d / 2.0, p1[keep])
        of = np.array(narrow_f, dtype=object)[src[keep] // m]
        imaged = shapely.area(shapely.intersection(strips, of))
        hit = np.bincount(src[keep] // m, minlength=len(narrow)) > 0
        lines, owner = [], []
        for k, (n, cands, t_min, t_max) in enumerate(narrow):
            if not hit[k]:
                continue
            mine = keep & (src // m == k)
            score = np.round(
                np.bincount(src[mine] - k * m, weights=imaged[mine[keep]], minlength=m) / AREA_EPS
            )
            best = cands[int(np.argmax(score))]
            lines.append(_Line(frame, best, [(t_min, t_max, owners[n], best, best)]))
            owner.append(n)
        # The positions were chosen against the holes already: no nudging.
        _lanes_to(out, lines, owner, holes, thetas, frame, d, False)
    return out


def _lanes_to(
    out: list[list[Lane]],
    lines: Iterable[_Line],
    owner: Sequence[int],
    holes: _Holes,
    thetas: Sequence[float],
    frame: float,
    spacing: float,
    nudge: bool,
) -> None:
    """`_lines_to_lanes` of all `lines` at once, each line's lanes added to out[owner[line]]."""
    lanes, line = _lines_to_lanes(list(lines), holes, thetas, frame, spacing, nudge)
    for lane, k in zip(lanes, line, strict=True):
        out[owner[k]].append(lane)


def _owner(cells_arr: np.ndarray, piece: BaseGeometry) -> int:
    """The cell holding most of `piece`."""
    if len(cells_arr) == 1:
        return 0
    return int(np.argmax(shapely.area(shapely.intersection(cells_arr, piece))))


def _edge_candidates(
    field: Polygon,
    uncovered: BaseGeometry,
    cells_arr: np.ndarray,
    spacing: float,
    holes: _Holes,
    min_area: float,
) -> list[list[Lane]]:
    """Lanes along hole edges, half a strip off them, over what is left unimaged beside them.

    Lanes stopping at a slanted hole edge leave a saw-tooth of triangles along it, all within
    half a strip of the edge: one lane parallel to the edge images the whole row.
    """
    d = spacing
    edges = []  # (p, u, n) of every hole edge, n pointing away from the hole
    for ring in field.interiors:
        xy = np.asarray(ring.coords)
        ccw = ring.is_ccw
        for p, q in zip(xy[:-1], xy[1:], strict=True):
            e = q - p
            length = math.hypot(e[0], e[1])
            if length < MIN_PIECE:
                continue
            u = e / length
            # Away from the hole: right of a counter-clockwise ring's edges, else left.
            n = np.array([u[1], -u[0]]) if ccw else np.array([-u[1], u[0]])
            edges.append((p, q, u, n))
    if not edges:
        return []
    bands = shapely.polygons([[p, q, q + n * d, p + n * d] for p, q, _, n in edges])
    near_all = shapely.intersection(uncovered, bands)
    out: list[list[Lane]] = [[] for _ in edges]
    frames: dict[float, tuple[list[_Line], list[int]]] = {}
    for k, ((p, _, u, n), near) in enumerate(zip(edges, near_all, strict=True)):
        if near.area < min_area:
            continue
        proj = (shapely.get_coordinates(near) - p) @ u
        heading = math.atan2(u[1], u[0])
        theta = (heading - math.pi / 2.0) % math.pi
        frame_u = np.array([math.cos(theta), math.sin(theta)])
        frame_v = np.array([-math.sin(theta), math.cos(theta)])
        a = p + u * proj.min() + n * (d / 2.0)
        b = p + u * proj.max() + n * (d / 2.0)
        t0, t1 = sorted((float(a @ frame_v), float(b @ frame_v)))
        cell = _owner(cells_arr, near)
        c = float(a @ frame_u)
        lines, owner = frames.setdefault(theta, ([], []))
        lines.append(_Line(theta, c, [(t0, t1, cell, c, c)]))
        owner.append(k)
    # Edges of one direction together (each as if alone).
    for theta, (lines, owner) in frames.items():
        _lanes_to(out, lines, owner, holes, [theta] * len(cells_arr), theta, d, False)
    return [got for got in out if got]


def polygonal(geom: BaseGeometry) -> BaseGeometry:
    """The areal part of `geom`: cells that touch the field's edge add lines and points."""
    if geom.geom_type in ("Polygon", "MultiPolygon"):
        return geom
    parts = [g for g in shapely.get_parts(geom) if g.geom_type in ("Polygon", "MultiPolygon")]
    return shapely.union_all(parts) if parts else Polygon()


def _patch(
    field: Polygon,
    cells: Sequence[Polygon],
    thetas: Sequence[float],
    spacing: float,
    holes: _Holes,
    lanes: list[Lane],
    target: float,
) -> list[Lane]:
    """`lanes` plus patch lanes, most area per lane first, until `target` of the cells is imaged.

    Candidates: lanes in the cell's direction over each uncovered piece, and lanes along hole
    edges. Picking them is a set cover, solved greedily (lazily: gains only shrink).
    """
    cells_arr = np.array(cells, dtype=object)
    region = polygonal(shapely.intersection(union_cells(cells), field))
    area = region.area
    if area <= AREA_EPS:
        return lanes
    # Small pieces are not worth two turns, unless the field is so small that they matter.
    min_area = min(PATCH_MIN_AREA_FRACTION * spacing * spacing, 0.05 * (1.0 - target) * area)
    for _ in range(_PATCH_ROUNDS):
        uncovered = shapely.difference(region, lane_footprint(lanes, spacing), grid_size=LENGTH_EPS)
        deficit = uncovered.area - (1.0 - target) * area
        if deficit <= 0.0:
            break
        # Slivers join pieces on both sides of a hole into one that no lane can patch.
        opened = shapely.buffer(
            shapely.buffer(uncovered, -_SLIVER, join_style="mitre"), _SLIVER, join_style="mitre"
        )
        parts = shapely.get_parts(shapely.intersection(opened, uncovered))
        parts = [g for g in parts if g.area >= min_area]
        owners = [_owner(cells_arr, piece) for piece in parts]
        cands = [got for got in _patch_lanes(parts, owners, thetas, spacing, holes) if got]
        cands += _edge_candidates(field, uncovered, cells_arr, spacing, holes, min_area)
        if not cands:
            break
        prints = lane_footprints(cands, spacing)
        sizes = np.array([len(c) for c in cands], dtype=float)
        # Work on the uncovered pieces each footprint touches, not on the whole remainder.
        left = np.array(shapely.get_parts(uncovered), dtype=object)
        tree = shapely.STRtree(left)
        touching = [tree.query(fp, predicate="intersects") for fp in prints]
        pi, ci = tree.query(prints, predicate="intersects")
        first = shapely.area(shapely.intersection(left[ci], prints[pi]))
        gains = np.bincount(pi, weights=first, minlength=len(cands)) / sizes
        heap = [(-float(g), i) for i, g in enumerate(gains)]
        heapq.heapify(heap)
        added = False
        while heap and deficit > 0.0:
            _, i = heapq.heappop(heap)
            near = touching[i]
            covered = float(shapely.area(shapely.intersection(left[near], prints[i])).sum())
            gain = covered / sizes[i]
            if gain < min_area:
                continue
            if heap and gain < -heap[0][0] - AREA_EPS:
                heapq.heappush(heap, (-gain, i))
                continue
            lanes = lanes + cands[i]
            left[near] = shapely.difference(left[near], prints[i])
            deficit -= covered
            added = True
        if not added or deficit < -_SURE_SURPLUS * area:
            break
    return lanes

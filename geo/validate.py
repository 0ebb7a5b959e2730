"""Checks on rings and polygons read from files; messages name file, feature, ring, vertex."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry
from shapely.geometry.polygon import orient

from geo.errors import InputError

# Policy thresholds (not numerical tolerances): what a survey can sensibly be asked to do.
MIN_AREA_M2 = 100.0  # smaller than a tenth of a lane squared at any sensible spacing
MAX_EXTENT_M = 50_000.0  # the local-plane (azimuthal equidistant) frame is exact to ~1 ppm here
MAX_ABS_LAT = 85.0  # beyond this a local plane around the field is not trustworthy
# Drawn team cells may miss or overlap this much of the field (the slivers of drawing shared
# edges by hand); the team planner accepts partitions to the same tolerance.
CELL_SLIVER = 1e-4
# Overlays of drawn cells are snap-rounded to this grid (m): GEOS 3.14.1's floating overlay can
# return a wrong result without an error (libgeos/geos#1344): it took a drawn cell and the
# field's rest, two near-identical triangles, to be disjoint. Snap-rounding is its robust mode.
GRID_M = 1e-6


def check_coordinate(lon: float, lat: float, where: str) -> None:
    """Raise InputError for a non-finite, out-of-range, swapped or polar coordinate."""
    if not (math.isfinite(lon) and math.isfinite(lat)):
        raise InputError(f"{where}: coordinate is not a finite number")
    if abs(lat) > 90.0:
        hint = " (the pair looks swapped: files give lon, lat)" if abs(lon) <= 90.0 else ""
        raise InputError(f"{where}: latitude {lat:g} is out of range{hint}")
    if abs(lon) > 180.0:
        raise InputError(f"{where}: longitude {lon:g} is out of range")
    if abs(lat) > MAX_ABS_LAT:
        raise InputError(
            f"{where}: latitude {lat:g} is beyond ±{MAX_ABS_LAT:g}°; polar fields are not supported"
        )


def clean_ring(coords: Any, where: str) -> tuple[np.ndarray, np.ndarray]:
    """(lon, lat) vertices without the closing or repeated points, and their original indices.

    Raises InputError for non-numeric, out-of-range or swapped coordinates and for rings with
    fewer than 3 distinct vertices.
    """
    try:
        pts = [(float(c[0]), float(c[1])) for c in coords]
    except (TypeError, ValueError, IndexError):
        raise InputError(f"{where}: coordinates must be [lon, lat] number pairs") from None
    for i, (lon, lat) in enumerate(pts):
        check_coordinate(lon, lat, f"{where}, vertex {i}")
    keep = [i for i in range(len(pts)) if i == 0 or pts[i] != pts[i - 1]]
    while len(keep) > 1 and pts[keep[-1]] == pts[keep[0]]:
        keep.pop()
    if len({pts[i] for i in keep}) < 3:
        raise InputError(f"{where}: a ring needs at least 3 distinct vertices, found {len(keep)}")
    return np.asarray([pts[i] for i in keep], dtype=float), np.asarray(keep)


def first_self_intersection(xy: np.ndarray) -> tuple[int, int, tuple[float, float]] | None:
    """The first pair of non-adjacent edges (i, j) of a closed ring that touch, and where."""
    n = len(xy)
    a, b = xy, np.roll(xy, -1, axis=0)
    d = b - a
    # orientation tests of every edge pair, vectorised: O(n^2) memory is fine for field rings
    ri = a[:, None, :] - a[None, :, :]

    def cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    d1 = cross(d[None, :, :], ri)  # side of a_i relative to edge j
    d2 = cross(d[None, :, :], ri + d[:, None, :])  # side of b_i relative to edge j
    d3 = cross(d[:, None, :], -ri)  # side of a_j relative to edge i
    d4 = cross(d[:, None, :], -ri + d[None, :, :])  # side of b_j relative to edge i
    scale = np.abs(d).max() ** 2 * 1e-12
    hit = (d1 * d2 <= scale) & (d3 * d4 <= scale)
    idx = np.arange(n)
    gap = (idx[None, :] - idx[:, None]) % n
    hit &= (gap > 1) & (gap < n - 1) & (idx[None, :] > idx[:, None])
    # collinear-but-disjoint pairs pass the sign test: confirm with exact segment geometry
    for i, j in zip(*np.nonzero(hit), strict=True):
        si, sj = LineString([a[i], b[i]]), LineString([a[j], b[j]])
        if si.intersects(sj):
            p = si.intersection(sj).representative_point()
            return int(i), int(j), (p.x, p.y)
    return None


def check_ring_simple(xy: np.ndarray, orig_idx: np.ndarray, where: str, to_geo: Callable) -> None:
    """Raise InputError naming the crossing edges and the location if the ring self-intersects."""
    hit = first_self_intersection(xy)
    if hit is None:
        return
    i, j, (x, y) = hit
    n = len(xy)
    lon, lat = to_geo(np.array([x]), np.array([y]))
    e1 = f"{orig_idx[i]}-{orig_idx[(i + 1) % n]}"
    e2 = f"{orig_idx[j]}-{orig_idx[(j + 1) % n]}"
    raise InputError(
        f"{where}: self-intersection: edges {e1} and {e2} cross "
        f"near lat {float(lat[0]):.7f}, lon {float(lon[0]):.7f}"
    )


def check_polygon(exterior: Polygon, holes: list[Polygon], where: str) -> Polygon:
    """Checks of a field's area and holes in local metres; returns the polygon with holes."""
    if exterior.area < MIN_AREA_M2:
        raise InputError(
            f"{where}: area {exterior.area:.1f} m² is too small to survey "
            f"(minimum {MIN_AREA_M2:g} m²)"
        )
    minx, miny, maxx, maxy = exterior.bounds
    extent = math.hypot(maxx - minx, maxy - miny)
    if extent > MAX_EXTENT_M:
        raise InputError(
            f"{where}: the field is {extent / 1000:.1f} km across, wider than "
            f"{MAX_EXTENT_M / 1000:g} km: swathwing's local plane assumes smaller fields; "
            "split it into several jobs"
        )
    for k, h in enumerate(holes, start=1):
        if not exterior.intersects(h):
            raise InputError(f"{where}, hole {k}: lies outside the field's exterior")
        if h.difference(exterior).area > 1e-6 * h.area:
            raise InputError(f"{where}, hole {k}: extends outside the field's exterior")
        if exterior.exterior.distance(h.exterior) < 1e-6:
            raise InputError(f"{where}, hole {k}: touches the field's exterior")
        if h.area < 1e-6 * exterior.area:
            raise InputError(f"{where}, hole {k}: has zero area")
    for k in range(len(holes)):
        for m in range(k + 1, len(holes)):
            if holes[k].intersection(holes[m]).area > 0.0:
                raise InputError(f"{where}: holes {k + 1} and {m + 1} overlap")
    poly = Polygon(exterior.exterior.coords, [h.exterior.coords for h in holes])
    if not poly.is_valid:
        from shapely.validation import explain_validity

        raise InputError(f"{where}: invalid polygon: {explain_validity(poly)}")
    return poly


def union_pieces(polys: Sequence[Polygon]) -> BaseGeometry:
    """The union of polygons that may meet along edges, snap-rounded to GRID_M (the planner's
    `union_cells` does the same for its cells)."""
    return shapely.union_all(polys, grid_size=GRID_M)


def team_cells(
    fields: Sequence[Polygon],
    drawn: Sequence[Polygon],
    wheres: Sequence[str],
    to_geo: Callable,
    names: Sequence[str] = (),
) -> tuple[Polygon | MultiPolygon, ...]:
    """Drawn team cells clipped to the fields, if they partition them: each one piece of every
    field it takes ground in, overlapping no other and leaving none of them out, beyond
    CELL_SLIVER of their area. Overlap slivers go to the cell drawn first. A cell is a Polygon,
    or with several fields a MultiPolygon of its pieces, one per field (fields' order).
    `names`: the fields', for messages."""
    total = sum(f.area for f in fields)
    sliver = CELL_SLIVER * total
    several = len(fields) > 1
    out: list[list[Polygon]] = []
    for cell, where in zip(drawn, wheres, strict=True):
        pieces: list[Polygon] = []
        for k, f in enumerate(fields):
            inside = shapely.intersection(cell, f, grid_size=GRID_M)
            parts = [g for g in shapely.get_parts(inside) if g.area > sliver]
            parts = [g for g in parts if isinstance(g, Polygon)]
            if len(parts) > 1:
                which = f" field '{names[k]}'" if several and k < len(names) else " field"
                raise InputError(
                    f"{where}: covers {len(parts)} separate parts of the{which}; a vehicle's "
                    "cell must be one piece of each field (split it, or join the parts)"
                )
            pieces += parts
        if not pieces:
            # unsnapped, for the message: a strip thinner than the grid is still a sliver
            touched = sum(shapely.intersection(cell, f).area for f in fields)
            if touched > 0.0:
                raise InputError(
                    f"{where}: covers only {touched:.0f} m² of the field, a sliver (draw it "
                    "larger, or leave it out)"
                )
            raise InputError(f"{where}: does not overlap the field")
        out.append(pieces)
    merged = [union_pieces(c) for c in out]
    for j in range(len(out)):
        for i in range(j):
            shared = shapely.intersection(merged[i], merged[j], grid_size=GRID_M).area
            if shared > sliver:
                raise InputError(
                    f"{wheres[j]}: overlaps {wheres[i]} by {shared / 1e4:.2f} ha of the field "
                    "(cells may share edges, not ground)"
                )
    gap = shapely.difference(union_pieces(fields), union_pieces(merged), grid_size=GRID_M)
    if gap.area > sliver:
        p = gap.representative_point()
        lon, lat = to_geo(np.array([p.x]), np.array([p.y]))
        raise InputError(
            f"the drawn team cells leave {gap.area / 1e4:.2f} ha of the field "
            f"({100 * gap.area / total:.2f} %) in no cell, e.g. near lat {float(lat[0]):.7f}, "
            f"lon {float(lon[0]):.7f}"
        )
    cells: list[Polygon | MultiPolygon] = []
    for j, pieces in enumerate(out):
        kept = []
        for piece in pieces:
            if j:
                rest = shapely.difference(piece, union_pieces(merged[:j]), grid_size=GRID_M)
                piece = max(shapely.get_parts(rest), key=lambda g: g.area)
            kept.append(orient(piece, 1.0))
        cells.append(kept[0] if len(kept) == 1 else MultiPolygon(kept))
    return tuple(cells)

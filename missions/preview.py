"""Preview maps of a planned output directory: a PNG (matplotlib, Agg) and an offline HTML page.

Both are drawn from the directory's ``plan.geojson`` and ``summary.json`` alone, so that any
output directory can be re-rendered (``swathwing preview OUT_DIR``). Coordinates are projected
to local metres around the plan (azimuthal equidistant), so distances on the map are true.
"""

from __future__ import annotations

import html
import io
import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon, box, shape
from shapely.geometry.base import BaseGeometry
from shapely.ops import unary_union

from geo.frame import LocalFrame
from missions.atomic import write_bytes_atomic, write_text_atomic
from missions.errors import MissionError

PNG_SIZE_PX = (1600, 1200)
_DPI = 100

# Vehicle colours: matplotlib's tab10 without its red (no-fly zones), green (field) and pink
# (too near the magenta of ground left unimaged).
VEHICLE_COLOURS = (
    "#1f77b4",
    "#ff7f0e",
    "#9467bd",
    "#17becf",
    "#8c564b",
    "#bcbd22",
    "#7f7f7f",
)
FIELD_FILL = "#e4efd2"
FIELD_EDGE = "#3f6b1f"
HOLE_EDGE = "#555555"
NOFLY_COLOUR = "#d62728"
LANE_COLOUR = "#333333"
GAP_COLOUR = "#ff00cc"
COVERAGE_TARGET = 0.995  # DESIGN.md: imaging legs cover >= 99.5 % of the field


# ----------------------------------------------------------------------------- the scene


@dataclass(frozen=True)
class Launch:
    """A launch point in local metres; heading radians CCW from +x (east), or None."""

    x: float
    y: float
    heading: float | None
    id: str | None
    vehicle: Any


@dataclass(frozen=True)
class Scene:
    """What a preview draws, in local metres: the plan.geojson layers and summary.json."""

    frame: LocalFrame
    fields: tuple[Polygon, ...]
    nofly: tuple[Polygon, ...]
    cells: tuple[tuple[Polygon, Any], ...]  # (cell, vehicle id or None)
    lanes: tuple[LineString, ...]
    paths: tuple[tuple[Any, LineString], ...]  # (vehicle or "vehicle.sortie" id, path)
    imaging: tuple[tuple[Any, tuple[LineString, ...]], ...]
    launches: tuple[Launch, ...]
    summary: dict
    name: str

    @property
    def holes(self) -> list[Polygon]:
        """The fields' holes (areas not to be imaged) as polygons."""
        return [Polygon(r) for f in self.fields for r in f.interiors]

    def vehicle_ids(self) -> list[Any]:
        """Vehicle ids in summary order, then any others the layers name."""
        ids = [v.get("id") for v in self.summary.get("vehicles", [])]
        named = [_base_vehicle(v) for v, _ in self.paths]
        named += [v for _, v in self.cells if v is not None]
        named += [q.vehicle for q in self.launches if q.vehicle is not None]
        for v in named:
            if v not in ids:
                ids.append(v)
        return ids

    def colour(self, vehicle: Any) -> str:
        """The colour of a vehicle (or of one of its sorties)."""
        ids = self.vehicle_ids()
        base = _base_vehicle(vehicle)
        k = ids.index(base) if base in ids else 0
        return VEHICLE_COLOURS[k % len(VEHICLE_COLOURS)]

    def path_colour(self, vid: Any) -> str:
        """The colour of a path or imaging feature's vehicle id ("1", or "1.2" for a sortie)."""
        return _shade(self.colour(vid), _sortie(vid))

    def cell_vehicle(self, vehicle: Any) -> Any:
        """A cell's vehicle; with one vehicle, cells without one belong to it."""
        if vehicle is not None:
            return vehicle
        ids = self.vehicle_ids()
        return ids[0] if len(ids) == 1 else None

    def bounds(self) -> tuple[float, float, float, float]:
        """(minx, miny, maxx, maxy) of everything drawn."""
        geoms: list[BaseGeometry] = [*self.fields, *self.nofly, *(c for c, _ in self.cells)]
        geoms += [p for _, p in self.paths] + list(self.lanes)
        geoms += [shapely.Point(q.x, q.y) for q in self.launches]
        if not geoms:
            raise MissionError("plan.geojson has nothing to draw")
        return tuple(shapely.total_bounds(geoms).tolist())  # type: ignore[return-value]


def _base_vehicle(vid: Any) -> Any:
    # Sorties are written as "vehicle.sortie" ids ("1.2"); their vehicle is the part before.
    if isinstance(vid, str) and "." in vid:
        head = vid.split(".", 1)[0]
        return int(head) if head.isdigit() else head
    return vid


def _sortie(vid: Any) -> int:
    if isinstance(vid, str) and "." in vid:
        tail = vid.split(".", 1)[1]
        return int(tail) if tail.isdigit() else 1
    return 1


def _polygons(geom: BaseGeometry) -> list[Polygon]:
    if isinstance(geom, Polygon):
        return [geom]
    return [p for g in getattr(geom, "geoms", ()) for p in _polygons(g)]


def _lines(geom: BaseGeometry) -> list[LineString]:
    if isinstance(geom, LineString):
        return [geom] if len(geom.coords) >= 2 else []
    return [p for g in getattr(geom, "geoms", ()) for p in _lines(g)]


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MissionError(
            f"{path}: missing; preview needs an output directory of `swathwing plan`"
        ) from None
    except (OSError, UnicodeDecodeError) as e:
        raise MissionError(f"{path}: cannot read: {e}") from e
    except json.JSONDecodeError as e:
        raise MissionError(f"{path}: not JSON: {e}") from e


def load_scene(out_dir: Path) -> Scene:
    """The scene of an output directory, from its plan.geojson and summary.json."""
    out_dir = Path(out_dir)
    doc = _read_json(out_dir / "plan.geojson")
    info = _read_json(out_dir / "summary.json")
    if not isinstance(doc, dict) or not isinstance(doc.get("features"), list):
        raise MissionError(f"{out_dir / 'plan.geojson'}: not a GeoJSON FeatureCollection")
    if not isinstance(info, dict):
        raise MissionError(f"{out_dir / 'summary.json'}: not a JSON object")
    feats: list[tuple[dict, BaseGeometry]] = []
    for k, f in enumerate(doc["features"]):
        try:
            props = f.get("properties") or {}
            feats.append((props, shape(f["geometry"])))
        except (AttributeError, KeyError, TypeError, ValueError, shapely.errors.GEOSException):
            raise MissionError(f"{out_dir / 'plan.geojson'}: feature {k} is not valid") from None
    coords = [shapely.get_coordinates(g) for _, g in feats if not g.is_empty]
    if not coords:
        raise MissionError(f"{out_dir / 'plan.geojson'}: no features to draw")
    ll = np.concatenate(coords)
    frame = LocalFrame.around(ll[:, 0], ll[:, 1])

    fields: list[Polygon] = []
    nofly: list[Polygon] = []
    cells: list[tuple[Polygon, Any]] = []
    lanes: list[LineString] = []
    paths: list[tuple[Any, LineString]] = []
    imaging: list[tuple[Any, tuple[LineString, ...]]] = []
    launches: list[Launch] = []
    name = info.get("field") or info.get("name")
    for props, g in feats:
        role = props.get("role")
        if role == "launch":
            x, y = frame.to_local(np.array([g.x]), np.array([g.y]))
            hd = props.get("heading_deg")
            heading = None if hd is None else math.radians(90.0 - float(hd))
            ident = props.get("id")
            launches.append(
                Launch(
                    float(x[0]),
                    float(y[0]),
                    heading,
                    None if ident is None else str(ident),
                    props.get("vehicle"),
                )
            )
            continue
        local = frame.geometry_to_local(g)
        if role == "field":
            # Pieces cut at the antimeridian join again in local metres.
            fields += _polygons(unary_union(_polygons(local)))
            name = name or props.get("name")
        elif role == "nofly":
            nofly += _polygons(unary_union(_polygons(local)))
        elif role == "cell":
            cells += [(p, props.get("vehicle")) for p in _polygons(unary_union(_polygons(local)))]
        elif role == "lane":
            lanes += _lines(local)
        elif role == "path":
            paths += [(props.get("vehicle"), ln) for ln in _lines(local)]
        elif role == "imaging":
            imaging.append((props.get("vehicle"), tuple(_lines(local))))
    if not fields and cells:
        # A field of several parts may have been left out of plan.geojson: its cells make it.
        fields = _polygons(unary_union([c for c, _ in cells]))
    return Scene(
        frame=frame,
        fields=tuple(fields),
        nofly=tuple(nofly),
        cells=tuple(cells),
        lanes=tuple(lanes),
        paths=tuple(paths),
        imaging=tuple(imaging),
        launches=tuple(launches),
        summary=info,
        name=str(name or out_dir.resolve().name),
    )


# ----------------------------------------------------------------------------- figures


def _fmt_num(value: Any, digits: int = 0) -> str:
    if value is None:
        return "–"
    return f"{float(value):,.{digits}f}".replace(",", " ")


def vehicle_rows(info: dict) -> list[tuple[str, list[str]]]:
    """Per-vehicle figures as (label, one value per vehicle), as the CLI prints them."""
    vs = info.get("vehicles", [])

    def col(key: str, scale: float = 1.0, digits: int = 0) -> list[str]:
        out = []
        for v in vs:
            x = v.get(key)
            out.append("–" if x is None else _fmt_num(float(x) * scale, digits))
        return out

    rows = [
        ("altitude m", col("altitude_m")),
        ("transects", col("transects")),
        ("turns", col("turns")),
        ("path km", col("path_length_m", 1e-3, 2)),
        ("imaging km", col("imaging_length_m", 1e-3, 2)),
        ("flight min", col("flight_time_s", 1 / 60, 1)),
        ("photos", col("photos")),
        ("items", col("items")),
        ("sorties", [str(len(v.get("sorties", [])) or 1) for v in vs]),
    ]
    return rows


def _checks(info: dict) -> list[tuple[bool, str]]:
    out = []
    cov = info.get("coverage_fraction")
    rest = info.get("coverage_outside_nofly_fraction")
    if rest is not None:
        # the ground under no-fly zones cannot be imaged: the rule holds for the rest
        out.append(
            (
                rest >= COVERAGE_TARGET,
                f"coverage {100 * rest:.2f} % off no-fly (≥ {100 * COVERAGE_TARGET:g} %)",
            )
        )
    elif cov is not None:
        out.append(
            (cov >= COVERAGE_TARGET, f"coverage {100 * cov:.2f} % (≥ {100 * COVERAGE_TARGET:g} %)")
        )
    nofly = info.get("nofly_m")
    if nofly is not None:
        out.append((nofly == 0, f"{nofly:g} m flown in no-fly zones"))
    holes = info.get("hole_imaging_m")
    if holes is not None:
        out.append((holes == 0, f"{holes:g} m imaged over holes"))
    return out


def _title(scene: Scene) -> str:
    info = scene.summary
    parts = [scene.name]
    if info.get("strategy"):
        parts.append(str(info["strategy"]))
    cov = info.get("coverage_fraction")
    if cov is not None:
        parts.append(f"coverage {100 * cov:.2f} %")
    return " — ".join(parts)


def _subtitle(scene: Scene) -> str:
    info = scene.summary
    bits = []
    for key, label, unit in (
        ("lane_spacing_m", "lane spacing", "m"),
        ("turn_radius_m", "turn radius", "m"),
        ("altitude_m", "altitude", "m"),
        ("trigger_distance_m", "trigger every", "m"),
    ):
        if info.get(key) is not None:
            bits.append(f"{label} {round(float(info[key]), 1):g} {unit}")
    if info.get("cells") is not None:
        bits.append(f"{info['cells']} cell{'s' if info['cells'] != 1 else ''}")
    area = sum(f.area for f in scene.fields)
    if area:
        bits.append(f"field {area / 1e4:.1f} ha")
    n = len(info.get("vehicles", []))
    bits.append(f"{n} vehicle{'s' if n != 1 else ''}")
    return ", ".join(bits)


def _nice_length(target: float) -> float:
    """The largest 1, 2 or 5 x 10^k metres not above `target`."""
    if target <= 0:
        return 1.0
    k = math.floor(math.log10(target))
    for m in (5, 2, 1):
        if m * 10**k <= target:
            return float(m * 10**k)
    return float(10**k)


def _length_label(m: float) -> str:
    return f"{m / 1000:g} km" if m >= 1000 else f"{m:g} m"


def _swath(scene: Scene, vehicle: Any, legs: Sequence[LineString]) -> BaseGeometry | None:
    spacing = scene.summary.get("lane_spacing_m")
    if not spacing or not legs:
        return None
    # The ground each leg images: half a lane spacing either side, flat ends (DESIGN.md).
    return unary_union([leg.buffer(spacing / 2.0, cap_style="flat") for leg in legs])


def _flights(scene: Scene) -> list[Any]:
    """The ids of the paths drawn (vehicles, or "vehicle.sortie"), in order, once each."""
    ids = list(dict.fromkeys(v for v, _ in scene.paths))
    return ids or scene.vehicle_ids()


def _flight_label(vid: Any) -> str:
    if isinstance(vid, str) and "." in vid:
        return f"vehicle {_base_vehicle(vid)}, sortie {_sortie(vid)}: imaging legs"
    return f"vehicle {vid}: imaging legs"


def _launch_groups(launches: Sequence[Launch], near: float) -> list[list[Launch]]:
    """Launch points in groups of neighbours closer than `near`: one label per group."""
    groups: list[list[Launch]] = []
    for q in launches:
        for g in groups:
            if any(math.hypot(q.x - o.x, q.y - o.y) < near for o in g):
                g.append(q)
                break
        else:
            groups.append([q])
    return groups


def _climbs(scene: Scene) -> list[tuple[Any, LineString, Launch]]:
    """(vehicle id, path, launch) for each path that starts away from its vehicle's launch."""
    out = []
    for vid, line in scene.paths:
        for q in scene.launches:
            if q.vehicle is not None and q.vehicle == _base_vehicle(vid):
                x, y = line.coords[0][:2]
                if math.hypot(x - q.x, y - q.y) > 1.0:
                    out.append((vid, line, q))
                break
    return out


Box = tuple[float, float, float, float]


def _corner_boxes(a: tuple[float, float], b: tuple[float, float]) -> list[tuple[int, Box, Box]]:
    """(rank, box of size a, box of size b) in the map's four corners, in axes fractions."""
    m = 0.015

    def at(corner: int, w: float, h: float) -> Box:
        right, top = corner in (1, 3), corner in (2, 3)
        return (1 - m - w if right else m, 1 - m - h if top else m, w, h)

    # ranks: 0 bottom-left, 1 bottom-right, 2 top-left, 3 top-right
    return [(c, at(c, *a), at(c, *b)) for c in range(4)]


def _clutter(scene: Scene) -> list[tuple[BaseGeometry, float]]:
    """What a legend box must not hide, with weights: markers most, then lines and edges."""
    out: list[tuple[BaseGeometry, float]] = []
    out += [(shapely.Point(q.x, q.y), 1e9) for q in scene.launches]
    out += [(shapely.Point(line.coords[-1]), 1e9) for _, line in scene.paths]
    out += [(line, 1.0) for _, line in scene.paths]
    out += [(leg, 2.0) for _, legs in scene.imaging for leg in legs]
    out += [(p.boundary, 1.0) for p in (*scene.fields, *scene.nofly)]
    out += [(p, 1e-3) for p in (*scene.fields, *scene.nofly)]
    return out


def _clutter_in(clutter: list[tuple[BaseGeometry, float]], frac: Box, view: Box) -> float:
    """How much of the clutter a box (axes fractions of the view) covers."""
    x0, y0, w, h = view
    fx, fy, fw, fh = frac
    # Markers are drawn larger than points: grow the box by their radius.
    r = 0.02 * max(w, h)
    b = box(x0 + fx * w - r, y0 + fy * h - r, x0 + (fx + fw) * w + r, y0 + (fy + fh) * h + r)
    total = 0.0
    for g, weight in clutter:
        if not g.intersects(b):
            continue
        part = g.intersection(b)
        size = part.area if part.area else part.length
        total += weight * (size if size else 1.0)
    return total


def _gaps(scene: Scene, swaths: Sequence[BaseGeometry]) -> list[Polygon]:
    """The parts of the fields (holes excluded) that no swath images."""
    if not swaths or not scene.fields:
        return []
    # A grid-snapped difference: slivers of float noise along swath edges are not gaps.
    missed = shapely.set_precision(unary_union(scene.fields).difference(unary_union(swaths)), 0.01)
    return [p for p in _polygons(missed) if p.area > 1.0]


# ----------------------------------------------------------------------------- PNG


def _ring_path(poly: Polygon) -> Any:
    from matplotlib.path import Path as MPath

    verts: list[np.ndarray] = []
    codes: list[int] = []
    for ring in (poly.exterior, *poly.interiors):
        xy = np.asarray(ring.coords)
        if len(xy) < 3:
            continue
        verts.append(xy)
        codes += [MPath.MOVETO] + [MPath.LINETO] * (len(xy) - 2) + [MPath.CLOSEPOLY]
    return MPath(np.concatenate(verts), codes)


def _add_polys(ax: Any, polys: Iterable[Polygon], **kw: Any) -> None:
    from matplotlib.patches import PathPatch

    for p in polys:
        if not p.is_empty:
            ax.add_patch(PathPatch(_ring_path(p), **kw))


def _shade(colour: str, sortie: int) -> str:
    """A vehicle's colour for one of its sorties: the first as is, then darker, lighter, ..."""
    rgb = [int(colour[i : i + 2], 16) for i in (1, 3, 5)]
    step = (sortie - 1) % 5
    if step in (1, 3):  # darker
        f = 0.55 if step == 1 else 0.3
        rgb = [round(c * f) for c in rgb]
    elif step in (2, 4):  # lighter
        f = 0.45 if step == 2 else 0.7
        rgb = [round(c + (255 - c) * f) for c in rgb]
    return "#" + "".join(f"{c:02x}" for c in rgb)


def render_png(out_dir: Path, path: Path | None = None) -> Path:
    """Draw the output directory's plan as a PNG map (default out_dir/preview.png)."""
    # The Agg canvas is bound to this figure alone: no pyplot, no display, no global backend.
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import FancyArrowPatch, Patch, Rectangle

    out_dir = Path(out_dir)
    path = Path(path) if path is not None else out_dir / "preview.png"
    scene = load_scene(out_dir)
    info = scene.summary
    w_px, h_px = PNG_SIZE_PX

    with matplotlib.rc_context({"font.family": "DejaVu Sans", "hatch.linewidth": 0.8}):
        fig = Figure(figsize=(w_px / _DPI, h_px / _DPI), dpi=_DPI, facecolor="white")
        FigureCanvasAgg(fig)
        ax = fig.add_axes((0.045, 0.05, 0.645, 0.845))
        side = fig.add_axes((0.715, 0.05, 0.27, 0.845))
        side.set_axis_off()

        # field, holes, no-fly zones
        _add_polys(ax, scene.fields, facecolor=FIELD_FILL, edgecolor="none", zorder=1)
        cells_by_vehicle: dict[Any, list[Polygon]] = {}
        for cell, v in scene.cells:
            cells_by_vehicle.setdefault(scene.cell_vehicle(v), []).append(cell)
        team = len(scene.vehicle_ids()) > 1
        if team:
            for v, cs in cells_by_vehicle.items():
                col = scene.colour(v) if v is not None else "#888888"
                _add_polys(ax, cs, facecolor=col, alpha=0.10, edgecolor="none", zorder=2)
        # the imaged ground, and what of the field it misses, outlined so that slivers show
        swaths = []
        for vid, legs in scene.imaging:
            sw = _swath(scene, vid, legs)
            if sw is not None:
                swaths.append(sw)
                col = scene.path_colour(vid)
                _add_polys(ax, _polygons(sw), facecolor=col, alpha=0.16, edgecolor="none", zorder=3)
        gaps = _gaps(scene, swaths)
        _add_polys(ax, gaps, facecolor=GAP_COLOUR, edgecolor=GAP_COLOUR, lw=1.0, zorder=5)
        for v, cs in cells_by_vehicle.items():
            col = scene.colour(v) if v is not None else "#888888"
            _add_polys(
                ax,
                cs,
                facecolor="none",
                edgecolor=col,
                linewidth=2.2 if team else 1.3,
                linestyle="-" if team else (0, (6, 4)),
                zorder=4,
            )
        _add_polys(
            ax, scene.holes, facecolor="white", edgecolor=HOLE_EDGE, hatch="..", lw=1.2, zorder=5
        )
        _add_polys(ax, scene.fields, facecolor="none", edgecolor=FIELD_EDGE, lw=2.4, zorder=6)
        _add_polys(
            ax,
            scene.nofly,
            facecolor=(0.84, 0.15, 0.16, 0.12),
            edgecolor=NOFLY_COLOUR,
            hatch="///",
            lw=2.0,
            zorder=6,
        )

        # lanes, paths (turns and transit thin), imaging legs thick with their direction
        for lane in scene.lanes:
            xy = np.asarray(lane.coords)
            ax.plot(xy[:, 0], xy[:, 1], color=LANE_COLOUR, lw=0.6, ls=(0, (2, 2)), zorder=7)
        for vid, line in scene.paths:
            xy = np.asarray(line.coords)
            col = scene.path_colour(vid)
            ax.plot(xy[:, 0], xy[:, 1], color=col, lw=1.1, zorder=8, solid_joinstyle="round")
        x0, y0, x1, y1 = scene.bounds()
        extent = max(x1 - x0, y1 - y0, 1.0)
        for vid, legs in scene.imaging:
            col = scene.path_colour(vid)
            for leg in legs:
                xy = np.asarray(leg.coords)
                ax.plot(xy[:, 0], xy[:, 1], color=col, lw=3.6, zorder=9, solid_capstyle="butt")
                if leg.length > 0.04 * extent:
                    mid = leg.interpolate(0.5, normalized=True)
                    ahead = leg.interpolate(0.5 + 0.01 * extent / leg.length, normalized=True)
                    ax.add_patch(
                        FancyArrowPatch(
                            (mid.x, mid.y),
                            (ahead.x, ahead.y),
                            arrowstyle="-|>,head_length=8,head_width=4.5",
                            color="white",
                            lw=0,
                            zorder=10,
                            mutation_scale=1,
                        )
                    )

        # launch points, starts and ends
        arrow_len = 0.06 * extent
        for vid, line, q in _climbs(scene):
            col = scene.path_colour(vid)
            x, y = line.coords[0][:2]
            ax.plot([q.x, x], [q.y, y], color=col, lw=1.1, ls=(0, (4, 3)), zorder=8)
        for vid, line in scene.paths:
            col = scene.path_colour(vid)
            end = line.coords[-1]
            ax.plot(*end, marker="s", ms=19, mfc="white", mec=col, mew=2.2, zorder=12)
        for q in scene.launches:
            col = scene.colour(q.vehicle) if q.vehicle is not None else "black"
            if q.heading is not None:
                tip = (q.x + arrow_len * math.cos(q.heading), q.y + arrow_len * math.sin(q.heading))
                ax.add_patch(
                    FancyArrowPatch(
                        (q.x, q.y),
                        tip,
                        arrowstyle="-|>,head_length=10,head_width=5",
                        color="black",
                        lw=2.0,
                        zorder=13,
                        mutation_scale=1,
                    )
                )
            ax.plot(q.x, q.y, marker="o", ms=13, mfc=col, mec="black", mew=1.8, zorder=14)
        for group in _launch_groups(scene.launches, 0.05 * extent):
            ids = [q.id for q in group if q.id]
            q = group[0]
            ax.annotate(
                "launch " + ", ".join(ids) if ids else "launch",
                (q.x, q.y),
                xytext=(9, -16),
                textcoords="offset points",
                fontsize=10,
                zorder=15,
                bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.8},
            )
        if len(scene.cells) > 1:
            for k, (cell, v) in enumerate(scene.cells):
                pt = cell.representative_point()
                col = scene.colour(scene.cell_vehicle(v)) if scene.cell_vehicle(v) else "#555"
                ax.text(
                    pt.x, pt.y, f"C{k + 1}", color=col, fontsize=9, ha="center", va="center",
                    fontweight="bold", zorder=11,
                    bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": col, "alpha": 0.85},
                )  # fmt: skip

        # frame of the map: equal metres, a margin, scale bar, north arrow
        pad = 0.05 * extent
        # Limits with the axes' own aspect ratio: one metre is as long east as north.
        bw, bh_in = ax.get_position().width * w_px, ax.get_position().height * h_px
        dx, dy = x1 - x0 + 2 * pad, y1 - y0 + 2 * pad
        dx, dy = max(dx, dy * bw / bh_in), max(dy, dx * bh_in / bw)
        cx_m, cy_m = (x0 + x1) / 2, (y0 + y1) / 2
        ax.set_xlim(cx_m - dx / 2, cx_m + dx / 2)
        ax.set_ylim(cy_m - dy / 2, cy_m + dy / 2)
        ax.set_aspect("equal", adjustable="box")
        ax.grid(True, color="#cccccc", lw=0.5, zorder=0)
        ax.set_axisbelow(True)
        ax.tick_params(labelsize=8, colors="#555555")
        ax.set_xlabel("east of map centre (m)", fontsize=9, color="#555555")
        ax.set_ylabel("north of map centre (m)", fontsize=9, color="#555555")
        vx0, vx1 = ax.get_xlim()
        vy0, vy1 = ax.get_ylim()
        vw, vh = vx1 - vx0, vy1 - vy0
        bar = _nice_length(0.22 * vw)
        # Scale bar and north arrow go into the emptiest corners, so they hide nothing.
        corners = _corner_boxes((bar / vw + 0.04, 0.075), (0.07, 0.14))
        clutter = _clutter(scene)
        sb_corner = min(
            corners, key=lambda c: (_clutter_in(clutter, c[1], (vx0, vy0, vw, vh)), c[0])
        )
        free = [c for c in corners if c[0] != sb_corner[0]]
        n_corner = min(free, key=lambda c: (_clutter_in(clutter, c[2], (vx0, vy0, vw, vh)), -c[0]))
        fx, fy, fw, fh = sb_corner[1]
        ax.add_patch(
            Rectangle(
                (fx, fy), fw, fh, transform=ax.transAxes, fc="white", ec="#999999", alpha=0.9,
                zorder=20,
            )
        )  # fmt: skip
        bx, by = vx0 + (fx + 0.02) * vw, vy0 + (fy + 0.02) * vh
        bh = 0.008 * vh
        for k in range(4):
            ax.add_patch(
                Rectangle(
                    (bx + k * bar / 4, by),
                    bar / 4,
                    bh,
                    fc="black" if k % 2 == 0 else "white",
                    ec="black",
                    lw=0.8,
                    zorder=21,
                )
            )
        ax.text(bx, by + 2 * bh, "0", fontsize=9, ha="center", va="bottom", zorder=21)
        ax.text(
            bx + bar, by + 2 * bh, _length_label(bar), fontsize=9, ha="center", va="bottom",
            zorder=21,
        )  # fmt: skip
        nx, ny, nw, nh = n_corner[2]
        ax.add_patch(
            Rectangle(
                (nx, ny), nw, nh, transform=ax.transAxes, fc="white", ec="none", alpha=0.8,
                zorder=20,
            )
        )  # fmt: skip
        ax.annotate(
            "",
            xy=(nx + nw / 2, ny + nh - 0.01),
            xytext=(nx + nw / 2, ny + 0.045),
            xycoords="axes fraction",
            arrowprops={"arrowstyle": "-|>,head_length=1.2,head_width=0.6", "lw": 2.5, "fc": "k"},
            zorder=21,
        )
        ax.text(
            nx + nw / 2, ny + 0.005, "N", transform=ax.transAxes, fontsize=15,
            fontweight="bold", ha="center", va="bottom", zorder=21,
        )  # fmt: skip

        # title and checks
        fig.text(0.045, 0.965, _title(scene), fontsize=19, fontweight="bold", va="center")
        fig.text(0.045, 0.925, _subtitle(scene), fontsize=11.5, color="#333333", va="center")
        checks = _checks(info)
        cx = 0.715
        for ok, text in checks:
            fig.text(
                cx, 0.925 - 0.028 * checks.index((ok, text)), ("✓ " if ok else "✗ ") + text,
                fontsize=11.5, color="#1a7f1a" if ok else NOFLY_COLOUR, va="center",
                fontweight="bold",
            )  # fmt: skip

        # legend of layers
        handles: list[Any] = [
            Patch(fc=FIELD_FILL, ec=FIELD_EDGE, lw=2, label="field"),
        ]
        if scene.holes:
            handles.append(Patch(fc="white", ec=HOLE_EDGE, hatch="..", label="hole (not imaged)"))
        if scene.nofly:
            handles.append(
                Patch(
                    fc=(0.84, 0.15, 0.16, 0.12), ec=NOFLY_COLOUR, hatch="///", label="no-fly zone"
                )
            )
        if len(scene.cells) > 1 or (team and scene.cells):
            col = scene.colour(scene.vehicle_ids()[0]) if scene.vehicle_ids() else "#888"
            handles.append(
                Patch(
                    fc="none",
                    ec=col,
                    ls="-" if team else (0, (6, 4)),
                    lw=1.5,
                    label="cell boundary" + (" (coloured by vehicle)" if team else ""),
                )
            )
        if scene.lanes:
            handles.append(Line2D([], [], color=LANE_COLOUR, lw=0.8, ls=(0, (2, 2)), label="lane"))
        for vid in _flights(scene):
            handles.append(
                Line2D([], [], color=scene.path_colour(vid), lw=3.6, label=_flight_label(vid))
            )
        if scene.paths:
            col = scene.colour(scene.vehicle_ids()[0])
            handles.append(Line2D([], [], color=col, lw=1.1, label="turns and transit (thin)"))
        if _climbs(scene):
            col = scene.colour(scene.vehicle_ids()[0])
            handles.append(
                Line2D([], [], color=col, lw=1.1, ls=(0, (4, 3)), label="take-off climb")
            )
        if swaths:
            col = scene.colour(scene.vehicle_ids()[0])
            handles.append(Patch(fc=col, alpha=0.25, ec="none", label="imaged ground (swath)"))
            area = sum(g.area for g in gaps)
            field_area = sum(f.area for f in scene.fields) or 1.0
            handles.append(
                Patch(
                    fc=GAP_COLOUR,
                    ec=GAP_COLOUR,
                    label=f"not imaged: {area:,.0f} m² ({100 * area / field_area:.2f} %)".replace(
                        ",", " "
                    ),
                )
            )
        if scene.launches:
            handles.append(
                Line2D(
                    [],
                    [],
                    marker="o",
                    ms=10,
                    mfc="#dddddd",
                    mec="black",
                    mew=1.5,
                    ls="none",
                    label="launch point, arrow = take-off heading",
                )  # fmt: skip
            )
        if scene.paths:
            handles.append(
                Line2D(
                    [],
                    [],
                    marker="s",
                    ms=8,
                    mfc="white",
                    mec="black",
                    mew=1.8,
                    ls="none",
                    label="landing / end of mission",
                )  # fmt: skip
            )
        leg = side.legend(
            handles=handles,
            loc="upper left",
            bbox_to_anchor=(0.0, 0.885),
            frameon=False,
            fontsize=10.5,
            handlelength=2.6,
            borderaxespad=0.0,
        )
        leg.set_zorder(5)

        # per-vehicle figures
        rows = vehicle_rows(info)
        ids = [v.get("id") for v in info.get("vehicles", [])]
        if ids:
            fig.canvas.draw()
            bb = leg.get_window_extent().transformed(side.transAxes.inverted())
            top = bb.y0 - 0.04
            side.text(0.0, top, "per vehicle", fontsize=12, fontweight="bold", va="top")
            ncol = len(ids)
            xs = [0.0] + [0.42 + (0.58 / ncol) * (k + 1) for k in range(ncol)]
            dy = 0.032
            y = top - 0.045
            for k, vid in enumerate(ids):
                side.text(
                    xs[k + 1], y, f"vehicle {vid}", fontsize=10.5, ha="right", va="top",
                    color=scene.colour(vid), fontweight="bold",
                )  # fmt: skip
            for label, values in rows:
                y -= dy
                side.text(xs[0], y, label, fontsize=10.5, va="top")
                for k, val in enumerate(values):
                    side.text(xs[k + 1], y, val, fontsize=10.5, ha="right", va="top")
            multi = [
                (v.get("id"), j, s)
                for v in info.get("vehicles", [])
                if len(v.get("sorties", [])) > 1
                for j, s in enumerate(v["sorties"])
            ]
            if multi:
                y -= 1.6 * dy
                side.text(0.0, y, "sorties", fontsize=12, fontweight="bold", va="top")
                for vid, j, s in multi:
                    y -= dy
                    side.text(
                        0.0, y,
                        f"{s.get('plan')}: {s.get('items')} items, "
                        f"{_fmt_num(s.get('path_length_m', 0) / 1000, 2)} km",
                        fontsize=9.5, va="top", color=scene.path_colour(f"{vid}.{j + 1}"),
                        fontweight="bold",
                    )  # fmt: skip

        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=_DPI, metadata={"Software": None})
    write_bytes_atomic(path, buf.getvalue())
    return path


# ----------------------------------------------------------------------------- HTML


def _n(v: float) -> str:
    # Decimetres are plenty on a map, and keep the page small and stable.
    s = f"{v:.1f}"
    return "0.0" if s == "-0.0" else s


def _svg_points(coords: Iterable[Sequence[float]]) -> str:
    # SVG's y grows downwards; north is up on the page.
    return " ".join(f"{_n(x)},{_n(-y)}" for x, y, *_ in coords)


def _arrow_head(leg: LineString, extent: float) -> list[tuple[float, float]] | None:
    """A small triangle at the middle of a leg, pointing the way it is flown."""
    if leg.length <= 0.04 * extent:
        return None
    mid = leg.interpolate(0.5, normalized=True)
    ahead = leg.interpolate(0.5 + 0.004 * extent / leg.length, normalized=True)
    a = math.atan2(ahead.y - mid.y, ahead.x - mid.x)
    size = extent / 110.0
    tip = (mid.x + size * math.cos(a), mid.y + size * math.sin(a))
    return [
        tip,
        (mid.x + 0.45 * size * math.cos(a + 2.2), mid.y + 0.45 * size * math.sin(a + 2.2)),
        (mid.x + 0.45 * size * math.cos(a - 2.2), mid.y + 0.45 * size * math.sin(a - 2.2)),
    ]


def _svg_poly_d(poly: Polygon) -> str:
    parts = []
    for ring in (poly.exterior, *poly.interiors):
        parts.append("M" + _svg_points(ring.coords[:-1]) + "Z")
    return " ".join(parts)


def _esc(text: Any) -> str:
    return html.escape(str(text), quote=True)


def _layer(lid: str, body: list[str]) -> str:
    # One checkbox shows or hides every group of its class (the field's fill and its outline).
    return f'<g class="layer layer-{lid}">\n' + "\n".join(body) + "\n</g>"


_CSS = """
body { margin: 0; font-family: sans-serif; display: flex; height: 100vh; color: #222; }
#mapbox { flex: 1; position: relative; background: #fafafa; }
#map { width: 100%; height: 100%; cursor: grab; display: block; }
#map.dragging { cursor: grabbing; }
#side { width: 360px; overflow-y: auto; padding: 12px 16px; border-left: 1px solid #ccc; }
h1 { font-size: 17px; margin: 0 0 4px 0; }
p.sub { font-size: 12px; color: #444; margin: 0 0 10px 0; }
.ok { color: #1a7f1a; font-weight: bold; } .bad { color: #d62728; font-weight: bold; }
table { border-collapse: collapse; font-size: 13px; margin: 6px 0 12px 0; }
td, th { padding: 2px 8px; text-align: right; } td:first-child, th:first-child { text-align: left; }
label { display: block; font-size: 13px; }
.sw { display: inline-block; width: 22px; height: 10px; margin-right: 6px; vertical-align: middle; }
#scale { position: absolute; left: 14px; bottom: 14px; background: rgba(255,255,255,.9);
  padding: 4px 8px; font-size: 12px; border: 1px solid #999; }
#scalebar { height: 6px; border: 1px solid #000; border-top: none; margin-top: 2px; }
#north { position: absolute; right: 16px; top: 10px; font: bold 18px sans-serif;
  text-align: center; line-height: 1; }
#hint { position: absolute; left: 14px; top: 10px; font-size: 12px; color: #666; }
"""

_JS = """
(function () {
  var svg = document.getElementById('map');
  var vb = svg.viewBox.baseVal;
  var home = [vb.x, vb.y, vb.width, vb.height];
  function pt(e) {
    var p = svg.createSVGPoint(); p.x = e.clientX; p.y = e.clientY;
    return p.matrixTransform(svg.getScreenCTM().inverse());
  }
  function scale() {
    var m = svg.getScreenCTM(); if (!m) { return; }
    var metres = 150 / m.a, k = Math.pow(10, Math.floor(Math.log10(metres)));
    var nice = [5, 2, 1].map(function (f) { return f * k; }).filter(function (v) {
      return v <= metres; })[0] || k;
    document.getElementById('scalebar').style.width = (nice * m.a) + 'px';
    document.getElementById('scaletext').textContent =
      nice >= 1000 ? (nice / 1000) + ' km' : nice + ' m';
  }
  svg.addEventListener('wheel', function (e) {
    e.preventDefault();
    var p = pt(e), f = e.deltaY > 0 ? 1.25 : 0.8;
    vb.x = p.x - (p.x - vb.x) * f; vb.y = p.y - (p.y - vb.y) * f;
    vb.width *= f; vb.height *= f; scale();
  }, {passive: false});
  var drag = null;
  svg.addEventListener('pointerdown', function (e) {
    drag = pt(e); svg.classList.add('dragging'); svg.setPointerCapture(e.pointerId);
  });
  svg.addEventListener('pointermove', function (e) {
    if (!drag) { return; }
    var p = pt(e); vb.x -= p.x - drag.x; vb.y -= p.y - drag.y;
  });
  function stop() { drag = null; svg.classList.remove('dragging'); }
  svg.addEventListener('pointerup', stop); svg.addEventListener('pointercancel', stop);
  svg.addEventListener('dblclick', function () {
    vb.x = home[0]; vb.y = home[1]; vb.width = home[2]; vb.height = home[3]; scale();
  });
  var boxes = document.querySelectorAll('input[data-layer]');
  Array.prototype.forEach.call(boxes, function (box) {
    box.addEventListener('change', function () {
      var gs = document.querySelectorAll('.layer-' + box.getAttribute('data-layer'));
      Array.prototype.forEach.call(gs, function (g) {
        g.style.display = box.checked ? '' : 'none';
      });
    });
  });
  window.addEventListener('resize', scale); scale();
})();
"""


def _svg(scene: Scene) -> tuple[str, list[tuple[str, str, str]]]:
    """The map as inline SVG (local metres, north up) and its (layer, label, swatch) toggles."""
    x0, y0, x1, y1 = scene.bounds()
    extent = max(x1 - x0, y1 - y0, 1.0)
    pad = 0.05 * extent
    vb = f"{_n(x0 - pad)} {_n(-y1 - pad)} {_n(x1 - x0 + 2 * pad)} {_n(y1 - y0 + 2 * pad)}"
    ns = "vector-effect:non-scaling-stroke"
    hatch = max(extent / 120.0, 1.0)
    defs = (
        "<defs>"
        f'<pattern id="hatch-nofly" patternUnits="userSpaceOnUse" width="{_n(hatch)}" '
        f'height="{_n(hatch)}" patternTransform="rotate(45)">'
        f'<rect width="{_n(hatch)}" height="{_n(hatch)}" fill="{NOFLY_COLOUR}" '
        'fill-opacity="0.12"/>'
        f'<line x1="0" y1="0" x2="0" y2="{_n(hatch)}" stroke="{NOFLY_COLOUR}" '
        f'stroke-width="{_n(hatch / 4)}"/></pattern>'
        f'<pattern id="hatch-hole" patternUnits="userSpaceOnUse" width="{_n(hatch)}" '
        f'height="{_n(hatch)}"><rect width="{_n(hatch)}" height="{_n(hatch)}" fill="white"/>'
        f'<circle cx="{_n(hatch / 2)}" cy="{_n(hatch / 2)}" r="{_n(hatch / 8)}" '
        f'fill="{HOLE_EDGE}"/></pattern>'
        "</defs>"
    )
    layers: list[str] = []
    toggles: list[tuple[str, str, str]] = []
    first = scene.colour(scene.vehicle_ids()[0]) if scene.vehicle_ids() else "#888888"

    def poly_el(p: Polygon, style: str, title: str) -> str:
        return (
            f'<path d="{_svg_poly_d(p)}" fill-rule="evenodd" style="{style}">'
            f"<title>{_esc(title)}</title></path>"
        )

    area = sum(f.area for f in scene.fields)
    field_title = f"field {scene.name}: {area / 1e4:.2f} ha"
    body = [poly_el(f, f"fill:{FIELD_FILL};stroke:none", field_title) for f in scene.fields]
    layers.append(_layer("field", body))
    toggles.append(("field", "field", f"background:{FIELD_FILL};border:2px solid {FIELD_EDGE}"))

    team = len(scene.vehicle_ids()) > 1
    if scene.cells:
        body = []
        for k, (cell, v) in enumerate(scene.cells):
            cv = scene.cell_vehicle(v)
            col = scene.colour(cv) if cv is not None else "#888888"
            dash = "" if team else "stroke-dasharray:6 4;"
            who = f", vehicle {cv}" if cv is not None else ""
            body.append(
                poly_el(
                    cell,
                    f"fill:{col};fill-opacity:{0.12 if team else 0};stroke:{col};"
                    f"stroke-width:1.5;{dash}{ns}",
                    f"cell {k + 1}{who}: {cell.area / 1e4:.2f} ha",
                )
            )
        layers.append(_layer("cells", body))
        toggles.append(
            (
                "cells",
                "cells (coloured by vehicle)",
                f"border:2px {'solid' if team else 'dashed'} {first}",
            )
        )

    body = []
    swaths = []
    for vid, legs in scene.imaging:
        sw = _swath(scene, vid, legs)
        if sw is not None:
            swaths.append(sw)
            col = scene.path_colour(vid)
            body += [
                poly_el(p, f"fill:{col};fill-opacity:0.16;stroke:none", f"vehicle {vid} swath")
                for p in _polygons(sw)
            ]
    if body:
        layers.append(_layer("swath", body))
        toggles.append(("swath", "imaged ground (swath)", f"background:{first};opacity:0.3"))
    gaps = _gaps(scene, swaths)
    gap_area = sum(g.area for g in gaps)
    if gaps:
        body = [
            poly_el(
                g,
                f"fill:{GAP_COLOUR};stroke:{GAP_COLOUR};stroke-width:1;{ns}",
                f"not imaged: {g.area:.0f} m²",
            )
            for g in gaps
        ]
        layers.append(_layer("gaps", body))
        toggles.append(
            ("gaps", f"ground not imaged: {gap_area:.0f} m²", f"background:{GAP_COLOUR}")
        )

    if scene.holes:
        body = [
            poly_el(
                h,
                f"fill:url(#hatch-hole);stroke:{HOLE_EDGE};stroke-width:1.5;{ns}",
                f"hole {k + 1} (not imaged): {h.area / 1e4:.2f} ha",
            )
            for k, h in enumerate(scene.holes)
        ]
        layers.append(_layer("holes", body))
        toggles.append(
            ("holes", "holes (not imaged)", f"background:white;border:2px solid {HOLE_EDGE}")
        )
    body = [
        poly_el(f, f"fill:none;stroke:{FIELD_EDGE};stroke-width:2.5;{ns}", field_title)
        for f in scene.fields
    ]
    layers.append(_layer("field", body))
    if scene.nofly:
        body = [
            poly_el(
                z,
                f"fill:url(#hatch-nofly);stroke:{NOFLY_COLOUR};stroke-width:2;{ns}",
                f"no-fly zone {k + 1}: {z.area / 1e4:.2f} ha",
            )
            for k, z in enumerate(scene.nofly)
        ]
        layers.append(_layer("nofly", body))
        toggles.append(
            ("nofly", "no-fly zones", f"background:#f6d0d0;border:2px solid {NOFLY_COLOUR}")
        )

    if scene.lanes:
        body = [
            f'<polyline points="{_svg_points(ln.coords)}" style="fill:none;stroke:{LANE_COLOUR};'
            f'stroke-width:0.8;stroke-dasharray:3 3;{ns}">'
            f"<title>lane {k + 1}: {ln.length:.0f} m</title></polyline>"
            for k, ln in enumerate(scene.lanes)
        ]
        layers.append(_layer("lanes", body))
        toggles.append(("lanes", "lanes", f"border-top:1px dashed {LANE_COLOUR};height:0"))

    if scene.paths:
        body = []
        for vid, line in scene.paths:
            col = scene.path_colour(vid)
            body.append(
                f'<polyline points="{_svg_points(line.coords)}" style="fill:none;stroke:{col};'
                f'stroke-width:1.2;stroke-linejoin:round;{ns}">'
                f"<title>vehicle {_esc(vid)} flight path: {line.length / 1000:.2f} km</title>"
                "</polyline>"
            )
            ex, ey = line.coords[-1][:2]
            s = extent / 45.0
            body.append(
                f'<rect x="{_n(ex - s / 2)}" y="{_n(-ey - s / 2)}" width="{_n(s)}" '
                f'height="{_n(s)}" style="fill:white;stroke:{col};stroke-width:2;{ns}">'
                f"<title>vehicle {_esc(vid)}: landing / end of mission</title></rect>"
            )
        for vid, line, q in _climbs(scene):
            x, y = line.coords[0][:2]
            body.append(
                f'<line x1="{_n(q.x)}" y1="{_n(-q.y)}" x2="{_n(x)}" y2="{_n(-y)}" '
                f'style="stroke:{scene.path_colour(vid)};stroke-width:1.2;stroke-dasharray:5 4;'
                f'{ns}"><title>vehicle {_esc(vid)}: take-off climb</title></line>'
            )
        layers.append(_layer("paths", body))
        toggles.append(
            (
                "paths",
                "flight paths: turns, transit, take-off climb",
                f"border-top:1px solid {first};height:0",
            )
        )

    if scene.imaging:
        body = []
        for vid, legs in scene.imaging:
            col = scene.path_colour(vid)
            for k, leg in enumerate(legs):
                body.append(
                    f'<polyline points="{_svg_points(leg.coords)}" style="fill:none;stroke:{col};'
                    f'stroke-width:4;{ns}"><title>vehicle {_esc(vid)} imaging leg {k + 1}: '
                    f"{leg.length:.0f} m</title></polyline>"
                )
                tri = _arrow_head(leg, extent)
                if tri is not None:
                    body.append(f'<polygon points="{_svg_points(tri)}" style="fill:white"/>')
        layers.append(_layer("imaging", body))
        toggles.append(
            ("imaging", "imaging legs (arrow: direction)", f"background:{first};height:4px")
        )

    if scene.launches:
        body = []
        r = extent / 110.0
        for q in scene.launches:
            col = scene.colour(q.vehicle) if q.vehicle is not None else "#dddddd"
            hd = (
                ""
                if q.heading is None
                else f", heading {(90 - math.degrees(q.heading)) % 360:.0f}°"
            )
            title = f"launch {q.id or ''}{hd}".replace("  ", " ")
            if q.heading is not None:
                L = 0.06 * extent
                tx, ty = q.x + L * math.cos(q.heading), q.y + L * math.sin(q.heading)
                a = q.heading
                h1 = (tx - r * math.cos(a - 0.45), ty - r * math.sin(a - 0.45))
                h2 = (tx - r * math.cos(a + 0.45), ty - r * math.sin(a + 0.45))
                body.append(
                    f'<line x1="{_n(q.x)}" y1="{_n(-q.y)}" x2="{_n(tx)}" y2="{_n(-ty)}" '
                    f'style="stroke:black;stroke-width:2;{ns}"/>'
                    f'<polygon points="{_svg_points([(tx, ty), h1, h2])}" style="fill:black"/>'
                )
            body.append(
                f'<circle cx="{_n(q.x)}" cy="{_n(-q.y)}" r="{_n(r * 0.7)}" '
                f'style="fill:{col};stroke:black;stroke-width:1.8;{ns}">'
                f"<title>{_esc(title)}</title></circle>"
            )
        layers.append(_layer("launches", body))
        toggles.append(
            (
                "launches",
                "launch points, arrow: take-off heading; square: landing",
                "background:#ccc;border:1px solid black;border-radius:6px;width:10px",
            )
        )

    svg = (
        f'<svg id="map" xmlns="http://www.w3.org/2000/svg" viewBox="{vb}" '
        'preserveAspectRatio="xMidYMid meet">\n' + defs + "\n" + "\n".join(layers) + "\n</svg>"
    )
    return svg, toggles


def render_html(out_dir: Path, path: Path | None = None) -> Path:
    """Write the output directory's plan as a self-contained offline HTML map (preview.html)."""
    out_dir = Path(out_dir)
    path = Path(path) if path is not None else out_dir / "preview.html"
    scene = load_scene(out_dir)
    info = scene.summary
    svg, toggles = _svg(scene)
    ids = [v.get("id") for v in info.get("vehicles", [])]
    head_cells = "".join(
        f'<th><span class="sw" style="background:{scene.colour(v)}"></span>vehicle {_esc(v)}</th>'
        for v in ids
    )
    rows = "".join(
        f"<tr><td>{_esc(label)}</td>" + "".join(f"<td>{_esc(x)}</td>" for x in values) + "</tr>"
        for label, values in vehicle_rows(info)
    )
    table = f"<table><tr><th></th>{head_cells}</tr>{rows}</table>" if ids else ""
    checks = "".join(
        f'<div class="{"ok" if ok else "bad"}">{"✓" if ok else "✗"} {_esc(text)}</div>'
        for ok, text in _checks(info)
    )
    boxes = "".join(
        f'<label><input type="checkbox" checked="checked" data-layer="{lid}"/> '
        f'<span class="sw" style="{style}"></span>{_esc(label)}</label>'
        for lid, label, style in toggles
    )
    sorties = "".join(
        f"<li>{_esc(s.get('plan'))}: {_esc(s.get('items'))} items, "
        f"{_fmt_num(s.get('path_length_m', 0) / 1000, 2)} km</li>"
        for v in info.get("vehicles", [])
        for s in v.get("sorties", [])
    )
    page = f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8"/>
<meta name="viewport" content="width=device-width, initial-scale=1"/>
<title>{_esc(_title(scene))}</title>
<style>{_CSS}</style>
</head>
<body>
<div id="mapbox">
{svg}
<div id="hint">wheel: zoom · drag: pan · double-click: whole plan · hover: details</div>
<div id="north">▲<br/>N</div>
<div id="scale"><span id="scaletext">scale</span><div id="scalebar"></div></div>
</div>
<div id="side">
<h1>{_esc(_title(scene))}</h1>
<p class="sub">{_esc(_subtitle(scene))}</p>
{checks}
<h2 style="font-size:14px">per vehicle</h2>
{table}
<h2 style="font-size:14px">mission files</h2>
<ul style="font-size:12px;padding-left:18px">{sorties}</ul>
<h2 style="font-size:14px">layers</h2>
{boxes}
</div>
<script>/*<![CDATA[*/{_JS}/*]]>*/</script>
</body>
</html>
"""
    write_text_atomic(path, page)
    return path

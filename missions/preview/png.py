"""preview.png: the scene drawn with matplotlib on an Agg canvas of its own (no pyplot).

matplotlib is imported inside :func:`draw_png` alone: planning (without --preview), the other
commands and the CLI's start never pay for it (about 0.2 s), only a run that draws a PNG.
"""

from __future__ import annotations

import io
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon, box
from shapely.geometry.base import BaseGeometry

from missions.files.atomic import write_bytes_atomic
from missions.preview.scene import (
    FIELD_EDGE,
    FIELD_FILL,
    GAP_COLOUR,
    HOLE_EDGE,
    LANE_COLOUR,
    NOFLY_COLOUR,
    Launch,
    Scene,
    base_vehicle,
    fmt_num,
    load_scene,
    polygons,
    sortie_of,
)

PNG_SIZE_PX = (1600, 1200)
_DPI = 100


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


def _flight_label(vid: Any) -> str:
    if isinstance(vid, str) and "." in vid:
        return f"vehicle {base_vehicle(vid)}, sortie {sortie_of(vid)}: imaging legs"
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


def draw_png(scene: Scene) -> bytes:
    """The scene as a PNG map, PNG_SIZE_PX pixels, with no timestamp or version in it."""
    # The Agg canvas is bound to this figure alone: no pyplot, no display, no global backend.
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    w_px, h_px = PNG_SIZE_PX
    with matplotlib.rc_context({"font.family": "DejaVu Sans", "hatch.linewidth": 0.8}):
        fig = Figure(figsize=(w_px / _DPI, h_px / _DPI), dpi=_DPI, facecolor="white")
        FigureCanvasAgg(fig)
        if scene.profiles:
            # the map above, each vehicle's altitude over the ground below
            ax = fig.add_axes((0.045, 0.30, 0.645, 0.595))
            _draw_profiles(fig.add_axes((0.06, 0.05, 0.63, 0.18)), scene)
        else:
            ax = fig.add_axes((0.045, 0.05, 0.645, 0.845))
        side = fig.add_axes((0.715, 0.05, 0.27, 0.845))
        side.set_axis_off()
        # Artists of equal zorder are drawn in the order they are added: keep these in order.
        _draw_areas(ax, scene)
        _draw_lines(ax, scene)
        _draw_marks(ax, scene)
        _draw_frame(ax, scene)
        _draw_header(fig, scene)
        leg = _draw_legend(side, scene)
        _draw_figures(fig, side, leg, scene)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=_DPI, metadata={"Software": None})
    return buf.getvalue()


def render_png(out_dir: Path, path: Path | None = None, scene: Scene | None = None) -> Path:
    """Draw the output directory's plan as a PNG map (default out_dir/preview.png)."""
    out_dir = Path(out_dir)
    path = Path(path) if path is not None else out_dir / "preview.png"
    write_bytes_atomic(path, draw_png(scene if scene is not None else load_scene(out_dir)))
    return path


def _draw_profiles(ax: Any, scene: Scene) -> None:
    """Ground and flight altitude (m AMSL) along each vehicle's path from its launch point."""
    for p in scene.profiles:
        km = p.distance / 1000.0
        ax.fill_between(km, p.ground.min() - 5.0, p.ground, color="#c9b79c", alpha=0.35, lw=0)
        ax.plot(km, p.ground, color="#8c6d46", lw=0.8)
        ax.plot(km, p.altitude, color=scene.path_colour(p.vehicle), lw=1.2, label=f"{p.vehicle}")
    lo = min(float(p.ground.min()) for p in scene.profiles)
    hi = max(float(p.altitude.max()) for p in scene.profiles)
    ax.set_ylim(lo - 5.0, hi + 0.1 * (hi - lo) + 5.0)
    ax.set_xlim(0.0, max(float(p.distance[-1]) for p in scene.profiles) / 1000.0)
    ax.set_xlabel("distance along the path (km)", fontsize=8)
    ax.set_ylabel("m AMSL", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.set_title(
        "profile: flight altitude (per vehicle) over the ground (brown), from the DEM",
        fontsize=8,
        loc="left",
    )
    if len(scene.profiles) > 1:
        ax.legend(fontsize=7, loc="upper right", ncols=min(6, len(scene.profiles)))


def _draw_areas(ax: Any, scene: Scene) -> None:
    """Field, cells, imaged ground and its gaps, holes, no-fly zones."""
    _add_polys(ax, scene.fields, facecolor=FIELD_FILL, edgecolor="none", zorder=1)
    if scene.team:
        for v, cs in scene.cells_by_vehicle.items():
            col = scene.cell_colour(v)
            _add_polys(ax, cs, facecolor=col, alpha=0.10, edgecolor="none", zorder=2)
    # the imaged ground, and what of the field it misses, outlined so that slivers show
    for vid, sw in scene.swaths:
        col = scene.path_colour(vid)
        _add_polys(ax, polygons(sw), facecolor=col, alpha=0.16, edgecolor="none", zorder=3)
    _add_polys(ax, scene.gaps, facecolor=GAP_COLOUR, edgecolor=GAP_COLOUR, lw=1.0, zorder=5)
    for v, cs in scene.cells_by_vehicle.items():
        col = scene.cell_colour(v)
        _add_polys(
            ax,
            cs,
            facecolor="none",
            edgecolor=col,
            linewidth=2.2 if scene.team else 1.3,
            linestyle="-" if scene.team else (0, (6, 4)),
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


def _draw_lines(ax: Any, scene: Scene) -> None:
    """Lanes, paths (turns and transit thin), imaging legs thick with their direction."""
    from matplotlib.patches import FancyArrowPatch

    for lane in scene.lanes:
        xy = np.asarray(lane.coords)
        ax.plot(xy[:, 0], xy[:, 1], color=LANE_COLOUR, lw=0.6, ls=(0, (2, 2)), zorder=7)
    for vid, line in scene.paths:
        xy = np.asarray(line.coords)
        col = scene.path_colour(vid)
        ax.plot(xy[:, 0], xy[:, 1], color=col, lw=1.1, zorder=8, solid_joinstyle="round")
    extent = scene.extent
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


def _draw_marks(ax: Any, scene: Scene) -> None:
    """Take-off climbs, ends of mission, launch points with their headings, cell labels."""
    from matplotlib.patches import FancyArrowPatch

    extent = scene.extent
    arrow_len = 0.06 * extent
    for vid, line, q in scene.climbs:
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


def _draw_frame(ax: Any, scene: Scene) -> None:
    """Equal metres east and north, a margin, a grid, the scale bar and the north arrow."""
    from matplotlib.patches import Rectangle

    x0, y0, x1, y1 = scene.bounds
    extent = scene.extent
    w_px, h_px = PNG_SIZE_PX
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
    sb_corner = min(corners, key=lambda c: (_clutter_in(clutter, c[1], (vx0, vy0, vw, vh)), c[0]))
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


def _draw_header(fig: Any, scene: Scene) -> None:
    """The title, the settings line and the DESIGN checks."""
    fig.text(0.045, 0.965, scene.title, fontsize=19, fontweight="bold", va="center")
    fig.text(0.045, 0.925, scene.subtitle, fontsize=11.5, color="#333333", va="center")
    checks = scene.checks
    cx = 0.715
    for ok, text in checks:
        fig.text(
            cx, 0.925 - 0.028 * checks.index((ok, text)), ("✓ " if ok else "✗ ") + text,
            fontsize=11.5, color="#1a7f1a" if ok else NOFLY_COLOUR, va="center",
            fontweight="bold",
        )  # fmt: skip


def _draw_legend(side: Any, scene: Scene) -> Any:
    """The legend of the layers drawn, in the side panel."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    team = scene.team
    handles: list[Any] = [
        Patch(fc=FIELD_FILL, ec=FIELD_EDGE, lw=2, label="field"),
    ]
    if scene.holes:
        handles.append(Patch(fc="white", ec=HOLE_EDGE, hatch="..", label="hole (not imaged)"))
    if scene.nofly:
        handles.append(
            Patch(fc=(0.84, 0.15, 0.16, 0.12), ec=NOFLY_COLOUR, hatch="///", label="no-fly zone")
        )
    if len(scene.cells) > 1 or (team and scene.cells):
        col = scene.first_colour if scene.vehicles else "#888"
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
    for vid in scene.flights:
        handles.append(
            Line2D([], [], color=scene.path_colour(vid), lw=3.6, label=_flight_label(vid))
        )
    if scene.paths:
        col = scene.first_colour
        handles.append(Line2D([], [], color=col, lw=1.1, label="turns and transit (thin)"))
    if scene.climbs:
        col = scene.first_colour
        handles.append(Line2D([], [], color=col, lw=1.1, ls=(0, (4, 3)), label="take-off climb"))
    if scene.swaths:
        col = scene.first_colour
        handles.append(Patch(fc=col, alpha=0.25, ec="none", label="imaged ground (swath)"))
        area = scene.gap_area
        field_area = scene.field_area or 1.0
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
    return leg


def _draw_figures(fig: Any, side: Any, leg: Any, scene: Scene) -> None:
    """Per-vehicle figures under the legend, and the sorties of vehicles that fly several."""
    info = scene.summary
    rows = scene.rows
    ids = [v.get("id") for v in info.get("vehicles", [])]
    if ids:
        # The legend's extent needs only its text laid out, not the whole figure drawn.
        renderer = fig.canvas.get_renderer()
        bb = leg.get_window_extent(renderer).transformed(side.transAxes.inverted())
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
                    f"{fmt_num(s.get('path_length_m', 0) / 1000, 2)} km",
                    fontsize=9.5, va="top", color=scene.path_colour(f"{vid}.{j + 1}"),
                    fontweight="bold",
                )  # fmt: skip

"""preview.html: the scene drawn as inline SVG in one offline page (pan, zoom, layer toggles).

The page fetches nothing: the map, its styles and its script are all inline. Each layer is
one or more ``<g class="layer layer-ID">`` groups, shown and hidden by the checkbox
``input[data-layer=ID]`` in the side panel.
"""

from __future__ import annotations

import html
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from shapely.geometry import LineString, Polygon

from missions.files.atomic import write_text_atomic
from missions.preview.scene import (
    FIELD_EDGE,
    FIELD_FILL,
    GAP_COLOUR,
    HOLE_EDGE,
    LANE_COLOUR,
    NOFLY_COLOUR,
    Scene,
    fmt_num,
    load_scene,
    polygons,
)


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
    x0, y0, x1, y1 = scene.bounds
    extent = scene.extent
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
    first = scene.first_colour

    def poly_el(p: Polygon, style: str, title: str) -> str:
        return (
            f'<path d="{_svg_poly_d(p)}" fill-rule="evenodd" style="{style}">'
            f"<title>{_esc(title)}</title></path>"
        )

    field_title = f"field {scene.name}: {scene.field_area / 1e4:.2f} ha"
    body = [poly_el(f, f"fill:{FIELD_FILL};stroke:none", field_title) for f in scene.fields]
    layers.append(_layer("field", body))
    toggles.append(("field", "field", f"background:{FIELD_FILL};border:2px solid {FIELD_EDGE}"))

    team = scene.team
    if scene.cells:
        body = []
        for k, (cell, v) in enumerate(scene.cells):
            cv = scene.cell_vehicle(v)
            col = scene.cell_colour(cv)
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
    for vid, sw in scene.swaths:
        col = scene.path_colour(vid)
        body += [
            poly_el(p, f"fill:{col};fill-opacity:0.16;stroke:none", f"vehicle {vid} swath")
            for p in polygons(sw)
        ]
    if body:
        layers.append(_layer("swath", body))
        toggles.append(("swath", "imaged ground (swath)", f"background:{first};opacity:0.3"))
    gaps = scene.gaps
    gap_area = scene.gap_area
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
        for vid, line, q in scene.climbs:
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


def _profile_svg(scene: Scene, w: int = 340, h: int = 160) -> str:
    """Each vehicle's flight altitude over the ground along its path, as a small SVG chart."""
    if not scene.profiles:
        return ""
    lo = min(float(p.ground.min()) for p in scene.profiles) - 5.0
    hi = max(float(p.altitude.max()) for p in scene.profiles) + 5.0
    dmax = max(float(p.distance[-1]) for p in scene.profiles) or 1.0
    left, bottom = 34, 18

    def pts(d: Sequence[float], z: Sequence[float]) -> str:
        step = max(1, len(d) // 600)
        return " ".join(
            f"{_n(left + (w - left - 4) * a / dmax)},{_n((h - bottom) * (hi - b) / (hi - lo))}"
            for a, b in list(zip(d, z, strict=True))[::step]
        )

    body = []
    for p in scene.profiles:
        ground = pts(p.distance.tolist(), p.ground.tolist())
        body.append(f'<polyline points="{ground}" fill="none" stroke="#8c6d46" stroke-width="1"/>')
        body.append(
            f'<polyline points="{pts(p.distance.tolist(), p.altitude.tolist())}" fill="none" '
            f'stroke="{scene.path_colour(p.vehicle)}" stroke-width="1.5">'
            f"<title>vehicle {_esc(p.vehicle)}: altitude (m AMSL)</title></polyline>"
        )
    labels = (
        f'<text x="2" y="10" font-size="9">{hi:.0f} m</text>'
        f'<text x="2" y="{h - bottom}" font-size="9">{lo:.0f} m</text>'
        f'<text x="{left}" y="{h - 4}" font-size="9">0</text>'
        f'<text x="{w - 40}" y="{h - 4}" font-size="9">{dmax / 1000:.1f} km</text>'
    )
    return (
        '<h2 style="font-size:14px">profile</h2>'
        '<p class="sub">flight altitude over the ground (brown) along the path, m AMSL</p>'
        f'<svg id="profile" width="{w}" height="{h}" viewBox="0 0 {w} {h}">'
        + "".join(body)
        + labels
        + "</svg>"
    )


def draw_html(scene: Scene) -> str:
    """The scene as a self-contained offline HTML page."""
    info = scene.summary
    svg, toggles = _svg(scene)
    ids = [v.get("id") for v in info.get("vehicles", [])]
    head_cells = "".join(
        f'<th><span class="sw" style="background:{scene.colour(v)}"></span>vehicle {_esc(v)}</th>'
        for v in ids
    )
    rows = "".join(
        f"<tr><td>{_esc(label)}</td>" + "".join(f"<td>{_esc(x)}</td>" for x in values) + "</tr>"
        for label, values in scene.rows
    )
    table = f"<table><tr><th></th>{head_cells}</tr>{rows}</table>" if ids else ""
    checks = "".join(
        f'<div class="{"ok" if ok else "bad"}">{"✓" if ok else "✗"} {_esc(text)}</div>'
        for ok, text in scene.checks
    )
    boxes = "".join(
        f'<label><input type="checkbox" checked="checked" data-layer="{lid}"/> '
        f'<span class="sw" style="{style}"></span>{_esc(label)}</label>'
        for lid, label, style in toggles
    )
    sorties = "".join(
        f"<li>{_esc(s.get('plan'))}: {_esc(s.get('items'))} items, "
        f"{fmt_num(s.get('path_length_m', 0) / 1000, 2)} km</li>"
        for v in info.get("vehicles", [])
        for s in v.get("sorties", [])
    )
    page = f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8"/>
<meta name="viewport" content="width=device-width, initial-scale=1"/>
<title>{_esc(scene.title)}</title>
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
<h1>{_esc(scene.title)}</h1>
<p class="sub">{_esc(scene.subtitle)}</p>
{checks}
<h2 style="font-size:14px">per vehicle</h2>
{table}
<h2 style="font-size:14px">mission files</h2>
<ul style="font-size:12px;padding-left:18px">{sorties}</ul>
<h2 style="font-size:14px">layers</h2>
{boxes}
{_profile_svg(scene)}
</div>
<script>/*<![CDATA[*/{_JS}/*]]>*/</script>
</body>
</html>
"""
    return page


def render_html(out_dir: Path, path: Path | None = None, scene: Scene | None = None) -> Path:
    """Write the output directory's plan as a self-contained offline HTML map (preview.html)."""
    out_dir = Path(out_dir)
    path = Path(path) if path is not None else out_dir / "preview.html"
    write_text_atomic(path, draw_html(scene if scene is not None else load_scene(out_dir)))
    return path

"""Preview maps of a planned output directory: a PNG (matplotlib, Agg) and an offline HTML page.

Both are drawn from one :class:`Scene`, built from the directory's ``plan.geojson`` and
``summary.json`` alone, so that any output directory can be re-rendered
(``swathwing preview OUT_DIR``). ``scene`` reads and derives; ``png`` and ``html`` draw;
arrows point down only (png, html -> scene).
"""

from missions.preview.html import draw_html, render_html
from missions.preview.png import PNG_SIZE_PX, draw_png, render_png
from missions.preview.scene import (
    COVERAGE_TARGET,
    FIELD_EDGE,
    FIELD_FILL,
    GAP_COLOUR,
    HOLE_EDGE,
    LANE_COLOUR,
    NOFLY_COLOUR,
    VEHICLE_COLOURS,
    Launch,
    Scene,
    build_scene,
    load_scene,
    vehicle_rows,
)

__all__ = [
    "COVERAGE_TARGET",
    "FIELD_EDGE",
    "FIELD_FILL",
    "GAP_COLOUR",
    "HOLE_EDGE",
    "LANE_COLOUR",
    "NOFLY_COLOUR",
    "PNG_SIZE_PX",
    "VEHICLE_COLOURS",
    "Launch",
    "Scene",
    "build_scene",
    "draw_html",
    "draw_png",
    "load_scene",
    "render_html",
    "render_png",
    "vehicle_rows",
]

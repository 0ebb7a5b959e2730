"""Large-field benchmark: a 1000 ha field with 20 holes at 25 m spacing (about 2000 lanes).

    .venv/bin/python tests/bench/bench_large.py [--spacing 25] [--holes 20] [--solver local]
                                                [--seed 7] [--geojson OUT.geojson]

Prints the time of each planner stage and the peak memory (ru_maxrss) of the process.
--geojson writes the field instead, placed at 45 N 7 E (lon/lat; `lane_spacing_m` and
`turn_radius_m` from --spacing and --radius), for `swathwing plan`:
tests/bench/large-1093ha-20-holes.geojson is the default field so written.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path

import numpy as np
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from planner.coverage import coverage_fraction, length_over  # noqa: E402
from planner.layout import min_turn_layout  # noqa: E402
from planner.plan import PlanOptions, plan_coverage  # noqa: E402


def large_field(n_holes: int, seed: int = 7) -> Polygon:
    """An irregular ~1000 ha field (about 3.6 x 2.9 km) with small square and round holes."""
    rng = np.random.default_rng(seed)
    ext = [
        (0, 0),
        (3600, -200),
        (3900, 1500),
        (3500, 2900),
        (1800, 2700),
        (300, 3000),
        (-300, 1400),
    ]
    outer = Polygon(ext)
    holes: list[Polygon] = []
    while len(holes) < n_holes:
        x, y = rng.uniform(200, 3400), rng.uniform(200, 2600)
        r = rng.uniform(30, 90)
        h = Polygon([(x - r, y - r), (x + r, y - r), (x + r, y + r), (x - r, y + r)])
        if rng.random() < 0.5:
            h = h.centroid.buffer(r, 8)
        if outer.buffer(-50).contains(h) and all(h.distance(o) > 60 for o in holes):
            holes.append(h)
    return orient(Polygon(outer.exterior.coords, [h.exterior.coords for h in holes]), 1.0)


def write_geojson(field: Polygon, path: Path, spacing: float, radius: float) -> None:
    """The field as a GeoJSON FeatureCollection in lon/lat, centred near 45 N 7 E."""
    from geo.frame import LocalFrame

    frame = LocalFrame(45.0, 7.0)
    geo = frame.geometry_to_geo(field)
    rings = [geo.exterior, *geo.interiors]
    feature = {
        "type": "Feature",
        "properties": {
            "role": "field",
            "name": path.stem,
            "source": "tests/bench/bench_large.py large_field (seeded), metres placed at 45 N 7 E",
            "lane_spacing_m": spacing,
            "turn_radius_m": radius,
            "area_m2": round(field.area, 1),
        },
        "geometry": {
            "type": "Polygon",
            "coordinates": [[[round(x, 8), round(y, 8)] for x, y in r.coords] for r in rings],
        },
    }
    path.write_text(json.dumps({"type": "FeatureCollection", "features": [feature]}) + "\n")


def main() -> int:
    """Plan the large field and print where the time goes."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--spacing", type=float, default=25.0)
    ap.add_argument("--radius", type=float, default=40.0)
    ap.add_argument("--holes", type=int, default=20)
    ap.add_argument("--solver", default="local", choices=("local", "fast-tsp"))
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--geojson", help="write the field to this file instead of planning it")
    a = ap.parse_args()
    field = large_field(a.holes, a.seed)
    if a.geojson:
        write_geojson(field, Path(a.geojson), a.spacing, a.radius)
        return 0
    print(f"field {field.area / 1e4:.0f} ha, {len(field.interiors)} holes, spacing {a.spacing} m")
    opts = PlanOptions(a.spacing, a.radius, tour_solver=a.solver, min_lane_length=25.0)
    t0 = time.perf_counter()
    lay = min_turn_layout(field, a.spacing, None, opts.lane_rules)
    t_layout = time.perf_counter() - t0
    t0 = time.perf_counter()
    cover, route = plan_coverage([field], (-400.0, -400.0, 0.0), opts)
    total = time.perf_counter() - t0
    holes = Polygon(field.interiors[0]) if field.interiors else None
    print(f"layout (decomposition + sweep + baseline): {t_layout:.2f} s, {len(lay.lanes)} lanes")
    # plan_coverage lays the field out again the same way: the rest is the tour
    print(f"whole plan: {total:.2f} s (tour and lane clean-up: {total - t_layout:.2f} s)")
    print(f"transects {len(route.transects)}, cells {len(cover.cells)}")
    print(
        f"length {route.total_length / 1000:.1f} km, coverage "
        f"{coverage_fraction(field, cover.lanes, a.spacing):.4f}"
    )
    if holes is not None:
        print(f"lane length over hole 1: {length_over(cover.lanes, holes):.3f} m")
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak memory {peak_mb:.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())

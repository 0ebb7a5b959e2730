"""Terrain following at scale: a 1000 ha field on a synthetic 1 m DEM, planned with and without it.

    .venv/bin/python tests/bench/bench_terrain.py [--pixel 1] [--spacing 50] [--dir DIR]

Makes the DEM once in DIR (default: a temporary directory; about 6.4 x 4.6 km of rolling hills
in UTM zone 33N, float32, tiled and deflated), plans the field (plan_job and its files, no
preview) without the DEM and with it, and prints the time of each, the difference, the items
the terrain added, the worst height error along the straight legs and the gradients flown.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pyproj

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import rasterio  # noqa: E402
from affine import Affine  # noqa: E402

from geo.read import load  # noqa: E402
from missions.build.check import enforce  # noqa: E402
from missions.job import plan_job, write_outputs  # noqa: E402
from missions.settings import Choices, resolve  # noqa: E402

UTM = "EPSG:32633"
E0, N0 = 500_000.0, 5_000_000.0
# the field of bench_large.py (about 3.6 x 2.9 km, 1000 ha), here without holes
RING = [(0, 0), (3600, -200), (3900, 1500), (3500, 2900), (1800, 2700), (300, 3000), (-300, 1400)]


def surface(e: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Rolling hills: a 40 m rise across the field, two wave trains and a ridge, on flat ground
    west of the field (where the aircraft launches and lands)."""
    x, y = e - E0, n - N0
    hills = 1.0 / (1.0 + np.exp(-(x + 300.0) / 80.0))
    rise = 0.011 * np.maximum(x, 0.0)
    waves = 12.0 * np.sin(x / 310.0) * np.cos(y / 270.0) + 5.0 * np.sin((x + 2 * y) / 95.0)
    ridge = 25.0 * np.exp(-(((x - 0.6 * y - 1500.0) / 180.0) ** 2))
    return (300.0 + rise + hills * (waves + ridge)).astype(np.float32)


def make(out: Path, pixel: float) -> tuple[Path, Path]:
    """The DEM and the field's GeoJSON in `out` (the DEM made once)."""
    dem = out / f"bench-{pixel:g}m.tif"
    if not dem.exists():
        x0, y1 = E0 - 1500.0, N0 + 3700.0
        nx, ny = int(6400 / pixel), int(4600 / pixel)
        with rasterio.open(
            dem,
            "w",
            driver="GTiff",
            width=nx,
            height=ny,
            count=1,
            dtype="float32",
            crs=UTM,
            transform=Affine(pixel, 0.0, x0, 0.0, -pixel, y1),
            nodata=-9999.0,
            compress="deflate",
            predictor=3,
            tiled=True,
            blockxsize=256,
            blockysize=256,
            BIGTIFF="IF_SAFER",
        ) as ds:
            cols = x0 + pixel * (np.arange(nx) + 0.5)
            for r0 in range(0, ny, 1024):
                rows = y1 - pixel * (np.arange(r0, min(ny, r0 + 1024)) + 0.5)
                e, n = np.meshgrid(cols, rows)
                ds.write(
                    surface(e, n)[None],
                    window=rasterio.windows.Window(0, r0, nx, len(rows)),
                )
    to_geo = pyproj.Transformer.from_crs(UTM, "EPSG:4326", always_xy=True)
    lon, lat = to_geo.transform([E0 + a for a, _ in RING], [N0 + b for _, b in RING])
    llon, llat = to_geo.transform(E0 - 600.0, N0 + 1400.0)
    field = out / "bench-1000ha.geojson"
    coords = [[a, b] for a, b in zip(lon, lat, strict=True)]
    field.write_text(
        json.dumps(
            {
                "type": "FeatureCollection",
                "features": [
                    {
                        "type": "Feature",
                        "properties": {"role": "field", "name": "bench-1000ha"},
                        "geometry": {"type": "Polygon", "coordinates": [coords + coords[:1]]},
                    },
                    {
                        "type": "Feature",
                        "properties": {"role": "launch", "heading_deg": 90.0},
                        "geometry": {"type": "Point", "coordinates": [llon, llat]},
                    },
                ],
            }
        )
    )
    return dem, field


def run(field: Path, dem: Path | None, spacing: float, out: Path) -> tuple[float, dict]:
    """Seconds to plan the field and write its files; the summary."""
    t0 = time.perf_counter()
    job = load([field])
    r = resolve(
        Choices(dem=None if dem is None else str(dem), spacing_m=spacing, turn_radius_m=45.0),
        job.field_properties[0],
    )
    plan = plan_job(job, r.options, r.settings, vehicles=1)
    enforce(plan.check)
    info = write_outputs(plan, out, r.used, preview=False)
    return time.perf_counter() - t0, info


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pixel", type=float, default=1.0, help="DEM pixel (m)")
    ap.add_argument("--spacing", type=float, default=50.0, help="lane spacing (m)")
    ap.add_argument("--dir", type=Path, help="where the DEM is made (and kept)")
    ap.add_argument(
        "--repeat",
        type=int,
        default=1,
        help="plan each way this many times, alternately: the "
        "fastest of each counts (a shared machine's load comes and goes)",
    )
    args = ap.parse_args()
    work = args.dir or Path(tempfile.mkdtemp(prefix="bench-terrain-"))
    work.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    dem, field = make(work, args.pixel)
    print(
        f"DEM {dem} ({dem.stat().st_size / 1e6:.1f} MB) ready in {time.perf_counter() - t0:.1f} s"
    )
    flats, dems = [], []
    for _ in range(max(1, args.repeat)):
        flat_s, flat = run(field, None, args.spacing, work / "out-flat")
        flats.append(flat_s)
        # a new Dem each run: nothing is kept from the last one
        dem_s, info = run(field, dem, args.spacing, work / "out-dem")
        dems.append(dem_s)
    flat_s, dem_s = min(flats), min(dems)
    t = info["terrain"]
    if len(flats) > 1:
        pairs = zip(flats, dems, strict=True)
        print("runs without / with: " + ", ".join(f"{a:.2f}/{b:.2f}" for a, b in pairs))
    print(f"without DEM {flat_s:.2f} s, {flat['vehicles'][0]['items']} items")
    print(
        f"with DEM    {dem_s:.2f} s, {info['vehicles'][0]['items']} items: "
        f"+{dem_s - flat_s:.2f} s, {t['items_added']} added"
    )
    print(
        f"worst height error {t['worst_height_error_m']:.2f} m (tolerance {t['tolerance_m']:g}; "
        f"{t['worst_band_error_m']:.2f} m off the limited profile), "
        f"imaging {t['imaging_height_m'][0]:.1f}-{t['imaging_height_m'][1]:.1f} m above ground, "
        f"climb {t['max_climb_gradient']:.3f} (limit {t['climb_gradient_limit']:.3f}), "
        f"sink {t['max_sink_gradient']:.3f} (limit {t['sink_gradient_limit']:.3f})"
    )


if __name__ == "__main__":
    main()

"""Make the hilly example: `hilly-dem.tif` (a synthetic DEM, UTM zone 50S, 10 m pixels) and
`hilly.geojson` (an 80 ha paddock on a slope that rises about 60 m across it, with a ridge, and
a launch point on flat ground below it). Run from the repository root:

    .venv/bin/python examples/make_hilly.py

The heights are made up (a tilted plane, a ridge, a low hill), in metres above mean sea level.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pyproj
import rasterio
from affine import Affine

# where to write (the tests make the example again elsewhere and compare)
HERE = Path(os.environ.get("SWATHWING_EXAMPLE_DIR") or Path(__file__).resolve().parent)
CRS = "EPSG:32750"  # WGS 84 / UTM zone 50S
ORIGIN = (420_000.0, 6_466_000.0)  # the DEM's north-west corner (east, north)
PIXEL = 10.0
SIZE = 320  # pixels a side: 3.2 km


def ground(e: np.ndarray, n: np.ndarray) -> np.ndarray:
    """The synthetic ground height (m) at UTM east, north."""
    x = e - (ORIGIN[0] + SIZE * PIXEL / 2)  # from the DEM's centre
    y = n - (ORIGIN[1] - SIZE * PIXEL / 2)
    flat = 1.0 / (1.0 + np.exp(-(x + 700.0) / 60.0))  # 0 on the flat strip to the west
    slope = 210.0 + flat * (0.055 * (x + 700.0))  # rising eastwards
    ridge = 18.0 * np.exp(-(((x - 0.35 * y - 150.0) / 110.0) ** 2))
    hill = 12.0 * np.exp(-((x + 120.0) ** 2 + (y - 350.0) ** 2) / (2 * 160.0**2))
    return slope + flat * (ridge + hill)


def main() -> None:
    cols = ORIGIN[0] + PIXEL * (np.arange(SIZE) + 0.5)
    rows = ORIGIN[1] - PIXEL * (np.arange(SIZE) + 0.5)
    e, n = np.meshgrid(cols, rows)
    z = ground(e, n).astype(np.float32)
    with rasterio.open(
        HERE / "hilly-dem.tif",
        "w",
        driver="GTiff",
        width=SIZE,
        height=SIZE,
        count=1,
        dtype="float32",
        crs=CRS,
        transform=Affine(PIXEL, 0.0, ORIGIN[0], 0.0, -PIXEL, ORIGIN[1]),
        nodata=-9999.0,
        compress="deflate",
        predictor=3,
        tiled=True,
        blockxsize=128,
        blockysize=128,
    ) as ds:
        ds.write(z, 1)
    to_geo = pyproj.Transformer.from_crs(CRS, "EPSG:4326", always_xy=True)
    cx, cy = ORIGIN[0] + SIZE * PIXEL / 2, ORIGIN[1] - SIZE * PIXEL / 2
    # the paddock: about 1000 m by 800 m, from the foot of the slope up it
    ring = [(-550, -400), (450, -430), (480, 380), (-100, 420), (-560, 300), (-550, -400)]
    lon, lat = to_geo.transform([cx + a for a, _ in ring], [cy + b for _, b in ring])
    llon, llat = to_geo.transform(cx - 1050.0, cy - 100.0)
    doc = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "properties": {
                    "role": "field",
                    "name": "hilly-80ha",
                    "source": "synthetic: made by examples/make_hilly.py",
                    "lane_spacing_m": 50.0,
                    "turn_radius_m": 40.0,
                    "dem": "hilly-dem.tif",
                },
                "geometry": {
                    "type": "Polygon",
                    "coordinates": [
                        [[round(a, 8), round(b, 8)] for a, b in zip(lon, lat, strict=True)]
                    ],
                },
            },
            {
                "type": "Feature",
                "properties": {"role": "launch", "heading_deg": 90.0},
                "geometry": {"type": "Point", "coordinates": [round(llon, 8), round(llat, 8)]},
            },
        ],
    }
    (HERE / "hilly.geojson").write_text(json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    main()

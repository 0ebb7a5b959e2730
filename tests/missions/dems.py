"""DEMs the terrain tests build with rasterio, and a field on them.

Every surface is a function of UTM zone 33N east/north (EPSG:32633) around E0, N0; `write_dem`
rasters it in that CRS or any other (pixel centres transformed back to UTM to evaluate it).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyproj
import rasterio
from affine import Affine

UTM = "EPSG:32633"
E0, N0 = 500_000.0, 5_000_000.0  # the field's centre
Surface = Callable[[np.ndarray, np.ndarray], np.ndarray]  # (east, north) -> height

_to_geo = pyproj.Transformer.from_crs(UTM, "EPSG:4326", always_xy=True)


def ramp(grade: float, start: float = -450.0, base: float = 300.0) -> Surface:
    """Flat west of E0 + start (where the launch point is), then rising `grade` eastwards (a
    smooth bend 40 m wide between)."""
    return lambda e, n: base + grade * 40.0 * np.logaddexp(0.0, (e - E0 - start) / 40.0)


def ridge(height: float, width: float, base: float = 300.0) -> Surface:
    """A ridge running north-south through the centre (a Gaussian profile eastwards)."""
    return lambda e, n: base + height * np.exp(-(((e - E0) / width) ** 2))


def pit(depth: float, radius: float, base: float = 300.0) -> Surface:
    """A round pit `depth` deep and `radius` wide at the centre, flat elsewhere."""
    return lambda e, n: base - depth * (np.hypot(e - E0, n - N0) < radius)


def write_dem(
    path: Path,
    surface: Surface,
    *,
    half: float = 2500.0,
    pixel: float = 10.0,
    crs: str | None = UTM,
    nodata_box: tuple[float, float, float, float] | None = None,
) -> Path:
    """A GeoTIFF of `surface` over the square E0, N0 +- half (UTM), in `crs` (None: no CRS,
    written in UTM coordinates); pixels whose centre lies in `nodata_box` (UTM e0, n0, e1, n1)
    are nodata."""
    if crs in (None, UTM):
        x0, y1, size = E0 - half, N0 + half, pixel
        nx = ny = int(round(2 * half / pixel))
        to_utm = None
    else:
        fwd = pyproj.Transformer.from_crs(UTM, crs, always_xy=True)
        xs, ys = fwd.transform(
            [E0 - half, E0 + half, E0 - half, E0 + half], [N0 - half] * 2 + [N0 + half] * 2
        )
        x0, y1 = min(xs), max(ys)
        size = (max(xs) - min(xs)) / (2 * half / pixel)
        nx = int(round((max(xs) - x0) / size))
        ny = int(round((y1 - min(ys)) / size))
        to_utm = pyproj.Transformer.from_crs(crs, UTM, always_xy=True)
    cx = x0 + size * (np.arange(nx) + 0.5)
    cy = y1 - size * (np.arange(ny) + 0.5)
    gx, gy = np.meshgrid(cx, cy)
    e, n = (gx, gy) if to_utm is None else to_utm.transform(gx, gy)
    z = np.asarray(surface(np.asarray(e), np.asarray(n)), dtype=np.float32)
    if nodata_box is not None:
        a, b, c, d = nodata_box
        z[(e >= a) & (e <= c) & (n >= b) & (n <= d)] = -9999.0
    kw = {} if crs is None else {"crs": crs}
    with rasterio.open(
        path,
        "w",
        driver="GTiff",
        width=nx,
        height=ny,
        count=1,
        dtype="float32",
        transform=Affine(size, 0.0, x0, 0.0, -size, y1),
        nodata=-9999.0,
        **kw,
    ) as ds:
        ds.write(z, 1)
    return path


def lonlat(e: float, n: float) -> tuple[float, float]:
    lon, lat = _to_geo.transform(e, n)
    return float(lon), float(lat)


def write_field(
    path: Path,
    *,
    size: tuple[float, float] = (800.0, 600.0),
    launch: tuple[float, float] = (-700.0, 0.0),
    heading_deg: float = 90.0,
    dem: str | None = None,
) -> Path:
    """A rectangular field (east-west by north-south metres, centred on E0, N0) and a launch
    point at an offset from the centre, as GeoJSON; `dem` as the field's property."""
    w, h = size
    ring = [(-w / 2, -h / 2), (w / 2, -h / 2), (w / 2, h / 2), (-w / 2, h / 2), (-w / 2, -h / 2)]
    props = {"role": "field", "name": "terrain-test", "lane_spacing_m": 50.0, "turn_radius_m": 40.0}
    if dem is not None:
        props["dem"] = dem
    doc = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "properties": props,
                "geometry": {
                    "type": "Polygon",
                    "coordinates": [[list(lonlat(E0 + a, N0 + b)) for a, b in ring]],
                },
            },
            {
                "type": "Feature",
                "properties": {"role": "launch", "heading_deg": heading_deg},
                "geometry": {
                    "type": "Point",
                    "coordinates": list(lonlat(E0 + launch[0], N0 + launch[1])),
                },
            },
        ],
    }
    path.write_text(json.dumps(doc))
    return path

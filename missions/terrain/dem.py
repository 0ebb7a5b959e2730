"""A digital elevation model (a GeoTIFF in any CRS), read with rasterio, sampled in its own CRS.

rasterio is an optional extra (`pip install 'swathwing[terrain]'`): it is imported only when a
DEM is opened, and without it `--dem` stops with one line naming the extra.

Heights are read with `masked=True` over a window of the raster (rasterio fills what lies
outside a raster with 0 unless asked for a mask) and interpolated bilinearly between pixel
centres. A point outside the raster or next to a nodata pixel has no height: `Dem.sample`
says which, and the caller names the place in its error (`Ground.heights`).
"""

from __future__ import annotations

import importlib
import math
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyproj

from geo.frame import LocalFrame
from missions.errors import MissionError

TERRAIN_EXTRA = "pip install 'swathwing[terrain]'"

INSIDE, OUTSIDE, NODATA = 0, 1, 2
"""What `Dem.sample` says of each point: a height, outside the raster, on nodata."""

# A window of at most this many pixels is read on its own while a prefetch runs.
_SMALL_READ = 1_000_000
# Metres per degree of latitude (WGS84, mean) for the resolution of a geographic DEM.
_M_PER_DEG = 111_132.0


class TerrainError(MissionError):
    """A DEM that cannot be read, has no CRS, or has no height where the mission flies."""


def _rasterio() -> Any:
    try:
        return importlib.import_module("rasterio")
    except ImportError:
        raise TerrainError(
            f"--dem (terrain following) needs rasterio, an optional extra: {TERRAIN_EXTRA}"
        ) from None


def vertical_datum(crs: pyproj.CRS) -> str:
    """The DEM's vertical datum as its CRS states it, or what is assumed without one."""
    for sub in crs.sub_crs_list or []:
        if sub.is_vertical:
            return f"{sub.name} (stated by the DEM)"
    return (
        "not stated by the DEM: heights taken as above mean sea level (the EGM96 / EGM2008 geoid "
        "of SRTM and Copernicus GLO-30), as PX4's GPS reports altitude (AMSL)"
    )


@dataclass
class Dem:
    """An opened DEM: its CRS, geotransform and nodata, and the windows of it read so far.

    Heights are taken in metres (a vertical unit other than the metre is not converted)."""

    path: str
    crs: pyproj.CRS
    transform: tuple[float, float, float, float, float, float]  # affine a, b, c, d, e, f
    width: int
    height: int
    nodata: float | None
    resolution_m: float  # the pixel's shorter side in metres (at the raster's centre)
    datum: str
    scale: float = 1.0
    offset: float = 0.0
    # windows read so far: (row, col, heights with NaN for nodata); a point is sampled from
    # the first that holds its four pixels, and what none holds is read as one more window
    _windows: list[tuple[int, int, np.ndarray]] = field(default_factory=list, repr=False)
    _reading: threading.Thread | None = field(default=None, repr=False)
    _failed: BaseException | None = field(default=None, repr=False)

    @classmethod
    def open(cls, path: str | Path) -> Dem:
        """Open a GeoTIFF (or any raster GDAL reads); TerrainError naming what is wrong."""
        rio = _rasterio()
        p = Path(path)
        if not p.is_file():
            raise TerrainError(f"{p}: no such DEM file")
        try:
            with rio.open(p) as ds:
                if ds.crs is None:
                    raise TerrainError(f"{p}: the DEM has no CRS (a GeoTIFF without georeference)")
                t = ds.transform
                if t.b != 0.0 or t.d != 0.0:
                    raise TerrainError(f"{p}: a rotated DEM grid is not supported")
                if ds.count < 1 or ds.width < 2 or ds.height < 2:
                    raise TerrainError(f"{p}: the DEM needs one band of at least 2 x 2 pixels")
                crs = pyproj.CRS.from_wkt(ds.crs.to_wkt())
                dx, dy = abs(t.a), abs(t.e)
                if crs.is_geographic:
                    lat = t.f + t.e * ds.height / 2.0
                    res = min(dx * _M_PER_DEG * math.cos(math.radians(lat)), dy * _M_PER_DEG)
                else:
                    unit = crs.axis_info[0].unit_conversion_factor if crs.axis_info else 1.0
                    res = min(dx, dy) * unit
                return cls(
                    str(p),
                    crs,
                    (t.a, t.b, t.c, t.d, t.e, t.f),
                    ds.width,
                    ds.height,
                    None if ds.nodata is None else float(ds.nodata),
                    float(res),
                    vertical_datum(crs),
                    float(ds.scales[0] or 1.0),
                    float(ds.offsets[0] or 0.0),
                )
        except rio.errors.RasterioIOError as e:
            raise TerrainError(f"{p}: not a DEM rasterio can read ({e})") from None

    def pixels(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(col, row) as fractions of pixels (integer at pixel corners) of points in the DEM CRS."""
        a, _, c, _, e, f = self.transform
        return (np.asarray(x) - c) / a, (np.asarray(y) - f) / e

    def _wait(self) -> None:
        """Let a read in the background (`prefetch`) finish first."""
        if self._reading is not None:
            self._reading.join()
            self._reading = None
        if self._failed is not None:
            failed, self._failed = self._failed, None
            raise failed

    def _add(self, r0: int, r1: int, c0: int, c1: int) -> None:
        """Read rows r0..r1 and columns c0..c1 (inclusive) as one more window."""
        self._windows.append((r0, c0, self._read(r0, r1, c0, c1)))

    def _read(self, r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
        """Heights of rows r0..r1, columns c0..c1 (inclusive), NaN where the mask of the
        masked read (nodata, or outside the raster's valid data) says there is none."""
        rio = _rasterio()
        from rasterio.windows import Window

        with rio.open(self.path) as ds:
            band = ds.read(1, window=Window(c0, r0, c1 - c0 + 1, r1 - r0 + 1), masked=True)
        data = np.asarray(band.data, dtype=np.float32)
        if self.scale != 1.0 or self.offset != 0.0:
            data = data * np.float32(self.scale) + np.float32(self.offset)
        data[np.ma.getmaskarray(band)] = np.nan
        return data

    def prefetch(self, x: np.ndarray, y: np.ndarray, background: bool = False) -> None:
        """Read once the window that covers these points (DEM CRS); `background`: in a thread
        (GDAL reads without the GIL) while the caller goes on, the first sample waits for it."""
        col, row = self.pixels(x, y)
        ok = np.isfinite(col) & np.isfinite(row)
        if not ok.any():
            return
        c0 = int(np.clip(np.floor(col[ok].min()) - 1, 0, self.width - 1))
        c1 = int(np.clip(np.ceil(col[ok].max()) + 1, 0, self.width - 1))
        r0 = int(np.clip(np.floor(row[ok].min()) - 1, 0, self.height - 1))
        r1 = int(np.clip(np.ceil(row[ok].max()) + 1, 0, self.height - 1))
        self._wait()
        if not background:
            self._add(r0, r1, c0, c1)
            return

        def read() -> None:
            try:
                self._add(r0, r1, c0, c1)
            except BaseException as e:  # handed to the first sample
                self._failed = e

        self._reading = threading.Thread(target=read, name="dem read", daemon=True)
        self._reading.start()

    def sample(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Heights (bilinear between pixel centres) at points in the DEM CRS, and per point
        INSIDE, OUTSIDE (of the raster) or NODATA (a nodata pixel among its four); heights are
        NaN where there is none."""
        col, row = self.pixels(x, y)
        z = np.full(col.shape, np.nan)
        status = np.full(col.shape, OUTSIDE, dtype=np.int8)
        inside = (col >= 0) & (col <= self.width) & (row >= 0) & (row <= self.height)
        if not inside.any():
            return z, status
        fc, fr = col[inside] - 0.5, row[inside] - 0.5
        i0 = np.clip(np.floor(fc), 0, self.width - 2).astype(np.intp)
        j0 = np.clip(np.floor(fr), 0, self.height - 2).astype(np.intp)
        tc = np.clip(fc - i0, 0.0, 1.0)
        tr = np.clip(fr - j0, 0.0, 1.0)
        h = np.full(len(i0), np.nan)
        todo = np.ones(len(i0), dtype=bool)
        r0, r1, c0, c1 = int(j0.min()), int(j0.max()) + 1, int(i0.min()), int(i0.max()) + 1
        if (
            self._reading is not None
            and self._reading.is_alive()
            and (r1 - r0 + 1) * (c1 - c0 + 1) <= _SMALL_READ
        ):
            # a few points (the launch, the landing) while the big read is under way
            self._windows.insert(0, (r0, c0, self._read(r0, r1, c0, c1)))
        else:
            self._wait()
        for attempt in range(2):
            for wr, wc, d in self._windows:
                hh, ww = d.shape
                r, c = j0 - wr, i0 - wc
                here = todo & (r >= 0) & (c >= 0) & (r + 1 < hh) & (c + 1 < ww)
                if not here.any():
                    continue
                flat = d.ravel()
                k = r[here] * ww + c[here]
                t, u = tc[here], tr[here]
                # a nodata pixel among the four (NaN) leaves the point without a height
                top = flat[k] * (1 - t) + flat[k + 1] * t
                bottom = flat[k + ww] * (1 - t) + flat[k + ww + 1] * t
                h[here] = top * (1 - u) + bottom * u
                todo &= ~here
                if not todo.any():
                    break
            if not todo.any() or attempt:
                break
            # what no window holds: one more window over those points
            rows, cols = j0[todo], i0[todo]
            self._add(int(rows.min()), int(rows.max()) + 1, int(cols.min()), int(cols.max()) + 1)
        bad = np.isnan(h)
        z[inside] = h
        status[inside] = np.where(bad, NODATA, INSIDE)
        return z, status


class Ground:
    """A DEM seen from a job's local frame: ground heights under local (x, y) metres."""

    def __init__(self, dem: Dem, frame: LocalFrame) -> None:
        self.dem = dem
        self.frame = frame
        local = pyproj.CRS.from_proj4(
            f"+proj=aeqd +lat_0={frame.lat0!r} +lon_0={frame.lon0!r} +datum=WGS84 +units=m +no_defs"
        )
        self._to_dem = pyproj.Transformer.from_crs(local, dem.crs, always_xy=True)

    def prefetch(self, x: np.ndarray, y: np.ndarray, background: bool = False) -> None:
        """Read the DEM window under these local points at once (one read for the job)."""
        dx, dy = self._to_dem.transform(np.asarray(x, float), np.asarray(y, float))
        self.dem.prefetch(np.asarray(dx), np.asarray(dy), background)

    def heights(self, x: np.ndarray, y: np.ndarray, what: str) -> np.ndarray:
        """Ground heights at local points; TerrainError naming `what` and where (lat, lon) if
        the DEM has none there (outside it, or nodata)."""
        x = np.asarray(x, dtype=float).ravel()
        y = np.asarray(y, dtype=float).ravel()
        if len(x) == 0:
            return np.empty(0)
        dx, dy = self._to_dem.transform(x, y)
        return self._sampled(np.asarray(dx), np.asarray(dy), x, y, what)

    def heights_along(
        self, x: np.ndarray, y: np.ndarray, s: np.ndarray, knots: np.ndarray, what: str
    ) -> np.ndarray:
        """Ground heights at points (x, y) `s` metres along a polyline, of which `knots` (in
        increasing s, the polyline's vertices among them, at most a few hundred metres apart)
        are transformed to the DEM's CRS and the rest interpolated between them: a straight
        line in the local frame is straight in the DEM's CRS within millimetres over that
        length, and the transform is the costly part of sampling a long path."""
        x = np.asarray(x, dtype=float).ravel()
        y = np.asarray(y, dtype=float).ravel()
        kx, ky = self._to_dem.transform(x[knots], y[knots])
        ks = s[knots]
        # knots may repeat a position (zero-length legs): interp wants increasing ks
        dx = np.interp(s, ks, np.asarray(kx))
        dy = np.interp(s, ks, np.asarray(ky))
        return self._sampled(dx, dy, x, y, what)

    def _sampled(
        self, dx: np.ndarray, dy: np.ndarray, x: np.ndarray, y: np.ndarray, what: str
    ) -> np.ndarray:
        z, status = self.dem.sample(dx, dy)
        bad = np.flatnonzero(status != INSIDE)
        if len(bad):
            k = int(bad[0])
            lon, lat = self.frame.to_geo(x[k : k + 1], y[k : k + 1])
            where = f"{float(lat[0]):.6f}, {float(lon[0]):.6f}"
            n = len(bad)
            if status[k] == OUTSIDE:
                raise TerrainError(
                    f"{self.dem.path}: the DEM does not cover {what}: {n} point(s) outside it, "
                    f"the first at {where}"
                )
            raise TerrainError(
                f"{self.dem.path}: the DEM has nodata under {what}: {n} point(s), the first at "
                f"{where}"
            )
        return z

    def height(self, x: float, y: float, what: str) -> float:
        """The ground height at one local point (as `heights`)."""
        return float(self.heights(np.array([x]), np.array([y]), what)[0])

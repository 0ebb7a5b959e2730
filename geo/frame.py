"""One local metric frame per job: azimuthal equidistant on WGS84, x east, y north, metres."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
import pyproj
from shapely import transform
from shapely.geometry.base import BaseGeometry


def unwrap_longitudes(lons: np.ndarray, reference: float) -> np.ndarray:
    """Longitudes shifted by multiples of 360 to lie within 180 of `reference`."""
    return reference + (np.asarray(lons, dtype=float) - reference + 180.0) % 360.0 - 180.0


def wrap_longitudes(lons: np.ndarray) -> np.ndarray:
    """Longitudes in [-180, 180)."""
    return (np.asarray(lons, dtype=float) + 180.0) % 360.0 - 180.0


@dataclass(frozen=True)
class LocalFrame:
    """Azimuthal equidistant projection centred on (lat0, lon0); transformers built once."""

    lat0: float
    lon0: float
    _fwd: pyproj.Transformer = field(init=False, repr=False, compare=False)
    _inv: pyproj.Transformer = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        crs = pyproj.CRS.from_proj4(
            f"+proj=aeqd +lat_0={self.lat0!r} +lon_0={self.lon0!r} +datum=WGS84 +units=m +no_defs"
        )
        fwd = pyproj.Transformer.from_crs("EPSG:4326", crs, always_xy=True)
        inv = pyproj.Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
        object.__setattr__(self, "_fwd", fwd)
        object.__setattr__(self, "_inv", inv)

    @classmethod
    def around(cls, lons: Iterable[float], lats: Iterable[float]) -> LocalFrame:
        """The frame centred on the bounding box of these points (antimeridian-safe)."""
        lons = np.asarray(list(lons), dtype=float)
        lats = np.asarray(list(lats), dtype=float)
        un = unwrap_longitudes(lons, float(lons[0]))
        lon0 = float(wrap_longitudes((un.min() + un.max()) / 2.0))
        lat0 = float((lats.min() + lats.max()) / 2.0)
        return cls(lat0, lon0)

    def to_local(self, lon: np.ndarray, lat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lon, lat) degrees -> (x, y) metres."""
        lon = unwrap_longitudes(lon, self.lon0)
        x, y = self._fwd.transform(lon, np.asarray(lat, dtype=float))
        return np.asarray(x, dtype=float), np.asarray(y, dtype=float)

    def to_geo(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(x, y) metres -> (lon, lat) degrees, longitudes in [-180, 180)."""
        lon, lat = self._inv.transform(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        return wrap_longitudes(lon), np.asarray(lat, dtype=float)

    def geometry_to_local(self, geom: BaseGeometry) -> BaseGeometry:
        """A shapely geometry in (lon, lat) -> the same geometry in local metres."""
        return transform(geom, lambda c: np.column_stack(self.to_local(c[:, 0], c[:, 1])))

    def geometry_to_geo(self, geom: BaseGeometry, unwrap: bool = False) -> BaseGeometry:
        """A local geometry -> (lon, lat); `unwrap` keeps longitudes continuous across 180."""

        def conv(c: np.ndarray) -> np.ndarray:
            lon, lat = self.to_geo(c[:, 0], c[:, 1])
            if unwrap:
                lon = unwrap_longitudes(lon, self.lon0)
            return np.column_stack((lon, lat))

        return transform(geom, conv)

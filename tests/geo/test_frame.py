import math

import numpy as np
import pyproj
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon

from geo.frame import LocalFrame, unwrap_longitudes

GEOD = pyproj.Geod(ellps="WGS84")


@settings(max_examples=40, deadline=None)
@given(
    lat0=st.floats(-80, 80),
    lon0=st.floats(-180, 179.999),
    az=st.floats(0, 360),
    dist=st.floats(0, 10_000),
)
def test_round_trip_below_a_millimetre(lat0, lon0, az, dist):
    frame = LocalFrame(lat0, lon0)
    lon, lat, _ = GEOD.fwd(lon0, lat0, az, dist)
    x, y = frame.to_local(np.array([lon]), np.array([lat]))
    lon2, lat2 = frame.to_geo(x, y)
    _, _, err = GEOD.inv(lon, lat, float(lon2[0]), float(lat2[0]))
    assert err < 1e-3


@settings(max_examples=40, deadline=None)
@given(
    lat0=st.floats(-80, 80),
    lon0=st.floats(-180, 179.999),
    az1=st.floats(0, 360),
    r1=st.floats(0, 5_000),
    az2=st.floats(0, 360),
    r2=st.floats(100, 5_000),
)
def test_distances_within_one_ppm_over_10_km(lat0, lon0, az1, r1, az2, r2):
    frame = LocalFrame(lat0, lon0)
    lon_a, lat_a, _ = GEOD.fwd(lon0, lat0, az1, r1)
    lon_b, lat_b, _ = GEOD.fwd(lon0, lat0, az2, r2)
    assume(abs(az1 - az2) >= 1.0 or abs(r1 - r2) >= 1.0)
    _, _, true = GEOD.inv(lon_a, lat_a, lon_b, lat_b)
    x, y = frame.to_local(np.array([lon_a, lon_b]), np.array([lat_a, lat_b]))
    local = math.hypot(x[1] - x[0], y[1] - y[0])
    # below a metre pyproj.Geod's own rounding dominates; r2 >= 100 keeps the pair apart
    assert abs(local - true) <= 1e-6 * true + 1e-6


def test_axes_point_east_and_north():
    frame = LocalFrame(45.0, 7.0)
    x, y = frame.to_local(np.array([7.01, 7.0]), np.array([45.0, 45.01]))
    assert x[0] > 700 and abs(y[0]) < 10
    assert abs(x[1]) < 1e-6 and y[1] > 1100


def test_antimeridian_frame_is_centred_between_the_sides():
    frame = LocalFrame.around([179.99, -179.99, -179.99, 179.99], [-17.0, -17.0, -16.99, -16.99])
    assert abs(abs(frame.lon0) - 180.0) < 1e-9
    x, _ = frame.to_local(np.array([179.99, -179.99]), np.array([-17.0, -17.0]))
    assert x[0] < 0 < x[1]
    assert abs(x[1] - x[0] - 2130) < 20  # 0.02 deg of longitude at 17 S


def test_unwrap_keeps_longitudes_continuous():
    out = unwrap_longitudes(np.array([179.9, -179.9, 180.0]), 179.9)
    assert np.allclose(out, [179.9, 180.1, 180.0])


def test_geometry_round_trip():
    frame = LocalFrame(-31.95, 115.86)
    poly = Polygon([(0, 0), (500, 0), (500, 300), (0, 300)], [[(100, 100), (100, 200), (200, 200)]])
    back = frame.geometry_to_local(frame.geometry_to_geo(poly))
    assert back.hausdorff_distance(poly) < 1e-6

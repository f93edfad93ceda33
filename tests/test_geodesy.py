"""WGS-84 geodesy around home: reference values, exact round trips, MAVLink integers."""

import math

import numpy as np
import pytest

from mavlink_contract.geodesy import (DEFAULT_HOME, WGS84_A, WGS84_B, Home, deg_to_e7, e7_to_deg,
                                      ecef_to_enu, ecef_to_geodetic, enu_to_ecef, enu_to_geodetic,
                                      geodetic_to_ecef, geodetic_to_enu, geodetic_to_mavlink,
                                      m_to_mm, mavlink_to_geodetic, mm_to_m)

# Homes: the thesis's university, and places where naive formulas break.
HOMES = [DEFAULT_HOME, Home(89.95, 10.0, 0.0), Home(0.0, 179.99, 50.0), Home(-45.0, -0.001, -100.0)]


def test_default_home_is_ufmg():
    assert (DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg, DEFAULT_HOME.alt_m) == (-19.8690, -43.9650, 800.0)


def test_reference_point_geographiclib():
    # GeographicLib CartConvert(1) man page, EXAMPLES:
    #   echo 33.3 44.4 6000 | CartConvert           => 3816209.60 3737108.55 3485109.57
    #   echo 33.3 44.4 6000 | CartConvert -l 33 44 20 => 37288.97 33374.29 5783.64
    # Printed to 2 decimals. Our u is 5783.6466: the man page's last digit is off by
    # 6.6 mm (another independent implementation shows the same residual).
    x, y, z = geodetic_to_ecef(33.3, 44.4, 6000.0)
    assert np.allclose([x, y, z], [3816209.60, 3737108.55, 3485109.57], atol=0.005, rtol=0)
    e, n, u = geodetic_to_enu(33.3, 44.4, 6000.0, Home(33.0, 44.0, 20.0))
    assert np.allclose([e, n, u], [37288.97, 33374.29, 5783.64], atol=0.01, rtol=0)
    lat, lon, alt = ecef_to_geodetic(3816209.60, 3737108.55, 3485109.57)
    assert abs(lat - 33.3) < 1e-7 and abs(lon - 44.4) < 1e-7 and abs(alt - 6000.0) < 0.01


def test_reference_points_axes_and_poles():
    assert np.allclose(geodetic_to_ecef(0.0, 0.0, 0.0), [WGS84_A, 0.0, 0.0], atol=1e-9)
    assert np.allclose(geodetic_to_ecef(0.0, 90.0, 10.0), [0.0, WGS84_A + 10.0, 0.0], atol=1e-8)
    assert np.allclose(geodetic_to_ecef(90.0, 0.0, 0.0), [0.0, 0.0, WGS84_B], atol=1e-8)
    lat, lon, alt = ecef_to_geodetic(0.0, 0.0, -(WGS84_B + 123.0))
    assert lat == -90.0 and abs(alt - 123.0) < 1e-6
    lat, lon, alt = ecef_to_geodetic(-WGS84_A, 0.0, 0.0)
    assert (lat, lon) == (0.0, 180.0) and abs(alt) < 1e-6


def test_degree_lengths_at_30_deg():
    # Wikipedia "Latitude", length of a degree at 30 deg: 110.852 km (lat), 96.486 km (lon).
    home = Home(30.0, 139.0, 0.0)
    step = 1e-3
    assert abs(geodetic_to_enu(30.0 + step, 139.0, 0.0, home)[1] / step - 110852.0) < 1.0
    assert abs(geodetic_to_enu(30.0, 139.0 + step, 0.0, home)[0] / step - 96486.0) < 1.0


def test_enu_axes_point_east_north_up():
    h = DEFAULT_HOME
    lat, lon, alt = enu_to_geodetic(0.0, 100.0, 0.0, h)
    assert lat > h.lat_deg and abs(lon - h.lon_deg) < 1e-12
    lat, lon, alt = enu_to_geodetic(100.0, 0.0, 0.0, h)
    assert lon > h.lon_deg and abs(lat - h.lat_deg) < 1e-6
    lat, lon, alt = enu_to_geodetic(0.0, 0.0, 7.0, h)
    assert abs(alt - 807.0) < 1e-6 and abs(lat - h.lat_deg) < 1e-12
    assert np.allclose(geodetic_to_enu(h.lat_deg, h.lon_deg, h.alt_m, h), 0.0, atol=1e-9)
    # the tangent plane is not flat earth: 10 km east the ellipsoid drops ~7.8 m below it
    _, _, alt = enu_to_geodetic(10e3, 0.0, 0.0, h)
    assert 7.0 < alt - h.alt_m < 8.5


@pytest.mark.parametrize("home", HOMES, ids=lambda h: f"{h.lat_deg},{h.lon_deg}")
def test_round_trip_local_geodetic_local_is_exact(home):
    rng = np.random.default_rng(1)
    e, n = rng.uniform(-10e3, 10e3, (2, 2000))
    u = rng.uniform(-1e3, 1e3, 2000)
    # include the corners of the 10 km box and its altitude extremes
    corners = np.array([[s1 * 10e3, s2 * 10e3, s3 * 1e3] for s1 in (-1, 1) for s2 in (-1, 1) for s3 in (-1, 1)])
    e, n, u = np.concatenate([e, corners[:, 0]]), np.concatenate([n, corners[:, 1]]), np.concatenate([u, corners[:, 2]])
    back = np.array(geodetic_to_enu(*enu_to_geodetic(e, n, u, home), home))
    err = np.linalg.norm(back - np.array([e, n, u]), axis=0).max()
    assert err < 1e-6, f"round-trip error {err:.3g} m"  # requirement is 1 mm; observed ~1e-8 m


def test_round_trip_geodetic_ecef_geodetic():
    rng = np.random.default_rng(2)
    lat = rng.uniform(-90, 90, 5000)
    lon = rng.uniform(-180, 180, 5000)
    alt = rng.uniform(-1e3, 1e5, 5000)
    lat2, lon2, alt2 = ecef_to_geodetic(*geodetic_to_ecef(lat, lon, alt))
    assert np.abs(lat2 - lat).max() < 1e-11
    dlon = (lon2 - lon + 180.0) % 360.0 - 180.0
    assert np.abs(dlon * np.cos(np.radians(lat))).max() < 1e-11
    assert np.abs(alt2 - alt).max() < 1e-6


def test_ecef_enu_inverse_and_scalar_types():
    e, n, u = ecef_to_enu(*enu_to_ecef(12.5, -3.0, 4.0))
    assert all(isinstance(c, float) for c in (e, n, u))
    assert np.allclose([e, n, u], [12.5, -3.0, 4.0], atol=1e-8)
    out = geodetic_to_enu(np.full((2, 3), -19.87), -43.965, 800.0)
    assert all(c.shape == (2, 3) for c in out)


def test_near_centre_is_rejected():
    with pytest.raises(ValueError, match="50 km"):
        ecef_to_geodetic(30000.0, 30000.0, 0.0)


def test_home_validation():
    with pytest.raises(ValueError, match="lat_deg"):
        Home(91.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="lon_deg"):
        Home(0.0, -181.0, 0.0)
    with pytest.raises(ValueError, match="alt_m"):
        Home(0.0, 0.0, float("nan"))


def test_mavlink_integer_encoding_and_rounding():
    assert deg_to_e7(-19.8690) == -198690000
    assert deg_to_e7(1.23456784) == 12345678 and deg_to_e7(1.23456786) == 12345679  # nearest
    assert deg_to_e7(-1.23456786) == -12345679                                     # symmetric
    assert m_to_mm(800.0004) == 800000 and m_to_mm(-0.0006) == -1
    assert e7_to_deg(-198690000) == -19.869 and mm_to_m(800000) == 800.0
    assert isinstance(deg_to_e7(1.0), int)
    assert DEFAULT_HOME.to_mavlink() == (-198690000, -439650000, 800000)
    assert Home.from_mavlink(*DEFAULT_HOME.to_mavlink()) == DEFAULT_HOME
    with pytest.raises(ValueError):
        m_to_mm(3e6)  # 3000 km does not fit int32 mm


def test_degE7_quantisation_error_below_1p2_cm():
    home = DEFAULT_HOME
    rng = np.random.default_rng(3)
    e, n = rng.uniform(-10e3, 10e3, (2, 20000))
    u = rng.uniform(-1e3, 1e3, 20000)
    lat, lon, alt = enu_to_geodetic(e, n, u, home)
    q = mavlink_to_geodetic(*geodetic_to_mavlink(lat, lon, alt))
    back = np.array(geodetic_to_enu(*q, home))
    d = back - np.array([e, n, u])
    horiz = np.hypot(d[0], d[1])
    # half a unit of 1e-7 deg: at most 5.6 mm north and 5.3 mm east here, 7.7 mm together
    half_unit = math.radians(0.5e-7) * WGS84_A
    assert horiz.max() < 0.012
    assert horiz.max() <= math.hypot(half_unit, half_unit * math.cos(math.radians(home.lat_deg))) * 1.01
    # half a millimetre, plus the horizontal error seen tilted by up to 10 km / R = 1.6 mrad
    assert np.abs(d[2]).max() < 0.5e-3 + 2e-5


def test_scalar_paths_agree_with_the_array_paths_and_give_the_same_mavlink_integers():
    """One point in floats takes the math-module path (the DGPS's per-fix conversions, ~13x faster than
    numpy on 1-element arrays). Measured: lat/lon within 3e-14 deg, heights and ENU within 3e-9 m (the
    ECEF subtraction at 6.4e6 m, ulp 1e-9 m); over 2000 points no degE7/mm integer differs. Bounds 1e-12 deg,
    1e-8 m."""
    rng = np.random.default_rng(4)
    for home in HOMES:
        for e, n, u in rng.normal(0.0, 200.0, (500, 3)):
            arr = [float(v[0]) for v in enu_to_geodetic(np.array([e]), np.array([n]), np.array([u]), home)]
            sca = enu_to_geodetic(float(e), float(n), float(u), home)
            assert all(isinstance(v, float) for v in sca)
            assert abs(arr[0] - sca[0]) < 1e-12 and abs(arr[1] - sca[1]) < 1e-12 and abs(arr[2] - sca[2]) < 1e-8
            assert geodetic_to_mavlink(*arr) == geodetic_to_mavlink(*sca)
            back = geodetic_to_enu(*sca, home)
            back_arr = geodetic_to_enu(np.array([sca[0]]), np.array([sca[1]]), np.array([sca[2]]), home)
            np.testing.assert_allclose(back, [e, n, u], atol=1e-6)
            np.testing.assert_allclose(back, np.ravel(back_arr), rtol=0, atol=1e-8)

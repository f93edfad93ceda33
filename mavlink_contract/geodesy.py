"""WGS-84 geodesy around a home point: geodetic <-> ECEF <-> local ENU.

The simulation lives in a flat local frame (world ENU, z up, origin at home);
MAVLink carries WGS-84 latitude/longitude as integers in 1e-7 degree and
altitude in millimetres. This module is the one place that converts between
them.

* ``geodetic_to_ecef`` is the textbook closed form.
* ``ecef_to_geodetic`` is the closed-form solution of Heikkinen (1982), as
  given by Zhu (1993). It is exact up to floating point (errors of order 1e-9 m
  in height, 1e-15 rad in latitude) for every point more than about 50 km from
  the Earth's centre, i.e. everywhere a vehicle can fly.
* The ENU frame is the tangent plane at home: e along local east, n along
  local north, u along the ellipsoid normal. It is exact, not a flat-earth
  approximation, so ``enu -> geodetic -> enu`` round-trips to floating point
  precision at any distance.

Heights are heights above the WGS-84 ellipsoid. The SITL assumes zero geoid
undulation, so the same number is sent as MAVLink AMSL altitude and as
``alt_ellipsoid``.

All functions accept floats or numpy arrays (broadcast against each other)
and return floats for scalar input, arrays otherwise.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

# WGS-84 defining constants (NIMA TR8350.2) and derived ones.
WGS84_A = 6378137.0                      # m, semi-major axis
WGS84_F = 1.0 / 298.257223563            # flattening
WGS84_B = WGS84_A * (1.0 - WGS84_F)      # m, semi-minor axis
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)     # first eccentricity squared
WGS84_EP2 = WGS84_E2 / (1.0 - WGS84_E2)  # second eccentricity squared

# MAVLink integer encodings.
DEG_E7 = 1e7     # lat/lon unit: 1e-7 degree
MM_PER_M = 1e3   # altitude unit: millimetre
INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1

_MIN_RADIUS_M = 50e3  # closed form valid outside the evolute (|p|, |z| < ~43 km)


def _out(x):
    """Return a Python float for 0-d input, the array otherwise."""
    x = np.asarray(x, dtype=float)
    return float(x) if x.ndim == 0 else x


@dataclass(frozen=True)
class Home:
    """Origin of the local ENU frame (WGS-84 geodetic).

    Parameters
    ----------
    lat_deg, lon_deg : float
        Geodetic latitude in [-90, 90] and longitude in [-180, 180], degrees.
    alt_m : float
        Height above the WGS-84 ellipsoid, metres.

    The default is the campus of the thesis's university (UFMG, Belo
    Horizonte, Brazil): lat -19.8690, lon -43.9650, 800 m.
    """

    lat_deg: float = -19.8690
    lon_deg: float = -43.9650
    alt_m: float = 800.0

    def __post_init__(self):
        for name in ("lat_deg", "lon_deg", "alt_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"Home.{name} must be a finite number, got {v!r}")
        if not -90.0 <= self.lat_deg <= 90.0:
            raise ValueError(f"Home.lat_deg must be in [-90, 90], got {self.lat_deg}")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise ValueError(f"Home.lon_deg must be in [-180, 180], got {self.lon_deg}")

    @functools.cached_property
    def ecef(self) -> np.ndarray:
        """ECEF position of home, metres (cached)."""
        return np.array(geodetic_to_ecef(self.lat_deg, self.lon_deg, self.alt_m))

    @functools.cached_property
    def r_enu_ecef(self) -> np.ndarray:
        """Rotation taking ECEF vector components to ENU components at home (cached)."""
        return ecef_to_enu_rotation(self.lat_deg, self.lon_deg)

    @functools.cached_property
    def ecef_tuple(self) -> tuple[float, float, float]:
        """:attr:`ecef` as floats (the scalar paths)."""
        return tuple(float(v) for v in self.ecef)

    @functools.cached_property
    def r_enu_ecef_rows(self) -> tuple[tuple[float, ...], ...]:
        """:attr:`r_enu_ecef` as rows of floats (the scalar paths)."""
        return tuple(tuple(float(v) for v in row) for row in self.r_enu_ecef)

    def to_mavlink(self) -> tuple[int, int, int]:
        """Home as MAVLink integers ``(lat_degE7, lon_degE7, alt_mm)``."""
        return geodetic_to_mavlink(self.lat_deg, self.lon_deg, self.alt_m)

    @classmethod
    def from_mavlink(cls, lat_e7: int, lon_e7: int, alt_mm: int) -> "Home":
        """Home from MAVLink integers (e.g. a HOME_POSITION or SET_HOME_POSITION message)."""
        lat, lon, alt = mavlink_to_geodetic(lat_e7, lon_e7, alt_mm)
        return cls(lat, lon, alt)


DEFAULT_HOME = Home()


_NUMBER = (float, int)


def _scalars(a, b, c) -> bool:
    """All three plain numbers (float, int or a numpy float, not a bool): the math-module paths apply."""
    if type(a) is float and type(b) is float and type(c) is float:     # the usual call, at once
        return True
    return (isinstance(a, _NUMBER) and isinstance(b, _NUMBER) and isinstance(c, _NUMBER)
            and bool not in (type(a), type(b), type(c)))


def _geodetic_to_ecef_scalar(lat_deg: float, lon_deg: float, h: float) -> tuple[float, float, float]:
    """:func:`geodetic_to_ecef` of one point with :mod:`math` (the same expressions)."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    sl, cl = math.sin(lat), math.cos(lat)
    n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * sl * sl)
    return (n + h) * cl * math.cos(lon), (n + h) * cl * math.sin(lon), (n * (1.0 - WGS84_E2) + h) * sl


def _ecef_to_geodetic_scalar(x: float, y: float, z: float) -> tuple[float, float, float]:
    """:func:`ecef_to_geodetic` of one point with :mod:`math` (the same expressions)."""
    a, b, e2 = WGS84_A, WGS84_B, WGS84_E2
    p2 = x * x + y * y
    p = math.sqrt(p2)
    z2 = z * z
    if p2 + z2 < _MIN_RADIUS_M**2:
        raise ValueError("ecef_to_geodetic: point within 50 km of the Earth's centre")
    f = 54.0 * b * b * z2
    g = p2 + (1.0 - e2) * z2 - e2 * (a * a - b * b)
    c = e2 * e2 * f * p2 / (g * g * g)
    s = math.cbrt(1.0 + c + math.sqrt(c * c + 2.0 * c))
    k = s + 1.0 + 1.0 / s
    pp = f / (3.0 * k * k * g * g)
    q = math.sqrt(1.0 + 2.0 * e2 * e2 * pp)
    r0 = (-pp * e2 * p / (1.0 + q)
          + math.sqrt(max(0.5 * a * a * (1.0 + 1.0 / q) - pp * (1.0 - e2) * z2 / (q * (1.0 + q)) - 0.5 * pp * p2, 0.0)))
    t = p - e2 * r0
    u = math.sqrt(t * t + z2)
    v = math.sqrt(t * t + (1.0 - e2) * z2)
    z0 = b * b * z / (a * v)
    h = u * (1.0 - b * b / (a * v))
    return math.degrees(math.atan2(z + WGS84_EP2 * z0, p)), math.degrees(math.atan2(y, x)), h


def geodetic_to_ecef(lat_deg, lon_deg, alt_m):
    """WGS-84 geodetic to Earth-centred Earth-fixed coordinates.

    Parameters
    ----------
    lat_deg, lon_deg : float or array_like
        Geodetic latitude and longitude, degrees.
    alt_m : float or array_like
        Height above the ellipsoid, metres.

    Returns
    -------
    x, y, z : float or ndarray
        ECEF coordinates, metres.
    """
    if _scalars(lat_deg, lon_deg, alt_m):
        return _geodetic_to_ecef_scalar(float(lat_deg), float(lon_deg), float(alt_m))
    lat = np.radians(np.asarray(lat_deg, dtype=float))
    lon = np.radians(np.asarray(lon_deg, dtype=float))
    h = np.asarray(alt_m, dtype=float)
    sl, cl = np.sin(lat), np.cos(lat)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sl * sl)  # prime-vertical radius of curvature
    x = (n + h) * cl * np.cos(lon)
    y = (n + h) * cl * np.sin(lon)
    z = (n * (1.0 - WGS84_E2) + h) * sl
    return _out(x), _out(y), _out(z)


def ecef_to_geodetic(x, y, z):
    """ECEF to WGS-84 geodetic, closed form (Heikkinen 1982 / Zhu 1993).

    Parameters
    ----------
    x, y, z : float or array_like
        ECEF coordinates, metres. Points less than 50 km from the Earth's
        centre are rejected: there (inside the evolute of the meridian
        ellipse) the closed form silently returns a wrong root.

    Returns
    -------
    lat_deg, lon_deg, alt_m : float or ndarray
        Latitude in [-90, 90], longitude in (-180, 180], height above the
        ellipsoid in metres.

    Raises
    ------
    ValueError
        If a point is within 50 km of the Earth's centre.
    """
    if _scalars(x, y, z):
        return _ecef_to_geodetic_scalar(float(x), float(y), float(z))
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    z = np.asarray(z, dtype=float)
    a, b, e2 = WGS84_A, WGS84_B, WGS84_E2
    p2 = x * x + y * y
    p = np.sqrt(p2)
    z2 = z * z
    if np.any(p2 + z2 < _MIN_RADIUS_M**2):
        raise ValueError("ecef_to_geodetic: point within 50 km of the Earth's centre")
    f = 54.0 * b * b * z2
    g = p2 + (1.0 - e2) * z2 - e2 * (a * a - b * b)
    c = e2 * e2 * f * p2 / (g * g * g)
    s = np.cbrt(1.0 + c + np.sqrt(c * c + 2.0 * c))
    k = s + 1.0 + 1.0 / s
    pp = f / (3.0 * k * k * g * g)
    q = np.sqrt(1.0 + 2.0 * e2 * e2 * pp)
    r0 = (-pp * e2 * p / (1.0 + q)
          + np.sqrt(np.maximum(  # clip rounding below 0 on the polar axis
              0.5 * a * a * (1.0 + 1.0 / q) - pp * (1.0 - e2) * z2 / (q * (1.0 + q)) - 0.5 * pp * p2, 0.0)))
    t = p - e2 * r0
    u = np.sqrt(t * t + z2)
    v = np.sqrt(t * t + (1.0 - e2) * z2)
    z0 = b * b * z / (a * v)
    h = u * (1.0 - b * b / (a * v))
    lat = np.arctan2(z + WGS84_EP2 * z0, p)
    lon = np.arctan2(y, x)
    return _out(np.degrees(lat)), _out(np.degrees(lon)), _out(h)


def ecef_to_enu_rotation(lat_deg: float, lon_deg: float) -> np.ndarray:
    """Rotation matrix R with ``v_enu = R @ v_ecef`` at the given geodetic point.

    Rows are the local east, north and up unit vectors in ECEF.
    """
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    sl, cl = math.sin(lat), math.cos(lat)
    so, co = math.sin(lon), math.cos(lon)
    return np.array([[-so, co, 0.0],
                     [-sl * co, -sl * so, cl],
                     [cl * co, cl * so, sl]])


def ecef_to_enu(x, y, z, home: Home = DEFAULT_HOME):
    """ECEF position to local ENU around ``home``.

    Returns
    -------
    e, n, u : float or ndarray
        East, north, up of the point relative to home, metres.
    """
    if _scalars(x, y, z):
        (r0, r1, r2), o = home.r_enu_ecef_rows, home.ecef_tuple
        d0, d1, d2 = float(x) - o[0], float(y) - o[1], float(z) - o[2]
        return (r0[0] * d0 + r0[1] * d1 + r0[2] * d2, r1[0] * d0 + r1[1] * d1 + r1[2] * d2,
                r2[0] * d0 + r2[1] * d1 + r2[2] * d2)
    d = np.stack(np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float),
                                     np.asarray(z, float)), axis=-1) - home.ecef
    enu = d @ home.r_enu_ecef.T
    return _out(enu[..., 0]), _out(enu[..., 1]), _out(enu[..., 2])


def enu_to_ecef(e, n, u, home: Home = DEFAULT_HOME):
    """Local ENU around ``home`` to ECEF position, metres."""
    if _scalars(e, n, u):
        (r0, r1, r2), o = home.r_enu_ecef_rows, home.ecef_tuple
        e, n, u = float(e), float(n), float(u)
        return (e * r0[0] + n * r1[0] + u * r2[0] + o[0], e * r0[1] + n * r1[1] + u * r2[1] + o[1],
                e * r0[2] + n * r1[2] + u * r2[2] + o[2])
    enu = np.stack(np.broadcast_arrays(np.asarray(e, float), np.asarray(n, float),
                                       np.asarray(u, float)), axis=-1)
    xyz = enu @ home.r_enu_ecef + home.ecef  # R is orthonormal: R^-1 = R^T
    return _out(xyz[..., 0]), _out(xyz[..., 1]), _out(xyz[..., 2])


def geodetic_to_enu(lat_deg, lon_deg, alt_m, home: Home = DEFAULT_HOME):
    """WGS-84 geodetic to local ENU around ``home``.

    Parameters
    ----------
    lat_deg, lon_deg : float or array_like
        Degrees.
    alt_m : float or array_like
        Height above the ellipsoid, metres.
    home : Home
        Origin of the ENU frame.

    Returns
    -------
    e, n, u : float or ndarray
        Metres east, north and up of home (u along home's ellipsoid normal).
    """
    return ecef_to_enu(*geodetic_to_ecef(lat_deg, lon_deg, alt_m), home=home)


def enu_to_geodetic(e, n, u, home: Home = DEFAULT_HOME):
    """Local ENU around ``home`` to WGS-84 geodetic.

    Returns
    -------
    lat_deg, lon_deg, alt_m : float or ndarray
        Degrees, degrees, metres above the ellipsoid.
    """
    return ecef_to_geodetic(*enu_to_ecef(e, n, u, home=home))


# --- MAVLink integer encodings -------------------------------------------------
# Rounding is to the nearest integer (ties to even, numpy.rint). The worst-case
# quantisation error is half a unit: 0.5e-7 deg = 5.6 mm along a meridian
# (less along a parallel), 0.5 mm in altitude.

def _to_int(value, scale: float, name: str):
    v = np.rint(np.asarray(value, dtype=float) * scale)
    if not np.all(np.isfinite(v)) or np.any(v < INT32_MIN) or np.any(v > INT32_MAX):
        raise ValueError(f"{name} {value!r} does not fit a MAVLink int32")
    return int(v) if v.ndim == 0 else v.astype(np.int64)


def deg_to_e7(deg):
    """Degrees to MAVLink int32 degE7, rounded to nearest (ties to even)."""
    return _to_int(deg, DEG_E7, "angle")


def e7_to_deg(e7):
    """MAVLink degE7 integer to degrees."""
    return _out(np.asarray(e7, dtype=float) / DEG_E7)


def m_to_mm(m):
    """Metres to MAVLink int32 millimetres, rounded to nearest (ties to even)."""
    return _to_int(m, MM_PER_M, "altitude")


def mm_to_m(mm):
    """MAVLink millimetre integer to metres."""
    return _out(np.asarray(mm, dtype=float) / MM_PER_M)


def geodetic_to_mavlink(lat_deg, lon_deg, alt_m):
    """Geodetic position to MAVLink integers ``(lat_degE7, lon_degE7, alt_mm)``."""
    return deg_to_e7(lat_deg), deg_to_e7(lon_deg), m_to_mm(alt_m)


def mavlink_to_geodetic(lat_e7, lon_e7, alt_mm):
    """MAVLink integers ``(lat_degE7, lon_degE7, alt_mm)`` to degrees, degrees, metres."""
    return e7_to_deg(lat_e7), e7_to_deg(lon_e7), mm_to_m(alt_mm)


def field_home(path=None) -> Home:
    """The simulated field's home (``home_*`` keys of ``params/sensors.yaml``, through the one loader).

    Both the SITL (which emulates the DGPS around it) and the autopilot (whose
    ENU frame it is the origin of) are told it, like a SITL ``--home``.
    """
    from configuration.loader import load_file

    v = load_file("gps", path).values
    return Home(v["home_lat_deg"], v["home_lon_deg"], v["home_alt_m"])


# ---------------------------------------------------------------------------- barometric height

ISA_P0_HPA = 1013.25        # hPa, ISA sea-level pressure
ISA_T0_K = 288.15           # K, ISA sea-level temperature
ISA_LAPSE_K_M = 0.0065      # K/m, ISA tropospheric lapse rate
_ISA_EXP = 5.255877         # g M / (R L) of the ISA troposphere


def isa_pressure_hpa(alt_m: float) -> float:
    """Static pressure (hPa) of the ISA troposphere at ``alt_m`` above mean sea level.

    >>> round(isa_pressure_hpa(0.0), 2), round(isa_pressure_hpa(800.0), 2)
    (1013.25, 920.76)
    """
    return ISA_P0_HPA * (1.0 - ISA_LAPSE_K_M * float(alt_m) / ISA_T0_K) ** _ISA_EXP


def isa_altitude_m(pressure_hpa: float) -> float:
    """Height above mean sea level (m) of an ISA-troposphere pressure, the inverse of :func:`isa_pressure_hpa`.

    >>> round(isa_altitude_m(isa_pressure_hpa(810.0)), 6)
    810.0
    """
    return ISA_T0_K / ISA_LAPSE_K_M * (1.0 - (float(pressure_hpa) / ISA_P0_HPA) ** (1.0 / _ISA_EXP))

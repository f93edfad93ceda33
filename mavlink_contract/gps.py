"""DGPS fixes on the SITL link: the one fix type, GPS_RAW_INT + HIL_GPS encoding and decoding.

A fix crosses the link as two common-dialect messages with the same
``time_usec`` (its time of validity): GPS_RAW_INT (lat/lon degE7, alt mm,
accuracies in mm and mm/s) and HIL_GPS (its NED velocity in cm/s, which
GPS_RAW_INT lacks). :class:`GpsFix` is what the SITL's receiver measures and
what the autopilot decodes; :func:`encode_fix` and :class:`GpsFixDecoder` are
the only code that turns one into the other.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from . import frames
from .geodesy import DEG_E7, INT32_MAX, INT32_MIN, MM_PER_M, Home, deg_to_e7, geodetic_to_enu, m_to_mm

GPS_FIX_TYPE_DGPS = 4   # MAVLink GPS_FIX_TYPE_DGPS: 3D fix with DGPS/SBAS corrections
UINT16_MAX = 65535      # MAVLink "unknown" for eph, epv, vel, cog
MAX_FIX_RANGE_M = 100_000.0   # a decoded fix farther than this from home is implausible


@dataclass(slots=True)
class GpsFix:
    """One DGPS fix, as the receiver reports it.

    A value: nothing changes a fix once it is made (not frozen, as :class:`~mavlink_contract.sim_link.SensorFrame`:
    a frozen dataclass of these fields costs four times as much to build, twice per fix).

    Attributes
    ----------
    seq : int or None
        Fix index k (the fix is valid at ``t_validity = k / rate_hz``); None once
        decoded from the wire, which does not carry it.
    t_validity : float
        Sim time the measurement refers to, s.
    t_available : float
        Sim time the fix reaches the autopilot, ``t_validity + latency_s``.
    time_usec : int
        ``t_validity`` in integer microseconds (MAVLink ``time_usec``).
    p_enu, v_enu : tuple of 3 floats
        Measured position (m, relative to home) and velocity (m/s), world ENU.
    lat_deg, lon_deg, alt_m : float
        Measured position as WGS-84 geodetic (height above the ellipsoid).
    h_acc_m, v_acc_m, vel_acc_m_s : float
        1-sigma accuracy per axis: horizontal and vertical position, velocity.
    fix_type : int
        MAVLink GPS_FIX_TYPE; 4 (DGPS) from the emulator.
    satellites_visible : int
        Number of satellites reported.
    """

    seq: int | None
    t_validity: float
    t_available: float
    time_usec: int
    p_enu: tuple[float, float, float]
    v_enu: tuple[float, float, float]
    lat_deg: float
    lon_deg: float
    alt_m: float
    h_acc_m: float
    v_acc_m: float
    vel_acc_m_s: float
    fix_type: int
    satellites_visible: int

    @property
    def v_ned(self) -> np.ndarray:
        """Measured velocity in world NED, m/s."""
        return frames.enu_to_ned(self.v_enu)

    @property
    def ground_speed_m_s(self) -> float:
        """Horizontal speed, m/s."""
        return math.hypot(self.v_enu[0], self.v_enu[1])

    @property
    def course_deg(self) -> float:
        """Course over ground in [0, 360), degrees clockwise from north."""
        return math.degrees(math.atan2(self.v_enu[0], self.v_enu[1])) % 360.0

    def _common_values(self) -> tuple[int, ...]:
        """The wire values both messages carry, in their argument order: time_usec, fix_type, lat, lon, alt, eph,
        epv, vel, cog, satellites_visible (HIL_GPS puts vn, ve, vd before cog)."""
        lat, lon = _wire_int(self.lat_deg, DEG_E7, deg_to_e7), _wire_int(self.lon_deg, DEG_E7, deg_to_e7)
        alt = _wire_int(self.alt_m, MM_PER_M, m_to_mm)
        cog = int(round(self.course_deg * 100.0)) % 36000
        vel = min(int(round(self.ground_speed_m_s * 100.0)), UINT16_MAX - 1)
        return (self.time_usec, self.fix_type, lat, lon, alt, UINT16_MAX, UINT16_MAX, vel, cog,
                self.satellites_visible)

    def _accuracies(self) -> tuple[int, int, int]:
        """GPS_RAW_INT's h_acc, v_acc (mm) and vel_acc (mm/s)."""
        return (int(round(self.h_acc_m * 1e3)), int(round(self.v_acc_m * 1e3)),
                int(round(self.vel_acc_m_s * 1e3)))

    def _velocity_ned_cm_s(self) -> tuple[int, int, int]:
        """HIL_GPS's vn, ve, vd (cm/s): NED = (n, e, -u), as frames.enu_to_ned."""
        e, n, u = self.v_enu
        return int(round(float(n) * 100.0)), int(round(float(e) * 100.0)), int(round(-float(u) * 100.0))

    def gps_raw_int_fields(self) -> dict[str, int]:
        """Keyword arguments of MAVLink GPS_RAW_INT (integers in wire units).

        lat/lon degE7, alt and alt_ellipsoid mm (zero geoid undulation),
        vel cm/s, cog cdeg, h_acc/v_acc mm, vel_acc mm/s; DOPs are not
        modelled (eph = epv = UINT16_MAX, "unknown"), nor is GPS yaw (0).
        """
        return dict(zip(_GPS_RAW_INT_ARGS, _gps_raw_int_args(self, self._common_values())))

    def hil_gps_fields(self, gps_id: int = 0) -> dict[str, int]:
        """Keyword arguments of MAVLink HIL_GPS (vn/ve/vd in cm/s, NED)."""
        return dict(zip(_HIL_GPS_ARGS, _hil_gps_args(self, self._common_values(), gps_id)))


_GPS_RAW_INT_ARGS = ("time_usec", "fix_type", "lat", "lon", "alt", "eph", "epv", "vel", "cog", "satellites_visible",
                     "alt_ellipsoid", "h_acc", "v_acc", "vel_acc", "hdg_acc", "yaw")
_HIL_GPS_ARGS = ("time_usec", "fix_type", "lat", "lon", "alt", "eph", "epv", "vel", "vn", "ve", "vd", "cog",
                 "satellites_visible", "id", "yaw")


def _gps_raw_int_args(fix: GpsFix, common: tuple) -> tuple:
    """GPS_RAW_INT's arguments in ``*_encode`` order (:data:`_GPS_RAW_INT_ARGS`): alt_ellipsoid = alt, no yaw."""
    return (*common, common[4], *fix._accuracies(), 0, 0)


def _hil_gps_args(fix: GpsFix, common: tuple, gps_id: int = 0) -> tuple:
    """HIL_GPS's arguments in ``*_encode`` order (:data:`_HIL_GPS_ARGS`): the velocity before cog, no yaw."""
    return (*common[:8], *fix._velocity_ned_cm_s(), common[8], common[9], gps_id, 0)


def _wire_int(value: float, scale: float, encode) -> int:
    """``encode(value)`` (:func:`geodesy.deg_to_e7`, :func:`geodesy.m_to_mm`) of one float, without numpy.

    The same product rounded half to even (Python's ``round`` of a float is
    numpy's ``rint``); a value that does not fit an int32 goes to ``encode``,
    which raises its error.
    """
    v = float(value) * scale
    if math.isfinite(v):
        r = round(v)
        if INT32_MIN <= r <= INT32_MAX:
            return r
    return encode(value)


def encode_fix(mav: mavlink.MAVLink, fix: GpsFix) -> list:
    """GPS_RAW_INT and HIL_GPS of one fix (GPS_RAW_INT first)."""
    common = fix._common_values()
    return [mav.gps_raw_int_encode(*_gps_raw_int_args(fix, common)), mav.hil_gps_encode(*_hil_gps_args(fix, common))]


class GpsFixDecoder:
    """Pairs GPS_RAW_INT with HIL_GPS of the same ``time_usec`` into a :class:`GpsFix` in ENU.

    Fixes without a 3-D fix, out of the lat/lon range, or farther than
    ``MAX_FIX_RANGE_M`` from home are dropped and counted in ``rejected``.
    ``last_raw_fields`` holds the GPS_RAW_INT fields of the newest fix (what
    the autopilot forwards to ground stations).
    """

    def __init__(self, home: Home, keep: int = 16):
        self.home = home
        self.keep = keep
        self.rejected = 0
        self.last_raw_fields: Mapping | None = None      # MessageFields of the newest fix's GPS_RAW_INT
        self._raw: dict[int, object] = {}
        self._vel: dict[int, object] = {}

    def feed(self, msg) -> GpsFix | None:
        """A GPS_RAW_INT or HIL_GPS message; returns the fix once both halves arrived."""
        kind = msg.get_type()
        if kind == "GPS_RAW_INT":
            store = self._raw
        elif kind == "HIL_GPS":
            store = self._vel
        else:
            return None
        key = msg.time_usec
        store[key] = msg
        while len(store) > self.keep:
            store.pop(next(iter(store)))
        if key not in self._raw or key not in self._vel:
            return None
        return self._decode(key, self._raw.pop(key), self._vel.pop(key))

    def _decode(self, key: int, raw, vel) -> GpsFix | None:
        if raw.fix_type < mavlink.GPS_FIX_TYPE_3D_FIX:
            return None
        if not (abs(raw.lat) <= 900_000_000 and abs(raw.lon) <= 1_800_000_000):
            self.rejected += 1
            return None
        lat, lon, alt = raw.lat * 1e-7, raw.lon * 1e-7, raw.alt * 1e-3
        e, n, u = geodetic_to_enu(lat, lon, alt, self.home)
        e, n, u = float(e), float(n), float(u)
        if math.hypot(e, n) > MAX_FIX_RANGE_M:
            self.rejected += 1
            return None
        v = (vel.ve * 0.01, vel.vn * 0.01, -(vel.vd * 0.01))    # cm/s NED -> m/s ENU, as frames.ned_to_enu
        self.last_raw_fields = MessageFields(raw)
        t = key * 1e-6
        # GpsFix(seq, t_validity, t_available, time_usec, p_enu, v_enu, lat_deg, lon_deg, alt_m, h_acc_m, v_acc_m,
        #        vel_acc_m_s, fix_type, satellites_visible)
        return GpsFix(None, t, t, int(key), (e, n, u), v, lat, lon, alt, raw.h_acc * 1e-3, raw.v_acc * 1e-3,
                      raw.vel_acc * 1e-3, int(raw.fix_type), int(raw.satellites_visible))


class MessageFields(Mapping):
    """A received message's fields as a read-only mapping (name: value), read from the message when asked: what a
    fix's GPS_RAW_INT holds, built only where a ground station's stream forwards it."""

    __slots__ = ("_msg",)

    def __init__(self, msg):
        self._msg = msg

    def __getitem__(self, name: str):
        if name not in self._msg.get_fieldnames():
            raise KeyError(name)
        return getattr(self._msg, name)

    def __iter__(self):
        return iter(self._msg.get_fieldnames())

    def __len__(self) -> int:
        return len(self._msg.get_fieldnames())

    def __repr__(self) -> str:
        return f"MessageFields({dict(self)!r})"

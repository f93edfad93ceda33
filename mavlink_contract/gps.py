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
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from . import frames
from .geodesy import Home, deg_to_e7, geodetic_to_enu, m_to_mm

GPS_FIX_TYPE_DGPS = 4   # MAVLink GPS_FIX_TYPE_DGPS: 3D fix with DGPS/SBAS corrections
UINT16_MAX = 65535      # MAVLink "unknown" for eph, epv, vel, cog
MAX_FIX_RANGE_M = 100_000.0   # a decoded fix farther than this from home is implausible


@dataclass(frozen=True)
class GpsFix:
    """One DGPS fix, as the receiver reports it.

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

    def _common_fields(self) -> dict[str, int]:
        lat, lon, alt = deg_to_e7(self.lat_deg), deg_to_e7(self.lon_deg), m_to_mm(self.alt_m)
        cog = int(round(self.course_deg * 100.0)) % 36000
        return {"time_usec": self.time_usec, "fix_type": self.fix_type, "lat": lat, "lon": lon,
                "alt": alt, "eph": UINT16_MAX, "epv": UINT16_MAX,
                "vel": min(int(round(self.ground_speed_m_s * 100.0)), UINT16_MAX - 1),
                "cog": cog, "satellites_visible": self.satellites_visible}

    def gps_raw_int_fields(self) -> dict[str, int]:
        """Keyword arguments of MAVLink GPS_RAW_INT (integers in wire units).

        lat/lon degE7, alt and alt_ellipsoid mm (zero geoid undulation),
        vel cm/s, cog cdeg, h_acc/v_acc mm, vel_acc mm/s; DOPs are not
        modelled (eph = epv = UINT16_MAX, "unknown"), nor is GPS yaw (0).
        """
        out = self._common_fields()
        out.update(alt_ellipsoid=out["alt"], h_acc=int(round(self.h_acc_m * 1e3)),
                   v_acc=int(round(self.v_acc_m * 1e3)), vel_acc=int(round(self.vel_acc_m_s * 1e3)),
                   hdg_acc=0, yaw=0)
        return out

    def hil_gps_fields(self, gps_id: int = 0) -> dict[str, int]:
        """Keyword arguments of MAVLink HIL_GPS (vn/ve/vd in cm/s, NED)."""
        out = self._common_fields()
        vn, ve, vd = (int(round(c * 100.0)) for c in self.v_ned)
        out.update(vn=vn, ve=ve, vd=vd, id=gps_id, yaw=0)
        return out


def encode_fix(mav: mavlink.MAVLink, fix: GpsFix) -> list:
    """GPS_RAW_INT and HIL_GPS of one fix (GPS_RAW_INT first)."""
    return [mav.gps_raw_int_encode(**fix.gps_raw_int_fields()), mav.hil_gps_encode(**fix.hil_gps_fields())]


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
        self.last_raw_fields: dict | None = None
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
        e, n, u = (float(c) for c in geodetic_to_enu(lat, lon, alt, self.home))
        if math.hypot(e, n) > MAX_FIX_RANGE_M:
            self.rejected += 1
            return None
        v = frames.ned_to_enu(np.array([vel.vn, vel.ve, vel.vd], dtype=float) * 0.01)
        self.last_raw_fields = {f: getattr(raw, f) for f in raw.get_fieldnames()}
        t = key * 1e-6
        return GpsFix(seq=None, t_validity=t, t_available=t, time_usec=int(key), p_enu=(e, n, u),
                      v_enu=tuple(float(c) for c in v), lat_deg=lat, lon_deg=lon, alt_m=alt,
                      h_acc_m=raw.h_acc * 1e-3, v_acc_m=raw.v_acc * 1e-3, vel_acc_m_s=raw.vel_acc * 1e-3,
                      fix_type=int(raw.fix_type), satellites_visible=int(raw.satellites_visible))

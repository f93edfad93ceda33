"""Emulated DGPS receiver and known-force noise (thesis section 5.5).

The thesis simulates a Novatel OEMStar in DGPS mode: fixes at T_s = 0.1 s held
by a zero-order hold, white Gaussian noise with 3-sigma = 1.5 m on position and
0.1 m/s on velocity, and 3-sigma = 1 N on the translational forces that the
LKFUI treats as known. :class:`DgpsEmulator` produces such fixes from the true
ENU state, optionally late (``latency_s``) or missing (``dropout_prob``,
``outages``); :class:`ForceNoise` perturbs the known forces. Parameters come
from ``params/sensors.yaml`` through :func:`load_sensors`.

Timing is exact: fix k is valid at ``t_k = k / rate_hz``, computed from the
integer k, never by accumulating the period, so there is no drift however long
the run.

Randomness is seeded. The GPS noise, the GPS dropouts and the force noise use
separate streams derived from one seed (``numpy.random.SeedSequence`` with a
different ``spawn_key`` each), so one run seed can drive all of them, and
turning dropouts on or off does not change the noise of the fixes that remain.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from dynamics.config import ParamError, as_float, check_keys, load_yaml_mapping, merge_overrides, params_path
from mavlink_contract import frames
from mavlink_contract.geodesy import Home, deg_to_e7, enu_to_geodetic, m_to_mm

GPS_FIX_TYPE_DGPS = 4   # MAVLink GPS_FIX_TYPE_DGPS: 3D fix with DGPS/SBAS corrections
UINT16_MAX = 65535      # MAVLink "unknown" for eph, epv, vel, cog

# Tolerance on sim time when deciding whether a fix is due (s): a sim clock
# computed as i * 0.01 may land a few ulps before k * 0.1.
TIME_EPS_S = 1e-9

# spawn_key tags of the independent random streams derived from one seed.
_STREAM_GPS_NOISE = 0x47505331  # "GPS1"
_STREAM_GPS_DROP = 0x47505332   # "GPS2"
_STREAM_FORCE = 0x46524331      # "FRC1"

_SCALARS = {  # key -> constraint for as_float
    "rate_hz": "positive",
    "pos_sigma3_m": "nonnegative",
    "vel_sigma3_m_s": "nonnegative",
    "force_sigma3_n": "nonnegative",
    "latency_s": "nonnegative",
    "dropout_prob": "nonnegative",
    "home_lat_deg": "",
    "home_lon_deg": "",
    "home_alt_m": "",
}
_KEYS = tuple(_SCALARS) + ("outages", "satellites")


def _rng(seed, stream: int) -> np.random.Generator:
    """Generator for one named stream of a run seed (int, SeedSequence or None)."""
    if isinstance(seed, np.random.SeedSequence):
        ss = np.random.SeedSequence(seed.entropy, spawn_key=tuple(seed.spawn_key) + (stream,))
    else:
        ss = np.random.SeedSequence(seed, spawn_key=(stream,))
    return np.random.default_rng(ss)


@dataclass(frozen=True)
class SensorParams:
    """Validated contents of ``params/sensors.yaml`` (SI units, see that file).

    ``*_sigma3_*`` are 3-sigma values per axis, as the thesis gives them; the
    ``*_sigma*`` properties are the 1-sigma standard deviations.
    """

    rate_hz: float
    pos_sigma3_m: float
    vel_sigma3_m_s: float
    force_sigma3_n: float
    latency_s: float
    dropout_prob: float
    outages: tuple[tuple[float, float], ...]
    home_lat_deg: float
    home_lon_deg: float
    home_alt_m: float
    satellites: int
    source: str = dataclasses.field(default="<code>", compare=False)

    @property
    def period_s(self) -> float:
        """Nominal fix period 1 / rate_hz, s (for display; fix times use k / rate_hz)."""
        return 1.0 / self.rate_hz

    @property
    def pos_sigma_m(self) -> float:
        """Position noise standard deviation per axis, m."""
        return self.pos_sigma3_m / 3.0

    @property
    def vel_sigma_m_s(self) -> float:
        """Velocity noise standard deviation per axis, m/s."""
        return self.vel_sigma3_m_s / 3.0

    @property
    def force_sigma_n(self) -> float:
        """Known-force noise standard deviation per axis, N."""
        return self.force_sigma3_n / 3.0

    @property
    def home(self) -> Home:
        """Origin of the local ENU frame."""
        return Home(self.home_lat_deg, self.home_lon_deg, self.home_alt_m)

    def as_dict(self) -> dict[str, Any]:
        """Plain mapping of every parameter (lists for the outages), without ``source``."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "source"}
        out["outages"] = [list(w) for w in self.outages]
        return out

    def with_overrides(self, overrides: Iterable[str] | Mapping[str, Any] | None,
                       source: str = "--set") -> "SensorParams":
        """A copy with some keys replaced, validated like the file."""
        data = merge_overrides(self.as_dict(), overrides, _KEYS, "sensor", source)
        return self if data is None else _validate(data, f"{self.source} + {source}")


def _validate(data: Mapping[str, Any], source: str) -> SensorParams:
    check_keys(data, _KEYS, source)
    v: dict[str, Any] = {}
    for key, constraint in _SCALARS.items():
        v[key] = as_float(source, key, data[key], positive=constraint == "positive",
                          nonnegative=constraint == "nonnegative")
    if v["dropout_prob"] > 1.0:
        raise ParamError(source, "dropout_prob", f"must be in [0, 1], got {data['dropout_prob']!r}")
    if not -90.0 <= v["home_lat_deg"] <= 90.0:
        raise ParamError(source, "home_lat_deg", f"must be in [-90, 90], got {data['home_lat_deg']!r}")
    if not -180.0 <= v["home_lon_deg"] <= 180.0:
        raise ParamError(source, "home_lon_deg", f"must be in [-180, 180], got {data['home_lon_deg']!r}")
    sats = data["satellites"]
    if isinstance(sats, bool) or not isinstance(sats, int):
        raise ParamError(source, "satellites", f"expected an integer, got {type(sats).__name__} {sats!r}")
    if not 0 <= sats <= 255:
        raise ParamError(source, "satellites", f"must be in [0, 255] (uint8), got {sats}")
    v["satellites"] = sats
    raw = data["outages"]
    if raw is None:
        raw = []
    if not isinstance(raw, (list, tuple)):
        raise ParamError(source, "outages", f"expected a list of [t0, t1] pairs, got {raw!r}")
    windows = []
    for i, w in enumerate(raw):
        key = f"outages[{i}]"
        if not isinstance(w, (list, tuple)) or len(w) != 2:
            raise ParamError(source, key, f"expected [t0, t1], got {w!r}")
        t0 = as_float(source, f"{key}[0]", w[0])
        t1 = as_float(source, f"{key}[1]", w[1])
        if t1 < t0:
            raise ParamError(source, key, f"t1 must be >= t0, got [{t0}, {t1}]")
        windows.append((t0, t1))
    v["outages"] = tuple(windows)
    return SensorParams(**v, source=source)


def load_sensors(path: str | Path | None = None,
                 overrides: Iterable[str] | Mapping[str, Any] | None = None) -> SensorParams:
    """Load and validate ``params/sensors.yaml`` (or ``path``), then apply overrides.

    Parameters
    ----------
    path : str or Path, optional
        YAML file; default ``params/sensors.yaml``.
    overrides : list of "key=value" or mapping, optional
        Per-run replacements, validated like the file.

    Returns
    -------
    SensorParams

    Raises
    ------
    ParamError
        Naming the file, the key and the problem: unknown or missing key,
        wrong type, negative sigma or latency, ``rate_hz <= 0``,
        ``dropout_prob`` outside [0, 1], home out of range, bad outage window.
    """
    path = Path(path) if path is not None else params_path("sensors.yaml")
    params = _validate(load_yaml_mapping(path), str(path))
    return params.with_overrides(overrides) if overrides else params


@dataclass(frozen=True)
class GpsFix:
    """One DGPS fix, as the receiver reports it.

    Attributes
    ----------
    seq : int
        Fix index k; the fix is valid at ``t_validity = k / rate_hz``.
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
        MAVLink GPS_FIX_TYPE; always 4 (DGPS).
    satellites_visible : int
        Number of satellites reported.
    """

    seq: int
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


class DgpsEmulator:
    """10 Hz DGPS receiver fed with the true ENU state (thesis section 5.5).

    Call :meth:`sample` once per simulation step with the true position and
    velocity. Fix k is taken at ``t_k = k / rate_hz`` (the first k is the first
    grid point at or after the first call), corrupted by independent Gaussian
    noise per axis, and delivered at ``t_k + latency_s``; a fix may be lost
    with probability ``dropout_prob`` or because ``t_k`` falls in an outage
    window ``[t0, t1]``.

    Parameters
    ----------
    params : SensorParams, optional
        Default :func:`load_sensors`.
    seed : int, numpy.random.SeedSequence or None
        Run seed; the same seed gives identical fixes, ``None`` draws fresh
        entropy. The GPS uses its own streams of this seed (see module doc).
    """

    def __init__(self, params: SensorParams | None = None, seed: int | np.random.SeedSequence | None = 0):
        self.params = params if params is not None else load_sensors()
        self.home = self.params.home
        # Fix fresh entropy once, so reset() replays the same run.
        self.seed = np.random.SeedSequence().entropy if seed is None else seed
        self.reset()

    def reset(self) -> None:
        """Restart the receiver: same random streams as a fresh instance, no pending fixes."""
        self._noise_rng = _rng(self.seed, _STREAM_GPS_NOISE)
        self._drop_rng = _rng(self.seed, _STREAM_GPS_DROP)
        self._next_k: int | None = None
        self._last_t = -math.inf
        self._pending: deque[GpsFix] = deque()
        self.fixes_taken = 0
        self.fixes_dropped = 0

    def fix_time(self, k: int) -> float:
        """Time of validity of fix k, s: ``k / rate_hz`` from the integer k (no accumulation)."""
        return k / self.params.rate_hz

    def _fix_usec(self, k: int) -> int:
        return int(round(k * 1_000_000 / self.params.rate_hz))

    def _first_k(self, t: float) -> int:
        k = max(0, math.ceil((t - TIME_EPS_S) * self.params.rate_hz))
        while k > 0 and self.fix_time(k - 1) >= t - TIME_EPS_S:
            k -= 1
        while self.fix_time(k) < t - TIME_EPS_S:
            k += 1
        return k

    def _in_outage(self, t: float) -> bool:
        return any(t0 <= t <= t1 for t0, t1 in self.params.outages)

    def sample(self, t: float, p_enu, v_enu) -> list[GpsFix]:
        """Advance the receiver to sim time ``t`` and return the fixes delivered by then.

        Parameters
        ----------
        t : float
            Current sim time, s; must not decrease between calls.
        p_enu, v_enu : array_like, shape (3,)
            True position (m, relative to home) and velocity (m/s) at ``t``,
            world ENU. A fix valid at ``t_k <= t`` uses ``p + v (t_k - t)``,
            which is the true state itself when the sim step lands on the
            GPS grid (the usual 0.01 s step does).

        Returns
        -------
        list of GpsFix
            Fixes with ``t_available <= t`` not returned before, oldest first
            (possibly empty).
        """
        t = float(t)
        if t < self._last_t:
            raise ValueError(f"DgpsEmulator.sample: time went backwards ({t} < {self._last_t})")
        self._last_t = t
        p = np.asarray(p_enu, dtype=float).reshape(3)
        v = np.asarray(v_enu, dtype=float).reshape(3)
        if self._next_k is None:
            self._next_k = self._first_k(t)
        k0 = self._next_k
        k1 = k0
        while self.fix_time(k1) <= t + TIME_EPS_S:
            k1 += 1
        if k1 > k0:
            self._take(np.arange(k0, k1), t, p, v)
            self._next_k = k1
        out = []
        while self._pending and self._pending[0].t_available <= t + TIME_EPS_S:
            out.append(self._pending.popleft())
        return out

    def _take(self, ks: np.ndarray, t: float, p: np.ndarray, v: np.ndarray) -> None:
        """Measure fixes ks (batched; same draws as one at a time) and queue the kept ones."""
        prm = self.params
        m = len(ks)
        tk = np.array([self.fix_time(int(k)) for k in ks])
        # Noise first, for every fix, so dropouts never shift the noise stream.
        z = self._noise_rng.standard_normal((m, 6))
        lost = self._drop_rng.random(m) < prm.dropout_prob
        sig = np.array([prm.pos_sigma_m] * 3 + [prm.vel_sigma_m_s] * 3)
        pm = p + np.outer(tk - t, v) + z[:, :3] * sig[:3]
        vm = v + z[:, 3:] * sig[3:]
        lat, lon, alt = (np.atleast_1d(a) for a in enu_to_geodetic(pm[:, 0], pm[:, 1], pm[:, 2], self.home))
        self.fixes_taken += m
        for i, k in enumerate(ks):
            k = int(k)
            if lost[i] or self._in_outage(tk[i]):
                self.fixes_dropped += 1
                continue
            self._pending.append(GpsFix(
                seq=k, t_validity=float(tk[i]), t_available=float(tk[i]) + prm.latency_s,
                time_usec=self._fix_usec(k),
                p_enu=tuple(float(c) for c in pm[i]), v_enu=tuple(float(c) for c in vm[i]),
                lat_deg=float(lat[i]), lon_deg=float(lon[i]), alt_m=float(alt[i]),
                h_acc_m=prm.pos_sigma_m, v_acc_m=prm.pos_sigma_m, vel_acc_m_s=prm.vel_sigma_m_s,
                fix_type=GPS_FIX_TYPE_DGPS, satellites_visible=prm.satellites))


class ForceNoise:
    """White Gaussian noise on the known translational forces (thesis section 5.5).

    Parameters
    ----------
    sigma3_n : float
        3-sigma per axis, N (thesis: 1 N). Must be >= 0.
    seed : int, numpy.random.SeedSequence or None
        Run seed; the force noise uses its own stream of it, independent of
        the GPS streams of the same seed.
    """

    def __init__(self, sigma3_n: float = 1.0, seed: int | np.random.SeedSequence | None = 0):
        if not math.isfinite(sigma3_n) or sigma3_n < 0:
            raise ValueError(f"ForceNoise: sigma3_n must be finite and >= 0, got {sigma3_n}")
        self.sigma_n = sigma3_n / 3.0
        self._rng = _rng(seed, _STREAM_FORCE)

    @classmethod
    def from_params(cls, params: SensorParams, seed: int | np.random.SeedSequence | None = 0) -> "ForceNoise":
        """Noise with ``params.force_sigma3_n``."""
        return cls(params.force_sigma3_n, seed)

    def sample(self, size: int | None = None) -> np.ndarray:
        """Noise vector(s): shape (3,) or (size, 3), N."""
        shape = (3,) if size is None else (size, 3)
        return self._rng.standard_normal(shape) * self.sigma_n

    def apply(self, force) -> np.ndarray:
        """``force + noise`` for a force of shape (3,) or (n, 3), N."""
        f = np.asarray(force, dtype=float)
        if f.shape[-1] != 3 or f.ndim > 2:
            raise ValueError(f"ForceNoise.apply: expected shape (3,) or (n, 3), got {f.shape}")
        return f + self.sample(None if f.ndim == 1 else f.shape[0])

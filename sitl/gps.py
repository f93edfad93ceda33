"""Emulated DGPS receiver (thesis section 5.5).

The thesis simulates a Novatel OEMStar in DGPS mode: fixes at T_s = 0.1 s held
by a zero-order hold, white Gaussian noise with 3-sigma = 1.5 m on position and
0.1 m/s on velocity, and 3-sigma = 1 N on the translational forces that the
LKFUI treats as known. :class:`DgpsEmulator` produces such fixes from the true
ENU state, optionally late (``latency_s``) or missing (``dropout_prob``,
``outages``); the known-force noise is the autopilot's
(:mod:`autopilot.estimation.force_noise`). Parameters come
from ``params/sensors.yaml`` through :func:`load_sensors`.

Timing is exact: fix k is valid at ``t_k = k / rate_hz``, computed from the
integer k, never by accumulating the period, so there is no drift however long
the run.

Randomness is seeded. The GPS noise and the GPS dropouts use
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

from dynamics.state import POSITION, VELOCITY
from runtime.seeding import seeded_stream

from mavlink_contract.geodesy import Home, enu_to_geodetic
from mavlink_contract.gps import GPS_FIX_TYPE_DGPS, GpsFix  # noqa: F401  (the fix type lives in the contract)

# Tolerance on sim time when deciding whether a fix is due (s): a sim clock
# computed as i * 0.01 may land a few ulps before k * 0.1.
TIME_EPS_S = 1e-9

# spawn_key tags of the independent random streams derived from one seed.
_STREAM_GPS_NOISE = 0x47505331  # "GPS1"
_STREAM_GPS_DROP = 0x47505332   # "GPS2"


@dataclass(frozen=True)
class SensorParams:
    """Validated contents of ``params/sensors.yaml`` (SI units, see that file).

    Keys, units and ranges are declared in :data:`configuration.schema.GPS`
    (namespace ``gps``); ``rate_hz`` is the one home of the GPS period.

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
    baro_sigma3_m: float = 0.3
    source: str = dataclasses.field(default="<code>", compare=False)

    @property
    def pos_sigma_m(self) -> float:
        """Position noise standard deviation per axis, m."""
        return self.pos_sigma3_m / 3.0

    @property
    def vel_sigma_m_s(self) -> float:
        """Velocity noise standard deviation per axis, m/s."""
        return self.vel_sigma3_m_s / 3.0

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
        from configuration.loader import revalidate

        data = revalidate("gps", self.as_dict(), overrides, self.source, source)
        return self if data is None else SensorParams(**data, source=f"{self.source} + {source}")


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
    from configuration.loader import load_file

    ld = load_file("gps", path, overrides)
    return SensorParams(**ld.values, source=ld.source)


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
        self._noise_rng = seeded_stream(self.seed, _STREAM_GPS_NOISE)
        self._drop_rng = seeded_stream(self.seed, _STREAM_GPS_DROP)
        self._noise_rows: list[list[float]] = []       # drawn ahead, next last (see _draws)
        self._drop_draws: list[float] = []
        self._next_k: int | None = None
        self._last_t = -math.inf
        self._pending: deque[GpsFix] = deque()
        self._next_event_t = -math.inf       # when a fix next becomes valid or is delivered (sample's, after it)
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
        if self._next_k is None:
            self._next_k = self._first_k(t)
        k0 = self._next_k
        if self.fix_time(k0) <= t + TIME_EPS_S:           # fixes became valid since the last call
            k1 = k0 + 1
            while self.fix_time(k1) <= t + TIME_EPS_S:
                k1 += 1
            p = np.asarray(p_enu, dtype=float).reshape(3)
            v = np.asarray(v_enu, dtype=float).reshape(3)
            self._take(range(k0, k1), t, p, v)
            self._next_k = k1
        pending = self._pending
        out = []
        while pending and pending[0].t_available <= t + TIME_EPS_S:
            out.append(pending.popleft())
        next_valid = self.fix_time(self._next_k)
        self._next_event_t = min(next_valid, pending[0].t_available) if pending else next_valid
        return out

    def sample_state(self, t: float, x: np.ndarray) -> tuple[GpsFix, ...]:
        """:meth:`sample` at ``t`` of the 20-state ``x`` (position ``x[POSITION]``, velocity ``x[VELOCITY]``), as a tuple;
        between fixes it only notes the time."""
        t = float(t)
        if self._last_t <= t and t + TIME_EPS_S < self._next_event_t:
            self._last_t = t
            return ()
        return tuple(self.sample(t, x[POSITION], x[VELOCITY]))

    _DRAW_BLOCK = 256     # fixes whose draws are taken from the streams at once

    def _draws(self, m: int) -> tuple[list[list[float]], list[float]]:
        """The next ``m`` fixes' draws: 6 standard normals (position, velocity noise) and one uniform (dropout)
        each, taken from the streams in blocks: the same values as ``standard_normal((m, 6))`` and ``random(m)``
        per call, since a stream's draws do not depend on how many are asked for at once."""
        rows, drops = self._noise_rows, self._drop_draws
        if m == 1 and rows:                # the usual call: one fix
            return [rows.pop()], [drops.pop()]
        while len(rows) < m:
            block = self._noise_rng.standard_normal((self._DRAW_BLOCK, 6)).tolist()
            rows[:0] = block[::-1]
            drops[:0] = self._drop_rng.random(self._DRAW_BLOCK).tolist()[::-1]
        return [rows.pop() for _ in range(m)], [drops.pop() for _ in range(m)]

    def _take(self, ks: range, t: float, p: np.ndarray, v: np.ndarray) -> None:
        """Measure fixes ks (batched; same draws as one at a time) and queue the kept ones."""
        prm = self.params
        m = len(ks)
        # Noise first, for every fix, so dropouts never shift the noise stream.
        z, uniform = self._draws(m)
        sp, sv = prm.pos_sigma_m, prm.vel_sigma_m_s
        px, py, pz = p.tolist()
        vx, vy, vz = v.tolist()
        self.fixes_taken += m
        for i, k in enumerate(ks):
            tk = self.fix_time(k)
            if uniform[i] < prm.dropout_prob or (prm.outages and self._in_outage(tk)):
                self.fixes_dropped += 1
                continue
            # p + (t_k - t) v + noise, v + noise: float by float, the order numpy's arrays summed in
            dt, (n0, n1, n2, n3, n4, n5) = tk - t, z[i]
            pm = ((px + dt * vx) + n0 * sp, (py + dt * vy) + n1 * sp, (pz + dt * vz) + n2 * sp)
            lat, lon, alt = enu_to_geodetic(*pm, self.home)
            # GpsFix(seq, t_validity, t_available, time_usec, p_enu, v_enu, lat_deg, lon_deg, alt_m, h_acc_m,
            #        v_acc_m, vel_acc_m_s, fix_type, satellites_visible)
            self._pending.append(GpsFix(k, tk, tk + prm.latency_s, self._fix_usec(k), pm,
                                        (vx + n3 * sv, vy + n4 * sv, vz + n5 * sv), lat, lon, alt, sp, sp, sv,
                                        GPS_FIX_TYPE_DGPS, prm.satellites))

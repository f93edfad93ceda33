"""The compiled LKFUI / classic KF (autopilot/estimation/filter_kernels.py) against the former numpy code.

The oracle below is the filter part of ``autopilot/estimation/lkfui.py`` and
``StateEstimator.update`` of ``state_estimate.py`` as they were before the
kernels (commit 962b5d4), unchanged but for the class names (the barometer, unchanged, is the
real :class:`~autopilot.estimation.baro.BaroHeight`). Both are driven
with the same long random sequence of known forces and fixes (on time, late,
partial, repeated, out of order, future, too old, through gaps) and must agree
to 1e-12 (only the rounding of the small products and solves differs).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
import pytest

from autopilot.estimation import filter_kernels as fk
from autopilot.estimation.baro import BaroHeight
from autopilot.estimation.lkfui import (ClassicKf, LkfuiParams, Lkfui, constrained_gain, input_matrix,
                                        known_force_enu, load_estimator, process_noise, steady_covariance,
                                        window_weights)
from autopilot.estimation.state_estimate import ESTIMATORS, StateEstimator
from dynamics.kinematics import euler_rates, rotation_body_to_world
from sitl.gps import GpsFix

TIME_EPS_S = 1e-9
_I6 = np.eye(6)


# ============================================================================ oracle: the former numpy filter
@dataclass
class RefFilterState:
    """Everything the filter remembers (no hidden state elsewhere).

    Attributes
    ----------
    t : float
        Time of the current estimate, s.
    t_anchor : float
        Time of the last correction (or of the initialisation), s.
    x_post, P_post : ndarray
        ``x_k|k`` and ``P_k|k`` at ``t_anchor``.
    x_prior : ndarray, shape (6,)
        Prior chain (5.11) propagated from ``x_post`` to ``t``, without ``d``.
    d_hat : ndarray, shape (3,)
        Disturbance estimate (5.36) used in (5.37), N.
    d_recent : deque of ndarray
        The last ``d_hat`` values (``gap_disturbance_window_s``).
    d_mean : ndarray, shape (3,)
        Their least-squares mean (:func:`window_weights`), used beyond the first ``T_s`` of a gap.
    history : deque of (t, x_prior, force)
        Prior chain at each step since ``t_anchor`` (at most ``history_s``
        back) and the known force ``u`` over the step ending at ``t``, for
        late fixes.
    last_fix_t, last_fix_seq
        Validity time and sequence number of the last assimilated fix.
    """

    t: float
    t_anchor: float
    x_post: np.ndarray
    P_post: np.ndarray
    x_prior: np.ndarray
    d_hat: np.ndarray
    d_recent: deque
    d_mean: np.ndarray
    history: deque
    last_fix_t: float = -math.inf
    last_fix_seq: int | None = None
    fixes_used: int = 0
    fixes_rejected: int = 0
    last_fix_rejected_reason: str | None = None
    last_fix_late_s: float = 0.0
    last_fix_partial: str | None = None
    last_innovation: np.ndarray | None = None


@dataclass(frozen=True)
class RefEstimatorStatus:
    """Health of the estimate.

    Attributes
    ----------
    filter : str
        ``"lkfui"`` or ``"lkf"``.
    t : float
        Time of the estimate, s.
    gps_age_s : float
        ``t`` minus the validity time of the last assimilated fix (inf if none).
    steps_since_fix : int
        Controller steps since the last correction (or initialisation).
    predicting_through_gap : bool
        True when the last fix is older than ``gap_factor * T_s``: at least one
        expected fix is missing and the estimate is pure prediction (5.37).
    fixes_used, fixes_rejected : int
        Counters since the start.
    last_fix_rejected_reason : str or None
        Why the most recent fix offered to :meth:`Estimator.correct` was not used
        (``repeated``, ``out_of_order``, ``future``, ``too_old``, ``nan``), None if used.
    last_fix_late_s : float
        How late the last assimilated fix was (current time minus validity time
        when it was assimilated), s.
    last_fix_partial : str or None
        ``"position_only"`` / ``"velocity_only"`` when a group had non-finite values.
    """

    filter: str
    t: float
    gps_age_s: float
    steps_since_fix: int
    predicting_through_gap: bool
    fixes_used: int
    fixes_rejected: int
    last_fix_rejected_reason: str | None
    last_fix_late_s: float
    last_fix_partial: str | None


@dataclass(frozen=True)
class RefEstimate:
    """Output of the estimator at one controller step (world ENU, SI).

    Attributes
    ----------
    t : float
        Time, s.
    position, velocity : ndarray, shape (3,)
        ``x_hat_i,k`` of (5.37), m and m/s.
    disturbance : ndarray, shape (3,)
        ``d_hat_k-1|k`` of (5.36), N (zeros for the classic KF).
    disturbance_mean : ndarray, shape (3,)
        Least-squares mean of ``d_hat`` over the last ``gap_disturbance_window_s``
        (:func:`window_weights`), N; held through gaps (smoother, but lags a
        step by about half the window).
    covariance : ndarray, shape (6, 6)
        ``A P_k|k A^T + (Delta/T_s) Q`` since the last correction (5.25).
    status : EstimatorStatus
    """

    t: float
    position: np.ndarray
    velocity: np.ndarray
    disturbance: np.ndarray
    disturbance_mean: np.ndarray
    covariance: np.ndarray
    status: RefEstimatorStatus

    @property
    def x(self) -> np.ndarray:
        """State ``[p; v]``, shape (6,)."""
        return np.concatenate([self.position, self.velocity])


# ---------------------------------------------------------------------------- filters
class RefEstimator:
    """Shared machinery of :class:`Lkfui` and :class:`ClassicKf`.

    Parameters
    ----------
    params : LkfuiParams, optional
        Default :func:`load_estimator`.
    t0 : float
        Initial time, s.
    position, velocity : array_like, shape (3,), optional
        Initial estimate ``x_0|0`` (default zero); ``P_0|0 = diag(p0_diag)``
        and ``d_0|0 = d0`` from the parameters.
    """

    name = "base"

    def __init__(self, params: LkfuiParams | None = None, t0: float = 0.0,
                 position=None, velocity=None):
        self.params = params if params is not None else load_estimator()
        p = self.params
        self._m = p.mass_kg
        self._g = p.gravity_m_s2
        self._ts = p.gps_period_s
        self._Q = process_noise(p, self.name)
        self._R = np.diag(p.r_diag)
        self._G_tau = input_matrix(p.tau_s, self._m)
        self._hist_len = int(math.ceil(p.history_s / p.tau_s)) + 2
        self._d_len = max(1, int(round(p.gap_disturbance_window_s / p.gps_period_s)))
        self._d_w = [window_weights(n) for n in range(self._d_len + 1)]
        self.reset(t0, position, velocity)

    # ------------------------------------------------------------------ public API
    def reset(self, t0: float = 0.0, position=None, velocity=None, disturbance=None,
              covariance=None) -> None:
        """Restart the filter at ``t0`` from the given (or default) estimate."""
        x0 = np.zeros(6)
        if position is not None:
            x0[:3] = np.asarray(position, dtype=float).reshape(3)
        if velocity is not None:
            x0[3:] = np.asarray(velocity, dtype=float).reshape(3)
        P0 = (np.diag(self.params.p0_diag) if covariance is None
              else np.array(covariance, dtype=float).reshape(6, 6))
        d0 = np.array(self.params.d0 if disturbance is None else disturbance, dtype=float).reshape(3)
        if not self._uses_disturbance:
            d0 = np.zeros(3)
        t0 = float(t0)
        hist: deque = deque(maxlen=self._hist_len)
        hist.append((t0, x0.copy(), np.zeros(3)))
        self.state = RefFilterState(t=t0, t_anchor=t0, x_post=x0.copy(), P_post=P0, x_prior=x0.copy(),
                                 d_hat=d0, d_recent=deque([d0], maxlen=self._d_len), d_mean=d0.copy(),
                                 history=hist)

    def predict(self, t: float, known_force_enu) -> None:
        """Advance the estimate to time ``t`` at the controller rate (5.37).

        Parameters
        ----------
        t : float
            New time, s (normally the previous one plus ``tau_s``; any
            non-negative step is propagated exactly). A repeated ``t`` is a no-op.
        known_force_enu : array_like, shape (3,)
            ``T^I`` (2.55), N, world ENU, applied over the step that ends at
            ``t`` (the ``u_i-1,k`` of (5.37)); gravity is removed here.

        Raises
        ------
        ValueError
            If ``t`` is earlier than the current time or the force is not finite.
        """
        s = self.state
        t = float(t)
        dt = t - s.t
        if dt < -TIME_EPS_S:
            raise ValueError(f"{type(self).__name__}.predict: time went backwards ({t} < {s.t})")
        if dt <= TIME_EPS_S:
            return
        fx, fy, fz = (float(c) for c in known_force_enu)
        if not (math.isfinite(fx) and math.isfinite(fy) and math.isfinite(fz)):
            raise ValueError(f"{type(self).__name__}.predict: known force is not finite: {(fx, fy, fz)}")
        f = np.array((fx, fy, fz - self._m * self._g))
        s.x_prior = _propagate(s.x_prior, f, dt, self._m)          # (5.11), one step of (5.37)
        s.t = t
        s.history.append((t, s.x_prior, f))

    def correct(self, fix) -> bool:
        """Assimilate one GPS fix (5.13) if it is usable.

        Parameters
        ----------
        fix : GpsFix or any object with ``t_validity``, ``p_enu``, ``v_enu``
            (and optionally ``seq``).

        Returns
        -------
        bool
            True if the fix was used; otherwise the reason is in
            ``status.last_fix_rejected_reason`` and the estimate is unchanged.
        """
        s = self.state
        tv = float(fix.t_validity)
        seq = getattr(fix, "seq", None)
        p = np.asarray(fix.p_enu, dtype=float).reshape(3)
        v = np.asarray(fix.v_enu, dtype=float).reshape(3)
        p_ok, v_ok = bool(np.all(np.isfinite(p))), bool(np.all(np.isfinite(v)))
        reason = None
        if not math.isfinite(tv) or not (p_ok or v_ok):
            reason = "nan"
        elif abs(tv - s.last_fix_t) <= TIME_EPS_S or (seq is not None and seq == s.last_fix_seq):
            reason = "repeated"
        elif tv < s.t_anchor - TIME_EPS_S:
            reason = "out_of_order"
        elif tv > s.t + TIME_EPS_S:
            reason = "future"
        x_tv = None if reason else self._prior_at(tv)
        if reason is None and x_tv is None:
            reason = "too_old"
        if reason:
            s.fixes_rejected += 1
            s.last_fix_rejected_reason = reason
            return False
        rows = (([0, 1, 2] if p_ok else []) + ([3, 4, 5] if v_ok else []))
        y = np.concatenate([p, v])[rows]
        self._assimilate(tv, x_tv, y, rows)
        s.last_fix_t, s.last_fix_seq = tv, seq
        s.fixes_used += 1
        s.last_fix_rejected_reason = None
        s.last_fix_late_s = s.t - tv
        s.last_fix_partial = None if (p_ok and v_ok) else ("position_only" if p_ok else "velocity_only")
        return True

    @property
    def estimate(self) -> RefEstimate:
        """Current estimate, covariance and status (see :class:`Estimate`)."""
        s = self.state
        dt = s.t - s.t_anchor
        x = s.x_prior.copy()
        if self._uses_disturbance:
            # (5.37) with d_hat for the first T_s after the fix, then d_mean (gap)
            dt1, dt2 = min(dt, self._ts), max(dt - self._ts, 0.0)
            if dt2 == 0.0:
                x[:3] += (0.5 * dt1 * dt1 / self._m) * s.d_hat
                x[3:] += (dt1 / self._m) * s.d_hat
            else:
                x[:3] += (0.5 * dt1 * dt1 + dt1 * dt2) / self._m * s.d_hat + (0.5 * dt2 * dt2 / self._m) * s.d_mean
                x[3:] += (dt1 / self._m) * s.d_hat + (dt2 / self._m) * s.d_mean
        P = _covariance_after(s.P_post, dt) + (dt / self._ts) * self._Q
        age = s.t - s.last_fix_t
        status = RefEstimatorStatus(
            filter=self.name, t=s.t, gps_age_s=age,
            steps_since_fix=int(round(dt / self.params.tau_s)),
            predicting_through_gap=bool(age > self.params.gap_factor * self._ts + TIME_EPS_S),
            fixes_used=s.fixes_used, fixes_rejected=s.fixes_rejected,
            last_fix_rejected_reason=s.last_fix_rejected_reason,
            last_fix_late_s=s.last_fix_late_s, last_fix_partial=s.last_fix_partial)
        return RefEstimate(t=s.t, position=x[:3].copy(), velocity=x[3:].copy(),
                        disturbance=s.d_hat.copy(), disturbance_mean=s.d_mean.copy(), covariance=P,
                        status=status)

    # ------------------------------------------------------------------ internals
    _uses_disturbance = True

    def _gbar(self, dt: float) -> np.ndarray:
        """``sum_j A^j G`` over ``dt``: ``Gbar`` (5.8) for ``dt = T_s``."""
        return input_matrix(dt, self._m)

    def _constraint(self, gbar: np.ndarray, C: np.ndarray, P_xy, P_yy):
        """``(E_k, F_k)`` of (5.16), or None for no constraint."""
        raise NotImplementedError

    def _prior_at(self, tv: float) -> np.ndarray | None:
        """Prior chain (5.11) at ``tv`` from the stored history (None if not covered)."""
        hist = self.state.history
        if tv < hist[0][0] - TIME_EPS_S:
            return None
        for i in range(len(hist) - 1, -1, -1):
            ti, xi, _ = hist[i]
            if abs(ti - tv) <= TIME_EPS_S:
                return xi
            if ti < tv:
                # tv inside step i -> i+1: hold that step's force over the partial step
                return _propagate(xi, hist[i + 1][2], tv - ti, self._m)
        return None

    def _assimilate(self, tv: float, x_prior_tv: np.ndarray, y: np.ndarray, rows: list[int]) -> None:
        s = self.state
        dt = tv - s.t_anchor
        P_prior = _covariance_after(s.P_post, dt) + (dt / self._ts) * self._Q   # (5.25)
        C = _I6[rows]
        R = self._R[np.ix_(rows, rows)]
        P_xy = P_prior @ C.T                                                # (5.27)
        P_yy = C @ P_xy + R                                                 # (5.26)
        gbar = self._gbar(dt)
        # no time for an unknown input to act (fix at the initial time): no constraint
        ef = self._constraint(gbar, C, P_xy, P_yy) if dt > TIME_EPS_S else None
        L, _ = constrained_gain(P_xy, P_yy, *(ef if ef is not None else (None, None)))
        nu = y - C @ x_prior_tv                                             # (5.12), (5.18)
        x_post = x_prior_tv + L @ nu                                        # (5.13)
        IKC = _I6 - L @ C
        P_post = IKC @ P_prior @ IKC.T + L @ R @ L.T                        # (5.24), Joseph form
        P_post = 0.5 * (P_post + P_post.T)
        if ef is not None:
            G_d = self._disturbance_matrix(gbar)
            s.d_hat = np.linalg.solve(G_d.T @ G_d, G_d.T @ (L @ nu))       # (5.36)
            s.d_recent.append(s.d_hat)
            s.d_mean = self._d_w[len(s.d_recent)] @ np.array(s.d_recent)
        # re-propagate the prior chain from tv to now (exact: the model is linear)
        shift_hist = deque(maxlen=self._hist_len)
        shift_hist.append((tv, x_post.copy(), np.zeros(3)))
        delta0 = x_post - x_prior_tv
        for ti, xi, fi in s.history:
            if ti > tv + TIME_EPS_S:
                shifted = xi + delta0
                shifted[:3] += (ti - tv) * delta0[3:]
                shift_hist.append((ti, shifted, fi))
        s.x_prior = shift_hist[-1][1].copy() if len(shift_hist) > 1 else x_post.copy()
        s.history = shift_hist
        s.x_post, s.P_post, s.t_anchor = x_post, P_post, tv
        s.last_innovation = nu

    def _disturbance_matrix(self, gbar: np.ndarray) -> np.ndarray:
        return gbar


def _covariance_after(P: np.ndarray, dt: float) -> np.ndarray:
    """``A(dt) P A(dt)^T`` by blocks (A = [[I, dt I], [0, I]])."""
    out = P.copy()
    pv = P[:3, 3:] + dt * P[3:, 3:]
    out[:3, :3] += dt * (P[:3, 3:] + P[3:, :3]) + (dt * dt) * P[3:, 3:]
    out[:3, 3:] = pv
    out[3:, :3] = pv.T
    return out


def _propagate(x: np.ndarray, u: np.ndarray, dt: float, m: float) -> np.ndarray:
    """``A(dt) x + B(dt) u`` (5.6), exact for a force held over ``dt``."""
    out = np.empty(6)
    a = u / m
    out[:3] = x[:3] + dt * x[3:] + (0.5 * dt * dt) * a
    out[3:] = x[3:] + dt * a
    return out


class RefLkfui(RefEstimator):
    """Linear Kalman filter with unknown inputs (section 5.4, Teixeira et al. 2008).

    Gain (5.33) with ``E_k = C Gbar``, ``F_k = Gbar`` (5.16), ``Gbar`` the
    ``T_s``-discretised unknown-input matrix (5.8) over the actual interval since
    the last correction; disturbance estimate (5.36) with the same ``Gbar``.
    With ``g_matrix: tau_s`` the literal one-step ``G`` of (5.7) is used in
    ``E_k``, ``F_k`` and (5.36) instead (biased; for comparison only).
    See the module docstring for the full list of matrices.
    """

    name = "lkfui"

    def _constraint(self, gbar, C, P_xy, P_yy):
        Gc = self._G_tau if self.params.g_matrix == "tau_s" else gbar
        return C @ Gc, Gc

    def _disturbance_matrix(self, gbar):
        return self._G_tau if self.params.g_matrix == "tau_s" else gbar


class RefClassicKf(RefEstimator):
    """Classic linear Kalman filter on the same model: ``L_k = K_k`` (5.32).

    The particular case of (5.33) without constraint. The disturbance is not
    modelled: ``d_hat = 0`` and (5.37) reduces to ``A x + B u``.
    """

    name = "lkf"
    _uses_disturbance = False

    def _constraint(self, gbar, C, P_xy, P_yy):
        return None




class RefStateEstimator:
    """Builds x_hat each control period.

    Parameters
    ----------
    kind : {"truth", "lkfui", "kf"}
    beta : float
        Rotor cant of the nominal vehicle (for T^I).
    params : LkfuiParams, optional
        Filter parameters (default ``params/estimator.yaml``); ``kind`` picks the filter.
    """

    def __init__(self, kind: str, beta: float, params: LkfuiParams | None = None):
        if kind not in ESTIMATORS:
            raise ValueError(f"unknown estimator {kind!r} (known: {', '.join(ESTIMATORS)})")
        self.kind = kind
        self.beta = beta
        self.params = params if params is not None else load_estimator()
        if kind != "truth":
            self.params = self.params.with_overrides({"filter": "lkfui" if kind == "lkfui" else "lkf"})
            steady_covariance(self.params)      # computed (~0.1 s, cached) before the loop, not at its first frame
        self.filter = None
        self.last: RefEstimate | None = None
        self.baro: BaroHeight | None = None     # while the DGPS is lost: the height from the barometer

    def initialise(self, t: float, position, velocity, known: bool = True) -> None:
        """Start the filter at a point.

        ``known=True`` (the spawn point, known as well as the filter's steady state):
        P_0 is the steady-state covariance of the configured filter
        (:func:`~autopilot.estimation.lkfui.steady_covariance`; LKFUI: sigma 0.041 m,
        0.033 m/s, 0.124 m with the thesis's Q) instead of ``p0_diag``, so the first
        fixes do not yank the estimate (and the controller) by their full noise.
        """
        if self.kind != "truth":
            self.filter = (RefLkfui if self.params.filter == "lkfui" else RefClassicKf)(self.params, t0=t, position=np.asarray(position, float),
                                         velocity=np.asarray(velocity, float))
            if known:
                self.filter.reset(t, np.asarray(position, float), np.asarray(velocity, float),
                                  covariance=steady_covariance(self.filter.params))

    def update(self, frame, thrust_applied, force_noise=None, baro_home=None) -> np.ndarray:
        """x_hat at the time of ``frame`` (a :class:`mavlink_contract.sim_link.SensorFrame`).

        ``thrust_applied`` = (f_R, f_L) commanded over the period that just ended;
        ``frame.fixes`` are the fixes that arrived since the last frame; ``force_noise``
        (a callable returning a 3-vector) perturbs T^I as in section 5.5. The filter
        starts at the first frame: at the surveyed spawn state when the frame carries
        the true state (the thesis's known initial condition), else at the first fix.
        With ``baro_home`` (the DGPS is lost), z and its rate come from the barometer's
        height above that home instead (:class:`~autopilot.estimation.baro.BaroHeight`).
        """
        t, truth, fixes = frame.t, frame.truth, frame.fixes
        eta = np.asarray(frame.eta, float)
        alpha = frame.alpha
        eta_dot = euler_rates(eta[0], eta[1], np.asarray(frame.omega_body, float))
        if self.kind == "truth":
            if truth is None:
                raise ValueError("truth estimator needs the true state")
            p, v = truth[:3], truth[10:13]
        else:
            if self.filter is None:
                if truth is not None:
                    self.initialise(t, truth[:3], truth[10:13], known=True)
                else:
                    first = fixes[0] if fixes else None
                    self.initialise(t, first.p_enu if first else np.zeros(3), first.v_enu if first else np.zeros(3),
                                    known=False)
            R = rotation_body_to_world(*eta)
            force = known_force_enu(R, alpha[0], alpha[1], thrust_applied[0], thrust_applied[1], self.beta)
            if force_noise is not None:
                force = force + force_noise()
            self.filter.predict(t, force)
            for fix in fixes:
                self.filter.correct(fix)
            self.last = self.filter.estimate
            p, v = self.last.position, self.last.velocity
        if baro_home is None:
            self.baro = None
        elif self.kind != "truth":
            reading = frame.baro_height_m(baro_home)
            m = self.params.mass_kg
            if self.baro is None and math.isfinite(reading):
                self.baro = BaroHeight(p[2], v[2], float(self.last.disturbance_mean[2]) / m, reading,
                                       math.sqrt(self.params.baro_r_m2))
                self._baro_t = t
            if self.baro is not None:
                p, v = p.copy(), v.copy()
                p[2], v[2] = self.baro.update(t - self._baro_t, force[2] / m - self.params.gravity_m_s2, reading)
                self._baro_t = t
        x = np.empty(20)
        x[0:3], x[3:6], x[6:8], x[8:10] = p, eta, alpha, frame.gamma
        x[10:13], x[13:16], x[16:18], x[18:20] = v, eta_dot, frame.alpha_dot, frame.gamma_dot
        return x


# ============================================================================ tests
PRM = load_estimator()
TAU = PRM.tau_s
HOVER_N = PRM.mass_kg * PRM.gravity_m_s2
VARIANTS = {"lkfui": (Lkfui, RefLkfui, PRM), "lkfui_thesis_q": (Lkfui, RefLkfui, PRM.with_overrides({"q_model": "diag"})),
            "lkfui_g_tau": (Lkfui, RefLkfui, PRM.with_overrides({"g_matrix": "tau_s"})),
            "lkf": (ClassicKf, RefClassicKf, PRM)}


def _fix(tv, p, v, seq):
    return GpsFix(seq=seq, t_validity=tv, t_available=tv, time_usec=int(tv * 1e6), p_enu=tuple(p), v_enu=tuple(v),
                  lat_deg=0.0, lon_deg=0.0, alt_m=0.0, h_acc_m=0.5, v_acc_m=0.5, vel_acc_m_s=0.033, fix_type=4,
                  satellites_visible=12)


def random_flight(seed: int, n_steps: int):
    """(forces (n, 3), {step: [fixes delivered after that step's predict]}) of a point mass around hover.

    The fixes (10 Hz, noisy truth) are mostly on time; some are late (up to 0.5 s), some valid between
    two steps, some partial (NaN / inf groups), repeated, out of order, from the future, older than
    the history, or lost in outages of up to 3 s.
    """
    rng = np.random.default_rng(seed)
    m, g = PRM.mass_kg, PRM.gravity_m_s2
    forces = np.array([0.0, 0.0, HOVER_N]) + rng.normal(0.0, 1.0, (n_steps, 3))
    d = rng.normal(0.0, 1.5, 3)
    p, v = np.zeros(3), np.zeros(3)
    truth = [(0.0, p.copy(), v.copy())]
    for i in range(n_steps):
        if rng.random() < 0.002:
            d = rng.normal(0.0, 1.5, 3)
        a = (forces[i] + d) / m - np.array([0.0, 0.0, g]) - 0.8 * v - 0.2 * p     # a point mass held near home
        p, v = p + TAU * v + 0.5 * TAU * TAU * a, v + TAU * a
        truth.append(((i + 1) * TAU, p.copy(), v.copy()))
    deliver: dict[int, list] = {}
    outage_until = -1.0
    seq = 0
    for k in range(1, int(n_steps * TAU / 0.1)):
        i_valid = 10 * k
        seq += 1
        if i_valid * TAU < outage_until:
            continue
        if rng.random() < 0.004:
            outage_until = i_valid * TAU + rng.uniform(0.2, 3.0)
            continue
        off = rng.uniform(0.0, TAU) if rng.random() < 0.1 else 0.0      # valid between two steps
        _, pt, vt = truth[i_valid]
        tv = i_valid * TAU + off
        pf, vf = pt + rng.normal(0, 0.5, 3) + vt * off, vt + rng.normal(0, 0.033, 3)
        u = rng.random()
        if u < 0.005:
            pf[rng.integers(3)] = np.nan
        elif u < 0.01:
            vf[rng.integers(3)] = np.inf
        elif u < 0.02:
            pf[:], vf[:] = np.nan, np.nan
        fx = _fix(tv, pf, vf, seq)
        late = int(rng.choice([0, 0, 0, 0, 1, 5, 13, 25, 50, 120]))
        at = i_valid + (1 if off else 0) + late
        deliver.setdefault(at, []).append(fx)
        u = rng.random()
        if u < 0.03:
            deliver.setdefault(at + int(rng.integers(0, 3)), []).append(fx)                  # repeated
        elif u < 0.05:
            deliver.setdefault(at, []).append(_fix(tv + 0.5, pf, vf, seq + 5))                # future
        elif u < 0.07 and k > 3:
            deliver.setdefault(at, []).append(_fix(tv - 0.2, pf, vf, seq - 2))               # out of order
    return forces, deliver


# Agreement: 1e-12 absolute (m, m/s, m^2), plus 1e-13 relative for the large P (~100 m^2) and d_hat (~200 N)
# that a position-only fix gives the LKFUI (velocity gain 2 / T_s). d_hat (5.36) is the correction L nu divided
# by Gbar (dt^2 / 2m ~ 2.4e-3 s^2/kg over 0.1 s), which magnifies the rounding of the positions some 400 times:
# 1e-11 N absolute (measured: at most 3.4e-12 N here, 4.6e-14 N on the `gps` flight). The biased
# ``g_matrix: tau_s`` variant (comparison only) divides by the one-step G (tau^2 / 2m ~ 2.4e-5 s^2/kg) and has
# an ill-conditioned gain (P up to 2e4): it agrees to 1e-8 relative, 1e-9 m and 1e-6 N absolute (measured
# 1.7e-10 m, 2.7e-8 N).
TOLERANCES = {"lkfui_g_tau": (1e-9, 1e-6, 1e-8)}     # variant: (absolute m-based, absolute N, relative)
DEFAULT_TOLERANCE = (1e-12, 1e-11, 1e-13)
FORCES = ("d_hat", "d_mean", "disturbance", "disturbance_mean")


def _close(a, b, name, tol=DEFAULT_TOLERANCE):
    atol, atol_n, rtol = tol
    return np.shape(a) == np.shape(b) and np.allclose(a, b, atol=atol_n if name in FORCES else atol, rtol=rtol)


def _compare_estimates(new, ref, tol=DEFAULT_TOLERANCE):
    for name in ("position", "velocity", "disturbance", "disturbance_mean", "covariance"):
        a, b = getattr(new, name), getattr(ref, name)
        assert _close(a, b, name, tol), (name, np.abs(a - b).max())
    assert new.t == ref.t and new.status == _as_new_status(ref.status)


def _as_new_status(st):
    from autopilot.estimation.lkfui import EstimatorStatus
    return EstimatorStatus(**{k: getattr(st, k) for k in EstimatorStatus.__dataclass_fields__})


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_kernels_match_the_numpy_filter_on_a_long_random_flight(variant):
    cls, ref_cls, prm = VARIANTS[variant]
    tol = TOLERANCES.get(variant, DEFAULT_TOLERANCE)
    forces, deliver = random_flight(seed=11, n_steps=20000)
    new, ref = cls(prm), ref_cls(prm)
    for e in (new, ref):
        e.reset(0.0, [0.1, -0.2, 0.05], [0.0, 0.01, 0.0], covariance=steady_covariance(prm))
    reasons = {}
    worst, n_late = 0.0, 0
    for i in range(len(forces)):
        t = (i + 1) * TAU
        new.predict(t, forces[i])
        ref.predict(t, forces[i])
        for fx in deliver.get(i + 1, ()):
            used = new.correct(fx)
            assert used == ref.correct(fx)
            r = new.state.last_fix_rejected_reason
            assert r == ref.state.last_fix_rejected_reason
            reasons[r] = reasons.get(r, 0) + 1
            n_late += used and new.state.last_fix_late_s > 1e-6
            for name in ("x_post", "P_post", "d_hat", "d_mean", "x_prior"):
                assert _close(getattr(new.state, name), getattr(ref.state, name), name, tol), name
            assert new.state.t_anchor == ref.state.t_anchor and new.state.last_fix_t == ref.state.last_fix_t
            if used:
                assert _close(new.state.last_innovation, ref.state.last_innovation, "nu", tol)
        a, b = new.estimate, ref.estimate
        _compare_estimates(a, b, tol)
        worst = max(worst, np.abs(a.x - b.x).max())
    hist_new, hist_ref = new.state.history, list(ref.state.history)
    assert len(hist_new) == len(hist_ref)
    for (t1, x1, f1), (t2, x2, f2) in zip(hist_new, hist_ref):
        assert t1 == t2 and _close(x1, x2, "x", tol) and np.array_equal(f1, f2)
    assert _close(np.array(new.state.d_recent), np.array(ref.state.d_recent), "d_hat", tol)
    print(f"\n{variant}: fixes {reasons} ({n_late} used late), worst |x - x_ref| {worst:.2e}")
    assert new.state.fixes_used > 1000 and n_late > 200 and all(reasons.get(k, 0) > 0 for k in
                                                (None, "nan", "repeated", "out_of_order", "future", "too_old"))


def test_predict_and_estimate_are_bit_identical_without_fixes():
    """Between corrections only element-wise operations are done: the same bits as numpy."""
    forces, _ = random_flight(seed=3, n_steps=3000)
    for cls, ref_cls, prm in VARIANTS.values():
        new, ref = cls(prm, position=[1.0, 2.0, 3.0]), ref_cls(prm, position=[1.0, 2.0, 3.0])
        for i in range(len(forces)):
            new.predict((i + 1) * TAU, forces[i])
            ref.predict((i + 1) * TAU, forces[i])
            a, b = new.estimate, ref.estimate
            for name in ("position", "velocity", "disturbance", "disturbance_mean", "covariance"):
                assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_compiled_gain_equals_numpy_gain(rng):
    for n_rows, rows in ((6, list(range(6))), (3, [0, 1, 2]), (3, [3, 4, 5])):
        M = rng.normal(size=(6, 6))
        P = M @ M.T + 6 * np.eye(6)
        C = np.eye(6)[rows]
        R = np.diag(rng.uniform(0.1, 1.0, n_rows))
        P_xy, P_yy = P @ C.T, C @ P @ C.T + R
        G = input_matrix(0.1, PRM.mass_kg)
        E = C @ G
        L_ref, K = constrained_gain(P_xy, P_yy, E, G)
        assert np.allclose(fk.constrained_gain(P_xy, P_yy, E, G, True), L_ref, atol=1e-13, rtol=1e-12)
        assert np.allclose(fk.constrained_gain(P_xy, P_yy, E, G, False), K, atol=1e-13, rtol=1e-12)
        # vacuous constraint F = K E: the classic gain
        assert np.allclose(fk.constrained_gain(P_xy, P_yy, E, K @ E, True), K, atol=1e-12)


class _VacuousRefLkfui(RefLkfui):
    """The former LKFUI with F_k = K_k E_k: the constraint holds for the Kalman gain itself."""

    def _constraint(self, gbar, C, P_xy, P_yy):
        E = C @ gbar
        return E, (P_xy @ np.linalg.inv(P_yy)) @ E


def test_compiled_lkf_equals_lkfui_when_constraint_vacuous():
    """The compiled classic KF is the constrained-gain filter (5.33) with a vacuous constraint."""
    kf, vac = ClassicKf(PRM), _VacuousRefLkfui(PRM.with_overrides({"q_model": "diag"}))     # Q (5.38) both
    forces, deliver = random_flight(seed=5, n_steps=3000)
    n_used = 0
    for i in range(len(forces)):
        for e in (kf, vac):
            e.predict((i + 1) * TAU, forces[i])
        for fx in deliver.get(i + 1, ()):
            if kf.correct(fx) & vac.correct(fx):
                n_used += 1
            assert np.allclose(kf.state.x_post, vac.state.x_post, atol=1e-9, rtol=0)
            assert np.allclose(kf.state.P_post, vac.state.P_post, atol=1e-12, rtol=0)
        assert np.allclose(kf.state.x_prior, vac.state.x_prior, atol=1e-9, rtol=0)
    assert n_used > 150


class _Frame:
    """A SensorFrame-like frame for the estimator (fields it reads)."""

    def __init__(self, t, rng, fixes, truth, pressure_height):
        self.t = t
        self.eta = rng.normal(0.0, 0.2, 3)
        self.omega_body = rng.normal(0.0, 0.5, 3)
        self.alpha, self.alpha_dot = rng.normal(0.0, 0.3, 2), rng.normal(0.0, 0.5, 2)
        self.gamma, self.gamma_dot = rng.normal(0.0, 0.3, 2), rng.normal(0.0, 0.5, 2)
        self.fixes, self.truth = tuple(fixes), truth
        self._h = pressure_height

    def baro_height_m(self, home):
        return self._h

    @property
    def readings(self):
        return np.concatenate([self.eta, self.omega_body, self.alpha, self.alpha_dot, self.gamma, self.gamma_dot])


@pytest.mark.parametrize("kind", ESTIMATORS)
def test_state_estimator_update_matches_the_former_code(kind):
    """x_hat of StateEstimator.update (kinematics in one kernel) against the former numpy update, with the
    known-force noise, fixes, truth at the first frame, and a barometer stretch (GPS lost)."""
    from autopilot.estimation.force_noise import ForceNoise

    _, deliver = random_flight(seed=8, n_steps=4000)
    rng = np.random.default_rng(2)
    beta = 0.12
    new, ref = StateEstimator(kind, beta, PRM), RefStateEstimator(kind, beta, PRM)
    n_new, n_ref = ForceNoise(1.0, seed=4).sample, ForceNoise(1.0, seed=4).sample
    worst = 0.0
    for i in range(4000):
        t = (i + 1) * TAU
        truth = rng.normal(0.0, 1.0, 20)
        h = float(rng.normal(2.0, 0.1)) if rng.random() > 0.05 else math.nan
        frame = _Frame(t, rng, deliver.get(i + 1, ()), truth if (kind == "truth" or i == 0) else None, h)
        thrust = rng.uniform(5.0, 12.0, 2)
        home = object() if 1500 <= i < 2500 else None
        x_new = new.update(frame, thrust, force_noise=n_new, baro_home=home)
        x_ref = ref.update(frame, thrust, force_noise=n_ref, baro_home=home)
        assert x_new.shape == (20,)
        assert (new.baro is not None) == (ref.baro is not None) and (kind == "truth" or (new.baro is None) == (home is None))
        worst = max(worst, np.abs(x_new - x_ref).max())
        assert np.allclose(x_new, x_ref, atol=1e-11, rtol=0), (i, np.abs(x_new - x_ref).max())
        # everything but the filtered position and velocity is the same to the bit
        keep = np.r_[3:10, 13:20] if kind != "truth" else np.arange(20)
        assert np.array_equal(x_new[keep], x_ref[keep]) or np.allclose(x_new[keep], x_ref[keep], atol=1e-15, rtol=0)
        if kind != "truth":
            _compare_estimates(new.last, ref.last)
    print(f"\n{kind}: worst |x_hat - x_hat_ref| {worst:.2e}")


def test_known_force_kernel_matches_known_force_enu(rng):
    for _ in range(200):
        eta, a, f = rng.normal(0, 0.5, 3), rng.normal(0, 0.5, 2), rng.uniform(0, 17, 2)
        z2 = np.zeros(2)
        x, force = np.empty(20), np.empty(3)
        readings = np.concatenate([eta, rng.normal(size=3), a, z2, z2, z2])
        fk.frame_state(readings, f, 0.1, x, force)
        ref = known_force_enu(rotation_body_to_world(*eta), a[0], a[1], f[0], f[1], 0.1)
        assert np.allclose(force, ref, atol=1e-13, rtol=0)

"""The controller's state estimate x_hat = [q, q_dot] from the sensors of one control period.

Attitude, body rates, tilt-servo and load angles come from their sensors (body
rates mapped to Euler-angle rates with W_eta^-1, eq. 2.39); position and
velocity come from the LKFUI (or the classic KF) fed with the 10 Hz DGPS and the
known force T^I of (2.55) computed from the attitude estimate and the thrusts
commanded over the last period. ``truth`` passes the true state through, for
research runs (the chapter-4 full-state case).

Per period the attitude, servo and load part of x_hat, the Euler rates, R_IB,
T^I, the filter's prediction and (without a fix) its estimate are one compiled
call (:meth:`~autopilot.estimation.lkfui.Estimator.predict_frame`); a period
with fixes adds one call per fix and one for the estimate.
"""

from __future__ import annotations

import math

import numpy as np

from dynamics.jit import entry_on_first_call
from dynamics.jit import float_array as _f64
from mavlink_contract.sim_link import N_READINGS

from .baro import BaroHeight
from .filter_kernels import truth_state
from .lkfui import Estimate, LkfuiParams, load_estimator, make_estimator, steady_covariance

ESTIMATORS = ("truth", "lkfui", "kf")
#: truth_state at StateEstimator.update's one call site: the frame's vectors converted and checked there
_truth_state = entry_on_first_call(truth_state, globals(), "_truth_state")


class StateEstimator:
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
        self.beta = float(beta)
        self.params = params if params is not None else load_estimator()
        if kind != "truth":
            self.params = self.params.with_overrides({"filter": "lkfui" if kind == "lkfui" else "lkf"})
            steady_covariance(self.params)      # computed (~0.1 s, cached) before the loop, not at its first frame
        self.filter = None
        self.last: Estimate | None = None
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
            self.filter = make_estimator(self.params, t0=t, position=np.asarray(position, float),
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
        readings = frame.readings
        if self.kind == "truth":
            if truth is None:
                raise ValueError("truth estimator needs the true state")
            # eta, alpha, gamma and their rates, W_eta^-1 omega_B (2.39): one compiled call
            readings, truth = np.ascontiguousarray(readings, dtype=float), np.ascontiguousarray(truth, dtype=float)
            if readings.shape != (N_READINGS,) or truth.shape != (20,):
                raise ValueError(f"a frame holds {N_READINGS} readings and the 20-state, got shapes {readings.shape} "
                                 f"and {truth.shape}")
            x = np.empty(20)
            _truth_state(readings, self.beta, truth, x)
            return x
        if self.filter is None:
            if truth is not None:
                self.initialise(t, truth[:3], truth[10:13], known=True)
            else:
                first = fixes[0] if fixes else None
                self.initialise(t, first.p_enu if first else np.zeros(3), first.v_enu if first else np.zeros(3),
                                known=False)
        f = self.filter
        # x_hat's attitude, servo and load part, T^I (2.55), the prediction (5.37) and, without a fix,
        # the estimate: one compiled call
        x, force, est = f.predict_frame(t, readings, _f64(thrust_applied), self.beta,
                                        _NO_NOISE if force_noise is None else _f64(force_noise()), not fixes)
        if fixes:
            for fix in fixes:
                f.correct(fix)
            est = f.estimate_into(x)
        self.last = est
        if baro_home is None:
            self.baro = None
            return x
        reading = frame.baro_height_m(baro_home)
        m = self.params.mass_kg
        if self.baro is None and math.isfinite(reading):
            self.baro = BaroHeight(x[2], x[12], float(est.disturbance_mean[2]) / m, reading,
                                   math.sqrt(self.params.baro_r_m2))
            self._baro_t = t
        if self.baro is not None:
            x[2], x[12] = self.baro.update(t - self._baro_t, force[2] / m - self.params.gravity_m_s2, reading)
            self._baro_t = t
        return x


_NO_NOISE = np.empty(0)


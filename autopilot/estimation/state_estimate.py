"""The controller's state estimate x_hat = [q, q_dot] from the sensors of one control period.

Attitude, body rates, tilt-servo and load angles come from their sensors (body
rates mapped to Euler-angle rates with W_eta^-1, eq. 2.39); position and
velocity come from the LKFUI (or the classic KF) fed with the 10 Hz DGPS and the
known force T^I of (2.55) computed from the attitude estimate and the thrusts
commanded over the last period. ``truth`` passes the true state through, for
research runs (the chapter-4 full-state case).
"""

from __future__ import annotations

import math

import numpy as np

from dynamics.kinematics import euler_rates, rotation_body_to_world

from .baro import BaroHeight
from .lkfui import Estimate, LkfuiParams, known_force_enu, load_estimator, make_estimator, steady_covariance

ESTIMATORS = ("truth", "lkfui", "kf")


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
        self.beta = beta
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

"""Gain design for NLSD, the cascade's path tracking with load-swing damping (level 3 of chapter 4).

NLSD keeps levels 1 and 2 of the cascade (4.27)-(4.52) and the level-3 inversion
(4.53)-(4.64) of NLPT, and adds to the NLPT acceleration demand (4.79)-(4.80) a
feedback on the load offset d = R_IB d4 (4.82) about the offset that the
reference's own motion drives, d_ref (:func:`autopilot.control.cascade.reference_load_offset`):

    v = a_ref + k_d e_dot + k_p e + k_i int(e) + s_p (d - d_ref) + s_d (d_dot - d_dot_ref)

with the feedback part bounded in norm by ``accel_limit`` (integrators frozen while it is).

Design model (per horizontal axis, small angles, ideal inner loops): the vehicle
accelerates as commanded, e_ddot = v - a_ref, and the load hangs from it as a
pendulum, d_ddot + c d_dot + w^2 d = -x_ddot with w^2 = g / l and c the hinge
friction mu / (m4 l^2) of (2.68) (w = 4.43 rad/s, c = 0.4 1/s: the -0.2 +- 4.43j
of 4.78). The closed loop on [int e, e, e_dot, d, d_dot] has the characteristic
polynomial

    s^5 + (c + s_d - k_d) s^4 + (w^2 + s_p - k_p - c k_d) s^3
        + (-k_d w^2 - k_p c - k_i) s^2 + (-k_p w^2 - k_i c) s - k_i w^2,

which :func:`pole_placement` solves for the five gains; with the load poles left
where friction puts them it gives back NLPT's gains (s_p, s_d = 0).
:func:`design_gains` then refines them on the exact 100 Hz zero-order-hold
closed loop of the whole cascade at hover (:func:`autopilot.control.analysis.discrete_closed_loop`),
maximising the smallest damping ratio of the poles below 15 rad/s.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from dynamics.model import TiltrotorModel

from .gains import PID, GainSet, OuterGains

GAIN_NAMES = ("kp", "ki", "kd", "sp", "sd")


def design_constants(model: TiltrotorModel) -> tuple[float, float]:
    """(w^2, c) of the design model: pendulum stiffness g / l (1/s^2) and hinge friction mu / (m4 l^2) (1/s)."""
    p = model.params
    return p.g / p.l, float(np.asarray(p.mu)[8]) / (p.m4 * p.l * p.l)


def pole_placement(poles, w2: float, c: float) -> dict[str, float]:
    """Gains k_p, k_i, k_d (position, e = x - x_ref) and s_p, s_d (load offset) placing the 5 poles.

    Parameters
    ----------
    poles : sequence of 5 complex
        Closed-loop poles of the design model (module docstring), conjugates in pairs.
    w2, c : float
        Pendulum stiffness g / l (1/s^2) and hinge friction (1/s), :func:`design_constants`.

    Returns
    -------
    dict
        ``kp`` (1/s^2), ``ki`` (1/s^3), ``kd`` (1/s), ``sp`` (1/s^2), ``sd`` (1/s).
    """
    poles = np.asarray(poles, complex)
    if poles.shape != (5,):
        raise ValueError(f"need 5 poles, got {poles.shape[0] if poles.ndim == 1 else poles.shape}")
    a4, a3, a2, a1, a0 = np.real(np.poly(poles))[1:]
    ki = -a0 / w2
    kp = -(a1 + ki * c) / w2
    kd = -(a2 + kp * c + ki) / w2
    return {"kp": float(kp), "ki": float(ki), "kd": float(kd),
            "sp": float(a3 - w2 + kp + c * kd), "sd": float(a4 - c + kd)}


def with_nlsd_gains(gains: GainSet, k: dict[str, float], accel_limit: float | None = None) -> GainSet:
    """``gains`` with its NLSD outer loop replaced by ``k`` (same gains on x and y)."""
    axis = PID(kp=k["kp"], ki=k["ki"], kd=k["kd"])
    outer = replace(gains.modes.get("nlsd") or OuterGains(x=axis, y=axis), x=axis, y=axis,
                    swing=PID(kp=k["sp"], kd=k["sd"]))
    if accel_limit is not None:
        outer = replace(outer, accel_limit=float(accel_limit))
    return replace(gains, modes={**gains.modes, "nlsd": outer})


def slow_poles(model: TiltrotorModel, gains: GainSet, rate_hz: float, below: float = 15.0) -> np.ndarray:
    """Exact ZOH closed-loop poles of NLSD at hover (s = ln(z) f) with 1e-6 < |s| < ``below``."""
    from .analysis import discrete_closed_loop

    p = discrete_closed_loop(model, gains, "nlsd", rate_hz).poles
    return p[(np.abs(p) < below) & (np.abs(p) > 1e-6)]


def design_gains(model: TiltrotorModel, gains: GainSet, rate_hz: float, start_poles, *, kp_max: float = -4.0,
                 decay: float = 0.35, maxiter: int = 600) -> dict[str, float]:
    """NLSD gains: the pole placement of ``start_poles``, refined on the exact sampled loop.

    Nelder-Mead over (k_p, k_i, k_d, s_p, s_d) maximises the smallest damping ratio of the
    ZOH poles below 15 rad/s, with penalties keeping every such pole left of -``decay``
    (1/s) and k_p at or below ``kp_max`` (1/s^2, the tracking stiffness).
    """
    from scipy.optimize import minimize

    w2, c = design_constants(model)
    k0 = pole_placement(start_poles, w2, c)

    def cost(v):
        p = slow_poles(model, with_nlsd_gains(gains, dict(zip(GAIN_NAMES, v))), rate_hz)
        return float(-np.min(-p.real / np.abs(p)) + 5.0 * max(0.0, p.real.max() + decay)
                     + max(0.0, v[0] - kp_max))

    res = minimize(cost, np.array([k0[n] for n in GAIN_NAMES]), method="Nelder-Mead",
                   options={"maxiter": maxiter, "xatol": 1e-4, "fatol": 1e-5})
    return {n: float(x) for n, x in zip(GAIN_NAMES, res.x)}

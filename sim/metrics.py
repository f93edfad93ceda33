"""Scores of a flight: MSE (Tables 3.1, 4.5, 4.8), IAVU (3.42), load swing, saturation time."""

from __future__ import annotations

import numpy as np

from dynamics.kinematics import wrap_angle


def mse(t: np.ndarray, q: np.ndarray, ref_pos: np.ndarray, ref_psi: np.ndarray) -> dict[str, float]:
    """Mean square tracking error of x, y, z (m^2) and psi (rad^2) over the samples of the run."""
    e = np.column_stack([q[:, 0:3] - ref_pos, wrap_angle(q[:, 5] - ref_psi)])
    return {k: float(np.mean(e[:, i] ** 2)) for i, k in enumerate(("x", "y", "z", "psi"))}


def iavu(u: np.ndarray) -> dict[str, float]:
    """Integrated absolute variation of each input, IAVU_i = int |du_i/dt| dt (3.42), from the samples."""
    du = np.abs(np.diff(u, axis=0)).sum(axis=0) if len(u) > 1 else np.zeros(4)
    return {k: float(v) for k, v in zip(("fR", "fL", "tauR", "tauL"), du)}


def max_swing(t: np.ndarray, q: np.ndarray, gamma_eq: np.ndarray, after: float) -> dict[str, float]:
    """Largest |gamma_i - gamma_i,eq| in degrees after ``after`` seconds."""
    sel = t >= after
    if not sel.any():
        return {"g1": float("nan"), "g2": float("nan")}
    dev = np.degrees(np.abs(wrap_angle(q[sel][:, 8:10] - gamma_eq)))
    return {"g1": float(dev[:, 0].max()), "g2": float(dev[:, 1].max())}


def saturation_time(u: np.ndarray, u_min: np.ndarray, u_max: np.ndarray, dt: float) -> float:
    """Seconds during which at least one actuator sat on a limit."""
    at_limit = (u <= u_min + 1e-9) | (u >= u_max - 1e-9)
    return float(at_limit.any(axis=1).sum() * dt)


def estimation_quantiles(t, p_true, p_est, after: float) -> dict:
    """95 % and 99.8 % quantiles of |x - x_hat|, |y - y_hat|, |z - z_hat| (m) after ``after`` s."""
    sel = (t >= after) & np.all(np.isfinite(p_est), axis=1)
    err = np.abs(p_true[sel] - p_est[sel])
    out = {}
    for name, q in (("p95", 95.0), ("p998", 99.8)):
        v = np.percentile(err, q, axis=0) if len(err) else np.full(3, np.nan)
        out[name] = {k: float(x) for k, x in zip("xyz", v)}
    return out


def disturbance_rms(t, d_true, d_est, after: float) -> dict:
    """RMS error of the disturbance-force estimate per axis (N) after ``after`` s."""
    sel = (t >= after) & np.all(np.isfinite(d_est), axis=1)
    e = d_est[sel] - d_true[sel]
    return {k: float(np.sqrt(np.mean(e[:, i] ** 2))) if len(e) else float("nan") for i, k in enumerate("xyz")}


def fraction_within(t, p, ref, bound: float, after: float) -> dict:
    """Per axis, the fraction of samples after ``after`` s whose tracking error is within +-bound."""
    sel = t >= after
    ok = np.abs(p[sel] - ref[sel]) <= bound
    return {k: float(ok[:, i].mean()) if sel.any() else float("nan") for i, k in enumerate("xyz")}

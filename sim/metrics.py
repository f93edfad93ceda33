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


def max_swing(t: np.ndarray, q: np.ndarray, gamma_eq: np.ndarray, after: float,
              hanging: np.ndarray | None = None) -> dict[str, float]:
    """Largest |gamma_i - gamma_i,eq| in degrees after ``after`` seconds (only where ``hanging``, if given:
    a load lying on the ground on a slack cable does not swing)."""
    sel = t >= after
    if hanging is not None:
        sel = sel & hanging
    if not sel.any():
        return {"g1": float("nan"), "g2": float("nan")}
    dev = np.degrees(np.abs(wrap_angle(q[sel][:, 8:10] - gamma_eq)))
    return {"g1": float(dev[:, 0].max()), "g2": float(dev[:, 1].max())}


def saturation_time(u: np.ndarray, u_min: np.ndarray, u_max: np.ndarray, dt: float) -> float:
    """Seconds during which at least one actuator sat on a limit."""
    at_limit = (u <= u_min + 1e-9) | (u >= u_max - 1e-9)
    return float(at_limit.any(axis=1).sum() * dt)


def thrust_inside_fraction(u: np.ndarray, u_min: np.ndarray, u_max: np.ndarray) -> float:
    """Fraction of the control periods whose two rotor thrusts both lie strictly inside their limits.

    The applied thrust sits on a limit exactly when the law's command reached or crossed it.

    >>> thrust_inside_fraction(np.array([[5.0, 5.0, 0, 0], [17.0, 5.0, 0, 0]]), np.zeros(4), np.full(4, 17.0))
    0.5
    """
    f = u[:, :2]
    inside = (f > u_min[:2] + 1e-9) & (f < u_max[:2] - 1e-9)
    return float(inside.all(axis=1).mean()) if len(f) else float("nan")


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


def ground_cycle(t: np.ndarray, q: np.ndarray, tether: np.ndarray, gamma_eq: np.ndarray,
                 landings: list[tuple[float, float]], touchdowns: list[tuple[float, float]], energy_gain: float,
                 landed_at_end: bool) -> dict:
    """Scores of a flight from a landed start: lift-off, set-down, touchdown, swing, tension, energy.

    Parameters
    ----------
    t, q : arrays
        Time (N) and coordinates (N, 10) of the log.
    tether : (N, 6) array
        The log's ``tension, taut, load_x, load_y, load_z, on_ground`` columns.
    gamma_eq : (2,) array
        The hanging equilibrium's gamma (rad), for the swing.
    landings : list of (t, speed)
        Each first gear contact (s) with the body's downward speed (m/s), from the SITL.
    touchdowns : list of (t, speed)
        Every gear point's touchdown (s, downward m/s), from the SITL's contact.
    energy_gain : float
        The plant's largest energy increase at any transition or contact event (J).
    landed_at_end : bool
        On the gear, disarmed and at rest at the end.

    Returns
    -------
    dict
        ``load_liftoff_s`` (first time the load is off the ground on a taut cable),
        ``load_setdown_s`` (first touch of the load afterwards), ``vehicle_touchdown_s``
        (first gear touch after the vehicle rose 10 cm above its start), ``touchdown_speed_m_s``
        (the body's downward speed then), ``gear_impact_speed_m_s`` (the fastest gear point within
        0.5 s of it, rotation included), ``max_swing_after_liftoff_deg`` (largest
        |gamma - gamma_eq| from 3 s after lift-off to the set-down), ``tension_min_n`` /
        ``tension_max_n`` (while taut), ``energy_gain_j``, ``landed``; NaN where the event
        did not happen.
    """
    nan = float("nan")
    taut, load_z, on_ground = tether[:, 1] > 0.5, tether[:, 4], tether[:, 5] > 0.5

    def first(mask, after=-np.inf):
        idx = np.flatnonzero(mask & (t > after))
        return float(t[idx[0]]) if idx.size else nan

    liftoff = first(taut & (load_z > 0.0))
    setdown = first(load_z <= 0.0, after=liftoff) if np.isfinite(liftoff) else nan
    takeoff = first(q[:, 2] > q[0, 2] + 0.1)      # the vehicle 10 cm above where it started
    touchdown = first(on_ground, after=takeoff) if np.isfinite(takeoff) else nan
    speeds = [s for tk, s in touchdowns if np.isfinite(touchdown) and abs(tk - touchdown) <= 0.5]
    body = [s for tk, s in landings if np.isfinite(touchdown) and abs(tk - touchdown) <= 0.011]
    window = (t >= liftoff + 3.0) & (t < (setdown if np.isfinite(setdown) else np.inf)) if np.isfinite(liftoff) \
        else np.zeros(len(t), bool)
    swing = np.degrees(np.abs(wrap_angle(q[window][:, 8:10] - gamma_eq))) if window.any() else np.full((1, 2), nan)
    tension = tether[taut, 0]
    return {
        "load_liftoff_s": liftoff, "load_setdown_s": setdown, "vehicle_touchdown_s": touchdown,
        "touchdown_speed_m_s": float(body[0]) if body else nan,
        "gear_impact_speed_m_s": float(max(speeds)) if speeds else nan,
        "max_swing_after_liftoff_deg": {"g1": float(swing[:, 0].max()), "g2": float(swing[:, 1].max())},
        "tension_min_n": float(tension.min()) if tension.size else nan,
        "tension_max_n": float(tension.max()) if tension.size else nan,
        "energy_gain_j": float(energy_gain), "landed": bool(landed_at_end),
    }


#: The autopilot's cycle events (``Autopilot.cycle``) reported as phase times, in flight order.
CYCLE_EVENTS = (("armed", "armed"), ("takeoff", "motors up"), ("takeoff_done", "take-off done"),
                ("mission", "mode MISSION"), ("rtl", "mode RTL"), ("land", "mode LAND"),
                ("touchdown_detected", "touchdown"), ("disarmed", "disarmed"))


def flight_cycle(t: np.ndarray, q: np.ndarray, qd: np.ndarray, tether: np.ndarray, ref_pos: np.ndarray,
                 gamma_eq: np.ndarray, events) -> dict:
    """The landed-start cycle from a flight log and the autopilot's events: phase times, lift-off swing, landing.

    Parameters
    ----------
    t, q, qd : arrays
        Time (N), coordinates (N, 10) and their rates (N, 10) of the log (the true state).
    tether : (N, 6) array
        The log's ``tension, taut, load_x, load_y, load_z, on_ground`` columns.
    ref_pos : (N, 3) array
        The reference the autopilot published (NaN before it did).
    gamma_eq : (2,) array
        Load angles at hover (rad), the centre of the swing.
    events : iterable of (t, str)
        ``Autopilot.cycle``: ``armed``, ``motors up``, ``take-off done``, ``mode X``, ``touchdown``, ``disarmed``.

    Returns
    -------
    dict
        ``phases_s``: the first time of each of :data:`CYCLE_EVENTS` (absent if it did not happen) plus
        ``load_liftoff`` and ``vehicle_touchdown`` from the log; ``liftoff_swing_deg``: the largest
        |gamma - gamma_eq| in the 10 s after the load lifts off; ``touchdown_speed_m_s``: the body's downward
        speed just before the first gear contact of the final descent; ``landing_error_m``: the horizontal distance of the vehicle at
        rest from the reference's landing point.
    """
    nan = float("nan")
    first = {}
    for when, what in events:
        for key, text in CYCLE_EVENTS:
            if key not in first and str(what).startswith(text):
                first[key] = float(when)
    taut, load_z, on_ground = tether[:, 1] > 0.5, tether[:, 4], tether[:, 5] > 0.5
    up = np.flatnonzero(taut & (load_z > 0.0))
    if up.size:
        first["load_liftoff"] = float(t[up[0]])
    high = np.flatnonzero(q[:, 2] > q[0, 2] + 0.3)         # the last time the vehicle was well clear of the ground
    contacts = np.flatnonzero(on_ground[1:] & ~on_ground[:-1]) + 1
    contacts = contacts[contacts > high[-1]] if high.size else contacts[:0]
    final = int(contacts[0]) if contacts.size else None
    if final is not None:
        first["vehicle_touchdown"] = float(t[final])
    swing = nan
    if up.size:
        window = (t >= t[up[0]]) & (t <= t[up[0]] + 10.0) & taut
        if window.any():
            swing = float(np.degrees(np.max(np.abs(wrap_angle(q[window, 8:10] - gamma_eq)))))
    speed = error = nan
    if "vehicle_touchdown" in first:
        speed = float(-qd[final - 1, 2])
        aim = ref_pos[final, :2]
        error = float(np.hypot(*(q[-1, :2] - aim))) if np.all(np.isfinite(aim)) else nan
    return {"phases_s": dict(sorted(first.items(), key=lambda kv: kv[1])), "liftoff_swing_deg": swing,
            "touchdown_speed_m_s": speed, "landing_error_m": error}

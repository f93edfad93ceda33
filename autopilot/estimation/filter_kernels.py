"""Compiled kernels of the LKFUI and the classic KF (thesis chapter 5) and of the per-period x_hat.

Plain functions of arrays and floats, compiled with :func:`dynamics.jit.kernel` (numba, IEEE arithmetic, no
fastmath, on-disk cache): loaded from the on-disk cache at the first
call, never compiled at import. :mod:`autopilot.estimation.lkfui` keeps the
filter's memory in two packed arrays that these kernels update in place:

* ``z`` (float64): the scalars ``t``, ``t_anchor``, ``last_fix_t``, then
  ``x_k|k``, ``P_k|k`` (row-major), the prior chain ``x_prior`` (5.11),
  ``d_hat`` (5.36), its window mean ``d_mean``, the last innovation (5.12;
  NaN in rows not observed), the ring of the last ``d_len`` single-fix
  ``d_hat`` and the ring of the prior-chain history (``t``, ``x``, known input
  ``u`` per entry) used to replay late fixes;
* ``zi`` (int64): the two rings' head and length, and the rows observed by the
  last fix.

The formulas are those of the module docstring of :mod:`~autopilot.estimation.lkfui`,
operation by operation: the prediction, the estimate and x_hat's kinematics give
numpy's bits; only a correction's small matrix products and linear solves (LU with
partial pivoting, in place of OpenBLAS and LAPACK) round differently, by about
1e-15 relative.
"""

from __future__ import annotations

import math

import numpy as np

from dynamics.jit import kernel
from dynamics.linalg import lu_solve, matmul

TIME_EPS_S = 1e-9   # s, as lkfui.TIME_EPS_S

# --------------------------------------------------------------------------- packed float state z
Z_T, Z_T_ANCHOR, Z_LAST_FIX_T = 0, 1, 2
Z_X_POST = 3            # 6
Z_P_POST = 9            # 36, row-major
Z_X_PRIOR = 45          # 6
Z_D_HAT = 51            # 3
Z_D_MEAN = 54           # 3
Z_INNOVATION = 57       # 6
Z_D_RECENT = 63         # 3 per entry, ring of d_len entries
HISTORY_STRIDE = 10     # t, x (6), u (3) per history entry

# --------------------------------------------------------------------------- packed int state zi
ZI_HIST_HEAD, ZI_HIST_LEN, ZI_DREC_HEAD, ZI_DREC_LEN, ZI_ROWS = 0, 1, 2, 3, 4
ZI_SIZE = 5
ROWS_POSITION, ROWS_VELOCITY = 1, 2     # bits of zi[ZI_ROWS]

# --------------------------------------------------------------------------- estimate values
E_POSITION, E_VELOCITY, E_DISTURBANCE, E_DISTURBANCE_MEAN, E_COVARIANCE = 0, 3, 6, 9, 12
E_T, E_T_ANCHOR, E_LAST_FIX_T = 48, 49, 50
E_SIZE = 51

# --------------------------------------------------------------------------- codes
PREDICT_DONE, PREDICT_SAME_TIME, PREDICT_BACKWARDS, PREDICT_NONFINITE = 0, 1, 2, 3
FIX_USED, FIX_NAN, FIX_REPEATED, FIX_OUT_OF_ORDER, FIX_FUTURE, FIX_TOO_OLD = 0, 1, 2, 3, 4, 5

# --------------------------------------------------------------------------- constraint of the gain
CONSTRAINT_NONE, CONSTRAINT_GBAR, CONSTRAINT_G_TAU = 0, 1, 2


def state_size(d_len: int, hist_len: int) -> int:
    """Length of ``z`` for ``d_len`` recent ``d_hat`` and ``hist_len`` history entries."""
    return Z_D_RECENT + 3 * d_len + HISTORY_STRIDE * hist_len


def history_offset(d_len: int) -> int:
    """Index in ``z`` of the first history slot."""
    return Z_D_RECENT + 3 * d_len


@kernel
def _ring_push(zi, head_at, len_at, cap):
    """Slot of a new entry in the ring whose head and length are ``zi[head_at]``, ``zi[len_at]`` (the oldest
    entry dropped when full)."""
    head, n = zi[head_at], zi[len_at]
    if n == cap:
        head = (head + 1) % cap
        zi[head_at] = head
    else:
        n += 1
        zi[len_at] = n
    return (head + n - 1) % cap


@kernel
def constrained_gain(P_xy, P_yy, E, F, constrained):
    """Gain (5.33) ``K Omega_perp + F E^L Omega`` subject to ``L E = F`` (5.29)-(5.31), or ``K`` (5.32)."""
    m = P_yy.shape[0]
    Si = lu_solve(P_yy, np.eye(m))
    K = matmul(P_xy, Si)
    if not constrained:
        return K
    E_L = lu_solve(matmul(E.T, E), E.T.copy())                  # (5.29)
    EtSi = matmul(E.T, Si)
    Omega = matmul(E, lu_solve(matmul(EtSi, E), EtSi))        # (5.30)
    Omega_perp = np.eye(m) - Omega                            # (5.31)
    return matmul(K, Omega_perp) + matmul(F, matmul(E_L, Omega))   # (5.33)


# --------------------------------------------------------------------------- pieces of the filter
@kernel
def _covariance_after(P, dt, out):
    """``A(dt) P A(dt)^T`` by blocks (A = [[I, dt I], [0, I]]), into ``out`` (6, 6)."""
    for i in range(6):
        for j in range(6):
            out[i, j] = P[i, j]
    for i in range(3):
        for j in range(3):
            out[i, j] = P[i, j] + (dt * (P[i, j + 3] + P[i + 3, j]) + (dt * dt) * P[i + 3, j + 3])
            pv = P[i, j + 3] + dt * P[i + 3, j + 3]
            out[i, j + 3] = pv
            out[j + 3, i] = pv


@kernel
def _propagate(x, u, dt, mass, out):
    """``A(dt) x + B(dt) u`` (5.6), exact for a force ``u`` held over ``dt``; ``x``, ``u``, ``out`` flat."""
    h = 0.5 * dt * dt
    for i in range(3):
        a = u[i] / mass
        out[i] = x[i] + dt * x[i + 3] + h * a
        out[i + 3] = x[i + 3] + dt * a


@kernel
def _input_matrix(dt, mass):
    """``G(dt)`` of (5.7); ``G(T_s) = Gbar`` (5.8)."""
    G = np.zeros((6, 3))
    a = dt * dt / (2.0 * mass)
    b = dt / mass
    for i in range(3):
        G[i, i] = a
        G[i + 3, i] = b
    return G


@kernel
def _covariance_prior(z, Q, dt, ts):
    """``A(dt) P_k|k A(dt)^T + (dt / T_s) Q`` (5.25)."""
    P = z[Z_P_POST:Z_P_POST + 36].reshape(6, 6)
    out = np.empty((6, 6))
    _covariance_after(P, dt, out)
    w = dt / ts
    for i in range(6):
        for j in range(6):
            out[i, j] = out[i, j] + w * Q[i, j]
    return out


# --------------------------------------------------------------------------- predict
@kernel
def _advance_prior(z, axis, u, dt, mass):
    """One axis of :func:`_propagate` applied in place to the prior chain ``z[Z_X_PRIOR:]``."""
    a = u / mass
    p, v = Z_X_PRIOR + axis, Z_X_PRIOR + axis + 3
    z[p] = z[p] + dt * z[v] + (0.5 * dt * dt) * a
    z[v] = z[v] + dt * a


@kernel
def predict(z, zi, hist0, hist_cap, t, force, mass, gravity):
    """One step of the prior chain (5.11) to ``t`` with the known force ``T^I`` (gravity removed here).

    Appends ``(t, x_prior, u)`` to the history ring. Returns a ``PREDICT_*`` code.
    """
    dt = t - z[Z_T]
    if dt < -TIME_EPS_S:
        return PREDICT_BACKWARDS
    if dt <= TIME_EPS_S:
        return PREDICT_SAME_TIME
    fx, fy, fz = force[0], force[1], force[2]
    if not (math.isfinite(fx) and math.isfinite(fy) and math.isfinite(fz)):
        return PREDICT_NONFINITE
    uz = fz - mass * gravity
    _advance_prior(z, 0, fx, dt, mass)                             # (5.6), in place
    _advance_prior(z, 1, fy, dt, mass)
    _advance_prior(z, 2, uz, dt, mass)
    z[Z_T] = t
    k = hist0 + HISTORY_STRIDE * _ring_push(zi, ZI_HIST_HEAD, ZI_HIST_LEN, hist_cap)
    z[k] = t
    for i in range(6):
        z[k + 1 + i] = z[Z_X_PRIOR + i]
    z[k + 7], z[k + 8], z[k + 9] = fx, fy, uz
    return PREDICT_DONE


# --------------------------------------------------------------------------- correct
@kernel
def correct(z, zi, hist0, hist_cap, Q, R, window_w, G_tau, tv, px, py, pz, vx, vy, vz,
            seq_repeated, constraint, mass, ts):
    """Assimilate one fix valid at ``tv`` (5.12)-(5.13), (5.24)-(5.36); replays a late fix from history.

    ``constraint`` is a ``CONSTRAINT_*`` value (the classic KF: none). Returns a ``FIX_*`` code; the
    state is changed only for ``FIX_USED``.
    """
    p_ok = math.isfinite(px) and math.isfinite(py) and math.isfinite(pz)
    v_ok = math.isfinite(vx) and math.isfinite(vy) and math.isfinite(vz)
    if not math.isfinite(tv) or not (p_ok or v_ok):
        return FIX_NAN
    if abs(tv - z[Z_LAST_FIX_T]) <= TIME_EPS_S or seq_repeated:
        return FIX_REPEATED
    if tv < z[Z_T_ANCHOR] - TIME_EPS_S:
        return FIX_OUT_OF_ORDER
    if tv > z[Z_T] + TIME_EPS_S:
        return FIX_FUTURE
    # prior chain at tv from the history ring (newest first)
    head, n = zi[ZI_HIST_HEAD], zi[ZI_HIST_LEN]
    if tv < z[hist0 + HISTORY_STRIDE * head] - TIME_EPS_S:
        return FIX_TOO_OLD
    x_tv = np.empty(6)
    found = -1
    for back in range(n - 1, -1, -1):
        k = hist0 + HISTORY_STRIDE * ((head + back) % hist_cap)
        ti = z[k]
        if abs(ti - tv) <= TIME_EPS_S:
            for i in range(6):
                x_tv[i] = z[k + 1 + i]
            found = back
            break
        if ti < tv:
            # tv inside step back -> back + 1: hold that step's force over the partial step
            kn = hist0 + HISTORY_STRIDE * ((head + back + 1) % hist_cap)
            _propagate(z[k + 1:k + 7], z[kn + 7:kn + 10], tv - ti, mass, x_tv)
            found = back
            break
    if found < 0:
        return FIX_TOO_OLD

    # rows of C = I_6[rows]
    n_rows = (3 if p_ok else 0) + (3 if v_ok else 0)
    rows = np.empty(n_rows, dtype=np.int64)
    y = np.empty(n_rows)
    r = 0
    if p_ok:
        rows[0], rows[1], rows[2] = 0, 1, 2
        y[0], y[1], y[2] = px, py, pz
        r = 3
    if v_ok:
        rows[r], rows[r + 1], rows[r + 2] = 3, 4, 5
        y[r], y[r + 1], y[r + 2] = vx, vy, vz

    dt = tv - z[Z_T_ANCHOR]
    P_prior = _covariance_prior(z, Q, dt, ts)                        # (5.25)
    P_xy = np.empty((6, n_rows))                                    # (5.27)
    for i in range(6):
        for j in range(n_rows):
            P_xy[i, j] = P_prior[i, rows[j]]
    R_c = np.empty((n_rows, n_rows))
    P_yy = np.empty((n_rows, n_rows))                               # (5.26)
    for i in range(n_rows):
        for j in range(n_rows):
            R_c[i, j] = R[rows[i], rows[j]]
            P_yy[i, j] = P_xy[rows[i], j] + R_c[i, j]
    # no time for an unknown input to act (fix at the initial time): no constraint
    constrained = constraint != CONSTRAINT_NONE and dt > TIME_EPS_S
    G_c = G_tau if constraint == CONSTRAINT_G_TAU else _input_matrix(dt, mass)
    E = np.empty((n_rows, 3))                                       # (5.16)
    for i in range(n_rows):
        for j in range(3):
            E[i, j] = G_c[rows[i], j]
    L = constrained_gain(P_xy, P_yy, E, G_c, constrained)
    nu = np.empty(n_rows)                                           # (5.12), (5.18)
    for i in range(n_rows):
        nu[i] = y[i] - x_tv[rows[i]]
    x_post = np.empty(6)                                            # (5.13)
    L_nu = np.empty(6)
    for i in range(6):
        acc = 0.0
        for j in range(n_rows):
            acc += L[i, j] * nu[j]
        L_nu[i] = acc
        x_post[i] = x_tv[i] + acc
    IKC = np.eye(6)                                                 # I - L C
    for i in range(6):
        for j in range(n_rows):
            IKC[i, rows[j]] -= L[i, j]
    P_post = matmul(matmul(IKC, P_prior), IKC.T) + matmul(matmul(L, R_c), L.T)   # (5.24), Joseph form
    for i in range(6):
        for j in range(6):
            z[Z_P_POST + 6 * i + j] = 0.5 * (P_post[i, j] + P_post[j, i])
    if constrained:
        # (5.36): d_hat = (G_d^T G_d)^-1 G_d^T L nu
        Gt_Lnu = np.empty((3, 1))
        for i in range(3):
            acc = 0.0
            for j in range(6):
                acc += G_c[j, i] * L_nu[j]
            Gt_Lnu[i, 0] = acc
        d = lu_solve(matmul(G_c.T, G_c), Gt_Lnu)
        for i in range(3):
            z[Z_D_HAT + i] = d[i, 0]
        d_len = window_w.shape[1]
        k = Z_D_RECENT + 3 * _ring_push(zi, ZI_DREC_HEAD, ZI_DREC_LEN, d_len)
        for i in range(3):
            z[k + i] = d[i, 0]
        dh, dn = zi[ZI_DREC_HEAD], zi[ZI_DREC_LEN]
        for i in range(3):
            acc = 0.0
            for q in range(dn):
                acc += window_w[dn, q] * z[Z_D_RECENT + 3 * ((dh + q) % d_len) + i]
            z[Z_D_MEAN + i] = acc
    # re-propagate the prior chain from tv to now (exact: the model is linear); slot `found` becomes tv
    delta0 = np.empty(6)
    for i in range(6):
        delta0[i] = x_post[i] - x_tv[i]
    for back in range(found + 1, n):
        k = hist0 + HISTORY_STRIDE * ((head + back) % hist_cap)
        dti = z[k] - tv
        for i in range(6):
            z[k + 1 + i] = z[k + 1 + i] + delta0[i]
        for i in range(3):
            z[k + 1 + i] += dti * delta0[i + 3]
    k0 = hist0 + HISTORY_STRIDE * ((head + found) % hist_cap)
    z[k0] = tv
    for i in range(6):
        z[k0 + 1 + i] = x_post[i]
    for i in range(3):
        z[k0 + 7 + i] = 0.0
    zi[ZI_HIST_HEAD] = (head + found) % hist_cap
    zi[ZI_HIST_LEN] = n - found
    kl = hist0 + HISTORY_STRIDE * ((head + n - 1) % hist_cap)
    for i in range(6):
        z[Z_X_PRIOR + i] = z[kl + 1 + i]
        z[Z_X_POST + i] = x_post[i]
        z[Z_INNOVATION + i] = math.nan
    for j in range(n_rows):
        z[Z_INNOVATION + rows[j]] = nu[j]
    zi[ZI_ROWS] = (ROWS_POSITION if p_ok else 0) | (ROWS_VELOCITY if v_ok else 0)
    z[Z_T_ANCHOR] = tv
    z[Z_LAST_FIX_T] = tv
    return FIX_USED


# --------------------------------------------------------------------------- estimate
@kernel
def estimate(z, Q, mass, ts, uses_disturbance, out):
    """The values of an :class:`~autopilot.estimation.lkfui.Estimate` into ``out`` (``E_SIZE``).

    (5.37), the covariance (5.25) and the times, layout ``E_*``: position, velocity, ``d_hat``,
    ``d_mean``, covariance (row-major), ``t``, ``t_anchor``, ``last_fix_t``. (Outputs are passed in:
    an array made here would cost more to hand back to Python than the whole computation.)
    """
    dt = z[Z_T] - z[Z_T_ANCHOR]
    for i in range(6):
        out[E_POSITION + i] = z[Z_X_PRIOR + i]
    if uses_disturbance:
        # (5.37) with d_hat for the first T_s after the fix, then d_mean (gap)
        dt1, dt2 = min(dt, ts), max(dt - ts, 0.0)
        if dt2 == 0.0:
            cp, cv = 0.5 * dt1 * dt1 / mass, dt1 / mass
            for i in range(3):
                out[E_POSITION + i] += cp * z[Z_D_HAT + i]
                out[E_VELOCITY + i] += cv * z[Z_D_HAT + i]
        else:
            cp1, cp2 = (0.5 * dt1 * dt1 + dt1 * dt2) / mass, 0.5 * dt2 * dt2 / mass
            cv1, cv2 = dt1 / mass, dt2 / mass
            for i in range(3):
                out[E_POSITION + i] += cp1 * z[Z_D_HAT + i] + cp2 * z[Z_D_MEAN + i]
                out[E_VELOCITY + i] += cv1 * z[Z_D_HAT + i] + cv2 * z[Z_D_MEAN + i]
    for i in range(3):
        out[E_DISTURBANCE + i] = z[Z_D_HAT + i]
        out[E_DISTURBANCE_MEAN + i] = z[Z_D_MEAN + i]
    P = _covariance_prior(z, Q, dt, ts)
    for i in range(6):
        for j in range(6):
            out[E_COVARIANCE + 6 * i + j] = P[i, j]
    out[E_T], out[E_T_ANCHOR], out[E_LAST_FIX_T] = z[Z_T], z[Z_T_ANCHOR], z[Z_LAST_FIX_T]


# --------------------------------------------------------------------------- x_hat of one period
@kernel
def frame_state(readings, thrust, beta, x, force):
    """x_hat without position and velocity into ``x`` (20,), and the known force ``T^I`` (2.55) into ``force`` (3,).

    ``readings``: a sensor frame's 14 readings (``SensorFrame.readings``: eta, omega_body, alpha, alpha_dot,
    gamma, gamma_dot).
    ``x[3:6] = eta``, ``x[6:10] = alpha, gamma``, ``x[13:16] = W_eta^-1 omega_B`` (2.39),
    ``x[16:20] = alpha_dot, gamma_dot``; ``x[0:3]``, ``x[10:13]`` are left for the caller.
    ``T^I = R_IB (F_R^B + F_L^B)`` with ``R_IB = Rz(psi) Ry(theta) Rx(phi)`` (A.7) and the body
    thrust of (2.53)-(2.54) (as :func:`dynamics.kinematics.rotation_body_to_world` and
    :func:`~dynamics.kinematics.body_thrust`). tan(theta) is libm's, as ``math.tan`` and, on a host whose numpy
    has no AVX-512 tan (SVML), ``numpy.tan`` give it: the same bits as the former numpy code there.
    """
    phi, theta, psi = readings[0], readings[1], readings[2]
    x[3], x[4], x[5] = phi, theta, psi
    x[6], x[7], x[8], x[9] = readings[6], readings[7], readings[10], readings[11]          # alpha, gamma
    x[16], x[17], x[18], x[19] = readings[8], readings[9], readings[12], readings[13]      # their rates
    cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta), math.cos(psi), math.sin(psi)
    p, q, r = readings[3], readings[4], readings[5]
    x[13] = p + (sf * q + cf * r) * math.tan(theta)                 # (2.39) inverted
    x[14] = cf * q - sf * r
    x[15] = (sf * q + cf * r) / ct
    a_R, a_L, f_R, f_L = readings[6], readings[7], thrust[0], thrust[1]
    car, cal = math.cos(a_R), math.cos(a_L)
    b0 = math.sin(a_R) * f_R + math.sin(a_L) * f_L                 # (2.53)-(2.54)
    b1 = (car * f_R - cal * f_L) * math.sin(beta)
    b2 = (car * f_R + cal * f_L) * math.cos(beta)
    force[0] = cp * ct * b0 + (cp * st * sf - sp * cf) * b1 + (cp * st * cf + sp * sf) * b2
    force[1] = sp * ct * b0 + (sp * st * sf + cp * cf) * b1 + (sp * st * cf - cp * sf) * b2
    force[2] = -st * b0 + ct * sf * b1 + ct * cf * b2                # (2.55)


@kernel
def put_position_velocity(x, source, p_at, v_at):
    """``x[0:3] = source[p_at:p_at+3]``, ``x[10:13] = source[v_at:v_at+3]``."""
    for i in range(3):
        x[i] = source[p_at + i]
        x[10 + i] = source[v_at + i]


@kernel
def truth_state(readings, beta, truth, x):
    """x_hat into ``x`` with the true position and velocity (``truth[0:3]``, ``truth[10:13]``), see :func:`frame_state`."""
    frame_state(readings, np.zeros(2), beta, x, np.empty(3))
    put_position_velocity(x, truth, 0, 10)


@kernel
def frame_predict(z, zi, hist0, hist_cap, Q, mass, gravity, ts, uses_disturbance, t, readings, thrust, beta,
                  force_noise, x, force, values):
    """One period of the filter from a sensor frame: :func:`frame_state` into ``x`` and ``force``,
    :func:`predict`, and, if ``values`` is not empty (no fix to assimilate first), :func:`estimate`
    into ``values`` and ``x[0:3]``, ``x[10:13]``.

    ``force_noise`` (3,) is added to ``T^I`` (section 5.5), or is empty. Returns the code of :func:`predict`.
    """
    frame_state(readings, thrust, beta, x, force)
    if force_noise.shape[0] == 3:
        for i in range(3):
            force[i] = force[i] + force_noise[i]
    code = predict(z, zi, hist0, hist_cap, t, force, mass, gravity)
    if values.shape[0] == E_SIZE and code <= PREDICT_SAME_TIME:
        estimate(z, Q, mass, ts, uses_disturbance, values)
        put_position_velocity(x, values, E_POSITION, E_VELOCITY)
    return code


@kernel
def estimate_into(z, Q, mass, ts, uses_disturbance, values, x):
    """:func:`estimate` into ``values``, its position and velocity also into ``x[0:3]``, ``x[10:13]``."""
    estimate(z, Q, mass, ts, uses_disturbance, values)
    put_position_velocity(x, values, E_POSITION, E_VELOCITY)

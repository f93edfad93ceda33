"""Compiled (numba) kernels of the plant's equations of motion: M(q), C(q, q_d) q_d + G(q), B(q) u and RK4.

The same kinematic tree as :func:`dynamics.model._build_pinocchio_model` (module
docstring of :mod:`dynamics.model`), written out for its ten one-degree-of-freedom
joints in the thesis's order q (2.2):

    joint    x   y   z   phi    theta  psi  alpha_R  alpha_L  gamma_1  gamma_2
    parent   -   x   y   theta  psi    z    phi      phi      gamma_2  phi

with the main body on phi, the rotors on alpha_R / alpha_L (placed at d2, d3 with
the cant Rx(-beta), Rx(+beta)) and the load on gamma_1 (its CoM at [0, 0, -l]).
The slack-cable vehicle (:class:`dynamics.tether.FreeLoadVehicle`) is the same
tree without the last two joints and the load.

Every spatial quantity is taken in world axes about the point o at the vehicle's
position [x, y, z] (Featherstone's algorithms in ground coordinates, with the
origin moved to the base so the numbers stay O(1) far from home):

- M(q) by the composite-rigid-body algorithm: M_ij = S_j . (I^c_i S_i) for j an
  ancestor of i, I^c_i the subtree's spatial inertia (the body-Jacobian
  J^T I J of (2.10), exact, the load's own rotational inertia included);
- C(q, q_d) q_d + G(q) by the recursive Newton-Euler algorithm at q_dd = 0 with
  the base accelerated by -gravity (2.46), (2.51);
- B(q) u of (2.60) with the very expressions, in the very order, of
  :meth:`dynamics.model.TiltrotorModel.generalized_input`, so it is bit for bit;
- q_dd = M^-1 (B(q) u + d - mu q_d - C q_d - G) (2.65) by the tree's sparse Cholesky factor M = L^T L
  (Featherstone's LTL factorization, no fill-in);
- the classical RK4 step x + (h/6)(k1 + 2 k2 + 2 k3 + k4) of
  :func:`dynamics.integrate.rk4_step`, n substeps in one call;
- the cable's tension (:func:`dynamics.tether.cable_tension`, bit for bit), its angles
  (:func:`dynamics.tether.cable_angles`), and the slack plant of
  :class:`dynamics.integrate.Plant` with the ground's forces of :mod:`dynamics.contact`
  (the same expressions; ``math.hypot`` is the C library's).

Helpers are inlined (``inline='always'``) up to the acceleration; the kernels of the
RK4 stages stay calls, which keeps the first compilation near a minute.

The parameters are one flat float array (:func:`model_parameters`), built once
per model. Pinocchio (:mod:`dynamics.model`) stays the reference they are
tested against (tests/test_compiled_dynamics.py) and the home of the
derivatives, energies and the linearisation. Every kernel is compiled by
:func:`dynamics.jit.kernel` (numba, no fastmath: IEEE double arithmetic) once into
the on-disk cache and loaded from it afterwards.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import kernel
from .kinematics import drag_torque_ratio
from .params import VehicleParams

# ---------------------------------------------------------------- the parameter vector
M1, M2, M3, M4 = 0, 1, 2, 3            # masses (kg)
D1, D2, D3 = 4, 7, 10                  # body offsets in B (m), 3 each
I1, I2, I3, I4 = 13, 16, 19, 22        # principal inertias (kg m^2), 3 each
L, G, KB, DY, DZ, SB, CB = 25, 26, 27, 28, 29, 30, 31   # l, g, k_tau/b, d_y, d_z, sin(beta), cos(beta)
MU = 32                                # friction diagonal (2.68), 10
N_PARAMETERS = 42

# The tree in the thesis's order (module docstring): parent joint (-1: the world) and a
# topological order (every parent before its children).
PARENT = np.array([-1, 0, 1, 4, 5, 2, 3, 3, 9, 3], dtype=np.int64)
ORDER = np.array([0, 1, 2, 5, 4, 3, 6, 7, 9, 8], dtype=np.int64)


def model_parameters(p: VehicleParams) -> np.ndarray:
    """The flat parameter vector of the kernels (layout: the index constants of this module)."""
    a = np.empty(N_PARAMETERS)
    a[M1], a[M2], a[M3], a[M4] = p.m1, p.m2, p.m3, p.m4
    a[D1:D1 + 3], a[D2:D2 + 3], a[D3:D3 + 3] = p.d1, p.d2, p.d3
    a[I1:I1 + 3], a[I2:I2 + 3], a[I3:I3 + 3], a[I4:I4 + 3] = p.I1, p.I2, p.I3, p.I4
    a[L], a[G], a[KB], a[DY], a[DZ] = p.l, p.g, drag_torque_ratio(p), p.d_y, p.d_z
    a[SB], a[CB] = math.sin(p.beta), math.cos(p.beta)
    a[MU:MU + 10] = p.mu
    return a


# ---------------------------------------------------------------- kinematics of the tree
@kernel(inline="always")
def _body_inertia(out, k, m, R, cx, cy, cz, ix, iy, iz):
    """out[k] = [m, h (3), I_o (6: xx, xy, xz, yy, yz, zz)]: a body's spatial inertia about o in world axes.

    R is the body frame's rotation (3 x 3), (cx, cy, cz) its CoM from o, (ix, iy, iz) its principal inertia.
    """
    out[k, 0] = m
    out[k, 1] = m * cx
    out[k, 2] = m * cy
    out[k, 3] = m * cz
    cc = cx * cx + cy * cy + cz * cz
    # R diag(I) R^T + m (|c|^2 E - c c^T)
    out[k, 4] = R[0, 0] * ix * R[0, 0] + R[0, 1] * iy * R[0, 1] + R[0, 2] * iz * R[0, 2] + m * (cc - cx * cx)
    out[k, 5] = R[0, 0] * ix * R[1, 0] + R[0, 1] * iy * R[1, 1] + R[0, 2] * iz * R[1, 2] - m * cx * cy
    out[k, 6] = R[0, 0] * ix * R[2, 0] + R[0, 1] * iy * R[2, 1] + R[0, 2] * iz * R[2, 2] - m * cx * cz
    out[k, 7] = R[1, 0] * ix * R[1, 0] + R[1, 1] * iy * R[1, 1] + R[1, 2] * iz * R[1, 2] + m * (cc - cy * cy)
    out[k, 8] = R[1, 0] * ix * R[2, 0] + R[1, 1] * iy * R[2, 1] + R[1, 2] * iz * R[2, 2] - m * cy * cz
    out[k, 9] = R[2, 0] * ix * R[2, 0] + R[2, 1] * iy * R[2, 1] + R[2, 2] * iz * R[2, 2] + m * (cc - cz * cz)


@kernel(inline="always")
def _matmul3(A, B, out):
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@kernel(inline="always")
def _trig(q, n, T):
    """T = cos, sin of phi, theta, psi, alpha_R, alpha_L (and gamma_1, gamma_2 for n = 10), in that order."""
    for k in range(3, n):
        a = q[k]
        T[2 * (k - 3)] = math.cos(a)
        T[2 * (k - 3) + 1] = math.sin(a)


@kernel(inline="always")
def _tree(P, T, n, S, body, rot, tmp):
    """Joint motion subspaces S (n x 6, [linear at o; angular]) and the bodies' inertias ``body`` (n x 10).

    T holds the configuration's cosines and sines (:func:`_trig`); ``body[i]`` is the
    inertia carried by joint i (zero for joints without a body); n = 10 with the load,
    8 without. ``rot`` (3 x 3 x 3) and ``tmp`` (3 x 3) are scratch.
    """
    cf, sf, ct, st, cp, sp = T[0], T[1], T[2], T[3], T[4], T[5]
    sb, cb = P[SB], P[CB]
    S[:n, :] = 0.0
    body[:n, :] = 0.0
    S[0, 0] = 1.0
    S[1, 1] = 1.0
    S[2, 2] = 1.0
    S[5, 5] = 1.0                                   # psi about z (A.3)
    S[4, 3], S[4, 4] = -sp, cp                      # theta about Rz(psi) y
    R = rot[0]                                      # R_IB = Rz Ry Rx (A.7)
    R[0, 0], R[0, 1], R[0, 2] = cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf
    R[1, 0], R[1, 1], R[1, 2] = sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf
    R[2, 0], R[2, 1], R[2, 2] = -st, ct * sf, ct * cf
    S[3, 3], S[3, 4], S[3, 5] = R[0, 0], R[1, 0], R[2, 0]     # phi about R_IB x
    d = P[D1:D1 + 3]
    _body_inertia(body, 3, P[M1], R, R[0, 0] * d[0] + R[0, 1] * d[1] + R[0, 2] * d[2],
                  R[1, 0] * d[0] + R[1, 1] * d[1] + R[1, 2] * d[2], R[2, 0] * d[0] + R[2, 1] * d[1] + R[2, 2] * d[2],
                  P[I1], P[I1 + 1], P[I1 + 2])
    # the rotors: placement Rx(-+beta) at d2, d3, then Ry(alpha)
    Rr = rot[1]
    for j in range(2):
        k = 6 + j
        s = -sb if j == 0 else sb
        ca, sa = T[6 + 2 * j], T[7 + 2 * j]
        # Rx(s) Ry(a) = [[ca, 0, sa], [s sa, cb, -s ca], [-cb sa, s, cb ca]] with sin = s, cos = cb
        tmp[0, 0], tmp[0, 1], tmp[0, 2] = ca, 0.0, sa
        tmp[1, 0], tmp[1, 1], tmp[1, 2] = s * sa, cb, -s * ca
        tmp[2, 0], tmp[2, 1], tmp[2, 2] = -cb * sa, s, cb * ca
        _matmul3(R, tmp, Rr)
        d = P[D2:D2 + 3] if j == 0 else P[D3:D3 + 3]
        px = R[0, 0] * d[0] + R[0, 1] * d[1] + R[0, 2] * d[2]
        py = R[1, 0] * d[0] + R[1, 1] * d[1] + R[1, 2] * d[2]
        pz = R[2, 0] * d[0] + R[2, 1] * d[1] + R[2, 2] * d[2]
        ax, ay, az = Rr[0, 1], Rr[1, 1], Rr[2, 1]  # the tilt axis, y of the rotor frame
        S[k, 0], S[k, 1], S[k, 2] = py * az - pz * ay, pz * ax - px * az, px * ay - py * ax    # p x a
        S[k, 3], S[k, 4], S[k, 5] = ax, ay, az
        m = P[M2] if j == 0 else P[M3]
        i0 = I2 if j == 0 else I3
        _body_inertia(body, k, m, Rr, px, py, pz, P[i0], P[i0 + 1], P[i0 + 2])
    if n == 10:
        c1, s1, c2, s2 = T[10], T[11], T[12], T[13]
        S[9, 3], S[9, 4], S[9, 5] = R[0, 1], R[1, 1], R[2, 1]                  # gamma_2 about R_IB y
        # R Ry(gamma_2) Rx(gamma_1) = R [[c2, s2 s1, s2 c1], [0, c1, -s1], [-s2, c2 s1, c2 c1]]
        tmp[0, 0], tmp[0, 1], tmp[0, 2] = c2, s2 * s1, s2 * c1
        tmp[1, 0], tmp[1, 1], tmp[1, 2] = 0.0, c1, -s1
        tmp[2, 0], tmp[2, 1], tmp[2, 2] = -s2, c2 * s1, c2 * c1
        R4 = rot[2]
        _matmul3(R, tmp, R4)
        S[8, 3], S[8, 4], S[8, 5] = R4[0, 0], R4[1, 0], R4[2, 0]             # gamma_1 about its x
        l = P[L]
        _body_inertia(body, 8, P[M4], R4, -l * R4[0, 2], -l * R4[1, 2], -l * R4[2, 2], P[I4], P[I4 + 1], P[I4 + 2])


@kernel(inline="always")
def _inertia_times(I, k, vx, vy, vz, wx, wy, wz, out):
    """out = I[k] (v; w): the spatial inertia [m, h, I_o] applied to a motion [v; w] (momentum about o)."""
    m, hx, hy, hz = I[k, 0], I[k, 1], I[k, 2], I[k, 3]
    out[0] = m * vx - (hy * wz - hz * wy)
    out[1] = m * vy - (hz * wx - hx * wz)
    out[2] = m * vz - (hx * wy - hy * wx)
    out[3] = hy * vz - hz * vy + I[k, 4] * wx + I[k, 5] * wy + I[k, 6] * wz
    out[4] = hz * vx - hx * vz + I[k, 5] * wx + I[k, 7] * wy + I[k, 8] * wz
    out[5] = hx * vy - hy * vx + I[k, 6] * wx + I[k, 8] * wy + I[k, 9] * wz


@kernel(inline="always")
def _mass_matrix(n, S, body, Ic, F, M):
    """M (n x n) by the composite-rigid-body algorithm, both triangles; Ic, F are scratch (n x 10, 6)."""
    Ic[:n, :] = body[:n, :]
    for r in range(n - 1, 0, -1):
        i = ORDER[r]
        par = PARENT[i]
        for c in range(10):
            Ic[par, c] += Ic[i, c]
    for i in range(n):
        _inertia_times(Ic, i, S[i, 0], S[i, 1], S[i, 2], S[i, 3], S[i, 4], S[i, 5], F)
        j = i
        while j >= 0:
            v = (S[j, 0] * F[0] + S[j, 1] * F[1] + S[j, 2] * F[2]
                 + S[j, 3] * F[3] + S[j, 4] * F[4] + S[j, 5] * F[5])
            M[i, j] = v
            M[j, i] = v
            j = PARENT[j]
    # joints on different branches (the rotors, the load) do not couple
    for i in range(6, n):
        for j in range(6, n):
            if i != j and not (PARENT[i] == j or PARENT[j] == i):
                M[i, j] = 0.0


@kernel(inline="always")
def _bias(n, S, body, qd, g, V, A, Fo, tmp, tau):
    """tau = C(q, q_d) q_d + G(q) (n) by Newton-Euler at q_dd = 0 (gravity g along -z); V, A, Fo, tmp scratch."""
    for r in range(n):
        i = ORDER[r]
        par = PARENT[i]
        w = qd[i]
        if par < 0:
            for c in range(6):
                V[i, c] = S[i, c] * w
            A[i, 0], A[i, 1], A[i, 2], A[i, 3], A[i, 4], A[i, 5] = 0.0, 0.0, g, 0.0, 0.0, 0.0
        else:
            for c in range(6):
                V[i, c] = V[par, c] + S[i, c] * w
            vx, vy, vz, ox, oy, oz = V[i, 0], V[i, 1], V[i, 2], V[i, 3], V[i, 4], V[i, 5]
            sx, sy, sz, ax, ay, az = S[i, 0], S[i, 1], S[i, 2], S[i, 3], S[i, 4], S[i, 5]
            # a_i = a_parent + (v_i x S_i) q_d_i (the motion cross product)
            A[i, 0] = A[par, 0] + (oy * sz - oz * sy + vy * az - vz * ay) * w
            A[i, 1] = A[par, 1] + (oz * sx - ox * sz + vz * ax - vx * az) * w
            A[i, 2] = A[par, 2] + (ox * sy - oy * sx + vx * ay - vy * ax) * w
            A[i, 3] = A[par, 3] + (oy * az - oz * ay) * w
            A[i, 4] = A[par, 4] + (oz * ax - ox * az) * w
            A[i, 5] = A[par, 5] + (ox * ay - oy * ax) * w
    for i in range(n):
        if body[i, 0] == 0.0:
            for c in range(6):
                Fo[i, c] = 0.0
            continue
        # f = I a + v x* (I v)
        _inertia_times(body, i, A[i, 0], A[i, 1], A[i, 2], A[i, 3], A[i, 4], A[i, 5], Fo[i])
        _inertia_times(body, i, V[i, 0], V[i, 1], V[i, 2], V[i, 3], V[i, 4], V[i, 5], tmp)
        vx, vy, vz, ox, oy, oz = V[i, 0], V[i, 1], V[i, 2], V[i, 3], V[i, 4], V[i, 5]
        Fo[i, 0] += oy * tmp[2] - oz * tmp[1]
        Fo[i, 1] += oz * tmp[0] - ox * tmp[2]
        Fo[i, 2] += ox * tmp[1] - oy * tmp[0]
        Fo[i, 3] += oy * tmp[5] - oz * tmp[4] + vy * tmp[2] - vz * tmp[1]
        Fo[i, 4] += oz * tmp[3] - ox * tmp[5] + vz * tmp[0] - vx * tmp[2]
        Fo[i, 5] += ox * tmp[4] - oy * tmp[3] + vx * tmp[1] - vy * tmp[0]
    for r in range(n - 1, -1, -1):
        i = ORDER[r]
        tau[i] = (S[i, 0] * Fo[i, 0] + S[i, 1] * Fo[i, 1] + S[i, 2] * Fo[i, 2]
                  + S[i, 3] * Fo[i, 3] + S[i, 4] * Fo[i, 4] + S[i, 5] * Fo[i, 5])
        par = PARENT[i]
        if par >= 0:
            for c in range(6):
                Fo[par, c] += Fo[i, c]


@kernel(inline="always")
def _tree_solve(n, M, b, out):
    """out = M^-1 b by the tree's L^T L factorization of M (Featherstone's LTL, no fill-in), M overwritten.

    M = L^T L with L_kj nonzero only for j = k or j an ancestor of k; the joints are
    factored leaves first (reverse :data:`ORDER`), so the sparsity of M is kept.
    """
    for r in range(n - 1, -1, -1):
        k = ORDER[r]
        lkk = math.sqrt(M[k, k])
        M[k, k] = lkk
        i = PARENT[k]
        while i >= 0:
            M[k, i] = M[k, i] / lkk
            i = PARENT[i]
        i = PARENT[k]
        while i >= 0:
            lki = M[k, i]
            j = i
            while j >= 0:
                M[i, j] = M[i, j] - lki * M[k, j]
                j = PARENT[j]
            i = PARENT[i]
    for i in range(n):
        out[i] = b[i]
    for r in range(n - 1, -1, -1):       # L^T y = b, leaves first
        k = ORDER[r]
        y = out[k] / M[k, k]
        out[k] = y
        i = PARENT[k]
        while i >= 0:
            out[i] = out[i] - M[k, i] * y
            i = PARENT[i]
    for r in range(n):                   # L x = y, root first
        k = ORDER[r]
        s = out[k]
        j = PARENT[k]
        while j >= 0:
            s = s - M[k, j] * out[j]
            j = PARENT[j]
        out[k] = s / M[k, k]


# ---------------------------------------------------------------- (2.60)
@kernel
def generalized_input(P, q, u, tau):
    """tau[:10] = B(q) u (2.60): the expressions of TiltrotorModel.generalized_input, in its order."""
    T = np.empty(14)
    _trig(q, 8, T)
    _generalized_input(P, T, u, tau)


@kernel
def input_matrix(P, q):
    """B(q) (10 x 4) of (2.60): column j is :func:`generalized_input` of the unit input e_j (the same
    arithmetic, the configuration's cosines and sines taken once)."""
    T, e, tau = np.empty(14), np.zeros(4), np.empty(10)
    _trig(q, 8, T)
    B = np.empty((10, 4))
    for j in range(4):
        e[j] = 1.0
        _generalized_input(P, T, e, tau)
        B[:, j] = tau
        e[j] = 0.0
    return B


@kernel(inline="always")
def _generalized_input(P, T, u, tau):
    """:func:`generalized_input` from the cosines and sines T of :func:`_trig`."""
    fr, fl = u[0], u[1]
    cf, sf, ct, st, cp, sp = T[0], T[1], T[2], T[3], T[4], T[5]
    car, sar, cal, sal = T[6], T[7], T[8], T[9]
    sb, cb, kb, dy, dz = P[SB], P[CB], P[KB], P[DY], P[DZ]
    fx = sar * fr + sal * fl
    fy = (car * fr - cal * fl) * sb
    fz = (car * fr + cal * fl) * cb
    tx = (-car * cb * dy - kb * sar) * fr + (cal * cb * dy + kb * sal) * fl
    ty = (sar * dz + kb * car * sb) * fr + (sal * dz - kb * cal * sb) * fl
    tz = (sar * dy + kb * car * cb) * fr + (-sal * dy - kb * cal * cb) * fl
    tau[0] = cp * ct * fx + (cp * st * sf - sp * cf) * fy + (cp * st * cf + sp * sf) * fz
    tau[1] = sp * ct * fx + (sp * st * sf + cp * cf) * fy + (sp * st * cf - cp * sf) * fz
    tau[2] = -st * fx + ct * sf * fy + ct * cf * fz
    tau[3] = tx
    tau[4] = cf * ty - sf * tz
    tau[5] = -st * tx + sf * ct * ty + cf * ct * tz
    tau[6] = u[2]
    tau[7] = u[3]
    if tau.shape[0] > 8:
        tau[8] = 0.0
        tau[9] = 0.0


# ---------------------------------------------------------------- the public kernels
@kernel
def mass_matrix(P, q, n):
    """M(q) (n x n) of the tree with the load (n = 10) or without it (n = 8, the first 8 of q)."""
    S, body, Ic = np.empty((10, 6)), np.empty((10, 10)), np.empty((10, 10))
    rot, tmp, F, T = np.empty((3, 3, 3)), np.empty((3, 3)), np.empty(6), np.empty(14)
    M = np.empty((n, n))
    _trig(q, n, T)
    _tree(P, T, n, S, body, rot, tmp)
    _mass_matrix(n, S, body, Ic, F, M)
    return M


@kernel
def bias_force(P, q, qd, n, g):
    """C(q, q_d) q_d + G(q) (n) with gravity g (0: the Coriolis and centrifugal terms only)."""
    S, body = np.empty((10, 6)), np.empty((10, 10))
    rot, tmp, T = np.empty((3, 3, 3)), np.empty((3, 3)), np.empty(14)
    V, A, Fo = np.empty((10, 6)), np.empty((10, 6)), np.empty((10, 6))
    tau = np.empty(n)
    _trig(q, n, T)
    _tree(P, T, n, S, body, rot, tmp)
    _bias(n, S, body, qd, g, V, A, Fo, np.empty(6), tau)
    return tau


@kernel
def mass_matrix_and_bias_forces(P, q, rates, gravity):
    """M(q) (10 x 10) and, per row j of ``rates`` (k x 10), C(q, v_j) v_j + G(q) under gravity ``gravity[j]``
    (k x 10): :func:`mass_matrix` and k :func:`bias_force` calls, their arithmetic, on one tree."""
    S, body, Ic = np.empty((10, 6)), np.empty((10, 10)), np.empty((10, 10))
    rot, tmp, F, T = np.empty((3, 3, 3)), np.empty((3, 3)), np.empty(6), np.empty(14)
    V, A, Fo, scratch = np.empty((10, 6)), np.empty((10, 6)), np.empty((10, 6)), np.empty(6)
    _trig(q, 10, T)
    _tree(P, T, 10, S, body, rot, tmp)
    M = np.empty((10, 10))
    _mass_matrix(10, S, body, Ic, F, M)
    out = np.empty((rates.shape[0], 10))
    for j in range(rates.shape[0]):
        _bias(10, S, body, rates[j], gravity[j], V, A, Fo, scratch, out[j])
    return M, out


@kernel(inline="always")
def _acceleration(P, T, qd, tau, n, W, out):
    """out = M^-1 (tau - C q_d - G) (n) at the configuration of T (:func:`_trig`); W from :func:`_workspace`."""
    S, body, Ic, V, A, Fo, M, rot, tmp, vec = W[0], W[1], W[2], W[3], W[4], W[5], W[6], W[7], W[8], W[9]
    F, bias, rhs = vec[0], vec[1], vec[2]
    _tree(P, T, n, S, body, rot, tmp)
    _bias(n, S, body, qd, P[G], V, A, Fo, vec[3], bias)
    _mass_matrix(n, S, body, Ic, F, M)
    for i in range(n):
        rhs[i] = tau[i] - bias[i]
    _tree_solve(n, M, rhs, out)


@kernel
def _workspace():
    """Scratch for :func:`_acceleration`: S, body, I^c, V, A, f (10 x 6 or 10 x 10), M, rotations
    (3 x 3 x 3, 3 x 3), 5 vectors of 14 (the last the cosines and sines of :func:`_trig`), and tau (10)."""
    return (np.empty((10, 6)), np.empty((10, 10)), np.empty((10, 10)), np.empty((10, 6)), np.empty((10, 6)),
            np.empty((10, 6)), np.empty((10, 10)), np.empty((3, 3, 3)), np.empty((3, 3)), np.empty((5, 14)),
            np.empty(10))


@kernel
def _taut_acceleration(P, q, qd, u, d, W, tau, out):
    """q_dd of (2.65): tau = (B(q) u - mu q_d) + d, the order of TiltrotorModel.forward_dynamics."""
    T = W[9][4]
    _trig(q, 10, T)
    _generalized_input(P, T, u, tau)
    for i in range(10):
        tau[i] = tau[i] - P[MU + i] * qd[i]
    if d.shape[0] == 10:
        for i in range(10):
            tau[i] = tau[i] + d[i]
    _acceleration(P, T, qd, tau, 10, W, out)


@kernel
def forward_dynamics(P, q, qd, u, d):
    """q_dd = M^-1 (B(q) u + d - mu q_d - C q_d - G) (2.65); ``d`` of length 0 for none."""
    W = _workspace()
    out = np.empty(10)
    _taut_acceleration(P, q, qd, u, d, W, W[10], out)
    return out


@kernel
def vehicle_acceleration(P, q8, qd8, tau8):
    """q_dd_8 = M8^-1 (tau8 - mu q_d - C q_d - G) of the tree without the load (FreeLoadVehicle)."""
    W = _workspace()
    tau, out = W[10], np.empty(8)
    for i in range(8):
        tau[i] = tau8[i] - P[MU + i] * qd8[i]
    T = W[9][4]
    _trig(q8, 8, T)
    _acceleration(P, T, qd8, tau, 8, W, out)
    return out


@kernel
def _derivative(P, x, u, d, W, tau, k):
    """k = [q_d, q_dd] = F(x, u, d) (2.66)."""
    for i in range(10):
        k[i] = x[10 + i]
    _taut_acceleration(P, x[:10], x[10:], u, d, W, tau, k[10:])


@kernel
def state_derivative(P, x, u, d):
    """x_dot = [q_d, q_dd] = F(x, u, d) of (2.66) for x = [q, q_d]; ``d`` of length 0 for none."""
    W = _workspace()
    k = np.empty(20)
    _derivative(P, x, u, d, W, W[10], k)
    return k


@kernel
def rk4(P, x, u, d, h, n):
    """n classical RK4 steps of length h under held u and d (``d`` of length 0 for none), as rk4_step does.

    Each step is x + (h/6)(k1 + 2 k2 + 2 k3 + k4) with the stages at x + (0.5 h) k1,
    x + (0.5 h) k2 and x + h k3, every sum in the order numpy evaluates rk4_step's.
    """
    W = _workspace()
    k = np.empty((5, 20))          # k1 .. k4 and the stage point
    y = x.copy()
    for _ in range(n):
        _derivative(P, y, u, d, W, W[10], k[0])
        _rk4_rest(P, y, u, d, h, W, k)
    return y


@kernel(inline="always")
def _rk4_rest(P, y, u, d, h, W, k):
    """The RK4 step of y after its first stage k[0]: the stages at y + (0.5 h) k1, y + (0.5 h) k2, y + h k3, then
    y += (h/6)(k1 + 2 k2 + 2 k3 + k4), in place (k: rows k1 .. k4 and the stage point)."""
    tau, z = W[10], k[4]
    hh = 0.5 * h
    h6 = h / 6.0
    for i in range(20):
        z[i] = y[i] + hh * k[0, i]
    _derivative(P, z, u, d, W, tau, k[1])
    for i in range(20):
        z[i] = y[i] + hh * k[1, i]
    _derivative(P, z, u, d, W, tau, k[2])
    for i in range(20):
        z[i] = y[i] + h * k[2, i]
    _derivative(P, z, u, d, W, tau, k[3])
    for i in range(20):
        y[i] = y[i] + h6 * (((k[0, i] + 2.0 * k[1, i]) + 2.0 * k[2, i]) + k[3, i])


@kernel
def saturate(u, lo, hi):
    """min(max(u, lo), hi) elementwise (VehicleParams.saturate: NaN passes, as with numpy's maximum/minimum)."""
    out = np.empty(u.shape[0])
    saturate_into(u, lo, hi, out)
    return out


@kernel
def saturate_into(u, lo, hi, out):
    """:func:`saturate` written into ``out`` (the caller's array: cheaper for a caller in Python than a new result)."""
    for i in range(u.shape[0]):
        v = u[i]
        if v < lo[i]:
            v = lo[i]
        if v > hi[i]:
            v = hi[i]
        out[i] = v


@kernel
def saturate_finite_into(u, held, lo, hi, out):
    """:func:`saturate_into` of ``u`` if the sum of its values is finite (no NaN or infinity among them), else of
    ``held``: a command that is not a number keeps the one held."""
    total = 0.0
    for i in range(u.shape[0]):
        total += u[i]
    saturate_into(u if math.isfinite(total) else held, lo, hi, out)


# ---------------------------------------------------------------- the cable's tension
@kernel
def cable_tension(P, q, qd, qdd, ground_force):
    """(T, R d4) of :func:`dynamics.tether.cable_tension`, its expressions in its order (``ground_force`` of
    length 0 for none): T = m4 / l (|v_rel|^2 - (R d4) . xi_dd - g (R d4)_z) + (R d4) . F_ground / l."""
    T = np.empty(14)
    _trig(q, 10, T)
    return _cable_tension(P, T, qd, qdd, ground_force)


@kernel
def _cable_tension(P, T, qd, qdd, ground_force):
    """:func:`cable_tension` from the cosines and sines T of :func:`_trig`."""
    l = P[L]
    cf, sf, ct, st, cp, sp = T[0], T[1], T[2], T[3], T[4], T[5]
    c1, s1, c2, s2 = T[10], T[11], T[12], T[13]
    dx, dy, dz = -l * c1 * s2, l * s1, -l * c1 * c2
    fd, td, pd, w1, w2 = qd[3], qd[4], qd[5], qd[8], qd[9]
    ox, oy, oz = fd - st * pd, cf * td + sf * ct * pd, -sf * td + cf * ct * pd
    vx = oy * dz - oz * dy + l * (s1 * s2 * w1 - c1 * c2 * w2)
    vy = oz * dx - ox * dz + l * c1 * w1
    vz = ox * dy - oy * dx + l * (s1 * c2 * w1 + c1 * s2 * w2)
    rx = cp * ct * dx + (cp * st * sf - sp * cf) * dy + (cp * st * cf + sp * sf) * dz
    ry = sp * ct * dx + (sp * st * sf + cp * cf) * dy + (sp * st * cf - cp * sf) * dz
    rz = -st * dx + ct * sf * dy + ct * cf * dz
    t = P[M4] / l * (vx * vx + vy * vy + vz * vz - rx * qdd[0] - ry * qdd[1] - rz * qdd[2] - P[G] * rz)
    if ground_force.shape[0] == 3:
        t += (rx * ground_force[0] + ry * ground_force[1] + rz * ground_force[2]) / l
    return t, rx, ry, rz


@kernel
def taut_tension(P, x, u, d, ground_force):
    """The cable's (T, R d4) at x under u and d: q_dd of (2.65), then :func:`cable_tension`."""
    W = _workspace()
    qdd = np.empty(10)
    _taut_acceleration(P, x[:10], x[10:], u, d, W, W[10], qdd)
    return _cable_tension(P, W[9][4], x[10:], qdd, ground_force)


@kernel
def _same_values(a, b):
    """``a`` and ``b`` of one length, equal entry by entry with the same signs (so every sum with them is too)."""
    if a.shape[0] != b.shape[0]:
        return False
    for i in range(a.shape[0]):
        if not (a[i] == b[i] and math.copysign(1.0, a[i]) == math.copysign(1.0, b[i])):
            return False
    return True


@kernel
def taut_tension_and_rk4(P, x, u, lo, hi, d_tension, d, h, n, us, y, load, end):
    """u saturated (:func:`saturate`) into ``us`` (4), then :func:`rk4` of x into ``y`` (20) and :func:`taut_tension`
    at x under it and ``d_tension``, in one call: returns the tension and writes the load's world position into
    ``load`` (3), the log's cable columns at the step's start, away from the ground (no ground force). ``us``,
    ``y`` and ``load`` are the caller's new arrays (cheaper than the kernel's own results). An ``end`` of length 1
    gets the tension at the step's end, :func:`taut_tension` at y under ``us`` and ``d`` (the cable's check that it
    stays taut); of length 0, nothing.

    When ``d_tension`` is ``d`` in value, the tension takes the first stage's q_dd, the acceleration
    :func:`taut_tension` would compute again (the same call on the same inputs).
    """
    saturate_into(u, lo, hi, us)
    shared = _same_values(d_tension, d)
    t = rx = ry = rz = 0.0
    if not shared:
        t, rx, ry, rz = taut_tension(P, x, us, d_tension, np.empty(0))
    W = _workspace()
    k = np.empty((5, 20))
    y[:] = x
    for step in range(n):          # rk4's steps
        _derivative(P, y, us, d, W, W[10], k[0])
        if step == 0 and shared:   # W[9][4]: the cosines and sines at x, as taut_tension leaves them
            t, rx, ry, rz = _cable_tension(P, W[9][4], x[10:], k[0, 10:], np.empty(0))
        _rk4_rest(P, y, us, d, h, W, k)
    load[0], load[1], load[2] = x[0] + rx, x[1] + ry, x[2] + rz
    if end.shape[0] == 1:
        end[0] = taut_tension(P, y, us, d, np.empty(0))[0]
    return t


# ---------------------------------------------------------------- the slack cable with the ground
# The contact vector of :func:`contact_parameters`: per set of points (gear, load) k, c, k_t, c_t, mu_s, mu_k.
C_GEAR, C_LOAD = 0, 6
C_REACH, C_ON, C_DRAG = 12, 13, 14        # the gear's reach, 1.0 if the ground is there, the load's drag c
N_CONTACT = 15


def contact_parameters(params: VehicleParams, ground) -> np.ndarray:
    """The contact vector of the slack kernels from a :class:`dynamics.contact.GroundContact` (or None: no ground)."""
    a = np.zeros(N_CONTACT)
    if ground is not None:
        for base, pts in ((C_GEAR, ground.gear), (C_LOAD, ground.load)):
            a[base:base + 6] = pts.k, pts.c, pts.k_t, pts.c_t, pts.mu_s, pts.mu_k
        a[C_REACH] = ground.reach
        a[C_ON] = 1.0
    a[C_DRAG] = params.load_drag
    return a


@kernel(inline="always")
def _point_force(C, base, anchored, ax, ay, pz, vx, vy, vz, px, py):
    """ContactPoints.force: (hit, fx, fy, fn) of the penalty normal force and the anchor's capped friction.

    The same expressions in the same order; math.hypot is the C library's here (CPython's own
    algorithm may differ from it in the last bit, in about 0.2 % of the sliding cases).
    """
    pen = 0.0 - pz
    if pen <= 0.0:
        return False, 0.0, 0.0, 0.0
    fn = C[base] * pen - C[base + 1] * vz
    if fn < 0.0:
        fn = 0.0
    if not anchored:
        fx, fy = -C[base + 3] * vx, -C[base + 3] * vy
    else:
        fx = -C[base + 2] * (px - ax) - C[base + 3] * vx
        fy = -C[base + 2] * (py - ay) - C[base + 3] * vy
    norm = math.hypot(fx, fy)
    if norm > C[base + 4] * fn:
        scale = C[base + 5] * fn / norm
        fx, fy = fx * scale, fy * scale
    return True, fx, fy, fn


@kernel(inline="always")
def _gear_force(C, gear, anchor, q, qd, out):
    """GroundContact.gear_generalized_force into out[:6] (added); False when no gear point touches."""
    if q[2] - C[C_REACH] > 0.0:
        return False
    phi, th, psi = q[3], q[4], q[5]
    cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th), math.cos(psi), math.sin(psi)
    r00, r01, r02 = cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf
    r10, r11, r12 = sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf
    r20, r21, r22 = -st, ct * sf, ct * cf
    fd, td, pd = qd[3], qd[4], qd[5]
    wx, wy, wz = fd - st * pd, cf * td + sf * ct * pd, -sf * td + cf * ct * pd
    x, y, z, vx, vy, vz = q[0], q[1], q[2], qd[0], qd[1], qd[2]
    Fx = Fy = Fz = tx = ty = tz = 0.0
    hit = False
    for i in range(gear.shape[0]):
        rx, ry, rz = gear[i, 0], gear[i, 1], gear[i, 2]
        ux, uy, uz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx
        Px = x + r00 * rx + r01 * ry + r02 * rz
        Py = y + r10 * rx + r11 * ry + r12 * rz
        Pz = z + r20 * rx + r21 * ry + r22 * rz
        Vx = vx + r00 * ux + r01 * uy + r02 * uz
        Vy = vy + r10 * ux + r11 * uy + r12 * uz
        Vz = vz + r20 * ux + r21 * uy + r22 * uz
        touch, fx, fy, fz = _point_force(C, C_GEAR, anchor[i, 0] != 0.0, anchor[i, 1], anchor[i, 2], Pz, Vx, Vy, Vz,
                                         Px, Py)
        if not touch:
            continue
        hit = True
        Fx, Fy, Fz = Fx + fx, Fy + fy, Fz + fz
        bx = r00 * fx + r10 * fy + r20 * fz
        by = r01 * fx + r11 * fy + r21 * fz
        bz = r02 * fx + r12 * fy + r22 * fz
        tx, ty, tz = tx + ry * bz - rz * by, ty + rz * bx - rx * bz, tz + rx * by - ry * bx
    if not hit:
        return False
    sf1, cf1 = math.sin(q[3]), math.cos(q[3])
    st1, ct1 = math.sin(q[4]), math.cos(q[4])
    out[0] += Fx
    out[1] += Fy
    out[2] += Fz
    out[3] += tx
    out[4] += cf1 * ty - sf1 * tz
    out[5] += -st1 * tx + sf1 * ct1 * ty + cf1 * ct1 * tz
    return True


@kernel
def _slack_derivative(P, C, gear, anchor, y, u, d, W, tau, out):
    """out = y_dot (22) of the slack plant (Plant._slack_derivative): the 8-DOF vehicle under (B u + d) + contact,
    the load a point mass under gravity, the ground and drag."""
    T = W[9][4]
    _trig(y, 8, T)
    _generalized_input(P, T, u, tau)
    for i in range(8):
        tau[i] = tau[i] + d[i]
    touching = C[C_ON] != 0.0
    if touching:
        _gear_force(C, gear, anchor, y[:8], y[11:19], tau)
    for i in range(8):
        out[i] = y[11 + i]
        tau[i] = tau[i] - P[MU + i] * y[11 + i]
    for i in range(3):
        out[8 + i] = y[19 + i]
    _acceleration(P, T, y[11:19], tau, 8, W, out[11:19])
    ax, ay, az = 0.0, 0.0, -P[G]
    v0, v1, v2 = y[19], y[20], y[21]
    m4 = P[M4]
    if C[C_DRAG] > 0.0:
        k = C[C_DRAG] * math.sqrt(v0 * v0 + v1 * v1 + v2 * v2) / m4
        ax, ay, az = ax - k * v0, ay - k * v1, az - k * v2
    if touching:
        j = gear.shape[0]
        hit, fx, fy, fz = _point_force(C, C_LOAD, anchor[j, 0] != 0.0, anchor[j, 1], anchor[j, 2], y[10], v0, v1, v2,
                                       y[8], y[9])
        if hit:
            ax, ay, az = ax + fx / m4, ay + fy / m4, az + fz / m4
    out[19], out[20], out[21] = ax, ay, az


@kernel
def slack_derivative(P, C, gear, anchor, y, u, d):
    """y_dot = [q_dot_8, v4, q_dd_8, a4] of the slack cable's plant (22).

    ``gear`` holds the gear points in B (n x 3), ``anchor`` the rows [anchored, a_x, a_y] of the
    gear points then the load (n + 1), ``C`` the vector of :func:`contact_parameters`.
    """
    W = _workspace()
    out = np.empty(22)
    _slack_derivative(P, C, gear, anchor, y, u, d, W, W[10], out)
    return out


@kernel
def slack_rk4(P, C, gear, anchor, y, u, d, h):
    """One RK4 step of length h of the slack plant, the arithmetic of dynamics.integrate._rk4."""
    W = _workspace()
    tau = W[10]
    n = y.shape[0]
    k1, k2, k3, k4, z = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    hh = 0.5 * h
    _slack_derivative(P, C, gear, anchor, y, u, d, W, tau, k1)
    for i in range(n):
        z[i] = y[i] + hh * k1[i]
    _slack_derivative(P, C, gear, anchor, z, u, d, W, tau, k2)
    for i in range(n):
        z[i] = y[i] + hh * k2[i]
    _slack_derivative(P, C, gear, anchor, z, u, d, W, tau, k3)
    for i in range(n):
        z[i] = y[i] + h * k3[i]
    _slack_derivative(P, C, gear, anchor, z, u, d, W, tau, k4)
    h6 = h / 6.0
    out = np.empty(n)
    for i in range(n):
        out[i] = y[i] + h6 * (((k1[i] + 2.0 * k2[i]) + 2.0 * k3[i]) + k4[i])
    return out


@kernel
def cable_angles(q8, qd8, p4, v4, gamma2_last):
    """[gamma_1, gamma_2, gamma_1_dot, gamma_2_dot] of :func:`dynamics.tether.cable_angles`, written out.

    The direction n = d / |d| of d = R_IB^T (p4 - xi) in B, gamma_1 = asin(n_y),
    gamma_2 = atan2(-n_x, -n_z) unwrapped to ``gamma2_last``, and their rates from
    n_dot = (d_dot - n (n . d_dot)) / |d| with d_dot = R_IB^T (v4 - xi_dot) - omega x d (2.39).
    """
    cf, sf, ct, st = math.cos(q8[3]), math.sin(q8[3]), math.cos(q8[4]), math.sin(q8[4])
    cp, sp = math.cos(q8[5]), math.sin(q8[5])
    r00, r01, r02 = cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf
    r10, r11, r12 = sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf
    r20, r21, r22 = -st, ct * sf, ct * cf
    fd, td, pd = qd8[3], qd8[4], qd8[5]
    ox, oy, oz = fd - st * pd, cf * td + sf * ct * pd, -sf * td + cf * ct * pd
    ex, ey, ez = p4[0] - q8[0], p4[1] - q8[1], p4[2] - q8[2]
    dx, dy, dz = r00 * ex + r10 * ey + r20 * ez, r01 * ex + r11 * ey + r21 * ez, r02 * ex + r12 * ey + r22 * ez
    out = np.empty(4)
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    if dist < 1e-9:
        out[0], out[1], out[2], out[3] = 0.0, gamma2_last, 0.0, 0.0
        return out
    nx, ny, nz = dx / dist, dy / dist, dz / dist
    wx, wy, wz = v4[0] - qd8[0], v4[1] - qd8[1], v4[2] - qd8[2]
    ux = r00 * wx + r10 * wy + r20 * wz - (oy * dz - oz * dy)
    uy = r01 * wx + r11 * wy + r21 * wz - (oz * dx - ox * dz)
    uz = r02 * wx + r12 * wy + r22 * wz - (ox * dy - oy * dx)
    nu = nx * ux + ny * uy + nz * uz
    mx, my, mz = (ux - nx * nu) / dist, (uy - ny * nu) / dist, (uz - nz * nu) / dist
    g1 = math.asin(max(-1.0, min(1.0, ny)))
    g2 = math.atan2(-nx, -nz)
    g2 += 2.0 * math.pi * round((gamma2_last - g2) / (2.0 * math.pi))
    c1 = math.sqrt(max(1e-18, 1.0 - ny * ny))
    rho = max(1e-18, nx * nx + nz * nz)
    out[0], out[1], out[2], out[3] = g1, g2, my / c1, (nz * mx - nx * mz) / rho
    return out


@kernel
def rk4_tension(P, x, u, d, h):
    """(x1, T(x1)): one :func:`rk4` step and the cable's tension at its end under the same u and d, no ground force
    (the taut cable's substep in the air, :meth:`dynamics.integrate.Plant._taut_until_event`)."""
    x1 = rk4(P, x, u, d, h, 1)
    return x1, taut_tension(P, x1, u, d, np.empty(0))[0]

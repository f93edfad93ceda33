"""Linearisation of (2.66) and the integral-extended model of (3.32), (3.38); PBH test (3.3)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kinematics import PSI, X, Y, Z
from .model import TiltrotorModel

# Coordinates whose tracking error is integrated in (3.32): x, y, z, psi.
INTEGRATED_COORDINATES = (X, Y, Z, PSI)


@dataclass(frozen=True)
class LinearModel:
    """Delta x_dot = A Delta x + B_u Delta u + B_d d (3.38)."""

    A: np.ndarray
    B_u: np.ndarray
    B_d: np.ndarray

    @property
    def eigenvalues(self) -> np.ndarray:
        return np.linalg.eigvals(self.A)


def linearize(model: TiltrotorModel, x: np.ndarray, u: np.ndarray,
              d: np.ndarray | None = None) -> LinearModel:
    """Jacobians of F(x, u, d) (2.66) at any point (3.38).

    A = [[0, I], [dq_dd/dq, dq_dd/dq_d]], B_u = [0; M^-1 B(q)], B_d = [0; M^-1], from
    Pinocchio's analytic ABA derivatives plus the exact complex-step derivative of B(q) u.
    """
    q, qd = np.asarray(x[:10], float), np.asarray(x[10:], float)
    ddq_dq, ddq_dqd, minv = model.forward_dynamics_derivatives(q, qd, np.asarray(u, float), d)
    A = np.zeros((20, 20))
    A[:10, 10:] = np.eye(10)
    A[10:, :10] = ddq_dq
    A[10:, 10:] = ddq_dqd
    B_u = np.zeros((20, 4))
    B_u[10:] = minv @ model.input_matrix(q)
    B_d = np.zeros((20, 10))
    B_d[10:] = minv
    return LinearModel(A, B_u, B_d)


def extend_with_integrals(lin: LinearModel) -> LinearModel:
    """The 24-state model of (3.32): x = [q, q_dot, int dx, int dy, int dz, int dpsi].

    The integral states obey d/dt int(Delta q_i) = Delta q_i for i in x, y, z, psi.
    """
    n = lin.A.shape[0]
    k = len(INTEGRATED_COORDINATES)
    A = np.zeros((n + k, n + k))
    A[:n, :n] = lin.A
    for row, idx in enumerate(INTEGRATED_COORDINATES):
        A[n + row, idx] = 1.0
    B_u = np.vstack([lin.B_u, np.zeros((k, lin.B_u.shape[1]))])
    B_d = np.vstack([lin.B_d, np.zeros((k, lin.B_d.shape[1]))])
    return LinearModel(A, B_u, B_d)


def pbh_uncontrollable_modes(A: np.ndarray, B: np.ndarray, rtol: float = 1e-9) -> list[complex]:
    """Eigenvalues lambda of A where rank [lambda I - A, B] < n (PBH test, 3.3).

    The rank is decided from the smallest singular value relative to the largest,
    after scaling states and inputs to unit norm (the model is badly conditioned, 3.3.2).
    Repeated eigenvalues are tested once.
    """
    n = A.shape[0]
    # Diagonal balancing of the pair (A, B) keeps the rank decision scale-free.
    s = np.maximum(np.abs(A).max(axis=1), np.abs(B).max(axis=1))
    s = np.where(s > 0, s, 1.0)
    T = np.diag(1.0 / np.sqrt(s))
    Ab = T @ A @ np.linalg.inv(T)
    Bb = T @ B
    Bb = Bb / np.maximum(np.abs(Bb).max(axis=0, keepdims=True), 1e-300)
    bad: list[complex] = []
    seen: list[complex] = []
    for lam in np.linalg.eigvals(A):
        if any(abs(lam - s0) < 1e-9 * max(1.0, abs(lam)) for s0 in seen):
            continue
        seen.append(lam)
        sv = np.linalg.svd(np.hstack([lam * np.eye(n) - Ab, Bb]), compute_uv=False)
        if sv[-1] <= rtol * sv[0]:
            bad.append(complex(lam))
    return bad


def is_controllable(A: np.ndarray, B: np.ndarray, rtol: float = 1e-9) -> bool:
    """True when every eigenvalue passes the PBH rank test (3.3)."""
    return not pbh_uncontrollable_modes(A, B, rtol)


def held_subsystem(model: TiltrotorModel, q: np.ndarray, u: np.ndarray,
                   coordinates: tuple[int, ...]) -> np.ndarray:
    """Linearised dynamics of some coordinates while all others are held fixed at ``q``.

    With the other coordinates constrained (their velocities and accelerations
    zero) and q_dot = 0, the equations of ``coordinates`` c reduce to
    M_cc dq_dd = -(dG_c/dq_c - d(B u)_c/dq_c) dq - mu_c dq_dot, so
    A = [[0, I], [-M_cc^-1 K, -M_cc^-1 mu_c]]. For the load angles at hover this
    is the internal dynamics of (4.77)-(4.78), eigenvalues -0.2 +- 4.43j.
    """
    c = list(coordinates)
    k = len(c)
    q = np.asarray(q, float)
    M = model.mass_matrix(q)[np.ix_(c, c)]
    K = np.zeros((k, k))
    h = 1e-30
    for col, idx in enumerate(c):
        qc = q.astype(complex)
        qc[idx] += 1j * h
        K[:, col] = (model.generalized_input(qc, u).imag / h)[c]
    K -= model.gravity_derivative(q)[np.ix_(c, c)]
    mu = np.diag(np.array(model.params.mu)[c])
    Minv = np.linalg.inv(M)
    A = np.zeros((2 * k, 2 * k))
    A[:k, k:] = np.eye(k)
    A[k:, :k] = Minv @ K
    A[k:, k:] = -Minv @ mu
    return A

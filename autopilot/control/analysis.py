"""Closed-loop linear analysis of the cascade at hover (sections 4.3.1-4.3.3, eq. 4.81).

Both views linearise *through the controller code* (central differences of
:func:`autopilot.control.cascade.cascade_step`), so what is analysed is what flies:

- :func:`continuous_closed_loop`: the law as if it ran continuously (the
  thesis's "numerical perturbation method", 4.81); the thrust memory is then the
  current thrust, an algebraic loop solved exactly in the linearisation.
- :func:`discrete_closed_loop`: the exact sampled-data loop at a rate, plant
  discretised with a zero-order hold, controller state = integrators and the
  thrust memory. Poles are reported in the s-plane as s = ln(z) / T.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.linalg import expm

from dynamics.equilibrium import Equilibrium, hover_equilibrium
from dynamics.linearize import linearize
from dynamics.model import TiltrotorModel

from .cascade import CascadeState, RefPoint, cascade_step
from .gains import GainSet

# Integrators each mode uses, in CascadeState field names.
INTEGRATORS = {"nlpt": ("z", "psi", "x", "y"), "nlls": ("z", "psi", "x", "y", "load_x", "load_y"),
               "pendulum": ("z", "psi", "d_x", "d_y"), "nlsd": ("z", "psi", "x", "y")}


@dataclass(frozen=True)
class ClosedLoopPoles:
    """Closed-loop poles in the s-plane, sorted by real part (fastest first)."""

    poles: np.ndarray
    rate_hz: float | None

    @property
    def damping(self) -> np.ndarray:
        """Damping ratio of each pole, zeta = -Re(s) / |s| (1 for real stable poles)."""
        mag = np.abs(self.poles)
        return np.where(mag > 1e-12, -self.poles.real / np.maximum(mag, 1e-300), 1.0)

    @property
    def structural(self) -> int:
        """Poles at the origin from redundant integrators (|s| < 1e-6).

        NLLS integrates the load velocity d_dot, whose integral is the state d
        itself, so (int d_dot - d) is a conserved quantity: one pole at exactly 0
        per axis that no feedback can move or excite.
        """
        return int(np.sum(np.abs(self.poles) < 1e-6))

    @property
    def stable(self) -> bool:
        """All poles away from the origin strictly in the left half plane."""
        mask = np.abs(self.poles) >= 1e-6
        return bool(np.all(self.poles[mask].real < 0))

    def min_damping(self, ignore_below: float = 1e-6) -> float:
        """Smallest damping ratio over poles with |s| above ``ignore_below`` (pure integrators aside)."""
        mask = np.abs(self.poles) > ignore_below
        return float(self.damping[mask].min()) if mask.any() else 1.0


def pendulum_equilibrium(model: TiltrotorModel, psi: float = 0.0) -> Equilibrium:
    """Hover with the load balanced upright above the vehicle (gamma_1 near pi, section 4.3.4)."""
    return hover_equilibrium(model, psi, inverted=True)


def _reference(eq: Equilibrium) -> RefPoint:
    return RefPoint(pos=eq.q[:3].copy(), psi=float(eq.q[5]))


def _state_vector(cs: CascadeState, names) -> np.ndarray:
    return np.array([getattr(cs, n) for n in names] + list(cs.thrust))


def _with_vector(cs: CascadeState, names, v: np.ndarray) -> CascadeState:
    new = replace(cs, thrust=np.array(v[len(names):len(names) + 2]))
    for n, val in zip(names, v[:len(names)]):
        setattr(new, n, float(val))
    return new


def _controller_jacobians(model, gains, mode, eq, dt, h=1e-7):
    """Central-difference Jacobians of (u, s_next) with respect to (x, s) at the equilibrium."""
    names = INTEGRATORS[mode]
    ref = _reference(eq)
    s0 = CascadeState(mode=mode, thrust=eq.u[:2].copy())
    v0 = _state_vector(s0, names)
    x0 = eq.x.copy()

    def f(x, v):
        out = cascade_step(x, ref, model, gains, _with_vector(s0, names, v), dt, mode)
        return out.u, _state_vector(out.state, names)

    nx, ns = 20, len(v0)
    Ux, Us = np.zeros((4, nx)), np.zeros((4, ns))
    Sx, Ss = np.zeros((ns, nx)), np.zeros((ns, ns))
    for i in range(nx):
        e = np.zeros(nx)
        e[i] = h
        (up, sp), (um, sm) = f(x0 + e, v0), f(x0 - e, v0)
        Ux[:, i], Sx[:, i] = (up - um) / (2 * h), (sp - sm) / (2 * h)
    for i in range(ns):
        e = np.zeros(ns)
        e[i] = h
        (up, sp), (um, sm) = f(x0, v0 + e), f(x0, v0 - e)
        Us[:, i], Ss[:, i] = (up - um) / (2 * h), (sp - sm) / (2 * h)
    return Ux, Us, Sx, Ss, len(names)


def zoh_plant(model: TiltrotorModel, eq: Equilibrium, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation (Phi, Gamma) of the plant linearised at ``eq``."""
    dt = 1.0 / rate_hz
    lin = linearize(model, eq.x, eq.u)
    n = 20
    aug = np.zeros((n + 4, n + 4))
    aug[:n, :n] = lin.A * dt
    aug[:n, n:] = lin.B_u * dt
    E = expm(aug)
    return E[:n, :n], E[:n, n:]


def discrete_closed_loop_matrix(model: TiltrotorModel, gains: GainSet, mode: str, rate_hz: float,
                                eq: Equilibrium, plant: tuple[np.ndarray, np.ndarray] | None = None
                                ) -> np.ndarray:
    """The sampled-data closed-loop transition matrix on [x, integrators, thrust memory]."""
    Phi, Gam = plant if plant is not None else zoh_plant(model, eq, rate_hz)
    Ux, Us, Sx, Ss, _ = _controller_jacobians(model, gains, mode, eq, 1.0 / rate_hz)
    return np.block([[Phi + Gam @ Ux, Gam @ Us], [Sx, Ss]])


def discrete_closed_loop(model: TiltrotorModel, gains: GainSet, mode: str, rate_hz: float,
                         eq: Equilibrium | None = None,
                         plant: tuple[np.ndarray, np.ndarray] | None = None) -> ClosedLoopPoles:
    """Exact zero-order-hold closed-loop poles of the cascade at hover, at ``rate_hz``."""
    eq = eq or (pendulum_equilibrium(model) if mode == "pendulum" else hover_equilibrium(model))
    J = discrete_closed_loop_matrix(model, gains, mode, rate_hz, eq, plant)
    z = np.linalg.eigvals(J)
    s = np.log(z.astype(complex)) * rate_hz
    return ClosedLoopPoles(np.array(sorted(s, key=lambda c: (c.real, c.imag))), rate_hz)


def load_participation(J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues of J and, for each, the participation of the load states (gamma, gamma_dot).

    Participation factors p_ik = |v_ik w_ik| (right and left eigenvectors) are
    scale-free; a mode whose load share exceeds 0.5 is a load-swing mode.
    """
    z, V = np.linalg.eig(J)
    W = np.linalg.inv(V)
    P = np.abs(V * W.T)
    P = P / P.sum(axis=0, keepdims=True)
    return z, P[[8, 9, 18, 19], :].sum(axis=0)


def continuous_closed_loop(model: TiltrotorModel, gains: GainSet, mode: str,
                           eq: Equilibrium | None = None) -> ClosedLoopPoles:
    """Closed-loop poles of the cascade run continuously (the thesis's check, 4.81)."""
    eq = eq or (pendulum_equilibrium(model) if mode == "pendulum" else hover_equilibrium(model))
    dt = 1e-3  # only scales the integrator update, divided out below
    lin = linearize(model, eq.x, eq.u)
    Ux, Us, Sx, Ss, k = _controller_jacobians(model, gains, mode, eq, dt)
    # thrust memory = current thrust: du = Ux dx + Ui di + Uf du[:2]
    Uf = Us[:, k:]
    Ui = Us[:, :k]
    P = np.zeros((2, 4))
    P[0, 0] = P[1, 1] = 1.0
    L = np.linalg.inv(np.eye(4) - Uf @ P)
    Kx, Ki = L @ Ux, L @ Ui
    # integrator rates: (s_next - s) / dt, with the thrust-memory path folded in
    Rx = Sx[:k] / dt + (Ss[:k, k:] / dt) @ P @ Kx
    Ri = (Ss[:k, :k] - np.eye(k)) / dt + (Ss[:k, k:] / dt) @ P @ Ki
    A = np.block([[lin.A + lin.B_u @ Kx, lin.B_u @ Ki], [Rx, Ri]])
    s = np.linalg.eigvals(A)
    return ClosedLoopPoles(np.array(sorted(s, key=lambda c: (c.real, c.imag))), None)

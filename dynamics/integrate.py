"""Fixed-step RK4 integration of (2.66) under a held input (zero-order hold)."""

from __future__ import annotations

import math

import numpy as np

from .model import TiltrotorModel
from .state import State


def rk4_step(model: TiltrotorModel, x: np.ndarray, u: np.ndarray, h: float,
             d: np.ndarray | None = None) -> np.ndarray:
    """One classical Runge-Kutta step of length ``h`` for x_dot = F(x, u, d) (2.66)."""
    f = model.state_derivative
    k1 = f(x, u, d)
    k2 = f(x + 0.5 * h * k1, u, d)
    k3 = f(x + 0.5 * h * k2, u, d)
    k4 = f(x + h * k3, u, d)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def advance(model: TiltrotorModel, x: np.ndarray, u: np.ndarray, dt: float, substep: float,
            d: np.ndarray | None = None) -> np.ndarray:
    """Advance the state by ``dt`` holding ``u`` and ``d``, in equal RK4 substeps of at most ``substep``.

    The number of substeps is ``ceil(dt / substep)`` (one substep when ``substep >= dt``),
    so a control period is always covered exactly.
    """
    if dt <= 0:
        raise ValueError(f"dt must be positive, got {dt}")
    if substep <= 0:
        raise ValueError(f"substep must be positive, got {substep}")
    n = max(1, math.ceil(dt / substep - 1e-9))
    h = dt / n
    for _ in range(n):
        x = rk4_step(model, x, u, h, d)
    return x


class Plant:
    """The integrated vehicle: one :meth:`update` advances time under a held input.

    Inputs are saturated to the actuator limits of section 2.6 before they act,
    as on the real vehicle (instantaneous actuators with saturation).

    Parameters
    ----------
    model : TiltrotorModel
        Dynamics with the true (possibly perturbed) parameters.
    state : State
        Initial state.
    substep : float
        RK4 substep in seconds (default 0.01 s: one step per 100 Hz control period).
    """

    def __init__(self, model: TiltrotorModel, state: State, substep: float = 0.01):
        if substep <= 0:
            raise ValueError(f"substep must be positive, got {substep}")
        self.model = model
        self.state = state.copy()
        self.substep = float(substep)
        self.time = 0.0
        self._steps = 0
        self.last_input = np.zeros(4)

    def update(self, u: np.ndarray, dt: float, d: np.ndarray | None = None) -> State:
        """Apply ``u`` (saturated) and the generalized disturbance ``d`` for ``dt`` seconds."""
        u_applied = self.model.params.saturate(np.asarray(u, dtype=float))
        self.last_input = u_applied
        self.state = State(advance(self.model, self.state.x, u_applied, dt, self.substep, d))
        self._steps += 1
        self.time += dt
        return self.state

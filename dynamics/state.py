"""Typed vehicle state x = [q, q_dot] (2.63) with named views."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .kinematics import COORDINATE_NAMES

#: x's position xi and velocity xi_dot (world ENU, m and m/s), as slice objects made once (a hot path's views).
POSITION, VELOCITY = slice(0, 3), slice(10, 13)


@dataclass
class State:
    """Generalized coordinates and velocities, q and q_dot of (2.2), (2.63).

    The arrays are views into one 20-vector (``x``), so the integrator can work
    on flat arrays while callers read ``state.position`` or ``state.gamma``.
    A :class:`dynamics.integrate.Plant` step gives the plant a new State and
    never writes into the old one's ``x``: the SITL's log rows and sensor
    frames hold it without a copy.
    """

    x: np.ndarray = field(default_factory=lambda: np.zeros(20))

    def __post_init__(self):
        self.x = np.array(self.x, dtype=float).reshape(20)

    @classmethod
    def adopt(cls, x: np.ndarray) -> "State":
        """A State around ``x`` itself, not a copy (``x``: a fresh float 20-vector nobody else writes)."""
        s = object.__new__(cls)
        s.x = x
        return s

    @classmethod
    def from_q(cls, q, qd=None) -> "State":
        x = np.zeros(20)
        x[:10] = q
        if qd is not None:
            x[10:] = qd
        return cls(x)

    @property
    def q(self) -> np.ndarray:
        return self.x[:10]

    @property
    def qd(self) -> np.ndarray:
        return self.x[10:]

    @property
    def position(self) -> np.ndarray:
        """xi = [x, y, z] in the world frame (ENU), m."""
        return self.x[POSITION]

    @property
    def velocity(self) -> np.ndarray:
        return self.x[VELOCITY]

    @property
    def eta(self) -> np.ndarray:
        """[phi, theta, psi] roll-pitch-yaw (rad)."""
        return self.x[3:6]

    @property
    def eta_dot(self) -> np.ndarray:
        return self.x[13:16]

    @property
    def alpha(self) -> np.ndarray:
        """[alpha_R, alpha_L] rotor tilt angles (rad)."""
        return self.x[6:8]

    @property
    def alpha_dot(self) -> np.ndarray:
        return self.x[16:18]

    @property
    def gamma(self) -> np.ndarray:
        """[gamma_1, gamma_2] load angles relative to the body (rad)."""
        return self.x[8:10]

    @property
    def gamma_dot(self) -> np.ndarray:
        return self.x[18:20]

    def copy(self) -> "State":
        return State(self.x.copy())

    def as_dict(self) -> dict[str, float]:
        """{name: value} for q and q_dot (``x_dot``, ``phi_dot`` ...), for logs."""
        out = {n: float(v) for n, v in zip(COORDINATE_NAMES, self.x[:10])}
        out.update({f"{n}_dot": float(v) for n, v in zip(COORDINATE_NAMES, self.x[10:])})
        return out

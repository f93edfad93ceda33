"""A hover-and-track law to copy: state feedback around the hover trim, in the heading frame.

Fly it with ``tiltrotor sim square --controller examples/hover_track.py:HoverTrack``
(docs/controllers.md walks through it). It follows the control-law protocol of
:mod:`autopilot.control.law`: a ``name``, ``reset`` and ``step``, built as
``HoverTrack(model)`` on the nominal model.

The law
-------
At the hover trim (q_R, u_R) of (3.36)-(3.37) the plant linearises to
dx_dot = A dx + B du (3.38). Held for one control period dt (zero-order hold) it is
dx+ = A_d dx + B_d du with [[A_d, B_d], [0, I]] = exp([[A, B], [0, 0]] dt); the LQR
gain K of the discrete Riccati equation (weights ``Q``, ``R`` below) stabilises it at
the rate the law is flown (designed for ``DESIGN_RATE_HZ``, redesigned for another dt), and

    u = u_R + B_R^+ M_R R_psi^T a_ref  -  K e,     e = [q - q_ref, q_dot - q_dot_ref]   (1)

- gravity compensation: u_R is the input that holds the vehicle (and its hanging
  load) at rest, so at the trim u = u_R exactly;
- feed-forward: the reference acceleration a_ref (ENU) through the hover model,
  B_R^+ M_R a_ref with B^+ the left pseudo-inverse of (3.41);
- attitude via the tilt angles: K moves theta, psi through the rotor tilts
  alpha_R, alpha_L and z, phi through the thrusts, as the linearisation dictates;
- heading frame: the dynamics (2.66) do not change when the world turns about z,
  so one gain designed at psi = 0 serves every heading once the horizontal errors
  and a_ref are rotated by -psi_ref (R_psi), and the yaw error is wrapped.

q_ref is q_R with the reference position and yaw (the load hangs plumb),
q_dot_ref carries the reference velocity and yaw rate.

Bumpless entry: on a switch ``reset`` stores the gap between the command applied
last and (1) and lets it decay with time constant ``TRANSFER_TAU``, so the first
command equals the applied one. There is no integral action: a mass error leaves
a height offset (add the integrated errors as states, as the thesis's 3.32 does,
to remove it).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm, solve_discrete_are

from dynamics.equilibrium import hover_equilibrium
from dynamics.kinematics import wrap_angle
from dynamics.linearize import linearize
from dynamics.model import TiltrotorModel

# LQR weights on e = [x, y, z, phi, theta, psi, alpha_R, alpha_L, gamma_1, gamma_2, and their rates]
Q_DIAG = (10.0, 10.0, 40.0, 1.0, 1.0, 10.0, 0.1, 0.1, 1.0, 1.0,
          4.0, 4.0, 8.0, 0.1, 0.1, 1.0, 0.01, 0.01, 0.1, 0.1)
R_DIAG = (0.1, 0.1, 10.0, 10.0)    # on [f_R (N), f_L (N), tau_aR (N m), tau_aL (N m)]
TRANSFER_TAU = 0.5                 # s, decay of the bumpless-transfer offset
DESIGN_RATE_HZ = 100.0             # Hz, the control rate of params/controllers.yaml


class HoverTrack:
    """LQR state feedback around hover with acceleration feed-forward, equation (1) of the module.

    Parameters
    ----------
    model : TiltrotorModel
        The nominal model (the autopilot's, never the plant's true one).
    """

    name = "hover_track"

    def __init__(self, model: TiltrotorModel):
        eq = hover_equilibrium(model)
        self.q_R, self.u_R = eq.q.copy(), eq.u.copy()
        lin = linearize(model, eq.x, eq.u)
        self.A, self.B = lin.A, lin.B_u
        self.dt = 1.0 / DESIGN_RATE_HZ
        self.K = self.gain(self.dt)
        B_R = model.input_matrix(self.q_R)
        self.ff = np.linalg.solve(B_R.T @ B_R, B_R.T @ model.mass_matrix(self.q_R)[:, :3])   # B^+ M, (3.41)
        self.offset = np.zeros(4)
        self.t_since = 0.0

    def gain(self, dt: float) -> np.ndarray:
        """Discrete LQR gain for period ``dt``: K = (R + B_d' P B_d)^-1 B_d' P A_d."""
        n, m = self.B.shape
        blk = expm(np.block([[self.A, self.B], [np.zeros((m, n + m))]]) * dt)
        A_d, B_d = blk[:n, :n], blk[:n, n:]
        Q, R = np.diag(Q_DIAG) * dt, np.diag(R_DIAG) * dt
        P = solve_discrete_are(A_d, B_d, Q, R)
        return np.linalg.solve(R + B_d.T @ P @ B_d, B_d.T @ P @ A_d)

    def _law(self, x: np.ndarray, ref) -> np.ndarray:
        """Equation (1) without the transfer offset."""
        c, s = math.cos(ref.psi), math.sin(ref.psi)
        to_heading = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])      # R_psi^T
        e = np.empty(20)
        e[0:3] = to_heading @ (x[0:3] - ref.pos)
        e[3:5] = x[3:5] - self.q_R[3:5]
        e[5] = wrap_angle(x[5] - ref.psi)
        e[6:10] = x[6:10] - self.q_R[6:10]
        e[10:13] = to_heading @ (x[10:13] - ref.vel)
        e[13:20] = x[13:20]
        e[15] -= ref.psi_dot
        return self.u_R + self.ff @ (to_heading @ np.asarray(ref.acc, float)) - self.K @ e

    def reset(self, estimate: np.ndarray, reference, u_applied: np.ndarray | None) -> None:
        """Start with no offset (None) or keep the first command equal to ``u_applied``."""
        self.t_since = 0.0
        self.offset = np.zeros(4) if u_applied is None else np.asarray(u_applied, float) - self._law(estimate,
                                                                                                      reference)

    def step(self, estimate: np.ndarray, reference, model: TiltrotorModel, dt: float) -> np.ndarray:
        """u of (1) plus the decaying transfer offset, saturated to the model's limits."""
        if dt != self.dt:
            self.dt, self.K = dt, self.gain(dt)
        u = self._law(estimate, reference) + self.offset * math.exp(-self.t_since / TRANSFER_TAU)
        self.t_since += dt
        return model.params.saturate(u)

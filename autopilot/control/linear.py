"""The chapter-3 linear laws (D-stable, D-stable H-infinity) as controllers.

u = K dx + u_R (section 3.4) on the 24-state error of (3.32): dx = [q - q_ref,
q_dot - q_dot_ref, int dx, int dy, int dz, int dpsi], with the feed-forward u_R of
(3.41) at the hover configuration q_R and the reference's velocity and
acceleration. Gains come from the stored, fingerprinted design files of
``tiltrotor design`` (:mod:`autopilot.control.linear_gains`). Integrators are
frozen while an actuator saturates (conditional integration: the anti-windup);
switching into a linear mode sets them so the first command equals the last one
(bumpless, least squares over the four integral gains). About a reference at yaw
psi_ref the law is the design turned by psi_ref: the x, y components of the errors
and of the feed-forward's rates are taken in that heading frame
(:meth:`LinearController._parts`), so the linear modes follow a path that turns.

The unsaturated command of each step is kept (``last_raw``) with its running
extremes (``raw_min``, ``raw_max``): the input peaks the linear law asks for,
e.g. the negative thrust the thesis-region gains command from a 20 cm offset
(docs/linear_results.md).

A sampled-loop design (``tiltrotor design --discrete``) was made for the command u_k =
K [x_k; i_k] followed by i_{k+1} = i_k + T e_k, which is what :meth:`LinearController.step`
does; flown at a period other than its design rate's it is no longer the designed loop,
and the first such step warns once (RuntimeWarning naming the file and both rates).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from dynamics.equilibrium import hover_equilibrium
from dynamics.kinematics import wrap_angle
from dynamics.model import TiltrotorModel

from .lmi import linear_feedforward
from .linear_gains import load_gains

LINEAR_MODES = ("dstable", "hinf")


def _heading_frame(v, c: float, s: float) -> np.ndarray:
    """A world ENU 3-vector in the frame turned by psi about the vertical (c = cos psi, s = sin psi)."""
    return np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]])


class LinearController:
    """State feedback with integral action and feed-forward (3.41).

    Parameters
    ----------
    model : TiltrotorModel
        Nominal model (its parameters must match the gain file's fingerprint).
    kind : {"dstable", "hinf"}
    gains_path : str, optional
        Gain file (default ``params/gains_<kind>.yaml``).
    """

    def __init__(self, model: TiltrotorModel, kind: str, gains_path: str | None = None):
        if kind not in LINEAR_MODES:
            raise ValueError(f"unknown linear mode {kind!r} (known: {', '.join(LINEAR_MODES)})")
        self.model = model
        self.kind = kind
        self.gains = load_gains(gains_path, model.params, kind=kind)
        self.K = np.asarray(self.gains.K, float)
        self.q_R = hover_equilibrium(model).q.copy()
        self.integ = np.zeros(4)
        self.last_u = hover_equilibrium(model).u.copy()
        self.last_raw = self.last_u.copy()
        self.raw_min = np.full(4, np.inf)
        self.raw_max = np.full(4, -np.inf)
        self._rate_checked = False

    @property
    def mode(self) -> str:
        return self.kind

    def _parts(self, x: np.ndarray, ref):
        """(u_R, dx, err): the feed-forward (3.41), the 24-state error in the reference's heading frame and
        the world-frame tracking error the integrators accumulate.

        The gain was designed at the hover with psi = 0. The model is the same under any rotation about
        the vertical, so the linearisation at the reference's hover point, yaw psi_ref, is the design
        rotated by psi_ref: the world x, y components of the position, velocity and integrated errors,
        and of the reference's velocity and acceleration in u_R, are taken in the frame turned by
        psi_ref (at psi_ref = 0, the identity: the thesis's law). The yaw error is wrapped to [-pi, pi).
        """
        c, s = math.cos(ref.psi), math.sin(ref.psi)
        q_ref = self.q_R.copy()
        q_ref[0:3] = ref.pos
        q_ref[5] = ref.psi
        qd_ref = np.zeros(10)
        qd_ref[0:3] = _heading_frame(ref.vel, c, s)
        qd_ref[5] = ref.psi_dot
        qdd_ref = np.zeros(10)
        qdd_ref[0:3] = _heading_frame(ref.acc, c, s)
        qdd_ref[5] = ref.psi_ddot
        u_R = linear_feedforward(self.model, q_ref, qd_ref, qdd_ref, q_R=self.q_R)
        err = np.array([x[0] - ref.pos[0], x[1] - ref.pos[1], x[2] - ref.pos[2],
                        wrap_angle(x[5] - ref.psi)])
        dx = np.empty(24)
        dx[0:10] = x[0:10] - q_ref
        dx[0:3] = _heading_frame(err[:3], c, s)
        dx[5] = err[3]
        dx[10:20] = x[10:20]
        dx[10:13] = _heading_frame(x[10:13] - ref.vel, c, s)
        dx[15] = x[15] - ref.psi_dot
        dx[20:24] = self.integ
        dx[20:23] = _heading_frame(self.integ[:3], c, s)
        return u_R, dx, err

    def bumpless_from(self, u_prev: np.ndarray, x: np.ndarray, ref) -> None:
        """Set the integral states so that the next command equals ``u_prev``."""
        self.integ = np.zeros(4)
        u_R, dx, _ = self._parts(x, ref)
        u0 = self.K @ dx + u_R
        KI = self.K[:, 20:24]
        i_heading = np.linalg.lstsq(KI, np.asarray(u_prev, float) - u0, rcond=None)[0]
        self.integ = np.concatenate([_heading_frame(i_heading[:3], math.cos(ref.psi), -math.sin(ref.psi)),
                                     i_heading[3:]])     # back to world axes

    def _check_rate(self, dt: float) -> None:
        self._rate_checked = True
        g = self.gains
        if g.discrete and abs(dt * g.rate_hz - 1.0) > 1e-6:
            warnings.warn(f"{g.source}: sampled-loop {self.kind} gains designed for {g.rate_hz:g} Hz flown at "
                          f"{1.0 / dt:g} Hz; redesign with `tiltrotor design {self.kind} --discrete --rate "
                          f"{1.0 / dt:g}`", RuntimeWarning, stacklevel=3)

    def step(self, x: np.ndarray, ref, dt: float, mode: str | None = None) -> np.ndarray:
        if not self._rate_checked:
            self._check_rate(dt)
        u_R, dx, err = self._parts(x, ref)
        raw = self.K @ dx + u_R
        u = self.model.params.saturate(raw)
        if np.all(u == raw):
            self.integ = self.integ + err * dt
        self.last_raw = raw
        if np.all(np.isfinite(raw)):
            self.raw_min = np.minimum(self.raw_min, raw)
            self.raw_max = np.maximum(self.raw_max, raw)
        self.last_u = u
        return u

"""Actuator dynamics of the plant: rotor thrust lag with a slew limit, tilt-servo torque-speed line.

The thesis's actuators are ideal (section 2.6): the thrusts f_R, f_L and the
servo torques tau_aR, tau_aL of (2.60) act as commanded, within their limits.
A real vehicle's are not, and the SITL models two effects (parameters of
``params/vehicle.yaml``; 0 switches each off):

- **Rotor thrust**: first-order lag ``f' = (f_cmd - f) / tau`` (``rotor_time_constant``)
  whose rate is capped at ``|f'| <= S`` (``thrust_slew_rate``), per rotor. With
  ``tau = 0`` and ``S > 0`` the thrust is a pure ramp towards the command.
- **Tilt servo**: a DC-motor torque-speed line. The torque available in the
  direction of motion falls linearly from ``servo_torque_max`` at rest to 0 at
  the no-load speed ``w0`` (``servo_speed_max``); against the motion the full
  ``servo_torque_max`` is available. A command inside that envelope acts
  unchanged, so slow motions are the thesis's torque-controlled servo, and
  ``|alpha_dot|`` cannot pass ``w0``. ArduPilot's SITL rate-limits tilt servos to
  0.24 s per 60 deg (``servo_rate`` of ``libraries/SITL/SIM_Motor.h``), i.e.
  w0 = 4.36 rad/s, the figure of ``params/presets/realistic.yaml``.

The plant integrates (2.65) with RK4 under an input held over each substep;
:meth:`ActuatorDynamics.substep` returns the value to hold:

- Rotors: the **mean of the exact response** over the substep (the piecewise
  closed form: slew-limited ramp, then the exponential), so the thrust impulse
  of each substep is exact, and the rotor state at the substep's end is the
  exact one (no discretisation error accumulates in the lag).
- Servos: the torque that takes the tilt DOF's own inertia ``J = I_yy`` of the
  rotor group (Table 2.1; the group's CoM lies on its tilt axis, so ``J`` is
  M(q)[6, 6] of (2.44)) from its current rate to the **exact end rate** of the
  torque-speed line over the substep. ``J w0 / tau_max`` is 0.3 ms for the
  thesis's vehicle, far below the 10 ms substep, so evaluating the line at the
  start of the substep would overshoot w0 many times over; the exact hold does
  not overshoot it at all on a 1-DOF inertia. In the coupled model the rotor's
  reaction on the body makes the tilt DOF's effective inertia ~1 % smaller
  than J, so w0 can be passed by ~1 % of one substep's change.
"""

from __future__ import annotations

import math

import numpy as np

from .params import VehicleParams


class ActuatorDynamics:
    """Rotor lag with slew limit and servo torque-speed line, advanced one RK4 substep at a time.

    Parameters
    ----------
    params : VehicleParams
        ``rotor_time_constant`` (s), ``thrust_slew_rate`` (N/s), ``servo_speed_max``
        (rad/s; each 0 = ideal), ``servo_torque_max`` (N m) and the tilt inertias
        ``I2[1]``, ``I3[1]`` (kg m^2).

    Notes
    -----
    The rotor state starts at zero thrust (rotors stopped); the plant calls
    :meth:`reset` at spawn (hover trim in the air, idle on the ground).
    """

    __slots__ = ("_tau", "_slew", "_w0", "_tmax", "_j", "_fr", "_fl", "_rotor", "_servo")

    def __init__(self, params: VehicleParams):
        self._tau = float(params.rotor_time_constant)
        self._slew = float(params.thrust_slew_rate)
        self._w0 = float(params.servo_speed_max)
        self._tmax = float(params.servo_torque_max)
        self._j = (float(params.I2[1]), float(params.I3[1]))
        self._rotor = self._tau > 0.0 or self._slew > 0.0
        self._servo = self._w0 > 0.0
        self._fr = self._fl = 0.0

    @property
    def ideal(self) -> bool:
        """True when all three keys are 0: the thesis's ideal actuators (the plant skips this model)."""
        return not (self._rotor or self._servo)

    @property
    def thrust(self) -> np.ndarray:
        """Current rotor thrust state [f_R, f_L] (N)."""
        return np.array((self._fr, self._fl))

    def reset(self, u) -> None:
        """Set the rotor thrust state to ``u[0], u[1]`` (e.g. the hover trim at an airborne spawn)."""
        self._fr, self._fl = float(u[0]), float(u[1])

    def substep(self, u_cmd, h: float, alpha_dot) -> np.ndarray:
        """The input to hold over the next RK4 substep of length ``h``; advances the rotor state by ``h``.

        Parameters
        ----------
        u_cmd : array_like, shape (4,)
            Commanded (saturated) input [f_R, f_L, tau_aR, tau_aL] of (2.60).
        h : float
            Substep length (s), > 0.
        alpha_dot : array_like, shape (2,)
            Tilt rates [alpha_R_dot, alpha_L_dot] (rad/s) at the start of the substep.

        Returns
        -------
        ndarray, shape (4,)
            Mean rotor thrusts over the substep (exact response of the lag and
            slew limit) and the servo torques of the exact torque-speed line;
            ``u_cmd``'s values unchanged for an ideal actuator.
        """
        out = np.array(u_cmd, dtype=float)
        if self._rotor:
            out[0], self._fr = self._lag(self._fr, float(out[0]), h)
            out[1], self._fl = self._lag(self._fl, float(out[1]), h)
        elif self._servo:                      # ideal rotors: the state follows the command
            self._fr, self._fl = float(out[0]), float(out[1])
        if self._servo:
            out[2] = self._line(float(out[2]), float(alpha_dot[0]), h, self._j[0])
            out[3] = self._line(float(out[3]), float(alpha_dot[1]), h, self._j[1])
        return out

    # ------------------------------------------------------------------ rotor
    def _lag(self, f0: float, c: float, h: float) -> tuple[float, float]:
        """(mean over h, value at h) of f' = clip((c - f) / tau, -S, S) from f(0) = f0, in closed form."""
        tau, slew = self._tau, self._slew
        d = c - f0
        if d == 0.0:                           # at rest on the command (hover trim): exactly the command
            return c, c
        ad = abs(d)
        s = 1.0 if d >= 0.0 else -1.0
        # ramp phase while |c - f| > S tau (the lag's rate would exceed S); S = 0: no ramp
        if slew > 0.0 and ad > slew * tau:
            t1 = (ad - slew * tau) / slew
            if t1 >= h:
                return f0 + s * slew * h * 0.5, f0 + s * slew * h
            f1 = c - s * slew * tau
            area = 0.5 * t1 * (f0 + f1)
        else:
            t1, f1, area = 0.0, f0, 0.0
        r = h - t1
        if tau > 0.0:                          # exponential phase from f1 over r
            e = math.exp(-r / tau)
            end = c + (f1 - c) * e
            area += c * r + (f1 - c) * tau * (1.0 - e)
        else:
            end = c
            area += c * r
        return area / h, end

    # ------------------------------------------------------------------ servo
    def _line(self, tc: float, w: float, h: float, j: float) -> float:
        """Held torque giving inertia ``j`` the exact end rate of the torque-speed line over ``h``."""
        if tc == 0.0:
            return 0.0
        tmax, w0 = self._tmax, self._w0
        s = 1.0 if tc > 0.0 else -1.0
        c = min(abs(tc), tmax)
        v = s * w                              # rate in the direction of the command
        vc = w0 * (1.0 - c / tmax)             # the envelope equals the command at this rate
        if v < vc:                             # the command acts unchanged until v reaches vc
            t1 = j * (vc - v) / c
            if t1 >= h:
                return s * c
            v1, r = vc, h - t1
        else:
            v1, r = v, h
        if v1 >= w0:                           # at or beyond the no-load speed: no driving torque
            v_end = v1
        else:                                  # on the line: j v' = tmax (1 - v / w0)
            v_end = w0 + (v1 - w0) * math.exp(-r * tmax / (j * w0))
        return s * j * (v_end - v) / h

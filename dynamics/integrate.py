"""Fixed-step RK4 integration of (2.66) under a held input (zero-order hold), with the cable and the ground.

:class:`Plant` advances the thesis's 10-DOF model while the cable is taut (or
the tether is the rod) and :class:`dynamics.tether.FreeLoadVehicle` while it is
slack; the transitions are events located inside the RK4 substep by regula
falsi (Illinois), so the model switches where the tension crosses zero or the
load's distance reaches l, not at the next substep. Ground contact
(:mod:`dynamics.contact`) adds its generalized forces to both models.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import compiled
from .actuators import ActuatorDynamics
from .contact import GROUND_Z, GroundContact
from .jit import entry_on_first_call
from .model import TiltrotorModel
from .state import State
from .tether import (FreeLoadVehicle, cable_angles, load_jacobian, load_position_velocity, retaut,
                     slack_state, taut_energy)


def rk4_step(model: TiltrotorModel, x: np.ndarray, u: np.ndarray, h: float,
             d: np.ndarray | None = None) -> np.ndarray:
    """One classical Runge-Kutta step of length ``h`` for x_dot = F(x, u, d) (2.66).

    x + (h/6)(k1 + 2 k2 + 2 k3 + k4), the stages at x + (0.5 h) k1, x + (0.5 h) k2
    and x + h k3, in one compiled call (:meth:`TiltrotorModel.rk4`).
    """
    return model.rk4(x, u, h, 1, d)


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
    return model.rk4(x, u, dt / n, n, d)


MAX_EVENTS_PER_SUBSTEP = 8
_NO_FORCE = np.empty(0)
#: compiled.taut_tension_and_rk4 at Plant.update_with_tension's one call site: every array is the plant's own, or
#: converted there to a contiguous float vector of its length
_taut_tension_and_rk4 = entry_on_first_call(compiled.taut_tension_and_rk4, globals(), "_taut_tension_and_rk4")


_F64 = np.dtype(np.float64)


def _generalized_force(d) -> np.ndarray:
    """The generalized disturbance ``d`` (10, None: zeros) as a contiguous float vector (ValueError for another
    length)."""
    if d is None:
        return np.zeros(10)
    d = np.ascontiguousarray(d, dtype=float)
    if d.shape != (10,):
        raise ValueError(f"the generalized disturbance holds 10 values, got shape {d.shape}")
    return d


def _rk4(f, x: np.ndarray, h: float) -> np.ndarray:
    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def locate_event(phi, s_ok: float, s_bad: float, phi_ok: float, phi_bad: float, tol: float = 1e-12) -> float:
    """The last s with phi(s) >= 0 on [s_ok, s_bad] where phi(s_ok) >= 0 > phi(s_bad) (Illinois regula falsi).

    Returns the feasible end of the final bracket, so the state there still
    satisfies the mode it leaves (tension >= 0, distance <= l).
    """
    side = 0
    for _ in range(60):
        if s_bad - s_ok <= tol * max(1.0, s_bad):
            break
        s = (s_ok * phi_bad - s_bad * phi_ok) / (phi_bad - phi_ok)
        if not s_ok < s < s_bad:
            s = 0.5 * (s_ok + s_bad)
        v = phi(s)
        if v >= 0.0:
            s_ok, phi_ok = s, v
            if side == 1:
                phi_bad *= 0.5
            side = 1
        else:
            s_bad, phi_bad = s, v
            if side == -1:
                phi_ok *= 0.5
            side = -1
    return s_ok


@dataclass(frozen=True)
class PlantEvent:
    """A discrete event of the plant: ``kind`` slack | taut | bounce, at time ``t``, with the energy change (J)."""

    t: float
    kind: str
    energy_change: float
    impulse: float = 0.0


class Plant:
    """The integrated vehicle: one :meth:`update` advances time under a held input.

    Inputs are saturated to the actuator limits of section 2.6 before they act
    and pass the actuator dynamics of :mod:`dynamics.actuators` (ideal by
    default: the thesis's instantaneous actuators).

    Parameters
    ----------
    model : TiltrotorModel
        Dynamics with the true (possibly perturbed) parameters; ``params.tether``
        picks the rod (the thesis's model only) or the cable.
    state : State
        Initial state (taut).
    substep : float
        RK4 substep in seconds (default 0.01 s: one step per 100 Hz control period).
    ground : bool
        Whether the ground (z = 0) is there (the SITL's plant); off, nothing ever touches.
    """

    def __init__(self, model: TiltrotorModel, state: State, substep: float = 0.01, *, ground: bool = False):
        if substep <= 0:
            raise ValueError(f"substep must be positive, got {substep}")
        p = model.params
        self.model = model
        self.params = p
        self._kernel_params = model._kernel_params
        self._u_min = np.array(p.u_min, dtype=float)     # the limits of VehicleParams.saturate
        self._u_max = np.array(p.u_max, dtype=float)
        self.state = state.copy()
        self.substep = float(substep)
        self._last_substeps: tuple = (None, None, None)      # (dt, substep, (n, h)) of the last split
        self.time = 0.0
        self._steps = 0
        self.last_input = np.zeros(4)
        self.cable = p.tether == "cable"
        self.free = FreeLoadVehicle(p) if self.cable else None
        self.contact = GroundContact(p) if ground else None
        self._reach = max(self.contact.reach, p.l) if ground else 0.0
        self._contact_params = compiled.contact_parameters(p, self.contact)
        self._gear_body = np.array(self.contact.gear_body if ground else np.zeros((0, 3)), dtype=float).reshape(-1, 3)
        self._anchor = np.zeros((len(self._gear_body) + 1, 3))   # [anchored, a_x, a_y]: gear points, then the load
        actuators = ActuatorDynamics(p)
        self.actuators = None if actuators.ideal else actuators
        self.taut = True
        self._y: np.ndarray | None = None          # slack state [q8, p4, q_dot_8, v4] while slack
        self._gamma2 = float(state.x[9])
        self.events: list[PlantEvent] = []
        self.energy_gain_max = 0.0                 # largest energy increase at any event (J)
        self._d = np.zeros(10)

    # ------------------------------------------------------------------ set-up
    def set_slack(self, q8, qd8, p4, v4) -> None:
        """Start slack: the vehicle's 8 coordinates and rates, the load's position and velocity (world)."""
        self._y = np.concatenate([np.asarray(q8, float), np.asarray(p4, float), np.asarray(qd8, float),
                                  np.asarray(v4, float)])
        self.taut = False
        self._publish_slack()

    def rest_on_ground(self) -> None:
        """Anchor every point that touches the ground now (a body placed at rest on it, not a touchdown)."""
        if self.contact is not None:
            self._end_substep(self.time)
            self.contact.gear.take_touchdowns()
            self.contact.load.take_touchdowns()

    def reset_actuators(self, u: np.ndarray) -> None:
        """The rotors' thrust state (spawn: the hover trim in the air, zero on the ground)."""
        if self.actuators is not None:
            self.actuators.reset(np.asarray(u, float))

    # ------------------------------------------------------------------ one period
    def update(self, u: np.ndarray, dt: float, d: np.ndarray | None = None) -> State:
        """Apply ``u`` (saturated) and the generalized disturbance ``d`` for ``dt`` seconds."""
        n, h = self._substeps(dt)
        u_applied = compiled.saturate(np.asarray(u, dtype=float), self._u_min, self._u_max)
        self.last_input = u_applied
        self._d = _generalized_force(d)
        d_kernel = _NO_FORCE if d is None else self._d
        if not self.cable and self.contact is None and self.actuators is None:
            self.state = State.adopt(compiled.rk4(self._kernel_params, self.state.x, u_applied, d_kernel, h, n))
        else:
            for i in range(n):
                u_eff = u_applied
                if self.actuators is not None:
                    u_eff = self.actuators.substep(u_applied, h, self.state.x[16:18])
                if self.taut and not self.cable and not self._contact_possible(self.state.x, h):
                    self.state = State.adopt(compiled.rk4(self._kernel_params, self.state.x, u_eff, d_kernel, h, 1))
                else:
                    self._substep(u_eff, h, self.time + i * h)
        self._steps += 1
        self.time += dt
        return self.state

    def update_with_tension(self, u: np.ndarray, dt: float, d: np.ndarray | None = None, *,
                            load: np.ndarray | None = None) -> tuple[float, np.ndarray]:
        """:meth:`tension_and_load` under ``u``, then :meth:`update`: returns the tension (N) and the load's position
        (world ENU, m) at the start of the period, written into ``load`` when given (a float vector of 3 values,
        e.g. a view of the log's row; ValueError for another shape or dtype; contiguous and writable, as the
        compiled step writes it, unchecked), else a new vector.

        Taut, without actuator dynamics and away from the ground, in one compiled call
        (:func:`dynamics.compiled.taut_tension_and_rk4`), the same arithmetic as the two calls; the cable (one
        substep) also needs the tension at the step's end, and takes the two calls' path when it would go slack.
        """
        if load is not None and not (type(load) is np.ndarray and load.ndim == 1 and len(load) == 3
                                     and load.dtype == _F64):
            raise ValueError(f"update_with_tension writes the load's position into a float vector of 3 values, not "
                             f"{type(load).__name__} {getattr(load, 'shape', '')}")
        n, h = self._substeps(dt)
        x = self.state.x
        u = np.ascontiguousarray(u, dtype=float)
        if u.shape != (4,) or not self._one_call_possible(n, x, h):
            return self._tension_then_update(u, dt, d, load)
        d_start = self._d                   # what tension_and_load reads: the last period's disturbance
        self._d = _generalized_force(d)
        # the rod's update steps without a disturbance when there is none; the cable's substep with its zeros
        d_step = self._d if self.cable or d is not None else _NO_FORCE
        us, y = np.empty(4), np.empty(20)
        load = np.empty(3) if load is None else load
        end = np.empty(1) if self.cable else _NO_FORCE          # the cable's tension at the step's end
        t = _taut_tension_and_rk4(self._kernel_params, x, u, self._u_min, self._u_max, d_start, d_step, h, n, us, y,
                                  load, end)
        if self.cable and not self._stays_taut_in_the_air(y, end.item(0)):
            self._d = d_start               # the period again, on the path that locates the event
            return self._tension_then_update(u, dt, d, load)
        self.last_input = us
        self.state = State.adopt(y)
        if self.cable:
            self._gamma2 = y.item(9)
        self._steps += 1
        self.time += dt
        return t, load

    def _tension_then_update(self, u: np.ndarray, dt: float, d: np.ndarray | None,
                             load: np.ndarray | None = None) -> tuple[float, np.ndarray]:
        t, at = self.tension_and_load(u)
        self.update(u, dt, d)
        if load is None:
            return t, at
        load[:] = at
        return t, load

    def _one_call_possible(self, n: int, x: np.ndarray, h: float) -> bool:
        """Whether the period can go through :func:`~dynamics.compiled.taut_tension_and_rk4`: taut, ideal actuators,
        the ground out of reach (the cable: in one substep, no contact anchored)."""
        if not self.taut or self.actuators is not None:
            return False
        c = self.contact
        if self.cable:
            return n == 1 and (c is None or not (c.gear.touching or c.load.touching or self._contact_possible(x, h)))
        return c is None or (n == 1 and not self._contact_possible(x, h))

    def _stays_taut_in_the_air(self, y: np.ndarray, tension_end: float) -> bool:
        """After a cable's substep to ``y``: the tension at its end (:func:`~dynamics.compiled.taut_tension` at y)
        not negative (or NaN, as :meth:`_taut_until_event` lets pass) and the ground still out of reach (no
        contact to settle)."""
        if self.contact is not None and self._contact_possible(y, 0.0):
            return False
        return not tension_end < 0.0

    def _substeps(self, dt: float) -> tuple[int, float]:
        """(n, h): the period ``dt`` in n equal RK4 substeps of at most ``substep``."""
        last = self._last_substeps
        if last[0] == dt and last[1] == self.substep:
            return last[2]
        if dt <= 0:
            raise ValueError(f"dt must be positive, got {dt}")
        n = max(1, math.ceil(dt / self.substep - 1e-9))
        self._last_substeps = (dt, self.substep, (n, dt / n))
        return n, dt / n

    def _contact_possible(self, x: np.ndarray, h: float) -> bool:
        if self.contact is None:
            return False
        return x.item(2) - self._reach - abs(x.item(12)) * h - 0.05 <= GROUND_Z

    # ------------------------------------------------------------------ the models
    def _taut_forces(self, x: np.ndarray):
        """Contact generalized force (10) on the taut model and the ground's force on the load (or None)."""
        q, qd = x[:10], x[10:]
        extra = None
        f_load = None
        if self.contact is not None and q[2] - self._reach <= GROUND_Z:
            gear = self.contact.gear_generalized_force(q, qd)
            if gear is not None:
                extra = np.zeros(10)
                extra[:6] = gear
            if q[2] - self.params.l <= GROUND_Z:
                p4, v4 = load_position_velocity(q, qd, self.params.l)
                f_load = self.contact.load_force(p4, v4)
                if f_load is not None:
                    extra = np.zeros(10) if extra is None else extra
                    extra += load_jacobian(q, self.params.l).T @ f_load
        return extra, f_load

    def _taut_derivative(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        extra, _ = self._taut_forces(x)
        d = self._d if extra is None else self._d + extra
        return self.model.state_derivative(x, u, d)

    def _tension(self, x: np.ndarray, u: np.ndarray, with_offset: bool = False):
        """:func:`dynamics.tether.cable_tension` under the taut model's q_dd at x, in one compiled call."""
        extra, f_load = self._taut_forces(x)
        d = self._d if extra is None else self._d + extra
        t, rx, ry, rz = compiled.taut_tension(self.model._kernel_params, x, u, d,
                                              _NO_FORCE if f_load is None else f_load)
        return (t, (rx, ry, rz)) if with_offset else t

    def _anchors(self) -> np.ndarray:
        """The contact anchors as the slack kernels read them: rows [anchored, a_x, a_y], gear points then load."""
        a = self._anchor
        if self.contact is not None:
            for i, pt in enumerate(self.contact.gear.anchor + self.contact.load.anchor):
                if pt is None:
                    a[i, 0] = 0.0
                else:
                    a[i, 0], a[i, 1], a[i, 2] = 1.0, pt[0], pt[1]
        return a

    def _slack_derivative(self, y: np.ndarray, u: np.ndarray) -> np.ndarray:
        """y_dot of the slack plant: FreeLoadVehicle under (B(q) u + d) + the gear's force, the load a point mass
        under gravity, the ground and drag (FreeLoadVehicle.load_acceleration), in one compiled call."""
        return compiled.slack_derivative(self._kernel_params, self._contact_params, self._gear_body, self._anchors(),
                                         y, u, self._d)

    def _slack_rk4(self, y: np.ndarray, u: np.ndarray, h: float, anchors: np.ndarray) -> np.ndarray:
        """One RK4 step of the slack plant (the arithmetic of :func:`_rk4` on :meth:`_slack_derivative`)."""
        return compiled.slack_rk4(self._kernel_params, self._contact_params, self._gear_body, anchors, y, u, self._d,
                                  h)

    def _slack_gap(self, y: np.ndarray) -> float:
        """l - |p4 - hinge| (>= 0 while the cable is slack)."""
        return self.params.l - float(np.linalg.norm(y[8:11] - y[:3]))

    # ------------------------------------------------------------------ events
    def _substep(self, u: np.ndarray, h: float, t0: float) -> None:
        """One RK4 substep of length ``h`` with the transitions located inside it."""
        left = h
        x_now = self.state.x
        touching = self._contact_possible(x_now, h) or (self.contact is not None and (
            self.contact.gear.touching or self.contact.load.touching))
        before = self._contact_rates() if touching else None
        for _ in range(MAX_EVENTS_PER_SUBSTEP):
            if left <= 1e-15:
                break
            if self.taut:
                left = self._taut_until_event(u, left, t0 + h - left, touching)
            else:
                left = self._slack_until_event(u, left, t0 + h - left)
        if left > 1e-15:     # event budget spent: finish the substep in the current mode
            if self.taut:
                self.state = State(_rk4(lambda z: self._taut_derivative(z, u), self.state.x, left))
            else:
                self._y = self._slack_rk4(self._y, u, left, self._anchors())
        if touching or self._contact_possible(self.state.x, 0.0):
            self._end_substep(t0 + h, before)

    def _taut_until_event(self, u: np.ndarray, h: float, t: float, contact: bool = True) -> float:
        x0 = self.state.x
        f = lambda z: self._taut_derivative(z, u)      # noqa: E731
        if contact:
            x1 = _rk4(f, x0, h)
            t1 = self._tension(x1, u) if self.cable else 0.0
        elif self.cable:         # the step and the tension at its end in one call, the ground out of reach
            x1, t1 = compiled.rk4_tension(self._kernel_params, x0, u, self._d, h)
            if self.contact is not None and x1[2] - self._reach <= GROUND_Z:
                t1 = self._tension(x1, u)
        else:
            x1 = compiled.rk4(self._kernel_params, x0, u, self._d, h, 1)
        if self.cable:
            if t1 < 0.0:
                t0 = self._tension(x0, u)     # only now: a new input may make it negative from the start
                if t0 < 0.0:
                    self._go_slack(x0, t)
                    return h
                s = locate_event(lambda s: self._tension(_rk4(f, x0, s), u), 0.0, h, t0, t1)
                self._go_slack(_rk4(f, x0, s) if s > 0 else x0, t + s)
                return h - s
        self.state = State(x1)
        self._gamma2 = float(x1[9])
        return 0.0

    def _slack_until_event(self, u: np.ndarray, h: float, t: float) -> float:
        y0 = self._y
        anchors = self._anchors()             # the anchors move only between substeps
        y1 = self._slack_rk4(y0, u, h, anchors)
        g1 = self._slack_gap(y1)
        if g1 < 0.0:
            g0 = max(0.0, self._slack_gap(y0))
            s = locate_event(lambda s: self._slack_gap(self._slack_rk4(y0, u, s, anchors)), 0.0, h, g0, g1)
            self._go_taut(self._slack_rk4(y0, u, s, anchors) if s > 0 else y0, u, t + s)
            return h - s
        self._y = y1
        self._publish_slack()
        return 0.0

    def _go_slack(self, x: np.ndarray, t: float) -> None:
        e0 = taut_energy(self.model, x)
        self._y = slack_state(x, self.params.l)
        self.taut = False
        self._gamma2 = float(x[9])
        self._record(PlantEvent(t, "slack", self.free.energy(self._y) - e0))
        self._publish_slack()

    def _go_taut(self, y: np.ndarray, u: np.ndarray, t: float) -> None:
        e0 = self.free.energy(y)
        x, bounced = retaut(self.model, self.free, y, self._gamma2, self.params.restitution)
        impulse = float(np.linalg.norm(self.params.m4 * (load_position_velocity(x[:10], x[10:], self.params.l)[1]
                                                         - y[19:22])))
        if bounced is not None:
            self._y = bounced
            self._record(PlantEvent(t, "bounce", self.free.energy(bounced) - e0, impulse))
            self._publish_slack()
            return
        if self._tension(x, u) < 0.0:          # the cable would push at once: stay slack, moving with it
            self._y = slack_state(x, self.params.l)
            self._record(PlantEvent(t, "bounce", self.free.energy(self._y) - e0, impulse))
            self._publish_slack()
            return
        self.taut = True
        self._y = None
        self.state = State(x)
        self._gamma2 = float(x[9])
        self._record(PlantEvent(t, "taut", taut_energy(self.model, x) - e0, impulse))

    def _record(self, ev: PlantEvent) -> None:
        self.events.append(ev)
        self.energy_gain_max = max(self.energy_gain_max, ev.energy_change)

    def _contact_rates(self):
        """The vehicle's rates (8) and the load's velocity (3) now, or None without a ground."""
        if self.contact is None:
            return None
        if self.taut:
            x = self.state.x
            return x[10:18], load_position_velocity(x[:10], x[10:], self.params.l)[1]
        return self._y[11:19], self._y[19:22]

    def _end_substep(self, t: float, before=None) -> None:
        if self.contact is None:
            return
        if self.taut:
            x = self.state.x
            q8, qd8 = x[:8], x[10:18]
            p4, v4 = load_position_velocity(x[:10], x[10:], self.params.l)
        else:
            y = self._y
            q8, qd8, p4, v4 = y[:8], y[11:19], y[8:11], y[19:22]
        qd_before, v4_before = before if before is not None else (None, None)
        de = self.contact.end_substep(q8, qd8, p4, v4, qd_before, v4_before)
        if de > 0.0:
            self._record(PlantEvent(t, "anchor", de))

    def _publish_slack(self) -> None:
        """The 20-vector view of the slack state: the vehicle's part, gamma of the cable's direction."""
        y = self._y
        gamma, gamma_dot = cable_angles(y[:8], y[11:19], y[8:11], y[19:22], self._gamma2)
        self._gamma2 = float(gamma[1])
        x = np.empty(20)
        x[:8], x[8:10], x[10:18], x[18:20] = y[:8], gamma, y[11:19], gamma_dot
        self.state = State(x)

    # ------------------------------------------------------------------ what the SITL reads
    def load_position_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        """The load's world position and velocity (m, m/s)."""
        if not self.taut:
            return self._y[8:11].copy(), self._y[19:22].copy()
        x = self.state.x
        return load_position_velocity(x[:10], x[10:], self.params.l)

    def tension(self, u: np.ndarray | None = None) -> float:
        """The cable's (or rod's) tension under ``u`` (default: the last input) (N); 0 while slack.

        Negative only for the rod, in compression.
        """
        return self.tension_and_load(u)[0]

    def tension_and_load(self, u: np.ndarray | None = None) -> tuple[float, np.ndarray]:
        """:meth:`tension` and the load's world position (m), in one evaluation (the log's columns)."""
        if not self.taut:
            return 0.0, self._y[8:11].copy()
        u = self.last_input if u is None else compiled.saturate(np.asarray(u, dtype=float), self._u_min, self._u_max)
        if self.actuators is not None:
            u = np.concatenate([self.actuators.thrust, u[2:]])
        x = self.state.x
        t, (rx, ry, rz) = self._tension(x, u, with_offset=True)
        return t, np.array([x[0] + rx, x[1] + ry, x[2] + rz])

    def energy(self) -> float:
        """Kinetic plus potential energy of vehicle and load (J), plus the contact springs' when touching."""
        if self.taut:
            x = self.state.x
            e = taut_energy(self.model, x)
            p4 = load_position_velocity(x[:10], x[10:], self.params.l)[0]
        else:
            e = self.free.energy(self._y)
            p4 = self._y[8:11]
        if self.contact is not None:
            e += self.contact.spring_energy(self.state.x[:6], p4)
        return e

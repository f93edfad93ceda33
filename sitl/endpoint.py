"""The SITL's half of the link, without sockets: sensor frames out, commands in, one log row per period.

:class:`SitlEndpoint` is what both the SITL process (around a UDP socket) and
the offline runner (around an in-process :class:`mavlink_contract.wire.PayloadLink`
for the DGPS fixes, the frame and the answer as their values: :meth:`~SitlEndpoint.fix_messages`,
:meth:`~SitlEndpoint.receive`) call, so the two compute the same flight from the same values.
"""

from __future__ import annotations

import numpy as np

from mavlink_contract import sim_link
from mavlink_contract.wire import MESSAGES

from .vehicle import SitlVehicle


class SitlEndpoint:
    """Vehicle + what the autopilot last published (reference, estimate) + the flight log.

    The frames are :data:`mavlink_contract.wire.MESSAGES` payloads; the link's encoder frames them with
    this end's ids.

    Parameters
    ----------
    vehicle : SitlVehicle
    log : flightlog.log.CsvLogWriter, optional
        Receives one row per control period: the state at t_k, the input
        (saturated) held over [t_k, t_k+1), reference, disturbance, estimate.
    """

    def __init__(self, vehicle: SitlVehicle, log=None):
        self.v = vehicle
        self.log = log
        self.scale = sim_link.ActuatorScale.of(vehicle.params)
        self.ref_pos = np.full(3, np.nan)
        self.ref_psi = np.nan
        self.est_pos = np.full(3, np.nan)
        self.bad_fields = 0

    def frame_messages(self, mav=MESSAGES) -> list:
        """The sensor frame at the vehicle's current time t_k, encoded (:meth:`sensor_frame`, :meth:`encode_frame`)."""
        return self.encode_frame(self.sensor_frame(), mav)

    @staticmethod
    def fix_messages(frame: sim_link.SensorFrame, mav=MESSAGES) -> list:
        """The messages of the frame's DGPS fixes alone (``mav`` as :meth:`encode_frame`): what the offline runner's
        link sends as messages beside the frame's values."""
        return sim_link.encode_fixes(mav, frame.fixes)

    def sensor_frame(self) -> sim_link.SensorFrame:
        """The sensor frame at the vehicle's current time t_k.

        The true state rides along when ``send_truth`` is set, and always with
        the first frame: the surveyed spawn state the estimator starts from
        (the thesis's known initial condition, section 5.5).
        """
        return self.v.sensors(truth=self.v.config.send_truth or self.v.k == 0)

    @staticmethod
    def encode_frame(frame: sim_link.SensorFrame, mav=MESSAGES) -> list:
        """The frame's messages: payloads the link's encoder frames (``mav``: :data:`~mavlink_contract.wire.MESSAGES`),
        or a :class:`~mavlink_contract.wire.PayloadLink` 's ``messages``, the messages it delivers."""
        return sim_link.encode_sensor_frame(mav, frame)

    def absorb(self, msg) -> tuple[float, np.ndarray] | None:
        """Record a reference/estimate message; return (t, u) for an actuator message, else None."""
        kind = msg.get_type()
        try:
            if kind == "HIL_ACTUATOR_CONTROLS":
                return sim_link.decode_actuators(msg, self.scale)
            if kind == "POSITION_TARGET_LOCAL_NED":
                target = sim_link.decode_position_target(msg, psi_near=self.ref_psi)
                if target is not None:
                    self.ref_pos, self.ref_psi = target
            elif kind == "LOCAL_POSITION_NED":
                p = sim_link.decode_local_position(msg)
                if p is not None:
                    self.est_pos = p
        except (AttributeError, TypeError, ValueError):
            self.bad_fields += 1
        return None

    def receive(self, answer: sim_link.Answer) -> tuple[float, np.ndarray]:
        """:meth:`absorb` of the answer's messages without them (the offline runner's link): record the reference
        and the estimate as received, return (t, u) (:func:`~mavlink_contract.sim_link.received_answer`)."""
        target, p, t, u = sim_link.received_answer(answer, self.scale, psi_near=self.ref_psi)
        if target is not None:
            self.ref_pos, self.ref_psi = target
        if p is not None:
            self.est_pos = p
        return t, u

    def log_row(self) -> None:
        """The last row: the state at the vehicle's time and the input it applied last (a flight's end)."""
        self.write_row(self.row())

    def row(self) -> tuple | None:
        """:meth:`log_row` 's values, taken now (the state copied); None without a log."""
        if self.log is None:
            return None
        v = self.v
        return v.t, v.state.x.copy(), v.u, self.ref_pos, self.ref_psi, self._force_now(), self.est_pos, v.tether_row(v.u)

    def _force_now(self) -> np.ndarray:
        """The log's disturbance columns at the vehicle's time: the profile's force (3)."""
        v = self.v
        return v.disturbance(v.t)[:3] if v.disturbance is not None else _NO_DISTURBANCE

    def write_row(self, row: tuple | None) -> None:
        """Write a row of :meth:`row` or :meth:`advance_taking_row` to the log."""
        if row is None:
            return
        t, x, u, ref_pos, ref_psi, d, est_pos, tether = row
        self.log.write(t, x, u, ref_pos, ref_psi, d, est_pos=est_pos, tether=tether)

    def advance(self, u: np.ndarray) -> None:
        """Log row k under ``u`` and advance the vehicle to t_k+1, in one pass (:meth:`advance_taking_row`)."""
        self.write_row(self.advance_taking_row(u))

    def advance_taking_row(self, u: np.ndarray) -> tuple | None:
        """Advance the vehicle to t_k+1 under ``u`` and return row k (the state at t_k, ``u`` as the plant applied
        it) for :meth:`write_row`, None without a log: the cable columns come from the plant's own step
        (``SitlVehicle.update(u, tether_row=True)``), not from a second evaluation."""
        if self.log is None:
            self.v.update(u)
            return None
        v = self.v
        t, x, d = v.t, v.state.x, self._force_now()       # the plant's step replaces x, never writes into it
        tether = v.update(u, tether_row=True)
        # v.u: u saturated as the plant applied it, VehicleParams.saturate's values
        return t, x, v.u, self.ref_pos, self.ref_psi, d, self.est_pos, tether


_NO_DISTURBANCE = np.zeros(3)
_NO_DISTURBANCE.flags.writeable = False

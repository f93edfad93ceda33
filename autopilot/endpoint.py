"""The autopilot's half of the SITL link, without sockets: sensor frames in, one answer per frame out.

:class:`AutopilotEndpoint` is what both the autopilot process (around a UDP
socket, beside the ground-station services) and the offline runner (around an
in-process :class:`mavlink_contract.wire.PayloadLink` for the DGPS fixes, the
frame and the answer as their values: :meth:`~AutopilotEndpoint.receive`,
:meth:`~AutopilotEndpoint.answer_values`) call.
"""

from __future__ import annotations

import math
import time

from dynamics.state import POSITION, VELOCITY
from mavlink_contract import sim_link
from mavlink_contract.wire import MESSAGES

from .core import Autopilot


class AutopilotEndpoint:
    """Decodes the SITL's messages into frames and answers each frame with the control step's command.

    Parameters
    ----------
    ap : Autopilot

    The answers are :data:`mavlink_contract.wire.MESSAGES` payloads, framed by the link's encoder.
    """

    def __init__(self, ap: Autopilot):
        self.ap = ap
        self.decoder = sim_link.SensorFrameDecoder(ap.home)
        self.scale = sim_link.ActuatorScale.of(ap.model.params)
        self.step_wall: list[float] = []       # wall time of each answer (:meth:`answer`): control step and encoding
        self.last_encode_s = 0.0                # of which the last answer's encoding

    @property
    def rejected(self) -> int:
        """Malformed frames and implausible fixes dropped so far."""
        return self.decoder.rejected + self.decoder.gps.rejected

    def feed(self, msg) -> sim_link.SensorFrame | None:
        """One message from the SITL; returns a frame once it is complete."""
        frame = self.decoder.feed(msg)
        return frame if frame is None else self._arrived(frame)

    def receive(self, frame: sim_link.SensorFrame) -> sim_link.SensorFrame | None:
        """:meth:`feed` of the SITL's frame without its messages (the fixes' messages fed before):
        :meth:`~mavlink_contract.sim_link.SensorFrameDecoder.received` (the offline runner's link)."""
        return self._arrived(self.decoder.received(frame))

    def _arrived(self, frame: sim_link.SensorFrame | None) -> sim_link.SensorFrame | None:
        if frame is not None and frame.fixes:
            self.ap.gps_raw = self.decoder.gps.last_raw_fields
        return frame

    def answer(self, frame: sim_link.SensorFrame, mav=MESSAGES) -> list:
        """Control step for ``frame``: reference and estimate first, HIL_ACTUATOR_CONTROLS last (``mav``: as
        :meth:`encode_answer`)."""
        w0 = time.perf_counter()
        u = self.ap.control_step(frame)
        w1 = time.perf_counter()
        msgs = self.encode_answer(frame.t, u, mav)
        self._record_wall(w0, w1, time.perf_counter())
        return msgs

    def answer_values(self, frame: sim_link.SensorFrame) -> sim_link.Answer:
        """:meth:`answer` without the messages: the values they carry (the offline runner's link).

        Its wall time is not recorded (``step_wall``, ``load_pct``): the offline runner's periods have no wall
        clock to keep, and nothing of a flight depends on it.
        """
        ap = self.ap
        u = ap.control_step(frame)
        ref, x_hat = ap.ref, ap.x_hat
        return sim_link.Answer(frame.t, u, None if ref is None else ref.pos, None if ref is None else ref.vel,
                               math.nan if ref is None else ref.psi, x_hat[POSITION], x_hat[VELOCITY])

    def _record_wall(self, w0: float, w1: float, w2: float) -> None:
        """One answer's wall times: the step from w0, its encoding from w1, done at w2."""
        self.last_encode_s = w2 - w1
        wall = w2 - w0
        if len(self.step_wall) < 200000:
            self.step_wall.append(wall)
        self.ap.load_pct = 100.0 * wall / self.ap.dt

    def encode_answer(self, t: float, u, mav=MESSAGES) -> list:
        """The answer to frame ``t`` under input ``u``: the autopilot's reference (if any), estimate and ``u``.

        ``mav``: :data:`~mavlink_contract.wire.MESSAGES` (payloads for the link's encoder) or a
        :class:`~mavlink_contract.wire.PayloadLink` 's ``messages`` (the messages it delivers).
        """
        ap = self.ap
        msgs = []
        ref = ap.ref
        if ref is not None:
            msgs.append(sim_link.encode_position_target(mav, t, ref.pos, ref.vel, ref.psi))
        x_hat = ap.x_hat
        msgs.append(sim_link.encode_local_position(mav, t, x_hat[POSITION], x_hat[VELOCITY]))
        msgs.append(sim_link.encode_actuators(mav, t, u, self.scale, ap.armed))
        return msgs

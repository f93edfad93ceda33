"""The autopilot's half of the SITL link, without sockets: sensor frames in, one answer per frame out.

:class:`AutopilotEndpoint` is what both the autopilot process (around a UDP
socket, beside the ground-station services) and the offline runner (around an
in-process :class:`mavlink_contract.sim_link.WireCodec`) call.
"""

from __future__ import annotations

import time

from mavlink_contract import sim_link

from .core import Autopilot


class AutopilotEndpoint:
    """Decodes the SITL's messages into frames and answers each frame with the control step's command.

    Parameters
    ----------
    ap : Autopilot
    mav : pymavlink MAVLink
        Encoder of this end.
    """

    def __init__(self, ap: Autopilot, mav):
        self.ap = ap
        self.mav = mav
        self.decoder = sim_link.SensorFrameDecoder(ap.home)
        self.scale = sim_link.ActuatorScale.of(ap.model.params)
        self.step_wall: list[float] = []

    @property
    def rejected(self) -> int:
        """Malformed frames and implausible fixes dropped so far."""
        return self.decoder.rejected + self.decoder.gps.rejected

    def feed(self, msg) -> sim_link.SensorFrame | None:
        """One message from the SITL; returns a frame once it is complete."""
        frame = self.decoder.feed(msg)
        if frame is not None and frame.fixes:
            self.ap.gps_raw = self.decoder.gps.last_raw_fields
        return frame

    def answer(self, frame: sim_link.SensorFrame) -> list:
        """Control step for ``frame``: reference and estimate first, HIL_ACTUATOR_CONTROLS last."""
        w0 = time.perf_counter()
        ap = self.ap
        u = ap.control_step(frame)
        msgs = []
        if ap.ref is not None:
            msgs.append(sim_link.encode_position_target(self.mav, frame.t, ap.ref.pos, ap.ref.vel, ap.ref.psi))
        msgs.append(sim_link.encode_local_position(self.mav, frame.t, ap.x_hat[:3], ap.x_hat[10:13]))
        msgs.append(sim_link.encode_actuators(self.mav, frame.t, u, self.scale, ap.armed))
        wall = time.perf_counter() - w0
        if len(self.step_wall) < 200000:
            self.step_wall.append(wall)
        ap.load_pct = 100.0 * wall / ap.dt
        return msgs

"""The autopilot process loop: the SITL link, the control step and the ground-station services.

Lockstep: each sensor frame from the SITL is answered at once with
HIL_ACTUATOR_CONTROLS stamped with the frame's time (a re-sent frame gets the
same answer again). Real time: the loop runs on absolute 100 Hz deadlines and
controls with the newest frame. Either way the ground-station services run every
iteration on the wall clock, also before the SITL's first frame, so a mission can
be uploaded and started before the simulation begins.
"""

from __future__ import annotations

import signal
import sys
import time

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.estimation.state_estimate import Fix
from autopilot.gcs.link import GcsLink
from autopilot.gcs.params import ParamRegistry
from autopilot.gcs.services import GcsServices
from mavlink_contract import sim_link
from mavlink_contract.frames import enu_to_ned, ned_to_enu
from mavlink_contract.geodesy import geodetic_to_enu
from mavlink_contract.modes import MAV_AUTOPILOT, MAV_TYPE
from runtime.timing import PeriodicSchedule
from runtime.udp import MavUdp

from .core import Autopilot


LOCKSTEP_SPIN_S = 0.002       # s of polling for the next frame while frames flow, before sleeping
SERVICES_PERIOD_S = 0.002     # the ground-station services run at most this often (lockstep runs fast)
MAX_FIX_RANGE_M = 100_000.0   # a fix farther than this from home is refused as implausible


class GpsPairer:
    """Pairs GPS_RAW_INT (position, accuracy) with HIL_GPS (NED velocity) of the same fix time."""

    def __init__(self, home):
        self.home = home
        self.rejected = 0
        self._raw: dict[int, object] = {}
        self._vel: dict[int, object] = {}

    def feed(self, msg):
        kind = msg.get_type()
        if kind == "GPS_RAW_INT":
            self._raw[msg.time_usec] = msg
        elif kind == "HIL_GPS":
            self._vel[msg.time_usec] = msg
        else:
            return None
        for store in (self._raw, self._vel):
            while len(store) > 16:
                store.pop(next(iter(store)))
        key = msg.time_usec
        if key in self._raw and key in self._vel:
            raw, vel = self._raw.pop(key), self._vel.pop(key)
            if raw.fix_type < mavlink.GPS_FIX_TYPE_3D_FIX:
                return None
            e, n, u = geodetic_to_enu(raw.lat * 1e-7, raw.lon * 1e-7, raw.alt * 1e-3, self.home)
            v = ned_to_enu(np.array([vel.vn, vel.ve, vel.vd], dtype=float) * 0.01)
            if not (abs(raw.lat) <= 900_000_000 and abs(raw.lon) <= 1_800_000_000) \
                    or np.hypot(float(e), float(n)) > MAX_FIX_RANGE_M:
                self.rejected += 1           # implausible fix: not fed to the estimator
                return None
            fix = Fix(t_validity=key * 1e-6, p_enu=np.array([float(e), float(n), float(u)]), v_enu=v)
            fields = {f: getattr(raw, f) for f in raw.get_fieldnames()}
            return fix, fields
        return None


class AutopilotProcess:
    def __init__(self, ap: Autopilot, sitl_port: int, gcs_endpoints, lockstep: bool, sysid: int, compid: int,
                 say=None, signing_key: bytes | None = None):
        self.ap = ap
        self.lockstep = lockstep
        self.say = say or (lambda s: print(s, file=sys.stderr, flush=True))
        self.sitl = MavUdp(sysid, compid, remote=("127.0.0.1", sitl_port))
        self.gcs = GcsLink(gcs_endpoints or None, sysid=sysid, compid=compid, signing_key=signing_key)
        self.params = ParamRegistry()
        ap.register_parameters(self.params)
        self.services = GcsServices(self.gcs, ap, params=self.params, sysid=sysid, compid=compid)
        ap.say = self._statustext
        self.frames = sim_link.FrameAssembler()
        self.gps = GpsPairer(ap.home)
        self.last_t = -1.0
        self.last_answer = None
        self.last_frame_wall = None
        self.steps = 0
        self.bad_messages = 0
        self.step_wall: list[float] = []
        self._hb = -1.0
        self._tgt = -1.0
        self._silent_warned = False
        self._svc_t = -1.0

    def _statustext(self, severity: int, text: str) -> None:
        self.say(f"autopilot: {text}")
        self.services.statustext(severity, text)

    def _heartbeat_to_sitl(self, now: float) -> None:
        if now - self._hb >= 1.0:
            self._hb = now
            self.sitl.send(self.sitl.mav.heartbeat_encode(MAV_TYPE, MAV_AUTOPILOT, 0, 0, mavlink.MAV_STATE_ACTIVE))

    def _answer(self, frame) -> None:
        w0 = time.perf_counter()
        u = self.ap.control_step(frame)
        mav = self.sitl.mav
        ref = self.ap.ref
        ms = int(round(frame.t * 1e3)) & 0xFFFFFFFF
        # reference and estimate first, the actuator message last: the SITL logs them with this period
        msgs = []
        if ref is not None:
            p, v = enu_to_ned(ref.pos), enu_to_ned(ref.vel)
            msgs.append(mav.position_target_local_ned_encode(
                ms, mavlink.MAV_FRAME_LOCAL_NED, 0b0000110000111000, *p, *v, 0.0, 0.0, 0.0,
                float(np.pi / 2 - ref.psi), 0.0))
        pe, ve = enu_to_ned(self.ap.x_hat[:3]), enu_to_ned(self.ap.x_hat[10:13])
        msgs.append(mav.local_position_ned_encode(ms, *pe, *ve))
        msgs.append(sim_link.encode_actuators(mav, frame.t, u, self.ap.armed))
        self.sitl.send_many(msgs)
        self.last_answer = msgs
        self.last_t = frame.t
        self.steps += 1
        wall = time.perf_counter() - w0
        if len(self.step_wall) < 200000:
            self.step_wall.append(wall)
        self.ap.load_pct = 100.0 * wall / self.ap.dt
        if ref is not None and time.monotonic() - self._tgt > 0.2:
            self._tgt = time.monotonic()
            self.gcs.send(msgs[0])

    def _drain_sitl(self, timeout: float, spin_s: float = 0.0):
        newest = None
        for msg in self.sitl.recv(timeout=timeout, spin_s=spin_s):
            try:
                paired = self.gps.feed(msg)
                if paired is not None:
                    self.ap.add_fix(*paired)
                    continue
                if msg.get_type() == "STATUSTEXT":
                    self._statustext(msg.severity, "SITL: " + str(msg.text))
                    continue
                frame = self.frames.feed(msg)
            except (AttributeError, TypeError, ValueError, ArithmeticError):
                self.bad_messages += 1      # a malformed field: dropped, the loop goes on
                frame = None
            if frame is None:
                continue
            self.last_frame_wall = time.monotonic()
            if frame.t > self.last_t + 1e-7:
                if self.lockstep:
                    self._answer(frame)
                else:
                    newest = frame
            elif abs(frame.t - self.last_t) < 1e-7 and self.last_answer is not None and self.lockstep:
                self.sitl.send_many(self.last_answer)     # a re-sent frame: same answer
        return newest

    def _events(self) -> None:
        for kind, value in self.ap.events:
            if kind == "reached":
                self.services.notify_item_reached(value)
            elif kind == "current":
                self.services.notify_mission_current(value)
            elif kind == "complete":
                self.services.notify_mission_complete()
        self.ap.events.clear()

    def _check_sitl(self, now: float) -> None:
        if self.last_frame_wall is None:
            return
        silent = now - self.last_frame_wall
        if silent > self.ap.cfg.sitl_silent_s and not self._silent_warned:
            self._silent_warned = True
            self._statustext(mavlink.MAV_SEVERITY_CRITICAL, f"SITL silent {silent:.1f} s: not commanding")
        elif silent <= self.ap.cfg.sitl_silent_s and self._silent_warned:
            self._silent_warned = False
            self._statustext(mavlink.MAV_SEVERITY_INFO, "SITL back")

    def run(self, duration: float | None = None, exit_on_sitl_loss: float | None = None) -> int:
        sched = None if self.lockstep else PeriodicSchedule(self.ap.dt)
        try:
            while duration is None or self.ap.t < duration - 1e-9:
                now = time.monotonic()
                self._heartbeat_to_sitl(now)
                if self.lockstep:
                    flowing = self.last_frame_wall is not None and now - self.last_frame_wall < 0.5
                    self._drain_sitl(timeout=0.002, spin_s=LOCKSTEP_SPIN_S if flowing else 0.0)
                else:
                    frame = self._drain_sitl(timeout=0.0)
                    if frame is not None:
                        self._answer(frame)
                self._events()
                now = time.monotonic()
                if now - self._svc_t >= SERVICES_PERIOD_S:     # ground stations: at most every 2 ms
                    self._svc_t = now
                    self.services.update(now)
                self._check_sitl(now)
                if exit_on_sitl_loss is not None and self.last_frame_wall is not None \
                        and time.monotonic() - self.last_frame_wall > exit_on_sitl_loss:
                    self.say(f"autopilot: SITL gone for {exit_on_sitl_loss:g} s, exiting")
                    return 4
                if sched is not None:
                    sched.wait()
                    self.ap.jitter_ms = 1e3 * (sched.stats.lateness[-1] if sched.stats.lateness else 0.0)
        except KeyboardInterrupt:
            return 130
        finally:
            self._report(sched)
            self.gcs.close()
            self.sitl.close()
        return 0

    def _report(self, sched) -> None:
        w = np.array(self.step_wall) * 1e3 if self.step_wall else np.zeros(1)
        line = (f"autopilot: {self.steps} control steps to t={self.ap.t:.2f} s; step cost p50 {np.percentile(w, 50):.3f} "
                f"ms, p99 {np.percentile(w, 99):.3f} ms, max {w.max():.3f} ms")
        if sched is not None:
            st = sched.stats.summary()
            line += (f"; loop lateness p50 {st['p50_ms']:.3f} ms, p99 {st['p99_ms']:.3f} ms, max {st['max_ms']:.3f} ms,"
                     f" {st['overruns']} overruns, mean period {st['mean_period_ms']:.4f} ms"
                     f" (mean wake interval {st['mean_wake_interval_ms']:.4f} ms)")
        est = self.ap.estimator.last
        if est is not None:
            st = est.status
            line += (f"; estimator {self.ap.estimator.kind}: {st.fixes_used} fixes used, {st.fixes_rejected} rejected"
                     + (f" (last: {st.last_fix_rejected_reason})" if st.last_fix_rejected_reason else ""))
        self.say(line)


def install_sigterm() -> None:
    """SIGTERM ends the loop like Ctrl-C (clean exit, report printed)."""
    def handler(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, handler)

"""The autopilot process loop: the SITL link, the control step and the ground-station services.

Lockstep: each sensor frame from the SITL is answered at once with
HIL_ACTUATOR_CONTROLS stamped with the frame's time (a re-sent frame gets the
same answer again). Real time: the loop runs on absolute 100 Hz deadlines and
controls with the newest frame. Either way the ground-station services run on
the wall clock (in lockstep at most every ``SERVICES_PERIOD_S``, and at once when
a ground station's datagram arrives), also before the SITL's first frame, so a
mission can be uploaded and started before the simulation begins.

Between frames the lockstep loop polls the SITL's socket for up to ``sim_link.LOCKSTEP_POLL_S``
after an answer (the next frame is due; the processor is yielded between polls), then
sleeps in ``poll`` on the SITL's and the ground stations' sockets, never longer than
the services allow (``IDLE_WAIT_S`` while no frames flow): nothing spins when nothing flows.
Each period's wall time is kept per stage (:class:`runtime.profiling.StageClock`,
``report["stages"]``).
"""

from __future__ import annotations

import math
import select
import sys
import time

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.gcs.link import GcsLink
from autopilot.gcs.params import ParamRegistry
from autopilot.gcs.services import GcsServices
from mavlink_contract import sim_link
from mavlink_contract.modes import MAV_AUTOPILOT, MAV_TYPE
from runtime.interrupt import is_interrupt
from runtime.profiling import StageClock, profiled, write_stages
from runtime.timing import PeriodicSchedule
from runtime.udp import MavUdp

from .core import Autopilot
from .endpoint import AutopilotEndpoint


IDLE_WAIT_S = 0.01            # s the lockstep loop sleeps at most while no frames flow (a datagram wakes it)
SERVICES_PERIOD_S = 0.002     # the ground-station services run at most this often (lockstep runs fast)
STAGES = ("wait", "io", "codec", "control", "services", "loop")   # a period's wall time, StageClock


class AutopilotProcess:
    def __init__(self, ap: Autopilot, sitl_port: int, gcs_endpoints, lockstep: bool, sysid: int, compid: int,
                 say=None, signing_key: bytes | None = None):
        self.ap = ap
        self.lockstep = lockstep
        self.say = say or (lambda s: print(s, file=sys.stderr, flush=True))
        self.clock = StageClock(STAGES)
        self.sitl = MavUdp(sysid, compid, remote=("127.0.0.1", sitl_port), clock=self.clock)
        self.gcs = GcsLink(gcs_endpoints or None, sysid=sysid, compid=compid, signing_key=signing_key)
        self.params = ParamRegistry()
        ap.register_parameters(self.params)
        self.services = GcsServices(self.gcs, ap, params=self.params, sysid=sysid, compid=compid)
        self._poll = select.poll()              # lockstep: the SITL's and the ground stations' sockets
        for sock in [self.sitl.sock] + self.gcs.sockets():
            self._poll.register(sock, select.POLLIN)
        self._answered_at = -math.inf
        ap.say = self._statustext
        self.end = AutopilotEndpoint(ap)
        self.last_t = -1.0
        self.last_answer = None
        self.last_frame_wall = None
        self.steps = 0
        self.bad_messages = 0
        self._hb = -1.0
        self._tgt = -1.0
        self._silent_warned = False
        self._svc_t = -1.0
        self.stages: dict | None = None     # the last run's StageClock summary, cpu_s, wall_s

    def _statustext(self, severity: int, text: str) -> None:
        self.say(f"autopilot: {text}")
        self.services.statustext(severity, text)

    def _heartbeat_to_sitl(self, now: float) -> None:
        if now - self._hb >= 1.0:
            self._hb = now
            self.sitl.send(self.sitl.mav.heartbeat_encode(MAV_TYPE, MAV_AUTOPILOT, 0, 0, mavlink.MAV_STATE_ACTIVE))

    def _answer(self, frame) -> None:
        clock = self.clock
        clock.lap("codec")
        msgs = self.end.answer(frame)
        clock.lap("control")
        clock.move(self.end.last_encode_s, "control", "codec")
        self.sitl.send_many(msgs)       # laps "codec", then "io"
        self.last_answer = msgs
        self.last_t = frame.t
        self.steps += 1
        self._answered_at = time.monotonic()
        if self.ap.ref is not None:
            now = time.monotonic()
            if now - self._tgt > 0.2:
                self._tgt = now
                self.gcs.send(msgs[0])
                clock.lap("services")

    def _drain_sitl(self, timeout: float, spin_s: float = 0.0):
        newest = None
        self.clock.lap("loop")
        for msg in self.sitl.recv(timeout=timeout, spin_s=spin_s):    # laps "wait", "io", "codec"
            try:
                if msg.get_type() == "STATUSTEXT":
                    self._statustext(msg.severity, "SITL: " + str(msg.text))
                    continue
                frame = self.end.feed(msg)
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
        self.clock.lap("codec")
        return newest

    def _wait_lockstep(self, now: float) -> bool:
        """Sleep until a frame or a ground station's datagram arrives, or the services are due.

        While frames flow the services run every ``SERVICES_PERIOD_S``; without
        frames the loop sleeps up to ``IDLE_WAIT_S`` (nothing spins when nothing
        flows). Right after an answer it polls ``sim_link.LOCKSTEP_POLL_S`` for the next
        frame first. Returns True when a ground station's datagram is waiting.
        """
        flowing = self.last_frame_wall is not None and now - self.last_frame_wall < 0.5
        poll_s = sim_link.LOCKSTEP_POLL_S
        spin = poll_s if now - self._answered_at < poll_s else 0.0
        if spin > 0.0 and self.sitl.wait(spin, spin):
            return False
        timeout = max(0.0, self._svc_t + SERVICES_PERIOD_S - now) if flowing else IDLE_WAIT_S
        sitl_fd = self.sitl.sock.fileno()
        return any(fd != sitl_fd for fd, _ in self._poll.poll(timeout * 1e3))

    def _events(self) -> None:
        for kind, value in self.ap.events:
            if kind == "reached":
                self.services.notify_item_reached(value)
            elif kind == "current":
                self.services.notify_mission_current(value)
            elif kind == "complete":
                self.services.notify_mission_complete()
        self.ap.events.clear()

    def _sitl_silence(self, now: float) -> float:
        """Seconds the SITL has been silent: since its last frame, or since our last answer if that came later
        (a slow control step, such as the first one's kernel loading, is not the SITL's silence)."""
        return now - max(self.last_frame_wall, self._answered_at)

    def _check_sitl(self, now: float) -> None:
        if self.last_frame_wall is None:
            return
        silent = self._sitl_silence(now)
        if silent > self.ap.cfg.sitl_silent_s and not self._silent_warned:
            self._silent_warned = True
            self._statustext(mavlink.MAV_SEVERITY_CRITICAL, f"SITL silent {silent:.1f} s: not commanding")
        elif silent <= self.ap.cfg.sitl_silent_s and self._silent_warned:
            self._silent_warned = False
            self._statustext(mavlink.MAV_SEVERITY_INFO, "SITL back")

    def run(self, duration: float | None = None, exit_on_sitl_loss: float | None = None) -> int:
        wall0, cpu0, steps0 = time.perf_counter(), time.process_time(), self.steps
        self.clock.restart()
        try:
            with profiled("autopilot"):
                return self._run(duration, exit_on_sitl_loss)
        finally:
            self.stages = {**self.clock.summary(self.steps - steps0),
                           "cpu_s": round(time.process_time() - cpu0, 3),
                           "wall_s": round(time.perf_counter() - wall0, 3)}
            if getattr(self, "report", None) is not None:
                self.report["stages"] = self.stages
            write_stages("autopilot", self.stages)

    def _run(self, duration: float | None, exit_on_sitl_loss: float | None) -> int:
        sched = None if self.lockstep else PeriodicSchedule(self.ap.dt)
        try:
            while duration is None or self.ap.t < duration - 1e-9:
                now = time.monotonic()
                self._heartbeat_to_sitl(now)
                ground = False
                if self.lockstep:
                    self.clock.lap("loop")
                    ground = self._wait_lockstep(now)
                    self.clock.lap("wait")
                    self._drain_sitl(timeout=0.0)
                else:
                    frame = self._drain_sitl(timeout=0.0)
                    if frame is not None:
                        self._answer(frame)
                self._events()
                now = time.monotonic()
                if ground or now - self._svc_t >= SERVICES_PERIOD_S:     # ground stations: at most every 2 ms
                    self.clock.lap("loop")
                    self._svc_t = now
                    self.services.update(now)
                    hb = self.services.last_gcs_heartbeat
                    self.ap.gcs_silence(None if hb is None else now - hb)
                    self.clock.lap("services")
                self._check_sitl(now)
                if exit_on_sitl_loss is not None and self.last_frame_wall is not None \
                        and self._sitl_silence(time.monotonic()) > exit_on_sitl_loss:
                    self.say(f"autopilot: SITL gone for {exit_on_sitl_loss:g} s, exiting")
                    return 4
                if sched is not None:
                    self.clock.lap("loop")
                    sched.wait()
                    self.clock.lap("wait")
                    self.ap.jitter_ms = 1e3 * (sched.stats.lateness[-1] if sched.stats.lateness else 0.0)
        except (KeyboardInterrupt, SystemError) as exc:
            if not is_interrupt(exc):
                raise
            return 130
        finally:
            self._report(sched)
            self.gcs.close()
            self.sitl.close()
        return 0

    def _report(self, sched) -> None:
        """Say the final figures on one line and keep them in :attr:`report` (a JSON-ready dict)."""
        w = np.array(self.end.step_wall) * 1e3 if self.end.step_wall else np.zeros(1)
        rep = {"process": "autopilot", "steps": self.steps, "t_end": float(self.ap.t),
               "step_ms": {"p50": float(np.percentile(w, 50)), "p99": float(np.percentile(w, 99)),
                           "max": float(w.max())},
               "loop": None, "estimator": None,
               "bad_packets": int(self.bad_messages + self.sitl.rx_errors), "frames_rejected": int(self.end.rejected),
               "cycle": [[float(t), what] for t, what in self.ap.cycle],
               "touchdown": {k: (v.tolist() if hasattr(v, "tolist") else float(v))
                             for k, v in self.ap.touchdown.items()}}
        s = rep["step_ms"]
        line = (f"autopilot: {self.steps} control steps to t={self.ap.t:.2f} s; step cost p50 {s['p50']:.3f} "
                f"ms, p99 {s['p99']:.3f} ms, max {s['max']:.3f} ms")
        if sched is not None:
            st = sched.stats.summary()
            rep["loop"] = {k: st[k] for k in ("p50_ms", "p99_ms", "max_ms", "overruns", "mean_period_ms",
                                              "mean_wake_interval_ms")}
            line += (f"; loop lateness p50 {st['p50_ms']:.3f} ms, p99 {st['p99_ms']:.3f} ms, max {st['max_ms']:.3f} ms,"
                     f" {st['overruns']} overruns, mean period {st['mean_period_ms']:.4f} ms"
                     f" (mean wake interval {st['mean_wake_interval_ms']:.4f} ms)")
        est = self.ap.estimator.last
        if est is not None:
            st = est.status
            rep["estimator"] = {"kind": self.ap.estimator.kind, "fixes_used": int(st.fixes_used),
                                "fixes_rejected": int(st.fixes_rejected),
                                "last_rejected_reason": st.last_fix_rejected_reason or None}
            line += (f"; estimator {self.ap.estimator.kind}: {st.fixes_used} fixes used, {st.fixes_rejected} rejected"
                     + (f" (last: {st.last_fix_rejected_reason})" if st.last_fix_rejected_reason else ""))
        self.report = rep
        self.say(line)

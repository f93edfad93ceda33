"""The SITL process loop: plant and sensors on one side of a MAVLink UDP link.

Lockstep (deterministic, as fast as the pair can go): frame k (sensors at
t_k) is sent, and the plant advances to t_k+1 only when HIL_ACTUATOR_CONTROLS
answering t_k arrives; the frame is re-sent if no answer comes within
``LOCKSTEP_RESEND_S``. Real time: the plant advances every control period on
absolute wall-clock deadlines under the latest command; when the autopilot is
silent the last command is held for ``silent_hold_s``, then thrust is cut.
Either way, an autopilot silent for ``peer_timeout_s`` ends the run (in lockstep,
``FIRST_ANSWER_TIMEOUT_S`` for the first answer, which waits for the
autopilot's kernels to load), as does a
crash (a touchdown faster than ``crash_touchdown_speed_m_s``, tipping over on
the ground, or the body below it: ``SitlVehicle.crash_reason``).

While it waits for an answer the lockstep loop polls the socket for up to
``sim_link.LOCKSTEP_POLL_S`` after sending a frame (yielding the processor between polls),
then sleeps in ``poll``: while frames flow the answer is caught without a wake-up
from sleep (the pair runs about twice as fast), and when nothing flows nothing
spins. With ``lockstep_speedup`` > 0 the next frame waits until the simulated time
since the first answer is at most that many times the wall time (ArduPilot's
``SIM_SPEEDUP``: a ground station watching a lockstep flight). Row k of
the log is taken with the update (its cable columns from the plant's own step, as
the offline runner takes them) and written after frame k+1 is out, while the
autopilot computes. Each period's wall time is kept per stage
(:class:`runtime.profiling.StageClock`, ``SitlReport.stages``).
"""

from __future__ import annotations

import enum
import sys
import time
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from flightlog.log import CsvLogWriter
from mavlink_contract import sim_link
from runtime.interrupt import interrupt_on_signals, is_interrupt
from runtime.profiling import StageClock, profiled, write_stages
from runtime.timing import PeriodicSchedule
from runtime.udp import MavUdp

from .endpoint import SitlEndpoint
from .vehicle import SitlVehicle


FIRST_ANSWER_TIMEOUT_S = 30.0   # lockstep: s the first answer may take (the autopilot loads, or compiles, its kernels)
STAGES = ("wait", "io", "codec", "plant", "sensors", "log_write", "loop")   # a period, StageClock


class SitlExit(enum.Enum):
    COMPLETED = 0
    AUTOPILOT_SILENT = 4
    CRASHED = 3
    INTERRUPTED = 130


@dataclass
class SitlReport:
    status: SitlExit
    t_end: float
    steps: int
    wall_s: float
    resent_frames: int
    rx_errors: int
    stages: dict | None = None     # us per period of each of STAGES, cpu_s and wall_s of the loop


    @property
    def realtime_factor(self) -> float:
        return self.t_end / self.wall_s if self.wall_s > 0 else float("inf")


class SitlProcess:
    """Holds the vehicle, the link and the log; :meth:`run` is the loop."""

    def __init__(self, vehicle: SitlVehicle, port: int, lockstep: bool = True, duration: float | None = None,
                 log_path: str | None = None, log_meta: dict | None = None, say=print, view=None):
        self.v = vehicle
        self.cfg = vehicle.config
        self.clock = StageClock(STAGES)
        self.link = MavUdp(sim_link.SITL_SYSID, sim_link.SITL_COMPID, bind=("127.0.0.1", port),
                           accept_peer=sim_link.is_autopilot_heartbeat, clock=self.clock)
        self.lockstep = lockstep
        self.duration = duration
        self.say = say
        self.log = CsvLogWriter(log_path, meta=log_meta or {}, est_pos=True, tether=True) if log_path else None
        if view is not None:           # view(vehicle, meta, tee) -> a writer that streams rows on (--view)
            self.log = view(vehicle, log_meta or {}, self.log)
        self.end = SitlEndpoint(vehicle, self.log)
        self.resent = 0
        self._pending_row = None        # lockstep: row k, written while the autopilot computes answer k+1
        self._last_hb = -1.0
        self._silence_reported = False

    # ---------------------------------------------------------------- messages
    def _heartbeat(self, now: float) -> None:
        if now - self._last_hb >= 1.0:
            self._last_hb = now
            self.link.send(self.link.mav.heartbeat_encode(mavlink.MAV_TYPE_GENERIC, mavlink.MAV_AUTOPILOT_INVALID,
                                                          0, 0, mavlink.MAV_STATE_ACTIVE))

    def _statustext(self, severity: int, text: str) -> None:
        self.say(f"sitl: {text}")
        if hasattr(self.log, "event"):
            self.log.event(self.v.t, text)
        self.link.send(self.link.mav.statustext_encode(severity, text[:50].encode()))

    def _write_pending_row(self) -> None:
        row, self._pending_row = self._pending_row, None
        self.end.write_row(row)

    def _crash_check(self) -> bool:
        if not self.v.crashed():
            return False
        self._write_pending_row()
        self.end.log_row()
        self._statustext(mavlink.MAV_SEVERITY_CRITICAL, f"CRASH: {self.v.crash_reason}")
        return True

    # ---------------------------------------------------------------- loops
    def wait_for_autopilot(self, timeout: float) -> bool:
        """Block until the autopilot's first message (its HEARTBEAT) arrives."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.link.recv(timeout=0.1):
                return True
        return False

    def run(self) -> SitlReport:
        wall0, cpu0 = time.perf_counter(), time.process_time()
        k0 = self.v.k
        try:
            with profiled("sitl"):
                status = self._run_lockstep() if self.lockstep else self._run_realtime()
        except (KeyboardInterrupt, SystemError) as exc:
            if not is_interrupt(exc):
                raise
            status = SitlExit.INTERRUPTED
        finally:
            self._write_pending_row()
            if self.log is not None:
                self.log.close()
        wall = time.perf_counter() - wall0
        stages = {**self.clock.summary(self.v.k - k0), "cpu_s": round(time.process_time() - cpu0, 3),
                  "wall_s": round(wall, 3)}
        write_stages("sitl", stages)
        report = SitlReport(status, self.v.t, self.v.k, wall, self.resent,
                            self.link.rx_errors + self.end.bad_fields, stages)
        self.link.close()
        return report

    def _done(self) -> bool:
        return self.duration is not None and self.v.t >= self.duration - 1e-9

    def _send_frame(self) -> list:
        """Frame k (the sensors at t_k) encoded and sent; returns its messages (for a re-send)."""
        clock = self.clock
        frame = self.end.sensor_frame()
        clock.lap("sensors")
        msgs = self.end.encode_frame(frame)
        self.link.send_many(msgs)       # laps "codec", then "io"
        return msgs

    def _run_lockstep(self) -> SitlExit:
        clock, end, v = self.clock, self.end, self.v
        clock.restart()
        frame = self._send_frame()
        sent_at = last_rx = time.monotonic()
        silence_limit = max(self.cfg.peer_timeout_s, FIRST_ANSWER_TIMEOUT_S)    # until the first answer
        speedup, paced_from = self.cfg.lockstep_speedup, None    # (wall, sim) time of the first answer
        while not self._done():
            now = time.monotonic()
            self._heartbeat(now)
            answered = None
            clock.lap("loop")
            poll_s = sim_link.LOCKSTEP_POLL_S
            spin = poll_s if now - sent_at < poll_s else 0.0     # only while the answer is due
            msgs = self.link.recv(timeout=0.05, spin_s=spin)   # laps "wait", "io", "codec"
            for msg in msgs:
                last_rx = now
                r = end.absorb(msg)
                if r is not None and abs(r[0] - v.t) < 0.5e-6:
                    answered = r[1]
            clock.lap("codec")
            if answered is not None:
                silence_limit = self.cfg.peer_timeout_s
                # end.advance(answered), with row k written after frame k+1 is out: while the autopilot computes
                self._pending_row = end.advance_taking_row(answered)
                clock.lap("plant")
                if self._crash_check():
                    return SitlExit.CRASHED
                clock.lap("loop")
                if speedup > 0.0:
                    if paced_from is None:
                        paced_from = (time.monotonic(), v.t)
                    self._pace(paced_from, speedup)
                frame = self._send_frame()
                sent_at = time.monotonic()
                self._write_pending_row()
                clock.lap("log_write")
                continue
            now = time.monotonic()
            if now - last_rx > silence_limit:
                self._statustext(mavlink.MAV_SEVERITY_ERROR,
                                 f"autopilot silent for {silence_limit:g} s at t={self.v.t:.2f} s")
                return SitlExit.AUTOPILOT_SILENT
            if now - sent_at > sim_link.LOCKSTEP_RESEND_S:
                self.link.send_many(frame)     # lost frame or lost answer: ask again
                self.resent += 1
                sent_at = now
        self.end.log_row()
        return SitlExit.COMPLETED

    def _pace(self, paced_from: tuple[float, float], speedup: float) -> None:
        """Sleep until the next frame is due: sim time since the first answer at most ``speedup`` x the wall time."""
        wall0, t0 = paced_from
        wait = wall0 + (self.v.t - t0) / speedup - time.monotonic()
        if wait > 0.0:
            time.sleep(wait)

    def _run_realtime(self) -> SitlExit:
        clock = self.clock
        sched = PeriodicSchedule(self.v.dt)
        u = self.v.initial_input.copy()
        last_cmd = time.monotonic()
        clock.restart()
        while not self._done():
            now = time.monotonic()
            self._heartbeat(now)
            clock.lap("loop")
            for msg in self.link.recv():
                r = self.end.absorb(msg)
                if r is not None:
                    u, last_cmd = r[1], now
                    self._silence_reported = False
            clock.lap("codec")
            silent = now - last_cmd
            if silent > self.cfg.peer_timeout_s and self.link.last_rx and now - self.link.last_rx > self.cfg.peer_timeout_s:
                self._statustext(mavlink.MAV_SEVERITY_ERROR, f"autopilot silent, stopping at t={self.v.t:.2f} s")
                return SitlExit.AUTOPILOT_SILENT
            if silent > self.cfg.silent_hold_s:
                if not self._silence_reported:
                    self._statustext(mavlink.MAV_SEVERITY_WARNING,
                                     f"no actuator command for {self.cfg.silent_hold_s:g} s: thrust cut")
                    self._silence_reported = True
                u = np.array([0.0, 0.0, 0.0, 0.0])
            row = self.end.advance_taking_row(u)
            clock.lap("plant")
            self.end.write_row(row)
            clock.lap("log_write")
            if self._crash_check():
                return SitlExit.CRASHED
            clock.lap("loop")
            self._send_frame()
            sched.wait()
            clock.lap("wait")
        self.end.log_row()
        return SitlExit.COMPLETED


def main_loop(vehicle: SitlVehicle, port: int, lockstep: bool, duration, log_path, meta, connect_timeout=30.0,
              say=None, on_report=None, view=None) -> int:
    """Serve one flight; return the exit status (:class:`SitlExit` value).

    ``on_report(report)`` is called with the final :class:`SitlReport`, also
    when no autopilot came or a signal ended the wait for it. ``view(vehicle,
    meta, tee)`` returns a log writer that gets every row (and passes it on to
    the CSV writer ``tee``): the live 3-D view of ``--view``.
    """
    say = say or (lambda s: print(s, file=sys.stderr, flush=True))
    interrupt_on_signals()
    proc = SitlProcess(vehicle, port, lockstep, duration, log_path, meta, say=say, view=view)
    say(f"sitl: listening on udp 127.0.0.1:{proc.link.port} ({'lockstep' if lockstep else 'real time'})")
    try:
        connected = proc.wait_for_autopilot(connect_timeout)
    except KeyboardInterrupt:
        connected = None
    if connected:
        rep = proc.run()
        say(f"sitl: {rep.status.name.lower()} at t={rep.t_end:.2f} s after {rep.steps} steps, "
            f"{rep.wall_s:.1f} s wall ({rep.realtime_factor:.1f}x real time), {rep.resent_frames} frames re-sent, "
            f"{rep.rx_errors} bad packets")
    else:
        if connected is False:
            say(f"sitl: no autopilot within {connect_timeout:g} s")
        if proc.log is not None:
            proc.log.close()
        rep = SitlReport(SitlExit.AUTOPILOT_SILENT if connected is False else SitlExit.INTERRUPTED,
                         vehicle.t, vehicle.k, 0.0, 0, proc.link.rx_errors)
        proc.link.close()
    if on_report is not None:
        on_report(rep)
    return rep.status.value

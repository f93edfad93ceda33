"""``tiltrotor launch``: start the SITL/autopilot pair on free ports, fly, score, stop.

The pair talks MAVLink over UDP on 127.0.0.1; this command is a ground station
to the autopilot (through :mod:`ground.client`): it waits for the autopilot's
heartbeat, uploads the mission, arms and starts it before the SITL's clock
starts, then lets the SITL fly for ``--duration`` simulated seconds and scores
the SITL's flight log. Each child writes its final figures with
``--report-json`` (:mod:`tiltrotor.report`), which the summary reads.

However launch ends (the flight done, SIGINT, SIGTERM or SIGHUP, an error, a
child exiting early, or launch itself killed: the children get SIGTERM from
the kernel on Linux), both children are stopped: SIGTERM, then SIGKILL after
``STOP_GRACE_S``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

STOP_GRACE_S = 2.0          # s a child has to exit after SIGTERM before it is killed
_PR_SET_PDEATHSIG = 1       # prctl(2) option: a signal for the child when its parent dies


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--mission", metavar="FILE", help="mission to upload and fly (.plan, .waypoints, .yaml)")
    parser.add_argument("--mode", "--controller", dest="mode", default="NLLS", metavar="LAW",
                        help="control law: NLPT, NLLS, PENDULUM, DSTABLE, HINF or a plug-in package.module:Class / "
                             "file.py:Class")
    pace = parser.add_mutually_exclusive_group()
    pace.add_argument("--lockstep", dest="lockstep", action="store_true", default=True)
    pace.add_argument("--realtime", dest="lockstep", action="store_false")
    parser.add_argument("--duration", type=float,
                        help="simulated seconds to fly (default 30; a mission from the ground: until landed and "
                             "disarmed, at most 300)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--estimator", default="lkfui", choices=("lkfui", "kf", "truth"))
    parser.add_argument("--scenario", help="disturbance profile of a scenario (e.g. disturbed)")
    parser.add_argument("--log", metavar="FILE.csv", help="keep the SITL's flight log here")
    parser.add_argument("--gcs", action="append", default=[], help="also send telemetry here (e.g. udpout:127.0.0.1:14550)")
    parser.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds to wait for each process to come up")
    from configuration.presets import add_preset_argument

    add_preset_argument(parser)         # its items go before --set to each child (child_overrides)
    parser.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], dest="overrides",
                        help="any parameter, namespaced as everywhere (vehicle.l=2, sitl.uncertainty=0.3, "
                             "autopilot.gains=thesis): each child gets the files it reads")
    from .view_cmd import add_live_arguments

    add_live_arguments(parser)          # passed to the SITL child, which streams its rows


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# --- the two children ----------------------------------------------------------------


def _die_with_parent():
    """A ``preexec_fn``: on Linux, the child gets SIGTERM when launch dies, even by SIGKILL."""
    if not sys.platform.startswith("linux"):
        return None
    import ctypes

    prctl = ctypes.CDLL(None, use_errno=True).prctl      # loaded before fork: nothing to import in the child
    parent = os.getpid()

    def arm() -> None:
        prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM))
        if os.getppid() != parent:        # the parent died before prctl took effect
            os.kill(os.getpid(), signal.SIGTERM)
    return arm


@dataclass
class Child:
    """One child process, its stderr log and its ``--report-json`` file."""

    name: str
    cmd: list
    log: Path
    report_path: Path
    proc: subprocess.Popen | None = None

    def start(self, env: dict) -> None:
        with open(self.log, "w") as err:
            self.proc = subprocess.Popen(self.cmd + ["--report-json", str(self.report_path)],
                                         stdout=subprocess.DEVNULL, stderr=err, env=env,
                                         preexec_fn=_die_with_parent())

    @property
    def pid(self) -> int | None:
        return None if self.proc is None else self.proc.pid

    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def report(self) -> dict:
        """The child's report with its pid and OS return code ({} if it wrote none)."""
        from .report import read_report

        rep = read_report(self.report_path) or {}
        return {**rep, "pid": self.pid, "returncode": None if self.proc is None else self.proc.returncode}


def stop_all(children, grace: float = STOP_GRACE_S) -> float:
    """SIGTERM every running child, SIGKILL those still running after ``grace`` s; return the seconds taken."""
    t0 = time.monotonic()
    live = [c.proc for c in children if c.running()]
    for p in live:
        with contextlib.suppress(ProcessLookupError):
            p.send_signal(signal.SIGTERM)
    for p in live:
        try:
            p.wait(max(0.0, grace - (time.monotonic() - t0)))
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                p.kill()
            p.wait()
    return time.monotonic() - t0


class Interrupts:
    """While active, SIGTERM and SIGHUP raise KeyboardInterrupt like SIGINT; :meth:`hold` ignores them.

    A second signal while the children are being stopped must not cut the
    stopping short, hence :meth:`hold`.
    """

    def __init__(self):
        self.held = False
        self._old: dict = {}

    def _handler(self, signum, frame):
        if not self.held:
            raise KeyboardInterrupt

    def hold(self) -> None:
        self.held = True

    def __enter__(self) -> "Interrupts":
        for s in (signal.SIGTERM, getattr(signal, "SIGHUP", None), signal.SIGINT):
            if s is not None:
                self._old[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)


def _commands(args, sitl_port: int, gcs_port: int, log_path: str) -> tuple[list, list]:
    """The autopilot's and the SITL's command lines (the autopilot's model follows the scenario's vehicle)."""
    py = [sys.executable, "-m", "tiltrotor.cli"]
    pace = "--lockstep" if args.lockstep else "--realtime"
    ap_cmd = py + ["autopilot", "--sitl-port", str(sitl_port), "--gcs", f"udpout:127.0.0.1:{gcs_port}",
                   "--mode", args.mode, "--estimator", args.estimator, "--exit-on-sitl-loss", "2", pace]
    for g in args.gcs:
        ap_cmd += ["--gcs", g]
    sitl_cmd = py + ["sitl", "--port", str(sitl_port), "--duration", str(args.duration), "--seed", str(args.seed),
                     "--log", log_path, pace]
    if getattr(args, "view", False):
        sitl_cmd.append("--view")
    if getattr(args, "view_save", None):
        sitl_cmd += ["--view-save", os.path.abspath(args.view_save)]
    ap_set, sitl_set = child_overrides(getattr(args, "overrides", []))
    if args.lockstep and args.estimator != "truth":
        # the true state only where the autopilot flies on it, as the offline runner sends it; lockstep re-sends
        # the first frame, which always carries it (the filter's known start), until it is answered
        sitl_set = ["sitl.send_truth=false"] + sitl_set
    if args.scenario:
        from sim.scenario import load_scenario

        sitl_cmd += ["--scenario", args.scenario]
        ap_set = [f"vehicle.{k}={v}" for k, v in load_scenario(args.scenario).vehicle.items()] + ap_set
    for item in ap_set:
        ap_cmd += ["--set", item]
    for item in sitl_set:
        sitl_cmd += ["--set", item]
    return ap_cmd, sitl_cmd


def child_overrides(items) -> tuple[list[str], list[str]]:
    """``--set`` items split per child: each gets the namespaced keys of the files it reads.

    The vehicle's and the receiver's datasheet keys go to both (the autopilot's nominal model,
    its GPS figures); refused at once if a key is unknown, ambiguous or no child reads it.
    """
    import json

    from configuration import AUTOPILOT_GPS_KEYS, COMMAND_FILES, split_set

    per = split_set(items, command="launch")
    ap_files, sitl_files = set(COMMAND_FILES["autopilot"]), set(COMMAND_FILES["sitl"])
    ap, sitl = [], []
    for ns, values in per.items():
        for key, value in values.items():
            item = f"{ns}.{key}={json.dumps(value)}"
            if ns in sitl_files:
                sitl.append(item)
            if ns in ap_files and (ns != "gps" or key in AUTOPILOT_GPS_KEYS):
                ap.append(item)
    return ap, sitl


# --- the flight ----------------------------------------------------------------------


@dataclass
class Flight:
    """What the ground-station side saw: items reached, simulated time, wall time of the SITL's run."""

    reached: list = field(default_factory=list)
    sim_time: float = 0.0
    wall: float = 0.0
    status: int = 0
    mission_complete: bool = False
    armed: bool | None = None
    statustexts: list = field(default_factory=list)
    landed_and_disarmed: bool = False        # the cycle ended: the SITL was stopped on purpose

    def on_message(self, m) -> None:
        kind = m.get_type()
        if kind == "MISSION_ITEM_REACHED":
            self.reached.append(m.seq)
        elif kind == "MISSION_CURRENT" and getattr(m, "mission_state", 0) == 5:     # MISSION_STATE_COMPLETE
            self.mission_complete = True
        elif kind == "HEARTBEAT" and m.type != 6:                                  # not a ground station's
            self.armed = bool(m.base_mode & 128)                                   # MAV_MODE_FLAG_SAFETY_ARMED
        elif kind == "STATUSTEXT":
            self.statustexts.append(str(m.text))
        ms = getattr(m, "time_boot_ms", None)     # the autopilot's time_boot_ms is the simulated time
        if isinstance(ms, int):
            self.sim_time = max(self.sim_time, ms * 1e-3)


class Cycle:
    """The ground station's part of the flight cycle from a landed start, as a pilot flies it.

    Arm once the pre-arm checks pass (retried every ``ARM_RETRY_S``, the refusals' reasons kept),
    start the mission (it takes off first) or take off without one, return to launch once the mission
    is complete, and stop the simulation when the vehicle has landed and disarmed itself.
    """

    ARM_RETRY_S = 0.1
    COMMAND_TIMEOUT_S = 1.0    # each command's wait for its ACK; a silent autopilot is noticed by the watch loop

    def __init__(self, client, flight: Flight, has_mission: bool, timeout: float, say):
        self.client, self.flight, self.has_mission, self.timeout, self.say = client, flight, has_mission, timeout, say
        self.state = "arming"
        self.t0 = time.monotonic()
        self.next_try = 0.0
        self.refusals: list[str] = []
        self.seen_armed = False

    def _command(self, *args):
        """The command's outcome, None if no ACK came within ``COMMAND_TIMEOUT_S`` (tried again next tick)."""
        from ground.client import LinkTimeout

        full, self.client.timeout = self.client.timeout, self.COMMAND_TIMEOUT_S
        try:
            return self.client.command(*args)
        except LinkTimeout:
            return None
        finally:
            self.client.timeout = full

    def tick(self) -> bool:
        """One look at the vehicle; True when the cycle has ended (landed and disarmed)."""
        from ground.client import GroundError
        from pymavlink.dialects.v20 import common as mavlink

        now = time.monotonic()
        if self.state == "arming" and now >= self.next_try:
            out = self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
            if out is None or not out.accepted:
                if out is not None and out.statustexts:
                    self.refusals = out.statustexts
                self.next_try = now + self.ARM_RETRY_S
                if now - self.t0 > self.timeout:
                    why = "; ".join(self.refusals) or ("no COMMAND_ACK" if out is None else out.words)
                    raise GroundError(f"not armable within {self.timeout:g} s: {why}")
                return False
            self.say(f"armed at t = {self.flight.sim_time:.1f} s")
            self.flight.armed = None              # a HEARTBEAT sent before the arm says nothing
            self.state = "taking off"
        if self.state == "taking off":
            cmd = (mavlink.MAV_CMD_MISSION_START, 0.0, 0.0) if self.has_mission else \
                (mavlink.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 0.0, math.nan, math.nan, math.nan, math.nan)
            out = self._command(*cmd)
            if out is not None and not out.accepted:
                raise GroundError(f"take-off refused: {'; '.join(out.statustexts) or out.words}")
            if out is not None:
                self.state = "flying"
        elif self.state == "flying" and self.flight.mission_complete:
            out = self._command(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
            if out is not None and out.accepted:
                self.say(f"mission complete at t = {self.flight.sim_time:.1f} s: RTL")
                self.state = "returning"
        if self.flight.armed:
            self.seen_armed = True
        if self.state in ("flying", "returning") and self.seen_armed and self.flight.armed is False:
            self.say(f"landed and disarmed at t = {self.flight.sim_time:.1f} s")
            self.state = "done"
            return True
        return False


def _connect(client, ap: Child, timeout: float) -> None:
    """Wait for the autopilot's heartbeat, giving up at once if the autopilot exits."""
    from ground.client import GroundError

    end = time.monotonic() + timeout
    full = client.timeout
    try:
        while True:
            client.timeout = max(0.3, min(1.0, end - time.monotonic()))
            try:
                client.connect()
                return
            except GroundError:
                if not ap.running():
                    raise GroundError(f"autopilot exited with status {ap.proc.returncode} before its first "
                                      f"heartbeat (see {ap.log})") from None
                if time.monotonic() >= end:
                    raise
    finally:
        client.timeout = full


def _upload(client, mission, path: str, say) -> None:
    """Upload ``mission`` (raises GroundError on a refusal)."""
    from ground.client import GroundError, mission_result_text
    from pymavlink.dialects.v20 import common as mavlink

    res = client.upload_mission(list(mission.items))
    say(f"mission {path}: {len(mission.items)} items uploaded, MISSION_ACK {mission_result_text(res)}")
    if res != mavlink.MAV_MISSION_ACCEPTED:
        raise GroundError(f"mission refused (MAV_MISSION_RESULT {res})")


def _start_before_the_clock(client) -> None:
    """Airborne spawn: MISSION_START before the first frame, flown from t = 0 (deterministic in lockstep)."""
    from ground.client import GroundError
    from pymavlink.dialects.v20 import common as mavlink

    out = client.command(mavlink.MAV_CMD_MISSION_START, 0.0, 0.0)
    if not out.accepted:
        raise GroundError(f"MISSION_START {out.words}: {'; '.join(out.statustexts)}")


def _watch(client, ap: Child, sitl: Child, flight: Flight, duration: float, show: bool, say,
           cycle: Cycle | None = None) -> None:
    """Pump telemetry until the SITL ends (or the cycle has landed: the SITL is stopped); an autopilot exiting
    first fails the flight."""
    from .progress import progress_bar

    wall0 = time.perf_counter()
    with progress_bar("flying (simulated s)", duration, enabled=show) as advance:
        while sitl.running():
            client.pump(0.05 if cycle is not None else 0.1)
            advance(min(duration, flight.sim_time))
            if not ap.running():
                say(f"autopilot exited during the flight (see {ap.log})")
                flight.status = 1
                break
            if cycle is not None and cycle.tick():
                flight.landed_and_disarmed = True
                client.pump(0.1)                       # the last telemetry, then the SITL writes its log's end
                stop_all([sitl])
                break
    flight.wall = time.perf_counter() - wall0
    if flight.landed_and_disarmed:
        return
    if sitl.proc.returncode not in (0, None):
        say(f"SITL ended with status {sitl.proc.returncode} (see {sitl.log})")
        flight.status = flight.status or 1


def _fly(args, mission, ap: Child, sitl: Child, ports: tuple[int, int], env: dict, say) -> Flight:
    """Start the autopilot, prepare the mission, start the SITL and watch the flight; ports (SITL, GCS)."""
    from ground.client import Client

    sitl_port, gcs_port = ports
    flight = Flight()
    client = Client(f"udpin:127.0.0.1:{gcs_port}", timeout=args.timeout, on_message=flight.on_message)
    try:
        ap.start(env)
        _connect(client, ap, args.timeout)
        say(f"autopilot up (pid {ap.pid}, sysid {client.target[0]}), SITL port {sitl_port}")
        if mission is not None:
            _upload(client, mission, args.mission, say)
        from configuration import sitl_spawn

        landed = sitl_spawn(getattr(args, "overrides", []), args.scenario) == "ground"
        if mission is not None and not landed:
            _start_before_the_clock(client)
        sitl.start(env)
        say(f"SITL started (pid {sitl.pid})")
        cycle = Cycle(client, flight, mission is not None, args.timeout, say) if landed else None
        _watch(client, ap, sitl, flight, args.duration, not args.json, say, cycle)
    finally:
        client.close()
    return flight


def run(args: argparse.Namespace) -> int:
    from ground.client import GroundError
    from ground.missionfile import load_mission

    from configuration import data_path, sitl_spawn
    from configuration.presets import with_preset
    from sim.runner import MISSION_DURATION_AIR_S, MISSION_DURATION_GROUND_S

    args.overrides = with_preset(getattr(args, "preset", None), getattr(args, "overrides", []))  # bad: exit 2
    if args.duration is None:
        ground = sitl_spawn(args.overrides, args.scenario) == "ground"
        args.duration = MISSION_DURATION_GROUND_S if ground and args.mission else MISSION_DURATION_AIR_S
    mission = load_mission(data_path(args.mission)) if args.mission else None    # bad file: exit 2, nothing started
    from .view_cmd import check_live

    check_live(args)                    # no rerun, or --view without a display: exit 2, nothing started
    sitl_port, gcs_port = free_udp_port(), free_udp_port()
    workdir = Path(tempfile.mkdtemp(prefix="tiltrotor-launch-"))
    log_path = args.log or str(workdir / "flight.csv")
    ap_cmd, sitl_cmd = _commands(args, sitl_port, gcs_port, log_path)
    ap = Child("autopilot", ap_cmd, workdir / "autopilot.log", workdir / "autopilot.json")
    sitl = Child("sitl", sitl_cmd, workdir / "sitl.log", workdir / "sitl.json")
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    said: list[str] = []
    out = (lambda s: print(s, file=sys.stderr, flush=True)) if args.json else print

    def say(text: str) -> None:
        said.append(text)
        out(text)

    flight, summary = None, None
    try:
        with Interrupts() as interrupts:
            try:
                flight = _fly(args, mission, ap, sitl, (sitl_port, gcs_port), env, say)
            except GroundError as exc:
                say(f"tiltrotor launch: {exc}")
            except KeyboardInterrupt:
                say("tiltrotor launch: interrupted, stopping both processes")
                return 130
            finally:
                interrupts.hold()
                stop_all([sitl, ap])
        if flight is None or not Path(log_path).exists():
            return 1
        summary = summarize(log_path, flight, sitl.report(), ap.report())
    finally:
        _tidy(workdir, said, log_path if summary is not None else None)
    if args.json:
        print(json.dumps(summary))
    else:
        _table(summary, args)
    return 0 if summary["stable"] else 1


def _tidy(workdir: Path, said: list[str], named_log: str | None) -> None:
    """Remove what launch kept in ``workdir`` that nothing it printed names: the children's logs and reports
    (all kept when a message points at one, e.g. a child that failed) and the flight log unless it is
    ``named_log``, the one the summary names (no ``--log``); then the directory, once empty."""
    if any(str(workdir) in text for text in said):
        return
    for path in workdir.iterdir():
        if str(path) != named_log:
            path.unlink(missing_ok=True)
    with contextlib.suppress(OSError):
        workdir.rmdir()


# --- the summary ---------------------------------------------------------------------


def score(log_path: str, swing_after: float = 5.0, gamma_eq=None) -> dict:
    """Tracking MSE (where the autopilot published a reference), load swing and estimator quantiles.

    The swing is about ``gamma_eq`` (the SITL's equilibrium, as the offline runner scores it), else about the
    median angle while the load hangs after ``swing_after``.
    """
    from flightlog.log import read_log
    from sim import metrics

    log = read_log(log_path)
    t, x = log.t, log.x
    have_ref = np.all(np.isfinite(log.ref_pos), axis=1)
    e = x[have_ref, :3] - log.ref_pos[have_ref]
    nan4 = {k: float("nan") for k in ("x", "y", "z", "psi")}
    mse = metrics.mse(t[have_ref], x[have_ref, :10], log.ref_pos[have_ref], log.ref_psi[have_ref]) \
        if have_ref.any() else nan4
    sel = t >= swing_after
    hanging = log.load_hanging              # about the load's rest while it hangs, not lying on the ground
    if hanging is not None:
        sel = sel & hanging
    if gamma_eq is not None:
        g_eq = np.asarray(gamma_eq, float)
    else:
        g_eq = np.median(x[sel, 8:10], axis=0) if sel.any() else np.zeros(2)
    swing = metrics.max_swing(t, x[:, :10], g_eq, swing_after, hanging)
    est = metrics.estimation_quantiles(t, x[:, :3], log.est_pos, after=2.0) if log.est_pos is not None else {}
    stable = bool(np.all(np.isfinite(x)) and (len(e) == 0 or np.max(np.abs(e)) < 20.0) and np.all(x[:, 2] >= 0.0))
    return {"mse": mse, "max_swing": swing, "est_err": est,
            "t_end": float(t[-1]), "stable": stable}


def jitter_ms(ap_report: dict) -> dict:
    """Step cost (every run) and loop lateness (real time) of the autopilot's report, in ms."""
    out = {}
    step = ap_report.get("step_ms") or {}
    for key in ("p50", "p99"):
        if step.get(key) is not None:
            out[f"step_{key}"] = step[key]
    loop = ap_report.get("loop") or {}
    for key in ("p50", "p99", "max"):
        if loop.get(f"{key}_ms") is not None:
            out[f"late_{key}"] = loop[f"{key}_ms"]
    return out


def summarize(log_path: str, flight: Flight, sitl_report: dict, ap_report: dict) -> dict:
    """The flight's scores (:func:`score`) with the children's reports."""
    summary = score(log_path, gamma_eq=sitl_report.get("gamma_eq"))
    summary["items_reached"] = sorted(set(flight.reached))
    rtf = sitl_report.get("realtime_factor")
    summary["realtime_factor"] = rtf if rtf is not None else (summary["t_end"] / flight.wall if flight.wall > 0
                                                                else None)
    summary["jitter_ms"] = jitter_ms(ap_report)
    summary["log"] = log_path
    summary["stable"] = summary["stable"] and flight.status == 0
    summary["processes"] = {"sitl": sitl_report, "autopilot": ap_report}
    cycle = cycle_scores(log_path, ap_report, sitl_report.get("gamma_eq"))
    if cycle is not None:
        summary["cycle"] = cycle
    return summary


def cycle_scores(log_path: str, ap_report: dict, gamma_eq=None) -> dict | None:
    """Phase times, lift-off swing, touchdown speed and landing error of a flight from the ground (else None)."""
    from flightlog.log import read_log
    from sim import metrics

    log = read_log(log_path)
    if log.tether is None or not ap_report.get("cycle"):
        return None
    if gamma_eq is None:
        hanging = (log.tether[:, 1] > 0.5) & (log.x[:, 2] > 1.0)
        gamma_eq = np.median(log.x[hanging, 8:10], axis=0) if hanging.any() else np.zeros(2)
    out = metrics.flight_cycle(log.t, log.x[:, :10], log.x[:, 10:20], log.tether, log.ref_pos, gamma_eq,
                               ap_report["cycle"])
    td = ap_report.get("touchdown") or {}
    out["landing_error_estimate_m"] = td.get("error_m", float("nan"))
    return out


def _table(s: dict, args) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"{args.mission or 'hold'} - {args.mode} on {args.estimator}, "
                    f"{'lockstep' if args.lockstep else 'real time'}, seed {args.seed}")
    t.add_column("metric")
    t.add_column("value", justify="right")
    m = s["mse"]
    t.add_row("tracking MSE x, y, z (m²)", f"{m['x']:.3e}  {m['y']:.3e}  {m['z']:.3e}")
    t.add_row("tracking MSE ψ (rad²)", f"{m['psi']:.3e}")
    t.add_row("max load swing γ1, γ2 after 5 s, hanging (deg)", f"{s['max_swing']['g1']:.2f}  {s['max_swing']['g2']:.2f}")
    if s["est_err"]:
        e = s["est_err"]
        t.add_row("estimation error 95 % x, y, z (m)", "  ".join(f"{e['p95'][k]:.3f}" for k in "xyz"))
        t.add_row("estimation error 99.8 % x, y, z (m)", "  ".join(f"{e['p998'][k]:.3f}" for k in "xyz"))
    j = s["jitter_ms"]
    if "late_p99" in j:
        t.add_row("loop lateness p50 / p99 / max (ms)", f"{j['late_p50']:.3f} / {j['late_p99']:.3f} / {j.get('late_max', float('nan')):.3f}")
    if "step_p50" in j:
        t.add_row("control step cost p50 / p99 (ms)", f"{j['step_p50']:.3f} / {j.get('step_p99', float('nan')):.3f}")
    sr, ar = s["processes"]["sitl"], s["processes"]["autopilot"]
    t.add_row("frames re-sent", f"{sr.get('resent_frames', '-')}")
    t.add_row("bad packets SITL / autopilot", f"{sr.get('bad_packets', '-')} / {ar.get('bad_packets', '-')}")
    est = ar.get("estimator") or {}
    if est:
        t.add_row("estimator fixes used / rejected", f"{est['fixes_used']} / {est['fixes_rejected']}")
    t.add_row("mission items reached", ", ".join(map(str, s["items_reached"])) or "-")
    c = s.get("cycle")
    if c:
        names = {"armed": "armed", "takeoff": "take-off", "load_liftoff": "load lift-off", "takeoff_done": "take-off done",
                 "mission": "mission", "rtl": "RTL", "land": "LAND", "vehicle_touchdown": "touchdown",
                 "touchdown_detected": "landed (detector)", "disarmed": "disarmed"}
        t.add_row("phases (simulated s)", "\n".join(f"{names.get(k, k)} {v:.2f}" for k, v in c["phases_s"].items()))
        t.add_row("lift-off swing, 10 s after lift-off (deg)", f"{c['liftoff_swing_deg']:.2f}")
        t.add_row("touchdown speed (m/s)", f"{c['touchdown_speed_m_s']:.3f}")
        t.add_row("landing error true / estimated (m)",
                  f"{c['landing_error_m']:.3f} / {c['landing_error_estimate_m']:.3f}")
    rtf = s["realtime_factor"]
    t.add_row("simulated / wall (real-time factor)", f"{s['t_end']:.1f} s, " + (f"{rtf:.1f}x" if rtf else "-"))
    t.add_row("stable", "yes" if s["stable"] else "NO")
    t.add_row("flight log", s["log"])
    Console().print(t)

"""``tiltrotor launch``: start the SITL/autopilot pair on free ports, fly, score, stop.

The pair talks MAVLink over UDP on 127.0.0.1; this command is a ground station
to the autopilot (through :mod:`ground.client`): it waits for the autopilot's
heartbeat, uploads the mission, arms and starts it before the SITL's clock
starts, then lets the SITL fly for ``--duration`` simulated seconds and scores
the SITL's flight log.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--mission", metavar="FILE", help="mission to upload and fly (.plan, .waypoints, .yaml)")
    parser.add_argument("--mode", default="NLLS", help="control law: NLPT, NLLS, PENDULUM, DSTABLE, HINF")
    pace = parser.add_mutually_exclusive_group()
    pace.add_argument("--lockstep", dest="lockstep", action="store_true", default=True)
    pace.add_argument("--realtime", dest="lockstep", action="store_false")
    parser.add_argument("--duration", type=float, default=30.0, help="simulated seconds to fly")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--estimator", default="lkfui", choices=("lkfui", "kf", "truth"))
    parser.add_argument("--scenario", help="disturbance profile of a scenario (e.g. disturbed)")
    parser.add_argument("--log", metavar="FILE.csv", help="keep the SITL's flight log here")
    parser.add_argument("--gcs", action="append", default=[], help="also send telemetry here (e.g. udpout:127.0.0.1:14550)")
    parser.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds to wait for each process to come up")


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen | None, timeout: float = 5.0) -> None:
    if proc is None or proc.poll() is not None:
        return
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout)


def score(log_path: str, swing_after: float = 5.0) -> dict:
    """Tracking MSE (where the autopilot published a reference), load swing and estimator quantiles."""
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
    g_eq = np.median(x[sel, 8:10], axis=0) if sel.any() else np.zeros(2)
    swing = metrics.max_swing(t, x[:, :10], g_eq, swing_after)
    est = metrics.estimation_quantiles(t, x[:, :3], log.est_pos, after=2.0) if log.est_pos is not None else {}
    stable = bool(np.all(np.isfinite(x)) and (len(e) == 0 or np.max(np.abs(e)) < 20.0) and np.all(x[:, 2] >= 0.0))
    return {"mse": mse, "max_swing": swing, "est_err": est,
            "t_end": float(t[-1]), "stable": stable}


def run(args: argparse.Namespace) -> int:
    from ground.client import Client, GroundError, mission_result_text
    from ground.missionfile import load_mission
    from pymavlink.dialects.v20 import common as mavlink

    from .progress import progress_bar

    mission = load_mission(args.mission) if args.mission else None      # bad file: exit 2, nothing started
    sitl_port, gcs_port = free_udp_port(), free_udp_port()
    workdir = Path(tempfile.mkdtemp(prefix="tiltrotor-launch-"))
    log_path = args.log or str(workdir / "flight.csv")
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    py = [sys.executable, "-m", "tiltrotor.cli"]
    ap_cmd = py + ["autopilot", "--sitl-port", str(sitl_port), "--gcs", f"udpout:127.0.0.1:{gcs_port}",
                   "--mode", args.mode, "--estimator", args.estimator, "--exit-on-sitl-loss", "2",
                   "--lockstep" if args.lockstep else "--realtime"]
    for g in args.gcs:
        ap_cmd += ["--gcs", g]
    sitl_cmd = py + ["sitl", "--port", str(sitl_port), "--duration", str(args.duration), "--seed", str(args.seed),
                     "--log", log_path, "--lockstep" if args.lockstep else "--realtime"]
    if args.scenario:
        from sim.scenario import load_scenario

        sitl_cmd += ["--scenario", args.scenario]
        for k, v in load_scenario(args.scenario).vehicle.items():   # the autopilot's nominal model matches
            ap_cmd += ["--set", f"{k}={v}"]
    say = (lambda s: print(s, file=sys.stderr, flush=True)) if args.json else print
    ap_err = open(workdir / "autopilot.log", "w")
    sitl_err = open(workdir / "sitl.log", "w")
    ap = sitl = None
    client = Client(f"udpin:127.0.0.1:{gcs_port}", timeout=args.timeout)
    reached: list[int] = []
    sim_time = [0.0]                      # the autopilot's time_boot_ms is the simulated time

    def on_message(m) -> None:
        if m.get_type() == "MISSION_ITEM_REACHED":
            reached.append(m.seq)
        ms = getattr(m, "time_boot_ms", None)
        if isinstance(ms, int):
            sim_time[0] = max(sim_time[0], ms * 1e-3)

    client.on_message = on_message
    status = 0
    try:
        ap = subprocess.Popen(ap_cmd, stdout=subprocess.DEVNULL, stderr=ap_err, env=env)
        client.connect()
        say(f"autopilot up (sysid {client.target[0]}), SITL port {sitl_port}")
        if mission is not None:
            res = client.upload_mission(list(mission.items))
            say(f"mission {args.mission}: {len(mission.items)} items uploaded, MISSION_ACK {mission_result_text(res)}")
            if res != mavlink.MAV_MISSION_ACCEPTED:
                raise GroundError(f"mission refused (MAV_MISSION_RESULT {res})")
            for cmd, p in ((mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,)), (mavlink.MAV_CMD_MISSION_START, (0, 0))):
                out = client.command(cmd, *p)
                if not out.accepted:
                    raise GroundError(f"{out.words}")
        wall0 = time.perf_counter()
        sitl = subprocess.Popen(sitl_cmd, stdout=subprocess.DEVNULL, stderr=sitl_err, env=env)
        with progress_bar("flying (simulated s)", args.duration, enabled=not args.json) as advance:
            while sitl.poll() is None:
                client.pump(0.1)
                advance(min(args.duration, sim_time[0]))
                if ap.poll() is not None:
                    say("autopilot exited during the flight")
                    status = 1
                    break
        wall = time.perf_counter() - wall0
        if sitl.returncode not in (0, None):
            say(f"SITL ended with status {sitl.returncode} (see {workdir / 'sitl.log'})")
            status = status or 1
    except GroundError as exc:
        say(f"tiltrotor launch: {exc}")
        status = 1
    except KeyboardInterrupt:
        say("tiltrotor launch: interrupted, stopping both processes")
        status = 130
    finally:
        _stop(sitl)
        _stop(ap)
        client.close()
        ap_err.close()
        sitl_err.close()
    if status == 130 or not Path(log_path).exists():
        return status or 1
    summary = score(log_path)
    summary["items_reached"] = sorted(set(reached))
    summary["realtime_factor"] = _sitl_rtf(workdir / "sitl.log") or (summary["t_end"] / wall if wall > 0 else None)
    summary["jitter_ms"] = _jitter(workdir / "autopilot.log")
    summary["log"] = log_path
    summary["stable"] = summary["stable"] and status == 0
    if args.json:
        print(json.dumps(summary))
    else:
        _table(summary, args)
    return 0 if summary["stable"] else 1


def _sitl_rtf(path: Path) -> float | None:
    """The SITL loop's own real-time factor (simulated / wall seconds, start-up excluded)."""
    import re

    m = re.search(r"\(([\d.]+)x real time\)", path.read_text() if path.exists() else "")
    return float(m.group(1)) if m else None


def _jitter(path: Path) -> dict:
    """The autopilot's exit report: step cost (lockstep) or loop lateness (real time), in ms."""
    import re

    text = path.read_text() if path.exists() else ""
    out = {}
    for key, pat in (("step_p50", r"step cost p50 ([\d.]+)"), ("step_p99", r"step cost p50 [\d.]+ ms, p99 ([\d.]+)"),
                     ("late_p50", r"lateness p50 ([\d.]+)"), ("late_p99", r"lateness p50 [\d.]+ ms, p99 ([\d.]+)"),
                     ("late_max", r"p99 [\d.]+ ms, max ([\d.]+) ms, \d+ overruns")):
        m = re.search(pat, text)
        if m:
            out[key] = float(m.group(1))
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
    t.add_row("max load swing γ1, γ2 after 5 s (deg)", f"{s['max_swing']['g1']:.2f}  {s['max_swing']['g2']:.2f}")
    if s["est_err"]:
        e = s["est_err"]
        t.add_row("estimation error 95 % x, y, z (m)", "  ".join(f"{e['p95'][k]:.3f}" for k in "xyz"))
        t.add_row("estimation error 99.8 % x, y, z (m)", "  ".join(f"{e['p998'][k]:.3f}" for k in "xyz"))
    j = s["jitter_ms"]
    if "late_p99" in j:
        t.add_row("loop lateness p50 / p99 / max (ms)", f"{j['late_p50']:.3f} / {j['late_p99']:.3f} / {j.get('late_max', float('nan')):.3f}")
    if "step_p50" in j:
        t.add_row("control step cost p50 / p99 (ms)", f"{j['step_p50']:.3f} / {j.get('step_p99', float('nan')):.3f}")
    t.add_row("mission items reached", ", ".join(map(str, s["items_reached"])) or "-")
    t.add_row("simulated / wall (real-time factor)", f"{s['t_end']:.1f} s, {s['realtime_factor']:.1f}x")
    t.add_row("stable", "yes" if s["stable"] else "NO")
    t.add_row("flight log", s["log"])
    Console().print(t)

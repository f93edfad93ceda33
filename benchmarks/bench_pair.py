"""Lockstep end-to-end speed of the SITL/autopilot pair (issue 14 goal: real-time factor >= 30).

Flies the square mission with NLLS on the LKFUI through ``tiltrotor launch``
(``--duration 60 --json``) and reports the SITL loop's real-time factor
(simulated / wall seconds, process start-up excluded), the autopilot's
control-step cost, and where each process's control period goes: its loop's
wall time per period split by stage (``runtime.profiling.StageClock``, written
by both children to ``TILTROTOR_STAGES_DIR``):

- SITL: ``wait`` (for the answer), ``io`` (recvfrom/sendto), ``codec`` (bytes <->
  messages <-> values), ``plant`` (the vehicle's update, which also gives the log row's
  values), ``sensors`` (the frame's readings), ``log_write`` (the CSV writer, done while
  the autopilot computes), ``loop`` (the rest);
- autopilot: ``wait`` (for the frame), ``io``, ``codec``, ``control`` (the control
  step), ``services`` (the ground-station services and telemetry), ``loop``.

The autopilot's figures cover its whole run, also the seconds before the SITL
starts (mission upload) and the first step's cached-kernel loading, so its
per-period waits include them; ``cpu_us`` is each process's CPU time per period
(``time.process_time``). ``--runs N`` flies N times and reports the best real-time
factor with its breakdown (the machine is shared). The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GOAL_RTF = 30.0


def fly() -> dict:
    """One launch: its real-time factor, step cost and both processes' stage breakdowns."""
    with tempfile.TemporaryDirectory(prefix="bench-pair-") as stages_dir:
        env = dict(os.environ, PYTHONPATH=str(ROOT), TILTROTOR_STAGES_DIR=stages_dir)
        out = subprocess.run([sys.executable, "-m", "tiltrotor.cli", "launch", "--mission", "missions/square.plan",
                              "--duration", "60", "--json"], cwd=ROOT, env=env, capture_output=True, text=True,
                             timeout=600)
        if out.returncode != 0 and not out.stdout.strip():
            raise SystemExit(f"launch failed ({out.returncode}):\n{out.stderr[-2000:]}")
        data = json.loads(out.stdout)
        stages = {}
        for name in ("sitl", "autopilot"):
            path = Path(stages_dir) / f"{name}-stages.json"
            if path.exists():
                s = json.loads(path.read_text(encoding="utf-8"))
                s["cpu_us"] = round(s["cpu_s"] / max(s["periods"], 1) * 1e6, 1)
                stages[name] = s
    return {"realtime_factor": data["realtime_factor"], "step_p50_ms": data["jitter_ms"].get("step_p50"),
            "step_p99_ms": data["jitter_ms"].get("step_p99"), "sim_s": data["t_end"], "stable": data["stable"],
            "loadavg_1min": os.getloadavg()[0], "stages": stages}


def _line(name: str, s: dict) -> str:
    parts = [f"{k[:-3]} {v:.0f}" for k, v in s.items() if k.endswith("_us") and k not in ("total_us", "cpu_us")]
    return (f"  {name:9s} {s['total_us']:6.0f} us/period wall = " + ", ".join(parts)
            + f"; CPU {s['cpu_us']:.0f} us/period ({s['cpu_s']:.2f} s of {s['wall_s']:.2f} s)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1, help="flights; the best real-time factor is reported")
    runs = [fly() for _ in range(max(ap.parse_args().runs, 1))]
    res = max(runs, key=lambda r: r["realtime_factor"] or 0.0)
    res["runs_rtf"] = [round(r["realtime_factor"] or 0.0, 2) for r in runs]
    res["goal_rtf"], res["goal_met"] = GOAL_RTF, bool((res["realtime_factor"] or 0.0) >= GOAL_RTF)
    print(f"lockstep pair: {res['sim_s']:.0f} s simulated at {res['realtime_factor']:.1f}x real time "
          f"(runs {res['runs_rtf']}; goal >= {GOAL_RTF:.0f}x: {'met' if res['goal_met'] else 'NOT met'}); "
          f"autopilot step p50 {res['step_p50_ms']:.3f} ms, p99 {res['step_p99_ms']:.3f} ms; "
          f"load {res['loadavg_1min']:.2f}")
    for name, s in res["stages"].items():
        print(_line(name, s))
    print(json.dumps(res))


if __name__ == "__main__":
    main()

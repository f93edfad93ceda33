"""Lockstep end-to-end speed of the SITL/autopilot pair (goal: real-time factor >= 10).

Flies the square mission with NLLS on the LKFUI through ``tiltrotor launch`` and
reports the SITL loop's real-time factor (simulated / wall seconds, process
start-up excluded) and the autopilot's control-step cost. Last line: JSON.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-m", "tiltrotor.cli", "launch", "--mission", "missions/square.plan",
                          "--duration", "60", "--json"], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=600)
    data = json.loads(out.stdout)
    res = {"realtime_factor": data["realtime_factor"], "step_p50_ms": data["jitter_ms"].get("step_p50"),
           "step_p99_ms": data["jitter_ms"].get("step_p99"), "sim_s": data["t_end"], "stable": data["stable"],
           "loadavg_1min": os.getloadavg()[0]}
    print(f"lockstep pair: {res['sim_s']:.0f} s simulated at {res['realtime_factor']:.1f}x real time; "
          f"autopilot step p50 {res['step_p50_ms']} ms, p99 {res['step_p99_ms']} ms; load {res['loadavg_1min']:.2f}")
    print(json.dumps(res))


if __name__ == "__main__":
    main()

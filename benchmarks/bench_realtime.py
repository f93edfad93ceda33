"""Real-time pacing of the pair: 60 s at 100 Hz on absolute deadlines.

Reports the autopilot loop's mean period over its deadlines (goal 10.000 ms within 0.01 ms:
no drift; the mean gap between wake-ups, which a skipped deadline lengthens, is reported too),
the p50 / p99 / max lateness of its wake-ups against the deadlines and the overrun
count (goal on an idle machine: p99 <= 2 ms), with the machine's load average.
Last line: JSON.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main(duration: float = 60.0) -> None:
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    load_before = os.getloadavg()[0]
    out = subprocess.run([sys.executable, "-m", "tiltrotor.cli", "launch", "--realtime", "--duration", str(duration),
                          "--mission", "missions/square.plan", "--json"], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=duration * 3 + 120)
    data = json.loads(out.stdout)
    log_dir = Path(data["log"]).parent
    text = (log_dir / "autopilot.log").read_text()
    m = re.search(r"lateness p50 ([\d.]+) ms, p99 ([\d.]+) ms, max ([\d.]+) ms, (\d+) overruns, mean period ([\d.]+) ms"
                  r" \(mean wake interval ([\d.]+) ms\)", text)
    res = {"duration_s": duration, "p50_ms": float(m.group(1)), "p99_ms": float(m.group(2)),
           "max_ms": float(m.group(3)), "overruns": int(m.group(4)), "mean_period_ms": float(m.group(5)),
           "mean_wake_interval_ms": float(m.group(6)),
           "sim_s": data["t_end"], "stable": data["stable"], "loadavg_1min_before": load_before,
           "loadavg_1min_after": os.getloadavg()[0], "cpus": os.cpu_count()}
    print(f"real time, {duration:g} s: mean period {res['mean_period_ms']:.4f} ms, lateness p50 {res['p50_ms']:.3f} / "
          f"p99 {res['p99_ms']:.3f} / max {res['max_ms']:.3f} ms, {res['overruns']} overruns, "
          f"load {load_before:.2f} -> {res['loadavg_1min_after']:.2f} on {res['cpus']} cores")
    print(json.dumps(res))


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 60.0)

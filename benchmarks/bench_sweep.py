"""Monte Carlo speed and robustness: NLLS on `square` with masses and inertias drawn within +-30 %.

Goals: 1000 runs in under 4 minutes on this machine's cores (issue 14), and at least 95 % of the
runs stable. Runs on every core (`tiltrotor sweep`, one process per core). Last line: JSON.

    .venv/bin/python benchmarks/bench_sweep.py [RUNS]      # default 1000
"""

from __future__ import annotations

import json
import os
import sys
import time

from tiltrotor.sweep_cmd import sweep

GOAL_WALL_S_PER_1000 = 240.0


def main(runs: int = 1000) -> None:
    cores = os.cpu_count() or 1
    t0 = time.perf_counter()
    out = sweep("square", "nlls", runs, cores, None, None, ["uncertainty=0.3"])
    wall = time.perf_counter() - t0
    goal = GOAL_WALL_S_PER_1000 * runs / 1000
    res = {"runs": runs, "cores": cores, "stable": out["stable"], "unstable_seeds": out["unstable_seeds"],
           "mse_x_mean": out["spread"]["mse.x"]["mean"], "mse_x_max": out["spread"]["mse.x"]["max"],
           "swing_g2_max_deg": out["spread"]["max_swing.g2"]["max"], "wall_s": round(wall, 1),
           "wall_s_per_run": round(wall / runs, 3), "goal_wall_s": goal, "goal_met": wall < goal,
           "loadavg_1min": round(os.getloadavg()[0], 2)}
    print(f"NLLS square +-30 %: {res['stable']} of {runs} stable in {res['wall_s']} s on {cores} cores "
          f"(goal < {goal:.0f} s); MSE x mean {res['mse_x_mean']:.4f} max {res['mse_x_max']:.4f} m^2; "
          f"worst gamma_2 swing {res['swing_g2_max_deg']:.2f} deg")
    print(json.dumps(res))


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 1000)

"""Monte Carlo robustness: NLLS on `square` with masses and inertias drawn within +-30 % (100 seeds).

Goal: at least 95 of 100 runs stable. Runs on every core; takes a few minutes. Last line: JSON.
"""

from __future__ import annotations

import json
import os
import sys
import time

from tiltrotor.sweep_cmd import sweep


def main(runs: int = 100) -> None:
    t0 = time.perf_counter()
    out = sweep("square", "nlls", runs, os.cpu_count() or 1, None, None, ["uncertainty=0.3"])
    res = {"runs": runs, "stable": out["stable"], "unstable_seeds": out["unstable_seeds"],
           "mse_x_mean": out["spread"]["mse.x"]["mean"], "mse_x_max": out["spread"]["mse.x"]["max"],
           "swing_g2_max_deg": out["spread"]["max_swing.g2"]["max"], "wall_s": round(time.perf_counter() - t0, 1)}
    print(f"NLLS square +-30 %: {res['stable']} of {runs} stable; MSE x mean {res['mse_x_mean']:.4f} "
          f"max {res['mse_x_max']:.4f} m^2; worst gamma_2 swing {res['swing_g2_max_deg']:.2f} deg")
    print(json.dumps(res))


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 100)

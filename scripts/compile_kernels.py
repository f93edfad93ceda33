"""Compile every per-step kernel into the on-disk cache now (`make` runs this once after installing).

The kernels (dynamics/jit.py) compile at their first call, about a minute and a half in all from a
cold cache; flying these short offline flights once makes every later flight, test and process load
them from the cache instead (about half a second). Prints the time it took.

    .venv/bin/python scripts/compile_kernels.py
"""

from __future__ import annotations

import dataclasses
import time

from dynamics.jit import mark_compiled
from sim.runner import run_scenario
from sim.scenario import load_scenario

#: (scenario, estimator, simulated seconds): the rod and the cable (slack, ground contact), the LKFUI
#: and the classic KF, the cascade (the linear laws have no kernels).
FLIGHTS = (("hover", "truth", 0.5), ("gps", "lkfui", 1.2), ("gps", "kf", 1.2), ("ground-cycle", "lkfui", 4.0))


def main() -> None:
    t0 = time.perf_counter()
    for scenario, estimator, duration in FLIGHTS:
        run_scenario(dataclasses.replace(load_scenario(scenario), duration=duration), estimator=estimator)
    mark_compiled()
    print(f"kernels compiled and cached in {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()

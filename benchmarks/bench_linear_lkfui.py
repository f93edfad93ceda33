"""The linear modes on the LKFUI estimate (issue 15, noise-aware designs): tracking and thrust inside its limits.

For each gain file (default: the ones the autopilot flies, ``params/autopilot.yaml``), flies offline,
as the lockstep pair would:

* a 60 s hover on the LKFUI (the ``hover`` scenario flown 60 s: ``tiltrotor sim hover --controller LAW --gains FILE
  --estimator lkfui --duration 60``);
* the square mission from an airborne start for 60 s (``tiltrotor sim missions/square.plan --mode LAW --gains
  FILE --set sitl.spawn=air --duration 60``), whose yaw turns 90 deg
  at each corner;

and reports per flight: stable (and why not), MSE x / y / z (m^2) and ``thrust_inside_limits`` (the fraction of
control periods with both rotor thrusts off their limits). Issue 15's goal for a noise-aware design: both flights
flown, thrust inside its limits in >= 99.9 % of the periods, MSE below the current variants'. The last line is
one JSON object.

    .venv/bin/python benchmarks/bench_linear_lkfui.py [--dstable FILE] [--hinf FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings

GOAL_INSIDE = 0.999


def _flight(res) -> dict:
    s = res.summary()
    out = {"stable": s["stable"], "t_end": s["t_end"], "mse": {k: s["mse"][k] for k in ("x", "y", "z")},
           "thrust_inside_limits": s["thrust_inside_limits"]}
    if not s["stable"]:
        out["reason"] = s["reason"]
    return out


def main(argv: list[str]) -> dict:
    from dataclasses import replace

    from configuration import load_config
    from sim.runner import run_mission, run_scenario
    from sim.scenario import load_scenario

    ap = load_config(command="sim").autopilot
    parser = argparse.ArgumentParser()
    parser.add_argument("--dstable", default=str(ap.dstable_gains), help="D-stable gain file")
    parser.add_argument("--hinf", default=str(ap.hinf_gains), help="H-infinity gain file")
    args = parser.parse_args(argv)
    out: dict = {"goal_thrust_inside": GOAL_INSIDE, "laws": {}}
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for law, gains in (("dstable", args.dstable), ("hinf", args.hinf)):
            hover = run_scenario(replace(load_scenario("hover"), duration=60.0), law, gains=gains, estimator="lkfui")
            mission = run_mission("missions/square.plan", law, duration=60.0, gains=gains, overrides=["sitl.spawn=air"])
            rec = {"gains": gains, "hover": _flight(hover), "mission": _flight(mission)}
            rec["goal_met"] = all(f["stable"] and f["thrust_inside_limits"] >= GOAL_INSIDE
                                  for f in (rec["hover"], rec["mission"]))
            out["laws"][law] = rec
            print(f"{law} ({gains}): hover {rec['hover']}, mission {rec['mission']}", file=sys.stderr)
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    out["loadavg_1min"] = round(os.getloadavg()[0], 2)
    return out


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1:])))

"""The linear modes on the LKFUI estimate (issue 15, noise-aware designs): tracking and thrust inside its limits.

For each gain file (default: the ones the autopilot flies, ``params/autopilot.yaml``), flies offline,
as the lockstep pair would:

* a 60 s hover on the LKFUI (the ``hover`` scenario flown 60 s: ``tiltrotor sim hover --controller LAW --gains FILE
  --estimator lkfui --duration 60``);
* the square mission from an airborne start for 60 s (``tiltrotor sim missions/square.plan --mode LAW --gains
  FILE --set sitl.spawn=air --duration 60``), whose yaw turns 90 deg
  at each corner;

with seeds 0 .. N-1 (``--seeds N``, default 1: the seed of those commands), and reports per flight and seed:
stable (and why not), MSE x / y / z (m^2) and ``thrust_inside_limits`` (the fraction of control periods with both
rotor thrusts off their limits); with ``--seeds`` > 1 also the mean MSE over the seeds and the smallest fraction.
``--variants`` flies the previous variants too (the gains the modes flew when issue 15 was filed,
:data:`VARIANTS`) and states, per flight and axis, whether the mode's gain tracks better (its mean MSE below the
variant's). Issue 15's goal for a noise-aware design: both flights flown, thrust inside its limits in >= 99.9 %
of the periods, MSE below the variants'. The last line is one JSON object.

    .venv/bin/python benchmarks/bench_linear_lkfui.py [--dstable FILE] [--hinf FILE] [--seeds N] [--variants]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings

import numpy as np

GOAL_INSIDE = 0.999
AXES = ("x", "y", "z")
#: The gain files the linear modes flew when issue 15 was filed (largest position gains 62 and 56 N/m).
VARIANTS = {"dstable": "params/gains_dstable_a1_c40_r80.yaml", "hinf": "params/gains_hinf_a1_c40_r20.yaml"}


def _flight(res) -> dict:
    s = res.summary()
    out = {"stable": s["stable"], "t_end": s["t_end"], "mse": {k: s["mse"][k] for k in AXES},
           "thrust_inside_limits": s["thrust_inside_limits"]}
    if not s["stable"]:
        out["reason"] = s["reason"]
    return out


def _fly(law: str, gains: str, seed: int) -> dict:
    """The hover and the mission of one gain file and seed."""
    from dataclasses import replace

    from sim.runner import run_mission, run_scenario
    from sim.scenario import load_scenario

    hover = run_scenario(replace(load_scenario("hover"), duration=60.0), law, gains=gains, estimator="lkfui",
                         seed=seed)
    mission = run_mission("missions/square.plan", law, duration=60.0, gains=gains, overrides=["sitl.spawn=air"],
                          seed=seed)
    return {"hover": _flight(hover), "mission": _flight(mission)}


def _summary(per_seed: list[dict]) -> dict:
    """Mean MSE per axis over the seeds (NaN when a flight diverged) and the smallest thrust fraction, per flight."""
    out = {}
    for flight in ("hover", "mission"):
        runs = [r[flight] for r in per_seed]
        out[flight] = {"all_stable": all(r["stable"] for r in runs),
                       "mean_mse": {k: float(np.mean([r["mse"][k] if r["stable"] else np.nan for r in runs]))
                                    for k in AXES},
                       "min_thrust_inside_limits": min(r["thrust_inside_limits"] for r in runs)}
    return out


def _record(law: str, gains: str, seeds: int) -> dict:
    per_seed = [_fly(law, gains, s) for s in range(seeds)]
    rec = {"gains": gains, **per_seed[0]}
    if seeds > 1:
        rec["seeds"] = per_seed
        rec["over_seeds"] = _summary(per_seed)
    rec["goal_met"] = all(r[f]["stable"] and r[f]["thrust_inside_limits"] >= GOAL_INSIDE
                          for r in per_seed for f in ("hover", "mission"))
    return rec


def main(argv: list[str]) -> dict:
    from configuration import load_config

    ap = load_config(command="sim").autopilot
    parser = argparse.ArgumentParser()
    parser.add_argument("--dstable", default=str(ap.dstable_gains), help="D-stable gain file")
    parser.add_argument("--hinf", default=str(ap.hinf_gains), help="H-infinity gain file")
    parser.add_argument("--seeds", type=int, default=1, help="fly seeds 0 .. N-1 (default 1)")
    parser.add_argument("--variants", action="store_true", help="fly the previous variants and compare")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        parser.error("--seeds must be at least 1")
    out: dict = {"goal_thrust_inside": GOAL_INSIDE, "seeds": args.seeds, "laws": {}}
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for law, gains in (("dstable", args.dstable), ("hinf", args.hinf)):
            rec = _record(law, gains, args.seeds)
            if args.variants:
                var = _record(law, VARIANTS[law], args.seeds)
                rec["variant"] = var

                def mean(r, f):
                    return r["over_seeds"][f]["mean_mse"] if args.seeds > 1 else r[f]["mse"]
                rec["better_than_variant"] = {f: {k: bool(mean(rec, f)[k] < mean(var, f)[k]) for k in AXES}
                                              for f in ("hover", "mission")}
            out["laws"][law] = rec
            print(f"{law} ({gains}): hover {rec['hover']}, mission {rec['mission']}", file=sys.stderr)
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    out["loadavg_1min"] = round(os.getloadavg()[0], 2)
    return out


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1:])))

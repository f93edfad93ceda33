"""Offline runner speed: `tiltrotor sim square-lkfui` (25 s simulated) through the one simulation path.

Prints the real-time factor per core (simulated seconds per CPU second of this
process, so other load on the machine does not count) and wall, and a per-stage
breakdown in microseconds per 10 ms control period, measured by timing each
stage's function in a second run. Last line: one JSON object.

    .venv/bin/python benchmarks/bench_sim.py [--runs 3] [--scenario square-lkfui]
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from contextlib import contextmanager

import numpy as np


def timed_run(scenario: str) -> tuple[float, float, int]:
    from sim.runner import run_scenario

    c0, w0 = time.process_time(), time.perf_counter()
    res = run_scenario(scenario)
    return time.process_time() - c0, time.perf_counter() - w0, len(res.log.t) - 1


@contextmanager
def stage_timers(totals: dict):
    """Wrap each stage's function with a perf_counter timer (restored afterwards)."""
    import autopilot.core as core
    import autopilot.estimation.state_estimate as est
    import mavlink_contract.sim_link as link
    import sim.runner as runner
    import sitl.vehicle as vehicle

    patches = [(vehicle.SitlVehicle, "update", "plant"), (vehicle.SitlVehicle, "sensors", "sensors"),
               (link.WireCodec, "pack", "codec"), (link.WireCodec, "unpack", "codec"),
               (link.SensorFrameDecoder, "feed", "codec"), (est.StateEstimator, "update", "estimator"),
               (core.Autopilot, "_reference", "reference"), (runner.LogRecorder, "write", "logging")]
    encoders = ("encode_sensor_frame", "encode_actuators", "encode_position_target", "encode_local_position",
                "decode_actuators", "decode_position_target", "decode_local_position")
    saved = []

    def wrap(fn, stage):
        def timed(*a, **k):
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                totals[stage] += time.perf_counter() - t0
        return timed

    for owner, name, stage in patches:
        saved.append((owner, name, getattr(owner, name)))
        setattr(owner, name, wrap(getattr(owner, name), stage))
    for name in encoders:
        saved.append((link, name, getattr(link, name)))
        setattr(link, name, wrap(getattr(link, name), "codec"))
    law_step = {}

    def law(self, mode=None, _orig=core.Autopilot.law):
        obj = _orig(self, mode)
        if id(obj) not in law_step:
            law_step[id(obj)] = obj.step
            obj.step = wrap(obj.step, "law")
        return obj

    saved.append((core.Autopilot, "law", core.Autopilot.law))
    core.Autopilot.law = law
    try:
        yield
    finally:
        for owner, name, fn in reversed(saved):
            setattr(owner, name, fn)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--scenario", default="square-lkfui")
    args = ap.parse_args()
    timed_run("hover")                       # imports, caches
    cpu, wall, steps = [], [], 0
    for _ in range(args.runs):
        c, w, steps = timed_run(args.scenario)
        cpu.append(c)
        wall.append(w)
    sim_s = steps * 0.01
    totals: dict = defaultdict(float)
    with stage_timers(totals):
        c, _, _ = timed_run(args.scenario)
    per_step = {k: round(1e6 * v / steps, 1) for k, v in sorted(totals.items())}
    per_step["total"] = round(1e6 * c / steps, 1)
    per_step["other (loop, endpoints, core)"] = round(per_step["total"] - sum(
        v for k, v in per_step.items() if k != "total"), 1)
    out = {"scenario": args.scenario, "simulated_s": sim_s, "runs": args.runs,
           "cpu_s_best": round(min(cpu), 3), "wall_s_best": round(min(wall), 3),
           "realtime_factor_per_core": round(sim_s / min(cpu), 2), "realtime_factor_wall": round(sim_s / min(wall), 2),
           "us_per_step_best": round(1e6 * min(cpu) / steps, 1),
           "breakdown_us_per_step (timed run)": per_step}
    for k, v in out.items():
        if k != "breakdown_us_per_step (timed run)":
            print(f"{k:28s} {v}")
    for k, v in per_step.items():
        print(f"  {k:30s} {v:8.1f} us")
    print(json.dumps(out))


if __name__ == "__main__":
    main()

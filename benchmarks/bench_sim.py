"""Offline runner speed: `tiltrotor sim square-lkfui` (25 s simulated) through the one simulation path.

Prints the real-time factor per core (simulated seconds per CPU second of this process, so
other load on the machine does not count) and wall, for the scenario as given (LKFUI) and with
the true state (``--estimator truth``), and a per-stage breakdown in microseconds per 10 ms
control period, measured in a separate run by timing each stage's function (exclusive time: a
stage's nested stages are not counted twice; the timers' own cost per call, measured on a no-op,
is subtracted; wall time, so run it on a quiet machine). Goals (issue 14): >= 100x per core with the LKFUI, >= 150x with the
true state. ``host_python_loop_ms`` times a fixed pure-Python loop on the same host, to compare figures from
different machines. Last line: one JSON object.

    .venv/bin/python benchmarks/bench_sim.py [--runs 3] [--scenario square-lkfui]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections import defaultdict
from contextlib import contextmanager

GOAL_LKFUI, GOAL_TRUTH = 100.0, 150.0


def timed_run(scenario: str, estimator: str | None = None) -> tuple[float, float, int]:
    from sim.runner import run_scenario

    c0, w0 = time.process_time(), time.perf_counter()
    res = run_scenario(scenario, estimator=estimator)
    return time.process_time() - c0, time.perf_counter() - w0, len(res.log.t) - 1


def _stages():
    """(owner, method name, stage) of every timed function."""
    import autopilot.core as core
    import autopilot.endpoint as ap_end
    import autopilot.estimation.state_estimate as est
    import sim.runner as runner
    import sitl.endpoint as sitl_end
    import sitl.vehicle as vehicle

    return [(vehicle.SitlVehicle, "update", "plant"), (vehicle.SitlVehicle, "sensors", "sensors"),
            (sitl_end.SitlEndpoint, "fix_messages", "codec"), (sitl_end.SitlEndpoint, "receive", "codec"),
            (ap_end.AutopilotEndpoint, "feed", "codec"), (ap_end.AutopilotEndpoint, "receive", "codec"),
            (ap_end.AutopilotEndpoint, "answer_values", "codec"),
            (est.StateEstimator, "update", "estimator"), (core.Autopilot, "control_step", "core (modes, phases)"),
            (sitl_end.SitlEndpoint, "advance", "logging"), (runner.LogRecorder, "write", "logging"),
            (runner, "fly", "runner loop"), (runner, "control_period", "runner loop")]


@contextmanager
def stage_timers(totals: dict, extra=()):
    """Wrap each stage's function with an exclusive-time perf_counter timer (restored afterwards).

    The law is timed through the object ``Autopilot.law()`` returns (its ``step``).
    """
    import autopilot.core as core

    stack: list[float] = []          # time spent in nested stages, per open frame
    clock = time.perf_counter

    def wrap(fn, stage):
        def timed(*a, **k):
            stack.append(0.0)
            t0 = clock()
            try:
                return fn(*a, **k)
            finally:
                dt = clock() - t0
                inner = stack.pop()
                totals[stage] += dt - inner
                calls[stage] += 1
                if stack:
                    stack[-1] += dt
        return timed

    calls = totals.setdefault("_calls", defaultdict(int))

    saved = []
    for owner, name, stage in list(_stages()) + list(extra):
        fn = owner.__dict__[name]
        saved.append((owner, name, fn))
        if isinstance(fn, staticmethod):
            setattr(owner, name, staticmethod(wrap(fn.__func__, stage)))
        else:
            setattr(owner, name, wrap(fn, stage))
    wrapped: dict[int, object] = {}

    def law(self, *a, _orig=core.Autopilot.law, **k):
        obj = _orig(self, *a, **k)
        if id(obj) not in wrapped:
            wrapped[id(obj)] = obj
            obj.step = wrap(obj.step, "law")
        return obj

    saved.append((core.Autopilot, "law", core.Autopilot.__dict__["law"]))
    core.Autopilot.law = law
    try:
        yield
    finally:
        for owner, name, fn in reversed(saved):
            setattr(owner, name, fn)


def timer_cost() -> float:
    """Seconds one timed call adds (a wrapped no-op, measured): subtracted from each stage per call."""
    totals: dict = defaultdict(float)

    class Probe:
        def noop(self):
            return None

    with stage_timers(totals, extra=[(Probe, "noop", "probe")]):
        p, n = Probe(), 20000
        t0 = time.perf_counter()
        for _ in range(n):
            p.noop()
        wrapped = time.perf_counter() - t0
    p, t0 = Probe(), time.perf_counter()
    for _ in range(n):
        p.noop()
    return max(0.0, (wrapped - (time.perf_counter() - t0)) / n)


def breakdown(scenario: str, estimator: str | None = None) -> dict:
    """Microseconds per period of each stage (one timed run, wall time on a quiet machine, each stage's timer
    cost subtracted); the remainder of the untimed run's CPU time per period is the set-up (configuration,
    both ends), the scoring and what the timers miss (it carries the runs' spread)."""
    overhead = timer_cost()
    _, _, _ = timed_run(scenario, estimator)
    c_plain, _, steps = timed_run(scenario, estimator)
    totals: dict = defaultdict(float)
    with stage_timers(totals):
        timed_run(scenario, estimator)
    calls = totals.pop("_calls")
    per_step = {k: round(1e6 * (v - calls[k] * overhead) / steps, 1) for k, v in sorted(totals.items())}
    per_step["set-up, scoring and the rest"] = round(1e6 * c_plain / steps - sum(per_step.values()), 1)
    per_step["total"] = round(1e6 * c_plain / steps, 1)
    return per_step


def speeds(scenario: str, runs: int) -> dict:
    """Best of ``runs`` CPU-time runs as given and with the true state, the two taken in turn (a busy spell of
    the host then costs both, not one)."""
    cpu: dict = {"as_given": [], "truth": []}
    wall: dict = {"as_given": [], "truth": []}
    steps = 0
    for _ in range(runs):
        for case, estimator in (("as_given", None), ("truth", "truth")):
            c, w, steps = timed_run(scenario, estimator)
            cpu[case].append(c)
            wall[case].append(w)
    sim_s = steps * 0.01
    return {case: {"simulated_s": sim_s, "cpu_s_best": round(min(cpu[case]), 3), "wall_s_best": round(min(wall[case]), 3),
                   "realtime_factor_per_core": round(sim_s / min(cpu[case]), 1),
                   "realtime_factor_wall": round(sim_s / min(wall[case]), 1),
                   "us_per_step_best": round(1e6 * min(cpu[case]) / steps, 1)} for case in cpu}


def host_loop_ms(repeats: int = 5) -> float:
    """CPU milliseconds of a fixed pure-Python loop (a million float additions), best of ``repeats``: how fast this
    host runs the interpreter, to set figures taken on different machines, or on a busy one, side by side."""
    best = math.inf
    for _ in range(repeats):
        c0, acc = time.process_time(), 0.0
        for i in range(1_000_000):
            acc += i * 0.5
        best = min(best, time.process_time() - c0)
    return round(1e3 * best, 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--scenario", default="square-lkfui")
    args = ap.parse_args()
    timed_run("hover")                       # imports, compiled-code caches
    out = {"scenario": args.scenario, "runs": args.runs, "host_python_loop_ms": host_loop_ms()}
    out.update(speeds(args.scenario, args.runs))
    out["goal_per_core"] = {"as_given": GOAL_LKFUI, "truth": GOAL_TRUTH}
    out["goal_met"] = (out["as_given"]["realtime_factor_per_core"] >= GOAL_LKFUI
                       and out["truth"]["realtime_factor_per_core"] >= GOAL_TRUTH)
    out["breakdown_us_per_step"] = {"as_given": breakdown(args.scenario), "truth": breakdown(args.scenario, "truth")}
    print(f"host: a million float additions in {out['host_python_loop_ms']} ms of CPU")
    for case in ("as_given", "truth"):
        s = out[case]
        print(f"{args.scenario} ({case}): {s['realtime_factor_per_core']}x per core, {s['realtime_factor_wall']}x wall, "
              f"{s['us_per_step_best']} us per 10 ms period (goal {out['goal_per_core'][case]:.0f}x)")
        for k, v in out["breakdown_us_per_step"][case].items():
            print(f"  {k:30s} {v:8.1f} us")
    print(json.dumps(out))


if __name__ == "__main__":
    main()

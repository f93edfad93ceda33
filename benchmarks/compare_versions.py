"""Offline runner speed of this checkout against another one, flown side by side: a speed-up measured on a
shared machine whose speed swings.

Flies ``square-lkfui`` (``--estimator truth`` by default) in two processes at the same time, this checkout's
and the one at ``--base`` (e.g. a ``git worktree`` of the previous commit), each pinned to one core, the cores
swapped every round, so that the host's swings hit both alike. Each process flies one untimed flight first (it
loads its kernels), then ``--flights`` timed ones (``bench_sim.timed_run``). Compile the base's kernels first,
as below, or its first round flies beside a process compiling. Prints, per version, the best, the 25th
percentile and the median CPU microseconds per control period over all rounds, and this checkout's change
against the base. ``--mission missions/square.plan`` flies that mission's first 60 s instead (from the ground,
as the lockstep pair of ``bench_pair.py`` flies it: take-off, the cable, the follower). Last line: one JSON object.

    git worktree add /tmp/base HEAD~1
    (cd /tmp/base && PYTHONPATH=/tmp/base "$OLDPWD/.venv/bin/python" scripts/compile_kernels.py)
    .venv/bin/python benchmarks/compare_versions.py --base /tmp/base [--rounds 10] [--flights 10] [--estimator lkfui]
    .venv/bin/python benchmarks/compare_versions.py --base /tmp/base --mission missions/square.plan
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: What each process runs: bench_sim's timed flights (CPU time per control period) on its checkout's runner.
_FLIGHTS = """
import json, sys, time
sys.path.insert(0, sys.argv[3])
from bench_sim import timed_run
estimator, n, mission = sys.argv[1], int(sys.argv[2]), sys.argv[4]

def flight():
    if not mission:
        return timed_run("square-lkfui", estimator)
    from sim.runner import run_mission
    c0 = time.process_time()
    res = run_mission(mission, duration=60.0)
    return time.process_time() - c0, None, len(res.log.t) - 1

flight()
out = []
for _ in range(n):
    cpu, _, steps = flight()
    out.append(cpu / steps * 1e6)
print(json.dumps(out))
"""


def _pinned(core: int | None):
    return None if core is None else (lambda: os.sched_setaffinity(0, {core}))


def fly_side_by_side(checkouts: list[Path], cores: list[int | None], estimator: str, flights: int,
                     timeout_s: float, mission: str = "") -> list[list[float]]:
    """Each checkout's per-period CPU microseconds of ``flights`` flights, flown at the same time."""
    procs = []
    try:
        for checkout, core in zip(checkouts, cores):
            env = {**os.environ, "PYTHONPATH": str(checkout)}     # its own code, not this venv's editable finder
            procs.append(subprocess.Popen([sys.executable, "-c", _FLIGHTS, estimator, str(flights),
                                           str(ROOT / "benchmarks"), mission], cwd=checkout,
                                          env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                          preexec_fn=_pinned(core)))
        results = []
        for checkout, p in zip(checkouts, procs):
            out, err = p.communicate(timeout=timeout_s)
            if p.returncode != 0:
                raise RuntimeError(f"the flights of {checkout} failed (status {p.returncode}): {err[-2000:]}")
            results.append(json.loads(out.strip().splitlines()[-1]))
        return results
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()


def summary(values: list[float]) -> dict:
    v = sorted(values)
    return {"best_us": round(v[0], 1), "p25_us": round(v[len(v) // 4], 1), "median_us": round(v[len(v) // 2], 1),
            "flights": len(v)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, type=Path, help="the other checkout (its own kernels compile once)")
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--flights", type=int, default=10, help="timed flights per process and round")
    ap.add_argument("--estimator", default="truth", choices=("truth", "lkfui", "kf"))
    ap.add_argument("--mission", default="", help="fly this mission plan's first 60 s from the ground (the "
                    "pair's flight, its own estimator) instead of square-lkfui")
    ap.add_argument("--timeout", type=float, default=900.0, help="s for one round (a first round compiles)")
    args = ap.parse_args()
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))      # so the flights' processes are killed too
    base = args.base.resolve()
    if not (base / "sim" / "runner.py").is_file():
        ap.error(f"--base {base} is no checkout of this project (no sim/runner.py)")
    cores = sorted(os.sched_getaffinity(0))
    pairs = [(cores[0], cores[1]), (cores[1], cores[0])] if len(cores) >= 2 else [(None, None)]
    this, other = [], []
    for r in range(args.rounds):
        core_this, core_base = pairs[r % len(pairs)]
        a, b = fly_side_by_side([ROOT, base], [core_this, core_base], args.estimator, args.flights, args.timeout,
                                args.mission)
        this += a
        other += b
        print(f"round {r + 1}: this {min(a):.1f} us, base {min(b):.1f} us (best per period)", flush=True)
    s_this, s_base = summary(this), summary(other)
    change = {k: round(100.0 * (s_this[k] / s_base[k] - 1.0), 1) for k in ("best_us", "p25_us", "median_us")}
    print(f"this: {s_this}\nbase: {s_base}\nchange (%): {change}")
    print(json.dumps({"flight": args.mission or "square-lkfui", "estimator": None if args.mission else args.estimator,
                      "this": s_this, "base": s_base, "change_pct": change,
                      "base_dir": str(base), "pinned": pairs[0][0] is not None}))


if __name__ == "__main__":
    main()

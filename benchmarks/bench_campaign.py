"""Campaign throughput: the shipped Monte Carlo (NLLS, square, +-30 %, 100 flights) on the local pool and on a
local Dask cluster of as many workers, and the engines' overhead per flight.

Overhead per flight = wall x workers / flights - mean flight time (what a worker spends per flight besides
flying it: dispatch, pickling, the journal), measured on a campaign of 200 near-empty flights (hover, one
control period) where it dominates. Usage: ``bench_campaign.py [RUNS] [WORKERS]``. Last line: JSON.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from campaign import DaskEngine, LocalPool, load_campaign, read_table, run_campaign


def timed(c, engine_factory, workers: int) -> dict:
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        with engine_factory() as engine:
            started = time.perf_counter()
            res = run_campaign(c, Path(d) / "out", engine)
        stopped = time.perf_counter()
        rows = read_table(Path(d) / "out")[1]
    fly = sum(r["wall_s"] for r in rows) / len(rows)
    wall = res.wall_s
    return {"flights": res.ran, "stable": sum(bool(r["stable"]) for r in rows), "wall_s": round(wall, 2),
            "startup_s": round(started - t0, 2), "shutdown_s": round(stopped - started - wall, 2),
            "flights_per_min": round(60 * res.ran / wall, 1), "mean_flight_s": round(fly, 4),
            "overhead_per_flight_ms": round(1e3 * (wall * workers / res.ran - fly), 2)}


def main(runs: int = 100, workers: int = os.cpu_count() or 1) -> None:
    mc = load_campaign("montecarlo-nlls")
    mc = replace(mc, seeds=tuple(range(runs)))
    empty = replace(load_campaign("montecarlo-nlls"), scenario="hover", duration=0.01, seeds=tuple(range(200)))
    out = {"workers": workers, "runs": runs}
    for name, factory in (("local", lambda: LocalPool(workers)), ("dask", lambda: DaskEngine(workers=workers))):
        m = timed(mc, factory, workers)
        e = timed(empty, factory, workers)
        out[name] = {**m, "overhead_per_flight_ms": e["overhead_per_flight_ms"], "empty_flights_per_min":
                     e["flights_per_min"], "startup_s": m["startup_s"]}
        print(f"{name:>5}: {m['flights']} Monte Carlo flights ({m['stable']} stable) in {m['wall_s']} s = "
              f"{m['flights_per_min']} per minute on {workers} workers (mean flight {m['mean_flight_s']} s); "
              f"overhead {e['overhead_per_flight_ms']} ms per flight ({e['flights_per_min']} empty flights/min); "
              f"engine start {m['startup_s']} s", flush=True)
    print(json.dumps(out))


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))

"""``tiltrotor sweep``: Monte Carlo of a scenario over seeded parameter draws, in parallel processes."""

from __future__ import annotations

import argparse
import json
import os
from concurrent.futures import ProcessPoolExecutor, as_completed

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario")
    parser.add_argument("--controller", metavar="LAW",
                        help="nlpt, nlls, pendulum, dstable, hinf or a plug-in package.module:Class / file.py:Class "
                             "(default: the scenario's)")
    parser.add_argument("--runs", type=int, default=20, help="number of seeded runs (seeds 0..N-1)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="parallel processes")
    parser.add_argument("--gains", help="cascade gain set")
    parser.add_argument("--rate", type=float, dest="rate_hz")
    parser.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], dest="overrides",
                        help="any parameter, namespaced (sitl.uncertainty=0.3, vehicle.l=2; repeatable)")
    from configuration.presets import add_preset_argument

    add_preset_argument(parser)
    parser.add_argument("--json", action="store_true")


def _one(job):
    from sim.runner import run_scenario

    scenario, controller, seed, rate, gains, overrides = job
    return run_scenario(scenario, controller, seed=seed, rate_hz=rate, gains=gains, overrides=overrides).summary()


def flatten(summary: dict) -> dict[str, float]:
    out = {}
    for group in ("mse", "iavu", "max_swing"):
        for k, v in summary[group].items():
            out[f"{group}.{k}"] = v
    out["saturation_s"] = summary["saturation_s"]
    return out


def sweep(scenario, controller, runs, workers, rate, gains, overrides, progress=None) -> dict:
    jobs = [(scenario, controller, seed, rate, gains, list(overrides)) for seed in range(runs)]
    results = []
    with ProcessPoolExecutor(max_workers=max(1, workers)) as pool:
        futures = [pool.submit(_one, j) for j in jobs]
        for i, f in enumerate(as_completed(futures)):
            results.append(f.result())
            if progress:
                progress(i + 1)
    results.sort(key=lambda r: r["seed"])
    stable = [r for r in results if r["stable"]]
    spread = {}
    if stable:
        flat = [flatten(r) for r in stable]
        for key in flat[0]:
            v = np.array([f[key] for f in flat])
            spread[key] = {"mean": float(v.mean()), "std": float(v.std()), "min": float(v.min()),
                           "max": float(v.max())}
    return {"scenario": results[0]["scenario"] if results else scenario,
            "controller": results[0]["controller"] if results else controller,
            "runs": runs, "stable": len(stable),
            "unstable_seeds": [r["seed"] for r in results if not r["stable"]],
            "reasons": {str(r["seed"]): r.get("reason", "") for r in results if not r["stable"]},
            "spread": spread}


def run(args: argparse.Namespace) -> int:
    from autopilot.control.law import is_builtin, load_law_class
    from configuration import split_set
    from configuration.presets import with_preset

    from .progress import progress_bar

    args.overrides = with_preset(args.preset, args.overrides)

    split_set(args.overrides, command="sweep")          # a bad --set or law fails here, before any worker
    if args.controller and not is_builtin(args.controller):
        load_law_class(args.controller)

    with progress_bar(f"sweep {args.scenario}", args.runs, enabled=not args.json) as advance:
        out = sweep(args.scenario, args.controller, args.runs, args.workers, args.rate_hz, args.gains,
                    args.overrides, advance)
    if args.json:
        print(json.dumps(out))
        return 0
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{out['scenario']} - {str(out['controller']).upper()}: {out['stable']} of {out['runs']} "
                        f"runs stable ({' '.join(args.overrides) or 'nominal'})")
    for col in ("metric", "mean", "std", "min", "max"):
        table.add_column(col, justify="right" if col != "metric" else "left")
    for key, s in out["spread"].items():
        table.add_row(key, *(f"{s[c]:.4g}" for c in ("mean", "std", "min", "max")))
    Console().print(table)
    if out["unstable_seeds"]:
        Console().print(f"unstable seeds: {out['unstable_seeds']}")
    return 0

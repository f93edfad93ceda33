"""The regression flights' logs, saved or compared: a speed-up must not change what is flown.

Flies every scenario of ``params/scenarios`` with its default law, the other laws on ``square``
(and ``disturbed`` for the linear laws), ``square`` with ±30 % parameter draws, and the square
mission's whole ground cycle, through the offline runner, and either saves each log's arrays
and scores (``--save DIR``) or compares them with saved ones (``--compare DIR``): the largest
absolute difference of the log and the largest relative difference of a score, per flight and over
all. Last line: one JSON object.

    .venv/bin/python benchmarks/regression_logs.py --save /tmp/logs-before     # on the old commit
    .venv/bin/python benchmarks/regression_logs.py --compare /tmp/logs-before  # on the new one
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

FIELDS = ("t", "x", "u", "ref_pos", "ref_psi", "dist", "est_pos", "est_dist", "tether")


def flights() -> list[tuple[str, dict]]:
    """(name, run_scenario / run_mission keyword arguments) of every regression flight."""
    from sim.scenario import scenario_names

    out = [(name, {"scenario": name}) for name in scenario_names()]
    out += [(f"square-{law}", {"scenario": "square", "controller": law}) for law in ("nlpt", "nlsd", "dstable", "hinf")]
    out += [(f"disturbed-{law}", {"scenario": "disturbed", "controller": law}) for law in ("dstable", "hinf")]
    out += [(f"square-mc30-seed{s}", {"scenario": "square", "seed": s, "uncertainty": 0.3}) for s in (1, 2)]
    out += [("mission-square-cycle", {"mission": "missions/square.plan"})]
    return out


def fly(kwargs: dict):
    from sim.runner import run_mission, run_scenario

    kwargs = dict(kwargs)
    if "mission" in kwargs:
        return run_mission(kwargs.pop("mission"), **kwargs)
    return run_scenario(kwargs.pop("scenario"), **kwargs)


def arrays(res) -> dict[str, np.ndarray]:
    """The log's arrays and the numeric scores (``score:<name>``)."""
    log = res.log
    out = {k: np.asarray(getattr(log, k), float) for k in FIELDS if getattr(log, k) is not None}
    for key, value in _numbers(res.scores):
        out[f"score:{key}"] = np.asarray(value, float)
    return out


def _numbers(d: dict, prefix: str = ""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _numbers(v, f"{prefix}{k}.")
        elif isinstance(v, (int, float, list, tuple)) and not isinstance(v, bool):
            try:
                yield f"{prefix}{k}", np.asarray(v, float)
            except (TypeError, ValueError):
                continue


def largest_difference(a: dict, b: dict) -> tuple[float, float]:
    """(largest |a - b| over the log's arrays, largest relative difference of a score); inf if shapes or NaNs differ."""
    logs = [k for k in b if not k.startswith("score:")]
    scores = [k for k in b if k.startswith("score:")]
    if set(logs) != {k for k in a if not k.startswith("score:")}:
        return float("inf"), float("inf")
    return _largest(a, b, logs, relative=False), _largest(a, b, [k for k in scores if k in a], relative=True)


def _largest(a: dict, b: dict, keys, relative: bool) -> float:
    worst = 0.0
    for k in keys:
        x, y = a[k], b[k]
        if x.shape != y.shape or not np.array_equal(np.isnan(x), np.isnan(y)):
            return float("inf")
        m = ~np.isnan(x)
        if m.any():
            diff = np.abs(x[m] - y[m])
            if relative:
                diff = diff / np.maximum(np.abs(y[m]), 1e-300)
            worst = max(worst, float(np.max(diff)))
    return worst


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument("--save", metavar="DIR")
    mode.add_argument("--compare", metavar="DIR")
    ap.add_argument("--only", nargs="*", help="flight names (default: all)")
    args = ap.parse_args()
    out: dict = {}
    for name, kwargs in flights():
        if args.only and name not in args.only:
            continue
        got = arrays(fly(kwargs))
        if args.save:
            Path(args.save).mkdir(parents=True, exist_ok=True)
            np.savez(Path(args.save) / f"{name}.npz", **got)
            out[name] = len(got["t"])
            print(f"{name:28s} saved, {len(got['t'])} rows")
        else:
            with np.load(Path(args.compare) / f"{name}.npz") as ref:
                log_diff, score_diff = largest_difference(got, dict(ref))
            out[name] = {"log": log_diff, "scores_relative": score_diff}
            print(f"{name:28s} largest difference: log {log_diff:.3g}, scores (relative) {score_diff:.3g}")
    if args.compare:
        out = {"flights": out, "largest_log_difference": max((v["log"] for v in out.values()), default=0.0),
               "largest_score_difference_relative": max((v["scores_relative"] for v in out.values()), default=0.0),
               "identical": all(v["log"] == 0.0 for v in out.values())}
    print(json.dumps(out))


if __name__ == "__main__":
    main()

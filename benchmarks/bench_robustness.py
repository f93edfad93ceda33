"""Robustness table: every built-in law on `square`, ideal vs real sensors and actuators.

Conditions (each on top of the thesis's flight: rod, airborne spawn, seed 0):

- ``ideal``: the thesis's noise-free sensors and instantaneous actuators;
- ``realistic``: ``--preset realistic`` (params/presets/realistic.yaml: IMU, encoder noise,
  30 ms rotor lag, 170 N/s thrust slew, 4.36 rad/s tilt servos);
- ``sensors``, ``actuators``: the preset's ``sitl.*`` keys alone, its ``vehicle.*`` keys alone;
- ``noise_x10``: ten times the preset's sensor noise, ideal actuators;
- ``lag_50ms``: a 50 ms rotor lag alone (issue 12's "measured before filing" row);
- with ``--breakdown``: ten times one sensor's noise at a time (``x10_attitude`` ... ``x10_load_rate``).

Prints a table per law (MSE x, y in m^2, the largest load swing in deg, and the
% change from ``ideal``, given only when both flights are stable) and, as the
last line, one JSON object. Usage::

    .venv/bin/python benchmarks/bench_robustness.py [--workers W] [--seed N] [--laws nlls,nlpt]
                                                    [--estimator truth|lkfui|kf] [--breakdown]
                                                    [--scenario square|disturbed|...]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from concurrent.futures import ProcessPoolExecutor

from autopilot.control.law import BUILTIN_LAWS
from configuration.presets import load_preset

# today's thesis flight, explicitly: the rigid rod and the hover spawn of every thesis scenario
BASE = ["vehicle.tether=rod", "sitl.spawn=air"]


_SENSORS = {"attitude": ("sitl.attitude_sigma_rad",), "gyro": ("sitl.gyro_sigma_rad_s",),
            "servo": ("sitl.servo_sigma_rad", "sitl.servo_rate_sigma_rad_s"), "load": ("sitl.load_sigma_rad",),
            "load_rate": ("sitl.load_rate_sigma_rad_s",)}


def conditions(breakdown: bool = False) -> dict[str, list[str]]:
    """Condition name -> ``--set`` items (after :data:`BASE`)."""
    preset = load_preset("realistic").values
    sensors = {k: v for k, v in preset.items() if k.startswith("sitl.")}
    actuators = {k: v for k, v in preset.items() if k.startswith("vehicle.")}

    def items(d):
        return [f"{k}={json.dumps(v)}" for k, v in d.items()]
    out = {"ideal": [], "realistic": items(preset), "sensors": items(sensors), "actuators": items(actuators),
           "noise_x10": items({k: 10.0 * v for k, v in sensors.items()}),
           "lag_50ms": ["vehicle.rotor_time_constant=0.05"]}
    if breakdown:
        for name, keys in _SENSORS.items():
            out[f"x10_{name}"] = items({k: 10.0 * sensors[k] for k in keys})
    return out


def _fly(job):
    from sim.runner import run_scenario

    law, cond, overrides, seed, estimator, scenario = job
    t0 = time.perf_counter()
    try:
        s = run_scenario(scenario, controller=law, seed=seed, overrides=BASE + overrides,
                         estimator=estimator).summary()
    except Exception as exc:                 # a run that fails to start or raises: recorded, not fatal
        return law, cond, {"stable": None, "error": f"{type(exc).__name__}: {exc}"}
    out = {"stable": bool(s["stable"]), "mse_x": s["mse"]["x"], "mse_y": s["mse"]["y"],
           "swing_g1_deg": s["max_swing"]["g1"], "swing_g2_deg": s["max_swing"]["g2"],
           "wall_s": round(time.perf_counter() - t0, 2)}
    if not s["stable"]:
        out["reason"] = s.get("reason", "")
    return law, cond, out


def _finite(v):
    return v if isinstance(v, (int, float)) and math.isfinite(v) else None


def _pct(v, ref):
    v, ref = _finite(v), _finite(ref)
    return None if v is None or ref is None or ref == 0 else round(100.0 * (v / ref - 1.0), 2)


def table(laws, conds, seed: int, workers: int, estimator: str | None = None, scenario: str = "square") -> dict:
    jobs = [(law, c, ov, seed, estimator, scenario) for law in laws for c, ov in conds.items()]
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            done = list(pool.map(_fly, jobs))
    else:
        done = [_fly(j) for j in jobs]
    res: dict[str, dict[str, dict]] = {law: {} for law in laws}
    for law, cond, out in done:
        res[law][cond] = out
    for law in laws:
        ref = res[law]["ideal"]
        for cond, out in res[law].items():
            if "mse_x" not in out:
                continue
            out["swing_deg"] = max(out["swing_g1_deg"], out["swing_g2_deg"])
            both = out["stable"] and ref.get("stable")
            for k in ("mse_x", "mse_y", "swing_deg"):
                out[f"d_{k}_pct"] = _pct(out[k], ref.get(k)) if both else None
            for k in ("mse_x", "mse_y", "swing_g1_deg", "swing_g2_deg", "swing_deg"):
                out[k] = _finite(out[k])
    return res


def _cell(v, fmt):
    return format(v, fmt) if v is not None else "-".rjust(int(fmt.lstrip("+").split(".")[0]))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=1, help="parallel processes (default 1)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--laws", help="comma-separated subset of the built-in laws (default: all)")
    ap.add_argument("--estimator", choices=("truth", "lkfui", "kf"), help="default: the scenario's (truth)")
    ap.add_argument("--breakdown", action="store_true", help="also ten times each sensor's noise alone")
    ap.add_argument("--scenario", default="square",
                    help="default square (the linear laws do not survive its 18-degree load release: use disturbed)")
    args = ap.parse_args(argv)
    laws = tuple(args.laws.split(",")) if args.laws else BUILTIN_LAWS
    conds = conditions(args.breakdown)
    t0 = time.perf_counter()
    load = os.getloadavg()[0]
    res = table(laws, conds, args.seed, max(1, args.workers), args.estimator, args.scenario)
    for law in laws:
        print(f"\n{law.upper()} on {args.scenario} (seed {args.seed}, estimator {args.estimator or 'truth'})")
        print(f"{'condition':<13} {'stable':>6} {'MSE x':>10} {'dx %':>8} {'MSE y':>10} {'dy %':>8} "
              f"{'swing deg':>9} {'d %':>8}")
        for cond in conds:
            o = res[law][cond]
            if "mse_x" not in o:
                print(f"{cond:<13} {'error':>6}  {o['error']}")
                continue
            print(f"{cond:<13} {'yes' if o['stable'] else 'NO':>6} {_cell(o['mse_x'], '10.4g')} "
                  f"{_cell(o['d_mse_x_pct'], '+8.1f')} {_cell(o['mse_y'], '10.4g')} {_cell(o['d_mse_y_pct'], '+8.1f')} "
                  f"{_cell(o['swing_deg'], '9.2f')} {_cell(o['d_swing_deg_pct'], '+8.1f')}"
                  + ("" if o["stable"] else f"  {o.get('reason', '')}"))
    out = {"scenario": args.scenario, "seed": args.seed, "estimator": args.estimator or "truth", "base": BASE,
           "conditions": conds, "laws": res, "wall_s": round(time.perf_counter() - t0, 1), "load_1min": round(load, 2), "workers": args.workers}
    print(json.dumps(out))


if __name__ == "__main__":
    main()

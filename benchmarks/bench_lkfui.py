"""Estimator speed (issue 14): microseconds per 100 Hz controller step.

For the LKFUI and the classic KF, prints the cost of ``predict`` alone, of
reading ``estimate``, of one ``correct`` (10 Hz), of a late fix (replayed from
history, 50 ms late), and the amortised cost of one controller step
(predict + estimate every step, correct every 10th). Goal: <= 10 us per step
(amortised, late fixes included). Then the cost per period of the whole
``StateEstimator.update`` (x_hat from one sensor frame: kinematics, T^I, the
filter), with and without the known-force noise of section 5.5, fixes every
10th period. The first call of each kernel loads it from numba's on-disk
cache (or compiles it once); that is outside the timings. The last line is
one JSON object.
"""

from __future__ import annotations

import json
import time

import numpy as np

from autopilot.estimation.force_noise import ForceNoise
from autopilot.estimation.lkfui import ClassicKf, Lkfui, load_estimator
from autopilot.estimation.state_estimate import StateEstimator
from mavlink_contract.sim_link import SensorFrame
from sitl.gps import GpsFix

GOAL_US = 10.0


def _fix(t: float, rng: np.random.Generator) -> GpsFix:
    return GpsFix(seq=int(round(t * 10)), t_validity=t, t_available=t, time_usec=int(round(t * 1e6)),
                  p_enu=tuple(rng.normal(0, 0.5, 3)), v_enu=tuple(rng.normal(0, 0.033, 3)),
                  lat_deg=0.0, lon_deg=0.0, alt_m=0.0, h_acc_m=0.5, v_acc_m=0.5, vel_acc_m_s=0.033,
                  fix_type=4, satellites_visible=12)


def _best(fn, repeats: int = 5) -> float:
    fn()
    return min(fn() for _ in range(repeats))


def bench(cls, prm, n_steps: int = 20000) -> dict[str, float]:
    rng = np.random.default_rng(0)
    tau, h = prm.tau_s, prm.h
    hover = np.array([0.0, 0.0, prm.mass_kg * prm.gravity_m_s2])
    forces = hover + rng.normal(0, 1 / 3, (n_steps, 3))
    fixes = {i: _fix(i * tau, rng) for i in range(h, n_steps + 1, h)}

    def run_predict():
        est = cls(prm)
        t0 = time.perf_counter()
        for i in range(1, n_steps + 1):
            est.predict(i * tau, forces[i - 1])
        return (time.perf_counter() - t0) / n_steps

    def run_estimate():
        est = cls(prm)
        est.predict(tau, hover)
        t0 = time.perf_counter()
        for _ in range(n_steps):
            est.estimate
        return (time.perf_counter() - t0) / n_steps

    def run_loop(latency_steps: int = 0):
        est = cls(prm)
        n_corr, t_corr = 0, 0.0
        t0 = time.perf_counter()
        for i in range(1, n_steps + 1):
            est.predict(i * tau, forces[i - 1])
            fx = fixes.get(i - latency_steps)
            if fx is not None:
                c0 = time.perf_counter()
                est.correct(fx)
                t_corr += time.perf_counter() - c0
                n_corr += 1
            est.estimate
        total = (time.perf_counter() - t0) / n_steps
        return total, t_corr / n_corr

    predict_us = _best(run_predict) * 1e6
    estimate_us = _best(run_estimate) * 1e6
    loops = [run_loop() for _ in range(4)]
    step_us, correct_us = (min(v) * 1e6 for v in zip(*loops))
    late = [run_loop(latency_steps=5) for _ in range(4)]
    late_step_us, late_correct_us = (min(v) * 1e6 for v in zip(*late))
    return {"predict_us": predict_us, "estimate_us": estimate_us, "correct_us": correct_us,
            "correct_late_50ms_us": late_correct_us, "step_amortised_us": step_us,
            "step_amortised_late_us": late_step_us}


def bench_update(kind: str, prm, noise: bool, n_steps: int = 20000) -> float:
    """Amortised cost (s) of ``StateEstimator.update`` per period: frames at 100 Hz, a fix every 10th."""
    rng = np.random.default_rng(1)
    tau, h = prm.tau_s, prm.h
    frames = []
    for i in range(1, n_steps + 1):
        fixes = (_fix(i * tau, rng),) if i % h == 0 else ()
        frames.append(SensorFrame.of(t=i * tau, eta=rng.normal(0, 0.05, 3), omega_body=rng.normal(0, 0.1, 3),
                                  alpha=rng.normal(0, 0.05, 2), alpha_dot=rng.normal(0, 0.1, 2),
                                  gamma=rng.normal(0, 0.05, 2), gamma_dot=rng.normal(0, 0.1, 2), fixes=fixes))
    thrust = np.array([0.5, 0.5]) * prm.mass_kg * prm.gravity_m_s2

    def run():
        est = StateEstimator(kind, 0.1, prm)
        force_noise = ForceNoise(1.0, seed=0).sample if noise else None
        est.update(frames[0], thrust, force_noise=force_noise)
        t0 = time.perf_counter()
        for fr in frames[1:]:
            est.update(fr, thrust, force_noise=force_noise)
        return (time.perf_counter() - t0) / (n_steps - 1)

    return min(run() for _ in range(4))


def main() -> None:
    prm = load_estimator()
    results = {}
    for name, cls in (("lkfui", Lkfui), ("lkf", ClassicKf)):
        r = bench(cls, prm)
        results[name] = r
        print(f"{name:6s} predict {r['predict_us']:6.1f} us | estimate {r['estimate_us']:6.1f} us | "
              f"correct {r['correct_us']:6.1f} us (late 50 ms: {r['correct_late_50ms_us']:6.1f} us) | "
              f"step (predict + estimate + correct/{prm.h}) {r['step_amortised_us']:6.1f} us "
              f"(late fixes: {r['step_amortised_late_us']:6.1f} us)")
    worst = max(max(r["step_amortised_us"], r["step_amortised_late_us"]) for r in results.values())
    ok = worst <= GOAL_US
    print(f"goal <= {GOAL_US:.0f} us per 100 Hz step (amortised): {'met' if ok else 'NOT met'} (worst {worst:.1f} us)")
    update = {}
    for kind in ("lkfui", "kf"):
        for noise in (False, True):
            key = f"update_{kind}{'_force_noise' if noise else ''}_us"
            update[key] = bench_update(kind, prm, noise) * 1e6
    print("StateEstimator.update per period (frame -> x_hat, fix every 10th): " +
          ", ".join(f"{k[7:-3]} {v:.1f} us" for k, v in update.items()))
    print(json.dumps({"bench": "lkfui", "goal_us": GOAL_US, "goal_met": ok, "step_amortised_worst_us": round(worst, 2),
                      **{f"{k}_{m}": round(v, 2) for k, r in results.items() for m, v in r.items()},
                      **{k: round(v, 2) for k, v in update.items()}}))


if __name__ == "__main__":
    main()

"""LKFUI accuracy over seeds (issue 15, "a tighter LKFUI"): the `gps` scenario, 20 seeds.

For each seed, ``run_scenario("gps", seed=s)`` (thesis 5.5: NLLS on the LKFUI
estimate, 10 Hz DGPS, 1 N (3 sigma) known-force noise, force steps) gives the
99.8 % and 95 % quantiles of |p - p_hat| per axis and the RMS error of the 1 s
mean of the disturbance estimate. Also printed:

* the model error the LKFUI's ``Q`` is derived from: per axis, the 1-sigma
  white force per step whose variation within a GPS period has the variance
  measured in the flight (true plant force from the log, so without the
  known-force noise), and ``force_sigma_n`` = the worst of them combined in
  quadrature with the 1/3 N known-force noise (section 5.5);
* the bias check: a point mass under a constant unknown force (3, -3, 3) N
  without noise; the LKFUI's largest position error after 5 s.

Goal: p99.8 <= 0.25 m on every axis for every seed, median over seeds <= 0.22 m,
bias < 1e-9 m, 1 s mean disturbance RMS <= 0.11 N. ``--set estimator.q_model=diag``
flies the thesis's Q (5.38). The last line is one JSON object.

    .venv/bin/python benchmarks/bench_estimator_seeds.py [--seeds 20] [--set estimator.q_model=diag]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from autopilot.estimation.lkfui import Lkfui, load_estimator
from configuration import load_config
from dynamics.model import TiltrotorModel
from sim.runner import run_scenario
from sitl.gps import GpsFix

P998_GOAL_M, P998_MEDIAN_GOAL_M, BIAS_GOAL_M, DIST_GOAL_N = 0.25, 0.22, 1e-9, 0.11
AXES = "xyz"


def model_error_sigma(res, prm, model: TiltrotorModel) -> np.ndarray:
    """Per axis, the white force (N per step) whose within-period variance matches the flight's.

    Over each GPS period after 2 s the true state is propagated with (5.6) from
    the plant's force ``T^I`` (2.55) of the logged state and input plus the
    logged disturbance; of the covariance of the residual at the period's end
    only the part outside ``Gbar`` counts (``Q_pp - Q_vv g1^2 / g2^2``, see
    :func:`autopilot.estimation.lkfui.white_force_q`), equated to
    ``s tau^4 h (h^2 - 1) / 12`` with ``s = sigma^2 / m^2``.
    """
    log, m, tau, h, T = res.log, prm.mass_kg, prm.tau_s, prm.h, prm.gps_period_s
    t, x, u, dist = log.t, log.x, log.u, log.dist
    F = np.array([model.generalized_input(x[k, :10], u[k])[:3] for k in range(len(t))])
    F[:, 2] -= m * prm.gravity_m_s2
    W = []
    for k in range(int(round(2.0 / tau)), len(t) - h - 1, h):
        p, v = x[k, :3].copy(), x[k, 10:13].copy()
        for j in range(h):
            a = (F[k + j] + dist[k + j]) / m
            p, v = p + tau * v + 0.5 * tau * tau * a, v + tau * a
        W.append(np.concatenate([x[k + h, :3] - p, x[k + h, 10:13] - v]))
    W = np.array(W)
    g1, g2 = T * T / (2 * m), T / m
    out = np.zeros(3)
    for i in range(3):
        C = np.cov(W[:, [i, i + 3]].T)
        q_out = max(C[0, 0] - C[1, 1] * g1 * g1 / (g2 * g2), 0.0)
        out[i] = np.sqrt(q_out * 12.0 * m * m / (tau ** 4 * h * (h * h - 1)))
    return out


def _fix(t: float, p, v) -> GpsFix:
    return GpsFix(seq=int(round(t * 10)), t_validity=t, t_available=t, time_usec=int(round(t * 1e6)),
                  p_enu=tuple(p), v_enu=tuple(v), lat_deg=0.0, lon_deg=0.0, alt_m=0.0, h_acc_m=0.5,
                  v_acc_m=0.5, vel_acc_m_s=0.033, fix_type=4, satellites_visible=12)


def bias_check(prm) -> float:
    """Largest |p - p_hat| after 5 s of a noise-free point mass under a constant unknown force, m."""
    est, m, g, tau = Lkfui(prm), prm.mass_kg, prm.gravity_m_s2, prm.tau_s
    d = np.array([3.0, -3.0, 3.0])
    p, v, worst = np.zeros(3), np.zeros(3), 0.0
    est.correct(_fix(0.0, p, v))
    for i in range(2000):
        t = i * tau
        thrust = m * np.array([0.5 * np.sin(0.3 * t), 0.4 * np.cos(0.2 * t), g])
        a = (thrust + d) / m - np.array([0.0, 0.0, g])
        p, v = p + tau * v + 0.5 * tau * tau * a, v + tau * a
        est.predict((i + 1) * tau, thrust)
        if (i + 1) % prm.h == 0:
            est.correct(_fix((i + 1) * tau, p, v))
        if (i + 1) * tau > 5.0:
            worst = max(worst, float(np.abs(est.estimate.position - p).max()))
    return worst


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20, help="seeds 0 .. N-1 (default 20)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="--set item for every flight (e.g. estimator.q_model=diag)")
    args = ap.parse_args()
    conf = load_config({}, command="sim")
    model = TiltrotorModel(conf.vehicle)          # gps flies the nominal plant (no uncertainty draw)
    prm = load_estimator(overrides=[o.split(".", 1)[1] for o in args.overrides if o.startswith("estimator.")])
    t0 = time.perf_counter()
    p998, p95, dist, model_sigma, stable = [], [], [], [], []
    for s in range(args.seeds):
        res = run_scenario("gps", seed=s, overrides=args.overrides or None)
        sm = res.summary()
        p998.append([sm["est_err"]["p998"][a] for a in AXES])
        p95.append([sm["est_err"]["p95"][a] for a in AXES])
        dist.append([sm["dist_rms_1s_mean"][a] for a in AXES])
        model_sigma.append(model_error_sigma(res, prm, model))
        stable.append(bool(sm["stable"]))
        print(f"seed {s:2d}  p99.8 " + " ".join(f"{v:.3f}" for v in p998[-1]) + " m  p95 "
              + " ".join(f"{v:.3f}" for v in p95[-1]) + " m  1 s mean d RMS "
              + " ".join(f"{v:.3f}" for v in dist[-1]) + " N  model error "
              + " ".join(f"{v:.3f}" for v in model_sigma[-1]) + " N" + ("" if stable[-1] else "  UNSTABLE"),
              flush=True)
    wall = time.perf_counter() - t0
    p998, p95, dist, model_sigma = map(np.array, (p998, p95, dist, model_sigma))
    bias = bias_check(prm)
    known = conf.gps.force_sigma3_n / 3.0
    derived = float(np.hypot(known, model_sigma.max()))
    med = np.median(p998, axis=0)
    ok = bool(p998.max() <= P998_GOAL_M and med.max() <= P998_MEDIAN_GOAL_M and bias < BIAS_GOAL_M
              and dist.max() <= DIST_GOAL_N and all(stable))
    print(f"p99.8 worst {p998.max():.3f} m, median over seeds " + " ".join(f"{v:.3f}" for v in med)
          + f" m; 1 s mean d RMS worst {dist.max():.3f} N; bias {bias:.1e} m; "
          f"force_sigma_n from the model error {derived:.3f} N (configured {prm.force_sigma_n}); "
          f"goal {'met' if ok else 'NOT met'}; {wall:.0f} s (load {os.getloadavg()[0]:.2f})")
    r = lambda a: np.round(a, 4).tolist()                           # noqa: E731
    print(json.dumps({
        "bench": "estimator_seeds", "scenario": "gps", "overrides": args.overrides, "q_model": prm.q_model,
        "seeds": args.seeds, "p998": {str(s): dict(zip(AXES, r(p998[s]))) for s in range(args.seeds)},
        "p998_max": round(float(p998.max()), 4), "p998_max_axis": dict(zip(AXES, r(p998.max(axis=0)))),
        "p998_median": dict(zip(AXES, r(med))), "p95_median": dict(zip(AXES, r(np.median(p95, axis=0)))),
        "dist_rms_1s_mean_max": round(float(dist.max()), 4),
        "dist_rms_1s_mean_median": dict(zip(AXES, r(np.median(dist, axis=0)))),
        "bias_max_m": bias, "model_error_sigma_n_max": dict(zip(AXES, r(model_sigma.max(axis=0)))),
        "force_sigma_n_derived": round(derived, 4), "force_sigma_n": prm.force_sigma_n,
        "all_stable": all(stable), "goal_met": ok, "wall_s": round(wall, 1),
        "load_avg_1min": round(os.getloadavg()[0], 2)}))


if __name__ == "__main__":
    main()

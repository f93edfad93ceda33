"""Pareto figure of tracking MSE vs load swing on `square` at 100 Hz: NLPT, NLLS and NLSD across their gains.

Each point is one ``tiltrotor sim square --controller LAW --set ...`` flight (truth state, the
scores of ``sim --json``): MSE = max(MSE x, MSE y) in m^2, swing = max(gamma_1, gamma_2) after
5 s in degrees. The sweeps:

- NLPT: the level-3 PID (4.79)-(4.80) of the default set at bandwidth x lam
  (kp lam^2, ki lam^3, kd lam), lam in LAMBDAS;
- NLLS: the load gains of (4.83)-(4.84) (Table 4.3 with the sign of the model notes) x mu,
  mu in MUS, position gains as in the default set;
- NLSD: the design model's pole placement (autopilot/control/swing_damping.py) with the
  tracking poles -0.4, -1.2 +- 1.2j scaled by lam and the load poles at -2 +- 3j, plus the
  shipped (ZOH-refined) gains.

Writes docs/figures/pareto_tradeoff.png and prints one JSON object with every point.
Usage: ``.venv/bin/python scripts/pareto_tradeoff.py [--out FILE.png] [--workers N]``.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

LAMBDAS = (0.35, 0.5, 0.75, 1.0, 1.5, 2.0)
MUS = (0.0, 0.5, 1.0, 1.5, 2.0)
NLSD_LAMBDAS = (0.5, 0.75, 1.0, 1.25, 1.5, 2.0)
GOAL = {"mse": 5e-3, "swing_deg": 2.2}
PREFIX = "controllers.gain_sets.default"


def _pid_overrides(mode: str, kp: float, ki: float, kd: float) -> list[str]:
    return [f"{PREFIX}.{mode}.{ax}.{k}={v!r}" for ax in "xy" for k, v in (("kp", kp), ("ki", ki), ("kd", kd))]


def sweep_points() -> list[dict]:
    """The flights of the figure: law, swept parameter and its value, --set overrides."""
    from autopilot.control.gains import load_controllers
    from autopilot.control.swing_damping import design_constants, pole_placement
    from dynamics.model import TiltrotorModel
    from dynamics.params import load_vehicle

    g = load_controllers().gains("default")
    pts = []
    x = g.outer("nlpt").x
    for lam in LAMBDAS:
        pts.append({"law": "nlpt", "param": "bandwidth", "value": lam,
                    "set": _pid_overrides("nlpt", x.kp * lam ** 2, x.ki * lam ** 3, x.kd * lam)})
    load = g.outer("nlls").load
    for mu in MUS:
        pts.append({"law": "nlls", "param": "load_gain", "value": mu,
                    "set": [f"{PREFIX}.nlls.load.kp={load.kp * mu!r}", f"{PREFIX}.nlls.load.ki={load.ki * mu!r}"]})
    w2, c = design_constants(TiltrotorModel(load_vehicle()))
    for lam in NLSD_LAMBDAS:
        k = pole_placement([-0.4 * lam, (-1.2 + 1.2j) * lam, (-1.2 - 1.2j) * lam, -2 + 3j, -2 - 3j], w2, c)
        pts.append({"law": "nlsd", "param": "bandwidth", "value": lam,
                    "set": _pid_overrides("nlsd", k["kp"], k["ki"], k["kd"])
                    + [f"{PREFIX}.nlsd.swing.kp={k['sp']!r}", f"{PREFIX}.nlsd.swing.kd={k['sd']!r}"]})
    pts.append({"law": "nlsd", "param": "shipped", "value": 1.0, "set": []})
    return pts


def fly(point: dict) -> dict:
    """One square flight of ``point``: its scores beside the point."""
    from sim.runner import run_scenario

    r = run_scenario("square", point["law"], overrides=point["set"])
    s = r.scores
    return {**{k: point[k] for k in ("law", "param", "value")}, "stable": r.stable,
            "mse_x": s["mse"]["x"], "mse_y": s["mse"]["y"],
            "swing_g1": s["max_swing"]["g1"], "swing_g2": s["max_swing"]["g2"],
            "mse": max(s["mse"]["x"], s["mse"]["y"]), "swing": max(s["max_swing"]["g1"], s["max_swing"]["g2"])}


def plot(results: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 5.2))
    style = {"nlpt": ("tab:blue", "o", "NLPT, PID bandwidth x λ"),
             "nlls": ("tab:orange", "s", "NLLS, load gains x μ"),
             "nlsd": ("tab:green", "^", "NLSD, tracking poles x λ")}
    for law, (color, marker, label) in style.items():
        pts = [p for p in results if p["law"] == law and p["param"] != "shipped" and p["stable"]]
        ax.plot([p["mse"] for p in pts], [p["swing"] for p in pts], marker=marker, color=color, label=label)
        for p in pts:
            ax.annotate(f"{p['value']:g}", (p["mse"], p["swing"]), textcoords="offset points", xytext=(4, 4),
                        fontsize=7, color=color)
    defaults = {("nlpt", 1.0): "NLPT default", ("nlls", 1.0): "NLLS default"}
    for p in results:
        name = defaults.get((p["law"], p["value"])) if p["param"] != "shipped" else "NLSD shipped"
        if name and p["stable"]:
            ax.plot(p["mse"], p["swing"], marker="*", markersize=14, color="black", zorder=5)
            ax.annotate(name, (p["mse"], p["swing"]), textcoords="offset points", xytext=(6, -12), fontsize=8)
    ax.axvline(GOAL["mse"], color="grey", ls="--", lw=0.8)
    ax.axhline(GOAL["swing_deg"], color="grey", ls="--", lw=0.8)
    ax.fill_between([1e-5, GOAL["mse"]], 0, GOAL["swing_deg"], color="green", alpha=0.07, label="issue 15 goal")
    ax.set_xscale("log")
    ax.set_yscale("log")
    mses = [p["mse"] for p in results if p["stable"]]
    ax.set_xlim(min(mses) / 1.5, max(mses) * 1.5)
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter

    ax.yaxis.set_major_locator(FixedLocator([1, 1.5, 2, 3, 5, 7, 10, 15, 20, 30]))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("tracking MSE, max(x, y) (m²)")
    ax.set_ylabel("load swing after 5 s, max(γ1, γ2) (deg)")
    ax.set_title("square at 100 Hz (truth state): tracking vs swing")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "figures" / "pareto_tradeoff.png"))
    ap.add_argument("--workers", type=int, default=1)
    args = ap.parse_args(argv)
    pts = sweep_points()
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as pool:
            results = list(pool.map(fly, pts))
    else:
        results = [fly(p) for p in pts]
    out = Path(args.out)
    plot(results, out)
    print(json.dumps({"scenario": "square", "rate_hz": 100.0, "goal": GOAL, "figure": str(out), "points": results}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Design the cascade's ``default`` gain set for a sampled (ZOH) controller.

The thesis tuned its cascade in continuous time; at 100 Hz those gains leave a
pitch/rotor-tilt mode with damping 0.005 (NLPT) and make NLLS unstable. This
script places each loop's continuous poles from a few parameters (a bandwidth
and a damping ratio per loop, PID integrator at a fixed fraction of the
bandwidth) and searches them (Nelder-Mead on log-parameters) to maximise the
smallest damping ratio of the *exact* sampled-data closed loop at hover
(:func:`autopilot.control.analysis.discrete_closed_loop_matrix`), for NLPT and
NLLS together, then for PENDULUM (l = 2 m) with the inner loops fixed.

NLPT feeds nothing back from the load, so its two load-swing mode pairs keep the
damping that friction gives them (zeta ~ 0.05, as in the thesis's own 4.81);
those modes (load participation > 0.5) are only required to keep zeta >= 0.01.

Run: ``python scripts/design_cascade_gains.py [--rate 100] [--iters 600]``; prints
the gain set as YAML and the worst damping per mode.
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import json
import math

import numpy as np
from scipy.optimize import minimize

from autopilot.control.analysis import (discrete_closed_loop_matrix, load_participation,
                                        pendulum_equilibrium, zoh_plant)
from autopilot.control.gains import PID, GainSet, InnerGains, OuterGains, load_controllers
from dynamics.equilibrium import hover_equilibrium
from dynamics.model import TiltrotorModel
from dynamics.params import load_vehicle


def pd(w: float, zeta: float) -> PID:
    """s^2 + 2 zeta w s + w^2 for e_dd = kd e_d + kp e (gains negative)."""
    return PID(kp=-w * w, kd=-2 * zeta * w)


def pid(w: float, zeta: float, ratio: float) -> PID:
    """(s + a)(s^2 + 2 zeta w s + w^2), a = ratio * w."""
    a = ratio * w
    return PID(kp=-(w * w + 2 * zeta * w * a), ki=-a * w * w, kd=-(a + 2 * zeta * w))


INNER_KEYS = ("w_alpha", "z_alpha", "w_phi", "z_phi", "w_z", "z_z", "w_theta", "z_theta", "w_psi", "z_psi")
# The z loop is decoupled from every lightly damped mode: it stays at the bandwidth chosen
# here (the thesis's z poles are 5-10 rad/s) instead of drifting wherever the search likes.
FIXED = ("w_z", "z_z", "pw_z", "pz_z")
NLPT_KEYS = ("w_x", "z_x")
NLLS_KEYS = ("w_xl", "z_xl", "k_load_p", "k_load_i")
PEND_KEYS = ("w_d", "z_d", "w_p", "z_p") + tuple("p" + k for k in INNER_KEYS)
PID_RATIO = 0.4


def inner_gains(v: dict, prefix: str = "") -> InnerGains:
    g = lambda k: v[prefix + k]
    return InnerGains(z=pid(g("w_z"), g("z_z"), PID_RATIO), phi=pd(g("w_phi"), g("z_phi")),
                      theta=pd(g("w_theta"), g("z_theta")), psi=pid(g("w_psi"), g("z_psi"), PID_RATIO),
                      alpha=pd(g("w_alpha"), g("z_alpha")))


def build(base: GainSet, v: dict) -> GainSet:
    inner = inner_gains(v)
    pend_inner = inner_gains(v, "p") if "pw_z" in v else None
    x_nlpt = pid(v["w_x"], v["z_x"], PID_RATIO)
    x_nlls = pid(v["w_xl"], v["z_xl"], PID_RATIO)
    load = PID(kp=v["k_load_p"], ki=v["k_load_i"])
    d = pid(v["w_d"], v["z_d"], PID_RATIO)
    p = pd(v["w_p"], v["z_p"])
    modes = {"nlpt": OuterGains(x=x_nlpt, y=x_nlpt),
             "nlls": OuterGains(x=x_nlls, y=x_nlls, load=load),
             "pendulum": OuterGains(x=PID(kp=p.kp, kd=p.kd), y=PID(kp=p.kp, kd=p.kd), d=PID(-d.kp, -d.ki, -d.kd),
                                    inner=pend_inner)}
    return dc.replace(base, name="default", inner=inner, modes=modes)


def worst_damping(model, gains, mode, rate, eq, plant, skip_load: bool) -> float:
    J = discrete_closed_loop_matrix(model, gains, mode, rate, eq, plant)
    z, share = load_participation(J)
    s = np.log(z.astype(complex)) * rate
    keep = np.abs(s) > 1e-6
    zeta = -s.real / np.maximum(np.abs(s), 1e-300)
    if skip_load:
        load = keep & (share >= 0.5)
        keep &= share < 0.5
        # the friction-damped load modes must still be stable (zeta >= 0.01)
        return float(min(zeta[keep].min(), zeta[load].min() + 0.29 if load.any() else 1.0))
    return float(zeta[keep].min())


START = dict(w_alpha=50.0, z_alpha=0.9, w_phi=20.0, z_phi=0.9, w_z=6.0, z_z=0.9, w_theta=15.0, z_theta=0.9,
             w_psi=4.0, z_psi=0.9, w_x=1.0, z_x=0.9, w_xl=1.0, z_xl=0.9, k_load_p=2.0, k_load_i=1.0,
             w_d=6.0, z_d=0.8, w_p=0.6, z_p=0.9)


# Bandwidth floors (rad/s): below them tracking would be too slow to be useful.
FLOORS = {"w_z": 3.0, "w_psi": 2.0, "w_x": 0.8, "w_xl": 0.8, "w_p": 0.3, "w_phi": 5.0, "w_theta": 5.0,
          "w_alpha": 15.0, "w_d": 1.5, "pw_z": 3.0, "pw_psi": 1.0, "pw_phi": 4.0, "pw_theta": 4.0, "pw_alpha": 15.0}
# Damping-ratio band of each loop's own design poles.
ZETA_BAND = (0.5, 1.5)


def floor_penalty(v: dict) -> float:
    pen = sum(max(0.0, math.log(f / v[k])) for k, f in FLOORS.items() if k in v)
    pen += sum(max(0.0, ZETA_BAND[0] - v[k]) + max(0.0, v[k] - ZETA_BAND[1]) for k in v if k.startswith("z_"))
    return pen


def optimise(keys, v0, objective, iters):
    x0 = np.array([math.log(v0[k]) if v0[k] > 0 else v0[k] for k in keys])

    def f(x):
        v = dict(v0)
        v.update({k: math.exp(xi) for k, xi in zip(keys, x)})
        try:
            return objective(v)
        except (np.linalg.LinAlgError, ValueError, FloatingPointError):
            return 10.0

    res = minimize(f, x0, method="Nelder-Mead", options={"maxfev": iters, "xatol": 1e-3, "fatol": 1e-5})
    for _ in range(2):  # restarts rebuild the simplex around the best point
        res = minimize(f, res.x, method="Nelder-Mead", options={"maxfev": iters // 2, "xatol": 1e-3,
                                                                     "fatol": 1e-5})
    v = dict(v0)
    v.update({k: math.exp(xi) for k, xi in zip(keys, res.x)})
    return v, res.fun


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--iters", type=int, default=600)
    ap.add_argument("--start", help="JSON file of starting parameters (e.g. a previous run's)")
    ap.add_argument("--emit", action="store_true", help="no search: print the gain set of --start")
    args = ap.parse_args()
    base = load_controllers().gains("default")
    model = TiltrotorModel(load_vehicle())
    eq = hover_equilibrium(model)
    plant = zoh_plant(model, eq, args.rate)
    pmodel = TiltrotorModel(load_vehicle(overrides={"l": 2.0}))
    peq = pendulum_equilibrium(pmodel)
    pplant = zoh_plant(pmodel, peq, args.rate)

    def obj_hover(v):
        g = build(base, v)
        a = worst_damping(model, g, "nlpt", args.rate, eq, plant, True)
        b = worst_damping(model, g, "nlls", args.rate, eq, plant, False)
        # maximise the worst damping of both modes, mildly prefer faster position loops
        return -min(a, b, 0.6) - 0.02 * min(v["w_x"], 2.0) - 0.02 * min(v["w_xl"], 2.0) + floor_penalty(v)

    start = dict(START)
    if args.start:
        start.update(json.loads(open(args.start).read()))
    if args.emit:
        v = start
    else:
        keys = tuple(k for k in INNER_KEYS + NLPT_KEYS + NLLS_KEYS if k not in FIXED)
        v, f = optimise(keys, start, obj_hover, args.iters)

    def obj_pend(vp):
        g = build(base, vp)
        return -min(worst_damping(pmodel, g, "pendulum", args.rate, peq, pplant, False), 0.6) \
            - 0.02 * min(vp["w_p"], 1.0) + floor_penalty(vp)

    if not args.emit:
        v.update({"p" + k: v[k] for k in INNER_KEYS})
        v, fp = optimise(tuple(k for k in PEND_KEYS if k not in FIXED), v, obj_pend, args.iters)
    g = build(base, v)
    report = {m: worst_damping(pmodel if m == "pendulum" else model, g, m, args.rate,
                               peq if m == "pendulum" else eq, pplant if m == "pendulum" else plant,
                               m == "nlpt") for m in ("nlpt", "nlls", "pendulum")}
    pid_yaml = lambda p: "{" + ", ".join(f"{k}: {getattr(p, k):.6g}" for k in ("kp", "ki", "kd")
                                         if getattr(p, k) != 0) + "}"
    print("  default:")
    print("    inner:")
    for k in ("z", "phi", "theta", "psi", "alpha"):
        print(f"      {k}: {pid_yaml(getattr(g.inner, k))}")
    for m in ("nlpt", "nlls", "pendulum"):
        o = g.modes[m]
        print(f"    {m}:")
        print(f"      x: {pid_yaml(o.x)}")
        print(f"      y: {pid_yaml(o.y)}")
        if m == "nlls":
            print(f"      load: {pid_yaml(o.load)}")
        if m == "pendulum":
            print(f"      d: {pid_yaml(o.d)}")
            print("      inner:")
            for k in ("z", "phi", "theta", "psi", "alpha"):
                print(f"        {k}: {pid_yaml(getattr(o.inner, k))}")
    print(json.dumps({"worst_damping": report, "parameters": v}))


if __name__ == "__main__":
    main()

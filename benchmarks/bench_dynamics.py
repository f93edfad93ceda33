"""Plant speed and accuracy (issues: dynamics, 14).

Prints microseconds per forward-dynamics call, per Christoffel matrix C(q, qd), per
RK4 step and per 10 ms control period, the real-time factor at the default substep
while holding the equilibrium input, and the position error against
scipy's solve_ivp (DOP853, rtol 1e-10) over 2 s from a disturbed hover
(load swung 0.3 rad, attitude off by 0.1 rad). The last line is one JSON object.

The plant stage (issue 14): CPU microseconds per 10 ms period of the SITL's plant
(``ground=True``), ``update`` plus the log's ``tension_and_load`` under the next input
as sitl/vehicle.py does, for the rod hovering at 10 m (the thesis scenarios), the
cable hovering at 10 m (taut: the mission's flight), and the cable on the ground
(vehicle at rest on the gear, load slack on the ground beside it: the mission's
ground phases, slack model and contact). Measured before the compiled kernels
(dynamics/compiled.py) and after, on the same shared 2-core machine (CPU time, best of 5):

    plant stage, us per period      before    after
    rod, air                          62.6     12.9
    cable, air                        85.4     16.9
    cable, on the ground             158.6     32.6

(after: 13-24 and 33-46 us when the other jobs on the machine load it). Plant.update
alone, without the log's tension (~4 us): 8.4 us (rod), 12.2 us (cable in the air).
"""

from __future__ import annotations

import json
import time

import numpy as np
from scipy.integrate import solve_ivp

from dynamics.equilibrium import hover_equilibrium
from dynamics.integrate import Plant, rk4_step
from dynamics.model import TiltrotorModel
from dynamics.params import load_vehicle
from dynamics.state import State

DEFAULT_SUBSTEP = 0.01


def per_call_us(fn, n: int) -> float:
    fn()
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


def plant_period_us(plant: Plant, u: np.ndarray, n: int = 1000) -> float:
    """CPU microseconds per 10 ms period: ``update`` and the log's ``tension_and_load`` (best of 5 runs of n)."""
    d = np.zeros(10)
    plant.update(u, 0.01, d)
    plant.tension_and_load(u)
    best = float("inf")
    for _ in range(5):
        t0 = time.process_time()
        for _ in range(n):
            plant.update(u, 0.01, d)
            plant.tension_and_load(u)
        best = min(best, (time.process_time() - t0) / n)
    return best * 1e6


def landed_plant(model: TiltrotorModel) -> Plant:
    """At rest on the gear at home, the load slack on the ground 0.3 m ahead (sitl/vehicle.py's ground spawn)."""
    p = model.params
    gear = np.array(p.gear_points)
    x = np.zeros(20)
    x[2] = -float(gear[:, 2].min()) - (p.m1 + p.m2 + p.m3) * p.g / (len(gear) * p.ground_stiffness)
    plant = Plant(model, State(x), substep=DEFAULT_SUBSTEP, ground=True)
    plant.set_slack(x[:8], x[10:18], np.array([0.3, 0.0, -p.m4 * p.g / p.load_ground_stiffness]), np.zeros(3))
    plant.rest_on_ground()
    return plant


def plant_stage() -> dict[str, float]:
    """:func:`plant_period_us` for the rod and the cable in the air, and the cable on the ground."""
    out = {}
    for tether in ("rod", "cable"):
        model = TiltrotorModel(load_vehicle(overrides={"tether": tether}))
        eq = hover_equilibrium(model, position=(0.0, 0.0, 10.0))
        out[f"{tether}_air"] = plant_period_us(Plant(model, State(eq.x), substep=DEFAULT_SUBSTEP, ground=True), eq.u)
    out["cable_ground"] = plant_period_us(landed_plant(model), np.zeros(4), 300)
    return out


def main() -> None:
    model = TiltrotorModel(load_vehicle(overrides={"tether": "rod"}))      # the thesis's model
    eq = hover_equilibrium(model)
    rng = np.random.default_rng(0)
    q, qd = rng.normal(size=10), rng.normal(size=10)
    x = np.concatenate([q, qd])
    u = eq.u.copy()

    fd_us = per_call_us(lambda: model.forward_dynamics(q, qd, u), 20000)
    c_us = per_call_us(lambda: model.coriolis_matrix(q, qd), 20000)
    m_us = per_call_us(lambda: model.mass_matrix(q), 20000)
    rk4_us = per_call_us(lambda: rk4_step(model, x, u, DEFAULT_SUBSTEP), 5000)

    # real-time factor: 60 s of hover at the default substep, equilibrium input held
    plant = Plant(model, State(eq.x), substep=DEFAULT_SUBSTEP)
    t0 = time.perf_counter()
    for _ in range(6000):
        plant.update(eq.u, 0.01)
    rtf = 60.0 / (time.perf_counter() - t0)

    x0 = eq.x.copy()
    x0[8] += 0.3
    x0[3:6] += 0.1
    ref = solve_ivp(lambda t, s: model.state_derivative(s, eq.u), (0.0, 2.0), x0,
                    rtol=1e-10, atol=1e-12, method="DOP853").y[:, -1]
    errors = {}
    for h in (0.01, 0.005, 0.002):
        p = Plant(model, State(x0), substep=h)
        for _ in range(200):
            p.update(eq.u, 0.01)
        errors[h] = float(np.abs(p.state.x[:3] - ref[:3]).max())

    stage = plant_stage()

    print(f"forward dynamics      {fd_us:8.2f} us")
    print(f"Christoffel C(q, qd)  {c_us:8.2f} us")
    print(f"mass matrix M(q)      {m_us:8.2f} us")
    print(f"RK4 step              {rk4_us:8.2f} us")
    print(f"real-time factor      {rtf:8.1f} x  (substep {DEFAULT_SUBSTEP * 1e3:g} ms, hover, 60 s)")
    for h, e in errors.items():
        print(f"position error vs solve_ivp over 2 s, substep {h * 1e3:g} ms: {e:.2e} m")
    for name, us in stage.items():
        print(f"plant stage {name:13s} {us:8.2f} us per 10 ms period (update + tension_and_load, CPU time)")
    print(json.dumps({
        "forward_dynamics_us": round(fd_us, 2), "christoffel_us": round(c_us, 2),
        "mass_matrix_us": round(m_us, 2), "rk4_step_us": round(rk4_us, 2),
        "realtime_factor": round(rtf, 1), "substep_s": DEFAULT_SUBSTEP,
        "position_error_2s_m": errors[DEFAULT_SUBSTEP],
        "position_error_2s_by_substep_m": {str(k): v for k, v in errors.items()},
        "plant_stage_us_per_period": {k: round(v, 2) for k, v in stage.items()},
    }))


if __name__ == "__main__":
    main()

"""Plant speed and accuracy (issue: dynamics).

Prints microseconds per forward-dynamics call, per Christoffel matrix C(q, qd), per
RK4 step and per 10 ms control period, the real-time factor at the default substep
while holding the equilibrium input, and the position error against
scipy's solve_ivp (DOP853, rtol 1e-10) over 2 s from a disturbed hover
(load swung 0.3 rad, attitude off by 0.1 rad). The last line is one JSON object.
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

    print(f"forward dynamics      {fd_us:8.2f} us")
    print(f"Christoffel C(q, qd)  {c_us:8.2f} us")
    print(f"mass matrix M(q)      {m_us:8.2f} us")
    print(f"RK4 step              {rk4_us:8.2f} us")
    print(f"real-time factor      {rtf:8.1f} x  (substep {DEFAULT_SUBSTEP * 1e3:g} ms, hover, 60 s)")
    for h, e in errors.items():
        print(f"position error vs solve_ivp over 2 s, substep {h * 1e3:g} ms: {e:.2e} m")
    print(json.dumps({
        "forward_dynamics_us": round(fd_us, 2), "christoffel_us": round(c_us, 2),
        "mass_matrix_us": round(m_us, 2), "rk4_step_us": round(rk4_us, 2),
        "realtime_factor": round(rtf, 1), "substep_s": DEFAULT_SUBSTEP,
        "position_error_2s_m": errors[DEFAULT_SUBSTEP],
        "position_error_2s_by_substep_m": {str(k): v for k, v in errors.items()},
    }))


if __name__ == "__main__":
    main()

"""Plant step cost with the cable and the ground (issue 12), beside the thesis's rod in the air.

Microseconds per 10 ms control period (one RK4 substep, the SITL's default) of:
``rod_air`` (the thesis's model hovering: the reference, 41 us on main before the cable),
``cable_taut_air`` (hovering on the cable: + the tension check per substep),
``cable_slack_air`` (the vehicle hovering, the load falling free inside the cable's length),
``ground`` (landed at rest: four gear contacts and the load's, slack), and
``liftoff`` (the ground cycle's first 4 s under NLLS: ground, lift-off impulse, taut flight;
the SITL's whole update, sensors excluded). Goals: <= 100 us in the air, <= 500 us on the ground.
Best of 3 repeats (10 for the short slack phase). The last line is one JSON object.
"""

from __future__ import annotations

import json
import os
import time

import numpy as np

from configuration import load_config
from dynamics.equilibrium import hover_equilibrium
from dynamics.integrate import Plant
from dynamics.model import TiltrotorModel
from dynamics.params import load_vehicle
from dynamics.state import State
from sitl.vehicle import SitlVehicle


def best_us(make, steps: int, repeats: int = 3) -> float:
    """Best per-step time (us) of ``steps`` calls of the step function ``make()`` returns (fresh each repeat)."""
    best = float("inf")
    for _ in range(repeats):
        step = make()
        t0 = time.perf_counter()
        for _ in range(steps):
            step()
        best = min(best, (time.perf_counter() - t0) / steps)
    return best * 1e6


def hover(tether: str):
    model = TiltrotorModel(load_vehicle(overrides={"tether": tether}))
    eq = hover_equilibrium(model, position=(0.0, 0.0, 10.0))

    def make():
        plant = Plant(model, State(eq.x), ground=True)
        return lambda: plant.update(eq.u, 0.01)
    return make


def slack_fall():
    params = load_vehicle(overrides={"tether": "cable"})
    model = TiltrotorModel(params)
    eq = hover_equilibrium(TiltrotorModel(params.with_overrides({"m4": 1e-9})), position=(0.0, 0.0, 10.0))

    def make():
        plant = Plant(model, State(eq.x), ground=True)
        plant.set_slack(eq.q[:8], np.zeros(8), eq.q[:3], np.zeros(3))    # load at the hinge: 0.32 s of free fall
        return lambda: plant.update(eq.u, 0.01)
    return make


def landed():
    conf = load_config({}, command="sitl")

    def make():
        v = SitlVehicle(conf.vehicle, conf.sitl, conf.gps)
        return lambda: v.update(np.zeros(4))
    return make


def liftoff_us() -> float:
    from sim.runner import build_flight, scenario_plan
    from sim.scenario import build_reference, load_scenario

    sc = load_scenario("ground-cycle")
    none = dict(rate_hz=None, gains=None, overrides=None, uncertainty=None, substep=None, estimator=None)
    best = float("inf")
    for _ in range(3):
        flight = build_flight(scenario_plan(sc, "nlls", seed=0, **none))
        ap, v = flight.autopilot.ap, flight.sitl.v
        ap.follow_trajectory(build_reference(sc, v.spawn_position))
        ap.arm(force=False)
        commands = []
        for _ in range(400):                         # fly it once to record the commands
            frame = v.sensors()
            u = ap.control_step(frame)
            commands.append(u.copy())
            v.update(u)
        fresh = build_flight(scenario_plan(sc, "nlls", seed=0, **none)).sitl.v
        t0 = time.perf_counter()
        for u in commands:
            fresh.update(u)
        best = min(best, (time.perf_counter() - t0) / len(commands))
    return best * 1e6


def main() -> None:
    out = {
        "rod_air_us": round(best_us(hover("rod"), 1000), 1),
        "cable_taut_air_us": round(best_us(hover("cable"), 1000), 1),
        "cable_slack_air_us": round(best_us(slack_fall(), 30, repeats=10), 1),   # 0.3 s of free fall a run
        "ground_us": round(best_us(landed(), 1000), 1),
        "liftoff_us": round(liftoff_us(), 1),
        "goal_air_us": 100.0, "goal_ground_us": 500.0,
        "load_average": round(os.getloadavg()[0], 2),
    }
    for k, v in out.items():
        print(f"{k:22s} {v}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()

"""Cost of one cascade control step (NLPT, NLLS, PENDULUM) and of one runner period. Last line: JSON."""

from __future__ import annotations

import json
import time


from autopilot.control.cascade import CascadeController, RefPoint
from autopilot.control.gains import load_controllers
from dynamics.equilibrium import hover_equilibrium
from dynamics.model import TiltrotorModel
from dynamics.params import load_vehicle


def main() -> None:
    out = {}
    g = load_controllers().gains("default")
    for mode in ("nlpt", "nlls", "pendulum"):
        model = TiltrotorModel(load_vehicle(overrides={"l": 2.0} if mode == "pendulum" else None))
        eq = hover_equilibrium(model, inverted=mode == "pendulum")
        ctl = CascadeController(model, g, mode)
        x = eq.x.copy()
        x[0] += 0.05
        ref = RefPoint(pos=eq.q[:3].copy())
        for _ in range(100):
            ctl.step(x, ref, 0.01)
        n = 3000
        t0 = time.perf_counter()
        for _ in range(n):
            ctl.step(x, ref, 0.01)
        out[f"{mode}_us"] = round((time.perf_counter() - t0) / n * 1e6, 1)
    print("cascade step: " + ", ".join(f"{k[:-3].upper()} {v} us" for k, v in out.items()))
    print(json.dumps(out))


if __name__ == "__main__":
    main()

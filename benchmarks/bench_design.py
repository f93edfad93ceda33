"""Sampled-loop LMI synthesis times (issue 15): D-stable and H-infinity at 100 Hz, thesis region.

Runs :func:`autopilot.control.lmi.design_dstable_discrete` (the default selection of
``tiltrotor design dstable --discrete``: the in-region gain of least H2 cost, :func:`thesis_h2_cost`) and (unless
``--dstable-only``) :func:`design_hinf_discrete`: the default route from the least-H2 gain solved by
SDPA (``design hinf --discrete``, inner and matched cone: keys ``hinf``, ``hinf_matched``) and (unless
``--h2-only``) the common-certificate design (``--select margin``, key ``hinf_margin``), on the
nominal vehicle, and reports per design the solver status,
the wall time of each stage, the sampled-loop verification (largest |z|, smallest region margin,
||H||_inf by symplectic bisection and by sweep) and the machine load (1-min average) at start
and end, since the 2-core machine is shared. Usage: ``bench_design.py [--dstable-only | --h2-only] [--rate HZ]``.
Last line: JSON.
"""

from __future__ import annotations

import json
import os
import sys
import time
import warnings

import numpy as np

from autopilot.control import lmi
from dynamics.equilibrium import hover_equilibrium
from dynamics.linearize import extend_with_integrals, linearize
from dynamics.model import TiltrotorModel
from dynamics.params import load_vehicle


def record(design, wall: float, load0: float) -> dict:
    z = design.poles
    return {"status": design.status, "wall_s": round(wall, 2), "solve_s": round(design.solve_s, 2),
            "stages": design.stages, "in_region": bool(design.in_region),
            "max_abs_z": float(np.abs(z).max()), "min_margin": float(design.z_region.margins(z).min()),
            "hinf": design.hinf, "hinf_sweep": design.hinf_sweep, "gamma_bound": design.gamma_tilde,
            "h2": design.h2, "h2_bound": design.h2_bound,
            "max_position_gain": float(np.abs(design.K[:, :3]).max()),
            "load_start": load0, "load_end": os.getloadavg()[0]}


def main(argv: list[str]) -> dict:
    rate = float(argv[argv.index("--rate") + 1]) if "--rate" in argv else 100.0
    model = TiltrotorModel(load_vehicle())
    eq = hover_equilibrium(model)
    lin = extend_with_integrals(linearize(model, eq.x, eq.u))
    out = {"rate_hz": rate, "cpus": os.cpu_count()}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        load0, t0 = os.getloadavg()[0], time.perf_counter()
        d = lmi.design_dstable_discrete(lin, lmi.THESIS_REGION, rate, h2=lmi.thesis_h2_cost())
        out["dstable"] = record(d, time.perf_counter() - t0, load0)
        print(f"dstable: {d.status}, {out['dstable']['wall_s']} s", file=sys.stderr)
        if "--dstable-only" in argv:
            return out
        h2 = lmi.thesis_h2_cost(columns=lmi.ALL_DISTURBANCES)
        for key, kw in (("hinf", {"h2": h2}), ("hinf_matched", {"h2": h2, "cone_rule": "matched"}),
                        ("hinf_margin", {})):
            if key == "hinf_margin" and "--h2-only" in argv:
                continue
            load0, t0 = os.getloadavg()[0], time.perf_counter()
            h = lmi.design_hinf_discrete(lin, lmi.THESIS_REGION, lmi.thesis_weights(), rate, **kw)
            out[key] = record(h, time.perf_counter() - t0, load0)
            print(f"{key}: {h.status}, {out[key]['wall_s']} s, ||H|| {h.hinf:.4g}", file=sys.stderr)
    return out


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1:])))

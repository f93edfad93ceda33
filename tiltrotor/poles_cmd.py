"""``tiltrotor poles``: closed-loop poles of the cascade at hover, sampled (ZOH) or continuous."""

from __future__ import annotations

import argparse
import json


# The thesis's closed loop with Table 4.2 (NLPT), eq. (4.81).
THESIS_4_81 = [-96.34, -30.01 - 105.16j, -30.01 + 105.16j, -25.528, -19.87, -11.46 - 14.33j, -11.46 + 14.33j,
               -9.69, -6.40, -5.17, -4.75 - 0.99j, -4.75 + 0.99j, -2.92 - 0.86j, -2.92 + 0.86j, -1.29 - 3.73j,
               -1.29 + 3.73j, -0.69 - 0.16j, -0.69 + 0.16j, -0.57 - 0.23j, -0.57 + 0.23j, -0.33 - 3.93j,
               -0.33 + 3.93j, -0.23 - 4.40j, -0.23 + 4.40j]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--controller", default="nlpt", choices=("nlpt", "nlls", "pendulum", "nlsd"))
    parser.add_argument("--rate", type=float, dest="rate_hz", help="control rate in Hz (default 100)")
    parser.add_argument("--gains", help="gain set: default or thesis")
    parser.add_argument("--continuous", action="store_true",
                        help="the continuous-time closed loop (the thesis's check, 4.81) instead of the ZOH one")
    parser.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], dest="overrides",
                        help="vehicle override (the pendulum uses l=2.0 unless set)")
    parser.add_argument("--json", action="store_true")


def compute(controller: str, rate_hz: float | None, gains: str | None, continuous: bool, overrides=()):
    from autopilot.control.analysis import continuous_closed_loop, discrete_closed_loop
    from autopilot.control.gains import load_controllers
    from dynamics.model import TiltrotorModel
    from dynamics.params import load_vehicle

    from configuration import COMMAND_FILES, split_set

    per = split_set(list(overrides), COMMAND_FILES["poles"], "poles")
    ov = per["vehicle"]
    if controller == "pendulum":
        ov.setdefault("l", 2.0)
    model = TiltrotorModel(load_vehicle(overrides=ov))
    from autopilot.config import load_autopilot_config

    cp = load_controllers(overrides=per["controllers"],
                          rate_hz=load_autopilot_config(overrides=per["autopilot"]).rate_hz)
    g = cp.gains(gains)
    rate = rate_hz or cp.rate_hz
    return (continuous_closed_loop(model, g, controller) if continuous
            else discrete_closed_loop(model, g, controller, rate)), g.name, rate


def run(args: argparse.Namespace) -> int:
    res, gname, rate = compute(args.controller, args.rate_hz, args.gains, args.continuous, args.overrides)
    zeta = res.damping
    if args.json:
        print(json.dumps({"controller": args.controller, "gains": gname,
                          "rate_hz": None if args.continuous else rate,
                          "poles": [[p.real, p.imag] for p in res.poles], "damping": zeta.tolist(),
                          "min_damping": res.min_damping(), "stable": res.stable,
                          "structural_zeros": res.structural}))
        return 0
    from rich.console import Console
    from rich.table import Table

    where = "continuous time" if args.continuous else f"{rate:g} Hz, zero-order hold, s = ln(z)·f"
    table = Table(title=f"{args.controller.upper()} closed loop at hover, gains '{gname}' ({where})")
    table.add_column("#", justify="right")
    table.add_column("pole (1/s)", justify="right")
    table.add_column("damping", justify="right")
    show_thesis = args.controller == "nlpt" and args.continuous and gname == "thesis"
    if show_thesis:
        table.add_column("thesis (4.81)", justify="right")
    thesis = sorted(THESIS_4_81, key=lambda c: (c.real, c.imag))
    for i, (p, z) in enumerate(zip(res.poles, zeta)):
        row = [str(i + 1), f"{p.real:9.3f} {p.imag:+9.3f}j", "" if abs(p) < 1e-6 else f"{z:.3f}"]
        if show_thesis:
            row.append(f"{thesis[i].real:8.2f} {thesis[i].imag:+8.2f}j" if i < len(thesis) else "")
        table.add_row(*row)
    console = Console()
    console.print(table)
    console.print(f"stable: {'yes' if res.stable else 'NO'}   smallest damping ratio: {res.min_damping():.3f}"
                  + (f"   poles at the origin from redundant integrators: {res.structural}" if res.structural else ""))
    return 0 if res.stable else 1

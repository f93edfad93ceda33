"""``tiltrotor demo`` (``make demo``): what the project can show today.

The hover equilibrium, then 10 s of open-loop flight holding the equilibrium
input. The open loop is unstable (eigenvalue near +3.03 rad/s, section 3.3.2),
so the demo reports how far round-off alone carries the vehicle.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from .equilibrium_cmd import add_vehicle_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--duration", type=float, default=10.0, help="open-loop simulation length (s)")
    parser.add_argument("--substep", type=float, default=0.01, help="RK4 substep (s)")
    add_vehicle_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from dynamics.equilibrium import hover_equilibrium
    from dynamics.integrate import Plant
    from dynamics.kinematics import COORDINATE_NAMES
    from dynamics.linearize import linearize
    from dynamics.model import TiltrotorModel
    from dynamics.params import load_vehicle
    from dynamics.state import State

    from . import equilibrium_cmd

    console = Console()
    equilibrium_cmd.run(argparse.Namespace(psi=0.0, vehicle=args.vehicle, overrides=args.overrides, json=False))

    model = TiltrotorModel(load_vehicle(args.vehicle, args.overrides))
    eq = hover_equilibrium(model)
    unstable = max(np.linalg.eigvals(linearize(model, eq.x, eq.u).A).real)
    plant = Plant(model, State(eq.x), substep=args.substep)
    dt = 0.01
    n = int(round(args.duration / dt))
    dev = np.zeros(10)
    t0 = time.perf_counter()
    for _ in range(n):
        plant.update(eq.u, dt)
        dev = np.maximum(dev, np.abs(plant.state.q - eq.q))
    wall = time.perf_counter() - t0

    table = Table(title=f"Open-loop hover from the equilibrium, {args.duration:g} s, input held at u_R")
    table.add_column("coordinate")
    table.add_column("max |q - q_R|", justify="right")
    table.add_column("final q", justify="right")
    for name, d, v in zip(COORDINATE_NAMES, dev, plant.state.q):
        table.add_row(name, f"{d:.3e}", f"{v:+.6f}")
    console.print(table)
    console.print(f"{n} control periods of {dt * 1e3:.0f} ms, RK4 substep {args.substep * 1e3:g} ms: "
                  f"{args.duration / wall:.0f}x real time. Largest open-loop eigenvalue {unstable:+.3f} 1/s "
                  f"(unstable): an initial round-off error of 1e-16 can grow by up to e^({unstable:.2f}*{args.duration:g}) = "
                  f"{np.exp(unstable * args.duration):.1e}; the drift above is that round-off, not a model error.")
    return 0

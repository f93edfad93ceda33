"""``tiltrotor equilibrium``: the hover equilibrium of (3.36) beside the thesis's (3.37)."""

from __future__ import annotations

import argparse
import json

import numpy as np

from dynamics.kinematics import COORDINATE_NAMES, INPUT_NAMES

# Thesis values (3.37); one alpha printed, gamma not printed.
THESIS_3_37 = {"phi": 0.0018162, "theta": 0.0348383, "alpha_R": -0.0353406,
               "f_R": 8.0100, "f_L": 7.6839, "tau_alpha_R": 0.0, "tau_alpha_L": 0.0}


def add_vehicle_arguments(parser: argparse.ArgumentParser) -> None:
    """--vehicle FILE and --set key=value, shared by every command that builds a model."""
    parser.add_argument("--vehicle", metavar="FILE", help="vehicle parameter file (default params/vehicle.yaml)")
    parser.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], dest="overrides",
                        help="override a vehicle parameter for this run, e.g. --set vehicle.l=2.0 or l=2.0 "
                             "(repeatable)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--psi", type=float, default=0.0, metavar="RAD", help="yaw of the equilibrium (rad)")
    add_vehicle_arguments(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object {q, u, residual}")


def run(args: argparse.Namespace) -> int:
    from dynamics.equilibrium import hover_equilibrium
    from dynamics.model import TiltrotorModel
    from dynamics.params import load_vehicle

    from configuration import split_set

    params = load_vehicle(args.vehicle, split_set(args.overrides, ("vehicle",), "equilibrium")["vehicle"])
    model = TiltrotorModel(params)
    eq = hover_equilibrium(model, args.psi)
    qdd = model.forward_dynamics(eq.q, np.zeros(10), eq.u)
    if args.json:
        print(json.dumps({"q": eq.q.tolist(), "u": eq.u.tolist(), "residual": eq.residual}))
        return 0
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"Hover equilibrium, psi = {args.psi:g} rad (B(q) u = G(q), eq. 3.36)")
    table.add_column("quantity")
    table.add_column("this model", justify="right")
    table.add_column("thesis (3.37)", justify="right")
    table.add_column("difference", justify="right")
    for name, value in [*zip(COORDINATE_NAMES[3:], eq.q[3:]), *zip(INPUT_NAMES, eq.u)]:
        ref = THESIS_3_37.get(name)
        diff = "" if ref is None or ref == 0 else f"{(value - ref) / abs(ref):+.2%}"
        table.add_row(name, f"{value:.7f}", "" if ref is None else f"{ref:.7f}", diff)
    console = Console()
    console.print(table)
    console.print(f"residual max|B u - G| = {eq.residual:.2e}   max|q_dd| at equilibrium = "
                  f"{np.max(np.abs(qdd)):.2e}   vehicle: {params.source}")
    return 0

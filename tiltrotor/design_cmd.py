"""``tiltrotor design dstable|hinf``: LMI synthesis of the chapter-3 gains, verified and stored.

Linearises the vehicle at hover (3.36)-(3.38) with the integral states (3.32), solves
(3.19)-(3.21) (``dstable``) or (3.19)-(3.21) with (3.31) minimising gamma~ (``hinf``,
weights (3.39)-(3.40)) with cvxpy + Clarabel, verifies the gain independently of the
solver (eig(A + B K) inside the region; ||H||_inf of the closed loop by Hamiltonian
bisection) and writes K with its design inputs and the vehicle fingerprint to
``params/gains_<kind>.yaml``. A gain whose poles are not in the region is never written.

    python -m tiltrotor.design_cmd dstable --json
    python -m tiltrotor.design_cmd hinf --region 1,40,80      # milder variant
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from tiltrotor.equilibrium_cmd import add_vehicle_arguments

    parser.add_argument("kind", choices=("dstable", "hinf"),
                        help="dstable: (3.19)-(3.21); hinf: (3.19)-(3.21) + (3.31), min gamma~")
    parser.add_argument("--out", metavar="FILE",
                        help="gain file to write (default params/gains_<kind>.yaml; with --region, "
                             "params/gains_<kind>_a<alpha>_c<cone>_r<radius>.yaml)")
    parser.add_argument("--json", action="store_true",
                        help='print {"K", "poles", "in_region", "hinf", "solve_s", ...} as one JSON object')
    parser.add_argument("--region", metavar="ALPHA,CONE_DEG,RADIUS",
                        help="D-region Re(s) < -alpha, |Im s| < tan(cone)|Re s|, |s| < radius "
                             "(default thesis 2.4,18,80)")
    parser.add_argument("--psi", type=float, default=0.0, metavar="RAD", help="yaw of the hover equilibrium")
    parser.add_argument("--no-write", action="store_true", help="design and verify only")
    add_vehicle_arguments(parser)


def _default_out(kind: str, region, custom: bool) -> Path:
    from dynamics.config import params_path

    if not custom:
        return params_path(f"gains_{kind}.yaml")
    tag = f"a{region.alpha:g}_c{math.degrees(region.cone):g}_r{region.radius:g}".replace(".", "p")
    return params_path(f"gains_{kind}_{tag}.yaml")


def run(args: argparse.Namespace) -> int:
    from autopilot.control import lmi
    from autopilot.control.linear_gains import save_gains
    from dynamics.config import ParamError
    from dynamics.equilibrium import hover_equilibrium
    from dynamics.linearize import extend_with_integrals, is_controllable, linearize
    from dynamics.model import TiltrotorModel
    from dynamics.params import load_vehicle

    from configuration import split_set

    params = load_vehicle(args.vehicle, split_set(args.overrides, ("vehicle",), "design")["vehicle"])
    try:
        region = lmi.Region.parse(args.region) if args.region else lmi.THESIS_REGION
    except ValueError as exc:
        raise ParamError("--region", None, str(exc)) from None
    model = TiltrotorModel(params)
    eq = hover_equilibrium(model, args.psi)
    lin = extend_with_integrals(linearize(model, eq.x, eq.u))
    if not is_controllable(lin.A, lin.B_u):
        print("tiltrotor design: the 24-state linearisation is not controllable (PBH test, 3.3)", file=sys.stderr)
        return 1
    try:
        if args.kind == "dstable":
            design = lmi.design_dstable(lin, region)
        else:
            design = lmi.design_hinf(lin, region, lmi.thesis_weights())
    except lmi.LMIError as exc:
        print(f"tiltrotor design {args.kind}: {exc}", file=sys.stderr)
        return 1

    out = None
    if design.in_region and not args.no_write:
        out = Path(args.out) if args.out else _default_out(args.kind, region, bool(args.region))
        argv = ["tiltrotor", "design", args.kind] + (["--region", args.region] if args.region else []) + \
            [f"--set={o}" for o in args.overrides] + ([f"--psi={args.psi:g}"] if args.psi else [])
        save_gains(out, design, params, eq, command=shlex.join(argv))

    if args.json:
        d = design.summary()
        d["file"] = None if out is None else str(out)
        d["vehicle_fingerprint"] = params.fingerprint()
        print(json.dumps(d))
    else:
        re = design.poles.real
        print(f"{args.kind}: region Re(s) < -{region.alpha:g}, cone {math.degrees(region.cone):g} deg, "
              f"|s| < {region.radius:g}")
        print(f"  solver: {design.status}, {design.solve_s:.1f} s in {len(design.stages)} stages")
        print(f"  poles: Re in [{re.min():.3g}, {re.max():.3g}], max |s| {abs(design.poles).max():.3g}, "
              f"in region: {design.in_region}")
        if design.hinf is not None:
            print(f"  ||H||_inf verified {design.hinf:.4g} (LMI bound gamma~ {design.gamma_tilde:.4g}; "
                  f"thesis < 34.11)")
        print("  max |K| per input: " + ", ".join(f"{v:.3g}" for v in abs(design.K).max(axis=1)))
        print(f"  written: {out}" if out else "  not written" + ("" if design.in_region else
                                                                  " (poles outside the region)"))
    if design.status != "optimal":
        print(f"tiltrotor design: warning: final solver status {design.status!r} (gain verified independently)",
              file=sys.stderr)
    return 0 if design.in_region else 1


def main(argv: list[str] | None = None) -> int:
    from dynamics.config import ParamError

    parser = argparse.ArgumentParser(prog="python -m tiltrotor.design_cmd",
                                     description="LMI synthesis of the chapter-3 linear gains")
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except ParamError as exc:
        print(f"tiltrotor design: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

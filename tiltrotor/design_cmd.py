"""``tiltrotor design dstable|hinf``: LMI synthesis of the chapter-3 gains, verified and stored.

Linearises the vehicle at hover (3.36)-(3.38) with the integral states (3.32), solves
(3.19)-(3.21) (``dstable``) or (3.19)-(3.21) with (3.31) minimising gamma~ (``hinf``,
weights (3.39)-(3.40)) with cvxpy + Clarabel, verifies the gain independently of the
solver (eig(A + B K) inside the region; ||H||_inf of the closed loop by Hamiltonian
bisection) and writes K with its design inputs and the vehicle fingerprint to
``params/gains_<kind>.yaml``. A gain whose poles are not in the region is never written.

    python -m tiltrotor.design_cmd dstable --json
    python -m tiltrotor.design_cmd hinf --region 1,40,80      # milder variant

``--discrete`` designs for the sampled loop at ``--rate`` (default ``autopilot.rate_hz``): the
24-state model discretised with the zero-order hold, the integral states as the law's
accumulators, the region carried to the z-plane (``autopilot.control.lmi.ZRegion``) and, for
``hinf``, the discrete bounded-real lemma; the gain is verified on the sampled loop (z
eigenvalues in the z-region, ||H||_inf by symplectic bisection and by a frequency sweep up
to Nyquist). ``--noise-aware`` adds the bound on the control response to the LKFUI's
estimation error (``NoiseBound``). The discrete D-stable gain is, among the gains with a common
certificate for the z-region, the one of least sampled-loop H2 cost (``--select h2``, the
default: ``lmi.thesis_h2_cost``) or the max-margin one (``--select margin``). ``hinf`` (``--select
h2``, the default) starts from the least-H2 gain of its own disturbance input (all of d, not only
the forces) and alternates separate certificates and the gain, within the noise bound if any,
solved by SDPA (the ``[sdpa]`` extra; ``--solver clarabel`` takes 8x longer); ``hinf --select
margin`` is the common-certificate H-inf stage from the max-margin gain. Default files:
``params/gains_<kind>.yaml`` for the discrete design (the set ``tiltrotor sim`` flies),
``params/gains_<kind>_margin.yaml`` for ``--select margin``, ``params/gains_<kind>_lkfui.yaml`` for
the noise-aware one, ``params/gains_<kind>_thesis.yaml`` for the continuous thesis design.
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
    parser.add_argument("--discrete", action="store_true",
                        help="design for the sampled loop (ZOH, discrete accumulators, z-plane region)")
    parser.add_argument("--rate", type=float, metavar="HZ",
                        help="sampled-loop rate for --discrete (default autopilot.rate_hz)")
    parser.add_argument("--cone", choices=("inner", "matched"), default="inner",
                        help="z-plane cone at z = 1: 'inner' stays inside the exact image of the s-region "
                             "(default), 'matched' takes the thesis angle")
    parser.add_argument("--select", choices=("h2", "margin"),
                        help="--discrete: dstable (not --noise-aware) takes the in-region gain of least H2 cost, "
                             "force disturbances to the thesis outputs (h2, the default), or the max-margin one; "
                             "hinf starts from the least-H2 gain of all its disturbances and alternates separate "
                             "certificates and the gain (h2, the default), or takes the common-certificate "
                             "H-inf stage from the max-margin gain (margin)")
    parser.add_argument("--solver", choices=("clarabel", "sdpa"),
                        help="--discrete: the SDP solver (default: sdpa for hinf's h2 route, from the [sdpa] "
                             "extra; clarabel otherwise)")
    parser.add_argument("--noise-aware", action="store_true",
                        help="with --discrete: bound |K_i e| over the 3-sigma LKFUI error ellipsoid")
    parser.add_argument("--noise-sigma", metavar="POS,VEL",
                        help="estimation error sigma per axis, m and m/s (default: the LKFUI's steady "
                             "covariance from params/estimator.yaml, 0.041 m and 0.033 m/s today)")
    parser.add_argument("--noise-du", default="6,0.6", metavar="THRUST,TORQUE",
                        help="allowed 3-sigma command response, N per rotor and N m per servo (default 6,0.6)")
    add_vehicle_arguments(parser)


def _default_out(kind: str, region, custom: bool, discrete: bool = False, noise: bool = False,
                 rate: float | None = None, default_rate: float | None = None, select: str | None = None,
                 cone: str = "inner") -> Path:
    from dynamics.config import params_path

    tags = []
    if custom:
        tags.append(f"a{region.alpha:g}_c{math.degrees(region.cone):g}_r{region.radius:g}".replace(".", "p"))
    if not discrete:
        if not custom:
            tags.append("thesis")
    else:
        if noise:
            tags.append("lkfui")
        if select == "margin":          # not the default (h2, both laws): it names the file and command
            tags.append(select)
        if cone != "inner":
            tags.append(cone)
        if rate is not None and rate != default_rate:
            tags.append(f"{rate:g}hz".replace(".", "p"))
    return params_path("_".join([f"gains_{kind}"] + tags) + ".yaml")


def _noise_bound(args, lmi):
    import numpy as np
    from dynamics.config import ParamError

    def pair(option: str, text: str, example: str) -> tuple[float, float]:
        try:
            a, b = (float(v) for v in text.split(","))
        except ValueError:
            raise ParamError(option, text, f"must be two numbers, e.g. {example}") from None
        if min(a, b) <= 0:
            raise ParamError(option, text, "must be positive")
        return a, b

    dt, dq = pair("--noise-du", args.noise_du, "6,0.6")
    if args.noise_sigma:
        sp, sv = pair("--noise-sigma", args.noise_sigma, "0.041,0.033")
        cov = np.diag([sp ** 2] * 3 + [sv ** 2] * 3)
    else:           # x, y, z, then their velocities: the filter's steady P (with its position-velocity terms)
        from autopilot.estimation.lkfui import load_estimator, steady_covariance

        cov = steady_covariance(load_estimator())
    return lmi.NoiseBound(states=(0, 1, 2, 10, 11, 12), cov=cov, du=np.array([dt, dt, dq, dq]))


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
    from configuration import load_config

    default_rate = float(load_config(files=("autopilot",), command="design").autopilot.rate_hz)
    rate = args.rate if args.rate is not None else default_rate
    if args.rate is not None and not args.discrete:
        raise ParamError("--rate", None, "only with --discrete (the continuous design has no rate)")
    if args.noise_aware and not args.discrete:
        raise ParamError("--noise-aware", None, "only with --discrete")
    if not rate > 0:
        raise ParamError("--rate", None, f"must be positive, got {rate:g}")
    if args.select is not None and not (args.discrete and (not args.noise_aware or args.kind == "hinf")):
        raise ParamError("--select", None, "only with --discrete (and for dstable without --noise-aware)")
    if args.solver is not None and not args.discrete:
        raise ParamError("--solver", args.solver, "only with --discrete")
    noise = _noise_bound(args, lmi) if args.noise_aware else None
    select = None if not args.discrete or (noise is not None and args.kind == "dstable") else args.select or \
        "h2"
    h2 = None if select != "h2" else lmi.thesis_h2_cost() if args.kind == "dstable" else \
        lmi.thesis_h2_cost(columns=lmi.ALL_DISTURBANCES)
    solver = {} if args.solver is None else {"solver": args.solver.upper()}
    try:
        if args.discrete and args.kind == "dstable":
            design = lmi.design_dstable_discrete(lin, region, rate, args.cone, noise, h2, **solver)
        elif args.discrete:
            design = lmi.design_hinf_discrete(lin, region, lmi.thesis_weights(), rate, args.cone, noise, h2,
                                              **solver)
        elif args.kind == "dstable":
            design = lmi.design_dstable(lin, region)
        else:
            design = lmi.design_hinf(lin, region, lmi.thesis_weights())
    except (lmi.LMIError, ValueError) as exc:
        print(f"tiltrotor design {args.kind}: {exc}", file=sys.stderr)
        return 1

    out = None
    if design.in_region and not args.no_write:
        out = Path(args.out) if args.out else _default_out(args.kind, region, bool(args.region), args.discrete,
                                                           args.noise_aware, rate, default_rate, select, args.cone)
        argv = ["tiltrotor", "design", args.kind] + (["--region", args.region] if args.region else []) + \
            [f"--set={o}" for o in args.overrides] + ([f"--psi={args.psi:g}"] if args.psi else [])
        if args.discrete:
            argv += ["--discrete", f"--rate={rate:g}"] + ([f"--cone={args.cone}"] if args.cone != "inner" else []) \
                + ([f"--select={select}"] if select == "margin" else []) \
                + ([f"--solver={args.solver}"] if args.solver else [])
        if args.noise_aware:
            argv += ["--noise-aware"] + ([f"--noise-sigma={args.noise_sigma}"] if args.noise_sigma else []) + \
                [f"--noise-du={args.noise_du}"]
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
        if design.discrete:
            zr = design.z_region
            print(f"  sampled loop at {rate:g} Hz: |z| < {zr.r_decay:.5g}, |z - 1| < {zr.rho:.4g}, cone at z = 1 "
                  f"{math.degrees(zr.cone):.3g} deg ({zr.cone_rule}); max |z| {abs(design.poles).max():.5g}, "
                  f"in region: {design.in_region}")
        else:
            print(f"  poles: Re in [{re.min():.3g}, {re.max():.3g}], max |s| {abs(design.poles).max():.3g}, "
                  f"in region: {design.in_region}")
        if design.hinf is not None:
            extra = f", sweep {design.hinf_sweep:.4g}" if design.discrete else ""
            print(f"  ||H||_inf verified {design.hinf:.4g}{extra} (LMI bound gamma~ {design.gamma_tilde:.4g})")
        if design.h2 is not None:
            print(f"  H2 cost ({design.h2_cost.name}): verified {design.h2:.4g} (LMI bound {design.h2_bound:.4g})")
        if design.noise is not None:
            print("  3-sigma command response to the estimation error: " +
                  ", ".join(f"{v:.3g}" for v in design.noise.peaks(design.K)))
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

"""``tiltrotor autopilot``: the autopilot as a MAVLink UDP process (SITL link + ground stations)."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--sitl-port", type=int, help="UDP port of the SITL on 127.0.0.1 (default 14560)")
    parser.add_argument("--gcs", action="append", default=[], metavar="udpout:HOST:PORT|udpin:HOST:PORT",
                        help="ground-station endpoint, repeatable (default udpout:127.0.0.1:14550)")
    pace = parser.add_mutually_exclusive_group()
    pace.add_argument("--lockstep", dest="lockstep", action="store_true", default=True,
                      help="answer each SITL frame at once (default)")
    pace.add_argument("--realtime", dest="lockstep", action="store_false", help="100 Hz wall-clock loop")
    parser.add_argument("--mode", "--controller", dest="mode", metavar="LAW",
                        help="initial control law: NLPT, NLLS, PENDULUM, DSTABLE, HINF, or a plug-in "
                             "package.module:Class / file.py:Class (listed as a mode after the built-in ones)")
    parser.add_argument("--estimator", choices=("lkfui", "kf", "truth"))
    parser.add_argument("--sysid", type=int)
    parser.add_argument("--compid", type=int)
    parser.add_argument("--signing-key", metavar="HEX64",
                        help="sign the ground-station link with this 32-byte key (64 hex digits); off by default")
    parser.add_argument("--duration", type=float, help="stop after this many simulated seconds")
    parser.add_argument("--exit-on-sitl-loss", type=float, metavar="S",
                        help="exit when the SITL has been silent this long (default: keep serving ground stations)")
    parser.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], dest="overrides",
                        help="autopilot.KEY, vehicle.KEY, estimator.KEY, controllers.KEY or gps.KEY "
                             "(autopilot.gains=thesis, vehicle.l=2); unambiguous bare keys too "
                             "(docs/configuration.md)")
    parser.add_argument("--report-json", metavar="FILE",
                        help="at exit, write the final figures to FILE as one JSON object (exit_code, steps, "
                             "t_end, step_ms p50/p99/max, loop lateness, estimator fixes used/rejected, "
                             "bad_packets, pid)")


def run(args: argparse.Namespace) -> int:
    from autopilot.core import Autopilot
    from autopilot.process import AutopilotProcess
    from configuration import COMMAND_FILES, load_config, split_set
    from dynamics.config import ParamError
    from dynamics.model import TiltrotorModel
    from runtime.interrupt import interrupt_on_signals

    from autopilot.control.law import is_builtin

    plugin = args.mode if args.mode is not None and not is_builtin(args.mode) else None
    per = split_set(args.overrides, COMMAND_FILES["autopilot"], "autopilot")
    per["autopilot"].update({k: v for k, v in (("law", None if plugin else args.mode), ("estimator", args.estimator),
                                               ("sysid", args.sysid), ("compid", args.compid),
                                               ("sitl_port", args.sitl_port)) if v is not None})
    conf = load_config(per, command="autopilot")
    cfg = conf.autopilot
    model = TiltrotorModel(conf.vehicle)
    home = conf.gps.home
    key = None
    if args.signing_key is not None:
        try:
            key = bytes.fromhex(args.signing_key)
        except ValueError:
            key = b""
        if len(key) != 32:
            raise ParamError("--signing-key", None, "expected 64 hexadecimal digits (a 32-byte key)")
    interrupt_on_signals()
    ap = Autopilot(cfg, model, home, estimator_params=conf.estimator, controllers=conf.controllers, law=plugin)
    proc = AutopilotProcess(ap, cfg.sitl_port, args.gcs, args.lockstep, cfg.sysid, cfg.compid, signing_key=key)
    proc.say(f"autopilot: {ap.law_name.upper()} on {cfg.estimator}, SITL at 127.0.0.1:{cfg.sitl_port}, "
             f"ground stations {', '.join(args.gcs) or 'udpout:127.0.0.1:14550'}")
    code = 1
    try:
        code = proc.run(args.duration, args.exit_on_sitl_loss)
        return code
    finally:
        if args.report_json:
            from .report import write_report

            write_report(args.report_json, {**(getattr(proc, "report", None) or {"process": "autopilot"}),
                                            "exit_code": code})

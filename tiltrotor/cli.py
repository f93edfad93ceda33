"""The ``tiltrotor`` command: one entry point, one subcommand per job.

Each subcommand lives with the code it drives and registers itself here;
a subcommand's module is imported only when that subcommand is named, so
``tiltrotor --help`` and every command start without the others' imports.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# subcommand -> (module, one-line help). Each module defines add_arguments(parser) and run(args) -> int.
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "equilibrium": ("tiltrotor.equilibrium_cmd", "print the hover equilibrium (3.36)-(3.37)"),
    "demo": ("tiltrotor.demo", "the demo: the SITL/autopilot pair flies the thesis square mission"),
    "sim": ("tiltrotor.sim_cmd", "fly a scenario offline and score it (MSE, IAVU, load swing)"),
    "poles": ("tiltrotor.poles_cmd", "closed-loop poles of the cascade at hover (ZOH or continuous)"),
    "sweep": ("tiltrotor.sweep_cmd", "Monte Carlo of a scenario over seeded parameter draws"),
    "campaign": ("tiltrotor.campaign_cmd", "experiment campaigns on a local pool or Dask: result table, report"),
    "sitl": ("tiltrotor.sitl_cmd", "the simulated vehicle as a MAVLink UDP process"),
    "autopilot": ("tiltrotor.autopilot_cmd", "the autopilot as a MAVLink UDP process"),
    "launch": ("tiltrotor.launch_cmd", "start the SITL/autopilot pair, fly a mission, score the flight"),
    "ground": ("ground.cli", "ground station: missions, modes, commands, parameters, watch, record, plot"),
    "design": ("tiltrotor.design_cmd", "LMI synthesis of the chapter-3 gains (3.19)-(3.21), (3.31)"),
    "config": ("tiltrotor.config_cmd", "show the effective configuration of a command, each value with its source"),
    "view": ("tiltrotor.view_cmd", "replay a flight log in the Rerun 3-D viewer, or write it as .rrd ([view] extra)"),
    "animate": ("tiltrotor.animate_cmd", "render a short 3-D animation of a flight log (GIF, or MP4 with ffmpeg)"),
}


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The command's parser. Given ``argv``, only the subcommand it names gets its arguments (its module
    imported); without, every subcommand does."""
    parser = argparse.ArgumentParser(
        prog="tiltrotor",
        description="Tilt-rotor UAV with suspended load: dynamics, controllers, SITL and ground tools.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    named = None if argv is None else next((a for a in argv if not a.startswith("-")), "")
    for name, (module, help_text) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module)
        if named is None or name == named:
            importlib.import_module(module).add_arguments(p)
    return parser


def _user_error(exc: Exception) -> bool:
    """A bad parameter or mission file (the message says what and where), not a bug; checked without importing
    the modules that define them (an exception of theirs means they are loaded)."""
    kinds = [getattr(sys.modules.get(mod), cls, None) for mod, cls in
             (("dynamics.config", "ParamError"), ("ground.missionfile", "MissionFileError"))]
    return isinstance(exc, tuple(k for k in kinds if k is not None))


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(argv).parse_args(argv)
    module = importlib.import_module(args._module)
    try:
        return int(module.run(args) or 0)
    except (KeyboardInterrupt, SystemError) as exc:     # SystemError: Ctrl-C inside a compiled kernel's callback
        from runtime.interrupt import is_interrupt

        if not is_interrupt(exc):
            raise
        print(f"tiltrotor {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if not _user_error(exc):
            raise
        print(f"tiltrotor {args.command}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

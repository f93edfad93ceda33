"""The ``tiltrotor`` entry point: a command imports its own module only, and a bad file is a clear error."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from tiltrotor.cli import SUBCOMMANDS, build_parser, main

ROOT = Path(__file__).resolve().parent.parent

_IMPORTS = """
import json, sys
from tiltrotor.cli import build_parser
parser = build_parser(sys.argv[1:])
if sys.argv[1:] != ["--help"]:
    parser.parse_args(sys.argv[1:])
print(json.dumps(sorted(m for m in sys.modules if m.startswith(("tiltrotor.", "numba", "scipy", "cvxpy")))))
"""


def _modules_loaded(*argv: str) -> set[str]:
    out = subprocess.run([sys.executable, "-c", _IMPORTS, *argv], cwd=ROOT, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    return set(json.loads(out.stdout.splitlines()[-1]))


def test_a_command_loads_its_own_module_and_not_the_others():
    loaded = _modules_loaded("equilibrium", "--psi", "0.1")
    others = {module for name, (module, _) in SUBCOMMANDS.items() if name != "equilibrium"}
    assert "tiltrotor.equilibrium_cmd" in loaded and not loaded & others and "cvxpy" not in loaded


def test_the_command_list_loads_no_command():
    loaded = _modules_loaded("--help")
    assert not loaded & {module for module, _ in SUBCOMMANDS.values()}
    assert not any(m.startswith(("numba", "scipy", "cvxpy")) for m in loaded)


def test_every_command_still_parses_with_the_full_parser():
    parser = build_parser()
    assert parser.parse_args(["sim", "hover", "--duration", "1"]).duration == 1.0
    assert parser.parse_args(["equilibrium", "--psi", "0.5"]).psi == 0.5
    assert build_parser(["sim", "hover"]).parse_args(["sim", "hover", "--seed", "3"]).seed == 3


def test_a_bad_parameter_file_is_an_error_message_and_status_2(tmp_path, capsys):
    bad = tmp_path / "vehicle.yaml"
    bad.write_text("vehicle: {l: -1}\n")
    assert main(["equilibrium", "--vehicle", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("tiltrotor equilibrium: ") and "Traceback" not in err

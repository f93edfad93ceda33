"""Presets: named sets of ``--set`` values in one file (``params/presets/NAME.yaml``).

A preset is a flat YAML mapping of namespaced keys, each with its source in a
comment::

    sitl.gyro_sigma_rad_s: 8.7e-4     # MPU-6000 datasheet: 0.05 deg/s RMS at a 100 Hz DLPF
    vehicle.rotor_time_constant: 0.03

``--preset realistic`` (a shipped preset) or ``--preset path/to/file.yaml``
applies it in ``tiltrotor sim``, ``sweep``, ``sitl``, ``launch`` and ``config
show``: its items go before the command line's ``--set``, so an explicit
``--set`` wins (:func:`with_preset`). ``config show`` names the preset's file
and line as the source of each value it sets (:func:`preset_layers`).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dynamics.config import PARAMS_DIR, ParamError

from .loader import coerce, display_path, read_yaml
from .schema import SPECS

PRESETS_DIR = PARAMS_DIR / "presets"


@dataclass(frozen=True)
class Preset:
    """A loaded preset: ``values`` maps ``namespace.key`` to its value, ``lines`` to its line in ``path``."""

    name: str
    path: Path
    values: dict[str, Any]
    lines: dict[str, int]

    def items(self) -> list[str]:
        """The preset as ``--set`` items (``namespace.key=value``), in file order."""
        return [f"{k}={json.dumps(v)}" for k, v in self.values.items()]


def builtin_presets() -> tuple[str, ...]:
    """Names of the shipped presets (``params/presets/*.yaml``)."""
    return tuple(sorted(p.stem for p in PRESETS_DIR.glob("*.yaml")))


def preset_path(name: str) -> Path:
    """``realistic`` -> ``params/presets/realistic.yaml``; a path (with ``/`` or ``.yaml``) as given.

    Raises
    ------
    ParamError
        ``--preset: NAME: no such preset ...`` for an unknown name or a missing file.
    """
    text = str(name)
    if "/" in text or text.endswith((".yaml", ".yml")):
        from . import data_path

        path = data_path(text)
        if not path.is_file():
            raise ParamError("--preset", text, "no such file")
        return path
    path = PRESETS_DIR / f"{text}.yaml"
    if not path.is_file():
        raise ParamError("--preset", text, f"no such preset (built-in: {', '.join(builtin_presets())}; "
                                           f"or give a file path)")
    return path


def load_preset(name: str) -> Preset:
    """Read and check a preset: every key ``namespace.key`` of a parameter file, every value valid for it.

    Raises
    ------
    ParamError
        ``params/presets/x.yaml: KEY: problem`` (a bare or unknown key, a value of the wrong type or
        out of range, or a file that is not a flat mapping).
    """
    path = preset_path(name)
    raw, lines = read_yaml(path)
    src = display_path(path)
    if not raw:
        raise ParamError(src, None, "empty preset: expected namespace.key: value lines")
    values: dict[str, Any] = {}
    for dotted, value in raw.items():
        ns, dot, key = str(dotted).partition(".")
        if not dot or ns not in SPECS or not key:
            raise ParamError(src, str(dotted), f"expected namespace.key (namespaces: {', '.join(SPECS)})")
        fs = SPECS[ns]
        head = key.partition(".")[0]
        spec = fs.key(head)
        if spec is None:
            raise ParamError(src, str(dotted), f"no such key in params/{fs.filename}")
        if spec.type != "tree":
            if isinstance(value, dict):
                raise ParamError(src, str(dotted), f"expected a value, got a mapping {value!r}")
            try:
                coerce(spec, value, src)
            except ParamError as exc:
                raise ParamError(src, str(dotted), exc.problem) from None
            if spec.derived is not None and not spec.derived.settable:
                raise ParamError(src, str(dotted), f"derived ({head} = {spec.derived.text}); "
                                                   f"set {', '.join(spec.derived.inputs)} instead")
        values[str(dotted)] = value
    return Preset(str(name), path, values, {k: lines.get(k, 0) for k in values})


def with_preset(preset: str | None, overrides, files=None) -> list:
    """``--set`` items with the preset's first, so that an explicit ``--set`` wins.

    ``overrides`` is a list of ``key=value`` items (None: none); with no preset it is returned
    unchanged. ``files`` (namespaces, default all): the preset's keys of other files are dropped,
    as :func:`preset_layers` drops them (a command takes the values of the files it reads).
    """
    items = list(overrides or [])
    if not preset:
        return items
    p = load_preset(preset)
    keep = [f"{k}={json.dumps(v)}" for k, v in p.values.items() if files is None or k.partition(".")[0] in files]
    return keep + items


def preset_layers(preset: str | None, files) -> dict[str, list[tuple[str, dict[str, Any]]]]:
    """The preset as override layers per namespace, each labelled with its file and line (for sources).

    Keys of namespaces not in ``files`` are dropped, as a command that does not read
    a file ignores a preset's keys for it.
    """
    out: dict[str, list[tuple[str, dict[str, Any]]]] = {}
    if not preset:
        return out
    p = load_preset(preset)
    shown = display_path(p.path)
    for dotted, value in p.values.items():
        ns, _, key = dotted.partition(".")
        if ns in files:
            out.setdefault(ns, []).append((f"preset {shown}:{p.lines[dotted]}", {key: value}))
    return out


def add_preset_argument(parser: argparse.ArgumentParser) -> None:
    """``--preset NAME|FILE`` for a command that takes ``--set``."""
    parser.add_argument("--preset", metavar="NAME|FILE",
                        help="a set of parameter values applied before --set (which wins): a shipped preset "
                             "(realistic: sensor noise and actuator dynamics of a real vehicle, "
                             "params/presets/realistic.yaml) or a preset file")

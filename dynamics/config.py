"""YAML parameter files: loading, per-run overrides and validation errors.

The low-level pieces under the one loader of :mod:`configuration`: the error
type, the YAML reader (:func:`load_yaml_lines`), ``key=value`` parsing
(:func:`parse_overrides`) and the scalar/vector checks. A bad file or a bad
override fails the same way everywhere: a :class:`ParamError` naming the file,
the key and the problem.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, Mapping

import yaml

# The parameter files ship as package data (the ``params`` package) next to this
# package, in the work tree and in an installed wheel alike.
PARAMS_DIR = Path(__file__).resolve().parent.parent / "params"


class ParamError(ValueError):
    """A parameter file or override is missing, malformed or out of range."""

    def __init__(self, source: str | Path, key: str | None, problem: str):
        self.source = str(source)
        self.key = key
        self.problem = problem
        where = f"{self.source}: {key}" if key else self.source
        super().__init__(f"{where}: {problem}")


def params_path(name: str) -> Path:
    """Path of a file in the project's ``params/`` folder."""
    return PARAMS_DIR / name


#: ``yaml.safe_load`` 's loader, libyaml's parser where PyYAML has it (the same nodes and data, a tenth of the time)
_SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def load_yaml_lines(path: str | Path) -> tuple[dict[str, Any], dict[str, int]]:
    """Read a YAML file whose top level is a mapping, with the 1-based line of each key.

    Nested mapping keys are dotted (``gain_sets.default.inner``).

    Raises
    ------
    ParamError
        If the file is missing, is not valid YAML, or is not a mapping.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParamError(path, None, f"cannot read file ({exc.strerror or exc})") from None
    loader = _SAFE_LOADER(text)
    try:                                # one parse: the node tree for the lines, the data constructed from it
        node = loader.get_single_node()
        data = loader.construct_document(node) if node is not None else None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f" at line {mark.line + 1}" if mark is not None else ""
        raise ParamError(path, None, f"invalid YAML{line}: {getattr(exc, 'problem', exc)}") from None
    finally:
        loader.dispose()
    if not isinstance(data, dict):
        raise ParamError(path, None, "top level must be a mapping of key: value")
    lines: dict[str, int] = {}

    def walk(n, prefix: str) -> None:
        if isinstance(n, yaml.MappingNode):
            for k, v in n.value:
                dotted = f"{prefix}{k.value}"
                lines[dotted] = k.start_mark.line + 1
                walk(v, dotted + ".")

    walk(node, "")
    return data, lines


def load_yaml_mapping(path: str | Path) -> dict[str, Any]:
    """Read a YAML file whose top level is a mapping (see :func:`load_yaml_lines`)."""
    return load_yaml_lines(path)[0]


def parse_overrides(items: Iterable[str] | Mapping[str, Any] | None) -> dict[str, Any]:
    """Turn ``["l=2", "d1=[0,0,-0.05]"]`` into ``{"l": 2, "d1": [0, 0, -0.05]}``.

    Values are parsed as YAML scalars or flow sequences. A mapping is returned
    as a plain dict unchanged.
    """
    if items is None:
        return {}
    if isinstance(items, Mapping):
        return dict(items)
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ParamError("--set", item, "expected key=value")
        try:
            out[key] = yaml.safe_load(raw)
        except yaml.YAMLError:
            raise ParamError("--set", key, f"cannot parse value {raw!r}") from None
    return out


def as_float(source: str | Path, key: str, value: Any, *, positive: bool = False,
             nonnegative: bool = False) -> float:
    """Validate a real scalar."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParamError(source, key, f"expected a number, got {type(value).__name__} {value!r}")
    v = float(value)
    if v != v or v in (float("inf"), float("-inf")):
        raise ParamError(source, key, f"must be finite, got {value!r}")
    if positive and v <= 0:
        raise ParamError(source, key, f"must be positive, got {value!r}")
    if nonnegative and v < 0:
        raise ParamError(source, key, f"must be non-negative, got {value!r}")
    return v


def as_vector(source: str | Path, key: str, value: Any, length: int, *, positive: bool = False,
              nonnegative: bool = False) -> tuple[float, ...]:
    """Validate a list of ``length`` real numbers."""
    if not isinstance(value, (list, tuple)):
        raise ParamError(source, key, f"expected a list of {length} numbers, got {value!r}")
    if len(value) != length:
        raise ParamError(source, key, f"expected {length} numbers, got {len(value)}")
    return tuple(as_float(source, f"{key}[{i}]", v, positive=positive, nonnegative=nonnegative)
                 for i, v in enumerate(value))

"""YAML parameter files: loading, per-run overrides and validation errors.

Every parameter file in ``params/`` goes through :func:`load_yaml_mapping`, and
every ``--set key=value`` through :func:`parse_overrides`, so a bad file or a bad
override fails the same way: a :class:`ParamError` naming the file, the key and
the problem.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, Mapping

import yaml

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


def load_yaml_mapping(path: str | Path) -> dict[str, Any]:
    """Read a YAML file whose top level is a mapping.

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
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f" at line {mark.line + 1}" if mark is not None else ""
        raise ParamError(path, None, f"invalid YAML{line}: {getattr(exc, 'problem', exc)}") from None
    if not isinstance(data, dict):
        raise ParamError(path, None, "top level must be a mapping of key: value")
    return data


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


def check_keys(data: Mapping[str, Any], keys: Iterable[str], source: str | Path) -> None:
    """Refuse unknown keys, then missing ones, each with a message naming the file and the key."""
    keys = list(keys)
    for k in data:
        if k not in keys:
            raise ParamError(source, k, f"unknown key (known: {', '.join(keys)})")
    for k in keys:
        if k not in data:
            raise ParamError(source, k, "missing key")


def merge_overrides(current: Mapping[str, Any], overrides: Iterable[str] | Mapping[str, Any] | None,
                    keys: Iterable[str], what: str, source: str = "--set") -> dict[str, Any] | None:
    """``current`` with ``overrides`` applied, or None when there are none; unknown names are refused.

    The caller validates the merged mapping exactly as it validates its file.
    """
    ov = parse_overrides(overrides)
    if not ov:
        return None
    keys = list(keys)
    for key in ov:
        if key not in keys:
            raise ParamError(source, key, f"unknown {what} parameter (known: {', '.join(keys)})")
    return {**current, **ov}

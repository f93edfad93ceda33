"""The one loader: read a parameter file, apply overrides, validate it against its schema.

Every file goes through :func:`load_file`; every typed object's
``with_overrides`` goes through :func:`revalidate`. Errors are
:class:`~dynamics.config.ParamError` ``file: key: problem``.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

from dynamics.config import PARAMS_DIR, ParamError, as_float, as_vector, load_yaml_lines, parse_overrides

from .schema import REQUIRED, SPECS, FileSpec, FromCode, Key

PROJECT_DIR = PARAMS_DIR.parent


@dataclass
class Loaded:
    """A validated file: its values, and where each came from.

    ``sources`` maps each key (dotted leaves for ``tree`` keys) to
    ``"params/x.yaml:LINE"``, the override label (``"--set"``), ``"default: ..."``
    or ``"derived: ..."``.
    """

    namespace: str
    source: str
    values: dict[str, Any]
    sources: dict[str, str] = field(default_factory=dict)


def spec(namespace: str) -> FileSpec:
    try:
        return SPECS[namespace]
    except KeyError:
        raise ParamError("configuration", namespace, f"unknown parameter file (known: {', '.join(SPECS)})") from None


def default_path(namespace: str) -> Path:
    """``params/<file>`` of a namespace, inside the installed package."""
    return PARAMS_DIR / spec(namespace).filename


def display_path(path: str | Path) -> str:
    """``params/x.yaml`` for a file of the project, the path as given otherwise."""
    p = Path(path)
    try:
        return str(p.resolve().relative_to(PROJECT_DIR))
    except ValueError:
        return str(path)


# ---------------------------------------------------------------------------- reading
_PARSED: dict[tuple, tuple] = {}


def read_yaml(path: Path) -> tuple[dict[str, Any], dict[str, int]]:
    """:func:`dynamics.config.load_yaml_lines`, parsed once per file version (path, size, mtime).

    A study flies thousands of runs in one process; each gets its own deep copy.
    """
    try:
        st = path.stat()
        key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    except OSError:
        return load_yaml_lines(path)      # the loader's own error names the file
    if key not in _PARSED:
        _PARSED[key] = load_yaml_lines(path)
    raw, lines = _PARSED[key]
    return _copy_tree(raw), dict(lines)


def _copy_tree(value: Any) -> Any:
    """A parsed YAML document copied: its dicts and lists new, its scalars shared (``copy.deepcopy`` of such data,
    without the memo that makes it three times slower; an alias becomes two equal copies)."""
    if type(value) is dict:
        return {k: _copy_tree(v) for k, v in value.items()}
    if type(value) is list:
        return [_copy_tree(v) for v in value]
    if isinstance(value, (str, int, float, bool, type(None))):
        return value
    return copy.deepcopy(value)


# ---------------------------------------------------------------------------- one value
def _range_text(check) -> str:
    kind, lo, hi = check[0], check[1], check[2] if len(check) > 2 else None
    if kind == "ge":
        return f">= {lo:g}"
    return f"in [{lo:g}, {hi:g}{')' if kind == 'in)' else ']'}"


def _in_range(check, v) -> bool:
    kind = check[0]
    if kind == "ge":
        return v >= check[1]
    if kind == "in)":
        return check[1] <= v < check[2]
    return check[1] <= v <= check[2]


def coerce(key: Key, value: Any, src: str) -> Any:
    """Validate one value of ``key`` and return it in its typed form (tuples for lists)."""
    name, c = key.name, key.check
    sign = {"positive": c == "positive", "nonnegative": c == "nonnegative"}
    t = key.type
    if t == "float":
        v = as_float(src, name, value, **sign)
    elif t == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParamError(src, name, f"expected an integer, got {type(value).__name__} {value!r}")
        v = value
    elif t == "bool":
        if not isinstance(value, bool):
            raise ParamError(src, name, f"expected true or false, got {value!r}")
        return value
    elif t == "str":
        if value is None or isinstance(value, (list, dict)):
            raise ParamError(src, name, f"expected a name, got {value!r}")
        return str(value)
    elif t == "choice":
        allowed = key.allowed()
        v = str(value).upper() if key.upper and isinstance(value, str) else value
        if v not in allowed:
            raise ParamError(src, name, f"must be one of {', '.join(allowed)}, got {value!r}")
        return v
    elif t == "vector":
        return as_vector(src, name, value, key.length, **sign)
    elif t == "windows":
        return _windows(src, name, value)
    elif t == "points":
        return _points(src, name, value)
    elif t == "path":
        path = Path(str(value))
        if not path.is_absolute():
            path = PROJECT_DIR / path
        if not path.is_file():
            raise ParamError(src, name, f"no such file {value!r}")
        return str(path)
    elif t == "tree":
        if not isinstance(value, Mapping):
            raise ParamError(src, name, "expected a mapping")
        return copy.deepcopy(dict(value))
    else:  # pragma: no cover - a schema typo
        raise ParamError(src, name, f"schema: unknown type {t!r}")
    if isinstance(c, tuple) and not _in_range(c, v):
        raise ParamError(src, name, f"must be {_range_text(c)}, got {value!r}")
    return v


def _windows(src: str, name: str, raw: Any) -> tuple[tuple[float, float], ...]:
    raw = [] if raw is None else raw
    if not isinstance(raw, (list, tuple)):
        raise ParamError(src, name, f"expected a list of [t0, t1] pairs, got {raw!r}")
    out = []
    for i, w in enumerate(raw):
        key = f"{name}[{i}]"
        if not isinstance(w, (list, tuple)) or len(w) != 2:
            raise ParamError(src, key, f"expected [t0, t1], got {w!r}")
        t0, t1 = as_float(src, f"{key}[0]", w[0]), as_float(src, f"{key}[1]", w[1])
        if t1 < t0:
            raise ParamError(src, key, f"t1 must be >= t0, got [{t0}, {t1}]")
        out.append((t0, t1))
    return tuple(out)


def _points(src: str, name: str, raw: Any) -> tuple[tuple[float, float, float], ...]:
    if not isinstance(raw, (list, tuple)) or not raw:
        raise ParamError(src, name, f"expected a non-empty list of [x, y, z] points, got {raw!r}")
    return tuple(as_vector(src, f"{name}[{i}]", p, 3) for i, p in enumerate(raw))


def plain(value: Any) -> Any:
    """A validated value as YAML/JSON would hold it (lists, not tuples)."""
    if isinstance(value, tuple):
        return [plain(v) for v in value]
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    return value


# ---------------------------------------------------------------------------- overrides
def _unknown(fs: FileSpec, key: str, label: str) -> ParamError:
    if key in fs.moved:
        return ParamError(label, key, fs.moved[key])
    if any(k.type == "tree" for k in fs.keys):
        return ParamError(label, key, f"no such {fs.what} parameter")
    return ParamError(label, key, f"unknown {fs.what} parameter (known: {', '.join(fs.by_name)})")


def apply_overrides(fs: FileSpec, data: dict[str, Any], overrides, label: str,
                    allow_fixed: bool = False) -> list[str]:
    """Write ``overrides`` into ``data`` (in place); return the keys they set.

    Flat keys replace a top-level key; dotted keys ``a.b.c`` reach into a ``tree``
    key (every level but the last must exist). A key derived and not settable
    (``estimator.tau_s``) is refused with the key to set instead.
    """
    ov = parse_overrides(overrides)
    keys = fs.by_name
    done = []
    for dotted, value in ov.items():
        head, _, rest = dotted.partition(".")
        key = keys.get(head)
        if key is None:
            raise _unknown(fs, dotted, label)
        if key.derived is not None and not key.derived.settable and not allow_fixed:
            raise ParamError(label, dotted, f"derived ({head} = {key.derived.text}); "
                                            f"set {', '.join(key.derived.inputs)} instead")
        if not rest:
            if key.type == "tree" and not isinstance(value, Mapping):
                raise ParamError(label, dotted, f"no such {fs.what} parameter")
            data[head] = value
        else:
            if key.type != "tree":
                raise _unknown(fs, dotted, label)
            node = data.setdefault(head, {})
            parts = rest.split(".")
            for p in parts[:-1]:
                if not isinstance(node, dict) or p not in node:
                    raise ParamError(label, dotted, f"no such {fs.what} parameter")
                node = node[p]
            if not isinstance(node, dict):
                raise ParamError(label, dotted, f"no such {fs.what} parameter")
            node[parts[-1]] = value
        done.append(dotted)
    return done


# ---------------------------------------------------------------------------- a whole file
def _context_value(ctx: dict[str, dict[str, Any]], dotted: str) -> None:
    ns = dotted.partition(".")[0]
    if ns not in ctx:
        ctx[ns] = load_file(ns).values


def validate(fs: FileSpec, data: Mapping[str, Any], src: str, context: dict | None = None,
             sources: dict[str, str] | None = None, allow_fixed: bool = False,
             own_only: bool = False) -> dict[str, Any]:
    """Every key of ``fs`` validated from ``data``; defaults and derivations filled in.

    ``sources`` (if given) receives ``"default: ..."`` / ``"derived: ..."`` for the
    keys it fills. ``context`` holds other files' values for derivations (files
    missing from it are loaded with their defaults). ``own_only`` checks only
    what the file itself says (no derivations, no cross-key checks).
    """
    keys = fs.by_name
    for k in data:
        if k not in keys:
            if k in fs.moved:
                raise ParamError(src, k, fs.moved[k])
            raise ParamError(src, k, f"unknown key (known: {', '.join(keys)})")
    ctx = context if context is not None else {}
    out: dict[str, Any] = {}
    for key in fs.keys:
        der = key.derived
        if key.name in data and not (der is not None and data[key.name] is None):
            if der is not None and not der.settable and not allow_fixed:
                raise ParamError(src, key.name, f"derived ({key.name} = {der.text}); do not restate it here, "
                                                f"set {', '.join(der.inputs)}")
            out[key.name] = coerce(key, data[key.name], src)
        elif der is not None and own_only:
            continue
        elif der is not None:
            for dotted in der.inputs:
                _context_value(ctx, dotted)
            out[key.name] = coerce(key, der.fn(ctx), src)
            if sources is not None:
                sources[key.name] = f"derived: {der.text}"
        elif key.default is REQUIRED:
            raise ParamError(src, key.name, "missing key")
        else:
            dflt = key.default
            if isinstance(dflt, FromCode):
                text, dflt = f"default: {dflt.target}", dflt.value()
            else:
                text = "default"
            out[key.name] = coerce(key, copy.deepcopy(dflt), src)
            if sources is not None:
                sources[key.name] = text
    if not own_only:
        for check in fs.checks:
            check(out, src)
    return out


def _leaf_sources(prefix: str, value: Any, text: str, lines: Mapping[str, int] | None,
                  out: dict[str, str]) -> None:
    if isinstance(value, Mapping) and value:
        for k, v in value.items():
            _leaf_sources(f"{prefix}.{k}", v, text, lines, out)
    elif lines is not None:
        out[prefix] = f"{text}:{lines[prefix]}" if prefix in lines else text
    else:
        out[prefix] = text


def load_file(namespace: str, path: str | Path | None = None, overrides=None, *,
              context: dict | None = None, label: str = "--set") -> Loaded:
    """Read, override and validate one parameter file.

    Parameters
    ----------
    namespace : str
        ``vehicle``, ``gps``, ``sitl``, ``autopilot``, ``estimator`` or ``controllers``.
    path : str or Path, optional
        Default ``params/<file>`` of the namespace.
    overrides : list of "key=value", mapping, or list of (label, mapping)
        Keys of this file only (dotted paths inside ``tree`` keys).
    context : dict, optional
        Other files' values for the derived keys (loaded from defaults if missing).
    label : str
        Source of the overrides in messages and in ``sources``.
    """
    fs = spec(namespace)
    path = Path(path) if path is not None else default_path(namespace)
    raw, lines = read_yaml(path)
    src = str(path)
    shown = display_path(path)
    sources: dict[str, str] = {}
    for k, v in raw.items():
        key = fs.key(k)
        if key is not None and key.type == "tree":
            _leaf_sources(k, v, shown, lines, sources)
        else:
            sources[k] = f"{shown}:{lines.get(k, '?')}"
    layers = overrides if _is_layers(overrides) else ([(label, overrides)] if overrides else [])
    ctx = context if context is not None else {}
    data = dict(raw)
    if layers:                           # the file alone first: its own errors name only the file
        validate(fs, data, src, ctx, own_only=True)
    for lab, ov in layers:
        ov = parse_overrides(ov)
        if not ov:
            continue
        data = copy.deepcopy(data)
        for dotted in apply_overrides(fs, data, ov, lab):
            for k in [s for s in sources if s == dotted or s.startswith(dotted + ".")]:
                del sources[k]
            _leaf_sources(dotted, ov[dotted], lab, None, sources)
        src = f"{src} + {lab}"
    values = validate(fs, data, src, ctx, sources)
    return Loaded(namespace, src, values, sources)


def _is_layers(overrides) -> bool:
    return (isinstance(overrides, list) and bool(overrides)
            and all(isinstance(x, tuple) and len(x) == 2 for x in overrides))


def revalidate(namespace: str, current: Mapping[str, Any], overrides, source: str,
               label: str = "--set", context: dict | None = None) -> dict[str, Any] | None:
    """``current`` values with ``overrides`` applied and validated, or None when there are none.

    The one implementation behind every ``with_overrides``.
    """
    ov = parse_overrides(overrides)
    if not ov:
        return None
    fs = spec(namespace)
    data = copy.deepcopy(plain(dict(current)))
    apply_overrides(fs, data, ov, label)
    return validate(fs, data, f"{source} + {label}", context, allow_fixed=True)


def known_keys(namespace: str) -> Iterable[str]:
    return spec(namespace).by_name

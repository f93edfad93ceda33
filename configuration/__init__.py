"""One configuration: the schema of every parameter file, one loader, namespaced ``--set``.

``split_set`` turns the command line's ``--set`` items into per-file overrides,
``load_config`` loads every file a command reads (with derived values and the
cross-file check), ``Configuration.entries`` lists every effective value with
its source for ``tiltrotor config show``. See docs/configuration.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

from dynamics.config import ParamError, parse_overrides

from .loader import PROJECT_DIR, Loaded, display_path, load_file, plain
from .schema import ALIASES, AUTOPILOT_GPS_KEYS, COMMAND_FILES, NAMESPACES, SPECS

__all__ = ["NAMESPACES", "COMMAND_FILES", "AUTOPILOT_GPS_KEYS", "split_set", "load_config", "check_consistency",
           "sitl_spawn",
           "Configuration", "Entry", "ParamError", "resolve_namespace", "data_path"]


def data_path(path: str | Path) -> Path:
    """A file as given if it exists, else the shipped one (``missions/square.plan``, ``params/x.yaml``).

    Lets ``--mission missions/square.plan`` work from any directory once the
    package is installed (the missions and parameter files are package data).
    """
    p = Path(path)
    if p.exists() or p.is_absolute():
        return p
    shipped = PROJECT_DIR / p
    return shipped if shipped.exists() else p


def resolve_namespace(name: str) -> str | None:
    """``vehicle`` -> ``vehicle``, ``sensors`` -> ``gps``; None if not a namespace."""
    if name in SPECS:
        return name
    return ALIASES.get(name)


def _owners(key: str) -> list[str]:
    """Namespaces whose file has top-level ``key`` (in :data:`NAMESPACES` order)."""
    return [ns for ns, fs in SPECS.items() if key in fs.by_name]


def split_set(items: Iterable[str] | Mapping[str, Any] | None, files: Iterable[str] = NAMESPACES,
              command: str | None = None) -> dict[str, dict[str, Any]]:
    """Per-file overrides from ``--set`` items.

    Parameters
    ----------
    items : list of "key=value" or mapping
        ``namespace.key=value`` (``vehicle.l=2``, ``gps.rate_hz=5``,
        ``controllers.gain_sets.default.nlls.x.kp=-3``) or a bare key that exactly
        one parameter file has (``l=2``, ``uncertainty=0.3``).
    files : iterable of str
        The namespaces the command reads (``COMMAND_FILES[command]``).
    command : str, optional
        Named in messages.

    Returns
    -------
    dict
        ``{namespace: {key: value}}`` for every namespace of ``files``.

    Raises
    ------
    ParamError
        ``--set: KEY: problem`` for an unknown key, an ambiguous bare key (naming
        the candidates), or a key of a file the command does not read.
    """
    files = tuple(files)
    who = f"tiltrotor {command}" if command else "this command"
    out: dict[str, dict[str, Any]] = {ns: {} for ns in files}
    for dotted, value in parse_overrides(items).items():
        head, dot, rest = dotted.partition(".")
        ns = resolve_namespace(head) if dot else None
        if ns is not None:
            key = rest
            if not key:
                raise ParamError("--set", dotted, "expected namespace.key=value")
            if key.partition(".")[0] not in SPECS[ns].by_name:
                fs = SPECS[ns]
                problem = fs.moved.get(key) or (f"no such key in params/{fs.filename} "
                                                f"(known: {', '.join(fs.by_name)})")
                raise ParamError("--set", dotted, problem)
        else:
            owners = _owners(head)
            if not owners:
                raise ParamError("--set", dotted, f"unknown parameter (namespaces: {', '.join(NAMESPACES)}; "
                                                  f"write namespace.key)")
            if len(owners) > 1:
                raise ParamError("--set", dotted, "ambiguous, it is a key of "
                                                  f"{', '.join(f'{o}.{head}' for o in owners)}: write one of them")
            ns, key = owners[0], dotted
        if ns not in files:
            raise ParamError("--set", dotted, f"{who} does not read params/{SPECS[ns].filename} "
                                              f"({ns}); it reads {', '.join(files)}")
        out[ns][key] = value
    return out


@dataclass(frozen=True)
class Entry:
    """One effective value: ``namespace.key = value`` (unit) from ``source``."""

    namespace: str
    key: str
    value: Any
    unit: str
    source: str


# Loading order: a derived value only reads files earlier in this list.
_ORDER = ("vehicle", "gps", "sitl", "autopilot", "estimator", "controllers")


class Configuration:
    """The typed parameters of every file a command reads, and each value's source.

    Attributes ``vehicle`` (VehicleParams), ``gps`` (SensorParams), ``sitl``
    (SitlConfig), ``autopilot`` (AutopilotConfig), ``estimator`` (LkfuiParams),
    ``controllers`` (ControllerParams); None for a file not in ``files``.
    """

    def __init__(self, loaded: dict[str, Loaded], files: tuple[str, ...], command: str | None = None):
        self._loaded = loaded
        self.files = files
        self.command = command
        self.vehicle = self.gps = self.sitl = self.autopilot = self.estimator = self.controllers = None
        for ns in files:
            setattr(self, ns, _build(ns, loaded[ns], loaded))

    def loaded(self, namespace: str) -> Loaded:
        return self._loaded[namespace]

    def entries(self) -> list[Entry]:
        """Every effective value with its unit and source, file by file.

        The autopilot's entries of ``gps`` are only the keys it reads
        (:data:`AUTOPILOT_GPS_KEYS`).
        """
        out = []
        for ns in self.files:
            ld, fs = self._loaded[ns], SPECS[ns]
            only = AUTOPILOT_GPS_KEYS if (ns == "gps" and self.command == "autopilot") else None
            for key in fs.keys:
                if only is not None and key.name not in only:
                    continue
                v = ld.values[key.name]
                if key.type == "tree":
                    for leaf, val in _leaves(key.name, v):
                        out.append(Entry(ns, leaf, val, "", ld.sources.get(leaf, "?")))
                else:
                    shown = display_path(v) if key.type == "path" else plain(v)
                    out.append(Entry(ns, key.name, shown, key.unit, ld.sources.get(key.name, "?")))
        return out

    def as_json(self) -> dict[str, Any]:
        """``{"command", "files": {ns: {"path", "values": {key: {"value", "unit", "source"}}}}}``."""
        files: dict[str, Any] = {}
        for e in self.entries():
            f = files.setdefault(e.namespace, {"path": display_path(self._loaded[e.namespace].source.split(" + ")[0]),
                                               "values": {}})
            f["values"][e.key] = {"value": e.value, "unit": e.unit, "source": e.source}
        return {"command": self.command, "files": files}


def _leaves(prefix: str, value: Any):
    if isinstance(value, Mapping) and value:
        for k, v in value.items():
            yield from _leaves(f"{prefix}.{k}", v)
    else:
        yield prefix, plain(value)


def _build(ns: str, ld: Loaded, loaded: dict[str, Loaded]):
    if ns == "vehicle":
        from dynamics.params import VehicleParams
        return VehicleParams(**ld.values, source=ld.source)
    if ns == "gps":
        from sitl.gps import SensorParams
        return SensorParams(**ld.values, source=ld.source)
    if ns == "sitl":
        from sitl.config import SitlConfig
        return SitlConfig(**ld.values)
    if ns == "autopilot":
        from autopilot.config import AutopilotConfig
        return AutopilotConfig(**ld.values)
    if ns == "estimator":
        from autopilot.estimation.lkfui import LkfuiParams
        return LkfuiParams(**ld.values, source=ld.source)
    from autopilot.control.gains import build_controllers
    return build_controllers(ld, rate_hz=loaded["autopilot"].values["rate_hz"])


def load_config(overrides=None, files: Iterable[str] = NAMESPACES, *, command: str | None = None,
                scenario=None, check: bool = True, preset: str | None = None) -> Configuration:
    """Load every file of ``files`` with its overrides, derive, and check them together.

    Parameters
    ----------
    overrides : list of "key=value", mapping key -> value, or ``split_set``'s result
        ``--set`` items are split with :func:`split_set`.
    files : iterable of str
        Namespaces to load (``COMMAND_FILES[command]`` when ``command`` is given).
    command : str, optional
        ``sim``, ``sitl``, ``autopilot``, ``launch``, ... (selects ``files``).
    scenario : Scenario or str, optional
        Its ``vehicle:`` overrides (``tether: rod`` unless it says otherwise) and its
        ``spawn`` (``air`` unless it says otherwise) apply before ``--set`` (source ``scenario FILE``).
    preset : str, optional
        A preset (``realistic`` or a file, :mod:`configuration.presets`) applied after the
        scenario and before ``--set``; each value's source is ``preset FILE:LINE``.
    check : bool
        Run :func:`check_consistency`.

    Returns
    -------
    Configuration
    """
    files = tuple(COMMAND_FILES[command]) if command is not None and files is NAMESPACES else tuple(files)
    if isinstance(overrides, Mapping) and overrides and all(resolve_namespace(k) and isinstance(v, Mapping)
                                                            for k, v in overrides.items()):
        per = {resolve_namespace(k): dict(v) for k, v in overrides.items()}
    else:
        per = split_set(overrides, files, command)
    layers: dict[str, list] = {ns: [] for ns in _ORDER}
    if scenario is not None:
        from sim.scenario import Scenario, load_scenario
        sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        # a scenario flies the thesis's rod from a hover spawn unless it says otherwise
        layers["vehicle"].append((f"scenario {display_path(sc.source)}", {"tether": "rod", **sc.vehicle}))
        layers["sitl"].append((f"scenario {display_path(sc.source)}", {"spawn": sc.spawn}))
    if preset:
        from .presets import preset_layers
        for ns, lays in preset_layers(preset, files).items():
            layers[ns].extend(lays)
    for ns, ov in per.items():
        if ov:
            layers[ns].append(("--set", ov))
    needed = set(files)
    if "estimator" in needed:
        needed |= {"vehicle", "gps", "autopilot"}
    if "controllers" in needed:
        needed.add("autopilot")
    loaded: dict[str, Loaded] = {}
    ctx: dict[str, dict[str, Any]] = {}
    for ns in _ORDER:
        if ns in needed:
            loaded[ns] = load_file(ns, overrides=layers[ns] or None, context=ctx)
            ctx[ns] = loaded[ns].values
    cfg = Configuration(loaded, files, command)
    if check:
        check_consistency(cfg)
    return cfg


def sitl_spawn(overrides=None, scenario=None) -> str:
    """``sitl.spawn`` (``ground`` or ``air``) as the SITL will read it: its file, the scenario, ``--set`` items."""
    per = split_set(overrides, command="launch")
    return load_config({"sitl": per.get("sitl", {})}, files=("sitl",), scenario=scenario or None,
                       check=False).sitl.spawn


def check_consistency(cfg: Configuration) -> None:
    """Refuse parameter files that disagree with each other.

    - ``sitl.rate_hz`` must equal ``autopilot.rate_hz`` (one frame per control step).
    - The estimator's h = T_s / tau_s must be an integer (section 5.2); with the
      derived values that is ``autopilot.rate_hz / gps.rate_hz``.

    Raises
    ------
    ParamError
        ``params/sitl.yaml: rate_hz: 50 Hz differs from params/autopilot.yaml rate_hz 100 Hz ...``.
    """
    ld = cfg._loaded
    if "sitl" in ld and "autopilot" in ld and {"sitl", "autopilot"} <= set(cfg.files):
        s, a = ld["sitl"].values["rate_hz"], ld["autopilot"].values["rate_hz"]
        if abs(s - a) > 1e-9 * max(s, a):
            raise ParamError(ld["sitl"].source, "rate_hz",
                             f"{s:g} Hz differs from the control rate {a:g} Hz "
                             f"({ld['autopilot'].sources.get('rate_hz', 'autopilot.rate_hz')}): "
                             f"the SITL advances one frame per control step; set both "
                             f"(--set sitl.rate_hz=... --set autopilot.rate_hz=...)")
    if {"gps", "autopilot"} <= set(cfg.files):
        g, a = ld["gps"].values["rate_hz"], ld["autopilot"].values["rate_hz"]
        h = a / g
        if abs(h - round(h)) > 1e-6 or h < 1 - 1e-9:
            raise ParamError(ld["gps"].source, "rate_hz",
                             f"{g:g} Hz does not divide the control rate {a:g} Hz (autopilot.rate_hz): "
                             f"the estimator needs a whole number of control steps per fix (section 5.2)")

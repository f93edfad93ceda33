"""``params/autopilot.yaml``: the autopilot process's settings, validated on load."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Mapping

from dynamics.config import ParamError, as_float, check_keys, load_yaml_mapping, params_path, parse_overrides
from mavlink_contract.modes import CustomMode

_FLOATS_POS = ("rate_hz", "spawn_altitude_m", "gps_hold_s", "gps_descend_s", "descend_rate_m_s", "sitl_silent_s",
               "mission_speed_m_s", "acceptance_radius_m", "turn_time_s", "rtl_altitude_m")


@dataclass(frozen=True)
class AutopilotConfig:
    rate_hz: float
    sitl_port: int
    sysid: int
    compid: int
    mode: str
    gains: str
    estimator: str
    dstable_gains: str
    hinf_gains: str
    spawn_altitude_m: float
    gps_hold_s: float
    gps_descend_s: float
    descend_rate_m_s: float
    sitl_silent_s: float
    mission_speed_m_s: float
    acceptance_radius_m: float
    turn_time_s: float
    rtl_altitude_m: float

    def with_overrides(self, overrides) -> "AutopilotConfig":
        ov = parse_overrides(overrides)
        return _validate({**asdict(self), **ov}, "--set") if ov else self


def _int(src, key, v, lo, hi) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ParamError(src, key, f"expected an integer {lo}..{hi}, got {v!r}")
    return v


def _gain_file(src, key, v) -> str:
    from dynamics.config import PARAMS_DIR

    path = Path(str(v))
    if not path.is_absolute():
        path = PARAMS_DIR.parent / path
    if not path.is_file():
        raise ParamError(src, key, f"no gain file {v!r}")
    return str(path)


def _validate(raw: Mapping[str, Any], src: str) -> AutopilotConfig:
    check_keys(raw, AutopilotConfig.__dataclass_fields__, src)
    mode = str(raw["mode"]).upper()
    if mode not in CustomMode.__members__:
        raise ParamError(src, "mode", f"unknown mode {raw['mode']!r} (known: {', '.join(CustomMode.__members__)})")
    if raw["estimator"] not in ("lkfui", "kf", "truth"):
        raise ParamError(src, "estimator", f"must be lkfui, kf or truth, got {raw['estimator']!r}")
    vals = {k: as_float(src, k, raw[k], positive=True) for k in _FLOATS_POS}
    if vals["gps_descend_s"] <= vals["gps_hold_s"]:
        raise ParamError(src, "gps_descend_s", "must exceed gps_hold_s")
    return AutopilotConfig(sitl_port=_int(src, "sitl_port", raw["sitl_port"], 0, 65535),
                           sysid=_int(src, "sysid", raw["sysid"], 1, 255), compid=_int(src, "compid", raw["compid"], 1, 255),
                           mode=mode, gains=str(raw["gains"]), estimator=raw["estimator"],
                           dstable_gains=_gain_file(src, "dstable_gains", raw["dstable_gains"]),
                           hinf_gains=_gain_file(src, "hinf_gains", raw["hinf_gains"]), **vals)


def load_autopilot_config(path: str | Path | None = None, overrides=None) -> AutopilotConfig:
    path = Path(path) if path is not None else params_path("autopilot.yaml")
    cfg = _validate(load_yaml_mapping(path), str(path))
    return cfg.with_overrides(overrides) if overrides else cfg

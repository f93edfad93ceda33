"""``params/sitl.yaml``: the SITL process's link, pacing, spawn and sensor-noise settings."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

from dynamics.config import ParamError, as_float, check_keys, load_yaml_mapping, params_path, parse_overrides

_NOISE = ("attitude_sigma_rad", "gyro_sigma_rad_s", "servo_sigma_rad", "servo_rate_sigma_rad_s",
          "load_sigma_rad", "load_rate_sigma_rad_s")


@dataclass(frozen=True)
class SitlConfig:
    port: int
    rate_hz: float
    substep: float
    spawn_altitude_m: float
    silent_hold_s: float
    peer_timeout_s: float
    send_truth: bool
    attitude_sigma_rad: float
    gyro_sigma_rad_s: float
    servo_sigma_rad: float
    servo_rate_sigma_rad_s: float
    load_sigma_rad: float
    load_rate_sigma_rad_s: float

    def with_overrides(self, overrides: Iterable[str] | Mapping[str, Any] | None) -> "SitlConfig":
        ov = parse_overrides(overrides)
        return _validate({**asdict(self), **ov}, "--set") if ov else self


def _validate(raw: Mapping[str, Any], src: str) -> SitlConfig:
    check_keys(raw, SitlConfig.__dataclass_fields__, src)
    port = raw["port"]
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise ParamError(src, "port", f"expected a UDP port 0..65535, got {port!r}")
    if not isinstance(raw["send_truth"], bool):
        raise ParamError(src, "send_truth", "expected true or false")
    vals = {k: as_float(src, k, raw[k], nonnegative=True) for k in _NOISE}
    return SitlConfig(port=port, rate_hz=as_float(src, "rate_hz", raw["rate_hz"], positive=True),
                      substep=as_float(src, "substep", raw["substep"], positive=True),
                      spawn_altitude_m=as_float(src, "spawn_altitude_m", raw["spawn_altitude_m"], positive=True),
                      silent_hold_s=as_float(src, "silent_hold_s", raw["silent_hold_s"], positive=True),
                      peer_timeout_s=as_float(src, "peer_timeout_s", raw["peer_timeout_s"], positive=True),
                      send_truth=raw["send_truth"], **vals)


def load_sitl_config(path: str | Path | None = None, overrides=None) -> SitlConfig:
    path = Path(path) if path is not None else params_path("sitl.yaml")
    cfg = _validate(load_yaml_mapping(path), str(path))
    return cfg.with_overrides(overrides) if overrides else cfg

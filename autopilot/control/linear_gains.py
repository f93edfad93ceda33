"""Stored LMI state-feedback gains (chapter 3): ``params/gains_<kind>.yaml``.

A gain file holds K (4 x 24) of du = K dx for x = [q, q_dot, int dx, int dy, int dz, int dpsi]
(3.32), the design inputs (region, H-infinity weights), the verification (closed-loop
poles, gamma~, ||H||_inf), the solver record, the equilibrium it was designed at and
the fingerprint of the vehicle parameters. A sampled-loop design (``discrete: true``) also
holds its rate, its z-region, the z-plane poles (``poles``) with their ln(z)/T
(``poles_s``), the sweep value of its sampled-loop norm and its noise bound, if any. Loading refuses gains designed for other
vehicle parameters: an LMI gain is only valid for the linearisation it came from.
"""

from __future__ import annotations

import datetime as _dt
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from dynamics.config import ParamError, load_yaml_mapping, params_path
from dynamics.kinematics import COORDINATE_NAMES, INPUT_NAMES

FORMAT = "tiltrotor-linear-gains/1"
STATE_NAMES = tuple(COORDINATE_NAMES) + tuple(f"{c}_dot" for c in COORDINATE_NAMES) + (
    "int_x", "int_y", "int_z", "int_psi")


def gains_path(kind: str) -> Path:
    """Default file of a design kind: ``params/gains_<kind>.yaml``."""
    return params_path(f"gains_{kind}.yaml")


@dataclass(frozen=True)
class LinearGains:
    """A loaded gain file.

    Attributes
    ----------
    K : ndarray (4 x 24)
    poles : ndarray of complex
        Closed-loop poles recorded at design time.
    region : dict
        alpha, cone_rad, cone_deg, radius, center.
    weights : dict or None
        H-infinity weights (Cz_diag, Duz, Dwz) for ``hinf`` designs.
    gamma_tilde, hinf : float or None
        LMI bound and verified closed-loop ||H||_inf.
    status : str
        Solver status of the final stage.
    solve_s : float
    fingerprint : str
        ``VehicleParams.fingerprint()`` of the design vehicle.
    q_R, u_R : ndarray
        Equilibrium of the linearisation (3.37).
    """

    kind: str
    K: np.ndarray
    poles: np.ndarray
    region: dict
    weights: dict | None
    gamma_tilde: float | None
    hinf: float | None
    status: str
    solve_s: float
    fingerprint: str
    date: str
    q_R: np.ndarray
    u_R: np.ndarray
    source: str = "<memory>"
    discrete: bool = False
    rate_hz: float | None = None
    z_region: dict | None = None
    hinf_sweep: float | None = None
    noise: dict | None = None
    h2: dict | None = None          # the H2 selection of a sampled-loop D-stable design: cost name, columns, norms

    def check_vehicle(self, params) -> None:
        """Raise ParamError unless ``params`` has the fingerprint the gains were designed for."""
        fp = params.fingerprint()
        if fp != self.fingerprint:
            raise ParamError(
                self.source, "vehicle_fingerprint",
                f"these {self.kind} gains were designed for vehicle parameters {self.fingerprint}, "
                f"but the vehicle in use ({getattr(params, 'source', '?')}) has fingerprint {fp}; "
                f"redesign them with `tiltrotor design {self.kind}` (with the same --set overrides) "
                f"or fly the nominal vehicle")


def _f(x):
    return None if x is None else float(x)


def save_gains(path: str | Path, design, params, equilibrium=None, *, command: str | None = None) -> Path:
    """Write a :class:`~autopilot.control.lmi.Design` to a YAML gain file.

    Parameters
    ----------
    path : str or Path
    design : Design
    params : VehicleParams
        The vehicle the design was made for (its fingerprint is stored).
    equilibrium : Equilibrium, optional
        The linearisation point (q_R, u_R).
    command : str, optional
        The command line that produced the file (recorded for provenance).
    """
    import clarabel
    import cvxpy

    path = Path(path)
    data: dict[str, Any] = {
        "format": FORMAT,
        "kind": design.kind,
        "date": _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat(),
        "vehicle_fingerprint": params.fingerprint(),
        "vehicle_source": str(getattr(params, "source", "")),
        "command": command,
        "region": design.region.as_dict(),
        "weights": None if design.weights is None else design.weights.as_dict(),
        "gamma_tilde": _f(design.gamma_tilde),
        "hinf": _f(design.hinf),
        "in_region": bool(design.in_region),
        "discrete": bool(getattr(design, "discrete", False)),
        "solver": {"name": "clarabel", "clarabel": getattr(clarabel, "__version__", "?"),
                   "cvxpy": cvxpy.__version__, "status": design.status,
                   "solve_s": round(float(design.solve_s), 3), "stages": design.stages},
        "states": list(STATE_NAMES),
        "inputs": list(INPUT_NAMES),
        "equilibrium": None if equilibrium is None else {
            "q": [float(v) for v in equilibrium.q], "u": [float(v) for v in equilibrium.u]},
        "K": [[float(v) for v in row] for row in np.asarray(design.K)],
        "poles": [[float(p.real), float(p.imag)] for p in design.poles],
    }
    if data["discrete"]:
        from .lmi import z_to_s

        extra = {"rate_hz": float(design.rate_hz), "z_region": design.z_region.as_dict(),
                 "hinf_sweep": _f(design.hinf_sweep),
                 "noise": None if design.noise is None else {
                     **design.noise.as_dict(), "peaks": [float(v) for v in design.noise.peaks(design.K)]},
                 "h2": design.h2_summary(),
                 "poles_s": [[float(p.real), float(p.imag)] for p in z_to_s(design.poles, design.rate_hz)]}
        keys = list(data)
        at = keys.index("discrete") + 1
        data = {**{k: data[k] for k in keys[:at]}, **extra, **{k: data[k] for k in keys[at:]}}
    how = f" --discrete --rate {design.rate_hz:g}" if data["discrete"] else ""
    header = (f"# LMI state-feedback gain du = K dx (thesis ch. 3), written by `tiltrotor design {design.kind}{how}`.\n"
              f"# x = [q, q_dot, int dx, int dy, int dz, int dpsi] (3.32); u = K (x - x_R) + u_R (3.41).\n"
              f"# Valid only for the vehicle with the fingerprint below; regenerate, do not edit.\n")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(header + yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=120),
                    encoding="utf-8")
    return path


def load_gains(path: str | Path | None = None, params=None, *, kind: str = "dstable") -> LinearGains:
    """Read a gain file and, when ``params`` is given, check it was designed for that vehicle.

    Parameters
    ----------
    path : str or Path, optional
        Default ``params/gains_<kind>.yaml``.
    params : VehicleParams or None
        The vehicle the gains will fly. ``None`` skips the check (inspection only).

    Raises
    ------
    ParamError
        Missing or malformed file, K not 4 x 24 or not finite, or a vehicle-fingerprint
        mismatch (the message names both fingerprints and how to redesign).
    """
    path = Path(path) if path is not None else gains_path(kind)
    raw = load_yaml_mapping(path)
    src = str(path)
    for key in ("kind", "K", "vehicle_fingerprint", "region"):
        if key not in raw:
            raise ParamError(src, key, "missing key (not a gain file written by `tiltrotor design`?)")
    try:
        K = np.asarray(raw["K"], dtype=float)
    except (TypeError, ValueError):
        raise ParamError(src, "K", "must be a 4 x 24 matrix of numbers") from None
    if K.shape != (4, 24) or not np.all(np.isfinite(K)):
        raise ParamError(src, "K", f"must be a finite 4 x 24 matrix, got shape {K.shape}")
    poles = np.array([complex(a, b) for a, b in raw.get("poles") or []])
    eq = raw.get("equilibrium") or {}
    solver = raw.get("solver") or {}
    gains = LinearGains(
        kind=str(raw["kind"]), K=K, poles=poles, region=dict(raw["region"]), weights=raw.get("weights"),
        gamma_tilde=_f(raw.get("gamma_tilde")), hinf=_f(raw.get("hinf")),
        status=str(solver.get("status", "?")), solve_s=float(solver.get("solve_s", math.nan)),
        fingerprint=str(raw["vehicle_fingerprint"]), date=str(raw.get("date", "")),
        q_R=np.asarray(eq.get("q", np.zeros(10)), float), u_R=np.asarray(eq.get("u", np.zeros(4)), float),
        source=src, discrete=bool(raw.get("discrete", False)), rate_hz=_f(raw.get("rate_hz")),
        z_region=raw.get("z_region"), hinf_sweep=_f(raw.get("hinf_sweep")), noise=raw.get("noise"),
        h2=raw.get("h2"))
    if gains.discrete and not (gains.rate_hz and gains.rate_hz > 0):
        raise ParamError(src, "rate_hz", "a discrete design needs its positive design rate in Hz")
    if params is not None:
        gains.check_vehicle(params)
    return gains

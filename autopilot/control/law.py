"""The control-law protocol, the built-in laws that follow it, and the plug-in loader.

A control law is an object with a ``name`` and two methods (:class:`ControlLaw`):

``reset(estimate, reference, u_applied)``
    The law becomes active: at the start (``u_applied`` is None: nothing was
    commanded before, the vehicle holds its hover trim) or on a switch from
    another law (``u_applied`` is the command applied last, already saturated).
    A law enters bumplessly from it: its first command continues ``u_applied``.
``step(estimate, reference, model, dt) -> u``
    One control period: the estimate x = [q, q_dot] (2.63) in ENU/FLU, the
    reference (``pos``, ``vel``, ``acc``, ``jerk``, ``snap`` in ENU; ``psi``,
    ``psi_dot``, ``psi_ddot``), the nominal model (its ``params`` carry
    ``u_min``/``u_max`` for anti-windup) and the period -> u = [f_R, f_L,
    tau_aR, tau_aL] (2.60). The caller saturates u to the actuator limits and
    holds it for ``dt`` (zero-order hold); a law that must know the applied
    command saturates its own output with ``model.params.saturate``.

Mode switches reach a law only through ``reset``; which law flies is the
caller's (the autopilot's flight mode), never the law's. The built-in laws are
NLPT, NLLS, PENDULUM (the cascade of chapter 4, one shared
:class:`~autopilot.control.cascade.CascadeController` so switching among them
is bumpless, 4.79-4.90), NLSD (the same cascade, NLPT with load-swing damping,
:mod:`~autopilot.control.swing_damping`) and DSTABLE, HINF (the LMI laws of chapter 3,
:class:`~autopilot.control.linear.LinearController`). :func:`build_law` makes
any of them, or a user's class named ``package.module:Class`` or
``path/to/file.py:Class``, constructed as ``Class(model)`` and checked against
the protocol when it is loaded (docs/controllers.md).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import os
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any, Mapping, Protocol, runtime_checkable

import numpy as np

from dynamics.config import ParamError
from dynamics.equilibrium import hover_equilibrium
from dynamics.model import TiltrotorModel

from .cascade import MODES as CASCADE_LAWS
from .cascade import CascadeController, CascadeOutput, CascadeState, RefPoint
from .gains import GainSet, load_controllers
from .linear import LINEAR_MODES as LINEAR_LAWS
from .linear import LinearController

__all__ = ["ControlLaw", "CascadeLaw", "LinearLaw", "BUILTIN_LAWS", "CASCADE_LAWS", "LINEAR_LAWS",
           "build_law", "load_law_class", "check_law", "is_builtin"]

BUILTIN_LAWS = CASCADE_LAWS + LINEAR_LAWS
SOURCE = "--controller"


@runtime_checkable
class ControlLaw(Protocol):
    """What the autopilot core and the offline runner call at the control rate (module docstring)."""

    name: str

    def reset(self, estimate: np.ndarray, reference: RefPoint, u_applied: np.ndarray | None) -> None:
        """Become active: start (``u_applied`` None) or switch, entering bumplessly from ``u_applied``."""
        ...

    def step(self, estimate: np.ndarray, reference: RefPoint, model: TiltrotorModel, dt: float) -> np.ndarray:
        """One control period: estimate x (2.63), reference, nominal model, period -> u (2.60)."""
        ...


class CascadeLaw:
    """One mode of the cascade (``nlpt``, ``nlls``, ``pendulum``) on a controller shared with the others.

    The three modes differ only in level 3 (4.79)-(4.90). A switch among them is bumpless
    inside :func:`~autopilot.control.cascade.cascade_step` (the new mode's integrators
    take the old level-3 demand, :func:`~autopilot.control.cascade.bumpless_transfer`);
    entering from any other law, the thrust memory takes the applied thrusts.

    Parameters
    ----------
    name : {"nlpt", "nlls", "pendulum", "nlsd"}
    controller : CascadeController
        The cascade and its state, shared by the laws built with the same ``shared``.
    """

    def __init__(self, name: str, controller: CascadeController):
        if name not in CASCADE_LAWS:
            raise ValueError(f"unknown cascade law {name!r} (known: {', '.join(CASCADE_LAWS)})")
        controller.gains.outer(name)          # ParamError now if the gain set has no gains for it
        self.name = name
        self.controller = controller
        self._trim = hover_equilibrium(controller.model).u[:2].copy()

    @property
    def last(self) -> CascadeOutput | None:
        """The shared cascade's last step (references of each level, saturation), None before one."""
        return self.controller.last

    def reset(self, estimate: np.ndarray, reference, u_applied: np.ndarray | None) -> None:
        """Start afresh (None) or enter from the command applied last.

        Unless the cascade itself produced ``u_applied`` (a switch among its modes), its
        thrust memory, the divisor of (4.48)-(4.49) and (4.64), becomes the applied thrusts.
        """
        c = self.controller
        if u_applied is None:
            c.state = CascadeState(mode=self.name, thrust=self._trim.copy())
            c.forget_last()
            return
        u_applied = np.asarray(u_applied, float)
        last_u = c.last_u
        if last_u is None or not np.array_equal(last_u, u_applied):
            c.state = replace(c.state, thrust=np.array(u_applied[:2], float))

    def step(self, estimate: np.ndarray, reference, model: TiltrotorModel, dt: float) -> np.ndarray:
        """:func:`~autopilot.control.cascade.cascade_step` in this law's mode (saturated u)."""
        return self.controller.step(estimate, reference, dt, self.name, model)


class LinearLaw:
    """A chapter-3 LMI law (``dstable``, ``hinf``): u = K dx + u_R (3.41) on the 24-state error (3.32).

    It inverts the model its :class:`~autopilot.control.linear.LinearController` was built on
    (the gain file's fingerprint is checked against it).
    """

    def __init__(self, controller: LinearController):
        self.name = controller.kind
        self.controller = controller
        self._trim = hover_equilibrium(controller.model).u.copy()

    def reset(self, estimate: np.ndarray, reference, u_applied: np.ndarray | None) -> None:
        """Start with zero integrators (None) or set them so the next command is ``u_applied``."""
        c = self.controller
        if u_applied is None:
            c.integ = np.zeros(4)
            c.last_u = self._trim.copy()
            c.last_raw = self._trim.copy()
            c.raw_min, c.raw_max = np.full(4, np.inf), np.full(4, -np.inf)
        else:
            c.bumpless_from(np.asarray(u_applied, float), estimate, reference)

    def step(self, estimate: np.ndarray, reference, model: TiltrotorModel, dt: float) -> np.ndarray:
        """One period of (3.41), integrators frozen while an actuator saturates."""
        return self.controller.step(estimate, reference, dt)


def is_builtin(spec: str) -> bool:
    """True if ``spec`` names a built-in law (case-insensitive)."""
    return str(spec).strip().lower() in BUILTIN_LAWS


def _resolve_gains(gains: GainSet | str | None) -> GainSet:
    return gains if isinstance(gains, GainSet) else load_controllers().gains(gains)


def build_law(spec: str, model: TiltrotorModel, *, gains: GainSet | str | None = None,
              gain_files: Mapping[str, str | os.PathLike | None] | None = None,
              shared: dict | None = None) -> ControlLaw:
    """The law named by ``spec``, on the nominal ``model``.

    Parameters
    ----------
    spec : str
        A built-in law (``nlpt``, ``nlls``, ``pendulum``, ``nlsd``, ``dstable``, ``hinf``, any case),
        ``package.module:Class`` (imported from ``sys.path`` and the current directory) or
        ``path/to/file.py:Class``; ``:Class`` may be left out when the module defines exactly
        one class that follows the protocol. A plug-in is constructed as ``Class(model)``.
    model : TiltrotorModel
        The nominal model (never the plant's true parameters).
    gains : GainSet or str, optional
        Cascade gain set or its name in ``params/controllers.yaml`` (default: its default set).
    gain_files : mapping, optional
        Gain file per linear law, e.g. ``{"dstable": path}`` (default ``params/gains_<kind>.yaml``).
    shared : dict, optional
        Memory shared by the laws built with the same dict: the cascade laws fly one
        :class:`CascadeController` (key ``"cascade"``) and a linear law built twice is one
        controller (key ``"dstable"``/``"hinf"``). Pass one dict for all the laws a vehicle
        switches among; without it every law is independent.

    Raises
    ------
    ParamError
        Unknown law, module not found, no such class, a class that does not follow the
        protocol or fails to construct; a cascade law asked for gains other than those of
        the cascade it shares.
    """
    key = str(spec).strip()
    name = key.lower()
    shared = {} if shared is None else shared
    if name in CASCADE_LAWS:
        ctl = shared.get("cascade")
        if ctl is None:
            ctl = shared["cascade"] = CascadeController(model, _resolve_gains(gains), name)
        elif gains is not None and _resolve_gains(gains) != ctl.gains:
            raise ParamError(SOURCE, key, f"the laws sharing a cascade fly one gain set ({ctl.gains.name!r}), "
                                          f"not {getattr(gains, 'name', gains)!r}")
        return CascadeLaw(name, ctl)
    if name in LINEAR_LAWS:
        ctl = shared.get(name)
        if ctl is None:
            path = (gain_files or {}).get(name)
            ctl = shared[name] = LinearController(model, name, None if path is None else str(path))
        return LinearLaw(ctl)
    if ":" not in key and not key.endswith(".py") and "." not in key:
        raise ParamError(SOURCE, key, f"unknown law (built-in: {', '.join(BUILTIN_LAWS)}; "
                                      f"or package.module:Class, path/to/file.py:Class)")
    cls = load_law_class(key)
    try:
        law = cls(model)
    except Exception as exc:
        raise ParamError(SOURCE, key, f"{cls.__name__}(model) failed: {type(exc).__name__}: {exc}") from exc
    check_law(law, key)
    if law.name.lower() in BUILTIN_LAWS:
        raise ParamError(SOURCE, key, f"name {law.name!r} is a built-in law's; give the plug-in its own")
    return law


def _import_module(key: str, target: str):
    if target.endswith(".py") or os.sep in target or "/" in target:
        path = Path(target).expanduser().resolve()
        if not path.is_file():
            raise ParamError(SOURCE, key, f"file {str(path)!r} not found")
        mod_name = f"tiltrotor_law_{path.stem}_{hashlib.sha1(str(path).encode()).hexdigest()[:8]}"
        if mod_name in sys.modules:
            return sys.modules[mod_name]
        mod_spec = importlib.util.spec_from_file_location(mod_name, path)
        module = importlib.util.module_from_spec(mod_spec)
        sys.modules[mod_name] = module       # dataclasses and pickling look the module up here
        try:
            mod_spec.loader.exec_module(module)
        except Exception as exc:
            del sys.modules[mod_name]
            raise ParamError(SOURCE, key, f"importing {str(path)!r} failed: {type(exc).__name__}: {exc}") from exc
        return module
    cwd = os.getcwd()
    if cwd not in sys.path:
        sys.path.append(cwd)
    try:
        return importlib.import_module(target)
    except ModuleNotFoundError as exc:
        if exc.name and (target == exc.name or target.startswith(exc.name + ".")):
            raise ParamError(SOURCE, key, f"module {target!r} not found (on sys.path or in {cwd})") from exc
        raise ParamError(SOURCE, key, f"importing {target!r} failed: {exc}") from exc
    except Exception as exc:
        raise ParamError(SOURCE, key, f"importing {target!r} failed: {type(exc).__name__}: {exc}") from exc


def _has_protocol_methods(cls) -> bool:
    return callable(getattr(cls, "reset", None)) and callable(getattr(cls, "step", None))


def load_law_class(spec: str) -> type:
    """The class named by ``package.module:Class`` or ``path/to/file.py:Class`` (``:Class`` optional).

    Raises
    ------
    ParamError
        Module or file not found, import failed, no such class, no single protocol class.
    """
    key = str(spec).strip()
    target, cls_name = key.rsplit(":", 1) if ":" in key else (key, "")
    module = _import_module(key, target)
    if cls_name:
        cls = getattr(module, cls_name, None)
        if cls is None:
            found = sorted(n for n, v in vars(module).items() if inspect.isclass(v) and _has_protocol_methods(v))
            raise ParamError(SOURCE, key, f"no class {cls_name!r} in {target!r}"
                                          + (f" (laws there: {', '.join(found)})" if found else ""))
        if not inspect.isclass(cls):
            raise ParamError(SOURCE, key, f"{cls_name!r} in {target!r} is not a class")
    else:
        found = [v for v in vars(module).values()
                 if inspect.isclass(v) and v.__module__ == module.__name__ and _has_protocol_methods(v)]
        if len(found) != 1:
            raise ParamError(SOURCE, key, f"{target!r} defines {len(found)} classes with reset and step "
                                          f"({', '.join(c.__name__ for c in found) or 'none'}); name one as {target}:Class")
        cls = found[0]
    missing = [m for m in ("reset", "step") if not callable(getattr(cls, m, None))]
    if missing:
        raise ParamError(SOURCE, key, f"{cls.__name__} does not follow the control-law protocol: "
                                      f"no method {', '.join(missing)} (docs/controllers.md)")
    return cls


_ARGS = {"reset": ("estimate", "reference", "u_applied"), "step": ("estimate", "reference", "model", "dt")}


def check_law(law: Any, spec: str = "law") -> None:
    """Check that ``law`` follows :class:`ControlLaw`: a non-empty ``name`` and callable
    ``reset(estimate, reference, u_applied)``, ``step(estimate, reference, model, dt)``.

    Raises
    ------
    ParamError
        Naming the first thing missing.
    """
    cls = type(law).__name__
    name = getattr(law, "name", None)
    if not isinstance(name, str) or not name.strip():
        raise ParamError(SOURCE, spec, f"{cls} does not follow the control-law protocol: "
                                       f"needs a non-empty str attribute 'name', has {name!r}")
    for meth, args in _ARGS.items():
        fn = getattr(law, meth, None)
        if not callable(fn):
            raise ParamError(SOURCE, spec, f"{cls} does not follow the control-law protocol: no method {meth}")
        try:
            inspect.signature(fn).bind(*args)
        except TypeError:
            raise ParamError(SOURCE, spec, f"{cls}.{meth}{inspect.signature(fn)} does not take "
                                           f"({', '.join(args)})") from None
        except ValueError:        # no signature (a builtin): accept
            pass

"""Parameter registry and the MAVLink parameter protocol (autopilot side).

:class:`ParamRegistry` holds named float parameters with a range, a default, a
description and an optional setter callback through which a change takes effect
in the running loop. :class:`ParamService` answers PARAM_REQUEST_LIST,
PARAM_REQUEST_READ and PARAM_SET; it is a pure state machine: ``handle(msg, now)``
and ``update(now)`` return the messages to send.

Values are ``MAV_PARAM_TYPE_REAL32`` (AUTOPILOT_VERSION capability
PARAM_FLOAT). A list request is answered over several loop iterations
(``per_update`` values each) so that the link is not flooded. A refused
PARAM_SET (unknown name, non-finite or out-of-range value, setter refusal) is
answered with PARAM_VALUE carrying the unchanged value (if the name exists) and a
STATUSTEXT saying why.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Callable, Iterator

from pymavlink.dialects.v20 import all as mavlink

PARAM_ID_LEN = 16
REAL32 = mavlink.MAV_PARAM_TYPE_REAL32


def _f32(x: float) -> float:
    """Round to the nearest float32 (what travels in PARAM_VALUE)."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


def _f32_bound(x: float) -> float:
    """A range bound rounded to float32 (infinite or beyond float32: unchanged)."""
    try:
        return _f32(x)
    except OverflowError:
        return x


def _decode_id(raw) -> str:
    """PARAM_* ``param_id`` (bytes or str, maybe not NUL-terminated) to str."""
    if isinstance(raw, (bytes, bytearray)):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0][:PARAM_ID_LEN]


@dataclass
class Param:
    """One parameter: name, range, default, description, current value, setter."""

    name: str
    default: float
    min: float
    max: float
    description: str = ""
    setter: Callable[[float], object] | None = None
    value: float = math.nan
    index: int = -1


class ParamRegistry:
    """Named float parameters, in registration order (that order is param_index)."""

    def __init__(self) -> None:
        self._by_name: dict[str, Param] = {}
        self._order: list[Param] = []

    def add(self, name: str, default: float, min: float = -math.inf, max: float = math.inf,
            description: str = "", setter: Callable[[float], object] | None = None) -> Param:
        """Register a parameter and return it.

        Parameters
        ----------
        name : str
            ASCII, 1..16 characters, unique.
        default : float
            Initial value; must lie in ``[min, max]``.
        min, max : float
            Accepted range (inclusive).
        description : str
            One line for humans.
        setter : callable, optional
            ``setter(value)`` applies a change to the running loop; it is
            called with the default at registration. Returning ``False`` or
            raising refuses the change.

        Raises
        ------
        ValueError
            Bad name, duplicate, or default out of range.
        """
        if not name or len(name) > PARAM_ID_LEN or not name.isascii() or "\x00" in name:
            raise ValueError(f"parameter name {name!r} must be 1..{PARAM_ID_LEN} ASCII characters")
        if name in self._by_name:
            raise ValueError(f"parameter {name!r} already registered")
        default, lo, hi = float(default), float(min), float(max)
        if math.isnan(lo) or math.isnan(hi) or lo > hi:
            raise ValueError(f"parameter {name!r}: bad range [{lo}, {hi}]")
        if not (math.isfinite(default) and lo <= default <= hi):
            raise ValueError(f"parameter {name!r}: default {default} outside [{lo}, {hi}]")
        p = Param(name, default, lo, hi, description, setter, default, len(self._order))
        if setter is not None:
            setter(default)
        self._by_name[name] = p
        self._order.append(p)
        return p

    def __len__(self) -> int:
        return len(self._order)

    def __iter__(self) -> Iterator[Param]:
        return iter(list(self._order))

    def __contains__(self, name: str) -> bool:
        return name in self._by_name

    def get(self, name: str) -> Param | None:
        """The parameter called ``name``, or None."""
        return self._by_name.get(name)

    def at(self, index: int) -> Param | None:
        """The parameter at ``index``, or None."""
        return self._order[index] if 0 <= index < len(self._order) else None

    def value(self, name: str) -> float:
        """Current value of ``name`` (KeyError if unknown)."""
        return self._by_name[name].value

    def set(self, name: str, value: float) -> tuple[bool, str]:
        """Change a value if allowed; return ``(ok, reason)``.

        The value is rounded to float32 first (the wire precision), then
        range-checked, then passed to the setter; the stored value only changes
        if everything accepts it.
        """
        p = self._by_name.get(name)
        if p is None:
            return False, f"unknown parameter {name}"
        try:
            v = float(value)
        except (TypeError, ValueError, OverflowError):
            return False, f"{name}: value {value!r} is not a number"
        if not math.isfinite(v):
            return False, f"{name}: value {v} is not finite"
        try:
            v = _f32(v)
        except OverflowError:
            return False, f"{name}: {v:g} outside [{p.min:g}, {p.max:g}]"
        # Bounds rounded to float32 too, so that a bound read back by a GCS is accepted.
        if not (_f32_bound(p.min) <= v <= _f32_bound(p.max)):
            return False, f"{name}: {v:g} outside [{p.min:g}, {p.max:g}]"
        if p.setter is not None:
            try:
                accepted = p.setter(v)
            except Exception as exc:  # the setter refused the value
                return False, f"{name}: rejected ({exc})"
            if accepted is False:
                return False, f"{name}: {v:g} rejected"
        p.value = v
        return True, ""


class ParamService:
    """PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET, as a state machine.

    Parameters
    ----------
    registry : ParamRegistry
        The parameters served.
    sysid, compid : int
        This component: requests addressed elsewhere are ignored.
    per_update : int
        PARAM_VALUE messages of a list transfer emitted per :meth:`update`.
    statustext : callable
        ``statustext(severity, text) -> message or list of messages`` used for refusals
        (a long reason travels in STATUSTEXT chunks).
    """

    def __init__(self, registry: ParamRegistry, sysid: int, compid: int,
                 statustext: Callable[[int, str], object], per_update: int = 5):
        self.registry = registry
        self.sysid = sysid
        self.compid = compid
        self.per_update = max(1, int(per_update))
        self._statustext = statustext
        self._list_next: int | None = None   # next index of a list transfer

    @property
    def listing(self) -> bool:
        """True while a PARAM_REQUEST_LIST transfer is being sent."""
        return self._list_next is not None

    def _for_us(self, msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.sysid) and tc in (0, self.compid)

    def _say(self, severity: int, text: str) -> list:
        said = self._statustext(severity, text)
        return said if isinstance(said, list) else [said]

    def value_msg(self, p: Param):
        """PARAM_VALUE for ``p`` with the current count and its index."""
        return mavlink.MAVLink_param_value_message(
            p.name.encode("ascii"), _f32(p.value), REAL32, len(self.registry), p.index)

    def handle(self, msg, now: float) -> list:
        """Process one received message; return the messages to send."""
        kind = msg.get_type()
        if kind not in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            return []
        if not self._for_us(msg):
            return []
        if kind == "PARAM_REQUEST_LIST":
            self._list_next = 0          # (re)start the transfer
            return []
        if kind == "PARAM_REQUEST_READ":
            index = int(msg.param_index)
            if index >= 0:
                p = self.registry.at(index)
                what = f"index {index}"
            else:
                name = _decode_id(msg.param_id)
                p = self.registry.get(name)
                what = name
            if p is None:
                return self._say(mavlink.MAV_SEVERITY_WARNING, f"PARAM read: unknown {what}")
            return [self.value_msg(p)]
        # PARAM_SET
        name = _decode_id(msg.param_id)
        ok, reason = self.registry.set(name, msg.param_value)
        p = self.registry.get(name)
        out = []
        if p is not None:
            out.append(self.value_msg(p))    # new value, or the old one if refused
        if not ok:
            out.extend(self._say(mavlink.MAV_SEVERITY_WARNING, f"PARAM refused: {reason}"))
        return out

    def update(self, now: float) -> list:
        """Continue a list transfer: up to ``per_update`` PARAM_VALUE messages."""
        if self._list_next is None:
            return []
        out = []
        n = len(self.registry)
        while self._list_next < n and len(out) < self.per_update:
            p = self.registry.at(self._list_next)
            out.append(self.value_msg(p))
            self._list_next += 1
        if self._list_next >= n:
            self._list_next = None
        return out

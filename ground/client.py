"""MAVLink 2 client of the ground CLI: connection, heartbeat, missions, parameters, commands.

This module talks only MAVLink (pymavlink ``all`` dialect, MAVLink 2); it
never imports autopilot code. Every wait is bounded by the connection's
``timeout``; when the autopilot does not answer, :class:`LinkTimeout` says
what did not answer.

API::

    c = Client(url="udpin:0.0.0.0:14550", sysid=None, timeout=5.0)
    c.connect()                        # opens the link, waits for an autopilot HEARTBEAT
    c.upload_mission(items, progress=None) -> int          # MAV_MISSION_RESULT
    c.download_mission(progress=None) -> list[MissionItem]
    c.clear_mission() -> int                               # MAV_MISSION_RESULT
    c.command(cmd, p1..p7) -> CommandOutcome               # COMMAND_LONG with retries
    c.command_int(cmd, frame, p1..p4, x, y, z) -> CommandOutcome
    c.param_list(progress=None) -> dict[str, ParamValue]
    c.param_get(name) -> ParamValue
    c.param_set(name, value) -> ParamSetOutcome
    c.wait_heartbeat(cond, timeout) -> HEARTBEAT message or None
    c.close()

Protocols (client half)
-----------------------
Mission upload
    MISSION_COUNT, then each MISSION_REQUEST_INT / MISSION_REQUEST is answered
    with MISSION_ITEM_INT (re-requests are answered again); the transfer ends on
    MISSION_ACK. MISSION_COUNT is re-sent while no request comes, and the last
    item re-sent while the next request does not come.
Mission download
    MISSION_REQUEST_LIST until MISSION_COUNT, then MISSION_REQUEST_INT per item
    (re-sent until that item arrives), then MISSION_ACK ACCEPTED.
Parameters
    PARAM_REQUEST_LIST collects PARAM_VALUE by index; missing indices are
    re-requested with PARAM_REQUEST_READ. PARAM_SET waits for the echoed
    PARAM_VALUE; an echo that differs from the value asked for is a refusal, and
    the STATUSTEXT that explains it is kept.
Commands
    COMMAND_LONG is re-sent with ``confirmation`` incremented until COMMAND_ACK
    (MAV_RESULT_IN_PROGRESS keeps waiting).
"""

from __future__ import annotations

import math
import os
import struct
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import all as mavlink  # noqa: E402

from mavlink_contract.mission import MissionItem  # noqa: E402

__all__ = ["Client", "GroundError", "LinkTimeout", "ProtocolError", "CommandOutcome",
           "ParamValue", "ParamSetOutcome", "result_text", "mission_result_text",
           "DEFAULT_URL", "GCS_SYSID", "GCS_COMPID", "f32"]

DEFAULT_URL = "udpin:0.0.0.0:14550"
GCS_SYSID = 255
GCS_COMPID = mavlink.MAV_COMP_ID_MISSIONPLANNER   # 190
RETRY_S = 0.5           # re-send interval of every request
HEARTBEAT_S = 1.0       # our GCS heartbeat period

_MAV_RESULT_WORDS = {
    mavlink.MAV_RESULT_ACCEPTED: "accepted",
    mavlink.MAV_RESULT_TEMPORARILY_REJECTED: "temporarily rejected",
    mavlink.MAV_RESULT_DENIED: "denied",
    mavlink.MAV_RESULT_UNSUPPORTED: "unsupported",
    mavlink.MAV_RESULT_FAILED: "failed",
    mavlink.MAV_RESULT_IN_PROGRESS: "in progress",
}


class GroundError(Exception):
    """A ground-station failure with a one-line message and an exit code."""

    exit_code = 1


class LinkTimeout(GroundError):
    """The autopilot did not answer in time (exit code 1)."""


class ProtocolError(GroundError):
    """The autopilot answered, but not in a way that completes the operation."""


def f32(x: float) -> float:
    """``x`` rounded to float32, the precision of PARAM_VALUE."""
    try:
        return struct.unpack("<f", struct.pack("<f", float(x)))[0]
    except OverflowError:
        return math.copysign(math.inf, x)


def result_text(result: int) -> str:
    """MAV_RESULT in words, e.g. ``'accepted'``, ``'denied'``."""
    words = _MAV_RESULT_WORDS.get(int(result))
    if words is not None:
        return words
    entry = mavlink.enums["MAV_RESULT"].get(int(result))
    return entry.name.removeprefix("MAV_RESULT_").lower().replace("_", " ") if entry else f"result {result}"


def mission_result_text(result: int) -> str:
    """MAV_MISSION_RESULT in words, with its description (e.g. ``'accepted'``)."""
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(int(result))
    if entry is None:
        return f"result {result}"
    words = entry.name.removeprefix("MAV_MISSION_").lower().replace("_", " ")
    desc = (entry.description or "").strip().rstrip(".")
    return words if result == mavlink.MAV_MISSION_ACCEPTED or not desc else f"{words} ({desc})"


def command_text(command: int) -> str:
    """MAV_CMD name without the prefix, e.g. ``'COMPONENT_ARM_DISARM'``."""
    entry = mavlink.enums["MAV_CMD"].get(int(command))
    return entry.name.removeprefix("MAV_CMD_") if entry else str(command)


def _param_id(raw) -> str:
    if isinstance(raw, (bytes, bytearray)):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0]


def _text(raw) -> str:
    if isinstance(raw, (bytes, bytearray)):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0]


@dataclass
class CommandOutcome:
    """COMMAND_ACK of one command, plus the STATUSTEXTs seen meanwhile."""

    command: int
    result: int
    attempts: int
    statustexts: list[str] = field(default_factory=list)

    @property
    def accepted(self) -> bool:
        return self.result == mavlink.MAV_RESULT_ACCEPTED

    @property
    def words(self) -> str:
        return result_text(self.result)


@dataclass
class ParamValue:
    """One PARAM_VALUE: name, value, MAV_PARAM_TYPE, index and count."""

    name: str
    value: float
    type: int
    index: int
    count: int


@dataclass
class ParamSetOutcome:
    """Result of a PARAM_SET: the value asked for, the value echoed, and why."""

    name: str
    requested: float
    old: float | None
    value: float
    statustexts: list[str] = field(default_factory=list)

    @property
    def accepted(self) -> bool:
        return f32(self.requested) == self.value


class Client:
    """MAVLink 2 ground-station client.

    Parameters
    ----------
    url : str
        ``udpin:HOST:PORT`` (listen; the autopilot sends to us) or
        ``udpout:HOST:PORT`` (send to the autopilot; it learns us from our
        heartbeat); ``tcp:HOST:PORT`` and serial devices work as in ``mavutil``.
    sysid : int, optional
        Autopilot system id; default: the first autopilot heard.
    timeout : float
        Seconds to wait for any answer before :class:`LinkTimeout`.
    source_system, source_component : int
        Our MAVLink ids (default 255/190, a ground station).
    on_message : callable, optional
        ``on_message(msg)`` for every valid message received (recording, dashboard).
    """

    def __init__(self, url: str = DEFAULT_URL, sysid: int | None = None, timeout: float = 5.0,
                 source_system: int = GCS_SYSID, source_component: int = GCS_COMPID,
                 on_message: Callable | None = None):
        self.url = url
        self.sysid = sysid
        self.compid: int | None = None
        self.timeout = float(timeout)
        self.source_system = int(source_system)
        self.source_component = int(source_component)
        self.on_message = on_message
        self.conn = None
        self.heartbeat = None              # last HEARTBEAT of the autopilot
        self.statustexts: list[tuple[float, int, str]] = []
        self._chunk: tuple[int, int] | None = None     # (chunk id, index in statustexts) of a long text
        self._next_hb = 0.0

    # --- connection --------------------------------------------------------------------

    def open(self) -> None:
        """Open the link without waiting for the autopilot."""
        try:
            self.conn = mavutil.mavlink_connection(
                self.url, source_system=self.source_system,
                source_component=self.source_component, dialect="all",
                robust_parsing=True, autoreconnect=False)
        except Exception as exc:
            why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise GroundError(f"cannot open {self.url}: {why}") from None

    def connect(self) -> None:
        """Open the link and wait for a HEARTBEAT from the autopilot."""
        if self.conn is None:
            self.open()
        # Our heartbeat, then a request for the autopilot's: no need to wait up to 1 s for it.
        self._next_hb = 0.0
        self.recv(0.0)
        self._request_heartbeat()
        hb = self.wait_heartbeat(timeout=min(0.3, self.timeout))
        if hb is None:
            self._request_heartbeat()
            hb = self.wait_heartbeat(timeout=max(self.timeout - 0.3, 0.0))
        if hb is None:
            who = "an autopilot" if self.sysid is None else f"autopilot system {self.sysid}"
            raise LinkTimeout(f"no HEARTBEAT from {who} on {self.url} within {self.timeout:g} s "
                              f"(is it running, and sending to this address?)")

    def _request_heartbeat(self) -> None:
        try:
            self.mav.command_long_send(self.sysid or 0, 0, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                       mavlink.MAVLINK_MSG_ID_HEARTBEAT, 0, 0, 0, 0, 0, 0)
        except OSError:
            pass   # udpin before any peer

    def close(self) -> None:
        """Close the link (idempotent)."""
        if self.conn is not None:
            try:
                self.conn.close()
            except Exception:
                pass
            self.conn = None

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def mav(self):
        """The pymavlink ``MAVLink`` object used to send."""
        return self.conn.mav

    @property
    def target(self) -> tuple[int, int]:
        """``(sysid, compid)`` of the autopilot."""
        return (self.sysid or 0, self.compid if self.compid is not None else 0)

    def _is_autopilot_hb(self, m) -> bool:
        if m.get_type() != "HEARTBEAT":
            return False
        if m.type == mavlink.MAV_TYPE_GCS or m.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
            return False
        if self.sysid is not None and m.get_srcSystem() != self.sysid:
            return False
        return m.get_srcSystem() != self.source_system or m.get_srcComponent() != self.source_component

    def send_heartbeat(self) -> None:
        """Send our GCS HEARTBEAT (also makes a ``udpout`` peer learn us)."""
        try:
            self.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                    mavlink.MAV_STATE_ACTIVE)
        except OSError:
            pass   # e.g. udpin before any peer: nothing to send to yet

    def recv(self, timeout: float):
        """The next valid message within ``timeout`` s, or None.

        Keeps our heartbeat going, records the autopilot's HEARTBEAT and
        STATUSTEXTs and calls ``on_message``.
        """
        deadline = time.monotonic() + max(0.0, timeout)
        while True:
            now = time.monotonic()
            if now >= self._next_hb:
                self._next_hb = now + HEARTBEAT_S
                self.send_heartbeat()
            left = deadline - now
            try:
                m = self.conn.recv_match(blocking=left > 0, timeout=max(0.0, min(left, 0.05)))
            except (OSError, ValueError):
                m = None     # ICMP port-unreachable and the like: keep listening
            if m is not None:
                self._observe(m)
                kind = m.get_type()
                if kind != "BAD_DATA" and not kind.startswith("UNKNOWN"):
                    return m
            if time.monotonic() >= deadline:
                return None

    def pump(self, seconds: float) -> list:
        """Every valid message received during ``seconds`` s."""
        out = []
        deadline = time.monotonic() + max(0.0, seconds)
        while True:
            m = self.recv(deadline - time.monotonic())
            if m is not None:
                out.append(m)
            if time.monotonic() >= deadline:
                return out

    def _observe(self, m) -> None:
        kind = m.get_type()
        if kind == "BAD_DATA" or kind.startswith("UNKNOWN"):
            return
        if self._is_autopilot_hb(m):
            if self.sysid is None:
                self.sysid = m.get_srcSystem()
            if self.compid is None:
                self.compid = m.get_srcComponent()
            self.heartbeat = m
        elif kind == "STATUSTEXT" and (self.sysid is None or m.get_srcSystem() == self.sysid):
            self._statustext(m)
        if self.on_message is not None:
            self.on_message(m)

    def _from_target(self, m) -> bool:
        return self.sysid is None or m.get_srcSystem() == self.sysid

    def wait(self, types: str | Iterable[str], timeout: float, cond: Callable = lambda m: True):
        """First message of ``types`` from the autopilot satisfying ``cond``, or None."""
        types = {types} if isinstance(types, str) else set(types)
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            m = self.recv(left)
            if m is not None and m.get_type() in types and self._from_target(m) and cond(m):
                return m

    def wait_heartbeat(self, cond: Callable = lambda m: True, timeout: float | None = None):
        """Next autopilot HEARTBEAT satisfying ``cond`` within ``timeout`` s, or None."""
        return self.wait("HEARTBEAT", self.timeout if timeout is None else timeout,
                         lambda m: self._is_autopilot_hb(m) and cond(m))

    def _statustext(self, m) -> None:
        """Keep a STATUSTEXT; the chunks of a long one (same non-zero ``id``, ``chunk_seq`` 0, 1, ...) join the first."""
        text, chunk_id = _text(m.text), int(getattr(m, "id", 0) or 0)
        seq = int(getattr(m, "chunk_seq", 0) or 0)
        if chunk_id and seq > 0 and self._chunk is not None and self._chunk[0] == chunk_id:
            i = self._chunk[1]
            ts, sev, head = self.statustexts[i]
            self.statustexts[i] = (ts, sev, head + text)
            return
        self.statustexts.append((time.monotonic(), int(m.severity), text))
        self._chunk = (chunk_id, len(self.statustexts) - 1) if chunk_id else None

    def texts_since(self, t0: float) -> list[str]:
        """STATUSTEXTs received since monotonic time ``t0``."""
        return [t for (ts, _sev, t) in self.statustexts if ts >= t0]

    # --- commands ------------------------------------------------------------------------

    def command(self, command: int, p1: float = 0.0, p2: float = 0.0, p3: float = 0.0,
                p4: float = 0.0, p5: float = 0.0, p6: float = 0.0, p7: float = 0.0) -> CommandOutcome:
        """Send COMMAND_LONG until its COMMAND_ACK (``confirmation`` counts the re-sends).

        Raises
        ------
        LinkTimeout
            No COMMAND_ACK within ``timeout``.
        """
        ts, tc = self.target

        def send(confirmation: int) -> None:
            self.mav.command_long_send(ts, tc, command, confirmation, p1, p2, p3, p4, p5, p6, p7)

        return self._command_loop(command, send)

    def command_int(self, command: int, frame: int, p1: float = 0.0, p2: float = 0.0,
                    p3: float = 0.0, p4: float = 0.0, x: int = 0, y: int = 0,
                    z: float = 0.0) -> CommandOutcome:
        """Send COMMAND_INT (re-sent as is, it has no confirmation field) until its COMMAND_ACK."""
        ts, tc = self.target

        def send(_confirmation: int) -> None:
            self.mav.command_int_send(ts, tc, frame, command, 0, 0, p1, p2, p3, p4, x, y, z)

        return self._command_loop(command, send)

    def _command_loop(self, command: int, send: Callable[[int], None]) -> CommandOutcome:
        t0 = time.monotonic()
        deadline = t0 + self.timeout
        attempts = 0
        in_progress = False
        while time.monotonic() < deadline:
            if not in_progress:
                send(attempts % 256)
                attempts += 1
            left = deadline - time.monotonic()
            ack = self.wait("COMMAND_ACK", min(RETRY_S, max(left, 0.0)),
                            lambda m: int(m.command) == int(command))
            if ack is None:
                continue
            if int(ack.result) == mavlink.MAV_RESULT_IN_PROGRESS:
                in_progress = True
                continue
            self.pump(0.05)   # STATUSTEXTs sent together with the ACK
            return CommandOutcome(int(command), int(ack.result), attempts, self.texts_since(t0))
        raise LinkTimeout(f"no COMMAND_ACK for {command_text(command)} within {self.timeout:g} s "
                          f"({attempts} attempts)")

    # --- missions ----------------------------------------------------------------------------

    def upload_mission(self, items: list[MissionItem],
                       progress: Callable[[int, int], None] | None = None) -> int:
        """Upload ``items`` (seq 0..n-1); return the MISSION_ACK result.

        ``progress(sent, total)`` is called as items are requested.

        Raises
        ------
        LinkTimeout
            The autopilot stopped asking for items or did not acknowledge.
        """
        ts, tc = self.target
        items = [it.with_seq(i) for i, it in enumerate(items)]
        n = len(items)
        mtype = mavlink.MAV_MISSION_TYPE_MISSION
        self.mav.mission_count_send(ts, tc, n, mtype)
        last_heard = time.monotonic()
        last_sent = -1          # highest seq sent
        next_resend = last_heard + RETRY_S
        wanted = ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK")
        while True:
            now = time.monotonic()
            if now - last_heard > self.timeout:
                what = ("MISSION_COUNT" if last_sent < 0
                        else f"item {last_sent}" if last_sent < n - 1 else "the last item")
                ending = "with MISSION_ACK" if last_sent >= n - 1 else "with a request for the next item"
                raise LinkTimeout(f"mission upload: the autopilot did not answer {what} {ending} "
                                  f"within {self.timeout:g} s")
            m = self.wait(wanted, max(0.0, min(next_resend - now, 0.1)),
                          lambda m: getattr(m, "mission_type", mtype) == mtype
                          and getattr(m, "target_system", self.source_system) in (0, self.source_system))
            if m is None:
                if time.monotonic() >= next_resend:
                    # Nothing came: repeat our last message.
                    if last_sent < 0:
                        self.mav.mission_count_send(ts, tc, n, mtype)
                    else:
                        self.mav.send(items[last_sent].to_msg(self.mav, ts, tc))
                    next_resend = time.monotonic() + RETRY_S
                continue
            last_heard = time.monotonic()
            next_resend = last_heard + RETRY_S
            if m.get_type() == "MISSION_ACK":
                if n == 0 or m.type != mavlink.MAV_MISSION_ACCEPTED or last_sent >= n - 1:
                    if progress is not None and m.type == mavlink.MAV_MISSION_ACCEPTED:
                        progress(n, n)
                    return int(m.type)
                continue     # a stale ACK of an earlier transfer
            seq = int(m.seq)
            if not 0 <= seq < n:
                continue
            self.mav.send(items[seq].to_msg(self.mav, ts, tc))
            last_sent = max(last_sent, seq)
            if progress is not None:
                progress(seq, n)

    def download_mission(self, progress: Callable[[int, int], None] | None = None) -> list[MissionItem]:
        """Download the mission (items with seq 0..n-1).

        Raises
        ------
        LinkTimeout
            MISSION_COUNT or an item did not come after retries for ``timeout`` s.
        ProtocolError
            The autopilot answered a request with a failing MISSION_ACK.
        """
        ts, tc = self.target
        mtype = mavlink.MAV_MISSION_TYPE_MISSION
        ours = lambda m: getattr(m, "mission_type", mtype) == mtype  # noqa: E731

        def ask(send, types, what, cond):
            t0 = time.monotonic()
            while time.monotonic() - t0 < self.timeout:
                send()
                m = self.wait(types + ("MISSION_ACK",), RETRY_S, lambda m: ours(m) and (
                    m.get_type() == "MISSION_ACK" or cond(m)))
                if m is None:
                    continue
                if m.get_type() == "MISSION_ACK":
                    if m.type == mavlink.MAV_MISSION_ACCEPTED:
                        continue
                    raise ProtocolError(f"mission download: {what} refused: "
                                        f"{mission_result_text(m.type)}")
                return m
            raise LinkTimeout(f"mission download: no answer to {what} within {self.timeout:g} s")

        cnt = ask(lambda: self.mav.mission_request_list_send(ts, tc, mtype), ("MISSION_COUNT",),
                  "MISSION_REQUEST_LIST", lambda m: True)
        n = int(cnt.count)
        items: list[MissionItem] = []
        for seq in range(n):
            if progress is not None:
                progress(seq, n)
            m = ask(lambda: self.mav.mission_request_int_send(ts, tc, seq, mtype),
                    ("MISSION_ITEM_INT", "MISSION_ITEM"), f"the request for item {seq}",
                    lambda m, s=seq: int(m.seq) == s)
            items.append(MissionItem.from_msg(m))
        self.mav.mission_ack_send(ts, tc, mavlink.MAV_MISSION_ACCEPTED, mtype)
        if progress is not None:
            progress(n, n)
        return items

    def clear_mission(self) -> int:
        """MISSION_CLEAR_ALL until MISSION_ACK; return its result."""
        ts, tc = self.target
        mtype = mavlink.MAV_MISSION_TYPE_MISSION
        t0 = time.monotonic()
        while time.monotonic() - t0 < self.timeout:
            self.mav.mission_clear_all_send(ts, tc, mtype)
            m = self.wait("MISSION_ACK", RETRY_S, lambda m: getattr(m, "mission_type", mtype) == mtype)
            if m is not None:
                return int(m.type)
        raise LinkTimeout(f"mission clear: no MISSION_ACK within {self.timeout:g} s")

    def request_message(self, msg_id: int, name: str, timeout: float = 1.0):
        """Ask for one message with MAV_CMD_REQUEST_MESSAGE; return it or None (never raises)."""
        ts, tc = self.target
        self.mav.command_long_send(ts, tc, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, msg_id,
                                   0, 0, 0, 0, 0, 0)
        return self.wait(name, timeout)

    # --- parameters ----------------------------------------------------------------------------

    @staticmethod
    def _pv(m) -> ParamValue:
        return ParamValue(_param_id(m.param_id), float(m.param_value), int(m.param_type),
                          int(m.param_index), int(m.param_count))

    def param_list(self, progress: Callable[[int, int], None] | None = None) -> dict[str, ParamValue]:
        """Every parameter, in index order.

        Raises
        ------
        LinkTimeout
            No PARAM_VALUE at all, or missing indices still missing after retries.
        """
        ts, tc = self.target
        by_index: dict[int, ParamValue] = {}
        count: int | None = None
        last_rx = last_req = time.monotonic()
        self.mav.param_request_list_send(ts, tc)
        while count is None or len(by_index) < count:
            m = self.wait("PARAM_VALUE", 0.1)
            now = time.monotonic()
            if m is not None:
                last_rx = now
                pv = self._pv(m)
                count = pv.count
                if 0 <= pv.index < pv.count:
                    by_index[pv.index] = pv
                if progress is not None:
                    progress(len(by_index), count)
                continue
            if now - last_rx > self.timeout:
                if count is None:
                    raise LinkTimeout(f"param list: no PARAM_VALUE within {self.timeout:g} s")
                missing = sorted(set(range(count)) - set(by_index))
                raise LinkTimeout(f"param list: {len(missing)} of {count} parameters never came "
                                  f"(first missing index {missing[0]})")
            if now - max(last_rx, last_req) > RETRY_S:
                # Quiet: ask again for the list, or for the missing indices one by one.
                if count is None:
                    self.mav.param_request_list_send(ts, tc)
                else:
                    for i in sorted(set(range(count)) - set(by_index))[:20]:
                        self.mav.param_request_read_send(ts, tc, b"", i)
                last_req = now
        return {pv.name: pv for _, pv in sorted(by_index.items())}

    def param_get(self, name: str) -> ParamValue | None:
        """Read one parameter; None if the autopilot says it does not know ``name``.

        Raises
        ------
        LinkTimeout
            No PARAM_VALUE and no refusal within ``timeout``.
        """
        ts, tc = self.target
        t0 = time.monotonic()
        while time.monotonic() - t0 < self.timeout:
            self.mav.param_request_read_send(ts, tc, name.encode("ascii"), -1)
            m = self.wait(("PARAM_VALUE", "STATUSTEXT"), RETRY_S,
                          lambda m: (m.get_type() == "PARAM_VALUE" and _param_id(m.param_id) == name)
                          or (m.get_type() == "STATUSTEXT" and "unknown" in _text(m.text).lower()
                              and name in _text(m.text)))
            if m is None:
                continue
            if m.get_type() == "STATUSTEXT":
                return None
            return self._pv(m)
        raise LinkTimeout(f"param get {name}: no PARAM_VALUE within {self.timeout:g} s")

    def param_set(self, name: str, value: float, old: float | None = None,
                  param_type: int = mavlink.MAV_PARAM_TYPE_REAL32) -> ParamSetOutcome:
        """PARAM_SET until the echoed PARAM_VALUE; refusals are reported, not raised.

        Raises
        ------
        LinkTimeout
            No PARAM_VALUE echo within ``timeout``.
        """
        ts, tc = self.target
        t0 = time.monotonic()
        while time.monotonic() - t0 < self.timeout:
            self.mav.param_set_send(ts, tc, name.encode("ascii"), float(value), param_type)
            m = self.wait("PARAM_VALUE", RETRY_S, lambda m: _param_id(m.param_id) == name)
            if m is None:
                continue
            self.pump(0.15)     # a refusal's STATUSTEXT follows the echo
            texts = [t for t in self.texts_since(t0) if name in t or "PARAM" in t.upper()]
            return ParamSetOutcome(name, float(value), old, float(m.param_value), texts)
        raise LinkTimeout(f"param set {name}: no PARAM_VALUE echo within {self.timeout:g} s")

"""Ground-station services of the autopilot: heartbeat, commands, modes, telemetry.

:class:`GcsServices` runs inside the autopilot's 100 Hz loop: ``update(now)``
reads what the :class:`~autopilot.gcs.link.GcsLink` received, answers it and
sends the periodic messages that are due. It never blocks and never raises on
anything received; failures are counted in :attr:`GcsServices.stats`.

The protocol logic is socket-free: :meth:`GcsServices.process` takes the
received messages and the time and returns the messages to send, so it can be
driven without a link (``link=None``).

Implemented micro-services
    HEARTBEAT (1 Hz, and at once on a mode or arming change); command protocol (every COMMAND_LONG / COMMAND_INT
    addressed to this component gets exactly one COMMAND_ACK, unknown commands
    ``MAV_RESULT_UNSUPPORTED``); standard-modes discovery (AVAILABLE_MODES on
    request, CURRENT_MODE on change and at 0.5 Hz, AVAILABLE_MODES_MONITOR
    after :meth:`GcsServices.notify_modes_changed`); MAV_CMD_DO_SET_MODE and
    SET_MODE; AUTOPILOT_VERSION and PROTOCOL_VERSION; message intervals;
    parameters (:mod:`autopilot.gcs.params`); missions
    (:mod:`autopilot.gcs.mission_service`); STATUSTEXT.

Commands
    ========================================= ===================================
    MAV_CMD_COMPONENT_ARM_DISARM (400)        p1 1 arm / 0 disarm, p2 21196 force
                                              (arming runs the pre-arm checks)
    MAV_CMD_DO_SET_MODE (176)                 p1 base mode (CUSTOM_MODE_ENABLED),
                                              p2 main mode, p3 sub mode (PX4
                                              layout) or p2 custom mode, p3 0
    MAV_CMD_DO_SET_STANDARD_MODE (262)        p1 MAV_STANDARD_MODE
    MAV_CMD_NAV_TAKEOFF (22)                  p7 altitude: AMSL if above home, else
                                              above home (MAVSDK); COMMAND_INT: by
                                              frame; NaN: MIS_TAKEOFF_ALT
    MAV_CMD_NAV_LAND (21)                     p5/p6 lat/lon, NaN: here
    MAV_CMD_DO_PAUSE_CONTINUE (193)           p1 0 pause (hold), 1 continue
    MAV_CMD_MISSION_START (300)               p1 first item, p2 last (0: to end)
    MAV_CMD_NAV_RETURN_TO_LAUNCH (20)         -
    MAV_CMD_NAV_LOITER_UNLIM (17)             hold at the current position
    MAV_CMD_DO_REPOSITION (192)               p1 speed, p5/p6 lat/lon, p7 alt
    MAV_CMD_DO_SET_MISSION_CURRENT (224)      p1 seq (-1 keep), p2 1 reset
    MAV_CMD_SET_MESSAGE_INTERVAL (511)        p1 id, p2 us (-1 off, 0 default)
    MAV_CMD_GET_MESSAGE_INTERVAL (510)        p1 id -> MESSAGE_INTERVAL
    MAV_CMD_REQUEST_MESSAGE (512)             p1 id, p2 (AVAILABLE_MODES index,
                                              MESSAGE_INTERVAL id)
    MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES    -> AUTOPILOT_VERSION
    MAV_CMD_REQUEST_PROTOCOL_VERSION          -> PROTOCOL_VERSION
    MAV_CMD_GET_HOME_POSITION (410)           -> HOME_POSITION
    ========================================= ===================================

    Requested messages follow their ACK. DO_REPOSITION over COMMAND_LONG takes
    the altitude as AMSL; over COMMAND_INT the frame decides (GLOBAL[_INT]:
    AMSL, GLOBAL_RELATIVE_ALT[_INT]: above home). NaN (COMMAND_LONG) or
    INT32_MAX (COMMAND_INT) keeps the current coordinate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Iterable

from pymavlink.dialects.v20 import all as mavlink

from mavlink_contract import frames, modes
from mavlink_contract.geodesy import INT32_MAX, deg_to_e7, enu_to_geodetic, m_to_mm

from .link import MAVLink_protocol_version_message
from .mission_service import MissionService
from .params import ParamRegistry, ParamService
from .vehicle import Telemetry, Vehicle

STATUSTEXT_LEN = 50
FORCE_MAGIC = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2 "force"
MIN_INTERVAL_S = 0.01  # the services run at the 100 Hz loop rate
CHANGE_POLL_S = 0.02   # s between looks for a home or arming change when nothing else takes a snapshot

#: Autopilot capabilities advertised in AUTOPILOT_VERSION.
CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT)

#: Default stream rates, Hz (0: off until requested). HEARTBEAT is fixed at 1 Hz.
DEFAULT_RATES_HZ: dict[str, float] = {
    "HEARTBEAT": 1.0,
    "SYS_STATUS": 1.0,
    "EXTENDED_SYS_STATE": 1.0,
    "GLOBAL_POSITION_INT": 5.0,
    "LOCAL_POSITION_NED": 5.0,
    "ATTITUDE": 10.0,
    "VFR_HUD": 4.0,
    "GPS_RAW_INT": 2.0,
    "HOME_POSITION": 0.2,
    "SERVO_OUTPUT_RAW": 2.0,
    "NAMED_VALUE_FLOAT": 2.0,
    "MISSION_CURRENT": 1.0,
    "CURRENT_MODE": 0.5,
    "AVAILABLE_MODES_MONITOR": 0.0,
}

_MSG_ID = {name: getattr(mavlink, "MAVLINK_MSG_ID_" + name) for name in DEFAULT_RATES_HZ}
_NAME_BY_ID = {v: k for k, v in _MSG_ID.items()}


def _u16(x: float, unknown: int = 65535) -> int:
    return unknown if not math.isfinite(x) else max(0, min(65534, int(round(x))))


def _ms(t: float) -> int:
    return int(max(t, 0.0) * 1000.0) & 0xFFFFFFFF


def _heading_deg(t: Telemetry) -> float:
    """Heading in [0, 360) degrees, clockwise from north (MAVLink), from the ENU attitude."""
    return math.degrees(frames.euler_enu_to_ned(*t.euler)[2]) % 360.0


def statustext_msgs(severity: int, text: str, chunk_id: int = 0) -> list:
    """STATUSTEXT message(s) for ``text``.

    Up to 50 characters fit one message (``id`` 0). Longer texts are split in
    50-character chunks sharing the non-zero ``chunk_id`` with increasing
    ``chunk_seq``, the last one NUL-terminated, as the STATUSTEXT spec says.
    """
    data = text.encode("ascii", errors="replace")
    if len(data) <= STATUSTEXT_LEN:
        return [mavlink.MAVLink_statustext_message(severity, data, 0, 0)]
    cid = chunk_id or 1
    chunks = [data[i:i + STATUSTEXT_LEN] for i in range(0, len(data), STATUSTEXT_LEN)]
    if len(chunks[-1]) == STATUSTEXT_LEN:
        chunks.append(b"")  # so that the end is marked by a NUL
    return [mavlink.MAVLink_statustext_message(severity, c, cid, i & 0xFF)
            for i, c in enumerate(chunks)]


@dataclass
class _Stream:
    name: str
    default_s: float | None     # None: off by default
    interval_s: float | None    # None: disabled
    next_due: float = 0.0


@dataclass(frozen=True)
class Command:
    """A COMMAND_LONG or COMMAND_INT, normalised.

    ``p5``/``p6`` are floats for COMMAND_LONG and the int32 ``x``/``y`` for
    COMMAND_INT (``frame`` is -1 for COMMAND_LONG).
    """

    command: int
    params: tuple
    is_int: bool
    frame: int
    src: tuple[int, int]

    @property
    def p1(self) -> float:
        return self.params[0]

    @property
    def p2(self) -> float:
        return self.params[1]

    @classmethod
    def from_msg(cls, msg) -> "Command":
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if msg.get_type() == "COMMAND_INT":
            p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z)
            return cls(int(msg.command), p, True, int(msg.frame), src)
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        return cls(int(msg.command), p, False, -1, src)


class GcsServices:
    """Autopilot-side MAVLink services (see the module docstring).

    Parameters
    ----------
    link : GcsLink or None
        Where messages come from and go to; None to drive :meth:`process` by hand.
    vehicle : Vehicle
        The autopilot (:class:`autopilot.gcs.vehicle.Vehicle`).
    params : ParamRegistry, optional
        Parameters served to ground stations (default: an empty registry).
    sysid, compid : int
        This component's ids (messages to other ids are ignored).
    rates_hz : mapping, optional
        Overrides of :data:`DEFAULT_RATES_HZ` (0 disables a stream).
    max_mission_items : int
        Mission size limit (MAV_MISSION_NO_SPACE beyond).
    params_per_update : int
        PARAM_VALUE messages per update during a list transfer.
    gcs_timeout_s : float
        A GCS whose last HEARTBEAT is older is no longer "connected".
    """

    def __init__(self, link, vehicle: Vehicle, params: ParamRegistry | None = None,
                 sysid: int = modes.DEFAULT_SYSID, compid: int = modes.DEFAULT_COMPID,
                 rates_hz: dict[str, float] | None = None, max_mission_items: int = 500,
                 params_per_update: int = 5, gcs_timeout_s: float = 3.0):
        self.link = link
        self.vehicle = vehicle
        self.sysid = int(sysid)
        self.compid = int(compid)
        self.params = params if params is not None else ParamRegistry()
        self.param_service = ParamService(self.params, self.sysid, self.compid,
                                          self._statustext_chunks, params_per_update)
        self.mission = MissionService(self.sysid, self.compid, self._one_statustext,
                                      on_mission=self._mission_committed,
                                      on_set_current=self._vehicle_set_current,
                                      max_items=max_mission_items)
        self.gcs_timeout_s = float(gcs_timeout_s)
        self.last_gcs_heartbeat: float | None = None
        self.stats = {"messages_in": 0, "messages_out": 0, "commands": 0, "acks": 0,
                      "handler_errors": 0, "vehicle_errors": 0, "send_errors": 0}
        self._enc = mavlink.MAVLink(None, srcSystem=self.sysid, srcComponent=self.compid)
        rates = dict(DEFAULT_RATES_HZ)
        for name, hz in (rates_hz or {}).items():
            if name not in rates:
                raise ValueError(f"unknown stream {name!r}; known: {sorted(rates)}")
            rates[name] = float(hz)
        self._streams: dict[str, _Stream] = {}
        for name, hz in rates.items():
            period = max(1.0 / hz, MIN_INTERVAL_S) if hz > 0 else None
            self._streams[name] = _Stream(name, period, period)
        self._started = False
        self._queue: list = []
        self._telemetry: Telemetry = Telemetry()
        self._snapshot_ok = False
        self._last_mode: int | None = None
        self._intended_mode: int = 0
        self._last_home = None
        self._last_state: tuple | None = None
        self._change_poll_due = -math.inf        # next look for a home or arming change without a cause
        self._handled = False                     # messages were handled in this update
        self._modes_seq = 0
        self._chunk_id = 0

    # --- public API for the autopilot ------------------------------------------------------

    def update(self, now: float) -> None:
        """One loop iteration: receive, answer, send what is due. Never raises."""
        if self.link is None:
            return
        try:
            received = self.link.poll()
        except Exception:
            self.stats["handler_errors"] += 1
            received = []
        for m in self.process(received, now):
            try:
                self.link.send(m)
                self.stats["messages_out"] += 1
            except Exception:
                self.stats["send_errors"] += 1

    def process(self, received: Iterable, now: float) -> list:
        """Pure protocol step: handle ``received`` at time ``now``; return messages to send."""
        out: list = []
        self._snapshot_ok = False
        if not self._started:
            self._started = True
            for i, s in enumerate(self._streams.values()):
                s.next_due = now + 0.002 * i   # spread the first burst
        out.extend(self._queue)
        self._queue.clear()
        self._handled = False
        for msg in received:
            self.stats["messages_in"] += 1
            self._handled = True
            try:
                out.extend(self.handle(msg, now))
            except Exception:
                self.stats["handler_errors"] += 1
        try:
            out.extend(self._periodic(now))
        except Exception:
            self.stats["handler_errors"] += 1
        return out

    def statustext(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT (split in chunks if over 50 characters) for the next update."""
        self._queue.extend(self._statustext_chunks(severity, text))

    def notify_mission_current(self, seq: int) -> None:
        """The vehicle moved on to mission item ``seq`` (MISSION_CURRENT is sent)."""
        self.mission.set_current(int(seq))

    def notify_item_reached(self, seq: int) -> None:
        """The vehicle reached mission item ``seq`` (MISSION_ITEM_REACHED is sent)."""
        self._queue.extend(self.mission.item_reached(seq))

    def notify_mission_complete(self) -> None:
        """The vehicle finished the mission (MISSION_CURRENT state COMPLETE)."""
        self.mission.set_complete(True)

    def notify_modes_changed(self) -> None:
        """The set of available modes changed: bump and stream AVAILABLE_MODES_MONITOR."""
        self._modes_seq = (self._modes_seq + 1) & 0xFF
        s = self._streams["AVAILABLE_MODES_MONITOR"]
        if s.interval_s is None:
            s.interval_s = 1.0 / 0.3
        self._queue.append(mavlink.MAVLink_available_modes_monitor_message(self._modes_seq))

    def gcs_connected(self, now: float) -> bool:
        """True if a ground station sent a HEARTBEAT within ``gcs_timeout_s``."""
        return self.last_gcs_heartbeat is not None and now - self.last_gcs_heartbeat <= self.gcs_timeout_s

    def interval_s(self, name: str) -> float | None:
        """Current interval of a stream, s (None: disabled)."""
        return self._streams[name].interval_s

    # --- incoming ------------------------------------------------------------------

    def _for_us(self, msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.sysid) and tc in (0, self.compid)

    def handle(self, msg, now: float) -> list:
        """Answer one received message (pure: returns the messages to send)."""
        kind = msg.get_type()
        if msg.get_srcSystem() == self.sysid and msg.get_srcComponent() == self.compid:
            return []                                   # our own echo
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            if not self._for_us(msg):
                return []
            return self._command(Command.from_msg(msg), now)
        if kind == "HEARTBEAT":
            if msg.type == mavlink.MAV_TYPE_GCS:
                self.last_gcs_heartbeat = now
            return []
        if kind == "SET_MODE":
            return self._set_mode_msg(msg)
        if kind.startswith("PARAM_"):
            return self.param_service.handle(msg, now)
        if kind.startswith("MISSION_"):
            return self.mission.handle(msg, now)
        return []

    # --- commands ----------------------------------------------------------------------

    def _command(self, cmd: Command, now: float) -> list:
        self.stats["commands"] += 1
        handler = self._COMMANDS.get(cmd.command)
        extra: list = []
        if handler is None:
            result = mavlink.MAV_RESULT_UNSUPPORTED
        else:
            try:
                result, extra = handler(self, cmd, now)
            except Exception as exc:
                self.stats["vehicle_errors"] += 1
                result, extra = mavlink.MAV_RESULT_FAILED, []
                extra = statustext_msgs(mavlink.MAV_SEVERITY_ERROR,
                                        f"cmd {cmd.command} failed: {type(exc).__name__}"[:50])
        self.stats["acks"] += 1
        ack = mavlink.MAVLink_command_ack_message(cmd.command, int(result), 0, 0,
                                                  cmd.src[0], cmd.src[1])
        return [ack] + list(extra)

    @staticmethod
    def _result(r) -> int:
        if r is None or r is True:
            return mavlink.MAV_RESULT_ACCEPTED
        if r is False:
            return mavlink.MAV_RESULT_DENIED
        return int(r)

    def _deny(self, why: str, result: int = mavlink.MAV_RESULT_DENIED):
        return result, [self._one_statustext(mavlink.MAV_SEVERITY_WARNING, why)]

    def _cmd_arm(self, cmd: Command, now: float):
        force = int(round(cmd.p2)) == FORCE_MAGIC if math.isfinite(cmd.p2) else False
        if cmd.p1 == 1.0:
            return self._result(self.vehicle.arm(force)), []
        if cmd.p1 == 0.0:
            return self._result(self.vehicle.disarm(force)), []
        return self._deny(f"ARM_DISARM: param1 {cmd.p1} not 0/1")

    def _try_set_mode(self, base: float, main_or_custom: float, sub: float):
        if not (math.isfinite(base) and int(base) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            return self._deny("SET_MODE: base mode lacks CUSTOM_MODE_ENABLED")
        custom = modes.custom_mode_from_command(main_or_custom, sub)
        if custom is None:
            hint = " (laws: param CTL_LAW)" if main_or_custom in modes.LAW_BY_NUMBER and not sub else ""
            return self._deny(f"SET_MODE: unknown mode {main_or_custom:g}/{sub:g}{hint}")
        return self._switch_mode(custom)

    def _switch_mode(self, custom: int):
        result = self._result(self.vehicle.set_mode(int(custom)))
        if result == mavlink.MAV_RESULT_ACCEPTED:
            self._intended_mode = int(custom)
        return result, []

    def _cmd_set_mode(self, cmd: Command, now: float):
        sub = cmd.params[2] if math.isfinite(cmd.params[2]) else 0.0
        return self._try_set_mode(cmd.p1, cmd.p2, sub)

    def _cmd_set_standard_mode(self, cmd: Command, now: float):
        info = modes.MODE_BY_STANDARD.get(int(cmd.p1)) if math.isfinite(cmd.p1) else None
        if info is None:
            return self._deny(f"SET_STANDARD_MODE: no mode for standard mode {cmd.p1:g}")
        return self._switch_mode(int(info.mode))

    def _takeoff_height(self, cmd: Command, value: float) -> float:
        """NAV_TAKEOFF's altitude as height above home.

        COMMAND_INT: by its frame. COMMAND_LONG: AMSL (QGroundControl, the spec) when above home's
        altitude, else already a height above home (MAVSDK sends its relative take-off altitude to a
        non-PX4 autopilot); an AMSL altitude below home would be under the ground anyway.
        """
        if not math.isfinite(value):
            return math.nan
        home_alt = self._snapshot().home.alt_m
        if cmd.is_int:
            relative = cmd.frame in (mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
        else:
            relative = float(value) <= home_alt
        return float(value) if relative else float(value) - home_alt

    def _command_lat_lon(self, cmd: Command) -> tuple[float, float]:
        p5, p6 = cmd.params[4], cmd.params[5]
        if cmd.is_int:
            return (math.nan if p5 in (INT32_MAX, 0) else p5 / 1e7), (math.nan if p6 in (INT32_MAX, 0) else p6 / 1e7)
        return float(p5), float(p6)

    def _cmd_takeoff(self, cmd: Command, now: float):
        alt = self._takeoff_height(cmd, cmd.params[6])
        if math.isinf(alt):
            return self._deny("TAKEOFF: altitude out of range")
        return self._result(self.vehicle.takeoff(alt)), []

    def _cmd_land(self, cmd: Command, now: float):
        lat, lon = self._command_lat_lon(cmd)
        if (math.isfinite(lat) and not -90 <= lat <= 90) or (math.isfinite(lon) and not -180 <= lon <= 180):
            return self._deny("LAND: position out of range")
        return self._result(self.vehicle.land(lat, lon)), []

    def _cmd_pause_continue(self, cmd: Command, now: float):
        if cmd.p1 not in (0.0, 1.0):
            return self._deny(f"PAUSE_CONTINUE: param1 {cmd.p1:g} not 0/1")
        return self._result(self.vehicle.pause_continue(cmd.p1 == 1.0)), []

    def _set_mode_msg(self, msg) -> list:
        if getattr(msg, "target_system", 0) not in (0, self.sysid):
            return []
        try:
            result, extra = self._try_set_mode(float(msg.base_mode), float(msg.custom_mode), 0.0)
        except Exception:
            self.stats["vehicle_errors"] += 1
            return [self._one_statustext(mavlink.MAV_SEVERITY_ERROR, "SET_MODE failed")]
        return extra

    def _cmd_mission_start(self, cmd: Command, now: float):
        n = len(self.mission.items)
        if n == 0:
            return self._deny("MISSION_START: no mission")
        first = int(cmd.p1) if math.isfinite(cmd.p1) else 0
        last = int(cmd.p2) if math.isfinite(cmd.p2) else 0
        if not 0 <= first < n:
            return self._deny(f"MISSION_START: no item {first}")
        if last <= 0 or last < first or last >= n:
            last = n - 1
        return self._result(self.vehicle.start_mission(first, last)), []

    def _cmd_rtl(self, cmd: Command, now: float):
        return self._result(self.vehicle.return_to_launch()), []

    def _cmd_hold(self, cmd: Command, now: float):
        return self._result(self.vehicle.hold()), []

    def _cmd_reposition(self, cmd: Command, now: float):
        t = self._snapshot()
        p5, p6, p7 = cmd.params[4], cmd.params[5], cmd.params[6]
        if cmd.is_int:
            if cmd.frame in (mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT):
                rel = False
            elif cmd.frame in (mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                               mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
                rel = True
            else:
                return self._deny(f"REPOSITION: frame {cmd.frame} unsupported")
            lat = math.nan if p5 == INT32_MAX else p5 / 1e7
            lon = math.nan if p6 == INT32_MAX else p6 / 1e7
        else:
            rel = False
            lat, lon = float(p5), float(p6)
        alt = float(p7)
        if rel and math.isfinite(alt):
            alt += t.home.alt_m
        if (math.isfinite(lat) and not -90 <= lat <= 90) or \
                (math.isfinite(lon) and not -180 <= lon <= 180) or math.isinf(alt):
            return self._deny("REPOSITION: position out of range")
        speed = float(cmd.p1) if math.isfinite(cmd.p1) and cmd.p1 > 0 else math.nan
        return self._result(self.vehicle.reposition(lat, lon, alt, speed)), []

    def _cmd_set_mission_current(self, cmd: Command, now: float):
        seq = cmd.p1
        if math.isfinite(seq) and int(seq) >= 0:
            ok, why = self.mission.request_set_current(int(seq))
            if not ok:
                return self._deny(why, mavlink.MAV_RESULT_FAILED)
        elif not self.mission.items:
            return self._deny("SET_MISSION_CURRENT: no mission", mavlink.MAV_RESULT_FAILED)
        if cmd.p2 == 1.0:
            self.mission.set_complete(False)
        self.mission.announce_current()   # MISSION_CURRENT whether or not it changed
        return mavlink.MAV_RESULT_ACCEPTED, []

    def _cmd_set_interval(self, cmd: Command, now: float):
        msg_id, interval_us = cmd.p1, cmd.p2
        name = _NAME_BY_ID.get(int(msg_id)) if math.isfinite(msg_id) else None
        if name is None:
            return self._deny(f"SET_MESSAGE_INTERVAL: cannot stream {msg_id:g}")
        if name == "HEARTBEAT":
            return self._deny("SET_MESSAGE_INTERVAL: HEARTBEAT is fixed at 1 Hz")
        s = self._streams[name]
        if interval_us == -1:
            s.interval_s = None
        elif interval_us == 0:
            s.interval_s = s.default_s
        elif math.isfinite(interval_us) and interval_us > 0:
            s.interval_s = max(interval_us * 1e-6, MIN_INTERVAL_S)
        else:
            return self._deny(f"SET_MESSAGE_INTERVAL: bad interval {interval_us:g}")
        if s.interval_s is not None:
            s.next_due = now           # first message at once, then at the new rate
        return mavlink.MAV_RESULT_ACCEPTED, []

    def _interval_msg(self, msg_id: int):
        name = _NAME_BY_ID.get(msg_id)
        if name is None:
            us = 0
        else:
            iv = self._streams[name].interval_s
            us = -1 if iv is None else int(round(iv * 1e6))
        return mavlink.MAVLink_message_interval_message(msg_id & 0xFFFF, us)

    def _cmd_get_interval(self, cmd: Command, now: float):
        if not math.isfinite(cmd.p1) or not 0 <= cmd.p1 < 2**24:
            return self._deny("GET_MESSAGE_INTERVAL: bad message id")
        return mavlink.MAV_RESULT_ACCEPTED, [self._interval_msg(int(cmd.p1))]

    def _cmd_request_message(self, cmd: Command, now: float):
        if not math.isfinite(cmd.p1) or cmd.p1 < 0:
            return mavlink.MAV_RESULT_UNSUPPORTED, []
        msg_id = int(cmd.p1)
        p2 = cmd.p2 if math.isfinite(cmd.p2) else 0.0
        if msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return mavlink.MAV_RESULT_ACCEPTED, [self.autopilot_version_msg()]
        if msg_id == MAVLink_protocol_version_message.id:
            return mavlink.MAV_RESULT_ACCEPTED, [self.protocol_version_msg()]
        if msg_id == mavlink.MAVLINK_MSG_ID_AVAILABLE_MODES:
            index = int(p2)
            if index == 0:
                return mavlink.MAV_RESULT_ACCEPTED, self.available_modes_msgs()
            if 1 <= index <= len(modes.MODES):
                return mavlink.MAV_RESULT_ACCEPTED, [self.available_modes_msgs()[index - 1]]
            return self._deny(f"AVAILABLE_MODES: no mode index {index}")
        if msg_id == mavlink.MAVLINK_MSG_ID_MESSAGE_INTERVAL:
            return mavlink.MAV_RESULT_ACCEPTED, [self._interval_msg(int(p2))]
        name = _NAME_BY_ID.get(msg_id)
        if name is None:
            return mavlink.MAV_RESULT_UNSUPPORTED, []
        msgs = self._build(name, self._snapshot())
        if not msgs:
            return self._deny(f"{name} not available", mavlink.MAV_RESULT_FAILED)
        return mavlink.MAV_RESULT_ACCEPTED, msgs

    def _cmd_capabilities(self, cmd: Command, now: float):
        return mavlink.MAV_RESULT_ACCEPTED, [self.autopilot_version_msg()]

    def _cmd_protocol_version(self, cmd: Command, now: float):
        return mavlink.MAV_RESULT_ACCEPTED, [self.protocol_version_msg()]

    def _cmd_home(self, cmd: Command, now: float):
        return mavlink.MAV_RESULT_ACCEPTED, self._build("HOME_POSITION", self._snapshot())

    _COMMANDS: dict[int, Callable] = {
        mavlink.MAV_CMD_COMPONENT_ARM_DISARM: _cmd_arm,
        mavlink.MAV_CMD_DO_SET_MODE: _cmd_set_mode,
        mavlink.MAV_CMD_DO_SET_STANDARD_MODE: _cmd_set_standard_mode,
        mavlink.MAV_CMD_NAV_TAKEOFF: _cmd_takeoff,
        mavlink.MAV_CMD_NAV_LAND: _cmd_land,
        mavlink.MAV_CMD_DO_PAUSE_CONTINUE: _cmd_pause_continue,
        mavlink.MAV_CMD_MISSION_START: _cmd_mission_start,
        mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: _cmd_rtl,
        mavlink.MAV_CMD_NAV_LOITER_UNLIM: _cmd_hold,
        mavlink.MAV_CMD_DO_REPOSITION: _cmd_reposition,
        mavlink.MAV_CMD_DO_SET_MISSION_CURRENT: _cmd_set_mission_current,
        mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: _cmd_set_interval,
        mavlink.MAV_CMD_GET_MESSAGE_INTERVAL: _cmd_get_interval,
        mavlink.MAV_CMD_REQUEST_MESSAGE: _cmd_request_message,
        mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _cmd_capabilities,
        mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION: _cmd_protocol_version,
        mavlink.MAV_CMD_GET_HOME_POSITION: _cmd_home,
    }

    # --- identity messages ----------------------------------------------------------------

    def autopilot_version_msg(self):
        """AUTOPILOT_VERSION: capabilities and software version."""
        uid = (0x5449_4C54 << 32) | (self.sysid << 8) | self.compid   # "TILT", ids
        return mavlink.MAVLink_autopilot_version_message(
            CAPABILITIES, modes.flight_sw_version(), 0, 0, 0,
            [0] * 8, [0] * 8, [0] * 8, 0, 0, uid, [0] * 18)

    @staticmethod
    def protocol_version_msg():
        """PROTOCOL_VERSION: MAVLink 2 only (version = min = max = 200)."""
        return MAVLink_protocol_version_message(200, 200, 200, [0] * 8, [0] * 8)

    @staticmethod
    def available_modes_msgs() -> list:
        """One AVAILABLE_MODES per entry of the mode table, indexed from 1."""
        n = len(modes.MODES)
        return [mavlink.MAVLink_available_modes_message(
            n, i + 1, m.standard_mode, int(m.mode), m.properties, m.name.encode("ascii"))
            for i, m in enumerate(modes.MODES)]

    def _current_mode_msg(self, mode: int):
        return mavlink.MAVLink_current_mode_message(
            modes.standard_mode(mode), mode & 0xFFFFFFFF, (self._intended_mode or mode) & 0xFFFFFFFF)

    # --- telemetry ------------------------------------------------------------------------

    def _snapshot(self) -> Telemetry:
        if not self._snapshot_ok:
            try:
                t = self.vehicle.telemetry()
                if isinstance(t, Telemetry):
                    self._telemetry = t
            except Exception:
                self.stats["vehicle_errors"] += 1
            self._snapshot_ok = True
        return self._telemetry

    def _mode(self) -> int:
        try:
            return int(self.vehicle.get_mode()) & 0xFFFFFFFF
        except Exception:
            self.stats["vehicle_errors"] += 1
            return self._last_mode or 0

    def _periodic(self, now: float) -> list:
        """What is due at ``now``: service replies, change notices, then the streams.

        Home and arming changes are looked for in the vehicle's snapshot whenever
        one is taken anyway (a stream is due, a message was handled, the mode
        changed) and otherwise every ``CHANGE_POLL_S``: the snapshot is the costly
        part of an update, and the lockstep loop updates every ``SERVICES_PERIOD_S``.
        """
        out: list = []
        out.extend(self.param_service.update(now))
        out.extend(self.mission.update(now))
        mode = self._mode()
        look = self._handled or now >= self._change_poll_due or mode != self._last_mode \
            or any(s.interval_s is not None and now >= s.next_due for s in self._streams.values())
        if mode != self._last_mode:
            if self._last_mode is not None:
                out.append(self._current_mode_msg(mode))
            self._last_mode = mode
        t = None
        if look:
            self._change_poll_due = now + CHANGE_POLL_S
            home = self._snapshot().home
            if home != self._last_home:             # HOME_POSITION on change (the stream sends the first)
                if self._last_home is not None:
                    out.extend(self._build("HOME_POSITION", self._snapshot(), mode))
                self._last_home = home
        if self.mission.take_current_changed():
            t = self._snapshot()
            out.append(self.mission.mission_current_msg(t.mode == modes.FlightMode.MISSION))
        state = (mode, self._snapshot().armed) if look else self._last_state
        if state != self._last_state:          # HEARTBEAT at once on a mode or arming change, then at 1 Hz
            if self._last_state is not None:
                self._streams["HEARTBEAT"].next_due = now
            self._last_state = state
        for s in self._streams.values():
            if s.interval_s is None or now < s.next_due:
                continue
            s.next_due = s.next_due + s.interval_s if now - s.next_due < s.interval_s \
                else now + s.interval_s
            if t is None:
                t = self._snapshot()
            try:
                out.extend(self._build(s.name, t, mode))
            except Exception:
                self.stats["handler_errors"] += 1
        return out

    def _build(self, name: str, t: Telemetry, mode: int | None = None) -> list:
        """Messages of stream ``name`` from snapshot ``t`` (empty if not available)."""
        encoder = self._ENCODERS.get(name)
        if encoder is None:
            return []
        return encoder(self, t, self._mode() if mode is None else mode)

    # One encoder per stream: (services, telemetry, custom mode) -> messages.

    def _heartbeat(self, t: Telemetry, mode: int) -> list:
        return [mavlink.MAVLink_heartbeat_message(
            modes.MAV_TYPE, modes.MAV_AUTOPILOT, modes.base_mode(t.mode, t.armed),
            mode, modes.system_status(t.armed, t.failsafe), 3)]

    def _current_mode(self, t: Telemetry, mode: int) -> list:
        return [self._current_mode_msg(mode)]

    def _available_modes_monitor(self, t: Telemetry, mode: int) -> list:
        return [mavlink.MAVLink_available_modes_monitor_message(self._modes_seq)]

    def _mission_current(self, t: Telemetry, mode: int) -> list:
        return [self.mission.mission_current_msg(t.mode == modes.FlightMode.MISSION)]

    def _sys_status(self, t: Telemetry, mode: int) -> list:
        errors = min(self.link.stats.rx_errors, 65535) if self.link is not None else 0
        current = -1 if not math.isfinite(t.battery_current_a) else \
            max(-1, min(32767, int(round(t.battery_current_a * 100))))
        return [mavlink.MAVLink_sys_status_message(
            t.sensors_present & 0xFFFFFFFF, t.sensors_enabled & 0xFFFFFFFF,
            t.sensors_health & 0xFFFFFFFF, max(0, min(1000, int(t.load_pct * 10))),
            _u16(t.battery_voltage_v * 1000.0), current,
            max(-1, min(100, int(t.battery_remaining_pct))), 0, errors, 0, 0, 0, 0, 0, 0, 0)]

    def _extended_sys_state(self, t: Telemetry, mode: int) -> list:
        return [mavlink.MAVLink_extended_sys_state_message(
            modes.VTOL_STATE, int(t.landed_state))]

    def _attitude(self, t: Telemetry, mode: int) -> list:
        roll, pitch, yaw = frames.euler_enu_to_ned(*t.euler)
        p, q, r = frames.body_rates_flu_to_frd(*t.rates_flu)
        return [mavlink.MAVLink_attitude_message(_ms(t.time_boot_s), roll, pitch, yaw, p, q, r)]

    def _local_position_ned(self, t: Telemetry, mode: int) -> list:
        pos_ned = frames.enu_to_ned(t.p_enu)
        vel_ned = frames.enu_to_ned(t.v_enu)
        return [mavlink.MAVLink_local_position_ned_message(
            _ms(t.time_boot_s), *(float(x) for x in pos_ned), *(float(v) for v in vel_ned))]

    def _vfr_hud(self, t: Telemetry, mode: int) -> list:
        _, _, alt = enu_to_geodetic(*t.p_enu, home=t.home)
        gs = math.hypot(t.v_enu[0], t.v_enu[1])
        return [mavlink.MAVLink_vfr_hud_message(
            float(t.airspeed_m_s), gs, int(_heading_deg(t)) % 360,
            max(0, min(100, int(round(t.throttle_pct)))), float(alt), float(t.v_enu[2]))]

    def _global_position_int(self, t: Telemetry, mode: int) -> list:
        lat, lon, alt = enu_to_geodetic(*t.p_enu, home=t.home)
        cm = [max(-32768, min(32767, int(round(v * 100)))) for v in frames.enu_to_ned(t.v_enu)]
        return [mavlink.MAVLink_global_position_int_message(
            _ms(t.time_boot_s), deg_to_e7(lat), deg_to_e7(lon), m_to_mm(alt),
            m_to_mm(alt - t.home.alt_m), cm[0], cm[1], cm[2],
            int(round(_heading_deg(t) * 100)) % 36000)]

    def _home_position(self, t: Telemetry, mode: int) -> list:
        h = t.home
        return [mavlink.MAVLink_home_position_message(
            deg_to_e7(h.lat_deg), deg_to_e7(h.lon_deg), m_to_mm(h.alt_m),
            0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(t.time_boot_s * 1e6))]

    def _gps_raw_int(self, t: Telemetry, mode: int) -> list:
        return [self._enc.gps_raw_int_encode(**dict(t.gps_raw))] if t.gps_raw else []

    def _servo_output_raw(self, t: Telemetry, mode: int) -> list:
        pwm = [max(0, min(65535, int(v))) for v in list(t.servo_pwm_us)[:16]]
        pwm += [0] * (16 - len(pwm))
        return [mavlink.MAVLink_servo_output_raw_message(int(t.time_boot_s * 1e6) & 0xFFFFFFFF, 0, *pwm)]

    def _named_value_float(self, t: Telemetry, mode: int) -> list:
        return [mavlink.MAVLink_named_value_float_message(
            _ms(t.time_boot_s), str(k).encode("ascii", errors="replace")[:10], float(v))
            for k, v in t.named_values.items()]

    _ENCODERS: dict[str, Callable] = {
        "HEARTBEAT": _heartbeat,
        "CURRENT_MODE": _current_mode,
        "AVAILABLE_MODES_MONITOR": _available_modes_monitor,
        "MISSION_CURRENT": _mission_current,
        "SYS_STATUS": _sys_status,
        "EXTENDED_SYS_STATE": _extended_sys_state,
        "ATTITUDE": _attitude,
        "LOCAL_POSITION_NED": _local_position_ned,
        "VFR_HUD": _vfr_hud,
        "GLOBAL_POSITION_INT": _global_position_int,
        "HOME_POSITION": _home_position,
        "GPS_RAW_INT": _gps_raw_int,
        "SERVO_OUTPUT_RAW": _servo_output_raw,
        "NAMED_VALUE_FLOAT": _named_value_float,
    }

    # --- helpers ----------------------------------------------------------------------------

    def _statustext_chunks(self, severity: int, text: str) -> list:
        """STATUSTEXT message(s) for ``text``, chunked (with a fresh chunk id) if over 50 characters."""
        chunk = 0
        if len(text.encode("ascii", errors="replace")) > STATUSTEXT_LEN:
            self._chunk_id = self._chunk_id % 65535 + 1
            chunk = self._chunk_id
        return statustext_msgs(severity, text, chunk)

    @staticmethod
    def _one_statustext(severity: int, text: str):
        return mavlink.MAVLink_statustext_message(
            severity, text.encode("ascii", errors="replace")[:STATUSTEXT_LEN], 0, 0)

    def _mission_committed(self, items: tuple) -> None:
        try:
            self.vehicle.set_mission(items)
        except Exception:
            self.stats["vehicle_errors"] += 1

    def _vehicle_set_current(self, seq: int) -> bool:
        try:
            return self._result(self.vehicle.set_mission_current(seq)) == mavlink.MAV_RESULT_ACCEPTED
        except Exception:
            self.stats["vehicle_errors"] += 1
            return False

"""MAVLink mission protocol, autopilot side, for ``MAV_MISSION_TYPE_MISSION``.

A pure state machine: :meth:`MissionService.handle` takes one received message
and the time, :meth:`MissionService.update` takes the time; both return the
messages to send. No sockets, no clocks of its own.

Upload (GCS -> vehicle)
    MISSION_COUNT starts a transaction; the vehicle asks for every item in
    order with MISSION_REQUEST_INT (MISSION_REQUEST if the GCS answers with the
    legacy float MISSION_ITEM) and closes with MISSION_ACK. Items are checked
    with :func:`mavlink_contract.mission.mission_result`; the first bad item
    ends the upload with its MAV_MISSION_RESULT. The new mission is built in a
    separate buffer and replaces the active one only when every item has been
    accepted, so a failed, cancelled or timed-out upload leaves the previous
    mission intact. A missing item is re-requested after ``retry_timeout_s``
    (0.25 s) up to ``max_retries`` (5) times, then the upload fails with
    MAV_MISSION_OPERATION_CANCELLED. An item with a later sequence number than
    expected is dropped and the expected one re-requested at once; a repeat of
    the previous item (the GCS did not get our request) triggers the same. A new
    MISSION_COUNT from the same partner restarts the upload; one from another
    partner while an upload is running is answered MAV_MISSION_DENIED. More than
    ``max_items`` items: MAV_MISSION_NO_SPACE. A count of 0 clears the mission.

Download (vehicle -> GCS)
    MISSION_REQUEST_LIST is answered with MISSION_COUNT, each
    MISSION_REQUEST_INT / MISSION_REQUEST with the item (the GCS drives the
    retries); the GCS's final MISSION_ACK needs no answer. Items go back exactly
    as uploaded (``current`` included); the current item is reported by
    MISSION_CURRENT. A sequence number
    beyond the mission gets MISSION_ACK MAV_MISSION_INVALID_SEQUENCE.

Fence and rally
    Not supported and not advertised. Downloads get MISSION_COUNT 0 and uploads
    MISSION_ACK MAV_MISSION_UNSUPPORTED, with the same ``mission_type``.

Also: MISSION_CLEAR_ALL, MISSION_SET_CURRENT, MISSION_CURRENT (periodic and on
change) and MISSION_ITEM_REACHED (:meth:`MissionService.item_reached`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from pymavlink.dialects.v20 import all as mavlink

from mavlink_contract.mission import MissionItem, mission_result, result_name

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
FENCE = mavlink.MAV_MISSION_TYPE_FENCE
RALLY = mavlink.MAV_MISSION_TYPE_RALLY
ALL = mavlink.MAV_MISSION_TYPE_ALL
UINT16_MAX = 65535

DEFAULT_MAX_ITEMS = 500
DEFAULT_RETRY_TIMEOUT_S = 0.25
DEFAULT_MAX_RETRIES = 5
# How long after a completed upload a repeat of its last item is re-acknowledged.
_REACK_WINDOW_S = 5.0


@dataclass
class _Upload:
    partner: tuple[int, int]            # (sysid, compid) of the GCS
    count: int
    items: list = field(default_factory=list)
    last_request: float = 0.0
    retries: int = 0
    use_int: bool = True                # False once the GCS sent a legacy MISSION_ITEM

    @property
    def expected(self) -> int:
        return len(self.items)


class MissionService:
    """Mission storage and the mission micro-service.

    Parameters
    ----------
    sysid, compid : int
        This component (messages addressed elsewhere are ignored).
    statustext : callable
        ``statustext(severity, text) -> message`` for events.
    on_mission : callable, optional
        ``on_mission(items)`` after a new mission is committed (or cleared).
    on_set_current : callable, optional
        ``on_set_current(seq) -> bool`` when a GCS sets the current item; a
        false result refuses the change.
    max_items, retry_timeout_s, max_retries
        Limits of the upload (see the module docstring).
    """

    def __init__(self, sysid: int, compid: int, statustext: Callable[[int, str], object],
                 on_mission: Callable[[tuple], None] | None = None,
                 on_set_current: Callable[[int], bool] | None = None,
                 max_items: int = DEFAULT_MAX_ITEMS,
                 retry_timeout_s: float = DEFAULT_RETRY_TIMEOUT_S,
                 max_retries: int = DEFAULT_MAX_RETRIES):
        self.sysid = sysid
        self.compid = compid
        self.max_items = int(max_items)
        self.retry_timeout_s = float(retry_timeout_s)
        self.max_retries = int(max_retries)
        self._statustext = statustext
        self._on_mission = on_mission
        self._on_set_current = on_set_current
        self.items: tuple[MissionItem, ...] = ()
        self.current = 0
        self.complete = False
        self._upload: _Upload | None = None
        self._last_done: tuple[tuple[int, int], int, float] | None = None
        self._current_dirty = False
        self.stats = {"uploads_ok": 0, "uploads_failed": 0, "retries": 0,
                      "out_of_sequence": 0, "downloads": 0}

    # --- state -----------------------------------------------------------------------

    @property
    def uploading(self) -> bool:
        """True while an upload transaction is open."""
        return self._upload is not None

    def set_current(self, seq: int) -> bool:
        """Set the current item (called by the autopilot as it progresses).

        Returns False (and changes nothing) if ``seq`` is outside the mission.
        """
        if not 0 <= seq < len(self.items):
            return False
        if seq != self.current:
            self.current = seq
            self.complete = False
            self._current_dirty = True
        return True

    def set_complete(self, complete: bool = True) -> None:
        """Mark the mission as finished (MISSION_CURRENT mission_state COMPLETE)."""
        if complete != self.complete:
            self.complete = complete
            self._current_dirty = True

    def item_reached(self, seq: int) -> list:
        """MISSION_ITEM_REACHED for ``seq`` (the autopilot calls this)."""
        return [mavlink.MAVLink_mission_item_reached_message(int(seq) & 0xFFFF)]

    def mission_current_msg(self, active: bool) -> object:
        """MISSION_CURRENT for the current state (``active``: flying the mission)."""
        if not self.items:
            state, total = mavlink.MISSION_STATE_NO_MISSION, UINT16_MAX
        else:
            total = len(self.items)
            if self.complete:
                state = mavlink.MISSION_STATE_COMPLETE
            elif active:
                state = mavlink.MISSION_STATE_ACTIVE
            elif self.current > 0:
                state = mavlink.MISSION_STATE_PAUSED
            else:
                state = mavlink.MISSION_STATE_NOT_STARTED
        mode = 1 if active else 2 if self.items and self.current > 0 else 0
        return mavlink.MAVLink_mission_current_message(self.current, total, state, mode)

    def announce_current(self) -> None:
        """Have MISSION_CURRENT sent at the next step even if nothing changed."""
        self._current_dirty = True

    def take_current_changed(self) -> bool:
        """True once after the current item or completion changed (MISSION_CURRENT due)."""
        dirty, self._current_dirty = self._current_dirty, False
        return dirty

    # --- messages ----------------------------------------------------------------------

    def _for_us(self, msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.sysid) and tc in (0, self.compid)

    @staticmethod
    def _src(msg) -> tuple[int, int]:
        return msg.get_srcSystem(), msg.get_srcComponent()

    def _ack(self, partner, result: int, mission_type: int = MISSION):
        return mavlink.MAVLink_mission_ack_message(partner[0], partner[1], result, mission_type)

    def _request(self, up: _Upload):
        seq = up.expected
        if up.use_int:
            return mavlink.MAVLink_mission_request_int_message(
                up.partner[0], up.partner[1], seq, MISSION)
        return mavlink.MAVLink_mission_request_message(up.partner[0], up.partner[1], seq, MISSION)

    def handle(self, msg, now: float) -> list:
        """Process one received message; return the messages to send."""
        kind = msg.get_type()
        handler = self._HANDLERS.get(kind)
        if handler is None or not self._for_us(msg):
            return []
        return handler(self, msg, now)

    def update(self, now: float) -> list:
        """Retries and time-outs of an open upload."""
        up = self._upload
        if up is None or now - up.last_request < self.retry_timeout_s:
            return []
        if up.retries >= self.max_retries:
            return self._fail(mavlink.MAV_MISSION_OPERATION_CANCELLED,
                              f"mission upload timed out at item {up.expected}")
        up.retries += 1
        up.last_request = now
        self.stats["retries"] += 1
        return [self._request(up)]

    # --- upload --------------------------------------------------------------------------

    def _fail(self, result: int, why: str) -> list:
        up = self._upload
        self._upload = None
        self.stats["uploads_failed"] += 1
        return [self._ack(up.partner, result),
                self._statustext(mavlink.MAV_SEVERITY_WARNING, why)]

    def _on_count(self, msg, now: float) -> list:
        partner = self._src(msg)
        mtype = getattr(msg, "mission_type", MISSION)
        if mtype != MISSION:
            return [self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, mtype)]
        up = self._upload
        if up is not None and up.partner != partner:
            return [self._ack(partner, mavlink.MAV_MISSION_DENIED)]
        count = int(msg.count)
        if count > self.max_items:
            self._upload = None
            return [self._ack(partner, mavlink.MAV_MISSION_NO_SPACE),
                    self._statustext(mavlink.MAV_SEVERITY_WARNING,
                                     f"mission of {count} items: limit is {self.max_items}")]
        if count == 0:
            self._upload = None
            self._commit(())
            self._last_done = (partner, -1, now)
            return [self._ack(partner, mavlink.MAV_MISSION_ACCEPTED)]
        # New upload, or a restart if the same GCS re-sends MISSION_COUNT.
        self._upload = _Upload(partner, count, last_request=now)
        return [self._request(self._upload)]

    def _on_item(self, msg, now: float) -> list:
        partner = self._src(msg)
        mtype = getattr(msg, "mission_type", MISSION)
        up = self._upload
        if up is None or up.partner != partner:
            # Our final ACK may have been lost: the GCS repeats its last item.
            done = self._last_done
            if (done is not None and done[0] == partner and msg.seq == done[1]
                    and now - done[2] < _REACK_WINDOW_S and mtype == MISSION):
                return [self._ack(partner, mavlink.MAV_MISSION_ACCEPTED)]
            return []
        if mtype != MISSION:
            return self._fail(mavlink.MAV_MISSION_INVALID,
                              f"item of mission_type {mtype} in a mission upload")
        seq = int(msg.seq)
        if msg.get_type() == "MISSION_ITEM":
            up.use_int = False
        if seq != up.expected:
            if seq > up.expected or seq == up.expected - 1:
                # Out of sequence, or the GCS missed our request: ask again now.
                self.stats["out_of_sequence"] += 1
                up.last_request = now
                return [self._request(up)]
            return []                       # older duplicate: ignore
        try:
            item = MissionItem.from_msg(msg)
        except (TypeError, ValueError, OverflowError):
            return self._fail(mavlink.MAV_MISSION_ERROR, f"mission item {seq} undecodable")
        result = mission_result(item)
        if result != mavlink.MAV_MISSION_ACCEPTED:
            name = result_name(result).removeprefix("MAV_MISSION_")
            return self._fail(result, f"mission item {seq} rejected: {name}")
        up.items.append(item)
        up.retries = 0
        up.last_request = now
        if up.expected < up.count:
            return [self._request(up)]
        self._upload = None
        self._commit(tuple(up.items))
        self._last_done = (partner, up.count - 1, now)
        self.stats["uploads_ok"] += 1
        return [self._ack(partner, mavlink.MAV_MISSION_ACCEPTED),
                self._statustext(mavlink.MAV_SEVERITY_INFO,
                                 f"mission of {up.count} items accepted")]

    def _commit(self, items: tuple) -> None:
        self.items = items
        start = next((i for i, it in enumerate(items) if it.current), 0)
        self.current = start
        self.complete = False
        self._current_dirty = True
        if self._on_mission is not None:
            self._on_mission(items)

    # --- download -------------------------------------------------------------------------

    def _on_request_list(self, msg, now: float) -> list:
        partner = self._src(msg)
        mtype = getattr(msg, "mission_type", MISSION)
        if mtype in (FENCE, RALLY):
            return [mavlink.MAVLink_mission_count_message(partner[0], partner[1], 0, mtype)]
        if mtype != MISSION:
            return [self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, mtype)]
        self.stats["downloads"] += 1
        return [mavlink.MAVLink_mission_count_message(partner[0], partner[1],
                                                      len(self.items), MISSION)]

    def _on_request(self, msg, now: float) -> list:
        partner = self._src(msg)
        mtype = getattr(msg, "mission_type", MISSION)
        if mtype != MISSION:
            return [self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, mtype)]
        seq = int(msg.seq)
        if not 0 <= seq < len(self.items):
            return [self._ack(partner, mavlink.MAV_MISSION_INVALID_SEQUENCE)]
        item = self.items[seq]
        if msg.get_type() == "MISSION_REQUEST_INT":
            return [mavlink.MAVLink_mission_item_int_message(
                partner[0], partner[1], item.seq, item.frame, item.command,
                item.current, item.autocontinue, item.param1, item.param2,
                item.param3, item.param4, item.x, item.y, item.z, MISSION)]
        x, y = (item.lat_deg, item.lon_deg) if item.positional else (float(item.x), float(item.y))
        return [mavlink.MAVLink_mission_item_message(
            partner[0], partner[1], item.seq, item.frame, item.command,
            item.current, item.autocontinue, item.param1, item.param2,
            item.param3, item.param4, x, y, item.z, MISSION)]

    def _on_ack(self, msg, now: float) -> list:
        # End of a download, or a GCS cancelling our upload request.
        up = self._upload
        if up is not None and up.partner == self._src(msg) \
                and getattr(msg, "mission_type", MISSION) == MISSION \
                and msg.type != mavlink.MAV_MISSION_ACCEPTED:
            self._upload = None
            self.stats["uploads_failed"] += 1
            return [self._statustext(mavlink.MAV_SEVERITY_INFO, "mission upload cancelled by GCS")]
        return []

    # --- other ----------------------------------------------------------------------------

    def _on_clear_all(self, msg, now: float) -> list:
        partner = self._src(msg)
        mtype = getattr(msg, "mission_type", MISSION)
        if mtype in (MISSION, ALL):
            if self._upload is not None and self._upload.partner == partner:
                self._upload = None
            self._commit(())
            return [self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, mtype)]
        if mtype in (FENCE, RALLY):
            return [self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, mtype)]  # nothing stored
        return [self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, mtype)]

    def request_set_current(self, seq: int) -> tuple[bool, str]:
        """A GCS asks for item ``seq`` to be current; return ``(ok, reason)``."""
        if not 0 <= seq < len(self.items):
            return False, f"no mission item {seq} (mission has {len(self.items)})"
        if self._on_set_current is not None and self._on_set_current(seq) is False:
            return False, f"vehicle refused mission item {seq}"
        self.current = seq
        self.complete = False
        self._current_dirty = True
        return True, ""

    def _on_set_current_msg(self, msg, now: float) -> list:
        ok, why = self.request_set_current(int(msg.seq))
        if ok:
            return []          # MISSION_CURRENT follows (take_current_changed)
        self._current_dirty = True
        return [self._statustext(mavlink.MAV_SEVERITY_WARNING, why)]

    _HANDLERS = {
        "MISSION_COUNT": _on_count,
        "MISSION_ITEM_INT": _on_item,
        "MISSION_ITEM": _on_item,
        "MISSION_REQUEST_LIST": _on_request_list,
        "MISSION_REQUEST_INT": _on_request,
        "MISSION_REQUEST": _on_request,
        "MISSION_ACK": _on_ack,
        "MISSION_CLEAR_ALL": _on_clear_all,
        "MISSION_SET_CURRENT": _on_set_current_msg,
    }

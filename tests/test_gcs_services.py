"""Ground-station services over real UDP on 127.0.0.1, plus socket-free unit tests.

The autopilot side (``GcsLink`` + ``GcsServices`` + a fake ``Vehicle``) runs in
a thread at 100 Hz; pymavlink ``mavutil`` connections play the ground
stations. Every wait is bounded by a deadline.
"""

from __future__ import annotations

import math
import os
import random
import select
import socket
import struct
import threading
import time

import pytest

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import all as mavlink  # noqa: E402

from autopilot.gcs import GcsLink, GcsServices, ParamRegistry, Telemetry  # noqa: E402
from autopilot.gcs.link import make_encoder  # noqa: E402
from autopilot.gcs.mission_service import MissionService  # noqa: E402
from autopilot.gcs.params import ParamService  # noqa: E402
from autopilot.gcs.services import statustext_msgs  # noqa: E402
from mavlink_contract import modes  # noqa: E402
from mavlink_contract.geodesy import Home  # noqa: E402
from mavlink_contract.mission import MissionItem, items_equal  # noqa: E402

GCS_SYS, GCS_COMP = 255, 190
HOME = Home()


# --- fixtures and helpers ---------------------------------------------------------------

def free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


class FakeVehicle:
    """Records what the services ask for; answers like a well-behaved autopilot."""

    def __init__(self):
        self.mode = int(modes.FlightMode.HOLD)
        self.armed = False
        self.mission: tuple = ()
        self.calls: list = []
        self.current = 0

    def get_mode(self):
        return self.mode

    def set_mode(self, custom_mode):
        self.calls.append(("set_mode", custom_mode))
        self.mode = custom_mode
        return True

    def arm(self, force):
        self.calls.append(("arm", force))
        self.armed = True
        return True

    def disarm(self, force):
        self.calls.append(("disarm", force))
        self.armed = False
        return True

    def takeoff(self, altitude_m):
        self.calls.append(("takeoff", altitude_m))
        self.mode = int(modes.FlightMode.TAKEOFF)
        return True

    def land(self, lat_deg, lon_deg):
        self.calls.append(("land", lat_deg, lon_deg))
        self.mode = int(modes.FlightMode.LAND)
        return True

    def pause_continue(self, resume):
        self.calls.append(("pause_continue", resume))
        self.mode = int(modes.FlightMode.MISSION if resume else modes.FlightMode.HOLD)
        return True

    def start_mission(self, first, last):
        self.calls.append(("start_mission", first, last))
        self.mode = int(modes.FlightMode.MISSION)
        return True

    def hold(self):
        self.calls.append(("hold",))
        self.mode = int(modes.FlightMode.HOLD)
        return True

    def return_to_launch(self):
        self.calls.append(("rtl",))
        self.mode = int(modes.FlightMode.RTL)
        return True

    def reposition(self, lat_deg, lon_deg, alt_m, ground_speed_m_s):
        self.calls.append(("reposition", lat_deg, lon_deg, alt_m, ground_speed_m_s))
        self.mode = int(modes.FlightMode.HOLD)
        return True

    def set_mission(self, items):
        self.mission = items

    def set_mission_current(self, seq):
        self.current = seq
        return True

    def telemetry(self):
        return Telemetry(
            time_boot_s=time.monotonic(), armed=self.armed, mode=self.mode,
            landed_state=int(modes.LandedState.IN_AIR),
            home=HOME, p_enu=(3.0, 4.0, 10.0), v_enu=(1.0, 0.5, -0.2),
            euler=(0.01, 0.02, 0.3), rates_flu=(0.1, 0.2, 0.3), airspeed_m_s=1.1,
            throttle_pct=47.0, battery_voltage_v=12.6, battery_current_a=8.0,
            battery_remaining_pct=80,
            gps_raw=dict(time_usec=1000, fix_type=4, lat=-198690000, lon=-439650000,
                         alt=810000, eph=65535, epv=65535, vel=112, cog=6343,
                         satellites_visible=12),
            servo_pwm_us=(1500, 1510, 1490, 1500),
            named_values={"gamma1": 0.01, "gamma2": -0.02, "est_vx": 1.0})


def make_params(log=None) -> ParamRegistry:
    reg = ParamRegistry()
    for i in range(23):
        reg.add(f"TEST_P{i:02d}", float(i), -100.0, 100.0, f"test parameter {i}")
    reg.add("NAV_SPEED", 2.0, 0.1, 8.0, "cruise speed m/s",
            setter=(lambda v: log.append(v)) if log is not None else None)
    reg.add("LONGEST_NAME_16C", 1.0, 0.0, 2.0, "a 16-character name")
    return reg


class Autopilot:
    """GcsLink + GcsServices + FakeVehicle stepped at 100 Hz in a thread."""

    def __init__(self, endpoints, **kw):
        self.vehicle = FakeVehicle()
        self.setter_log: list = []
        self.params = make_params(self.setter_log)
        self.link = GcsLink(endpoints)
        self.services = GcsServices(self.link, self.vehicle, self.params, **kw)
        self.max_step_s = 0.0
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        try:
            while not self._stop.is_set():
                t0 = time.monotonic()
                self.services.update(t0)
                dt = time.monotonic() - t0
                self.max_step_s = max(self.max_step_s, dt)
                time.sleep(max(0.0, 0.01 - dt))
        except BaseException as exc:  # reported by the test
            self.error = exc

    @property
    def alive(self) -> bool:
        return self._thread.is_alive() and self.error is None

    def close(self):
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.link.close()


def gcs_in(port):
    return mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=GCS_SYS,
                                      source_component=GCS_COMP, dialect="all")


@pytest.fixture
def rig():
    """One autopilot with udpout to a GCS and a udpin endpoint; yields (autopilot, gcs)."""
    gport, inport = free_port(), free_port()
    gcs = gcs_in(gport)
    ap = Autopilot([f"udpout:127.0.0.1:{gport}", f"udpin:127.0.0.1:{inport}"])
    ap.inport = inport
    try:
        assert wait_msg(gcs, "HEARTBEAT", 2.0) is not None
        yield ap, gcs
    finally:
        ap.close()
        gcs.close()


def wait_msg(conn, types, timeout, cond=lambda m: True):
    """First message of ``types`` satisfying ``cond`` within ``timeout`` s, else None."""
    deadline = time.monotonic() + timeout
    types = [types] if isinstance(types, str) else list(types)
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return None
        m = conn.recv_match(type=types, blocking=True, timeout=min(left, 0.05))
        if m is not None and cond(m):
            return m


def drain(conn, seconds=0.05):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if conn.recv_match(blocking=True, timeout=0.01) is None:
            pass


def command_long(conn, command, *params, target=(1, 1)):
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(target[0], target[1], command, 0, *p)


def ack_for(conn, command, timeout=1.0):
    return wait_msg(conn, "COMMAND_ACK", timeout, lambda m: m.command == command)


def wire(msg, src=(GCS_SYS, GCS_COMP)):
    """Round-trip a message through pack/parse so it has a real header (for unit tests)."""
    enc = make_encoder(*src)
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    (out,) = parser.parse_buffer(msg.pack(enc))
    return out


def mission_items(n=50):
    """``n`` supported items, as they look after a trip over the wire (float32 params)."""
    items = []
    for i in range(n):
        if i % 10 == 9:
            items.append(MissionItem.change_speed(i, 3.0 + i / 10))
        elif i == 0:
            items.append(MissionItem.takeoff(0, -19.869, -43.965, 10.0))
        else:
            items.append(MissionItem.waypoint(i, -19.869 + 1e-4 * i, -43.965 - 7e-5 * i,
                                              10.0 + 0.5 * i, hold=i % 3,
                                              accept_radius=1.0 + i % 4))
    enc = make_encoder(GCS_SYS, GCS_COMP)
    return [MissionItem.from_msg(wire(it.to_msg(enc, 1, 1))) for it in items]


# --- GCS-side mission transfers with retries (what QGroundControl does) ---------------------

def gcs_upload(conn, items, timeout=20.0, resend_s=0.15, mission_type=0):
    """Upload ``items``; return the MISSION_ACK type (None on time-out)."""
    def send_count():
        conn.mav.mission_count_send(1, 1, len(items), mission_type)

    send_count()
    last_sent, t_last = None, time.monotonic()
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"],
                            blocking=True, timeout=0.02)
        if m is None:
            if time.monotonic() - t_last > resend_s:
                if last_sent is None:
                    send_count()
                else:
                    conn.mav.send(items[last_sent].to_msg(conn.mav, 1, 1))
                t_last = time.monotonic()
            continue
        if m.target_system != GCS_SYS:
            continue
        if m.get_type() == "MISSION_ACK":
            if m.mission_type == mission_type:
                return m.type
            continue
        if 0 <= m.seq < len(items):
            conn.mav.send(items[m.seq].to_msg(conn.mav, 1, 1))
            last_sent, t_last = m.seq, time.monotonic()
    return None


def gcs_download(conn, timeout=20.0, resend_s=0.15, mission_type=0):
    """Download the mission; return the list of items (None on time-out)."""
    deadline = time.monotonic() + timeout

    def exchange(send, cond):
        send()
        t_last = time.monotonic()
        while time.monotonic() < deadline:
            m = conn.recv_match(type=["MISSION_COUNT", "MISSION_ITEM_INT"], blocking=True,
                                timeout=0.02)
            if m is not None and m.target_system == GCS_SYS and cond(m):
                return m
            if time.monotonic() - t_last > resend_s:
                send()
                t_last = time.monotonic()
        return None

    count = exchange(lambda: conn.mav.mission_request_list_send(1, 1, mission_type),
                     lambda m: m.get_type() == "MISSION_COUNT" and m.mission_type == mission_type)
    if count is None:
        return None
    items = []
    for seq in range(count.count):
        m = exchange(lambda: conn.mav.mission_request_int_send(1, 1, seq, mission_type),
                     lambda m: m.get_type() == "MISSION_ITEM_INT" and m.seq == seq)
        if m is None:
            return None
        items.append(MissionItem.from_msg(m))
    conn.mav.mission_ack_send(1, 1, mavlink.MAV_MISSION_ACCEPTED, mission_type)
    return items


class LossyRelay:
    """UDP relay autopilot <-> GCS dropping a seeded fraction of datagrams each way."""

    def __init__(self, gcs_port, drop=0.2, seed=7):
        self.rng = random.Random(seed)
        self.drop = drop
        self.a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)   # faces the autopilot
        self.a.bind(("127.0.0.1", 0))
        self.b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)   # faces the GCS
        self.b.bind(("127.0.0.1", 0))
        self.port = self.a.getsockname()[1]
        self.gcs = ("127.0.0.1", gcs_port)
        self.autopilot = None
        self.dropped = [0, 0]
        self.passed = [0, 0]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set():
            ready, _, _ = select.select([self.a, self.b], [], [], 0.05)
            for s in ready:
                try:
                    data, addr = s.recvfrom(65535)
                except OSError:
                    continue
                up = s is self.a
                if up:
                    self.autopilot = addr
                d = 0 if up else 1
                if self.rng.random() < self.drop:
                    self.dropped[d] += 1
                    continue
                self.passed[d] += 1
                try:
                    if up:
                        self.b.sendto(data, self.gcs)
                    elif self.autopilot is not None:
                        self.a.sendto(data, self.autopilot)
                except OSError:
                    pass

    def close(self):
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.a.close()
        self.b.close()


# --- tests over UDP ------------------------------------------------------------------------------

def test_qgc_connect_sequence_within_2s():
    gport = free_port()
    gcs = gcs_in(gport)
    t0 = time.monotonic()
    ap = Autopilot([f"udpout:127.0.0.1:{gport}"])
    try:
        hb = wait_msg(gcs, "HEARTBEAT", 2.0)
        assert hb is not None
        assert hb.type == mavlink.MAV_TYPE_VTOL_TILTROTOR
        assert hb.autopilot == mavlink.MAV_AUTOPILOT_GENERIC
        assert hb.custom_mode == modes.FlightMode.HOLD
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert hb.system_status == mavlink.MAV_STATE_STANDBY
        assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
        assert hb.get_msgbuf()[0] == 0xFD                                   # MAVLink 2
        gcs.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

        command_long(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        ack = ack_for(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        assert (ack.target_system, ack.target_component) == (GCS_SYS, GCS_COMP)
        av = wait_msg(gcs, "AUTOPILOT_VERSION", 1.0)
        for cap in ("MAVLINK2", "MISSION_INT", "COMMAND_INT", "PARAM_FLOAT"):
            assert av.capabilities & getattr(mavlink, "MAV_PROTOCOL_CAPABILITY_" + cap)
        assert not av.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
        assert av.flight_sw_version == modes.flight_sw_version() and av.flight_sw_version >> 8
        assert av.uid != 0

        command_long(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE, 300)
        assert ack_for(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE).result == mavlink.MAV_RESULT_ACCEPTED
        pv = wait_msg(gcs, "PROTOCOL_VERSION", 1.0)
        assert pv is not None and pv.version == 200 and pv.max_version == 200

        command_long(gcs, mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION, 1)
        assert ack_for(gcs, mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION).result == \
            mavlink.MAV_RESULT_ACCEPTED
        assert wait_msg(gcs, "PROTOCOL_VERSION", 1.0) is not None
        command_long(gcs, mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
        assert ack_for(gcs, mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES).result == \
            mavlink.MAV_RESULT_ACCEPTED
        assert wait_msg(gcs, "AUTOPILOT_VERSION", 1.0) is not None

        command_long(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AVAILABLE_MODES, 0)
        assert ack_for(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE).result == mavlink.MAV_RESULT_ACCEPTED
        got = {}
        while len(got) < len(modes.MODES):
            m = wait_msg(gcs, "AVAILABLE_MODES", 1.0)
            assert m is not None
            got[m.mode_index] = m
        assert sorted(got) == [1, 2, 3, 4, 5, 6, 7]
        assert {m.number_modes for m in got.values()} == {7}
        assert {m.custom_mode: (m.mode_name, m.standard_mode) for m in got.values()} == {
            0x01040000: ("STANDBY", 0), 0x02040000: ("TAKEOFF", mavlink.MAV_STANDARD_MODE_TAKEOFF),
            0x03040000: ("HOLD", mavlink.MAV_STANDARD_MODE_POSITION_HOLD),
            0x04040000: ("MISSION", mavlink.MAV_STANDARD_MODE_MISSION),
            0x05040000: ("RTL", mavlink.MAV_STANDARD_MODE_SAFE_RECOVERY),
            0x06040000: ("LAND", mavlink.MAV_STANDARD_MODE_LAND), 0x00060000: ("OFFBOARD", 0)}
        assert got[7].properties == mavlink.MAV_MODE_PROPERTY_NOT_USER_SELECTABLE

        command_long(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_CURRENT_MODE)
        assert ack_for(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE).result == mavlink.MAV_RESULT_ACCEPTED
        cm = wait_msg(gcs, "CURRENT_MODE", 1.0)
        assert cm.custom_mode == modes.FlightMode.HOLD and cm.standard_mode == mavlink.MAV_STANDARD_MODE_POSITION_HOLD

        command_long(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE, 397)   # COMPONENT_METADATA
        assert ack_for(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE).result == mavlink.MAV_RESULT_UNSUPPORTED
        command_long(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE, 395)   # COMPONENT_INFORMATION
        assert ack_for(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE).result == mavlink.MAV_RESULT_UNSUPPORTED
        assert time.monotonic() - t0 < 2.0
        assert ap.services.gcs_connected(time.monotonic())
        command_long(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION)
        assert ack_for(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE).result == mavlink.MAV_RESULT_ACCEPTED
        home = wait_msg(gcs, "HOME_POSITION", 1.0)                     # QGC asks for it
        assert home.latitude == round(HOME.lat_deg * 1e7)
        assert ap.alive
    finally:
        ap.close()
        gcs.close()


def test_param_list_read_set(rig):
    ap, gcs = rig
    n = len(ap.params)
    gcs.mav.param_request_list_send(1, 1)
    seen = {}
    deadline = time.monotonic() + 3.0
    while len(seen) < n and time.monotonic() < deadline:
        m = wait_msg(gcs, "PARAM_VALUE", 0.5)
        if m is None:
            continue
        assert m.param_count == n
        assert m.param_index not in seen, "each index once"
        assert m.param_type == mavlink.MAV_PARAM_TYPE_REAL32
        seen[m.param_index] = m.param_id
    assert sorted(seen) == list(range(n))
    assert len(set(seen.values())) == n
    assert seen[n - 1] == "LONGEST_NAME_16C"                      # 16 chars, no NUL
    assert [seen[i] for i in range(n)] == [p.name for p in ap.params]

    gcs.mav.param_request_read_send(1, 1, b"NAV_SPEED", -1)
    m = wait_msg(gcs, "PARAM_VALUE", 1.0, lambda m: m.param_id == "NAV_SPEED")
    assert m.param_value == pytest.approx(2.0) and m.param_index == 23
    gcs.mav.param_request_read_send(1, 1, b"", 3)
    m = wait_msg(gcs, "PARAM_VALUE", 1.0, lambda m: m.param_index == 3)
    assert m.param_id == "TEST_P03"

    # accepted: new value echoed, setter called in the loop
    gcs.mav.param_set_send(1, 1, b"NAV_SPEED", 5.5, mavlink.MAV_PARAM_TYPE_REAL32)
    m = wait_msg(gcs, "PARAM_VALUE", 1.0, lambda m: m.param_id == "NAV_SPEED")
    assert m.param_value == pytest.approx(5.5)
    assert ap.setter_log[-1] == pytest.approx(5.5)
    assert ap.params.value("NAV_SPEED") == pytest.approx(5.5)

    # refused: old value + STATUSTEXT saying why
    drain(gcs)
    gcs.mav.param_set_send(1, 1, b"NAV_SPEED", 50.0, mavlink.MAV_PARAM_TYPE_REAL32)
    m = wait_msg(gcs, "PARAM_VALUE", 1.0, lambda m: m.param_id == "NAV_SPEED")
    assert m.param_value == pytest.approx(5.5)
    st = wait_msg(gcs, "STATUSTEXT", 1.0, lambda m: "NAV_SPEED" in m.text)
    assert st is not None and "outside" in st.text
    assert ap.params.value("NAV_SPEED") == pytest.approx(5.5)

    gcs.mav.param_set_send(1, 1, b"NO_SUCH_PARAM", 1.0, mavlink.MAV_PARAM_TYPE_REAL32)
    st = wait_msg(gcs, "STATUSTEXT", 1.0, lambda m: "NO_SUCH_PARAM" in m.text)
    assert st is not None and "unknown" in st.text


def test_mission_50_items_over_lossy_link():
    gport = free_port()
    gcs = gcs_in(gport)
    relay = LossyRelay(gport, drop=0.2, seed=2024)
    ap = Autopilot([f"udpout:127.0.0.1:{relay.port}"])
    try:
        assert wait_msg(gcs, "HEARTBEAT", 3.0) is not None
        items = mission_items(50)
        t0 = time.monotonic()
        assert gcs_upload(gcs, items, timeout=20.0) == mavlink.MAV_MISSION_ACCEPTED
        assert len(ap.vehicle.mission) == 50
        back = gcs_download(gcs, timeout=20.0)
        assert back is not None and len(back) == 50
        assert all(items_equal(a, b) for a, b in zip(items, back))
        assert relay.dropped[0] > 0 and relay.dropped[1] > 0
        assert time.monotonic() - t0 < 30.0
        assert ap.alive
    finally:
        ap.close()
        relay.close()
        gcs.close()


def test_interrupted_upload_keeps_old_mission(rig):
    ap, gcs = rig
    old = mission_items(5)
    assert gcs_upload(gcs, old) == mavlink.MAV_MISSION_ACCEPTED
    # start a 10-item upload, answer 3 requests, then go silent
    gcs.mav.mission_count_send(1, 1, 10, 0)
    answered = 0
    t_end = time.monotonic() + 3.0
    new = mission_items(10)
    result = None
    while time.monotonic() < t_end:
        m = wait_msg(gcs, ["MISSION_REQUEST_INT", "MISSION_ACK"], 0.1)
        if m is None:
            continue
        if m.get_type() == "MISSION_ACK":
            result = m.type
            break
        if answered < 3 and m.seq == answered:
            gcs.mav.send(new[m.seq].to_msg(gcs.mav, 1, 1))
            answered += 1
    assert answered == 3
    assert result == mavlink.MAV_MISSION_OPERATION_CANCELLED
    back = gcs_download(gcs)
    assert back is not None and len(back) == 5
    assert all(items_equal(a, b) for a, b in zip(old, back))
    assert len(ap.vehicle.mission) == 5


def test_bad_items_over_udp_and_fence(rig):
    ap, gcs = rig
    items = mission_items(3)
    bad = MissionItem(seq=1, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command=31000,
                      x=items[1].x, y=items[1].y, z=10.0)
    assert gcs_upload(gcs, [items[0], bad, items[2]]) == mavlink.MAV_MISSION_UNSUPPORTED
    assert gcs_upload(gcs, items, mission_type=mavlink.MAV_MISSION_TYPE_FENCE) == \
        mavlink.MAV_MISSION_UNSUPPORTED
    fence = gcs_download(gcs, mission_type=mavlink.MAV_MISSION_TYPE_FENCE)
    assert fence == []
    gcs.mav.mission_count_send(1, 1, 501, 0)
    ack = wait_msg(gcs, "MISSION_ACK", 1.0)
    assert ack.type == mavlink.MAV_MISSION_NO_SPACE


def test_every_command_gets_one_ack(rig):
    ap, gcs = rig
    v = ap.vehicle
    C = mavlink
    cases = [
        (C.MAV_CMD_COMPONENT_ARM_DISARM, (1, 0), False, C.MAV_RESULT_ACCEPTED),
        (C.MAV_CMD_DO_SET_MODE, (129, 4, 3), False, C.MAV_RESULT_ACCEPTED),       # MAVSDK hold(): AUTO/LOITER
        (C.MAV_CMD_DO_SET_MODE, (1, 0x05040000), False, C.MAV_RESULT_ACCEPTED),   # MAVProxy "mode RTL"
        (C.MAV_CMD_DO_SET_MODE, (1, 2), False, C.MAV_RESULT_DENIED),              # a law's old number
        (C.MAV_CMD_DO_SET_MODE, (1, 4, 9), False, C.MAV_RESULT_DENIED),           # no such sub mode
        (C.MAV_CMD_DO_SET_MODE, (0, 4, 3), False, C.MAV_RESULT_DENIED),           # no CUSTOM_MODE_ENABLED
        (C.MAV_CMD_DO_SET_STANDARD_MODE, (C.MAV_STANDARD_MODE_LAND,), False, C.MAV_RESULT_ACCEPTED),
        (C.MAV_CMD_DO_SET_STANDARD_MODE, (C.MAV_STANDARD_MODE_ORBIT,), False, C.MAV_RESULT_DENIED),
        (C.MAV_CMD_NAV_TAKEOFF, (math.nan,) * 6 + (HOME.alt_m + 5.0,), False, C.MAV_RESULT_ACCEPTED),   # AMSL
        (C.MAV_CMD_NAV_TAKEOFF, (math.nan,) * 6 + (3.0,), False, C.MAV_RESULT_ACCEPTED),   # MAVSDK: relative
        (C.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, 7.0), True, C.MAV_RESULT_ACCEPTED),   # relative frame
        (C.MAV_CMD_NAV_LAND, (math.nan,) * 7, False, C.MAV_RESULT_ACCEPTED),
        (C.MAV_CMD_DO_PAUSE_CONTINUE, (0,), False, C.MAV_RESULT_ACCEPTED),
        (C.MAV_CMD_DO_PAUSE_CONTINUE, (1,), True, C.MAV_RESULT_ACCEPTED),
        (C.MAV_CMD_DO_PAUSE_CONTINUE, (2,), False, C.MAV_RESULT_DENIED),
        (C.MAV_CMD_DO_SET_MODE, (1, 0x03040000), False, C.MAV_RESULT_ACCEPTED),
        (C.MAV_CMD_MISSION_START, (0, 0), False, C.MAV_RESULT_DENIED),    # no mission yet
        (C.MAV_CMD_NAV_LOITER_UNLIM, (), False, C.MAV_RESULT_ACCEPTED),
        (C.MAV_CMD_NAV_RETURN_TO_LAUNCH, (), True, C.MAV_RESULT_ACCEPTED),
        (C.MAV_CMD_DO_REPOSITION, (-1, 1, 0, math.nan, -198680000, -439640000, 20.0), True,
         C.MAV_RESULT_ACCEPTED),
        (C.MAV_CMD_DO_REPOSITION, (-1, 1, 0, math.nan, -19.8685, -43.9645, 830.0), False,
         C.MAV_RESULT_ACCEPTED),
        (C.MAV_CMD_DO_REPOSITION, (-1, 1, 0, math.nan, 95.0, 0.0, 830.0), False,
         C.MAV_RESULT_DENIED),
        (C.MAV_CMD_SET_MESSAGE_INTERVAL, (C.MAVLINK_MSG_ID_ATTITUDE, 20000), False,
         C.MAV_RESULT_ACCEPTED),
        (C.MAV_CMD_SET_MESSAGE_INTERVAL, (C.MAVLINK_MSG_ID_ATTITUDE, 0), True,
         C.MAV_RESULT_ACCEPTED),
        (C.MAV_CMD_SET_MESSAGE_INTERVAL, (C.MAVLINK_MSG_ID_HEARTBEAT, -1), False,
         C.MAV_RESULT_DENIED),
        (C.MAV_CMD_REQUEST_MESSAGE, (C.MAVLINK_MSG_ID_HOME_POSITION,), True,
         C.MAV_RESULT_ACCEPTED),
        (C.MAV_CMD_GET_MESSAGE_INTERVAL, (C.MAVLINK_MSG_ID_VFR_HUD,), False,
         C.MAV_RESULT_ACCEPTED),
        (C.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, (1,), False, C.MAV_RESULT_UNSUPPORTED),
        (31999, (), False, C.MAV_RESULT_UNSUPPORTED),
        (31999, (), True, C.MAV_RESULT_UNSUPPORTED),
        (C.MAV_CMD_COMPONENT_ARM_DISARM, (0, 21196), True, C.MAV_RESULT_ACCEPTED),
    ]
    drain(gcs)
    for command, params, use_int, expected in cases:
        p = list(params) + [0.0] * (7 - len(params))
        if use_int:
            gcs.mav.command_int_send(1, 1, C.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command, 0, 0,
                                     *p[:4], int(p[4]), int(p[5]), p[6])
        else:
            gcs.mav.command_long_send(1, 1, command, 0, *p)
        acks = []
        end = time.monotonic() + 0.15
        while time.monotonic() < end:
            m = wait_msg(gcs, "COMMAND_ACK", end - time.monotonic())
            if m is not None:
                acks.append(m)
        assert [a.command for a in acks] == [command], (command, acks)
        assert acks[0].result == expected, (command, params, acks[0].result)
    # commands for another component get no answer
    command_long(gcs, C.MAV_CMD_NAV_RETURN_TO_LAUNCH, target=(1, 100))
    assert ack_for(gcs, C.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0.3) is None

    assert ("arm", False) in v.calls and ("disarm", True) in v.calls
    hold, rtl, land = (int(m) for m in (modes.FlightMode.HOLD, modes.FlightMode.RTL, modes.FlightMode.LAND))
    assert [c for c in v.calls if c[0] == "set_mode"] == [("set_mode", hold), ("set_mode", rtl), ("set_mode", land),
                                                          ("set_mode", hold)]
    assert [c[1] for c in v.calls if c[0] == "takeoff"] == [pytest.approx(5.0), 3.0, 7.0]
    assert [c for c in v.calls if c[0] in ("land", "pause_continue")][:1] == [("land", pytest.approx(math.nan,
                                                                                                     nan_ok=True),
                                                                                   pytest.approx(math.nan, nan_ok=True))]
    assert ("pause_continue", False) in v.calls and ("pause_continue", True) in v.calls
    rep = [c for c in v.calls if c[0] == "reposition"]
    assert rep[0][1] == pytest.approx(-19.868) and rep[0][3] == pytest.approx(HOME.alt_m + 20.0)
    assert rep[1][3] == pytest.approx(830.0)
    hb = wait_msg(gcs, "HEARTBEAT", 1.5)
    assert hb.custom_mode == v.mode
    assert wait_msg(gcs, "CURRENT_MODE", 2.5, lambda m: m.custom_mode == v.mode) is not None
    # with a mission, MISSION_START works
    assert gcs_upload(gcs, mission_items(4)) == mavlink.MAV_MISSION_ACCEPTED
    command_long(gcs, C.MAV_CMD_MISSION_START, 0, 0)
    assert ack_for(gcs, C.MAV_CMD_MISSION_START).result == C.MAV_RESULT_ACCEPTED
    assert ("start_mission", 0, 3) in v.calls
    hb = wait_msg(gcs, "HEARTBEAT", 1.5)
    assert hb.base_mode & C.MAV_MODE_FLAG_AUTO_ENABLED


def _garbage_packets(n, seed=99):
    rng = random.Random(seed)
    enc = make_encoder(GCS_SYS, GCS_COMP)
    good = [enc.heartbeat_encode(6, 8, 0, 0, 0).pack(enc),
            enc.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(enc),
            enc.mission_count_encode(1, 1, 3, 0).pack(enc)]
    v1 = enc.heartbeat_encode(6, 8, 0, 0, 0).pack(enc, force_mavlink1=True)
    out = []
    for i in range(n):
        kind = i % 6
        if kind == 0:
            out.append(bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 280))))
        elif kind == 1:                                   # truncated valid frame
            g = rng.choice(good)
            out.append(g[:rng.randint(1, len(g) - 1)])
        elif kind == 2:                                   # CRC error
            g = bytearray(rng.choice(good))
            g[-1] ^= 0xFF
            out.append(bytes(g))
        elif kind == 3:                                   # unknown message id
            payload = bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 40)))
            hdr = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, i & 0xFF, 7, 7,
                              0x1234, 0xF0)          # id 0xF01234: in no dialect
            out.append(hdr + payload + b"\x00\x00")
        elif kind == 4:                                   # MAVLink 1 frame + junk
            out.append(v1 + bytes([0xFD, 0x09]))
        else:                                             # bad incompat flags / huge length
            out.append(bytes([0xFD, 0xFF, 0x80]) + bytes(rng.getrandbits(8) for _ in range(20)))
    return out


def test_garbage_flood_does_not_crash_or_stall(rig):
    ap, gcs = rig
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for i, pkt in enumerate(_garbage_packets(10_000)):
            try:
                tx.sendto(pkt, ("127.0.0.1", ap.inport))
            except OSError:
                pass
            if i % 250 == 249:
                time.sleep(0.01)          # a flood, but one the kernel buffer mostly keeps
    finally:
        tx.close()
    time.sleep(0.3)
    assert ap.alive
    st = ap.link.stats
    assert st.rx_datagrams > 5000
    assert st.rx_errors > 3000 and st.rx_unknown > 500 and st.rx_mavlink1 > 500
    assert ap.max_step_s < 0.5
    drain(gcs)
    assert wait_msg(gcs, "HEARTBEAT", 1.5) is not None
    command_long(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack_for(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE, 1.0).result == mavlink.MAV_RESULT_ACCEPTED


def test_two_gcs_endpoints_both_get_telemetry(rig):
    ap, gcs1 = rig
    gcs2 = mavutil.mavlink_connection(f"udpout:127.0.0.1:{ap.inport}", source_system=254,
                                      source_component=GCS_COMP, dialect="all")
    try:
        gcs2.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        for conn in (gcs1, gcs2):
            for kind in ("HEARTBEAT", "ATTITUDE", "GLOBAL_POSITION_INT", "SYS_STATUS"):
                assert wait_msg(conn, kind, 2.0) is not None, kind
        att = wait_msg(gcs2, "ATTITUDE", 1.0)
        assert att.roll == pytest.approx(0.01, abs=1e-6)
        assert att.pitch == pytest.approx(-0.02, abs=1e-6)
        assert att.yaw == pytest.approx(math.pi / 2 - 0.3, abs=1e-6)
        gpi = wait_msg(gcs2, "GLOBAL_POSITION_INT", 1.0)
        assert gpi.relative_alt == pytest.approx(10000, abs=2)
        assert gpi.vx == 50 and gpi.vy == 100 and gpi.vz == 20          # NED cm/s
        lpn = wait_msg(gcs1, "LOCAL_POSITION_NED", 1.0)
        assert (lpn.x, lpn.y, lpn.z) == pytest.approx((4.0, 3.0, -10.0))
        # gcs2 can run a command; the ACK reaches it
        gcs2.mav.command_long_send(1, 1, mavlink.MAV_CMD_NAV_LOITER_UNLIM, 0, 0, 0, 0, 0, 0, 0, 0)
        ack = ack_for(gcs2, mavlink.MAV_CMD_NAV_LOITER_UNLIM)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED and ack.target_system == 254
        assert len(ap.link.peers) == 2
    finally:
        gcs2.close()


# --- socket-free unit tests ---------------------------------------------------------------------

def _count(out, kind):
    return sum(1 for m in out if m.get_type() == kind)


def test_scheduler_default_rates_and_message_interval():
    s = GcsServices(None, FakeVehicle())
    enc = make_encoder()
    out = []
    for k in range(200):                                   # 2 s at 100 Hz
        out += s.process([], k * 0.01)
    for m in out:
        m.pack(enc)                                        # every message encodes
    assert _count(out, "HEARTBEAT") == 2
    assert _count(out, "ATTITUDE") == 20
    assert _count(out, "GLOBAL_POSITION_INT") == 10
    assert _count(out, "NAMED_VALUE_FLOAT") == 3 * 4
    req = mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                               mavlink.MAVLINK_MSG_ID_ATTITUDE, 20000, 0, 0, 0, 0, 0)
    out = s.process([wire(req)], 2.0)
    assert out[0].get_type() == "COMMAND_ACK" and out[0].result == mavlink.MAV_RESULT_ACCEPTED
    for k in range(1, 101):
        out += s.process([], 2.0 + k * 0.01)
    assert 49 <= _count(out, "ATTITUDE") <= 51
    off = mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                               mavlink.MAVLINK_MSG_ID_ATTITUDE, -1, 0, 0, 0, 0, 0)
    out = s.process([wire(off)], 3.05)
    for k in range(1, 101):
        out += s.process([], 3.05 + k * 0.01)
    assert _count(out, "ATTITUDE") == 0 and s.interval_s("ATTITUDE") is None
    default = mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                   mavlink.MAVLINK_MSG_ID_ATTITUDE, 0, 0, 0, 0, 0, 0)
    s.process([wire(default)], 4.1)
    assert s.interval_s("ATTITUDE") == pytest.approx(0.1)


def test_every_stream_is_encoded_from_the_telemetry_on_request():
    """MAV_CMD_REQUEST_MESSAGE of each stream answers with that message, built from the snapshot."""
    from autopilot.gcs.services import DEFAULT_RATES_HZ

    s = GcsServices(None, FakeVehicle())
    got = {}
    for name in DEFAULT_RATES_HZ:
        req = mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                                   getattr(mavlink, "MAVLINK_MSG_ID_" + name), 0, 0, 0, 0, 0, 0)
        ack, *msgs = s.process([wire(req)], 1.0)
        assert ack.get_type() == "COMMAND_ACK" and ack.result == mavlink.MAV_RESULT_ACCEPTED, name
        assert msgs and {m.get_type() for m in msgs} == {name}, name
        got[name] = msgs
    yaw = math.pi / 2 - 0.3                                   # ENU psi 0.3 rad -> NED yaw
    att = got["ATTITUDE"][0]
    assert (att.roll, att.pitch, att.yaw) == pytest.approx((0.01, -0.02, yaw))
    assert (att.rollspeed, att.pitchspeed, att.yawspeed) == pytest.approx((0.1, -0.2, -0.3))
    lp = got["LOCAL_POSITION_NED"][0]
    assert (lp.x, lp.y, lp.z, lp.vx, lp.vy, lp.vz) == pytest.approx((4.0, 3.0, -10.0, 0.5, 1.0, 0.2))
    gp = got["GLOBAL_POSITION_INT"][0]
    assert gp.hdg == round(math.degrees(yaw) * 100) and gp.relative_alt == 10000
    assert (gp.vx, gp.vy, gp.vz) == (50, 100, 20)
    hud = got["VFR_HUD"][0]
    assert hud.heading == int(math.degrees(yaw)) and hud.groundspeed == pytest.approx(math.hypot(1.0, 0.5))
    assert hud.throttle == 47 and hud.climb == pytest.approx(-0.2)
    assert got["SERVO_OUTPUT_RAW"][0].servo2_raw == 1510 and got["SERVO_OUTPUT_RAW"][0].servo5_raw == 0
    assert got["SYS_STATUS"][0].voltage_battery == 12600 and got["SYS_STATUS"][0].current_battery == 800
    assert got["GPS_RAW_INT"][0].cog == 6343
    assert sorted(m.name for m in got["NAMED_VALUE_FLOAT"]) == ["est_vx", "gamma1", "gamma2"]
    assert got["HEARTBEAT"][0].custom_mode == int(modes.FlightMode.HOLD)


def test_statustext_chunks():
    (one,) = statustext_msgs(mavlink.MAV_SEVERITY_INFO, "short")
    assert one.id == 0
    long = statustext_msgs(mavlink.MAV_SEVERITY_INFO, "x" * 120, chunk_id=7)
    assert [m.chunk_seq for m in long] == [0, 1, 2] and {m.id for m in long} == {7}
    exact = statustext_msgs(mavlink.MAV_SEVERITY_INFO, "y" * 100, chunk_id=3)
    assert len(exact) == 3 and not exact[-1].text


def test_param_list_is_paced():
    reg = make_params()
    svc = ParamService(reg, 1, 1, lambda sev, txt: None, per_update=5)
    assert svc.handle(wire(mavlink.MAVLink_param_request_list_message(1, 1)), 0.0) == []
    batches = []
    for k in range(10):
        batches.append(svc.update(k * 0.01))
    assert max(len(b) for b in batches) == 5
    idx = [m.param_index for b in batches for m in b]
    assert idx == list(range(len(reg)))
    assert not svc.listing
    # a request for another system is ignored
    assert svc.handle(wire(mavlink.MAVLink_param_request_list_message(7, 1)), 0.0) == []
    assert not svc.listing
    ok, why = reg.set("TEST_P01", math.nan)
    assert not ok and "finite" in why


def _mission_svc():
    texts = []
    committed = []
    svc = MissionService(1, 1, lambda sev, txt: texts.append(txt) or ("TEXT", txt),
                         on_mission=committed.append)
    return svc, texts, committed


def _msgs(out, kind):
    return [m for m in out if not isinstance(m, tuple) and m.get_type() == kind]


def _upload_pure(svc, items, now=0.0):
    out = svc.handle(wire(mavlink.MAVLink_mission_count_message(1, 1, len(items), 0)), now)
    enc = make_encoder(GCS_SYS, GCS_COMP)
    while True:
        reqs = _msgs(out, "MISSION_REQUEST_INT")
        acks = _msgs(out, "MISSION_ACK")
        if acks:
            return acks[0].type
        assert reqs, out
        out = svc.handle(wire(items[reqs[0].seq].to_msg(enc, 1, 1)), now)


@pytest.mark.parametrize("item,expected", [
    (MissionItem(1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 31000, x=1, y=1, z=5.0),
     mavlink.MAV_MISSION_UNSUPPORTED),
    (MissionItem(1, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_CMD_NAV_WAYPOINT, z=5.0),
     mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
    (MissionItem(1, mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_NAV_WAYPOINT,
                 x=950_000_000, y=0, z=5.0), mavlink.MAV_MISSION_INVALID_PARAM5_X),
    (MissionItem(1, mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_NAV_WAYPOINT,
                 x=0, y=1_850_000_000, z=5.0), mavlink.MAV_MISSION_INVALID_PARAM6_Y),
    (MissionItem(1, mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_NAV_WAYPOINT,
                 x=0, y=0, z=20000.0), mavlink.MAV_MISSION_INVALID_PARAM7),
    (MissionItem(1, mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_NAV_WAYPOINT,
                 param1=-1.0, x=0, y=0, z=5.0), mavlink.MAV_MISSION_INVALID_PARAM1),
])
def test_each_bad_item_gets_its_result(item, expected):
    svc, texts, committed = _mission_svc()
    good = mission_items(3)
    assert _upload_pure(svc, good) == mavlink.MAV_MISSION_ACCEPTED
    assert _upload_pure(svc, [good[0], item, good[2]], now=1.0) == expected
    assert len(svc.items) == 3 and len(committed) == 1          # old mission intact
    assert all(items_equal(a, b) for a, b in zip(svc.items, good))
    assert not svc.uploading


def test_mission_state_machine_edge_cases():
    svc, texts, committed = _mission_svc()
    enc = make_encoder(GCS_SYS, GCS_COMP)
    items = mission_items(6)
    count = lambda n, t=0: wire(mavlink.MAVLink_mission_count_message(1, 1, n, t))  # noqa: E731
    item = lambda i: wire(items[i].to_msg(enc, 1, 1))  # noqa: E731

    # no space
    out = svc.handle(count(501), 0.0)
    assert _msgs(out, "MISSION_ACK")[0].type == mavlink.MAV_MISSION_NO_SPACE
    # out-of-sequence item dropped and the expected one re-requested
    out = svc.handle(count(6), 0.0)
    assert _msgs(out, "MISSION_REQUEST_INT")[0].seq == 0
    out = svc.handle(item(2), 0.01)
    assert _msgs(out, "MISSION_REQUEST_INT")[0].seq == 0
    svc.handle(item(0), 0.02)
    svc.handle(item(1), 0.03)
    # the GCS re-sends MISSION_COUNT mid-upload: restart from 0
    out = svc.handle(count(6), 0.04)
    assert _msgs(out, "MISSION_REQUEST_INT")[0].seq == 0
    # another GCS is denied while the upload runs
    other = wire(mavlink.MAVLink_mission_count_message(1, 1, 2, 0), src=(250, 190))
    assert _msgs(svc.handle(other, 0.05), "MISSION_ACK")[0].type == mavlink.MAV_MISSION_DENIED
    # retries at 250 ms, 5 of them, then cancelled
    t, requests = 0.04, 0
    for k in range(1, 40):
        out = svc.update(t + k * 0.05)
        requests += len(_msgs(out, "MISSION_REQUEST_INT"))
        acks = _msgs(out, "MISSION_ACK")
        if acks:
            assert acks[0].type == mavlink.MAV_MISSION_OPERATION_CANCELLED
            break
    assert requests == 5 and not svc.uploading and svc.items == ()
    # legacy MISSION_ITEM upload is answered with MISSION_REQUEST
    out = svc.handle(count(2), 5.0)
    legacy = mavlink.MAVLink_mission_item_message(
        1, 1, 0, items[1].frame, items[1].command, 0, 1, 0, 0, 0, math.nan,
        items[1].lat_deg, items[1].lon_deg, items[1].z, 0)
    out = svc.handle(wire(legacy), 5.01)
    assert _msgs(out, "MISSION_REQUEST")[0].seq == 1
    legacy.seq = 1
    out = svc.handle(wire(legacy), 5.02)
    assert _msgs(out, "MISSION_ACK")[0].type == mavlink.MAV_MISSION_ACCEPTED
    assert len(svc.items) == 2 and abs(svc.items[0].x - items[1].x) < 20   # float32 lat
    # lost final ACK: the repeated last item is re-acknowledged
    out = svc.handle(wire(legacy), 5.5)
    assert _msgs(out, "MISSION_ACK")[0].type == mavlink.MAV_MISSION_ACCEPTED
    # download edge cases
    req = wire(mavlink.MAVLink_mission_request_int_message(1, 1, 9, 0))
    assert _msgs(svc.handle(req, 6.0), "MISSION_ACK")[0].type == \
        mavlink.MAV_MISSION_INVALID_SEQUENCE
    rally = wire(mavlink.MAVLink_mission_request_list_message(1, 1, mavlink.MAV_MISSION_TYPE_RALLY))
    c = _msgs(svc.handle(rally, 6.0), "MISSION_COUNT")[0]
    assert c.count == 0 and c.mission_type == mavlink.MAV_MISSION_TYPE_RALLY
    # set current, clear all
    svc.take_current_changed()
    svc.handle(wire(mavlink.MAVLink_mission_set_current_message(1, 1, 1)), 6.1)
    assert svc.current == 1 and svc.take_current_changed()
    out = svc.handle(wire(mavlink.MAVLink_mission_set_current_message(1, 1, 7)), 6.2)
    assert svc.current == 1 and texts
    out = svc.handle(wire(mavlink.MAVLink_mission_clear_all_message(1, 1, 0)), 6.3)
    assert _msgs(out, "MISSION_ACK")[0].type == mavlink.MAV_MISSION_ACCEPTED
    assert svc.items == () and committed[-1] == ()
    cur = svc.mission_current_msg(False)
    assert cur.mission_state == mavlink.MISSION_STATE_NO_MISSION and cur.total == 65535


def test_vehicle_exceptions_become_failed_acks():
    class Broken(FakeVehicle):
        def hold(self):
            raise RuntimeError("boom")

        def telemetry(self):
            raise RuntimeError("no estimate yet")

    s = GcsServices(None, Broken())
    cmd = mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_NAV_LOITER_UNLIM, 0,
                                               0, 0, 0, 0, 0, 0, 0)
    out = s.process([wire(cmd)], 0.0)
    acks = [m for m in out if m.get_type() == "COMMAND_ACK"]
    assert len(acks) == 1 and acks[0].result == mavlink.MAV_RESULT_FAILED
    for k in range(1, 150):
        out += s.process([], k * 0.01)
    assert _count(out, "HEARTBEAT") >= 2          # still beating on the default snapshot
    assert s.stats["vehicle_errors"] > 0

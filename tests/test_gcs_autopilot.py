"""Ground-station services against the real ``tiltrotor autopilot`` process (pymavlink as the GCS).

Everything runs on 127.0.0.1 with free ports and bounded time-outs. The tests
that fly start the real ``tiltrotor sitl`` in lockstep; lockstep runs several
times faster than real time, so flight durations are judged on the simulated
clock (``time_boot_ms`` of LOCAL_POSITION_NED, the autopilot's simulation
time), never on the wall clock. Messages are sent and parsed with the
pymavlink ``all`` dialect over plain UDP sockets, so the test sees the raw
protocol; the lossy-link test puts a seeded UDP relay that drops 20 % of the
datagrams in each direction between the GCS and the autopilot.
"""

from __future__ import annotations

import math
import os
import random
import select
import socket
import threading
import time

import pytest

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import all as mavlink  # noqa: E402

# PROTOCOL_VERSION (300) is absent from pymavlink 2.4.50: importing the link registers it for decoding.
from autopilot.gcs.link import MAVLINK_MSG_ID_PROTOCOL_VERSION  # noqa: E402
from ground.missionfile import load_mission  # noqa: E402
from mavlink_contract.geodesy import enu_to_geodetic, field_home  # noqa: E402
from mavlink_contract.mission import MissionItem, items_equal  # noqa: E402
from pair_helpers import AIR, ROOT, free_port, stop, tiltrotor, wait_for_text  # noqa: E402

AP = (1, 1)                                   # the autopilot's system and component id
MSG_ID_COMPONENT_METADATA = 397               # not in pymavlink 2.4.50's dialects either
CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
NLPT, NLLS = 1, 2                             # CTL_LAW numbers
STANDBY, TAKEOFF, HOLD, MISSION, RTL, LAND = 0x01040000, 0x02040000, 0x03040000, 0x04040000, 0x05040000, 0x06040000
HOME = field_home()


# ----------------------------------------------------------------------------- a raw pymavlink GCS

class Gcs:
    """A UDP ground station: pymavlink encoder/parser, every message received kept in ``seen``.

    ``remote`` is where we send (the autopilot's ``udpin`` port or a relay); None: answer the
    first address that sends to us (the autopilot's ``udpout`` target is our ``port``).
    """

    def __init__(self, remote=None, port: int = 0, sysid: int = 255, compid: int = 190):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind(("127.0.0.1", port))
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.remote = remote
        self.mav = mavlink.MAVLink(self, srcSystem=sysid, srcComponent=compid)
        self.sysid, self.compid = sysid, compid
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self.seen: list[tuple[float, object]] = []
        self.heartbeats = True
        self._next_hb = 0.0

    def write(self, buf: bytes) -> None:          # pymavlink's "file": one message, one datagram
        if self.remote is not None:
            try:
                self.sock.sendto(buf, self.remote)
            except OSError:
                pass

    def close(self) -> None:
        self.sock.close()

    def mark(self) -> int:
        return len(self.seen)

    def poll(self, timeout: float) -> None:
        now = time.monotonic()
        if self.heartbeats and now >= self._next_hb:
            self._next_hb = now + 1.0
            self.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                    mavlink.MAV_STATE_ACTIVE)
        select.select([self.sock], [], [], max(0.0, timeout))
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                continue
            if self.remote is None:
                self.remote = addr
            msgs = self._parser.parse_buffer(data) or []
            self._parser.buf, self._parser.buf_index = bytearray(), 0
            self._parser.expected_length = mavlink.HEADER_LEN_V1 + 2
            t = time.monotonic()
            for m in msgs:
                if m.get_type() != "BAD_DATA" and m.get_srcSystem() == AP[0]:
                    self.seen.append((t, m))

    def wait(self, types, cond=None, timeout: float = 3.0, since: int | None = None):
        """First message of ``types`` (from index ``since``, default: from now) passing ``cond``."""
        types = {types} if isinstance(types, str) else set(types)
        i = self.mark() if since is None else since
        deadline = time.monotonic() + timeout
        while True:
            while i < len(self.seen):
                m = self.seen[i][1]
                i += 1
                if m.get_type() in types and (cond is None or cond(m)):
                    return m
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self.poll(min(left, 0.02))

    def pump(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.poll(min(0.02, end - time.monotonic()))

    def since(self, i: int, kind: str) -> list:
        return [m for _, m in self.seen[i:] if m.get_type() == kind]

    # --- requests as QGroundControl makes them: three tries, 3 s each -------------------------
    def command(self, cmd: int, *p, tries: int = 3, timeout: float = 3.0):
        p = (list(p) + [0.0] * 7)[:7]
        for attempt in range(tries):
            i = self.mark()
            self.mav.command_long_send(AP[0], AP[1], cmd, attempt, *p)
            ack = self.wait("COMMAND_ACK", lambda m: m.command == cmd, timeout, since=i)
            if ack is not None:
                return ack, i
        return None, i

    def command_int(self, cmd: int, frame: int, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0, z=0.0,
                    timeout: float = 3.0):
        i = self.mark()
        self.mav.command_int_send(AP[0], AP[1], frame, cmd, 0, 0, p1, p2, p3, p4, x, y, z)
        return self.wait("COMMAND_ACK", lambda m: m.command == cmd, timeout, since=i), i

    def wait_heartbeat(self, cond=None, timeout: float = 3.0, since: int | None = None):
        return self.wait("HEARTBEAT", lambda m: m.get_srcComponent() == AP[1] and (cond is None or cond(m)),
                         timeout, since)

    def param_set(self, name: str, value: float):
        i = self.mark()
        self.mav.param_set_send(AP[0], AP[1], name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32)
        pv = self.wait("PARAM_VALUE", lambda m: m.param_id == name, 3.0, since=i)
        return pv, i

    # --- mission protocol, GCS half, with the re-sends a lossy link needs ----------------------
    def upload(self, items: list[MissionItem], resend_s: float = 0.12, timeout: float = 60.0,
               stop_after: int | None = None) -> int | None:
        """MISSION_COUNT, answer each request, until MISSION_ACK; return its result.

        ``stop_after``: go silent once that many items were sent (an interrupted upload).
        """
        n = len(items)
        mt = mavlink.MAV_MISSION_TYPE_MISSION
        ours = lambda m: m.target_system == self.sysid and m.target_component == self.compid and \
            m.mission_type == mt  # noqa: E731
        i = self.mark()
        self.mav.mission_count_send(AP[0], AP[1], n, mt)
        last, sent = None, set()
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = self.wait(("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), ours, resend_s, since=i)
            i = self.mark()
            if m is None:                      # nothing came: repeat our last message
                if stop_after is not None and len(sent) >= stop_after:
                    continue
                if last is None:
                    self.mav.mission_count_send(AP[0], AP[1], n, mt)
                else:
                    self.mav.send(items[last].to_msg(self.mav, *AP))
                continue
            if m.get_type() == "MISSION_ACK":
                if m.type != mavlink.MAV_MISSION_ACCEPTED or last == n - 1:
                    return int(m.type)
                continue
            if stop_after is not None and len(sent) >= stop_after:
                continue
            last = int(m.seq)
            sent.add(last)
            self.mav.send(items[last].to_msg(self.mav, *AP))
        return None

    def download(self, resend_s: float = 0.12, timeout: float = 60.0) -> list[MissionItem] | None:
        mt = mavlink.MAV_MISSION_TYPE_MISSION
        deadline = time.monotonic() + timeout

        def ask(send, kind, cond):
            while time.monotonic() < deadline:
                i = self.mark()
                send()
                m = self.wait(kind, lambda m: m.mission_type == mt and cond(m), resend_s, since=i)
                if m is not None:
                    return m
            return None

        count = ask(lambda: self.mav.mission_request_list_send(AP[0], AP[1], mt), "MISSION_COUNT",
                    lambda m: m.target_system == self.sysid)
        if count is None:
            return None
        out = []
        for seq in range(count.count):
            m = ask(lambda: self.mav.mission_request_int_send(AP[0], AP[1], seq, mt), "MISSION_ITEM_INT",
                    lambda m, s=seq: m.seq == s)
            if m is None:
                return None
            out.append(MissionItem.from_msg(m))
        self.mav.mission_ack_send(AP[0], AP[1], mavlink.MAV_MISSION_ACCEPTED, mt)
        return out


class LossyRelay(threading.Thread):
    """UDP relay dropping a seeded fraction of the datagrams in each direction.

    The GCS sends to ``port``; the relay forwards to ``upstream`` (the autopilot's udpin port)
    and sends the autopilot's datagrams back to the GCS address it learned.
    """

    def __init__(self, upstream: tuple, loss: float, seed: int):
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.upstream = upstream
        self.loss = loss
        self.rng = {"up": random.Random(seed), "down": random.Random(seed + 1)}
        self.stats = {"up": [0, 0], "down": [0, 0]}      # [forwarded, dropped]
        self.gcs = None
        self._halt = threading.Event()

    def run(self) -> None:
        while not self._halt.is_set():
            r, _, _ = select.select([self.sock], [], [], 0.05)
            if not r:
                continue
            try:
                data, addr = self.sock.recvfrom(65535)
            except OSError:
                continue
            if addr == self.upstream:
                way, dest = "down", self.gcs
            else:
                self.gcs = addr
                way, dest = "up", self.upstream
            if dest is None:
                continue
            if self.rng[way].random() < self.loss:
                self.stats[way][1] += 1
                continue
            self.stats[way][0] += 1
            try:
                self.sock.sendto(data, dest)
            except OSError:
                pass

    def close(self) -> None:
        self._halt.set()
        self.join(2)
        self.sock.close()


# ----------------------------------------------------------------------------- processes

def _start_autopilot(tmp_path, *args, name="ap"):
    log = tmp_path / f"{name}.log"
    proc = tiltrotor("autopilot", *args, stderr=open(log, "w"))
    if wait_for_text(log, "autopilot:", 30) is None:
        stop(proc)
        pytest.fail("autopilot did not start: " + log.read_text())
    return proc, log


def _no_traceback(*logs):
    for log in logs:
        text = log.read_text(errors="replace")
        assert "Traceback" not in text, text


@pytest.fixture(scope="module")
def autopilot_udpin(tmp_path_factory):
    """One autopilot without a SITL (services run on the wall clock) answering on a udpin port."""
    tmp = tmp_path_factory.mktemp("gcs")
    port = free_port()
    proc, log = _start_autopilot(tmp, "--sitl-port", str(free_port()), "--gcs", f"udpin:127.0.0.1:{port}")
    yield ("127.0.0.1", port)
    stop(proc)
    _no_traceback(log)


@pytest.fixture
def gcs(autopilot_udpin):
    g = Gcs(remote=autopilot_udpin)
    yield g
    g.close()


def _square_items() -> list[MissionItem]:
    return load_mission(ROOT / "missions" / "square.plan").items


def _mission(n: int) -> list[MissionItem]:
    """n items: a DO_CHANGE_SPEED, waypoints in every accepted frame (some with NaN yaw), an RTL.

    Every float is exact in float32 (what MISSION_ITEM_INT carries), so a download must give them back bit for bit.
    """
    frames = (mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_FRAME_GLOBAL_INT,
              mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL)
    items = [MissionItem.change_speed(0, 0.75)]
    for k in range(1, n - 1):
        lat, lon, _ = enu_to_geodetic(3.0 * math.cos(k), 3.0 * math.sin(k), 0.0, home=HOME)
        frame = frames[k % 4]
        alt = 10.0 + 0.125 * k + (HOME.alt_m if frame in (0, 5) else 0.0)
        items.append(MissionItem.waypoint(k, float(lat), float(lon), alt, hold=0.25 * (k % 3), accept_radius=0.5,
                                          yaw=math.nan if k % 2 else 5.0 * k, frame=frame))
    items.append(MissionItem.return_to_launch(n - 1))
    return items


def _same_mission(a, b) -> bool:
    return a is not None and len(a) == len(b) and all(items_equal(x, y) for x, y in zip(a, b))


# ----------------------------------------------------------------------------- connect, identity, parameters

def test_connects_like_qgroundcontrol_within_2_s(gcs):
    t0 = time.monotonic()
    hb = gcs.wait_heartbeat(timeout=3.0)          # our heartbeat goes out on the first poll
    assert hb is not None
    ack, i = gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert (ack.target_system, ack.target_component) == (255, 190)
    ver = gcs.wait("AUTOPILOT_VERSION", timeout=3.0, since=i)
    ack_pv, i = gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE, MAVLINK_MSG_ID_PROTOCOL_VERSION)
    pv = gcs.wait("PROTOCOL_VERSION", timeout=3.0, since=i)
    ack_modes, i = gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AVAILABLE_MODES, 0)
    gcs.wait("AVAILABLE_MODES", lambda m: m.mode_index == m.number_modes, 3.0, since=i)
    modes = {m.mode_index: m for m in gcs.since(i, "AVAILABLE_MODES")}
    ack_meta, _ = gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE, MSG_ID_COMPONENT_METADATA)
    elapsed = time.monotonic() - t0
    print(f"QGC connect sequence: {elapsed * 1e3:.0f} ms")
    assert elapsed < 2.0

    assert hb.type == mavlink.MAV_TYPE_VTOL_TILTROTOR and hb.autopilot == mavlink.MAV_AUTOPILOT_GENERIC
    assert hb.base_mode & CUSTOM and hb.custom_mode == STANDBY and hb.mavlink_version == 3
    # no SITL yet: no sensor frame has shown the vehicle flying, so it stands by disarmed, as on the ground
    assert hb.system_status == mavlink.MAV_STATE_STANDBY and not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert ver is not None
    caps = (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT)
    assert ver.capabilities & caps == caps
    assert not ver.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    assert not ver.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
    assert ver.flight_sw_version >> 8 == 0x000100 and ver.uid != 0          # 0.1.0
    assert ack_pv.result == mavlink.MAV_RESULT_ACCEPTED and pv is not None
    assert (pv.version, pv.min_version, pv.max_version) == (200, 200, 200)
    assert ack_modes.result == mavlink.MAV_RESULT_ACCEPTED
    assert {k: (m.custom_mode, m.mode_name, m.standard_mode) for k, m in modes.items()} == {
        1: (STANDBY, "STANDBY", 0), 2: (TAKEOFF, "TAKEOFF", mavlink.MAV_STANDARD_MODE_TAKEOFF),
        3: (HOLD, "HOLD", mavlink.MAV_STANDARD_MODE_POSITION_HOLD), 4: (MISSION, "MISSION", mavlink.MAV_STANDARD_MODE_MISSION),
        5: (RTL, "RTL", mavlink.MAV_STANDARD_MODE_SAFE_RECOVERY), 6: (LAND, "LAND", mavlink.MAV_STANDARD_MODE_LAND),
        7: (0x00060000, "OFFBOARD", 0)}
    assert ack_meta.result == mavlink.MAV_RESULT_UNSUPPORTED
    # the rest of QGC's start-up: extended state (no sensor frame yet: undefined) and home
    assert gcs.wait("EXTENDED_SYS_STATE", timeout=2.0, since=0).landed_state == mavlink.MAV_LANDED_STATE_UNDEFINED
    home = gcs.wait("HOME_POSITION", timeout=6.0, since=0)
    assert home is not None and (home.latitude, home.longitude) == (int(round(HOME.lat_deg * 1e7)),
                                                                     int(round(HOME.lon_deg * 1e7)))
    # the pre-arm check is reported, and fails before the first sensor frame
    st = gcs.wait("SYS_STATUS", timeout=2.0, since=0)
    assert st.onboard_control_sensors_present & mavlink.MAV_SYS_STATUS_PREARM_CHECK
    assert not st.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK


def test_parameters_download_set_and_refuse(gcs):
    assert gcs.wait_heartbeat(timeout=3.0) is not None
    t0 = time.monotonic()
    i = gcs.mark()
    gcs.mav.param_request_list_send(AP[0], AP[1])
    got: dict[int, list] = {}
    while gcs.wait("PARAM_VALUE", timeout=0.5) is not None or not got:      # until 0.5 s of silence
        got = {}
        for m in gcs.since(i, "PARAM_VALUE"):
            got.setdefault(m.param_index, []).append(m)
        if got and len(got) == next(iter(got.values()))[0].param_count:
            break
        if time.monotonic() - t0 > 10:
            break
    took = time.monotonic() - t0
    counts = {m.param_count for ms in got.values() for m in ms}
    assert len(counts) == 1
    n = counts.pop()
    print(f"{n} parameters downloaded in {took * 1e3:.0f} ms")
    assert sorted(got) == list(range(n))
    assert all(len(ms) == 1 for ms in got.values())                 # each index once
    names = [got[k][0].param_id for k in range(n)]
    assert len(set(names)) == n and all(0 < len(s) <= 16 for s in names)
    assert all(got[k][0].param_type == mavlink.MAV_PARAM_TYPE_REAL32 for k in range(n))
    for name in ("NLLS_XY_KP", "NLLS_LD_KP", "EST_Q_POS", "EST_R_POS", "FS_GPS_HOLD_S", "MIS_SPEED", "RTL_ALT"):
        assert name in names
    values = {got[k][0].param_id: got[k][0].param_value for k in range(n)}
    assert values["RTL_ALT"] == pytest.approx(10.0) and values["MIS_SPEED"] == pytest.approx(0.5)

    # read by index and by name
    i = gcs.mark()
    k = names.index("MIS_SPEED")
    gcs.mav.param_request_read_send(AP[0], AP[1], b"", k)
    m = gcs.wait("PARAM_VALUE", lambda m: m.param_index == k, 2.0, since=i)
    assert m is not None and m.param_id == "MIS_SPEED"

    # a change is echoed and stored
    pv, _ = gcs.param_set("MIS_SPEED", 0.8)
    assert pv is not None and pv.param_value == pytest.approx(0.8) and pv.param_index == k and pv.param_count == n
    i = gcs.mark()
    gcs.mav.param_request_read_send(AP[0], AP[1], b"MIS_SPEED", -1)
    assert gcs.wait("PARAM_VALUE", lambda m: m.param_id == "MIS_SPEED", 2.0, since=i).param_value \
        == pytest.approx(0.8)
    gcs.param_set("MIS_SPEED", 0.5)

    # out of range: refused, the old value comes back with a STATUSTEXT saying why
    pv, i = gcs.param_set("RTL_ALT", 500.0)
    assert pv is not None and pv.param_value == pytest.approx(10.0)
    st = gcs.wait("STATUSTEXT", lambda m: "RTL_ALT" in m.text, 2.0, since=i)
    assert st is not None and "outside" in st.text and st.severity == mavlink.MAV_SEVERITY_WARNING
    pv, i = gcs.param_set("NLLS_XY_KP", 1.0)                           # gains are <= 0
    assert pv.param_value == pytest.approx(values["NLLS_XY_KP"])
    assert gcs.wait("STATUSTEXT", lambda m: "NLLS_XY_KP" in m.text, 2.0, since=i) is not None
    # unknown name: no PARAM_VALUE, a STATUSTEXT
    i = gcs.mark()
    gcs.mav.param_set_send(AP[0], AP[1], b"NO_SUCH_PARAM", 1.0, mavlink.MAV_PARAM_TYPE_REAL32)
    assert gcs.wait("STATUSTEXT", lambda m: "NO_SUCH_PARAM" in m.text, 2.0, since=i) is not None
    assert not [m for m in gcs.since(i, "PARAM_VALUE") if m.param_id == "NO_SUCH_PARAM"]


# ----------------------------------------------------------------------------- missions

def test_50_items_over_a_20_percent_lossy_link_and_an_interrupted_upload(autopilot_udpin):
    relay = LossyRelay(autopilot_udpin, loss=0.2, seed=20)
    relay.start()
    lossy = Gcs(remote=("127.0.0.1", relay.port))
    direct = Gcs(remote=autopilot_udpin, compid=191)
    try:
        items = _mission(50)
        assert lossy.wait_heartbeat(timeout=5.0) is not None
        t0 = time.monotonic()
        result = lossy.upload(items, timeout=60.0)
        up_s = time.monotonic() - t0
        assert result == mavlink.MAV_MISSION_ACCEPTED
        t0 = time.monotonic()
        back = lossy.download(timeout=60.0)
        down_s = time.monotonic() - t0
        (uf, ud), (df, dd) = relay.stats["up"], relay.stats["down"]
        print(f"lossy link: upload {up_s:.2f} s, download {down_s:.2f} s; dropped up {ud}/{uf + ud}, "
              f"down {dd}/{df + dd}")
        assert _same_mission(back, items)
        assert 0.1 < ud / (uf + ud) < 0.3 and 0.1 < dd / (df + dd) < 0.3

        # an upload that stops half-way times out on the vehicle's side and keeps the old mission
        t0 = time.monotonic()
        i = direct.mark()
        result = direct.upload(_mission(10), stop_after=3, timeout=4.0)
        assert result == mavlink.MAV_MISSION_OPERATION_CANCELLED
        print(f"interrupted upload cancelled after {time.monotonic() - t0:.2f} s")
        assert direct.wait("STATUSTEXT", lambda m: "timed out" in m.text, 0.5, since=i) is not None
        assert _same_mission(direct.download(timeout=10.0), items)
        # so does one the GCS cancels with MISSION_ACK
        i = direct.mark()
        direct.mav.mission_count_send(AP[0], AP[1], 5, 0)
        assert direct.wait("MISSION_REQUEST_INT", lambda m: m.seq == 0, 2.0, since=i) is not None
        direct.mav.mission_ack_send(AP[0], AP[1], mavlink.MAV_MISSION_OPERATION_CANCELLED, 0)
        assert direct.wait("STATUSTEXT", lambda m: "cancelled" in m.text, 2.0, since=i) is not None
        assert _same_mission(direct.download(timeout=10.0), items)
    finally:
        lossy.close()
        direct.close()
        relay.close()


def test_each_bad_item_gets_its_mission_result(gcs):
    assert gcs.wait_heartbeat(timeout=3.0) is not None
    good = _mission(4)
    assert gcs.upload(good, timeout=10) == mavlink.MAV_MISSION_ACCEPTED
    wp = good[1]
    bad = {
        "unsupported command (DO_JUMP)": (MissionItem(1, wp.frame, mavlink.MAV_CMD_DO_JUMP, param1=1, param2=2,
                                                      x=wp.x, y=wp.y), mavlink.MAV_MISSION_UNSUPPORTED),
        "frame LOCAL_NED": (MissionItem(1, mavlink.MAV_FRAME_LOCAL_NED, 16, x=1, y=1, z=-10),
                            mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
        "waypoint in frame MISSION": (MissionItem(1, mavlink.MAV_FRAME_MISSION, 16, x=wp.x, y=wp.y, z=10),
                                      mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
        "latitude 91": (MissionItem(1, 6, 16, x=910_000_000, y=wp.y, z=10), mavlink.MAV_MISSION_INVALID_PARAM5_X),
        "longitude 181": (MissionItem(1, 6, 16, x=wp.x, y=1_810_000_000, z=10), mavlink.MAV_MISSION_INVALID_PARAM6_Y),
        "altitude 20 km": (MissionItem(1, 6, 16, x=wp.x, y=wp.y, z=20000.0), mavlink.MAV_MISSION_INVALID_PARAM7),
        "negative hold": (MissionItem(1, 6, 16, param1=-1, x=wp.x, y=wp.y, z=10), mavlink.MAV_MISSION_INVALID_PARAM1),
    }
    for what, (item, expected) in bad.items():
        items = [good[0], item, good[2]]
        i = gcs.mark()
        result = gcs.upload(items, timeout=5)
        assert result == expected, (what, result)
        st = gcs.wait("STATUSTEXT", lambda m: "item 1 rejected" in m.text, 1.0, since=i)
        assert st is not None, what

    # too many items
    i = gcs.mark()
    gcs.mav.mission_count_send(AP[0], AP[1], 501, 0)
    ack = gcs.wait("MISSION_ACK", None, 2.0, since=i)
    assert ack is not None and ack.type == mavlink.MAV_MISSION_NO_SPACE

    # sequence error on upload: the out-of-sequence item is dropped and the expected one re-requested at once
    i = gcs.mark()
    gcs.mav.mission_count_send(AP[0], AP[1], len(good), 0)
    assert gcs.wait("MISSION_REQUEST_INT", lambda m: m.seq == 0, 2.0, since=i) is not None
    i = gcs.mark()
    t0 = time.monotonic()
    gcs.mav.send(good[2].to_msg(gcs.mav, *AP))
    req = gcs.wait(("MISSION_REQUEST_INT", "MISSION_ACK"), None, 2.0, since=i)
    assert req is not None and req.get_type() == "MISSION_REQUEST_INT" and req.seq == 0
    assert time.monotonic() - t0 < 0.2                               # not the 250 ms retry
    for it in good:                                                  # finish it properly
        gcs.mav.send(it.to_msg(gcs.mav, *AP))
        if it.seq < len(good) - 1:
            assert gcs.wait("MISSION_REQUEST_INT", lambda m, s=it.seq + 1: m.seq == s, 2.0, since=i) is not None
    assert gcs.wait("MISSION_ACK", None, 2.0, since=i).type == mavlink.MAV_MISSION_ACCEPTED
    # sequence error on download: a request beyond the mission
    i = gcs.mark()
    gcs.mav.mission_request_int_send(AP[0], AP[1], 99, 0)
    ack = gcs.wait("MISSION_ACK", None, 2.0, since=i)
    assert ack is not None and ack.type == mavlink.MAV_MISSION_INVALID_SEQUENCE

    # fence and rally are not supported, and the answers carry their mission_type
    i = gcs.mark()
    gcs.mav.mission_request_list_send(AP[0], AP[1], mavlink.MAV_MISSION_TYPE_FENCE)
    cnt = gcs.wait("MISSION_COUNT", lambda m: m.mission_type == mavlink.MAV_MISSION_TYPE_FENCE, 2.0, since=i)
    assert cnt is not None and cnt.count == 0
    gcs.mav.mission_count_send(AP[0], AP[1], 2, mavlink.MAV_MISSION_TYPE_RALLY)
    ack = gcs.wait("MISSION_ACK", lambda m: m.mission_type == mavlink.MAV_MISSION_TYPE_RALLY, 2.0, since=i)
    assert ack is not None and ack.type == mavlink.MAV_MISSION_UNSUPPORTED

    # none of the failures touched the mission
    assert _same_mission(gcs.download(timeout=10), good)


def test_every_command_gets_a_command_ack(gcs):
    assert gcs.wait_heartbeat(timeout=3.0) is not None
    assert gcs.upload(_square_items(), timeout=10) == mavlink.MAV_MISSION_ACCEPTED
    lat, lon = int(HOME.lat_deg * 1e7), int(HOME.lon_deg * 1e7)
    C = mavlink
    cases = [  # (command, params, expected result)
        # no SITL: no sensor frame, so the vehicle counts as on the ground and unchecked
        (C.MAV_CMD_COMPONENT_ARM_DISARM, (1,), C.MAV_RESULT_DENIED),          # pre-arm: no sensor frame yet
        (C.MAV_CMD_COMPONENT_ARM_DISARM, (1, 21196), C.MAV_RESULT_ACCEPTED),  # forced
        (C.MAV_CMD_COMPONENT_ARM_DISARM, (7,), C.MAV_RESULT_DENIED),
        (C.MAV_CMD_DO_SET_MODE, (CUSTOM, STANDBY), C.MAV_RESULT_ACCEPTED),
        (C.MAV_CMD_DO_SET_MODE, (CUSTOM | 128, 4, 1), C.MAV_RESULT_ACCEPTED),  # MAVSDK's READY: STANDBY
        (C.MAV_CMD_DO_SET_MODE, (CUSTOM, 9), C.MAV_RESULT_DENIED),
        (C.MAV_CMD_DO_SET_MODE, (0, STANDBY), C.MAV_RESULT_DENIED),           # no CUSTOM_MODE_ENABLED
        (C.MAV_CMD_DO_SET_MODE, (CUSTOM | 128, 4, 3), C.MAV_RESULT_DENIED),   # MAVSDK hold(): on the ground
        (C.MAV_CMD_DO_SET_MODE, (CUSTOM, NLLS), C.MAV_RESULT_DENIED),         # a law's old number (CTL_LAW now)
        (C.MAV_CMD_MISSION_START, (0, 0), C.MAV_RESULT_ACCEPTED),            # flown from the first frame
        (C.MAV_CMD_MISSION_START, (40, 0), C.MAV_RESULT_DENIED),
        (C.MAV_CMD_NAV_RETURN_TO_LAUNCH, (), C.MAV_RESULT_DENIED),            # on the ground
        (C.MAV_CMD_NAV_LOITER_UNLIM, (), C.MAV_RESULT_DENIED),
        (C.MAV_CMD_NAV_LAND, (), C.MAV_RESULT_DENIED),
        (C.MAV_CMD_DO_SET_STANDARD_MODE, (C.MAV_STANDARD_MODE_ORBIT,), C.MAV_RESULT_DENIED),
        (C.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, 0.5), C.MAV_RESULT_DENIED),  # below the load's clearance
        (C.MAV_CMD_DO_PAUSE_CONTINUE, (1,), C.MAV_RESULT_DENIED),             # nothing paused
        (C.MAV_CMD_DO_REPOSITION, (-1, 0, 0, math.nan, HOME.lat_deg, HOME.lon_deg, HOME.alt_m + 10),
         C.MAV_RESULT_DENIED),
        (C.MAV_CMD_DO_REPOSITION, (-1, 0, 0, 0, 95.0, 0.0, 10.0), C.MAV_RESULT_DENIED),
        (C.MAV_CMD_DO_SET_MISSION_CURRENT, (2,), C.MAV_RESULT_ACCEPTED),
        (C.MAV_CMD_SET_MESSAGE_INTERVAL, (C.MAVLINK_MSG_ID_ATTITUDE, 20000), C.MAV_RESULT_ACCEPTED),
        (C.MAV_CMD_SET_MESSAGE_INTERVAL, (C.MAVLINK_MSG_ID_HEARTBEAT, 20000), C.MAV_RESULT_DENIED),
        (C.MAV_CMD_GET_MESSAGE_INTERVAL, (C.MAVLINK_MSG_ID_ATTITUDE,), C.MAV_RESULT_ACCEPTED),
        (C.MAV_CMD_REQUEST_MESSAGE, (C.MAVLINK_MSG_ID_HOME_POSITION,), C.MAV_RESULT_ACCEPTED),
        (C.MAV_CMD_REQUEST_MESSAGE, (12345,), C.MAV_RESULT_UNSUPPORTED),
        (C.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, (1,), C.MAV_RESULT_ACCEPTED),
        (C.MAV_CMD_REQUEST_PROTOCOL_VERSION, (1,), C.MAV_RESULT_ACCEPTED),
        (C.MAV_CMD_GET_HOME_POSITION, (), C.MAV_RESULT_ACCEPTED),
        (C.MAV_CMD_USER_1, (), C.MAV_RESULT_UNSUPPORTED),                     # unknown
        (C.MAV_CMD_DO_JUMP, (1, 1), C.MAV_RESULT_UNSUPPORTED),                # known to MAVLink, not here
    ]
    follow = {C.MAV_CMD_GET_MESSAGE_INTERVAL: "MESSAGE_INTERVAL", C.MAV_CMD_REQUEST_MESSAGE: "HOME_POSITION",
              C.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: "AUTOPILOT_VERSION",
              C.MAV_CMD_REQUEST_PROTOCOL_VERSION: "PROTOCOL_VERSION", C.MAV_CMD_GET_HOME_POSITION: "HOME_POSITION"}
    t0 = time.monotonic()
    for cmd, p, expected in cases:
        ack, i = gcs.command(cmd, *p, tries=1, timeout=2.0)
        assert ack is not None, cmd
        assert ack.result == expected, (cmd, p, ack.result)
        assert (ack.target_system, ack.target_component) == (255, 190)
        if expected == C.MAV_RESULT_ACCEPTED and cmd in follow:
            assert gcs.wait(follow[cmd], timeout=1.0, since=i) is not None, cmd
        if cmd == C.MAV_CMD_DO_SET_MODE and expected == C.MAV_RESULT_ACCEPTED:
            assert gcs.wait_heartbeat(lambda m: m.custom_mode == STANDBY, 2.0, since=i) is not None
        if expected == C.MAV_RESULT_DENIED and cmd != C.MAV_CMD_MISSION_START:   # each refusal says why
            assert gcs.wait("STATUSTEXT", None, 1.0, since=i) is not None, cmd
    print(f"{len(cases)} COMMAND_LONG acknowledged in {(time.monotonic() - t0) * 1e3:.0f} ms")

    # COMMAND_INT: the same service
    ack, _ = gcs.command_int(C.MAV_CMD_DO_REPOSITION, C.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, -1, 0, 0, math.nan,
                             lat, lon, 10.0)
    assert ack.result == C.MAV_RESULT_DENIED                                   # on the ground
    ack, _ = gcs.command_int(C.MAV_CMD_DO_REPOSITION, C.MAV_FRAME_LOCAL_NED, x=1, y=1, z=1.0)
    assert ack.result == C.MAV_RESULT_DENIED
    ack, _ = gcs.command_int(C.MAV_CMD_USER_2, C.MAV_FRAME_GLOBAL_INT)
    assert ack.result == C.MAV_RESULT_UNSUPPORTED
    # SET_MODE message (no ACK by design): a refusal says why
    i = gcs.mark()
    gcs.mav.set_mode_send(AP[0], CUSTOM, HOLD)
    assert gcs.wait("STATUSTEXT", lambda m: "HOLD" in m.text, 2.0, since=i) is not None
    gcs.command(C.MAV_CMD_COMPONENT_ARM_DISARM, 0)                             # on the ground: no force needed

    # the interval took effect: ATTITUDE at 50 Hz, then off, then back to its default (10 Hz)
    def rate(kind, seconds=0.6):
        i = gcs.mark()
        gcs.pump(seconds)
        return len(gcs.since(i, kind)) / seconds
    assert rate("ATTITUDE") > 35
    gcs.command(C.MAV_CMD_SET_MESSAGE_INTERVAL, C.MAVLINK_MSG_ID_ATTITUDE, -1)
    gcs.pump(0.05)
    assert rate("ATTITUDE") == 0
    gcs.command(C.MAV_CMD_SET_MESSAGE_INTERVAL, C.MAVLINK_MSG_ID_ATTITUDE, 0)
    assert 6 < rate("ATTITUDE", 1.0) < 14


# ----------------------------------------------------------------------------- two ground stations

def test_two_ground_stations_see_telemetry_and_each_others_mode_change(tmp_path):
    a, b = Gcs(), Gcs()
    proc, log = _start_autopilot(tmp_path, "--sitl-port", str(free_port()),
                                 "--gcs", f"udpout:127.0.0.1:{a.port}", "--gcs", f"udpout:127.0.0.1:{b.port}")
    try:
        for g in (a, b):
            assert g.wait_heartbeat(timeout=5.0) is not None
        for g in (a, b):
            i = g.mark()
            g.pump(1.2)
            kinds = {m.get_type() for _, m in g.seen[i:]}
            assert {"HEARTBEAT", "ATTITUDE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "SYS_STATUS",
                    "VFR_HUD", "EXTENDED_SYS_STATE", "NAMED_VALUE_FLOAT"} <= kinds, kinds
        ib = b.mark()
        pv, _ = a.param_set("CTL_LAW", float(NLPT))                     # A switches the law
        assert pv is not None and pv.param_value == NLPT
        assert b.wait("PARAM_VALUE", lambda m: m.param_id == "CTL_LAW" and m.param_value == NLPT, 3.0, since=ib)
        assert b.wait("STATUSTEXT", lambda m: "law NLPT" in m.text, 3.0, since=ib) is not None
        ack, _ = a.command(mavlink.MAV_CMD_DO_SET_MODE, CUSTOM, STANDBY)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        # the command's ACK went to both links (one packed stream), addressed to A
        b.pump(0.3)
        acks = b.since(ib, "COMMAND_ACK")
        assert acks and all((m.target_system, m.target_component) == (255, 190) for m in acks)
        ia = a.mark()
        b.param_set("CTL_LAW", float(NLLS))
        assert a.wait("STATUSTEXT", lambda m: "law NLLS" in m.text, 3.0, since=ia) is not None
    finally:
        a.close()
        b.close()
        stop(proc)
    _no_traceback(log)


# ----------------------------------------------------------------------------- flight, with the SITL in lockstep

def _local(g, since):
    return [(m.time_boot_ms * 1e-3, m) for m in g.since(since, "LOCAL_POSITION_NED")]


def _wait_position(g, target, tol, since, timeout=40.0):
    """First LOCAL_POSITION_NED after ``since`` within ``tol`` m of ``target`` (NED); (sim s, msg) or None."""
    def near(m):
        return math.dist((m.x, m.y, m.z), target) <= tol and math.hypot(m.vx, m.vy) < 0.3 and abs(m.vz) < 0.3
    m = g.wait("LOCAL_POSITION_NED", near, timeout, since=since)
    return None if m is None else (m.time_boot_ms * 1e-3, m)


def _settled(g, arrival, seconds=3.0, timeout=15.0):
    """Mean NED position over ``seconds`` of sim time from 2 s after ``arrival``, and the samples."""
    t_a = arrival[0] + 2.0
    i = next(k for k in range(len(g.seen)) if g.seen[k][1] is arrival[1])
    assert g.wait("LOCAL_POSITION_NED", lambda m: m.time_boot_ms * 1e-3 >= t_a + seconds, timeout, since=i)
    pts = [(m.x, m.y, m.z) for t, m in _local(g, i) if t_a <= t <= t_a + seconds]
    mean = tuple(sum(c) / len(pts) for c in zip(*pts))
    return mean, pts


def _sim_now(g):
    m = g.wait("LOCAL_POSITION_NED", None, 2.0)
    return m.time_boot_ms * 1e-3


def test_fly_the_square_switch_law_in_flight_and_return_to_launch(tmp_path):
    sitl_port, gcs_port = free_port(), free_port()
    ap, ap_log = _start_autopilot(tmp_path, "--sitl-port", str(sitl_port), "--mode", "NLPT",
                                  "--gcs", f"udpin:127.0.0.1:{gcs_port}")
    sitl_log = tmp_path / "sitl.log"
    sitl = tiltrotor("sitl", "--port", str(sitl_port), "--duration", "1500", *AIR, stderr=open(sitl_log, "w"))
    g = Gcs(remote=("127.0.0.1", gcs_port))
    wall0 = time.monotonic()
    try:
        assert wait_for_text(sitl_log, "listening", 30) is not None
        hb = g.wait_heartbeat(lambda m: m.custom_mode == HOLD, timeout=10.0)     # airborne at the first frame
        assert hb is not None and hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        pv, _ = g.param_set("CTL_LAW", 0.0)                                     # read back: refused, still NLPT
        assert pv is not None and pv.param_value == NLPT
        for msg_id, us in ((mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20000),
                           (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 50000)):
            ack, _ = g.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, us)
            assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        square = _square_items()
        assert g.upload(square, timeout=10) == mavlink.MAV_MISSION_ACCEPTED
        assert g.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0].result == mavlink.MAV_RESULT_ACCEPTED
        ack, i0 = g.command(mavlink.MAV_CMD_MISSION_START, 0, 0)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        t_start = _sim_now(g)

        # NLPT flies the first leg (waypoint 1 is the start point, reached at once); NLLS the rest
        assert g.wait("MISSION_ITEM_REACHED", lambda m: m.seq == 2, 30.0, since=i0) is not None
        pv, i1 = g.param_set("CTL_LAW", float(NLLS))
        assert pv is not None and pv.param_value == NLLS
        t_switch = _sim_now(g)
        assert g.wait("STATUSTEXT", lambda m: "law NLLS" in m.text, 2.0, since=i1) is not None
        assert g.wait("MISSION_ITEM_REACHED", lambda m: m.seq == 5, 60.0, since=i0) is not None
        # the switch kept the mission: no mode change from it to the mission's end (the pair runs 30-40x, so the
        # rest of the square takes under a wall second, less than the 1 Hz heartbeat's period)
        texts = [m.text for m in g.since(i1, "STATUSTEXT")]
        done = texts.index("mission complete: holding")
        assert any("law NLLS" in t for t in texts[:done]) and not any(t.startswith("mode") for t in texts[:done])
        reached = [m.seq for m in g.since(i0, "MISSION_ITEM_REACHED")]
        t_done = _sim_now(g)
        assert reached == [1, 2, 3, 4, 5]
        assert [m.seq for m in g.since(i1, "MISSION_ITEM_REACHED")] == [3, 4, 5]       # switched mid-mission
        track = _local(g, i0)
        assert max(math.hypot(m.x, m.y) for _, m in track) > 2.0                      # it did fly the square
        assert all(abs(m.z + 10.0) < 1.0 for _, m in track)
        assert g.wait("MISSION_CURRENT", lambda m: m.mission_state == mavlink.MISSION_STATE_COMPLETE, 5.0,
                      since=i0) is not None
        assert g.wait_heartbeat(lambda m: m.custom_mode == HOLD, 5.0, since=i0) is not None   # then it holds

        # fly 3 m north and up to 12 m (DO_REPOSITION, COMMAND_INT): HOLD there, guided, not auto
        lat, lon, _ = enu_to_geodetic(0.0, 3.0, 0.0, home=HOME)
        ack, i2 = g.command_int(mavlink.MAV_CMD_DO_REPOSITION, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 1.0, 0, 0,
                                math.nan, int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)), 12.0)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        there = _wait_position(g, (3.0, 0.0, -12.0), 0.4, i2)
        assert there is not None, _local(g, i2)[-1:]
        hb = g.wait_heartbeat(None, 2.0, since=i2)
        assert hb.custom_mode == HOLD and hb.base_mode & mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_AUTO_ENABLED

        # QGroundControl's standard-modes way: DO_SET_STANDARD_MODE, then CURRENT_MODE names the standard mode
        ack, i25 = g.command(mavlink.MAV_CMD_DO_SET_STANDARD_MODE, mavlink.MAV_STANDARD_MODE_POSITION_HOLD)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        cm = g.wait("CURRENT_MODE", lambda m: m.intended_custom_mode == HOLD, 3.0, since=i25)
        assert cm is not None and cm.custom_mode == HOLD
        assert cm.standard_mode == mavlink.MAV_STANDARD_MODE_POSITION_HOLD

        # a parameter changes what the running loop does: RTL_ALT 13 -> the RTL climbs to 13 m, goes home, lands
        pv, _ = g.param_set("RTL_ALT", 13.0)
        assert pv is not None and pv.param_value == pytest.approx(13.0)
        ack, i3 = g.command(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        t_rtl = _sim_now(g)
        assert g.wait_heartbeat(lambda m: m.custom_mode == RTL, 2.0, since=i3) is not None
        landed = g.wait("EXTENDED_SYS_STATE", lambda m: m.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND, 60.0,
                        since=i3)
        assert landed is not None
        disarmed = g.wait_heartbeat(lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 10.0, since=i3)
        assert disarmed is not None and disarmed.custom_mode == STANDBY
        track = _local(g, i3)
        top = min(m.z for _, m in track)
        states = [m.landed_state for m in g.since(i3, "EXTENDED_SYS_STATE")]
        assert mavlink.MAV_LANDED_STATE_LANDING in states
        end = track[-1][1]
        wall = time.monotonic() - wall0
        print(f"flight: mission {t_done - t_start:.1f} s sim (law switch at +{t_switch - t_start:.1f} s), "
              f"reposition {there[0] - t_done:.1f} s, RTL to 13 m (top {-top:.2f} m) and landing "
              f"{track[-1][0] - t_rtl:.1f} s, landed at {end.x:+.2f},{end.y:+.2f},{-end.z:.2f} m; "
              f"{track[-1][0]:.1f} s sim in {wall:.1f} s wall")
        assert abs(-top - 13.0) < 0.3
        assert math.hypot(end.x, end.y) < 0.3 and -end.z < 0.4
    finally:
        g.close()
        stop(sitl)
        stop(ap)
    _no_traceback(ap_log, sitl_log)
    assert "crash" not in sitl_log.read_text().lower()

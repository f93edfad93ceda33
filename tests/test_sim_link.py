"""The SITL link contract: one SensorFrame through real MAVLink 2 bytes, fixes, the actuator scale, setpoints."""

import math
from dataclasses import replace

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from dynamics.params import load_vehicle
from mavlink_contract import frames, sim_link
from mavlink_contract import gps as gps_module
from mavlink_contract.geodesy import DEG_E7, MM_PER_M, deg_to_e7, field_home, m_to_mm
from mavlink_contract.wire import MESSAGES
from sitl.gps import DgpsEmulator, load_sensors

HOME = field_home()


def _through(msgs, sender=(1, 25), receiver=(1, 1)):
    a, b = sim_link.WireCodec(*sender), sim_link.WireCodec(*receiver)
    return b.unpack(a.pack(msgs))


def _frame(t=1.23, fixes=(), truth=None):
    rng = np.random.default_rng(4)
    return sim_link.SensorFrame.of(t=t, eta=rng.uniform(-1, 1, 3), omega_body=rng.uniform(-2, 2, 3),
                                alpha=rng.uniform(-0.5, 0.5, 2), alpha_dot=rng.uniform(-1, 1, 2),
                                gamma=rng.uniform(-0.5, 0.5, 2), gamma_dot=rng.uniform(-1, 1, 2),
                                fixes=tuple(fixes), truth=truth)


def test_a_sensor_frame_arrives_with_its_values_at_float32_precision():
    truth = np.linspace(-3, 3, 20)
    sent = _frame(truth=truth)
    codec = sim_link.WireCodec(1, 25)
    dec = sim_link.SensorFrameDecoder(HOME)
    got = [f for m in _through(sim_link.encode_sensor_frame(codec.mav, sent)) if (f := dec.feed(m)) is not None]
    assert len(got) == 1
    f = got[0]
    assert f.t == pytest.approx(sent.t, abs=1e-9)
    for name in ("eta", "omega_body", "alpha", "alpha_dot", "gamma", "gamma_dot"):
        a, b = getattr(f, name), getattr(sent, name)
        assert np.allclose(a, b, rtol=1.2e-7, atol=2e-7), name      # float32 on the wire (6e-8 relative)
    assert np.allclose(f.truth, truth, rtol=1.2e-7)


def test_fixes_ride_on_the_next_frame_in_enu_at_wire_precision():
    gps = DgpsEmulator(load_sensors(), seed=2)
    fixes = gps.sample(0.0, [1.0, 2.0, 10.0], [0.5, -0.2, 0.1])
    assert len(fixes) == 1
    codec = sim_link.WireCodec(1, 25)
    dec = sim_link.SensorFrameDecoder(HOME)
    frames = [f for m in _through(sim_link.encode_sensor_frame(codec.mav, _frame(t=0.0, fixes=fixes)))
              if (f := dec.feed(m)) is not None]
    (fix,) = frames[0].fixes
    assert np.allclose(fix.p_enu, fixes[0].p_enu, atol=0.012)       # degE7 (1.1 cm) and mm on the wire
    assert np.allclose(fix.v_enu, fixes[0].v_enu, atol=0.006)       # cm/s
    assert fix.t_validity == fixes[0].t_validity and fix.seq is None
    raw = dec.gps.last_raw_fields                                    # the GPS_RAW_INT, read when asked
    assert raw["satellites_visible"] == 12
    assert dict(raw) == fixes[0].gps_raw_int_fields() and len(raw) == 16    # what the ground station is sent
    with pytest.raises(KeyError):
        raw["vn"]                                                    # HIL_GPS's, not GPS_RAW_INT's


def test_malformed_and_implausible_data_is_dropped_and_counted():
    codec = sim_link.WireCodec(1, 25)
    dec = sim_link.SensorFrameDecoder(HOME)
    bad = _frame().with_readings(eta=np.array([math.nan, 0.0, 0.0]))
    assert all(dec.feed(m) is None for m in _through(sim_link.encode_sensor_frame(codec.mav, bad)))
    assert dec.rejected == 2                        # the NaN attitude, then the frame without one
    far = replace(DgpsEmulator(load_sensors(), seed=0).sample(0.0, [0, 0, 10], [0, 0, 0])[0],
                  lat_deg=HOME.lat_deg + 2.0)       # ~220 km from home
    frames = [f for m in _through(sim_link.encode_sensor_frame(codec.mav, _frame(t=0.5, fixes=[far])))
              if (f := dec.feed(m)) is not None]
    assert frames[0].fixes == () and dec.gps.rejected == 1


@pytest.mark.parametrize("thrust_max", [17.0, 20.0])
def test_the_actuator_scale_is_the_vehicles_limits_on_both_ends(thrust_max):
    """--set vehicle.thrust_max=20 reaches the plant through the wire (before: clipped at a fixed 17 N)."""
    params = replace(load_vehicle(), thrust_max=thrust_max)
    scale = sim_link.ActuatorScale.of(params)
    codec = sim_link.WireCodec(1, 1)
    u = np.array([19.0, 3.0, 0.4, -0.7])
    (msg,) = _through([sim_link.encode_actuators(codec.mav, 2.5, u, scale)])
    t, back = sim_link.decode_actuators(msg, scale)
    assert t == pytest.approx(2.5)
    assert back[0] == pytest.approx(min(19.0, thrust_max), rel=1e-6)
    assert np.allclose(back[1:], u[1:], rtol=1e-6)


def test_setpoint_yaw_is_wrapped_on_the_wire_and_unwrapped_in_the_log():
    codec = sim_link.WireCodec(1, 1)
    psi_prev = 3.0
    for psi in (3.1, 3.3, 4.0, 6.0):                # through +pi: the wire wraps, the reader stays continuous
        (msg,) = _through([sim_link.encode_position_target(codec.mav, 1.0, [1, 2, 3], [0, 0, 0], psi)])
        assert -math.pi < msg.yaw <= math.pi
        pos, got = sim_link.decode_position_target(msg, psi_near=psi_prev)
        assert got == pytest.approx(psi, abs=1e-6) and np.allclose(pos, [1, 2, 3])
        psi_prev = got


# ---------------------------------------------------------------------------- the thin codec of the endpoints

def _same_bits(a, b) -> bool:
    return np.asarray(a, float).tobytes() == np.asarray(b, float).tobytes()


def _pymavlink_parser():
    p = mavlink.MAVLink(None)
    p.robust_parsing = True
    return p


def test_the_endpoints_datagrams_are_mavlink_2_that_pymavlink_reads_the_same():
    """Frames (fixes, barometer, truth) and answers as the endpoints send them: pymavlink parses every byte into
    the messages our decoder gives, with the same values, and the frame decoder builds the same frame from both."""
    gps = DgpsEmulator(load_sensors(), seed=5)
    sitl, ap = sim_link.WireCodec(sim_link.SITL_SYSID, sim_link.SITL_COMPID), sim_link.WireCodec(1, 1)
    ours, theirs = sim_link.SensorFrameDecoder(HOME), sim_link.SensorFrameDecoder(HOME)
    parser = _pymavlink_parser()
    rng = np.random.default_rng(11)
    n_fixes = 0
    for k in range(60):
        t = round(0.01 * k, 2)
        fixes = gps.sample(t, rng.normal(0, 20, 3), rng.normal(0, 2, 3))
        frame = replace(_frame(t=t, fixes=fixes, truth=rng.normal(size=20) if k % 3 == 0 else None),
                        pressure_hpa=float(rng.uniform(850, 1000)))
        data = sitl.pack(sim_link.encode_sensor_frame(MESSAGES, frame))
        want = parser.parse_buffer(bytearray(data))
        got = ap.unpack(data)
        assert parser.buf_len() == 0 and [m.get_type() for m in want] == [m.get_type() for m in got]
        assert all(m.get_type() != "BAD_DATA" for m in want)
        for a, b in zip(want, got):
            assert a.get_msgbuf()[0] == mavlink.PROTOCOL_MARKER_V2
            assert all(_same_bits(getattr(a, f), getattr(b, f)) for f in a.get_fieldnames()
                       if not isinstance(getattr(a, f), str))
        (fa,) = [f for f in map(theirs.feed, want) if f is not None]
        (fb,) = [f for f in map(ours.feed, got) if f is not None]
        for name in ("eta", "omega_body", "alpha", "alpha_dot", "gamma", "gamma_dot"):
            assert _same_bits(getattr(fa, name), getattr(fb, name)) and getattr(fb, name).shape == getattr(fa, name).shape
        assert fa.t == fb.t == pytest.approx(t, abs=1e-9) and _same_bits(fa.pressure_hpa, fb.pressure_hpa)
        assert fa.fixes == fb.fixes
        assert (fa.truth is None) == (fb.truth is None) and (fa.truth is None or _same_bits(fa.truth, fb.truth))
        n_fixes += len(fb.fixes)
        scale = sim_link.ActuatorScale()
        u = rng.normal(8, 4, 4)
        answer = [sim_link.encode_position_target(MESSAGES, t, rng.normal(size=3), rng.normal(size=3), 7 * rng.normal()),
                  sim_link.encode_local_position(MESSAGES, t, rng.normal(size=3), rng.normal(size=3)),
                  sim_link.encode_actuators(MESSAGES, t, u, scale)]
        data = ap.pack(answer)
        want, got = parser.parse_buffer(bytearray(data)), sitl.unpack(data)
        assert [m.get_type() for m in want] == [m.get_type() for m in got] == \
            ["POSITION_TARGET_LOCAL_NED", "LOCAL_POSITION_NED", "HIL_ACTUATOR_CONTROLS"]
        ta, ua = sim_link.decode_actuators(want[2], scale)
        tb, ub = sim_link.decode_actuators(got[2], scale)
        assert ta == tb == pytest.approx(t, abs=1e-9) and _same_bits(ua, ub)
        pa, pb = sim_link.decode_position_target(want[0], 0.3), sim_link.decode_position_target(got[0], 0.3)
        assert _same_bits(pa[0], pb[0]) and _same_bits(pa[1], pb[1])
    assert n_fixes >= 5 and ours.rejected == theirs.rejected == 0


def test_the_inlined_frame_maps_are_the_frames_modules_bit_for_bit():
    """sim_link's yaw wrap and NED floats are frames.yaw_enu_to_ned / yaw_ned_to_enu / enu_to_ned_floats exactly."""
    rng = np.random.default_rng(2)
    values = list(rng.uniform(-20, 20, 2000)) + [k * math.pi / 2 for k in range(-9, 10)] + [0.0, -0.0, 1e-300, 1e5]
    for psi in values:
        assert _same_bits(sim_link._wrap_pi(math.pi / 2 - psi), frames.yaw_enu_to_ned(psi))
        assert _same_bits(sim_link._wrap_pi(math.pi / 2 - psi), frames.yaw_ned_to_enu(psi))
        near = float(rng.uniform(-10, 10))
        got = sim_link.decode_position_target(
            sim_link.WireCodec(1, 1).unpack(sim_link.WireCodec(1, 1).pack(
                [sim_link.encode_position_target(MESSAGES, 1.0, [1, 2, 3], [0, 0, 0], psi)]))[0], near)[1]
        (msg,) = _pymavlink_parser().parse_buffer(bytearray(sim_link.WireCodec(1, 1).pack(
            [sim_link.encode_position_target(MESSAGES, 1.0, [1, 2, 3], [0, 0, 0], psi)])))
        assert _same_bits(got, frames.yaw_ned_to_enu(msg.yaw, near)) and type(got) is float
    v = rng.normal(size=3)
    assert sim_link._ned_floats(v) == frames.enu_to_ned_floats(v) == sim_link._ned_floats(list(v))


def test_fix_integers_are_the_geodesy_encodings():
    """gps._wire_int (round half to even) is geodesy.deg_to_e7 / m_to_mm, ties and range errors included."""
    rng = np.random.default_rng(3)
    for deg in list(rng.uniform(-180, 180, 3000)) + [0.5e-7, 1.5e-7, 2.5e-7, -0.5e-7, 214.7483647, 12.25e-7]:
        assert gps_module._wire_int(deg, DEG_E7, deg_to_e7) == deg_to_e7(deg)
    for m in list(rng.uniform(-500, 9000, 3000)) + [0.0005, 0.0015, 0.0025, -0.0005, 2147483.647]:
        assert gps_module._wire_int(m, MM_PER_M, m_to_mm) == m_to_mm(m)
    for bad in (math.nan, math.inf, 2147483.6485, -3e6):
        with pytest.raises(ValueError):
            gps_module._wire_int(bad, MM_PER_M, m_to_mm)


# ---------------------------------------------------------------------------- values as received (offline runner)

def _frame_as_messages_give(frame, dec):
    """The frame (or None) and the rejections the message path gives for ``frame`` through real bytes."""
    out = [f for m in _through(sim_link.encode_sensor_frame(sim_link.WireCodec(1, 25).mav, frame))
           if (f := dec.feed(m)) is not None]
    assert len(out) <= 1
    return out[0] if out else None


def _same_frame(a, b) -> bool:
    if a is None or b is None:
        return a is b
    arrays = ("eta", "omega_body", "alpha", "alpha_dot", "gamma", "gamma_dot")
    return (a.t == b.t and all(getattr(a, n).tobytes() == getattr(b, n).tobytes() for n in arrays)
            and (a.truth is None) == (b.truth is None) and (a.truth is None or a.truth.tobytes() == b.truth.tobytes())
            and np.array([a.pressure_hpa]).tobytes() == np.array([b.pressure_hpa]).tobytes() and a.fixes == b.fixes)


def _edited(frame, changes: dict):
    """``frame`` with an EDGE_FRAMES entry's readings (``with_readings``) and other fields (``replace``) changed."""
    parts = {k: v for k, v in changes.items() if k in sim_link.READING_NAMES}
    rest = {k: v for k, v in changes.items() if k not in parts}
    return replace(frame.with_readings(**parts) if parts else frame, **rest)


EDGE_FRAMES = {
    "plain": {},
    "with truth": {"truth": np.linspace(-3.3, 3.1, 20)},
    "truth with a NaN": {"truth": np.r_[np.zeros(19), np.nan]},
    "NaN attitude": {"eta": np.array([math.nan, 0.0, 0.0])},
    "infinite rate": {"omega_body": np.array([0.0, math.inf, 0.0])},
    "NaN servo": {"alpha": np.array([0.1, math.nan])},
    "NaN attitude and servo": {"eta": np.array([0.0, math.nan, 0.0]), "gamma_dot": np.array([math.inf, 0.0])},
    "no pressure": {"pressure_hpa": math.nan},
    "pressure out of range": {"pressure_hpa": 1500.0},
    "pressure": {"pressure_hpa": 1001.234567},
    "yaw across the wrap": {"eta": np.array([0.1, -0.2, math.pi / 2 + math.pi - 1e-9])},
    "subnormal float32": {"alpha_dot": np.array([1e-40, -3e-45])},
    "t off the 10 ms grid": {"t": 7.0000004},
    "t whose microseconds and milliseconds disagree": {"t": 0.0014995000000001704},
    "t beyond the compiled time range": {"t": 5000000000.0123},
    "pressure zero": {"pressure_hpa": 0.0},
}


@pytest.mark.parametrize("name", EDGE_FRAMES)
def test_a_frame_received_as_values_is_the_frame_its_messages_give(name):
    frame = _edited(_frame(t=3.21, truth=None), EDGE_FRAMES[name])
    by_messages, by_values = sim_link.SensorFrameDecoder(HOME), sim_link.SensorFrameDecoder(HOME)
    expected = _frame_as_messages_give(frame, by_messages)
    got = by_values.received(frame)
    assert _same_frame(got, expected), name
    assert by_values.rejected == by_messages.rejected


def test_a_frames_readings_are_views_of_its_one_vector_and_a_replaced_reading_makes_a_new_frame():
    frame = _frame()
    v = frame.readings
    assert v.shape == (14,) and v.dtype == np.float64
    for name, part in zip(sim_link.READING_NAMES, sim_link.READING_PARTS):
        got = getattr(frame, name)
        assert got.base is v and got.tolist() == v[part].tolist(), name
    before = v.copy()
    moved = frame.with_readings(eta=[0.1, -0.2, 0.3], gamma_dot=(1.0, 2.0))
    assert frame.readings.tobytes() == before.tobytes()             # the old frame is a value: unchanged
    assert moved.readings.tolist() == [0.1, -0.2, 0.3] + before[3:12].tolist() + [1.0, 2.0]
    assert (moved.t, moved.fixes, moved.truth) == (frame.t, frame.fixes, frame.truth)
    with pytest.raises(ValueError, match="3, 3, 2, 2, 2, 2 values, got 2, 3, 2, 2, 2, 2"):
        sim_link.SensorFrame.of(0.0, [0.0, 0.0], np.zeros(3), *[np.zeros(2)] * 4)
    with pytest.raises(TypeError, match="no reading omega"):
        frame.with_readings(omega=np.zeros(3))
    with pytest.raises(ValueError, match="readings hold 14 values"):
        sim_link.SensorFrameDecoder(HOME).received(sim_link.SensorFrame(0.0, np.zeros(13)))


def test_a_value_too_large_for_float32_fails_the_same_way_on_both_paths():
    frame = _frame().with_readings(omega_body=np.array([0.0, 1e39, 0.0]))
    with pytest.raises(OverflowError) as by_messages:
        _frame_as_messages_give(frame, sim_link.SensorFrameDecoder(HOME))
    with pytest.raises(OverflowError) as by_values:
        sim_link.SensorFrameDecoder(HOME).received(frame)
    assert str(by_values.value) == str(by_messages.value)


def test_fixes_fed_as_messages_ride_on_the_frame_received_as_values():
    gps = DgpsEmulator(load_sensors(), seed=2)
    fixes = gps.sample(0.0, [1.0, 2.0, 10.0], [0.5, -0.2, 0.1])
    frame = _frame(t=0.0, fixes=fixes)
    by_messages, by_values = sim_link.SensorFrameDecoder(HOME), sim_link.SensorFrameDecoder(HOME)
    expected = _frame_as_messages_give(frame, by_messages)
    for m in _through(sim_link.encode_fixes(MESSAGES, frame.fixes)):
        assert by_values.feed(m) is None
    got = by_values.received(frame)
    assert len(got.fixes) == 1 and _same_frame(got, expected)
    assert by_values.received(replace(frame, t=0.01, fixes=())).fixes == ()      # taken once


def _answer_values(rng, n=400):
    """Random answers, then the awkward ones: clipped, NaN and infinite inputs, NaN and huge positions and yaws."""
    cases = [(rng.uniform(-30, 30, 4), rng.uniform(-50, 50, 3), rng.uniform(-5, 5, 3), rng.uniform(-10, 10))
             for _ in range(n)]
    z3 = np.zeros(3)
    cases += [(np.array([math.nan, 1.0, -math.inf, math.inf]), z3, z3, 0.0),
              (np.array([17.0, 0.0, 1.0, -1.0]), np.array([math.nan, 0, 0]), z3, 1.0),
              (np.array([-0.0, 0.0, -0.0, 0.0]), np.array([1e30, -1e30, 3e38]), z3, math.nan),
              (np.zeros(4), np.array([0.0, math.inf, 0.0]), z3, math.inf),
              (np.zeros(4), np.array([1e-40, 2.0, 3.0]), np.array([1e-45, 0, 0]), 1e-9)]
    return cases


def test_an_answer_received_as_values_is_what_its_messages_give():
    scale = sim_link.ActuatorScale(17.0, 1.0)
    rng = np.random.default_rng(7)
    psi_near = 0.3
    for k, (u, pos, vel, psi) in enumerate(_answer_values(rng)):
        t = float(rng.integers(0, 100000)) * 0.01
        with_reference = k % 5 != 0
        answer = sim_link.Answer(t, u, pos if with_reference else None, vel if with_reference else None,
                                 psi if with_reference else math.nan, pos + 1.0, vel)
        sent = [sim_link.encode_local_position(MESSAGES, t, pos + 1.0, vel), sim_link.encode_actuators(MESSAGES, t, u, scale)]
        if with_reference:
            sent.insert(0, sim_link.encode_position_target(MESSAGES, t, pos, vel, psi))
        *target_msg, position_msg, command_msg = _through(sent, sender=(1, 1), receiver=(1, 25))
        got_target, got_position, t_val, u_val = sim_link.received_answer(answer, scale, psi_near=psi_near)
        if not with_reference:
            assert got_target is None
        else:
            expected_target = sim_link.decode_position_target(target_msg[0], psi_near=psi_near)
            assert (got_target is None) == (expected_target is None)
            if got_target is not None:
                assert got_target[0].tobytes() == expected_target[0].tobytes()
                assert np.array([got_target[1]]).tobytes() == np.array([expected_target[1]]).tobytes()
        expected_position = sim_link.decode_local_position(position_msg)
        assert (got_position is None) == (expected_position is None)
        assert got_position is None or got_position.tobytes() == expected_position.tobytes()
        t_msg, u_msg = sim_link.decode_actuators(command_msg, scale)
        assert t_val == t_msg and u_val.tobytes() == u_msg.tobytes()


def test_an_answer_too_large_for_float32_fails_the_same_way_on_both_paths():
    scale = sim_link.ActuatorScale(17.0, 1.0)
    big = np.array([0.0, 0.0, 1e39])
    with pytest.raises(OverflowError) as by_messages:
        _through([sim_link.encode_local_position(MESSAGES, 1.0, big, np.zeros(3))])
    with pytest.raises(OverflowError) as by_values:
        sim_link.received_answer(sim_link.Answer(1.0, np.zeros(4), None, None, math.nan, big, np.zeros(3)), scale)
    assert str(by_values.value) == str(by_messages.value)


@pytest.mark.parametrize("kwargs", [{"scenario": "square-lkfui"}, {"scenario": "square", "estimator": "truth"},
                                    {"scenario": "gps"}, {"mission": "missions/square.plan", "duration": 30.0}],
                         ids=["lkfui", "truth", "gps-outage", "mission-cycle"])
def test_the_offline_runner_flies_the_same_log_by_values_as_by_messages(kwargs, monkeypatch):
    """The runner's default link (the frame's and the answer's values) against every message as an object."""
    import sim.runner as runner
    from benchmarks.regression_logs import arrays, fly

    by_values = arrays(fly(kwargs))
    build = runner.build_flight

    def through_messages(plan):
        flight = build(plan)
        flight.through_messages = True
        return flight

    monkeypatch.setattr(runner, "build_flight", through_messages)
    by_messages = arrays(fly(kwargs))
    assert by_values.keys() == by_messages.keys() and len(by_values["t"]) > 2000
    for key, a in by_values.items():
        assert a.tobytes() == by_messages[key].tobytes(), key


def _awkward_doubles(rng) -> np.ndarray:
    """Doubles around everything float32 rounding and the pi wrap can get wrong: zeros, subnormals, ties, the
    range's edge, infinities, NaNs, multiples of pi and their neighbours."""
    k = np.arange(-40, 41, dtype=float)
    edges = [0.0, -0.0, math.inf, -math.inf, math.nan, -math.nan, 3.4028234663852886e38, 3.4028235677973362e38,
             3.4028235677973366e38, -3.4028235677973366e38, 1.401298464324817e-45, 7.006492321624085e-46,
             7.1e-46, 1e-40, 5e-324, 1e300, -1e300, 1.0 + 2.0 ** -24, 1.0 + 3 * 2.0 ** -24]
    return np.concatenate([rng.normal(0, 1, 20000), rng.uniform(-20, 20, 20000), rng.normal(0, 1e30, 5000),
                           rng.normal(0, 1e-40, 5000), np.array(edges), k * math.pi, k * math.pi / 2,
                           np.nextafter(k * math.pi, math.inf), np.nextafter(k * math.pi, -math.inf)])


def test_the_compiled_wire_rounds_and_wraps_as_the_messages_packing_and_python_do():
    """wire_values' float32 rounding against struct's "f" (the messages' packing), overflow included, and its
    compiled pi wrap against the Python one, bit for bit, one value at a time through the frame kernel."""
    import struct
    from mavlink_contract import wire_values as wv

    f32 = struct.Struct("<f")
    values = _awkward_doubles(np.random.default_rng(11))
    none = np.empty(0)
    out = np.empty(wv.F_LEN)
    for x in values.tolist():
        readings = np.zeros(14)
        readings[0] = x
        status = wv.frame_as_received(readings, 0.0, math.nan, none, out)
        try:
            expected = f32.unpack(f32.pack(x))[0]
        except OverflowError:
            assert status & wv.OVERFLOW, x
            continue
        assert not status & wv.OVERFLOW, x
        assert struct.pack("<d", out[0]) == struct.pack("<d", expected), x
        assert bool(status & wv.ATTITUDE_NONFINITE) == (not math.isfinite(expected)), x
    out_wrap = np.empty(wv.F_LEN)
    for x in values.tolist():
        readings = np.zeros(14)
        readings[2] = x
        wv.frame_as_received(readings, 0.0, math.nan, none, out_wrap)
        sent = wv.wrap_pi(math.pi / 2 - x)
        try:
            received = f32.unpack(f32.pack(sent))[0]
        except OverflowError:
            continue
        expected = wv.wrap_pi(math.pi / 2 - received)
        assert struct.pack("<d", out_wrap[2]) == struct.pack("<d", expected), x

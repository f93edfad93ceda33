"""The SITL link contract: one SensorFrame through real MAVLink 2 bytes, fixes, the actuator scale, setpoints."""

import math
from dataclasses import replace

import numpy as np
import pytest

from dynamics.params import load_vehicle
from mavlink_contract import sim_link
from mavlink_contract.geodesy import field_home
from sitl.gps import DgpsEmulator, load_sensors

HOME = field_home()


def _through(msgs, sender=(1, 25), receiver=(1, 1)):
    a, b = sim_link.WireCodec(*sender), sim_link.WireCodec(*receiver)
    return b.unpack(a.pack(msgs))


def _frame(t=1.23, fixes=(), truth=None):
    rng = np.random.default_rng(4)
    return sim_link.SensorFrame(t=t, eta=rng.uniform(-1, 1, 3), omega_body=rng.uniform(-2, 2, 3),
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
    assert dec.gps.last_raw_fields["satellites_visible"] == 12


def test_malformed_and_implausible_data_is_dropped_and_counted():
    codec = sim_link.WireCodec(1, 25)
    dec = sim_link.SensorFrameDecoder(HOME)
    bad = replace(_frame(), eta=np.array([math.nan, 0.0, 0.0]))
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

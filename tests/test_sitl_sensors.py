"""The SITL's sensor fill: readings of the true state, white noise from the vehicle's own seeded stream."""

import numpy as np
import pytest

from dynamics.kinematics import euler_rate_matrix
from sim.runner import plan_config
from sitl.vehicle import SitlVehicle

NOISY = ["sitl.attitude_sigma_rad=0.01", "sitl.gyro_sigma_rad_s=0.02", "sitl.servo_sigma_rad=0.0",
         "sitl.servo_rate_sigma_rad_s=0.05", "sitl.load_sigma_rad=0.0", "sitl.load_rate_sigma_rad_s=0.1"]


@pytest.mark.parametrize("overrides", [[], NOISY], ids=["exact", "noisy"])
def test_readings_are_the_state_plus_one_draw_per_noisy_reading_in_frame_order(overrides):
    """One normal draw over the noisy readings equals one draw per reading in frame order (eta, body rates,
    alpha, alpha_dot, gamma, gamma_dot; a reading without noise draws nothing): the stream of seed
    [seed, 7] is the one every earlier log was flown with, bit for bit, also across the blocks of 256 frames the
    SITL draws at once."""
    conf = plan_config(overrides, **{"sitl.spawn": "air"})
    v = SitlVehicle(conf.vehicle, conf.sitl, conf.gps, seed=3)
    ref = np.random.default_rng(np.random.SeedSequence([3, 7]))
    c = conf.sitl
    rng = np.random.default_rng(0)
    for _ in range(2 * SitlVehicle._DRAW_BLOCK + 88):
        x = v.plant.state.x
        x[:] = x + rng.normal(0.0, 0.05, 20)
        frame = v.sensors()
        expected = [(x[3:6], c.attitude_sigma_rad), (euler_rate_matrix(x[3], x[4]) @ x[13:16], c.gyro_sigma_rad_s),
                    (x[6:8], c.servo_sigma_rad), (x[16:18], c.servo_rate_sigma_rad_s), (x[8:10], c.load_sigma_rad),
                    (x[18:20], c.load_rate_sigma_rad_s)]
        got = [frame.eta, frame.omega_body, frame.alpha, frame.alpha_dot, frame.gamma, frame.gamma_dot]
        for g, (value, sigma) in zip(got, expected):
            want = value + ref.normal(0.0, sigma, value.shape) if sigma > 0 else value
            assert np.array_equal(g, want)
        assert frame.truth is x            # the plant's state itself: a step replaces it, never writes into it
        v.t += 0.01


def test_barometer_noise_is_one_draw_per_reading_of_its_own_stream():
    """The barometer's pressure is the ISA pressure at home + z + one normal draw per frame of the stream of seed
    [seed, 11] (drawn in blocks: the same values as one call per reading, past a block's end)."""
    from mavlink_contract.geodesy import isa_pressure_hpa

    conf = plan_config([], **{"sitl.spawn": "air"})
    v = SitlVehicle(conf.vehicle, conf.sitl, conf.gps, seed=5)
    ref = np.random.default_rng(np.random.SeedSequence([5, 11]))
    sigma = conf.gps.baro_sigma3_m / 3.0
    assert sigma > 0
    for _ in range(2 * SitlVehicle._DRAW_BLOCK + 7):
        x = v.plant.state.x
        want = isa_pressure_hpa(conf.gps.home_alt_m + x[2] + ref.normal(0.0, sigma))
        assert v.sensors().pressure_hpa == want
        v.t += 0.01

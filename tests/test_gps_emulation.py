"""Emulated 10 Hz DGPS and known-force noise (thesis section 5.5)."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from dynamics.config import ParamError
from mavlink_contract.geodesy import Home, geodetic_to_enu
from autopilot.estimation.force_noise import ForceNoise
from sitl.gps import GPS_FIX_TYPE_DGPS, DgpsEmulator, GpsFix, SensorParams, load_sensors

P0 = np.array([3.0, -4.0, 10.0])
V0 = np.zeros(3)


def _params(**kw) -> SensorParams:
    return dataclasses.replace(load_sensors(), **kw)


def _run(emu, t_end, dt_steps=100, p=P0, v=V0):
    """Step the emulator on a 1/dt_steps grid from 0 to t_end (integer step counter)."""
    out = []
    for i in range(int(round(t_end * dt_steps)) + 1):
        out += emu.sample(i / dt_steps, p, v)
    return out


def test_default_file_matches_thesis():
    s = load_sensors()
    assert s.rate_hz == 10.0 and s.pos_sigma3_m == 1.5 and s.vel_sigma3_m_s == 0.1 and s.force_sigma3_n == 1.0
    assert s.pos_sigma_m == 0.5 and s.home == Home()
    # every line of the file documents units and source
    for line in Path(s.source).read_text().splitlines():
        if line and not line.startswith("#"):
            assert "#" in line and "," in line.split("#", 1)[1], line


def test_noise_statistics():
    emu = DgpsEmulator(seed=11)
    fixes = emu.sample(0.0, P0, V0) + emu.sample(1999.9, P0, V0)  # 20000 fixes in one batch
    assert len(fixes) == 20000
    dp = np.array([f.p_enu for f in fixes]) - P0
    dv = np.array([f.v_enu for f in fixes]) - V0
    for d, sigma in ((dp, 1.5 / 3), (dv, 0.1 / 3)):
        assert np.all(np.abs(d.std(axis=0) / sigma - 1) < 0.05), d.std(axis=0)
        assert np.all(np.abs(d.mean(axis=0)) < 4 * sigma / math.sqrt(len(d)))
    assert abs(np.corrcoef(dp[:, 0], dp[:, 1])[0, 1]) < 0.03     # independent axes
    assert abs(np.corrcoef(dp[:-1, 0], dp[1:, 0])[0, 1]) < 0.03   # white in time
    f = fixes[0]
    assert (f.h_acc_m, f.v_acc_m, f.vel_acc_m_s) == (0.5, 0.5, pytest.approx(0.1 / 3))
    assert f.fix_type == GPS_FIX_TYPE_DGPS == 4 and f.satellites_visible == 12


def test_geodetic_fields_agree_with_enu():
    emu = DgpsEmulator(seed=1)
    for f in emu.sample(0.0, [1500.0, -800.0, 30.0], V0) + emu.sample(0.5, [1500.0, -800.0, 30.0], V0):
        assert np.allclose(geodetic_to_enu(f.lat_deg, f.lon_deg, f.alt_m, emu.home), f.p_enu, atol=1e-6)


def test_cadence_exact_10hz_no_drift_over_1000s():
    emu = DgpsEmulator(_params(pos_sigma3_m=0.0, vel_sigma3_m_s=0.0), seed=0)
    fixes = _run(emu, 1000.0)
    assert len(fixes) == 10001
    assert [f.seq for f in fixes] == list(range(10001))
    assert all(f.t_validity == k / 10 for k, f in enumerate(fixes))  # exact, from the integer k
    assert all(f.time_usec == 100_000 * k for k, f in enumerate(fixes))
    assert fixes[-1].t_validity == 1000.0
    acc = 0.0
    for _ in range(10000):
        acc += 0.1
    assert acc != 1000.0  # what float accumulation would have given instead
    # the sim step landing on the grid means each fix carries the true state at t_k
    assert all(f.p_enu == tuple(P0) for f in fixes)


def test_cadence_independent_of_step_and_call_pattern():
    # batched draws (several fixes due in one call) equal one-at-a-time draws
    prm = _params(dropout_prob=0.3)
    a = _run(DgpsEmulator(prm, seed=5), 20.0, dt_steps=100)
    b = _run(DgpsEmulator(prm, seed=5), 20.0, dt_steps=1000)
    emu = DgpsEmulator(prm, seed=5)
    c = emu.sample(0.0, P0, V0) + emu.sample(7.05, P0, V0) + emu.sample(20.0, P0, V0)
    assert a == b == c and 100 < len(a) < 201


def test_sampling_the_state_between_fixes_gives_what_sampling_every_step_gives():
    """sample_state, which skips the work between fixes, against sample on every step: the same fixes on the same
    steps, with latency, dropouts, an outage, a reset and irregular steps."""
    prm = _params(dropout_prob=0.3, latency_s=0.137, outages=((3.0, 4.5),))
    every, skipping = DgpsEmulator(prm, seed=9), DgpsEmulator(prm, seed=9)
    rng = np.random.default_rng(4)
    x = np.zeros(20)
    t, delivered = 0.0, 0
    for step in range(3000):
        if step == 1500:
            every.reset()
            skipping.reset()
            t = 0.0
        x[0:3], x[10:13] = rng.normal(size=3), rng.normal(size=3)
        want = every.sample(t, x[0:3].copy(), x[10:13].copy())
        got = skipping.sample_state(t, x)
        assert got == tuple(want), (step, t)
        delivered += len(got)
        t += float(rng.choice([0.01, 0.003, 0.1, 0.0]))
    assert delivered > 300
    skipping.sample_state(t, x)
    with pytest.raises(ValueError, match="backwards"):
        skipping.sample_state(t - 0.005, x)


def test_draws_taken_in_blocks_are_the_streams_drawn_fix_by_fix():
    # 601 fixes, past two blocks of DgpsEmulator._DRAW_BLOCK: each fix's 6 normals and its dropout uniform are
    # the streams' next values, as drawing standard_normal((1, 6)) and random(1) per fix gives them
    from runtime.seeding import seeded_stream
    from sitl.gps import _STREAM_GPS_DROP, _STREAM_GPS_NOISE

    prm = _params(dropout_prob=0.3)
    emu = DgpsEmulator(prm, seed=7)
    fixes = emu.sample(0.0, P0, V0) + emu.sample(29.95, P0, V0)      # 300 fixes in one call
    for i in range(3000, 6001):
        fixes += emu.sample(i / 100, P0, V0)
    noise, drop = seeded_stream(7, _STREAM_GPS_NOISE), seeded_stream(7, _STREAM_GPS_DROP)
    expected = []
    for k in range(601):
        z, kept = noise.standard_normal((1, 6))[0], drop.random(1)[0] >= 0.3
        if kept:
            expected.append((k, tuple((P0 + z[:3] * prm.pos_sigma_m).tolist()),
                             tuple((V0 + z[3:] * prm.vel_sigma_m_s).tolist())))
    assert 360 < len(expected) < 480 and emu.fixes_taken == 601
    assert [(f.seq, f.p_enu, f.v_enu) for f in fixes] == expected


def test_fix_uses_state_extrapolated_to_time_of_validity():
    emu = DgpsEmulator(_params(pos_sigma3_m=0.0, vel_sigma3_m_s=0.0), seed=0)
    v = np.array([1.0, 2.0, -0.5])
    emu.sample(0.0, P0, v)
    fixes = emu.sample(0.25, P0 + 0.25 * v, v)  # fixes at 0.1 and 0.2, one call
    assert [f.t_validity for f in fixes] == [0.1, 0.2]
    assert np.allclose(fixes[0].p_enu, P0 + 0.1 * v) and np.allclose(fixes[1].p_enu, P0 + 0.2 * v)


def test_first_fix_on_grid_after_first_call():
    emu = DgpsEmulator(seed=0)
    assert emu.sample(3.04, P0, V0) == []
    f = emu.sample(3.1, P0, V0)
    assert [x.seq for x in f] == [31]
    with pytest.raises(ValueError, match="backwards"):
        emu.sample(3.0, P0, V0)


def test_latency_shifts_delivery_not_validity():
    base = _run(DgpsEmulator(seed=2), 10.0)
    emu = DgpsEmulator(_params(latency_s=0.25), seed=2)
    delivered = []
    for i in range(1001):
        t = i / 100
        for f in emu.sample(t, P0, V0):
            delivered.append((t, f))
    assert len(delivered) == len(base) - 3  # the last 3 fixes are still in flight at t = 10
    for (t, f), g in zip(delivered, base):
        assert f.t_validity == g.t_validity and f.p_enu == g.p_enu  # same measurement
        assert f.t_available == pytest.approx(f.t_validity + 0.25)
        assert t == pytest.approx(f.t_available)  # delivered on the first step at or after
    assert delivered[0][0] == 0.25


def test_dropouts_remove_fixes():
    base = _run(DgpsEmulator(seed=3), 100.0)
    emu = DgpsEmulator(_params(dropout_prob=0.2, outages=((10.0, 12.0), (50.0, 50.0))), seed=3)
    kept = _run(emu, 100.0)
    seqs = {f.seq for f in kept}
    assert not seqs & set(range(100, 121)) and 500 not in seqs  # closed windows on t_validity
    n_window = 22
    frac_lost = 1 - len(kept) / (len(base) - n_window)
    assert 0.15 < frac_lost < 0.25
    assert emu.fixes_taken == len(base) and emu.fixes_dropped == len(base) - len(kept)
    # surviving fixes are the same measurements as without dropouts
    by_seq = {f.seq: f for f in base}
    assert all(f == by_seq[f.seq] for f in kept)
    assert _run(DgpsEmulator(_params(dropout_prob=1.0), seed=3), 5.0) == []


def test_seed_determinism_and_reset():
    a = _run(DgpsEmulator(seed=42), 5.0)
    b = _run(DgpsEmulator(seed=42), 5.0)
    c = _run(DgpsEmulator(seed=43), 5.0)
    assert a == b
    assert all(x.p_enu != y.p_enu for x, y in zip(a, c))
    emu = DgpsEmulator(seed=None)
    first = _run(emu, 2.0)
    emu.reset()
    assert _run(emu, 2.0) == first


def test_mavlink_fields_pack():
    from pymavlink.dialects.v20 import common as mavlink

    emu = DgpsEmulator(seed=0)
    f = emu.sample(0.0, [10.0, 20.0, 5.0], [3.0, 4.0, -1.0])[0]
    assert isinstance(f, GpsFix)
    raw = f.gps_raw_int_fields()
    hil = f.hil_gps_fields()
    mav = mavlink.MAVLink(None)
    mavlink.MAVLink_gps_raw_int_message(**raw).pack(mav)
    mavlink.MAVLink_hil_gps_message(**hil).pack(mav)
    assert raw["fix_type"] == mavlink.GPS_FIX_TYPE_DGPS and raw["h_acc"] == 500 and raw["vel_acc"] == 33
    ve, vn = f.v_enu[0], f.v_enu[1]
    assert abs(raw["vel"] - 500) <= 20 and abs(raw["cog"] - 3687) <= 100  # ~5 m/s at ~36.87 deg
    assert raw["cog"] == round(math.degrees(math.atan2(ve, vn)) * 100)
    assert raw["vel"] == round(math.hypot(ve, vn) * 100)
    assert (hil["vn"], hil["ve"], hil["vd"]) == tuple(int(round(c * 100)) for c in
                                                      (f.v_enu[1], f.v_enu[0], -f.v_enu[2]))


def test_force_noise():
    fn = ForceNoise(1.0, seed=7)
    s = fn.sample(20000)
    assert np.all(np.abs(s.std(axis=0) / (1.0 / 3) - 1) < 0.05)
    assert np.array_equal(ForceNoise(1.0, seed=7).sample(5), ForceNoise(1.0, seed=7).sample(5))
    assert not np.array_equal(ForceNoise(1.0, seed=7).sample(5), ForceNoise(1.0, seed=8).sample(5))
    assert ForceNoise(load_sensors().force_sigma3_n, seed=1).sigma_n == pytest.approx(1 / 3)
    f = np.array([0.0, 0.0, 16.0])
    assert ForceNoise(0.0).apply(f).tolist() == f.tolist()
    assert ForceNoise(1.0).apply(np.zeros((4, 3))).shape == (4, 3)
    # same run seed, independent streams for the GPS and the forces: with sigma = 1 both
    # would show the same first standard-normal draws if they shared a stream
    g = DgpsEmulator(_params(pos_sigma3_m=3.0), seed=7).sample(0.0, np.zeros(3), V0)[0]
    assert not np.allclose(np.array(g.p_enu), ForceNoise(3.0, seed=7).sample())
    with pytest.raises(ValueError):
        ForceNoise(-1.0)


def _write(tmp_path, **changes):
    data = yaml.safe_load(Path(load_sensors().source).read_text())
    for k, v in changes.items():
        if v is ...:
            del data[k]
        else:
            data[k] = v
    p = tmp_path / "sensors.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


@pytest.mark.parametrize("changes, key, problem", [
    ({"gps_rate": 5}, "gps_rate", "unknown key"),
    ({"vel_sigma3_m_s": ...}, "vel_sigma3_m_s", "missing key"),
    ({"pos_sigma3_m": "1.5 m"}, "pos_sigma3_m", "expected a number"),
    ({"pos_sigma3_m": -1.5}, "pos_sigma3_m", "non-negative"),
    ({"force_sigma3_n": -0.1}, "force_sigma3_n", "non-negative"),
    ({"rate_hz": 0}, "rate_hz", "positive"),
    ({"rate_hz": -10}, "rate_hz", "positive"),
    ({"latency_s": -0.1}, "latency_s", "non-negative"),
    ({"dropout_prob": 1.5}, "dropout_prob", "[0, 1]"),
    ({"satellites": 9.5}, "satellites", "integer"),
    ({"satellites": True}, "satellites", "integer"),
    ({"home_lat_deg": 95.0}, "home_lat_deg", "[-90, 90]"),
    ({"outages": [[5.0, 1.0]]}, "outages[0]", "t1 must be >= t0"),
    ({"outages": [[5.0]]}, "outages[0]", "expected [t0, t1]"),
])
def test_bad_params_file_names_key(tmp_path, changes, key, problem):
    path = _write(tmp_path, **changes)
    with pytest.raises(ParamError) as err:
        load_sensors(path)
    assert err.value.key == key and problem in err.value.problem
    assert str(path) in str(err.value) and key in str(err.value)


def test_overrides_and_unreadable_file(tmp_path):
    s = load_sensors(overrides=["latency_s=0.05", "outages=[[1, 2]]"])
    assert s.latency_s == 0.05 and s.outages == ((1.0, 2.0),)
    with pytest.raises(ParamError, match="latecny_s"):
        load_sensors(overrides={"latecny_s": 0.1})
    with pytest.raises(ParamError, match="cannot read"):
        load_sensors(tmp_path / "nope.yaml")


def test_encoded_fix_is_the_fields_packed():
    """encode_fix passes the fields positionally, in the order of pymavlink's ``*_encode`` arguments: the packets of
    the keyword fields (whose values test_mavlink_fields_pack checks), fix after fix (random positions and
    velocities, a fix at rest whose course is 0)."""
    import inspect

    from pymavlink.dialects.v20 import common as mavlink

    from mavlink_contract import gps
    from mavlink_contract.gps import encode_fix

    for names, encode in ((gps._GPS_RAW_INT_ARGS, mavlink.MAVLink.gps_raw_int_encode),
                          (gps._HIL_GPS_ARGS, mavlink.MAVLink.hil_gps_encode)):
        assert names == tuple(inspect.signature(encode).parameters)[1:]

    emu = DgpsEmulator(seed=3)
    rng = np.random.default_rng(5)
    fixes = [f for k in range(200) for f in emu.sample(0.1 * k, rng.normal(0, 50, 3), rng.normal(0, 5, 3))]
    fixes.append(dataclasses.replace(fixes[0], v_enu=(0.0, 0.0, 0.0)))
    assert len(fixes) > 150
    mav = mavlink.MAVLink(None)
    for f in fixes:
        raw, hil = encode_fix(mav, f)
        assert raw.pack(mav) == mavlink.MAVLink_gps_raw_int_message(**f.gps_raw_int_fields()).pack(mav)
        assert hil.pack(mav) == mavlink.MAVLink_hil_gps_message(**f.hil_gps_fields()).pack(mav)
    assert f.hil_gps_fields(gps_id=2)["id"] == 2 and f.gps_raw_int_fields()["alt_ellipsoid"] == f.gps_raw_int_fields()["alt"]

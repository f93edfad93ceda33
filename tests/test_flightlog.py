"""Flight logs: CSV/NPZ round trips, error messages, MAVLink .tlog import, the flight plot."""

from __future__ import annotations

import io

import json
import math
import re
import struct

import numpy as np
import pytest

from dynamics.kinematics import COORDINATE_NAMES, INPUT_NAMES, euler_rate_matrix
from flightlog import (CSV_COLUMNS, CsvLogWriter, FlightLog, FlightLogError, from_tlog, plot_flight, read_csv,
                       read_log, read_npz)
from flightlog.log import TETHER_COLUMNS
from flightlog.plot import flight_figure
from mavlink_contract.frames import enu_to_ned, euler_enu_to_ned

RUNNER_HEADER = (["t"] + list(COORDINATE_NAMES) + [f"{n}_dot" for n in COORDINATE_NAMES]
                 + ["f_R", "f_L", "tau_alpha_R", "tau_alpha_L", "x_ref", "y_ref", "z_ref", "psi_ref",
                    "d_x", "d_y", "d_z"])
META = {"scenario": "square", "controller": "nlls", "seed": 7, "rate_hz": 100.0, "note": "ünïcode, \"quoted\"",
        "scores": {"mse": {"x": 0.018}}}


def synthetic_log(n=300, est=True, rng=None) -> FlightLog:
    """A flight-like log: a circle with swing, values spanning many magnitudes, a few NaNs."""
    rng = rng or np.random.default_rng(3)
    t = np.arange(n) / 100.0
    w = 2 * np.pi / max(t[-1], 1e-9) if n > 1 else 1.0
    x = np.zeros((n, 20))
    x[:, 0], x[:, 1], x[:, 2] = 2 * np.cos(w * t), 2 * np.sin(w * t), 1.0 + 0.3 * t
    x[:, 3:6] = 0.05 * np.sin(np.outer(t, [3, 4, 0.5]))
    x[:, 5] += w * t
    x[:, 6:8] = -0.035 + 0.05 * np.sin(np.outer(t, [2, 2.2]))
    x[:, 8:10] = 0.2 * np.exp(-t)[:, None] * np.sin(np.outer(t, [4.4, 4.5]))
    x[:, 10:] = rng.normal(size=(n, 10)) * 10.0 ** rng.integers(-8, 3, size=(n, 10))
    u = np.column_stack([8 + np.sin(t), 7.7 + np.cos(t), 1e-3 * np.sin(5 * t), -1e-3 * np.cos(5 * t)])
    ref_pos = np.column_stack([2 * np.cos(w * t), 2 * np.sin(w * t), 1.0 + 0.3 * t]) + 0.01
    ref_psi = w * t
    dist = rng.normal(scale=0.2, size=(n, 3))
    if n > 3:
        x[2, 15] = np.nan
        dist[1, 0] = np.nan
    est_pos = x[:, :3] + rng.normal(scale=0.02, size=(n, 3)) if est else None
    est_dist = dist + rng.normal(scale=0.05, size=(n, 3)) if est else None
    return FlightLog(t=t, x=x, u=u, ref_pos=ref_pos, ref_psi=ref_psi, dist=dist, est_pos=est_pos,
                     est_dist=est_dist, meta=dict(META))


def printed(a):
    """Values as the CSV prints them (%.9g)."""
    return np.vectorize(lambda v: float("%.9g" % v))(a)


def assert_logs_equal(a: FlightLog, b: FlightLog, conv=lambda v: v):
    for name in ("t", "x", "u", "ref_pos", "ref_psi", "dist", "est_pos", "est_dist"):
        va, vb = getattr(a, name), getattr(b, name)
        if va is None or vb is None:
            assert va is None and vb is None, name
            continue
        np.testing.assert_array_equal(conv(va), vb, err_msg=name)


# --- columns and round trips ----------------------------------------------------------


def test_columns_are_the_runner_header():
    assert list(CSV_COLUMNS) == RUNNER_HEADER
    assert len(CSV_COLUMNS) == 1 + 20 + len(INPUT_NAMES) + 4 + 3


@pytest.mark.parametrize("est", [True, False])
def test_csv_round_trip_exact_to_printed_precision(tmp_path, est):
    log = synthetic_log(est=est)
    p = tmp_path / "flight.csv"
    log.write_csv(p)
    lines = p.read_text(encoding="utf-8").splitlines()
    assert lines[0].startswith("# ")
    assert json.loads(lines[0][2:]) == META
    expected_header = RUNNER_HEADER + (["x_est", "y_est", "z_est", "dx_est", "dy_est", "dz_est"] if est else [])
    assert lines[1].split(",") == expected_header
    back = read_csv(p)
    assert back.meta == META
    assert_logs_equal(log, back, printed)  # NaN compares equal in assert_array_equal
    assert np.isnan(back.x[2, 15]) and np.isnan(back.dist[1, 0])


def test_npz_round_trip_is_exact(tmp_path):
    for est in (True, False):
        log = synthetic_log(est=est)
        p = tmp_path / f"flight{est}.npz"
        log.write_npz(p)
        assert p.exists()  # no ".npz" appended twice
        back = read_npz(p)
        assert back.meta == META
        assert_logs_equal(log, back)


def test_reads_the_runner_csv_without_meta(tmp_path):
    log = synthetic_log(n=20, est=False)
    p = tmp_path / "runner.csv"
    np.savetxt(p, log.to_array(), delimiter=",", header=",".join(RUNNER_HEADER), comments="", fmt="%.9g")
    back = read_log(p)
    assert back.meta == {}
    assert_logs_equal(log, back, printed)


def test_columns_in_any_order_and_comment_lines(tmp_path):
    log = synthetic_log(n=10)
    cols = list(log.columns)
    perm = np.random.default_rng(0).permutation(len(cols))
    p = tmp_path / "perm.csv"
    with open(p, "w") as f:
        f.write("# a free comment, not JSON\n")
        f.write(",".join(cols[i] for i in perm) + "\n")
        f.write("# another comment\n\n")
        np.savetxt(f, log.to_array()[:, perm], delimiter=",", fmt="%.17g")
    back = read_csv(p)
    assert back.meta == {}
    assert_logs_equal(log, back)


def test_streaming_writer_matches_write_csv(tmp_path):
    log = synthetic_log(n=50)
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    log.write_csv(a)
    with CsvLogWriter(b, log.meta, est_pos=True, est_dist=True) as w:
        for k in range(len(log)):
            w.write(log.t[k], log.x[k], log.u[k], log.ref_pos[k], log.ref_psi[k], log.dist[k],
                    est_pos=log.est_pos[k], est_dist=log.est_dist[k])
    assert a.read_text() == b.read_text()


def test_csv_writer_prints_what_numpy_savetxt_prints(tmp_path):
    """The writer formats its buffered block with one printf over the block (about 7 us a row instead of
    savetxt's 10, and no per-row array building): the text is savetxt's, across blocks, NaNs and infinities,
    rows given one by one or as arrays."""
    rng = np.random.default_rng(3)
    n_cols = len(CSV_COLUMNS) + 3 + len(TETHER_COLUMNS)
    rows = rng.normal(0.0, 50.0, (CsvLogWriter.BLOCK_ROWS * 2 + 37, n_cols)) * 10.0 ** rng.integers(-12, 12, n_cols)
    rows[:, 0] = np.arange(len(rows)) * 0.01
    rows[5, 3], rows[6, 4], rows[7, 5] = np.nan, np.inf, -np.inf
    path = tmp_path / "w.csv"
    half = len(rows) // 2
    with CsvLogWriter(path, {}, est_pos=True, tether=True) as w:
        for r in rows[:half]:
            w.write(r[0], r[1:21], r[21:25], r[25:28], r[28], r[29:32], est_pos=r[32:35], tether=r[35:])
        w.write_array(rows[half:])
    body = "".join(path.read_text().splitlines(keepends=True)[2:])
    expected = io.StringIO()
    np.savetxt(expected, rows, delimiter=",", fmt="%.9g")
    assert body == expected.getvalue()


def test_header_only_csv_is_an_empty_log(tmp_path):
    p = tmp_path / "empty.csv"
    synthetic_log(n=5).write_csv(p)
    lines = p.read_text().splitlines()[:2]
    p.write_text("\n".join(lines) + "\n")
    assert len(read_csv(p)) == 0


def test_views_and_shape_checks():
    log = synthetic_log(n=12)
    assert len(log) == 12 and log.q.shape == (12, 10) and log.qdot.shape == (12, 10)
    np.testing.assert_array_equal(log.column("gamma_1"), log.x[:, 8])
    np.testing.assert_array_equal(log.column("dy_est"), log.est_dist[:, 1])
    with pytest.raises(FlightLogError, match="x: expected shape"):
        FlightLog(t=log.t, x=log.x[:, :10], u=log.u, ref_pos=log.ref_pos, ref_psi=log.ref_psi, dist=log.dist)
    assert issubclass(FlightLogError, ValueError)


# --- bad files -------------------------------------------------------------------------


def _good_csv(tmp_path, name="good.csv"):
    p = tmp_path / name
    synthetic_log(n=5, est=False).write_csv(p)
    return p.read_text().splitlines()


def _replace_field(row: str, i: int, value: str) -> str:
    fields = row.split(",")
    fields[i] = value
    return ",".join(fields)


BAD_CSV = {
    "empty": (lambda L: "", "empty file"),
    "no header": (lambda L: L[0] + "\n", "no header"),
    "numbers for header": (lambda L: "\n".join([L[0]] + L[2:]) + "\n", "header expected"),
    "missing column": (lambda L: "\n".join([L[0], L[1].replace(",d_z", "")] + L[2:]) + "\n", "missing column"),
    "unknown column": (lambda L: "\n".join([L[0], L[1] + ",wind"] + [r + ",0" for r in L[2:]]) + "\n",
                       "unknown column(s) wind"),
    "duplicate column": (lambda L: "\n".join([L[0], L[1].replace("d_z", "d_y")] + L[2:]) + "\n", "duplicate"),
    "half estimate": (lambda L: "\n".join([L[0], L[1] + ",x_est"] + [r + ",0" for r in L[2:]]) + "\n",
                      "without y_est"),
    "short row": (lambda L: "\n".join(L[:3] + [L[3].rsplit(",", 1)[0]] + L[4:]) + "\n", "line 4: 31 values, expected 32"),
    "not a number": (lambda L: "\n".join(L[:2] + [_replace_field(L[2], 1, "abc")] + L[3:]) + "\n",
                     "line 3: column x: not a number"),
    "bad meta": (lambda L: "\n".join(["# {not json"] + L[1:]) + "\n", "meta comment is not valid JSON"),
}


@pytest.mark.parametrize("case", sorted(BAD_CSV))
def test_bad_csv_names_file_and_problem(tmp_path, case):
    lines = _good_csv(tmp_path)
    make, needle = BAD_CSV[case]
    p = tmp_path / "bad.csv"
    p.write_text(make(lines))
    with pytest.raises(FlightLogError) as e:
        read_log(p)
    msg = str(e.value)
    assert str(p) in msg and needle in msg and "\n" not in msg, msg


def test_bad_files_of_every_kind(tmp_path):
    cases = []
    cases.append(tmp_path / "missing.csv")
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00")
    cases.append(binary)
    not_zip = tmp_path / "bad.npz"
    not_zip.write_text("hello")
    cases.append(not_zip)
    partial = tmp_path / "partial.npz"
    np.savez(partial, t=np.zeros(3))
    cases.append(partial)
    shapes = tmp_path / "shapes.npz"
    np.savez(shapes, t=np.zeros(3), x=np.zeros((3, 19)), u=np.zeros((3, 4)), ref_pos=np.zeros((3, 3)),
             ref_psi=np.zeros(3), dist=np.zeros((3, 3)))
    cases.append(shapes)
    cases.append(tmp_path / "missing.tlog")
    noatt = tmp_path / "noatt.tlog"
    noatt.write_bytes(b"\x00" * 8 + b"garbage that is not MAVLink" * 10)
    cases.append(noatt)
    ext = tmp_path / "flight.txt"
    ext.write_text("t\n1\n")
    cases.append(ext)
    for p in cases:
        with pytest.raises(FlightLogError) as e:
            read_log(p)
        msg = str(e.value)
        assert str(p) in msg and "\n" not in msg, msg
    assert "missing array(s) x" in _msg(read_npz, partial)
    assert "x: expected shape (3, 20)" in _msg(read_npz, shapes)
    assert "no ATTITUDE" in _msg(from_tlog, noatt)
    assert "no such file" in _msg(read_csv, tmp_path / "missing.csv")


def _msg(fn, p):
    with pytest.raises(FlightLogError) as e:
        fn(p)
    return str(e.value)


# --- MAVLink telemetry log ---------------------------------------------------------


class _Sink:
    def write(self, b):
        pass


def write_tlog(path, n=100, rate=50.0):
    """A synthetic vehicle telemetry log built from known ENU truth; returns the truth."""
    from pymavlink.dialects.v20 import common as mavlink

    veh = mavlink.MAVLink(_Sink(), srcSystem=1, srcComponent=1)
    gcs = mavlink.MAVLink(_Sink(), srcSystem=255, srcComponent=190)
    other = mavlink.MAVLink(_Sink(), srcSystem=2, srcComponent=1)
    t = np.arange(n) / rate
    truth = {
        "t": t,
        "pos": np.column_stack([1 + 0.5 * t, -2 + 0.25 * t ** 2, 3 - 0.1 * t]),
        "vel": np.column_stack([0.5 + 0 * t, 0.5 * t, -0.1 + 0 * t]),
        # psi sweeps through +-pi so the NED yaw wraps several times.
        "eul": np.column_stack([0.2 * np.sin(t), -0.15 * np.cos(t), 2.5 + 3.0 * t]),
        "rates_flu": np.column_stack([0.1 * np.cos(t), 0.05 * np.sin(t), 0.3 + 0 * t]),
        "gamma": np.column_stack([0.1 * np.sin(4 * t), -0.05 * np.cos(4 * t)]),
        "alpha": np.column_stack([-0.03 + 0.01 * t, -0.04 + 0.0 * t]),
        "fR": 8.0 + 0.5 * np.sin(t),
        "ref": np.column_stack([1 + 0.5 * t, -2 + 0.25 * t ** 2, 3 + 0 * t]),
        "ref_psi": 2.5 + 3.0 * t,
    }
    out = open(path, "wb")
    wall = 1.7e9

    def w(mav, msg, tk):
        out.write(struct.pack(">Q", int((wall + tk) * 1e6)) + msg.pack(mav))

    for k, tk in enumerate(t):
        tb = int(round(tk * 1000))
        if k % 25 == 0:
            w(veh, mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_VTOL_TILTROTOR, 0, 0, 2, 4, 3), tk)
            w(gcs, mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, 8, 0, 0, 4, 3), tk)
        roll, pitch, yaw = euler_enu_to_ned(*truth["eul"][k])
        p, q, r = truth["rates_flu"][k]
        w(veh, mavlink.MAVLink_attitude_message(tb, roll, pitch, yaw, p, -q, -r), tk)
        # Another vehicle on the same link must be ignored.
        w(other, mavlink.MAVLink_attitude_message(tb + 3, 1.0, 1.0, 1.0, 0, 0, 0), tk)
        if k % 2 == 0:  # position at half the attitude rate: resampled linearly
            pn = enu_to_ned(truth["pos"][k])
            vn = enu_to_ned(truth["vel"][k])
            w(veh, mavlink.MAVLink_local_position_ned_message(tb, *pn, *vn), tk)
            w(other, mavlink.MAVLink_local_position_ned_message(tb, 99, 99, 99, 0, 0, 0), tk)
            rn = enu_to_ned(truth["ref"][k])
            yaw_ref = euler_enu_to_ned(0, 0, truth["ref_psi"][k])[2]
            w(veh, mavlink.MAVLink_position_target_local_ned_message(
                tb, mavlink.MAV_FRAME_LOCAL_NED, 0b0000_1001_1111_1000, *rn, 0, 0, 0, 0, 0, 0, yaw_ref, 0), tk)
        for name, v in (("gamma1", truth["gamma"][k, 0]), ("gamma2", truth["gamma"][k, 1]),
                        ("alphaR", truth["alpha"][k, 0]), ("alphaL", truth["alpha"][k, 1]),
                        ("fR", truth["fR"][k]), ("unrelated", 42.0)):
            w(veh, mavlink.MAVLink_named_value_float_message(tb, name.encode(), v), tk)
        # Servo outputs: thrusts 0..17 N and torques -1..1 N m on 1000..2000 us; fR comes from NAMED_VALUE_FLOAT.
        w(veh, mavlink.MAVLink_servo_output_raw_message(tb * 1000, 0, 1000, 1500, 1750, 1250, 0, 0, 0, 0), tk)
    out.close()
    return truth


def test_from_tlog_frame_conversions(tmp_path):
    p = tmp_path / "flight.tlog"
    truth = write_tlog(p)
    log = read_log(p)
    n = len(truth["t"])
    assert len(log) == n
    np.testing.assert_allclose(log.t, truth["t"], atol=1e-9)
    # Position / velocity NED -> ENU; odd rows are interpolated between even ones (exact for x, z),
    # the last row (after the last position sample, within two periods) holds it.
    np.testing.assert_allclose(log.q[:-1, [0, 2]], truth["pos"][:-1, [0, 2]], atol=1e-5)
    np.testing.assert_allclose(log.q[-1, :3], truth["pos"][-2], atol=1e-5)
    np.testing.assert_allclose(log.q[::2, 1], truth["pos"][::2, 1], atol=1e-5)
    np.testing.assert_allclose(log.q[1:-1:2, 1], truth["pos"][1:-1:2, 1], atol=2e-4)  # quadratic: interp error
    np.testing.assert_allclose(log.qdot[:, [0, 2]], truth["vel"][:, [0, 2]], atol=1e-5)
    np.testing.assert_allclose(log.qdot[:-1, 1], truth["vel"][:-1, 1], atol=1e-5)
    # Attitude: phi = roll, theta = -pitch, psi = pi/2 - yaw, unwrapped (continuous through +-pi).
    np.testing.assert_allclose(log.q[:, 3:5], truth["eul"][:, :2], atol=1e-6)
    np.testing.assert_allclose(log.q[:, 5], truth["eul"][:, 2] - 2 * np.pi * round(
        (truth["eul"][0, 2] - log.q[0, 5]) / (2 * np.pi)), atol=1e-5)
    assert -np.pi < log.q[0, 5] <= np.pi and np.max(np.abs(np.diff(log.q[:, 5]))) < 0.1
    # Euler rates from body rates: W(phi, theta) eta_dot = omega_FLU.
    for k in range(0, n, 7):
        w = euler_rate_matrix(log.q[k, 3], log.q[k, 4]) @ log.qdot[k, 3:6]
        np.testing.assert_allclose(w, truth["rates_flu"][k], atol=1e-6)
    # Tilt and load angles, inputs (NAMED_VALUE_FLOAT beats SERVO_OUTPUT_RAW), reference.
    np.testing.assert_allclose(log.q[:, 6:8], truth["alpha"], atol=1e-6)
    np.testing.assert_allclose(log.q[:, 8:10], truth["gamma"], atol=1e-6)
    assert np.isnan(log.qdot[:, 6:10]).all()
    np.testing.assert_allclose(log.u[:, 0], truth["fR"], atol=1e-5)
    np.testing.assert_allclose(log.u[:, 1:], np.tile([8.5, 0.5, -0.5], (n, 1)), atol=1e-9)
    np.testing.assert_allclose(log.ref_pos[::2], truth["ref"][::2], atol=1e-5)
    np.testing.assert_allclose(log.ref_pos[1::2], truth["ref"][0:-1:2], atol=1e-5)  # held between targets
    ref_psi = log.ref_psi - log.ref_psi[0] + truth["ref_psi"][0]
    np.testing.assert_allclose(ref_psi[::2], truth["ref_psi"][::2], atol=1e-5)
    assert np.isnan(log.dist).all() and log.est_pos is None and log.est_dist is None
    assert log.meta["sysid"] == 1 and log.meta["rate_hz"] == pytest.approx(50.0)
    assert log.meta["custom_mode"] == 2 and log.meta["messages"]["ATTITUDE"] == n


def test_tlog_log_survives_csv_round_trip_and_plots(tmp_path):
    p = tmp_path / "flight.tlog"
    write_tlog(p, n=40)
    log = from_tlog(p)
    log.write_csv(tmp_path / "flight.csv")
    back = read_csv(tmp_path / "flight.csv")
    assert back.meta == json.loads(json.dumps(log.meta))
    assert_logs_equal(log, back, printed)
    titles = plot_flight(back, tmp_path / "tlog.png")
    assert (tmp_path / "tlog.png").stat().st_size > 20_000 and len(titles) == 6


# --- plot ------------------------------------------------------------------------------

EXPECTED_TITLES = ["Path: flown vs reference", "Tracking error", "Body attitude", "Rotor tilt", "Load swing",
                   "Inputs", "Position estimate error", "Disturbance"]


def _check_png(path):
    import matplotlib.image as mpimg

    assert path.stat().st_size > 20_000
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 600 and img.shape[1] > 800
    gray = img[..., :3].mean(axis=2)
    assert gray.var() > 1e-3  # not blank
    # Ink spread over the page, not in one corner: every quadrant has non-white pixels.
    h, w = gray.shape
    for quad in (gray[:h // 2, :w // 2], gray[:h // 2, w // 2:], gray[h // 2:, :w // 2], gray[h // 2:, w // 2:]):
        assert (quad < 0.5).mean() > 0.002


def test_plot_flight_full_log(tmp_path):
    out = tmp_path / "flight.png"
    titles = plot_flight(synthetic_log(), out, title="synthetic circle")
    assert len(titles) == len(EXPECTED_TITLES)
    for got, want, letter in zip(titles, EXPECTED_TITLES, "abcdefgh"):
        assert got.startswith(f"({letter}) {want}"), (got, want)
    _check_png(out)


def test_plot_flight_without_estimates_and_with_nan_columns(tmp_path):
    log = synthetic_log(est=False)
    log.x[:, 6:10] = np.nan      # no tilt or load telemetry
    log.ref_pos[:] = np.nan      # no reference
    log.ref_psi[:] = np.nan
    log.dist[:] = 0.0            # no disturbance: its panel is left out
    titles = plot_flight(log, tmp_path / "nan.png")
    assert [s.split(") ", 1)[1][:10] for s in titles] == [s[:10] for s in EXPECTED_TITLES[:6]]
    _check_png(tmp_path / "nan.png")


def test_plot_flight_one_row_and_empty(tmp_path):
    one = synthetic_log(n=1)
    titles = plot_flight(one, tmp_path / "one.png")
    assert titles[0].startswith("(a) Path")
    _check_png(tmp_path / "one.png")
    empty = FlightLog(t=np.zeros(0), x=np.zeros((0, 20)), u=np.zeros((0, 4)), ref_pos=np.zeros((0, 3)),
                      ref_psi=np.zeros(0), dist=np.zeros((0, 3)))
    with pytest.raises(FlightLogError, match="no samples"):
        plot_flight(empty, tmp_path / "empty.png")


def _axes(fig, title_start: str):
    """The axes whose (left) title starts with ``(x) title_start``."""
    found = [ax for ax in fig.axes if ax.get_title(loc="left").split(") ", 1)[-1].startswith(title_start)]
    assert len(found) == 1, [ax.get_title(loc="left") for ax in fig.axes]
    return found[0]


def _lines(ax) -> dict:
    return {ln.get_label(): ln for ln in ax.get_lines()}


def test_inverted_load_reads_as_swing(tmp_path):
    """A load resting at ~180 deg (above the vehicle) or at -360 deg plots as its swing about the rest."""
    log = synthetic_log(est=False)
    s1, s2 = log.x[:, 8].copy(), log.x[:, 9].copy()     # the swing the plot must show, rad
    log.x[:, 8] += math.pi  # load above the vehicle: gamma_1 near pi
    log.x[:, 9] -= 2 * math.pi
    fig, titles = flight_figure(log)
    ax = _axes(fig, "Load swing")
    lines = list(ax.get_lines())
    curves = [ln for ln in lines if ln.get_label().startswith("$\\gamma")]
    assert [ln.get_label()[:12] for ln in curves] == ["$\\gamma_1$ (", "$\\gamma_2$ ("]
    tail = slice(-(len(log) // 5), None)
    for ln, swing, rest_deg in ((curves[0], s1, 180.0), (curves[1], s2, 0.0)):
        m = float(np.median(swing[tail]))               # the rest is the median of the last 20 %
        np.testing.assert_allclose(ln.get_ydata(), np.degrees(swing - m), atol=1e-9)
        np.testing.assert_array_equal(ln.get_xdata(), log.t)
        # Synthetic swing peaks at 0.2 rad e^-t ~ 9.4 deg: the curve stays within it, never near 180.
        assert 8.0 < np.max(np.abs(ln.get_ydata())) < 10.0
        rest = float(re.search(r"rest ([+-][\d.]+)°", ln.get_label()).group(1))
        assert abs(abs(rest) - rest_deg) < 1.0, ln.get_label()
    plot_flight(log, tmp_path / "inv.png")
    _check_png(tmp_path / "inv.png")


def test_plot_artists_are_the_log(tmp_path):
    """The path, ground track and tracking-error curves are the log's own numbers."""
    log = synthetic_log()
    fig, titles = flight_figure(log, title="synthetic circle")
    assert fig.get_suptitle().startswith("synthetic circle\n300 samples   ·   2.99 s")
    ax3 = _axes(fig, "Path")
    ln = _lines(ax3)
    np.testing.assert_array_equal(np.array(ln["flown"].get_data_3d()).T, log.q[:, :3])
    np.testing.assert_array_equal(np.array(ln["reference"].get_data_3d()).T, log.ref_pos)
    ground = np.array(ln["ground track"].get_data_3d())
    zmin = min(log.q[:, 2].min(), log.ref_pos[:, 2].min())
    np.testing.assert_array_equal(ground[:2].T, log.q[:, :2])
    assert np.all(ground[2] == zmin)                     # the shadow lies on the lowest point of the flight
    ax = _axes(fig, "Tracking error")
    ln = _lines(ax)
    for j, k in enumerate("xyz"):
        np.testing.assert_array_equal(ln[f"$e_{k}$ (m)"].get_ydata(), log.q[:, j] - log.ref_pos[:, j])
    ax = _axes(fig, "Inputs")
    np.testing.assert_array_equal(_lines(ax)["$f_R$ (N)"].get_ydata(), log.u[:, 0])
    ax = _axes(fig, "Position estimate error")
    np.testing.assert_allclose(_lines(ax)["norm"].get_ydata(), np.linalg.norm(log.est_pos - log.q[:, :3], axis=1))
    assert [ax.get_xlabel() for ax in fig.axes if ax.get_title(loc="left").startswith("(b)")] == ["time (s)"]


# --- logs cut short (a killed process) --------------------------------------------------


def test_csv_writer_hands_rows_to_the_os_every_half_second(tmp_path):
    """What is on disk (what a SIGKILL leaves) lags the rows written by at most 0.5 s of log time."""
    log = synthetic_log(n=300)
    p = tmp_path / "stream.csv"
    lags, header_lines = [], 2
    with CsvLogWriter(p, log.meta, est_pos=True, est_dist=True) as w:
        assert p.read_text().count("\n") == header_lines          # meta and header on disk at once
        for k in range(len(log)):
            w.write(log.t[k], log.x[k], log.u[k], log.ref_pos[k], log.ref_psi[k], log.dist[k],
                    est_pos=log.est_pos[k], est_dist=log.est_dist[k])
            on_disk = p.read_text().count("\n") - header_lines    # a separate reader: the OS's view
            lags.append(k + 1 - on_disk)
    # Flushes at t = 0, 0.5, 1.0, ...: up to 49 rows (0.49 s at 100 Hz) wait in the buffer, never more,
    # and rows do wait (it is not one write per row).
    assert max(lags) == 49 and min(lags) == 0
    assert read_csv(p).t[-1] == log.t[-1]                          # close() writes the rest


def test_csv_cut_mid_row_reads_and_plots(tmp_path):
    log = synthetic_log(n=120)
    p = tmp_path / "flight.csv"
    log.write_csv(p)
    text = p.read_bytes()
    last_full = text.rfind(b"\n", 0, len(text) - 1)              # the end of row 119 (of 120)
    for cut in (last_full + 1 + 7, last_full + 1 + 300, len(text) - 1):   # inside the last row
        p.write_bytes(text[:cut])
        back = read_csv(p)
        assert len(back) == 119
        assert_logs_equal(_head(log, 119), back, printed)
        assert back.meta["warning"].startswith("truncated: line 122 was cut mid-row")
        assert {k: v for k, v in back.meta.items() if k != "warning"} == META
        fig, titles = flight_figure(back)
        assert len(titles) == 8 and "truncated: line 122" in fig.get_suptitle()
    plot_flight(back, tmp_path / "cut.png")
    _check_png(tmp_path / "cut.png")
    # Cut at a row boundary: nothing to drop, no warning.
    p.write_bytes(text[:last_full + 1])
    assert len(read_csv(p)) == 119 and "warning" not in read_csv(p).meta


def _head(log: FlightLog, n: int) -> FlightLog:
    return FlightLog(t=log.t[:n], x=log.x[:n], u=log.u[:n], ref_pos=log.ref_pos[:n], ref_psi=log.ref_psi[:n],
                     dist=log.dist[:n], est_pos=log.est_pos[:n], est_dist=log.est_dist[:n], meta=log.meta)


def test_tlog_writer_flushes_every_half_second(tmp_path):
    from pymavlink.dialects.v20 import common as mavlink

    from ground.record import TlogWriter

    class Msg:
        """A received message as TlogWriter sees it."""

        def __init__(self, buf):
            self.buf = buf

        def get_type(self):
            return "ATTITUDE"

        def get_msgbuf(self):
            return self.buf

    mav = mavlink.MAVLink(_Sink(), srcSystem=1, srcComponent=1)
    buf = mavlink.MAVLink_attitude_message(0, 0, 0, 0, 0, 0, 0).pack(mav)
    now = [0.0]
    p = tmp_path / "rec.tlog"
    w = TlogWriter(p, clock=lambda: now[0])
    record = 8 + len(buf)
    for k in range(1, 21):                      # 20 messages, 0.1 s apart
        now[0] = 0.1 * k
        w.write(Msg(buf), t=1.7e9 + now[0])
        flushed_at = int(now[0] / 0.5 + 1e-9) * 0.5
        expect = sum(1 for j in range(1, k + 1) if 0.1 * j <= flushed_at + 1e-9)
        assert p.stat().st_size == record * expect, (k, p.stat().st_size // record, expect)
    w.close()
    assert p.stat().st_size == record * 20


def test_tlog_cut_mid_packet_reads_and_plots(tmp_path):
    p = tmp_path / "flight.tlog"
    write_tlog(p, n=40)
    whole = from_tlog(p)
    assert "warning" not in whole.meta
    data = p.read_bytes()
    from pymavlink.dialects.v20 import common as mavlink

    mav = mavlink.MAVLink(_Sink(), srcSystem=1, srcComponent=1)
    last = 8 + len(mavlink.MAVLink_servo_output_raw_message(780_000, 0, 1000, 1500, 1750, 1250, 0, 0, 0, 0).pack(mav))
    p.write_bytes(data[:len(data) - 5])          # inside the last record (a SERVO_OUTPUT_RAW)
    cut = read_log(p)
    assert len(cut) == 40 and cut.meta["warning"] == (
        f"truncated: the last {last - 5} bytes are a cut record and were dropped")
    np.testing.assert_array_equal(cut.x, whole.x)
    titles = plot_flight(cut, tmp_path / "cut.png")
    assert len(titles) == 6
    _check_png(tmp_path / "cut.png")

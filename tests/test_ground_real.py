"""The ground CLI driven as a user would (``python -m ground ...``) against the REAL pair.

The real ``tiltrotor autopilot`` and ``tiltrotor sitl`` processes run in
lockstep on free 127.0.0.1 UDP ports. The autopilot has two ground-station
endpoints, as a user would set it up:

* ``udpin:127.0.0.1:G``: the CLI reaches it with ``--url udpout:127.0.0.1:G``
  (commands, missions, parameters);
* ``udpout:127.0.0.1:R``: the autopilot streams telemetry there and the CLI
  listens with ``--url udpin:127.0.0.1:R`` (``watch``, ``record``).

Every wait is bounded (process time-outs, ``--timeout`` of the CLI).
"""

from __future__ import annotations

from mavlink_contract.mission import items_equal_on_wire
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ground.missionfile import load_mission
from pair_helpers import AIR, ROOT, free_port, stop, tiltrotor, wait_for_text

MISSIONS = ROOT / "missions"
NAMES = ("square", "pendulum-line", "survey")
EXTS = (".plan", ".waypoints", ".yaml")
ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
           MAVLINK20="1", COLUMNS="160", PYTHONUNBUFFERED="1")
PANELS = ("Path: flown vs reference", "Tracking error", "Body attitude", "Rotor tilt",
          "Load swing", "Inputs")


def ground(*argv, timeout_s: float = 30.0) -> subprocess.CompletedProcess:
    """Run ``python -m ground ARGV`` to completion (bounded)."""
    return subprocess.run([sys.executable, "-m", "ground", *map(str, argv)], cwd=ROOT, env=ENV,
                          capture_output=True, text=True, timeout=timeout_s)


def ok(p: subprocess.CompletedProcess) -> subprocess.CompletedProcess:
    assert p.returncode == 0, (p.args, p.returncode, p.stdout, p.stderr)
    assert "Traceback" not in p.stderr
    return p




class Pair:
    """A real autopilot + SITL in lockstep; ``cmd`` and ``tele`` are the CLI's two URLs."""

    def __init__(self, tmp: Path, sitl_duration: float | None, log: Path | None = None):
        self.tmp = tmp
        self.sitl_port, gcs_in, tele = free_port(), free_port(), free_port()
        self.cmd = f"udpout:127.0.0.1:{gcs_in}"
        self.tele = f"udpin:127.0.0.1:{tele}"
        self.ap_err, self.sitl_err = tmp / "autopilot.log", tmp / "sitl.log"
        self.log = log
        self.sitl = None
        self.ap = tiltrotor("autopilot", "--sitl-port", str(self.sitl_port),
                            "--gcs", f"udpin:127.0.0.1:{gcs_in}", "--gcs", f"udpout:127.0.0.1:{tele}",
                            stderr=open(self.ap_err, "w"))
        assert wait_for_text(self.ap_err, "autopilot:", 30) is not None, self.ap_err.read_text()
        if sitl_duration is not None:
            self.start_sitl(sitl_duration)

    def start_sitl(self, duration: float, speedup: float = 0.0) -> None:
        """The SITL for ``duration`` simulated s, lockstep, at most ``speedup`` times real time (0: uncapped)."""
        extra = ["--log", str(self.log)] if self.log is not None else []
        if speedup:
            extra += ["--set", f"sitl.lockstep_speedup={speedup:g}"]
        self.sitl = tiltrotor("sitl", "--port", str(self.sitl_port), "--duration", f"{duration:g}",
                              *extra, *AIR, stderr=open(self.sitl_err, "w"))
        assert wait_for_text(self.sitl_err, "listening", 30) is not None, self.sitl_err.read_text()

    def G(self, *argv, **kw) -> subprocess.CompletedProcess:
        """A command verb (connection options after the verb, as a user would type them)."""
        return ground(*argv, "--url", self.cmd, "--timeout", "5", **kw)

    def flying(self) -> bool:
        return self.sitl is not None and self.sitl.poll() is None and self.ap.poll() is None

    def close(self) -> None:
        for p in (self.sitl, self.ap):
            if p is not None:
                stop(p)
        for f in (self.ap_err, self.sitl_err):
            if f.exists():
                assert "Traceback" not in f.read_text(), f.read_text()


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    """The pair, the vehicle holding at home + 10 m; the SITL outlives the module's tests."""
    p = Pair(tmp_path_factory.mktemp("ground_real"), sitl_duration=3000)
    try:
        yield p
    finally:
        p.close()


# --- missions --------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", NAMES)
def test_upload_download_every_shipped_mission_in_every_format(pair, tmp_path, name):
    for ext in EXTS:
        src = MISSIONS / f"{name}{ext}"
        want = load_mission(src)
        n = len(want.items)
        p = ok(pair.G("mission", "upload", src))
        assert f"MISSION_ACK: accepted — {n} items from {src}" in p.stdout, p.stdout
        assert f"{n}/{n}" in p.stdout                        # the progress bar ended full
        out = tmp_path / f"down-{name}{ext}"
        p = ok(pair.G("mission", "download", out))
        assert f"downloaded {n} items to {out}" in p.stdout
        got = load_mission(out)
        assert len(got.items) == n, (src, out)
        for a, b in zip(want.items, got.items):
            assert items_equal_on_wire(a, b), (src, out, a, b)
        assert got.home is not None and abs(got.home.lat - want.home.lat) < 1e-6 \
            and abs(got.home.lon - want.home.lon) < 1e-6          # HOME_POSITION of the autopilot
    p = ok(pair.G("mission", "download"))                    # no FILE: a table
    assert f"mission on the autopilot ({n} items)" in p.stdout and "WAYPOINT" in p.stdout
    assert pair.flying(), pair.sitl_err.read_text()


# --- modes ------------------------------------------------------------------------------------------

def test_mode_and_law_changes_show_in_the_telemetry(pair):
    prev = "NLLS"
    for law in ("PENDULUM", "nlsd", "nlpt"):                # `mode LAW` switches the law, any case
        p = ok(pair.G("mode", law))
        assert f"law {prev} -> {law.upper()} (accepted)" in p.stdout, p.stdout
        prev = law.upper()
    p = ok(pair.G("mode", "HOLD"))                           # a flight mode
    assert "COMMAND_ACK DO_SET_MODE: accepted" in p.stdout and "HEARTBEAT: mode HOLD" in p.stdout, p.stdout
    p = ok(ground("watch", "--once", "--url", pair.tele, "--timeout", "5"))   # the telemetry stream
    assert "HOLD" in p.stdout and "NLPT" in p.stdout and "ARMED" in p.stdout and "Position NED" in p.stdout
    p = ok(ground("--url", pair.cmd, "--timeout", "5", "law", "NLLS"))       # options before the verb
    assert "law NLPT -> NLLS (accepted)" in p.stdout
    p = pair.G("mode", "TURBO")
    assert p.returncode == 2 and "unknown mode 'TURBO'" in p.stderr and "Traceback" not in p.stderr
    assert pair.flying(), pair.sitl_err.read_text()


# --- parameters -------------------------------------------------------------------------------------

def test_param_set_read_back_and_out_of_range_refused(pair):
    p = ok(pair.G("param", "list", "MIS_*"))
    assert "MIS_SPEED" in p.stdout and "RTL_ALT" not in p.stdout
    old = ok(pair.G("param", "get", "MIS_SPEED")).stdout.strip().split(" = ")[1]
    p = ok(pair.G("param", "set", "MIS_SPEED", "0.7"))
    assert f"MIS_SPEED: {old} -> 0.7 (accepted)" in p.stdout, p.stdout
    assert ok(pair.G("param", "get", "MIS_SPEED")).stdout.strip() == "MIS_SPEED = 0.7"
    p = pair.G("param", "set", "MIS_SPEED", "1000")         # range [0.05, 5]
    assert p.returncode == 1, (p.stdout, p.stderr)
    assert "refused 1000, still 0.7" in p.stdout and "outside [0.05, 5]" in p.stdout, p.stdout
    assert ok(pair.G("param", "get", "MIS_SPEED")).stdout.strip() == "MIS_SPEED = 0.7"
    p = pair.G("param", "set", "NO_SUCH_PARAM", "1")
    assert p.returncode == 2 and "unknown parameter" in p.stderr
    ok(pair.G("param", "set", "MIS_SPEED", old))
    assert pair.flying(), pair.sitl_err.read_text()


# --- telemetry ------------------------------------------------------------------------------------

def test_record_for_a_duration(pair, tmp_path):
    tlog = tmp_path / "hold.tlog"
    t0 = time.monotonic()
    p = ok(ground("record", tlog, "--duration", "2", "--url", pair.tele, "--timeout", "5"))
    assert time.monotonic() - t0 < 20
    assert f"recording system 1 to {tlog} for 2 s" in p.stdout
    assert re.search(rf"recorded \d+ messages \(\d+ types\) in 2\.\d s to {re.escape(str(tlog))}",
                     p.stdout), p.stdout
    from flightlog.log import read_log
    assert len(read_log(tlog)) >= 5                          # ATTITUDE rows from the flying pair


# --- a recorded mission flight, plotted ---------------------------------------------------------------

def test_record_a_mission_flight_and_plot_it_and_the_sitl_log(tmp_path):
    """Upload, start, record while the SITL flies the square from t = 0; plot the .tlog and the CSV.

    The autopilot streams its telemetry by the wall clock, so the lockstep pair is capped at 5x real time
    (``sitl.lockstep_speedup``): uncapped, a faster pair leaves fewer rows (9 at about 36x); at 10x (32 rows) a
    fresh-clone run on the two loaded cores once lost the position stream for over two of its periods, a gap of
    simulated seconds in the resampled position.
    The recording is given a generous ``--duration`` and ended with Ctrl-C once the SITL has finished.
    """
    tlog, csv = tmp_path / "flight.tlog", tmp_path / "flight.csv"
    png_tlog, png_csv = tmp_path / "tlog.png", tmp_path / "csv.png"
    fp = Pair(tmp_path, sitl_duration=None, log=csv)
    rec = None
    try:
        ok(fp.G("mission", "upload", MISSIONS / "square.plan"))
        # as from a terminal: Ctrl-C's default disposition even when this suite runs as a background job
        # (a non-interactive shell starts those with SIGINT ignored, and Python then never raises KeyboardInterrupt)
        rec = subprocess.Popen([sys.executable, "-m", "ground", "record", str(tlog), "--duration", "90",
                                "--url", fp.tele, "--timeout", "5"], cwd=ROOT, env=ENV,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        t0 = time.monotonic()
        while not tlog.exists() or tlog.stat().st_size == 0:      # recording has begun
            assert rec.poll() is None, rec.communicate()
            assert time.monotonic() - t0 < 10
            time.sleep(0.05)
        p = fp.G("arm")                                     # no sensor frame yet: the pre-arm check refuses
        assert p.returncode == 1 and "PREARM: no sensor frame yet" in p.stdout, p.stdout
        p = ok(fp.G("start"))                               # airborne spawn: armed at the first frame
        assert "COMMAND_ACK MISSION_START: accepted" in p.stdout
        fp.start_sitl(30, speedup=5)                        # the mission flies from t = 0
        assert fp.sitl.wait(60) == 0, fp.sitl_err.read_text()
        assert "completed at t=30.00" in fp.sitl_err.read_text()
        assert rec.poll() is None, rec.communicate()
        time.sleep(0.5)
        rec.send_signal(signal.SIGINT)                      # Ctrl-C ends the recording cleanly
        out, err = rec.communicate(timeout=30)
        assert rec.returncode == 0, (out, err)
        assert "recording system 1" in out and "recorded" in out
    finally:
        if rec is not None and rec.poll() is None:
            rec.kill()
            rec.wait(10)
        fp.close()

    from pymavlink import mavutil
    conn = mavutil.mavlink_connection(str(tlog), dialect="all")
    kinds, reached, texts = set(), [], []
    while (m := conn.recv_match()) is not None:
        kinds.add(m.get_type())
        if m.get_type() == "MISSION_ITEM_REACHED":
            reached.append(m.seq)
        elif m.get_type() == "STATUSTEXT":
            texts.append(m.text)
    conn.close()
    assert {"HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED", "NAMED_VALUE_FLOAT",
            "POSITION_TARGET_LOCAL_NED", "MISSION_CURRENT"} <= kinds, kinds
    assert reached == [1, 2, 3, 4, 5], reached            # the whole square, in the recording
    assert any("mission complete" in t for t in texts), texts

    import matplotlib.image as mpimg
    outputs = {}
    for log, png in ((tlog, png_tlog), (csv, png_csv)):
        p = outputs[log] = ok(ground("plot", log, "-o", png))
        assert f"{log}: " in p.stdout and f"-> {png}" in p.stdout
        for panel in PANELS:
            assert panel in p.stdout, (log, panel, p.stdout)
        img = mpimg.imread(png)
        assert img.shape[0] > 500 and img.shape[1] > 500
        assert img[..., :3].std() > 0.05                  # not blank
    assert "Position estimate error" in outputs[csv].stdout   # the SITL log has the true state too
    from flightlog.log import read_log
    flown = read_log(tlog)
    assert flown.t[-1] - flown.t[0] > 20.0                # sim time of the recorded flight
    xy = flown.q[:, :2]
    # rows are the ATTITUDE samples (62 measured at 5x): the position, resampled onto them, is NaN only before its
    # first sample or after its last, as the end of a recording may cut it
    known = np.flatnonzero(np.isfinite(xy).all(axis=1))
    assert known.size >= 10 and known[-1] - known[0] + 1 == known.size, (len(xy), known)
    span = xy[known].max(axis=0) - xy[known].min(axis=0)
    assert span.max() > 2.0                               # it flew the 2.5 m square, not a hover


# --- last: a known autopilot defect (it ends the module pair's flight) --------------------------------

def test_switching_to_hinf_in_flight_keeps_flying(pair):
    assert pair.flying()
    p = ok(pair.G("law", "HINF"))
    assert "-> HINF (accepted)" in p.stdout
    try:
        pair.sitl.wait(4.0)                                 # several simulated seconds in lockstep
    except subprocess.TimeoutExpired:
        pass
    assert pair.flying(), pair.sitl_err.read_text()

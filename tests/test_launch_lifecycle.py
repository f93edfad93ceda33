"""However ``tiltrotor launch`` ends, both children stop; a killed SITL keeps all but the last second of its log.

Every test starts the real processes on free 127.0.0.1 ports and kills, in its
``finally``, only the processes it started (by pid).
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from flightlog import read_csv
from pair_helpers import ROOT, env, free_port, stop, tiltrotor, wait_for_text

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc and PR_SET_PDEATHSIG")


def _state(pid: int) -> str | None:
    """Process state letter from /proc (R, S, Z, ...), or None when there is no such process."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return None


def _ppid(pid: int) -> int | None:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return int(f.read().rsplit(")", 1)[1].split()[1])
    except (FileNotFoundError, ProcessLookupError):
        return None


def _gone(pid: int) -> bool:
    return _state(pid) in (None, "Z", "X")


def _seconds_until_gone(pids, timeout: float) -> float | None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if all(_gone(p) for p in pids):
            return time.monotonic() - t0
        time.sleep(0.02)
    return None


def _kill_leftovers(pids) -> None:
    for p in pids:
        if not _gone(p):
            try:
                os.kill(p, signal.SIGKILL)
            except ProcessLookupError:
                pass


def _start_launch(tmp_path, *extra):
    """``tiltrotor launch`` flying a long lockstep hold, its work directory in ``tmp_path / "tmp"``; returns (proc,
    stderr path, log path, child pids)."""
    err = tmp_path / "launch.err"
    log = tmp_path / "flight.csv"
    (tmp_path / "tmp").mkdir()
    proc = subprocess.Popen([sys.executable, "-m", "tiltrotor.cli", "launch", "--duration", "600", "--json",
                             "--log", str(log), *extra], cwd=ROOT, env={**env(), "TMPDIR": str(tmp_path / "tmp")},
                            stdout=subprocess.PIPE, stderr=open(err, "w"), text=True)
    assert wait_for_text(err, "SITL started (pid", 90) is not None, err.read_text()
    text = err.read_text()
    ap_pid = int(re.search(r"autopilot up \(pid (\d+)", text).group(1))
    sitl_pid = int(re.search(r"SITL started \(pid (\d+)\)", text).group(1))
    # The pids are launch's children (checked in /proc, not taken on trust).
    assert _ppid(ap_pid) == proc.pid and _ppid(sitl_pid) == proc.pid
    assert wait_for_text(log, "\n0.5,", 60) is not None      # flying: half a second of log on disk
    return proc, err, log, (ap_pid, sitl_pid)


@linux_only
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_a_signal_to_launch_stops_both_children(tmp_path, sig):
    proc, err, log, pids = _start_launch(tmp_path)
    try:
        proc.send_signal(sig)
        # Measured 0.27-0.66 s (both children exit on their SIGTERM); 3 s is the bound the issue sets.
        took = _seconds_until_gone(pids, 3.0)
        assert took is not None, f"children {[p for p in pids if not _gone(p)]} still running 3 s after {sig!r}"
        assert proc.wait(10) == 130
        assert "interrupted, stopping both processes" in err.read_text()
        assert "Traceback" not in err.read_text()
        assert not list((tmp_path / "tmp").iterdir())     # its work directory (the children's logs) is gone
        # The SITL closed its log on the SIGTERM: whole rows only, no warning.
        flight = read_csv(log)
        assert "warning" not in flight.meta and len(flight) > 50
    finally:
        _kill_leftovers([proc.pid, *pids])


@linux_only
def test_launch_killed_outright_still_takes_its_children_down(tmp_path):
    """SIGKILL cannot be caught: the kernel's parent-death signal (PR_SET_PDEATHSIG) stops the children."""
    proc, _, _, pids = _start_launch(tmp_path)
    try:
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        took = _seconds_until_gone(pids, 3.0)      # measured 0.28 s
        assert took is not None, f"children {[p for p in pids if not _gone(p)]} outlived a SIGKILLed launch"
    finally:
        _kill_leftovers(pids)


@linux_only
def test_a_child_dying_stops_the_other_and_fails_the_flight(tmp_path):
    proc, err, _, (ap_pid, sitl_pid) = _start_launch(tmp_path)
    try:
        os.kill(ap_pid, signal.SIGKILL)
        took = _seconds_until_gone([sitl_pid], 3.0)
        assert took is not None, "the SITL outlived its autopilot by 3 s"
        out, _ = proc.communicate(timeout=30)
        assert proc.returncode == 1
        assert "autopilot exited during the flight" in err.read_text()
        named = re.search(r"autopilot exited during the flight \(see (\S+)\)", err.read_text()).group(1)
        assert Path(named).is_file() and Path(named).parent.parent == tmp_path / "tmp"   # kept: the message names it
        summary = json.loads(out)
        assert summary["stable"] is False
        # The killed autopilot wrote no report; launch still names its pid and return code.
        assert summary["processes"]["autopilot"] == {"pid": ap_pid, "returncode": -signal.SIGKILL}
        assert summary["processes"]["sitl"]["status"] == "interrupted"
    finally:
        _kill_leftovers([proc.pid, ap_pid, sitl_pid])


def test_an_exception_in_launch_stops_both_children(tmp_path, monkeypatch):
    """An error inside launch (here raised while watching the flight) stops both children before it propagates."""
    import argparse

    from tiltrotor import launch_cmd

    seen = {}

    def watch_then_fail(client, ap, sitl, flight, duration, show, say, cycle=None):
        seen["pids"] = (ap.pid, sitl.pid)
        assert wait_for_text(tmp_path / "f.csv", "\n0.5,", 60) is not None
        raise RuntimeError("boom")

    monkeypatch.setattr(launch_cmd, "_watch", watch_then_fail)
    args = argparse.Namespace(mission=None, mode="NLLS", lockstep=True, duration=600.0, seed=0, estimator="lkfui",
                              scenario=None, log=str(tmp_path / "f.csv"), gcs=[], json=True, timeout=60.0)
    try:
        with pytest.raises(RuntimeError, match="boom"):
            launch_cmd.run(args)
        assert all(_gone(p) for p in seen["pids"]), "a child outlived the exception"
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL       # launch's handlers are gone again
    finally:
        _kill_leftovers(seen.get("pids", ()))


def test_children_report_in_json_and_launch_keeps_its_numbers(tmp_path):
    """``launch --json`` prints the figures it printed when it scraped log lines, now from the children's JSON."""
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    out = subprocess.run([sys.executable, "-m", "tiltrotor.cli", "launch", "--duration", "3", "--json",
                          "--log", str(tmp_path / "f.csv")], cwd=ROOT, env={**env(), "TMPDIR": str(scratch)},
                         capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "f.csv").stat().st_size > 0 and not list(scratch.iterdir())   # its work directory is gone
    s = json.loads(out.stdout)
    assert {"mse", "max_swing", "est_err", "t_end", "stable", "items_reached", "realtime_factor", "jitter_ms",
            "log"} <= set(s)
    sitl, ap = s["processes"]["sitl"], s["processes"]["autopilot"]
    assert sitl["status"] == "completed" and sitl["exit_code"] == 0 and sitl["steps"] == 300
    assert sitl["t_end"] == pytest.approx(3.0) and sitl["resent_frames"] == 0 and sitl["bad_packets"] == 0
    assert s["realtime_factor"] == sitl["realtime_factor"] == pytest.approx(3.0 / sitl["wall_s"])
    # The autopilot answered every frame (one more: the last frame, after which the SITL stops).
    assert ap["steps"] in (300, 301) and ap["bad_packets"] == 0 and ap["loop"] is None
    assert s["jitter_ms"] == {"step_p50": ap["step_ms"]["p50"], "step_p99": ap["step_ms"]["p99"]}
    assert 0 < ap["step_ms"]["p50"] <= ap["step_ms"]["p99"] <= ap["step_ms"]["max"]
    # 10 Hz DGPS over 3 s: about 30 fixes, none rejected.
    assert 28 <= ap["estimator"]["fixes_used"] <= 31 and ap["estimator"]["fixes_rejected"] == 0


def test_sigkilled_sitl_keeps_all_but_the_last_second_of_its_log(tmp_path):
    """kill -9 of a SITL mid-flight: its CSV holds every row up to at most 1 s before the kill."""
    port = free_port()
    log, ap_report = tmp_path / "flight.csv", tmp_path / "ap.json"
    ap = tiltrotor("autopilot", "--sitl-port", str(port), "--gcs", f"udpout:127.0.0.1:{free_port()}",
                   "--exit-on-sitl-loss", "1", "--report-json", str(ap_report), stderr=open(tmp_path / "ap.log", "w"))
    sitl = None
    try:
        assert wait_for_text(tmp_path / "ap.log", "autopilot:", 60) is not None
        sitl = tiltrotor("sitl", "--port", str(port), "--duration", "600", "--log", str(log),
                         stderr=open(tmp_path / "sitl.log", "w"))
        assert wait_for_text(log, "\n4,", 120) is not None         # 4 simulated seconds flown
        sitl.send_signal(signal.SIGKILL)
        sitl.wait(10)
        assert ap.wait(15) == 4                                    # the autopilot notices and exits
        t_kill = json.loads(ap_report.read_text())["t_end"]        # the last frame it answered
        flight = read_csv(log)
        assert flight.t[0] == 0.0 and np.allclose(np.diff(flight.t), 0.01)   # contiguous rows from t = 0
        lost = t_kill - flight.t[-1]
        # Rows reach the OS every 0.5 s of log time: at most 0.5 s (+ one period) lost, never the 1 s allowed.
        assert -0.011 <= lost <= 0.51, (t_kill, flight.t[-1])
    finally:
        for p in (sitl, ap):
            if p is not None:
                stop(p)


def test_lockstep_sitl_sends_the_true_state_only_to_a_truth_autopilot():
    """As the offline runner: the true state rides every frame only for ``--estimator truth`` (the first frame,
    re-sent until answered, always carries it); a ``--set`` of the user's comes after and wins."""
    from tiltrotor import launch_cmd
    from tiltrotor.cli import build_parser

    def sitl_sets(*argv):
        args = build_parser().parse_args(["launch", *argv])
        _, sitl_cmd = launch_cmd._commands(args, 1, 2, "f.csv")
        return [sitl_cmd[i + 1] for i, a in enumerate(sitl_cmd) if a == "--set"]

    assert sitl_sets("--lockstep") == ["sitl.send_truth=false"]
    assert sitl_sets("--lockstep", "--estimator", "truth") == []
    assert sitl_sets("--realtime") == []
    assert sitl_sets("--lockstep", "--set", "sitl.send_truth=true") == ["sitl.send_truth=false", "sitl.send_truth=true"]


def test_the_work_directory_keeps_only_what_launch_named(tmp_path):
    """The children's logs and reports go; the flight log stays when the summary names it (no ``--log``);
    everything stays when a message pointed at a file there."""
    from tiltrotor.launch_cmd import _tidy

    def workdir(name):
        d = tmp_path / name
        d.mkdir()
        for f in ("autopilot.log", "autopilot.json", "sitl.log", "sitl.json", "flight.csv"):
            (d / f).write_text("x")
        return d

    d = workdir("scored")
    _tidy(d, ["armed at t = 0.0 s"], str(d / "flight.csv"))
    assert [p.name for p in d.iterdir()] == ["flight.csv"]
    d = workdir("interrupted")
    _tidy(d, ["tiltrotor launch: interrupted, stopping both processes"], None)
    assert not d.exists()
    d = workdir("failed")
    _tidy(d, [f"SITL ended with status 3 (see {d / 'sitl.log'})"], None)
    assert len(list(d.iterdir())) == 5

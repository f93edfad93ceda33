"""The real MAVProxy (1.8.75, the venv's ``mavproxy.py``) flying the real autopilot + SITL pair (lockstep, landed
spawn) through its command line: mode names from the shipped ``custom_mode_map.json``, a QGC WPL 110 mission,
parameters (one refused), arm, take-off, hold, mission, RTL and the landing's own disarm.

MAVProxy reads commands from its stdin (a pipe: no ``--non-interactive``/``--daemon``), prints to stdout; a reader
thread collects the lines and the test waits for substrings, every wait bounded. A pymavlink sniffer on a second
``--gcs`` endpoint of the autopilot watches the numbers (HEARTBEAT custom_mode, GLOBAL_POSITION_INT, landed state).
HOME is a temporary directory (the mode map goes to ``$HOME/.pymavlink``), cwd is ``tmp_path``, ``--no-state``.
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from pair_helpers import ROOT, env, free_port, stop, tiltrotor, wait_for_text

MAVPROXY = Path(sys.executable).parent / "mavproxy.py"
SQUARE = ROOT / "missions" / "square.waypoints"

pytestmark = pytest.mark.skipif(not MAVPROXY.exists(), reason=f"MAVProxy not installed ({MAVPROXY})")

# custom_mode (mavlink_contract/modes.py, PX4 layout)
STANDBY, TAKEOFF, HOLD, MISSION, RTL, LAND = 0x01040000, 0x02040000, 0x03040000, 0x04040000, 0x05040000, 0x06040000
ARMED_FLAG = 128                       # MAV_MODE_FLAG_SAFETY_ARMED
ON_GROUND, IN_AIR = 1, 2               # MAV_LANDED_STATE
PROMPT = re.compile(r"^(?:[A-Z0-9_]+> )+")


class MavProxy:
    """MAVProxy driven through its stdin; stdout lines collected by a thread (with wall-clock stamps)."""

    def __init__(self, args: list[str], home: Path, cwd: Path, transcript: Path):
        e = dict(os.environ, HOME=str(home), PYTHONUNBUFFERED="1")
        e.pop("PYTHONPATH", None)
        e.pop("MAVLINK20", None)
        self.t0 = time.monotonic()
        self.how = None                        # how it ended: "exit", "SIGTERM", "SIGKILL"
        self.lines: list[tuple[float, str]] = []
        self._lock = threading.Lock()
        self._log = open(transcript, "w")
        self.proc = subprocess.Popen([str(MAVPROXY), *args], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, bufsize=1, env=e, cwd=cwd)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            t = time.monotonic() - self.t0
            with self._lock:       # the prompt ("MAV> ", "HOLD> ") has no newline: it starts the next line
                self.lines.append((t, PROMPT.sub("", line.rstrip("\n"))))
            if not self._log.closed:
                self._log.write(f"{t:7.2f} | {line}")
                self._log.flush()

    def mark(self) -> int:
        with self._lock:
            return len(self.lines)

    def send(self, command: str) -> int:
        """Send one command line; return the mark (the index of the next output line)."""
        mark = self.mark()
        self._log.write(f"{time.monotonic() - self.t0:7.2f} >> {command}\n")
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()
        return mark

    def find(self, pattern: str, since: int = 0) -> tuple[int, str] | None:
        rx = re.compile(pattern)
        with self._lock:
            for i in range(since, len(self.lines)):
                if rx.search(self.lines[i][1]):
                    return i, self.lines[i][1]
        return None

    def expect(self, pattern: str, timeout: float, since: int = 0) -> tuple[int, str]:
        """Wait (at most ``timeout`` s) for a line matching the regex ``pattern`` at or after line ``since``."""
        end = time.monotonic() + timeout
        while True:
            hit = self.find(pattern, since)
            if hit is not None:
                return hit
            if time.monotonic() > end or (self.proc.poll() is not None and not self._reader.is_alive()):
                raise AssertionError(f"MAVProxy: no line matching {pattern!r} within {timeout} s; since line "
                                     f"{since}:\n" + "\n".join(self.text(since).splitlines()[-40:]))
            time.sleep(0.02)

    def find_last(self, pattern: str) -> tuple[float, str] | None:
        """(time, line) of the last line matching ``pattern``."""
        rx = re.compile(pattern)
        with self._lock:
            for t, line in reversed(self.lines):
                if rx.search(line):
                    return t, line
        return None

    def text(self, since: int = 0) -> str:
        with self._lock:
            return "\n".join(f"{t:7.2f} | {s}" for t, s in self.lines[since:])

    def close(self) -> int | None:
        """``exit`` and close stdin, then SIGTERM, then SIGKILL; ``how`` says which one ended it."""
        p = self.proc
        if p.poll() is None:
            try:
                self.send("exit")
                p.stdin.close()
            except (BrokenPipeError, OSError, ValueError):
                pass
            for how, act in (("exit", None), ("SIGTERM", p.terminate), ("SIGKILL", p.kill)):
                if act is not None:
                    act()
                try:
                    p.wait(10 if how == "exit" else 5)
                    self.how = how
                    break
                except subprocess.TimeoutExpired:
                    continue
        self._reader.join(5)
        if not self._log.closed:
            self._log.close()
        return p.returncode


class Sniffer:
    """A passive pymavlink ground station on a udpin endpoint: the last HEARTBEAT, the altitude, landed state."""

    def __init__(self, port: int):
        from pymavlink import mavutil

        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=254, dialect="common")
        self.t0 = time.monotonic()
        self.heartbeats: list[tuple[float, int, int]] = []       # (wall t, custom_mode, base_mode)
        self.alt: list[tuple[float, float]] = []                 # (wall t, relative_alt m)
        self.distance: list[tuple[float, float]] = []            # (wall t, horizontal distance from the start m)
        self._start = None
        self.landed: list[tuple[float, int]] = []
        self.texts: list[tuple[float, str]] = []
        self.reached: list[int] = []
        self.mission_state: list[int] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            m = self.conn.recv_match(blocking=True, timeout=0.2)
            if m is None or m.get_srcSystem() != 1 or m.get_type() == "BAD_DATA":
                continue
            t = time.monotonic() - self.t0
            kind = m.get_type()
            if kind == "HEARTBEAT" and m.get_srcComponent() == 1:
                self.heartbeats.append((t, m.custom_mode, m.base_mode))
            elif kind == "GLOBAL_POSITION_INT":
                self.alt.append((t, m.relative_alt / 1000.0))
                lat, lon = m.lat * 1e-7, m.lon * 1e-7
                if self._start is None:
                    self._start = lat, lon
                north = math.radians(lat - self._start[0]) * 6378137.0
                east = math.radians(lon - self._start[1]) * 6378137.0 * math.cos(math.radians(lat))
                self.distance.append((t, math.hypot(north, east)))
            elif kind == "EXTENDED_SYS_STATE":
                self.landed.append((t, m.landed_state))
            elif kind == "STATUSTEXT":
                self.texts.append((t, m.text))
            elif kind == "MISSION_ITEM_REACHED":
                self.reached.append(m.seq)
            elif kind == "MISSION_CURRENT":
                self.mission_state.append(getattr(m, "mission_state", 0))

    def mode(self) -> tuple[int, bool] | None:
        """(custom_mode, armed) of the last HEARTBEAT."""
        if not self.heartbeats:
            return None
        _, custom, base = self.heartbeats[-1]
        return custom, bool(base & ARMED_FLAG)

    def entered(self, custom: int, after: float = 0.0) -> float | None:
        """Wall time of the first HEARTBEAT in mode ``custom`` after ``after``."""
        for t, c, _ in list(self.heartbeats):
            if c == custom and t > after:
                return t
        return None

    def altitude(self, before: float | None = None) -> float:
        """relative_alt (m) of the last GLOBAL_POSITION_INT (received at or before ``before``)."""
        samples = [a for t, a in list(self.alt) if before is None or t <= before]
        return samples[-1] if samples else float("nan")

    def wait(self, what, timeout: float, desc: str):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            got = what()
            if got:
                return got
            time.sleep(0.02)
        raise AssertionError(f"sniffer: {desc} not seen within {timeout} s (mode {self.mode()}, "
                             f"alt {self.altitude():.2f} m, landed {self.landed[-1:]})")

    def close(self, dump: Path | None = None) -> None:
        self._stop.set()
        self._thread.join(5)
        self.conn.close()
        if dump is not None:             # the numbers, for a failure's post-mortem
            events = [(t, f"HEARTBEAT custom_mode={c:#010x} armed={bool(b & ARMED_FLAG)}")
                      for i, (t, c, b) in enumerate(self.heartbeats)
                      if i == 0 or (c, b) != self.heartbeats[i - 1][1:]]
            events += [(t, f"alt {a:.3f}") for t, a in self.alt]
            events += [(t, f"landed_state {s}") for i, (t, s) in enumerate(self.landed)
                       if i == 0 or s != self.landed[i - 1][1]]
            events += [(t, f"STATUSTEXT {x}") for t, x in self.texts]
            dump.write_text("".join(f"{t:7.2f} {x}\n" for t, x in sorted(events)))


def _wpl_rows(path: Path) -> list[str]:
    """The items of a QGC WPL 110 file as MAVProxy's ``wp list`` prints them (the part before p1=)."""
    rows = []
    for line in path.read_text().splitlines()[1:]:
        if line.strip():
            f = line.split("\t")
            rows.append(f"{int(f[3])} {int(f[2])} {float(f[8]):.10f} {float(f[9]):.10f} {float(f[10]):f}")
    return rows


def test_mavproxy_flies_the_pair(tmp_path, monkeypatch):
    t_start = time.monotonic()
    home, work = tmp_path / "home", tmp_path / "cwd"
    home.mkdir()
    work.mkdir()

    # the shipped mode map, installed by the ground CLI into $HOME/.pymavlink
    e = dict(env(), HOME=str(home))
    out = subprocess.run([sys.executable, "-m", "ground", "mavproxy-map", "--install"], cwd=ROOT, env=e,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert (home / ".pymavlink" / "custom_mode_map.json").exists() and "STANDBY" in out.stdout

    monkeypatch.setenv("MAVLINK20", "1")
    sitl_port, mpx_port, sniff_port = free_port(), free_port(), free_port()
    ap_err, sitl_err = tmp_path / "ap.log", tmp_path / "sitl.log"
    sniffer = Sniffer(sniff_port)
    ap = sitl = mpx = None
    took = {}

    def lap(name):
        took[name] = round(time.monotonic() - t_start, 2)

    try:
        ap = tiltrotor("autopilot", "--sitl-port", str(sitl_port), "--gcs", f"udpout:127.0.0.1:{mpx_port}",
                       "--gcs", f"udpout:127.0.0.1:{sniff_port}", stderr=open(ap_err, "w"))
        assert wait_for_text(ap_err, "autopilot:", 30) is not None, ap_err.read_text()
        # lockstep, landed spawn; the test stops it long before these simulated seconds are up. At most 8x real
        # time: the sniffer's positions and MAVProxy's "Mode ..." lines follow the wall clock (its 1 Hz heartbeats);
        # uncapped, at 30-40x, the square's far corner fell between two samples, and at 15x the RTL, 1.9 s of wall
        # time, once passed without a heartbeat showing it
        sitl = tiltrotor("sitl", "--port", str(sitl_port), "--duration", "3000", "--set", "sitl.lockstep_speedup=8",
                         stderr=open(sitl_err, "w"))
        assert wait_for_text(sitl_err, "listening", 30) is not None, sitl_err.read_text()

        mpx = MavProxy([f"--master=udpin:127.0.0.1:{mpx_port}", "--no-state",
                        "--default-modules=param,wp,arm,mode", "--cmd=set param_ftp 0; set requireexit 1"],
                       home, work, tmp_path / "mavproxy.txt")
        mpx.expect(r"online system 1", 60)
        lap("online")
        # the mode by name, from the map (without it pymavlink names it "Mode(17039360)")
        mpx.expect(r"^Mode STANDBY$", 10)
        assert sniffer.mode() == (STANDBY, False)
        mpx.expect(r"^Received \d+ parameters$", 30)
        lap("params")

        # the mission: a QGC WPL 110 file, uploaded, then read back
        rows = _wpl_rows(SQUARE)
        m = mpx.send(f"wp load {SQUARE}")
        mpx.expect(rf"^Sent all {len(rows)} waypoints$", 20, m)
        mpx.expect(r"^Got MISSION_ACK: TYPE_MISSION: ACCEPTED$", 20, m)
        mpx.expect(rf"^AP: mission of {len(rows)} items accepted$", 20, m)
        m = mpx.send("wp list")
        mpx.expect(rf"^Requesting {len(rows)} waypoints", 10, m)
        for row in rows:                   # "cmd frame lat lon alt p1=.. p2=.. p3=.. p4=.. cur=.. auto=.."
            m = mpx.expect("^" + re.escape(row) + " p1=", 20, m)[0] + 1
        lap("mission loaded")

        # parameters: set and read back; a refused value keeps the old one
        m = mpx.send("param show MIS_TAKEOFF_ALT")
        mpx.expect(r"^MIS_TAKEOFF_ALT\s+5\.0$", 10, m)
        m = mpx.send("param set MIS_TAKEOFF_ALT 4")
        _show(mpx, "MIS_TAKEOFF_ALT", "4.0", 10)
        m = mpx.send("param set CTL_LAW 1")
        mpx.expect(r"^AP: law NLPT$", 10, m)
        _show(mpx, "CTL_LAW", "1.0", 10)
        m = mpx.send("param set CTL_LAW 3")          # PENDULUM on the ground: refused, the old value sent back
        # the autopilot's one-message STATUSTEXT cuts the reason at 50 characters ("... PENDULUM cannot ")
        mpx.expect(r"^AP: PARAM refused: CTL_LAW: rejected \(PENDULUM", 10, m)
        # MAVProxy tries 3 times (1 s apart), then gives up with the value it got back
        mpx.expect(r"^Failed to set CTL_LAW to 3 \(invalid returned value 1\.0\)$", 10, m)
        m = mpx.send("param show CTL_LAW")
        mpx.expect(r"^CTL_LAW\s+1\.0$", 10, m)
        assert mpx.find(r"^Failed to set (MIS_TAKEOFF_ALT|CTL_LAW to 1\b)") is None      # the accepted ones
        assert sum("PARAM refused: CTL_LAW" in x for _, x in sniffer.texts) == 3
        lap("params set")

        # arm, take off to MIS_TAKEOFF_ALT (4 m), hold there
        assert sniffer.landed[-1][1] == ON_GROUND
        m = mpx.send("arm throttle")
        mpx.expect(r"^ARMED$", 10, m)
        _announce_window(mpx)
        m = mpx.send("mode TAKEOFF")     # at once: armed on the ground, the autopilot disarms after 10 s simulated
        mpx.expect(r"^Mode TAKEOFF$", 10, m)
        t_takeoff = sniffer.wait(lambda: sniffer.entered(TAKEOFF), 10, "TAKEOFF")
        t_hold = sniffer.wait(lambda: sniffer.entered(HOLD, t_takeoff), 60, "HOLD after the take-off")
        alt_at_hold = sniffer.altitude(before=t_hold)
        mpx.expect(r"^Mode HOLD$", 10, m)
        sniffer.wait(lambda: abs(sniffer.altitude() - 4.0) < 0.15 and sniffer.landed[-1][1] == IN_AIR, 30,
                     "hovering at 4 m")
        lap("take-off")
        m = mpx.send("mode HOLD")
        mpx.expect(r"^Got COMMAND_ACK: DO_SET_MODE: ACCEPTED$", 10, m)
        time.sleep(0.5)
        assert sniffer.mode() == (HOLD, True) and abs(sniffer.altitude() - 4.0) < 0.15
        alt_held = sniffer.altitude()

        # the uploaded square, from where the vehicle is
        _announce_window(mpx)
        m = mpx.send("mode MISSION")
        mpx.expect(r"^Mode MISSION$", 10, m)
        t_mission = sniffer.heartbeats[-1][0]
        for seq in range(2, len(rows)):
            mpx.expect(rf"^waypoint {seq}$", 60, m)
        mpx.expect(r"^AP: mission complete: holding$", 60, m)
        sniffer.wait(lambda: 5 in sniffer.mission_state and sniffer.mode() == (HOLD, True), 10,
                     "the mission's end (MISSION_CURRENT COMPLETE), holding")
        assert set(range(2, len(rows))) <= set(sniffer.reached)
        excursion = max(d for t, d in sniffer.distance if t >= t_mission)
        assert 3.0 < excursion < 4.5                  # the square's 2.5 m sides: the far corner 3.54 m from home
        lap("mission flown")

        # return, land, disarm by itself
        _announce_window(mpx)
        m = mpx.send("mode RTL")
        mpx.expect(r"^Mode RTL$", 10, m)
        mpx.expect(r"^AP: landed ", 120, m)
        mpx.expect(r"^DISARMED$", 30, m)
        sniffer.wait(lambda: sniffer.mode() == (STANDBY, False), 10, "STANDBY, disarmed")
        sniffer.wait(lambda: sniffer.landed[-1][1] == ON_GROUND, 10, "landed state ON_GROUND")
        assert sniffer.altitude() < 0.3
        assert sniffer.distance[-1][1] < 0.5
        lap("landed")
        mpx.expect(r"^Mode STANDBY$", 10, m)

        code = mpx.close()
        lap("mavproxy exited")
        # ended by `exit`, no signal needed; MAVProxy 1.8.75 then always exits with 1 (mavproxy.py's last line)
        assert mpx.how == "exit" and code == 1, (mpx.how, code)
        assert list(work.iterdir()) == []            # --no-state: no mav.tlog / mav.parm in the cwd
        assert ap.poll() is None and sitl.poll() is None
        print(f"\nMAVProxy flight: laps {took}; altitude at HOLD {alt_at_hold:.3f} m, held {alt_held:.3f} m; "
              f"square excursion {excursion:.2f} m; items reached {sniffer.reached}")
    finally:
        if mpx is not None:
            mpx.close()
        for p in (sitl, ap):
            if p is not None:
                stop(p)
        sniffer.close(tmp_path / "sniffer.txt")
    for f in (ap_err, sitl_err):
        assert "Traceback" not in f.read_text()
    print(sitl_err.read_text().strip().splitlines()[-1])       # simulated time, wall time, real-time factor
    assert "Traceback" not in mpx.text() and "No module named" not in mpx.text()


def _show(mpx: MavProxy, name: str, value: str, timeout: float) -> None:
    """``param show NAME`` (MAVProxy's cache, updated by the PARAM_VALUE the set brings back) until it shows
    ``value``, bounded."""
    end = time.monotonic() + timeout
    while True:
        m = mpx.send(f"param show {name}")
        hit = mpx.expect(rf"^{name}\s+-?[\d.]+$", 5, m)
        if hit[1].split()[-1] == value:
            return
        assert time.monotonic() < end, f"param show {name}: {hit[1]!r}, expected {value}"
        time.sleep(0.2)


def _announce_window(mpx: MavProxy) -> None:
    """MAVProxy announces a mode at most every 2 s (mavproxy_link.py: last_mode_announce + 2): wait until that
    window has passed, so that the next mode is printed on the next HEARTBEAT rather than maybe never (a mode
    shorter than 2 s after the last announcement is skipped)."""
    hit = mpx.find_last(r"^Mode ")
    if hit is not None:
        wait = hit[0] + 2.1 - (time.monotonic() - mpx.t0)
        if wait > 0:
            time.sleep(wait)

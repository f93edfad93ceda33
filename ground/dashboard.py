"""``watch``: a live terminal dashboard of the autopilot, drawn with rich.

:class:`DashboardState` folds received MAVLink messages into the latest values
(mode, arming, position and reference, tracking error, load swing, rotor tilt,
thrusts, estimator bound, GPS, link quality, loop jitter); :func:`render` draws
them; :func:`run_watch` refreshes at ``refresh_hz`` (default 8 Hz) until ``q``,
Ctrl-C, ``duration`` or, with ``once``, after one snapshot.

Sources: HEARTBEAT (flight mode, armed), EXTENDED_SYS_STATE (landed state), LOCAL_POSITION_NED and
GLOBAL_POSITION_INT (position), POSITION_TARGET_LOCAL_NED (reference, NED),
ATTITUDE, GPS_RAW_INT, SYS_STATUS and NAMED_VALUE_FLOAT ``gamma1``,
``gamma2``, ``alphaR``, ``alphaL``, ``fR``, ``fL``, ``tauR``, ``tauL``,
``est_sigma`` (1σ position bound, m), ``jitter_ms`` and ``law`` (CTL_LAW). Anything not received
shows "—"; anything older than :data:`STALE_S` is dimmed.
"""

from __future__ import annotations

import math
import os
import select
import sys
import time
from contextlib import contextmanager

from pymavlink.dialects.v20 import all as mavlink
from rich.console import Group
from rich.panel import Panel
from rich.table import Table
from rich.text import Text

from mavlink_contract.modes import law_name, mode_name

__all__ = ["DashboardState", "render", "run_watch", "DASH", "STALE_S"]

DASH = "—"
STALE_S = 3.0
_DEG = 180.0 / math.pi
NAMED = ("gamma1", "gamma2", "alphaR", "alphaL", "fR", "fL", "tauR", "tauL", "est_sigma", "jitter_ms")

_FIX = {0: "no GPS", 1: "no fix", 2: "2D", 3: "3D", 4: "DGPS", 5: "RTK float", 6: "RTK fixed",
        7: "static", 8: "PPP"}


def _name(raw) -> str:
    if isinstance(raw, (bytes, bytearray)):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0].strip()


_LANDED = {0: "undefined", 1: "on the ground", 2: "in the air", 3: "taking off", 4: "landing"}


class DashboardState:
    """Latest values received from one autopilot.

    Parameters
    ----------
    sysid : int, optional
        Only messages from this system are used (default: any non-GCS).
    clock : callable
        Monotonic time source.
    """

    def __init__(self, sysid: int | None = None, clock=time.monotonic):
        self.sysid = sysid
        self.clock = clock
        self.t: dict[str, float] = {}          # when each item was last updated
        self.v: dict[str, object] = {}
        self.named: dict[str, float] = {}
        self.n_msgs = 0
        self._rate_t0 = clock()
        self._rate_n = 0
        self.rate_hz = 0.0
        self.last_text = ""

    def _set(self, key: str, value) -> None:
        self.v[key] = value
        self.t[key] = self.clock()

    def update(self, msg) -> None:
        """Fold one message in (others than the autopilot's are ignored)."""
        kind = msg.get_type()
        if kind == "BAD_DATA" or kind.startswith("UNKNOWN"):
            return
        if kind == "HEARTBEAT" and msg.type == mavlink.MAV_TYPE_GCS:
            return
        if self.sysid is not None and msg.get_srcSystem() != self.sysid:
            return
        self.n_msgs += 1
        self._rate_n += 1
        now = self.clock()
        if now - self._rate_t0 >= 1.0:
            self.rate_hz = self._rate_n / (now - self._rate_t0)
            self._rate_t0, self._rate_n = now, 0
        if kind == "HEARTBEAT":
            self._set("mode", mode_name(msg.custom_mode))
            self._set("armed", bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED))

            entry = mavlink.enums["MAV_STATE"].get(msg.system_status)
            self._set("status", entry.name.removeprefix("MAV_STATE_") if entry else str(msg.system_status))
        elif kind == "EXTENDED_SYS_STATE":
            self._set("landed", _LANDED.get(int(msg.landed_state), str(msg.landed_state)))
        elif kind == "LOCAL_POSITION_NED":
            self._set("pos", (msg.x, msg.y, msg.z))
            self._set("vel", (msg.vx, msg.vy, msg.vz))
        elif kind == "GLOBAL_POSITION_INT":
            self._set("global", (msg.lat / 1e7, msg.lon / 1e7, msg.relative_alt / 1e3))
        elif kind == "POSITION_TARGET_LOCAL_NED":
            m = int(msg.type_mask)
            self._set("ref", tuple(math.nan if m & bit else val
                                   for bit, val in ((1, msg.x), (2, msg.y), (4, msg.z))))
        elif kind == "ATTITUDE":
            self._set("att", (msg.roll, msg.pitch, msg.yaw))
        elif kind == "GPS_RAW_INT":
            self._set("gps", (int(msg.fix_type), int(msg.satellites_visible), int(msg.eph)))
        elif kind == "SYS_STATUS":
            self._set("load", msg.load / 10.0)
        elif kind == "NAMED_VALUE_FLOAT":
            name = _name(msg.name)
            self.named[name] = float(msg.value)
            self.t["nv:" + name] = now
        elif kind == "STATUSTEXT":
            self._set("text", _name(msg.text))

    # --- values for display ------------------------------------------------------------

    def age(self, key: str) -> float:
        """Seconds since ``key`` was updated (inf if never)."""
        t = self.t.get(key)
        return math.inf if t is None else self.clock() - t

    def nv(self, name: str) -> float | None:
        """Latest NAMED_VALUE_FLOAT ``name`` or None."""
        return self.named.get(name)

    def tracking_error(self) -> tuple[float, float, float, float] | None:
        """(north, east, down, norm) of position - reference, m; None without both."""
        pos, ref = self.v.get("pos"), self.v.get("ref")
        if pos is None or ref is None:
            return None
        e = tuple(p - r for p, r in zip(pos, ref))
        fin = [x for x in e if math.isfinite(x)]
        if not fin:
            return None
        return (*e, math.sqrt(sum(x * x for x in fin)))

    def link_quality(self, conn=None) -> tuple[float | None, float]:
        """(% of packets received of those sent, from sequence gaps; heartbeat age s)."""
        pct = None
        if conn is not None:
            got, lost = getattr(conn, "mav_count", 0), getattr(conn, "mav_loss", 0)
            if got + lost > 0:
                pct = 100.0 * got / (got + lost)
        return pct, self.age("mode")

    def snapshot(self, conn=None) -> dict[str, str]:
        """Every dashboard field as display text (``"—"`` when absent)."""
        def f(x, fmt="{:+.2f}"):
            return DASH if x is None or (isinstance(x, float) and not math.isfinite(x)) else fmt.format(x)

        def vec(v, fmt="{:+.2f}"):
            return DASH if v is None else "  ".join(f(x, fmt) for x in v)

        def deg(name):
            x = self.nv(name)
            return DASH if x is None else f"{x * _DEG:+.2f}°"

        out: dict[str, str] = {}
        out["mode"] = str(self.v.get("mode", DASH))
        armed = self.v.get("armed")
        out["armed"] = DASH if armed is None else ("ARMED" if armed else "disarmed")
        law = self.nv("law")
        out["law"] = DASH if law is None or not math.isfinite(law) else law_name(int(round(law)))
        out["landed"] = str(self.v.get("landed", DASH))
        out["status"] = str(self.v.get("status", DASH))
        out["position"] = vec(self.v.get("pos"))
        g = self.v.get("global")
        out["global"] = DASH if g is None else f"{g[0]:.7f}  {g[1]:.7f}  {g[2]:+.2f} m rel"
        out["reference"] = vec(self.v.get("ref"))
        te = self.tracking_error()
        out["error"] = DASH if te is None else f"{vec(te[:3])}   |e| {te[3]:.3f} m"
        att = self.v.get("att")
        out["attitude"] = DASH if att is None else "  ".join(f"{a * _DEG:+.1f}°" for a in att)
        out["gamma"] = f"γ1 {deg('gamma1')}   γ2 {deg('gamma2')}"
        out["tilt"] = f"αR {deg('alphaR')}   αL {deg('alphaL')}"
        out["thrust"] = (f"fR {f(self.nv('fR'), '{:.2f}')} N   fL {f(self.nv('fL'), '{:.2f}')} N   "
                         f"τR {f(self.nv('tauR'), '{:+.3f}')}   τL {f(self.nv('tauL'), '{:+.3f}')} N·m")
        out["est_sigma"] = f(self.nv("est_sigma"), "{:.3f} m (1σ)")
        gps = self.v.get("gps")
        out["gps"] = DASH if gps is None else (
            f"{_FIX.get(gps[0], str(gps[0]))}, {gps[1]} sats, "
            f"HDOP {DASH if gps[2] == 65535 else f'{gps[2] / 100:.2f}'}")
        pct, hb_age = self.link_quality(conn)
        out["link"] = (f"{DASH if pct is None else f'{pct:.1f}% received'}   "
                       f"{self.rate_hz:.0f} msg/s   heartbeat "
                       f"{DASH if not math.isfinite(hb_age) else f'{hb_age:.1f} s ago'}")
        jit = self.nv("jitter_ms")
        load = self.v.get("load")
        out["jitter"] = (f"{f(jit, '{:.2f} ms')}   load "
                         f"{DASH if load is None else f'{load:.0f}%'}")
        out["text"] = str(self.v.get("text", DASH))
        return out


_ROWS = (
    ("Mode", "mode", "mode"), ("Law", "law", "nv:law"), ("Armed", "armed", "mode"), ("Landed", "landed", "landed"),
    ("Position NED (m)", "position", "pos"), ("Position (lat lon)", "global", "global"),
    ("Reference NED (m)", "reference", "ref"), ("Tracking error (m)", "error", "pos"),
    ("Attitude r p y", "attitude", "att"), ("Load swing", "gamma", "nv:gamma1"),
    ("Rotor tilt", "tilt", "nv:alphaR"), ("Inputs", "thrust", "nv:fR"),
    ("Estimator bound", "est_sigma", "nv:est_sigma"), ("GPS", "gps", "gps"),
    ("Link", "link", "mode"), ("Loop jitter", "jitter", "nv:jitter_ms"),
    ("Last message", "text", "text"),
)


def render(state: DashboardState, conn=None, title: str = "tiltrotor", footer: str = ""):
    """The dashboard as a rich renderable."""
    snap = state.snapshot(conn)
    table = Table.grid(padding=(0, 2))
    table.add_column(style="bold cyan", no_wrap=True)
    table.add_column()
    for label, key, age_key in _ROWS:
        text = Text(snap[key])
        if snap[key] != DASH and state.age(age_key) > STALE_S:
            text.stylize("dim")
        elif key == "armed" and snap[key] == "ARMED":
            text.stylize("bold red")
        table.add_row(label, text)
    lost = state.age("mode") > STALE_S
    head = Text(f"{title}   ", style="bold")
    head.append("LINK LOST" if lost else "connected", style="bold red" if lost else "green")
    parts = [head, table]
    if footer:
        parts.append(Text(footer, style="dim"))
    return Panel(Group(*parts), title="watch", expand=False)


@contextmanager
def _keys():
    """Yield a ``poll() -> str`` of keys typed (cbreak mode while a terminal is attached)."""
    fd = None
    old = None
    try:
        if sys.stdin is not None and sys.stdin.isatty():
            import termios
            import tty
            fd = sys.stdin.fileno()
            old = termios.tcgetattr(fd)
            tty.setcbreak(fd)
    except Exception:
        fd = None

    def poll() -> str:
        if fd is None:
            return ""
        chars = ""
        while select.select([fd], [], [], 0)[0]:
            c = os.read(fd, 1)
            if not c:
                break
            chars += c.decode("utf-8", "replace")
        return chars

    try:
        yield poll
    finally:
        if fd is not None and old is not None:
            import termios
            termios.tcsetattr(fd, termios.TCSADRAIN, old)


def run_watch(client, console, duration: float | None = None, once: bool = False,
              refresh_hz: float = 8.0, settle_s: float = 1.5) -> int:
    """Show the dashboard; return the exit code (0).

    Parameters
    ----------
    client : ground.client.Client
        Connected client; its ``on_message`` is taken over.
    console : rich.console.Console
        Where to draw.
    duration : float, optional
        Stop after this many seconds.
    once : bool
        Collect for ``settle_s`` s, print one snapshot and return.
    refresh_hz : float
        Redraw rate (5-10 Hz is comfortable).
    """
    state = DashboardState(client.sysid)
    client.on_message = state.update
    if client.heartbeat is not None:
        state.update(client.heartbeat)
    title = f"tiltrotor · system {client.sysid} · {client.url}"
    if once:
        client.pump(settle_s)
        console.print(render(state, client.conn, title))
        return 0
    from rich.live import Live

    period = 1.0 / max(1.0, min(refresh_hz, 20.0))
    t0 = time.monotonic()
    footer = "q or Ctrl-C to quit"
    try:
        with _keys() as keys, Live(render(state, client.conn, title, footer), console=console,
                                   refresh_per_second=refresh_hz, transient=False) as live:
            while duration is None or time.monotonic() - t0 < duration:
                client.pump(period)
                live.update(render(state, client.conn, title, footer))
                if "q" in keys().lower():
                    break
    except KeyboardInterrupt:
        pass
    return 0

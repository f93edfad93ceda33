"""One flight on one PNG: path, tracking, attitude, rotor tilt, load swing, inputs, estimation.

Drawn with matplotlib's object API on an Agg canvas: no pyplot state, no
display, safe in a headless process or a test.
"""

from __future__ import annotations

import math
import os

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.gridspec import GridSpec
from matplotlib.ticker import MaxNLocator
import mpl_toolkits.mplot3d  # noqa: F401  (registers the "3d" projection)

from dynamics.kinematics import wrap_angle

from .log import FlightLog, FlightLogError

__all__ = ["plot_flight", "flight_figure", "load_swing", "PANELS", "OPTIONAL_PANELS"]

_DEG = 180.0 / math.pi
_C = {"x": "tab:blue", "y": "tab:orange", "z": "tab:green", "psi": "tab:purple",
      "R": "tab:red", "L": "tab:blue", "ref": "0.25"}


def _finite(a: np.ndarray) -> bool:
    return bool(np.isfinite(a).any())


def _line(ax, t, y, n, **kw) -> bool:
    """Plot y(t) unless it is all NaN; a single sample shows as a marker. True if drawn."""
    if not _finite(y):
        return False
    if n == 1:
        kw.setdefault("marker", "o")
    ax.plot(t, y, **kw)
    return True


def _finish(ax, title, ylabel, drawn, xlabel="time (s)", legend_loc="best"):
    ax.set_title(title, loc="left", fontsize=11, fontweight="bold")
    ax.set_ylabel(ylabel)
    if xlabel:
        ax.set_xlabel(xlabel)
    ax.grid(True, alpha=0.35)
    if drawn:
        ax.legend(loc=legend_loc, fontsize=8, ncol=2, framealpha=0.85)
    else:
        ax.text(0.5, 0.5, "no data in this log", transform=ax.transAxes, ha="center", va="center",
                color="0.5", fontsize=11)


def _twin_legend(ax, ax2, loc="best"):
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    if h1 or h2:
        ax.legend(h1 + h2, l1 + l2, loc=loc, fontsize=8, ncol=2, framealpha=0.85)


def _equalish_limits(ax, pts: np.ndarray) -> None:
    """Same scale on the axes, but no axis squeezed below a quarter of the largest span."""
    pts = pts[np.isfinite(pts).all(axis=1)]
    if pts.size == 0:
        return
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = hi - lo
    big = max(float(span.max()), 1.0)
    span = np.maximum(span, 0.25 * big) * 1.15
    mid = 0.5 * (lo + hi)
    ax.set_xlim(mid[0] - span[0] / 2, mid[0] + span[0] / 2)
    ax.set_ylim(mid[1] - span[1] / 2, mid[1] + span[1] / 2)
    ax.set_zlim(mid[2] - span[2] / 2, mid[2] + span[2] / 2)
    ax.set_box_aspect(tuple(span / span.max()))


def _default_title(log: FlightLog) -> str:
    m = log.meta
    bits = []
    for key, fmt in (("scenario", "{}"), ("controller", "controller {}"), ("seed", "seed {}"),
                     ("rate_hz", "{:g} Hz")):
        v = m.get(key)
        if v is not None:
            try:
                bits.append(fmt.format(v))
            except (ValueError, TypeError):
                bits.append(str(v))
    if m.get("source") == "tlog" and m.get("file"):
        bits.insert(0, f"telemetry {m['file']}")
    return " | ".join(bits) if bits else "Flight log"


def _summary(log: FlightLog) -> str:
    t = log.t
    parts = [f"{len(log)} sample" + ("s" if len(log) != 1 else ""), f"{t[-1] - t[0]:.2f} s" if len(log) > 1 else f"t = {t[0]:.3f} s"]
    e = log.q[:, :3] - log.ref_pos
    en = np.linalg.norm(e, axis=1)
    if _finite(en):
        parts.append(f"position error RMS {np.sqrt(np.nanmean(en ** 2)):.3f} m, max {np.nanmax(en):.3f} m")
    if "status" in log.meta:
        parts.append(f"status {log.meta['status']}")
    if log.meta.get("warning"):
        parts.append(str(log.meta["warning"]))
    return "   ·   ".join(parts)


# --- panels: each draws one quantity of the log on its axes and titles them ---------------


def _panel_path(ax3, log: FlightLog, title: str) -> None:
    """3-D path vs reference, with its ground-track shadow on the lowest z of the flight."""
    n, pos, ref = len(log), log.q[:, :3], log.ref_pos
    pts = np.vstack([pos, ref])
    fin = pts[np.isfinite(pts).all(axis=1)]
    zfloor = float(fin[:, 2].min()) if fin.size else 0.0
    drawn = False
    if _finite(ref):
        ax3.plot(ref[:, 0], ref[:, 1], ref[:, 2], "--", color=_C["ref"], lw=1.3, label="reference",
                 marker="o" if n == 1 else None)
        drawn = True
    if _finite(pos):
        ax3.plot(pos[:, 0], pos[:, 1], np.full(n, zfloor), color="0.75", lw=0.8, label="ground track")
        ax3.plot(pos[:, 0], pos[:, 1], pos[:, 2], color="tab:blue", lw=1.8, label="flown",
                 marker="o" if n == 1 else None)
        ok = np.isfinite(pos).all(axis=1)
        ax3.scatter(*pos[ok][0], color="tab:green", s=40, depthshade=False, label="start")
        ax3.scatter(*pos[ok][-1], color="tab:red", marker="X", s=50, depthshade=False, label="end")
        drawn = True
    if log.tether is not None and _finite(log.tether[:, 2:5]):
        lp = log.tether[:, 2:5]
        ax3.plot(lp[:, 0], lp[:, 1], lp[:, 2], color="tab:olive", lw=1.0, label="load")
        pts = np.vstack([pts, lp])
    _equalish_limits(ax3, pts)
    if log.tether is not None and bool(np.any(log.tether[:, 5] > 0.5)):
        (x0, x1), (y0, y1) = ax3.get_xlim(), ax3.get_ylim()
        gx, gy = np.meshgrid([x0, x1], [y0, y1])
        ax3.plot_surface(gx, gy, np.zeros_like(gx), color="tab:brown", alpha=0.15, lw=0)
        ax3.set_zlim(min(0.0, ax3.get_zlim()[0]), ax3.get_zlim()[1])
    ax3.set_xlabel("x east (m)")
    ax3.set_ylabel("y north (m)")
    ax3.set_zlabel("z up (m)")
    for axis in (ax3.xaxis, ax3.yaxis, ax3.zaxis):
        axis.set_major_locator(MaxNLocator(5))
    ax3.set_title(title, loc="left", fontsize=11, fontweight="bold")
    if drawn:
        ax3.legend(loc="upper left", fontsize=8)
    else:
        ax3.text2D(0.5, 0.5, "no position in this log", transform=ax3.transAxes, ha="center", color="0.5")


def _twin_finish(ax, ax2, drawn: bool, drawn2: bool) -> None:
    """Hide an unused right axis; one legend for both axes."""
    if not drawn2:
        ax2.set_axis_off()
    if drawn and drawn2:
        _twin_legend(ax, ax2)
    elif drawn2:
        ax2.legend(loc="best", fontsize=8)


def _panel_tracking(ax, log: FlightLog, title: str) -> None:
    """Tracking error: position (m) on the left axis, heading (deg, wrapped) on the right."""
    t, q, ref, n = log.t, log.q, log.ref_pos, len(log)
    ax2 = ax.twinx()
    drawn = False
    for j, k in enumerate("xyz"):
        drawn |= _line(ax, t, q[:, j] - ref[:, j], n, color=_C[k], lw=1.2, label=f"$e_{k}$ (m)")
    e_psi = wrap_angle(q[:, 5] - log.ref_psi, include_pi=True) * _DEG
    drawn_psi = _line(ax2, t, e_psi, n, color=_C["psi"], lw=1.0, ls="--", label=r"$e_\psi$ (deg)")
    ax.axhline(0.0, color="k", lw=0.6)
    _finish(ax, title, "position error (m)", drawn or drawn_psi)
    ax2.set_ylabel("heading error (deg)", color=_C["psi"])
    ax2.tick_params(axis="y", colors=_C["psi"])
    _twin_finish(ax, ax2, drawn, drawn_psi)


def _panel_attitude(ax, log: FlightLog, title: str) -> None:
    """Body attitude phi, theta, psi (deg) and the reference heading."""
    t, q, n = log.t, log.q, len(log)
    drawn = False
    for j, (lab, col) in enumerate(((r"$\phi$ roll", "tab:blue"), (r"$\theta$ pitch", "tab:orange"),
                                    (r"$\psi$ yaw", "tab:purple"))):
        drawn |= _line(ax, t, q[:, 3 + j] * _DEG, n, color=col, lw=1.2, label=lab)
    if _finite(log.ref_psi):
        _line(ax, t, log.ref_psi * _DEG, n, color="tab:purple", lw=0.9, ls=":", label=r"$\psi_{ref}$")
    _finish(ax, title, "angle (deg)", drawn)


def _panel_tilt(ax, log: FlightLog, title: str) -> None:
    """Rotor tilt alpha_R, alpha_L (deg)."""
    t, q, n = log.t, log.q, len(log)
    drawn = _line(ax, t, q[:, 6] * _DEG, n, color=_C["R"], lw=1.2, label=r"$\alpha_R$ right")
    drawn |= _line(ax, t, q[:, 7] * _DEG, n, color=_C["L"], lw=1.2, label=r"$\alpha_L$ left")
    _finish(ax, title, "tilt angle (deg)", drawn)


def load_swing(gamma: np.ndarray, hanging: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """Swing of a load angle about its resting angle, both wrapped to (-pi, pi] (rad).

    The rest is the median of the samples where the load hangs (``hanging``: a taut
    cable with the vehicle off the ground, from the log's tether columns), else of the
    last 20 % of the samples, so a hanging load (rest ~0) and an inverted one (rest
    ~pi) both read as a swing about zero, and a load lying on the ground after a
    landing does not shift the flight's swing.
    """
    if hanging is not None and np.any(hanging):
        rest = gamma[hanging]
    else:
        rest = gamma[-max(1, gamma.size // 5):]
    med = float(np.nanmedian(rest))
    return wrap_angle(gamma - med, include_pi=True), float(wrap_angle(med, include_pi=True))


def _panel_swing(ax, log: FlightLog, title: str) -> None:
    """Load swing gamma_1, gamma_2 about the final resting angle (deg), see :func:`load_swing`."""
    t, q, n = log.t, log.q, len(log)
    hanging = log.load_hanging
    drawn = False
    for j, (lab, col) in enumerate(((r"$\gamma_1$", "tab:brown"), (r"$\gamma_2$", "tab:olive"))):
        g = q[:, 8 + j]
        if not _finite(g[-max(1, n // 5):]) and not (hanging is not None and _finite(g[hanging])):
            continue
        swing, rest = load_swing(g, hanging)
        drawn |= _line(ax, t, swing * _DEG, n, color=col, lw=1.2, label=f"{lab} (rest {rest * _DEG:+.2f}°)")
    ax.axhline(0.0, color="k", lw=0.6)
    _finish(ax, title, "angle − median while hanging (deg)" if hanging is not None and hanging.any()
            else "angle − median of last 20 % (deg)", drawn)


def _panel_inputs(ax, log: FlightLog, title: str) -> None:
    """Inputs (2.60): thrusts f_R, f_L (N) on the left axis, servo torques (N m) on the right."""
    t, u, n = log.t, log.u, len(log)
    ax2 = ax.twinx()
    drawn = _line(ax, t, u[:, 0], n, color=_C["R"], lw=1.2, label=r"$f_R$ (N)", drawstyle="steps-post")
    drawn |= _line(ax, t, u[:, 1], n, color=_C["L"], lw=1.2, label=r"$f_L$ (N)", drawstyle="steps-post")
    d2 = _line(ax2, t, u[:, 2], n, color="salmon", lw=0.9, ls="--", label=r"$\tau_{\alpha R}$ (N·m)",
               drawstyle="steps-post")
    d2 |= _line(ax2, t, u[:, 3], n, color="lightskyblue", lw=0.9, ls="--", label=r"$\tau_{\alpha L}$ (N·m)",
                drawstyle="steps-post")
    _finish(ax, title, "rotor thrust (N)", drawn or d2)
    ax2.set_ylabel("tilt-servo torque (N·m)")
    _twin_finish(ax, ax2, drawn, d2)


def _panel_estimate(ax, log: FlightLog, title: str) -> None:
    """Position estimate error (estimated - true) per axis and its norm (m)."""
    t, n = log.t, len(log)
    e = log.est_pos - log.q[:, :3]
    drawn = False
    for j, k in enumerate("xyz"):
        drawn |= _line(ax, t, e[:, j], n, color=_C[k], lw=1.1, label=f"$\\hat{{{k}}} - {k}$")
    _line(ax, t, np.linalg.norm(e, axis=1), n, color="k", lw=0.8, alpha=0.6, label="norm")
    ax.axhline(0.0, color="k", lw=0.6)
    _finish(ax, title, "error (m)", drawn)


def _panel_disturbance(ax, log: FlightLog, title: str) -> None:
    """Disturbance force, true (solid) and estimated (dashed), N."""
    t, n = log.t, len(log)
    drawn = False
    for j, k in enumerate("xyz"):
        drawn |= _line(ax, t, log.dist[:, j], n, color=_C[k], lw=1.4, label=f"$d_{k}$ true")
        if log.est_dist is not None:
            drawn |= _line(ax, t, log.est_dist[:, j], n, color=_C[k], lw=1.0, ls="--",
                           label=f"$\\hat d_{k}$ estimated")
    _finish(ax, title, "force (N)", drawn)


def _spans(t: np.ndarray, mask: np.ndarray):
    """(t0, t1) of each run of True in ``mask``."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    return [(t[a], t[b - 1] + dt) for a, b in zip(edges[::2], edges[1::2])]


def _panel_tether(ax, log: FlightLog, title: str) -> None:
    """The cable's tension (N, left) and the heights of the load and the gear above the ground (m, right);
    slack phases shaded grey, gear on the ground shaded brown."""
    t, n, tt = log.t, len(log), log.tether
    taut, on_ground = tt[:, 1] > 0.5, tt[:, 5] > 0.5
    for a, b in _spans(t, ~taut):
        ax.axvspan(a, b, color="0.88", lw=0)
    for a, b in _spans(t, on_ground):
        ax.axvspan(a, b, ymax=0.06, color="tab:brown", alpha=0.5, lw=0)
    tension = np.where(taut, tt[:, 0], np.nan)
    drawn = _line(ax, t, tension, n, color="tab:purple", lw=1.2, label="tension (N, taut)")
    ax.plot([], [], color="0.88", lw=6, label="slack")
    ax.plot([], [], color="tab:brown", alpha=0.5, lw=6, label="gear on the ground")
    ax2 = ax.twinx()
    d2 = _line(ax2, t, tt[:, 4], n, color="tab:olive", lw=1.1, label="load height (m)")
    d2 |= _line(ax2, t, log.q[:, 2], n, color="tab:blue", lw=0.9, ls="--", label="body height (m)")
    ax2.axhline(0.0, color="tab:brown", lw=1.0)
    _finish(ax, title, "tension (N)", drawn or d2)
    ax2.set_ylabel("height above the ground (m)")
    _twin_finish(ax, ax2, drawn, d2)


#: (title, draw function) of the panels every log gets, in drawing order.
PANELS = (("Path: flown vs reference", _panel_path),
          ("Tracking error (flown − reference)", _panel_tracking),
          ("Body attitude", _panel_attitude),
          ("Rotor tilt", _panel_tilt),
          ("Load swing", _panel_swing),
          ("Inputs", _panel_inputs))
#: Panels drawn only when the log has the data.
OPTIONAL_PANELS = (("Position estimate error (estimated − true)", _panel_estimate),
                   ("Disturbance force", _panel_disturbance),
                   ("Cable and ground", _panel_tether))


def _optional_panels(log: FlightLog) -> list:
    out = []
    if log.est_pos is not None and _finite(log.est_pos - log.q[:, :3]):
        out.append(OPTIONAL_PANELS[0])
    if bool(np.any(np.abs(log.dist) > 0)) or (log.est_dist is not None and _finite(log.est_dist)):
        out.append(OPTIONAL_PANELS[1])
    if log.tether is not None and bool(np.any(log.tether[:, 1] < 0.5) or np.any(log.tether[:, 5] > 0.5)):
        out.append(OPTIONAL_PANELS[2])
    return out


def _layout(n_panels: int) -> tuple[Figure, list]:
    """A figure with the 3-D path over two rows on the left and the time-series panels around it.

    Returns the figure and its axes in drawing order (3-D first; the
    time-series axes share their time axis; an odd last panel spans the width).
    """
    n_small = n_panels - 1
    rows = 2 + math.ceil((n_small - 2) / 2)
    fig = Figure(figsize=(16, 3.4 * rows + 0.8), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    gs = GridSpec(rows, 2, figure=fig)
    slots = [gs[0, 1], gs[1, 1]]
    for k in range(n_small - 2):
        last_odd = (k == n_small - 3) and (n_small - 2) % 2 == 1
        slots.append(gs[2 + k // 2, :] if last_odd else gs[2 + k // 2, k % 2])
    axes = [fig.add_subplot(gs[0:2, 0], projection="3d")]
    for s in slots:
        axes.append(fig.add_subplot(s, sharex=axes[1] if len(axes) > 1 else None))
    return fig, axes


def flight_figure(log: FlightLog, title: str | None = None, source="log") -> tuple[Figure, list[str]]:
    """The figure of one flight, not saved; see :func:`plot_flight`.

    Returns
    -------
    (Figure, list of str)
        The figure (Agg canvas) and its panel titles, ``"(a) Path: ..."`` first.
    """
    if len(log) == 0:
        raise FlightLogError(f"{os.fspath(source)}: nothing to plot, the log has no samples")
    panels = list(PANELS) + _optional_panels(log)
    fig, axes = _layout(len(panels))
    fig.suptitle((title or _default_title(log)) + "\n" + _summary(log), fontsize=13)
    titles = []
    for letter, (name, draw), ax in zip("abcdefghij", panels, axes):
        titles.append(f"({letter}) {name}")
        draw(ax, log, titles[-1])
    return fig, titles


def plot_flight(log: FlightLog, path, title: str | None = None) -> list[str]:
    """Draw one flight to a PNG file.

    Parameters
    ----------
    log : FlightLog
        The flight (NaN columns are skipped; a single row is drawn as markers).
    path : str or path-like
        Output PNG.
    title : str, optional
        Figure title; default built from ``log.meta`` (scenario, controller,
        seed, rate). A ``meta["warning"]`` (a truncated log) joins the
        summary line under it.

    Returns
    -------
    list of str
        Panel titles, in drawing order: path vs reference, tracking error,
        body attitude, rotor tilt, load swing, inputs, then (when the log
        has them) position-estimate error and disturbance.

    Raises
    ------
    FlightLogError
        The log has no samples.
    """
    fig, titles = flight_figure(log, title, source=path)
    fig.savefig(os.fspath(path), format="png")
    return titles

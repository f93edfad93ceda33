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

from .log import FlightLog, FlightLogError

__all__ = ["plot_flight"]

_DEG = 180.0 / math.pi
_C = {"x": "tab:blue", "y": "tab:orange", "z": "tab:green", "psi": "tab:purple",
      "R": "tab:red", "L": "tab:blue", "ref": "0.25"}


def _finite(a: np.ndarray) -> bool:
    return bool(np.isfinite(a).any())


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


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
    return "   ·   ".join(parts)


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
        seed, rate).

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
    n = len(log)
    if n == 0:
        raise FlightLogError(f"{os.fspath(path)}: nothing to plot, the log has no samples")
    t = log.t
    q, u = log.q, log.u

    extras = []
    if log.est_pos is not None and _finite(log.est_pos - q[:, :3]):
        extras.append("est")
    if bool(np.any(np.abs(log.dist) > 0)) or (log.est_dist is not None and _finite(log.est_dist)):
        extras.append("dist")
    n_small = 5 + len(extras)           # time-series panels
    rows = 2 + math.ceil((n_small - 2) / 2)
    fig = Figure(figsize=(16, 3.4 * rows + 0.8), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    gs = GridSpec(rows, 2, figure=fig)
    fig.suptitle((title or _default_title(log)) + "\n" + _summary(log), fontsize=13)

    titles: list[str] = []
    letters = iter("abcdefghij")

    def name(s: str) -> str:
        full = f"({next(letters)}) {s}"
        titles.append(full)
        return full

    # (a) 3-D path vs reference, with its ground-track shadow.
    ax3 = fig.add_subplot(gs[0:2, 0], projection="3d")
    pos, ref = q[:, :3], log.ref_pos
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
        first, last = pos[ok][0], pos[ok][-1]
        ax3.scatter(*first, color="tab:green", s=40, depthshade=False, label="start")
        ax3.scatter(*last, color="tab:red", marker="X", s=50, depthshade=False, label="end")
        drawn = True
    _equalish_limits(ax3, pts)
    ax3.set_xlabel("x east (m)")
    ax3.set_ylabel("y north (m)")
    ax3.set_zlabel("z up (m)")
    for axis in (ax3.xaxis, ax3.yaxis, ax3.zaxis):
        axis.set_major_locator(MaxNLocator(5))
    ax3.set_title(name("Path: flown vs reference"), loc="left", fontsize=11, fontweight="bold")
    if drawn:
        ax3.legend(loc="upper left", fontsize=8)
    else:
        ax3.text2D(0.5, 0.5, "no position in this log", transform=ax3.transAxes, ha="center", color="0.5")

    slots = [gs[0, 1], gs[1, 1]]
    for k in range(n_small - 2):
        r, c = 2 + k // 2, k % 2
        last_odd = (k == n_small - 3) and (n_small - 2) % 2 == 1
        slots.append(gs[r, :] if last_odd else gs[r, c])
    axes = []
    for s in slots:
        axes.append(fig.add_subplot(s, sharex=axes[0] if axes else None))
    ax_it = iter(axes)

    # (b) tracking error: position (m) left, heading (deg) right.
    ax = next(ax_it)
    ax2 = ax.twinx()
    drawn = False
    for j, k in enumerate("xyz"):
        drawn |= _line(ax, t, q[:, j] - ref[:, j], n, color=_C[k], lw=1.2, label=f"$e_{k}$ (m)")
    epsi = _wrap(q[:, 5] - log.ref_psi) * _DEG
    drawn_psi = _line(ax2, t, epsi, n, color=_C["psi"], lw=1.0, ls="--", label=r"$e_\psi$ (deg)")
    ax.axhline(0.0, color="k", lw=0.6)
    _finish(ax, name("Tracking error (flown − reference)"), "position error (m)", drawn or drawn_psi)
    ax2.set_ylabel("heading error (deg)", color=_C["psi"])
    ax2.tick_params(axis="y", colors=_C["psi"])
    if not drawn_psi:
        ax2.set_axis_off()
    if drawn and drawn_psi:
        _twin_legend(ax, ax2)
    elif drawn_psi:
        ax2.legend(loc="best", fontsize=8)

    # (c) body attitude.
    ax = next(ax_it)
    drawn = False
    for j, (lab, col) in enumerate(((r"$\phi$ roll", "tab:blue"), (r"$\theta$ pitch", "tab:orange"),
                                    (r"$\psi$ yaw", "tab:purple"))):
        drawn |= _line(ax, t, q[:, 3 + j] * _DEG, n, color=col, lw=1.2, label=lab)
    if _finite(log.ref_psi):
        _line(ax, t, log.ref_psi * _DEG, n, color="tab:purple", lw=0.9, ls=":", label=r"$\psi_{ref}$")
    _finish(ax, name("Body attitude"), "angle (deg)", drawn)

    # (d) rotor tilt.
    ax = next(ax_it)
    drawn = _line(ax, t, q[:, 6] * _DEG, n, color=_C["R"], lw=1.2, label=r"$\alpha_R$ right")
    drawn |= _line(ax, t, q[:, 7] * _DEG, n, color=_C["L"], lw=1.2, label=r"$\alpha_L$ left")
    _finish(ax, name("Rotor tilt"), "tilt angle (deg)", drawn)

    # (e) load swing about the final resting angle (hanging ~0, inverted ~180 deg both read as swing).
    ax = next(ax_it)
    tail = q[-max(1, n // 5):, 8:10]
    drawn = False
    for j, (lab, col) in enumerate(((r"$\gamma_1$", "tab:brown"), (r"$\gamma_2$", "tab:olive"))):
        g = q[:, 8 + j]
        if not _finite(tail[:, j]):
            continue
        med = float(np.nanmedian(tail[:, j]))
        drawn |= _line(ax, t, _wrap(g - med) * _DEG, n, color=col, lw=1.2,
                       label=f"{lab} (rest {_wrap(med) * _DEG:+.2f}°)")
    ax.axhline(0.0, color="k", lw=0.6)
    _finish(ax, name("Load swing"), "angle − median of last 20 % (deg)", drawn)

    # (f) inputs: thrusts (N) left, servo torques (N m) right.
    ax = next(ax_it)
    ax2 = ax.twinx()
    drawn = _line(ax, t, u[:, 0], n, color=_C["R"], lw=1.2, label=r"$f_R$ (N)", drawstyle="steps-post")
    drawn |= _line(ax, t, u[:, 1], n, color=_C["L"], lw=1.2, label=r"$f_L$ (N)", drawstyle="steps-post")
    d2 = _line(ax2, t, u[:, 2], n, color="salmon", lw=0.9, ls="--", label=r"$\tau_{\alpha R}$ (N·m)",
               drawstyle="steps-post")
    d2 |= _line(ax2, t, u[:, 3], n, color="lightskyblue", lw=0.9, ls="--", label=r"$\tau_{\alpha L}$ (N·m)",
                drawstyle="steps-post")
    _finish(ax, name("Inputs"), "rotor thrust (N)", drawn or d2)
    ax2.set_ylabel("tilt-servo torque (N·m)")
    if not d2:
        ax2.set_axis_off()
    if drawn and d2:
        _twin_legend(ax, ax2)
    elif d2:
        ax2.legend(loc="best", fontsize=8)

    # (g) position estimate error.
    if "est" in extras:
        ax = next(ax_it)
        e = log.est_pos - q[:, :3]
        drawn = False
        for j, k in enumerate("xyz"):
            drawn |= _line(ax, t, e[:, j], n, color=_C[k], lw=1.1, label=f"$\\hat{{{k}}} - {k}$")
        en = np.linalg.norm(e, axis=1)
        _line(ax, t, en, n, color="k", lw=0.8, alpha=0.6, label="norm")
        ax.axhline(0.0, color="k", lw=0.6)
        _finish(ax, name("Position estimate error (estimated − true)"), "error (m)", drawn)

    # (h) disturbance force, true and estimated.
    if "dist" in extras:
        ax = next(ax_it)
        drawn = False
        for j, k in enumerate("xyz"):
            drawn |= _line(ax, t, log.dist[:, j], n, color=_C[k], lw=1.4, label=f"$d_{k}$ true")
            if log.est_dist is not None:
                drawn |= _line(ax, t, log.est_dist[:, j], n, color=_C[k], lw=1.0, ls="--",
                               label=f"$\\hat d_{k}$ estimated")
        _finish(ax, name("Disturbance force"), "force (N)", drawn)

    fig.savefig(os.fspath(path), format="png")
    return titles

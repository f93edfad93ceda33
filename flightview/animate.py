"""A short 3-D animation of a flight log with matplotlib (Agg: no display needed), as GIF or MP4.

The flight is sampled at ``fps x duration`` evenly spaced instants from its
first to its last row (the nearest row at or before each instant), so any
flight fits the clip; each frame draws what :mod:`flightview.scene` computes:
the body box and arms, both rotor discs tilted by alpha with their thrust
arrows (f x 0.04 m/N), the body axes, the cable (taut or slack) and the load,
the reference path, the flown path so far and the estimated position. Two
panels: the whole flight, and a close-up (:data:`CLOSE_UP_HALF_M`) that
follows the vehicle.
"""

from __future__ import annotations

import math
import os
import shutil

import numpy as np

from .scene import ROTOR_RADIUS_M, SLACK_RGB, body_box, build_scene

__all__ = ["animate_flight", "frame_rows", "AnimateError"]

CLOSE_UP_HALF_M = 0.8           # m, half-width of the close-up panel around the body origin
TAUT_DARK_RGB = (90, 90, 90)    # the taut cable on a white background (the Rerun view draws it light)


class AnimateError(ValueError):
    """An animation that cannot be written (bad output name, no ffmpeg for MP4, empty log)."""


def frame_rows(t: np.ndarray, n_frames: int) -> np.ndarray:
    """Row index of each frame: the last row at or before each of ``n_frames`` instants spanning ``t``."""
    t = np.asarray(t, float)
    times = np.linspace(t[0], t[-1], n_frames)
    return np.clip(np.searchsorted(t, times + 1e-9, side="right") - 1, 0, len(t) - 1)


def _box_edges(centre, half) -> np.ndarray:
    """The 12 edges of a box, (12, 2, 3)."""
    s = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
    corners = centre + s * half
    edges = [(a, b) for a in range(8) for b in range(a + 1, 8) if np.sum(s[a] != s[b]) == 1]
    return np.array([[corners[a], corners[b]] for a, b in edges])


def _rgb(c) -> tuple:
    return tuple(v / 255.0 for v in c)


def _compact_gif(path: str, fps: int, colors: int = 64) -> None:
    """Re-save a GIF with one palette of ``colors`` for all frames, no dithering (about half the bytes)."""
    from PIL import Image, ImageSequence

    with Image.open(path) as im:
        frames = [f.convert("RGB") for f in ImageSequence.Iterator(im)]
    pal = frames[len(frames) // 2].quantize(colors=colors, method=Image.Quantize.MAXCOVERAGE,
                                            dither=Image.Dither.NONE)
    out = [f.quantize(palette=pal, dither=Image.Dither.NONE) for f in frames]
    out[0].save(path, save_all=True, append_images=out[1:], duration=int(round(1000 / fps)), loop=0,
                optimize=False, disposal=1)


def _writer(path: str, fps: int):
    from matplotlib import animation

    ext = os.path.splitext(path)[1].lower()
    if ext == ".gif":
        return animation.PillowWriter(fps=fps)
    if ext == ".mp4":
        if not animation.writers.is_available("ffmpeg") or shutil.which("ffmpeg") is None:
            raise AnimateError(f"{path}: writing MP4 needs ffmpeg on the PATH (not found); write a .gif instead")
        return animation.FFMpegWriter(fps=fps, codec="h264", bitrate=1800)
    raise AnimateError(f"{path}: unknown animation format {ext or '(none)'!r} (expected .gif or .mp4)")


class _Panel:
    """The artists of one 3-D axes and how to move them to row k."""

    def __init__(self, ax, log, scene, params, follow: bool):
        from mpl_toolkits.mplot3d.art3d import Line3DCollection

        self.ax, self.log, self.scene, self.follow = ax, log, scene, follow
        good = np.flatnonzero(scene.finite)
        self.good = good
        ref = log.ref_pos
        pts = np.vstack([scene.position[good], scene.load[good], ref[np.all(np.isfinite(ref), 1)]])
        lo, hi = pts.min(axis=0) - 0.5, pts.max(axis=0) + 0.5
        span = hi - lo
        span[:2] = max(span[0], span[1])
        if follow:
            span = np.array([2 * CLOSE_UP_HALF_M] * 2 + [CLOSE_UP_HALF_M + params.l + 0.2])
        else:
            centre = (lo + hi) / 2
            self._set_limits(centre - span / 2, centre + span / 2)
        self.floor = lo[2]
        ax.set_box_aspect(span)
        ax.view_init(elev=22, azim=-60)
        ax.tick_params(labelsize=6, pad=0)
        for name, lab in zip("xyz", ("x east (m)", "y north (m)", "z up (m)")):
            getattr(ax, f"set_{name}label")(lab, fontsize=7, labelpad=-2)
        clip = {"axlim_clip": True} if follow else {}       # the close-up's limits move: clip what leaves them
        ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], color=_rgb((200, 160, 0)), lw=1.0, ls="--", label="reference",
                **clip)
        self.trail, = ax.plot([], [], [], color=_rgb((40, 110, 220)), lw=1.4, label="flown", **clip)
        self.shadow, = ax.plot([], [], [], color="0.65", lw=0.8)
        self.est, = ax.plot([], [], [], "o", color=_rgb((230, 60, 180)), ms=5, alpha=0.5, label="estimate")
        self.load, = ax.plot([], [], [], "o", color="0.15", ms=4 if not follow else 7, label="load")
        self.cable, = ax.plot([], [], [], color="0.3", lw=1.2)
        self.arms, = ax.plot([], [], [], color="0.25", lw=2.0)
        self.body = Line3DCollection([np.zeros((2, 3))], colors="0.35", lw=1.0)
        ax.add_collection3d(self.body, autolim=False)
        self.discs = [ax.plot([], [], [], color=c, lw=1.2)[0] for c in ("tab:orange", "tab:cyan")]
        self.thrusts = [ax.plot([], [], [], color=c, lw=2.2)[0] for c in ("tab:orange", "tab:cyan")]
        self.axes = Line3DCollection([np.zeros((2, 3))] * 3, colors=["tab:red", "tab:green", "tab:blue"], lw=1.2)
        ax.add_collection3d(self.axes, autolim=False)
        c, h = body_box(params)
        self.box = _box_edges(c, h)
        self.d = np.array([params.d2, params.d1, params.d3], float)
        a = np.linspace(0, 2 * math.pi, 25)
        self.circle = np.column_stack([ROTOR_RADIUS_M * np.cos(a), ROTOR_RADIUS_M * np.sin(a), np.zeros_like(a)])

    def _set_limits(self, lo, hi) -> None:
        self.ax.set_xlim(lo[0], hi[0])
        self.ax.set_ylim(lo[1], hi[1])
        self.ax.set_zlim(lo[2], hi[2])

    def draw(self, k: int) -> None:
        sc, log = self.scene, self.log
        R, xi = sc.R[k], sc.position[k]
        if self.follow:
            h = CLOSE_UP_HALF_M
            self._set_limits(xi - [h, h, sc.params.l + 0.2], xi + [h, h, h])
        upto = self.good[self.good <= k]
        _set3(self.trail, sc.position[upto])
        if not self.follow:
            shadow = sc.position[upto].copy()
            shadow[:, 2] = self.floor
            _set3(self.shadow, shadow)
        _set3(self.load, sc.load[k])
        _set3(self.cable, sc.cable(k))
        self.cable.set_color(_rgb(SLACK_RGB if sc.slack[k] else TAUT_DARK_RGB))
        _set3(self.arms, xi + self.d @ R.T)
        self.body.set_segments(xi + self.box @ R.T)
        for j in range(2):
            _set3(self.discs[j], sc.rotor_pos[k, j] + self.circle @ sc.rotor_R[k, j].T)
            _set3(self.thrusts[j], np.array([sc.rotor_pos[k, j], sc.rotor_pos[k, j] + sc.thrust[k, j]]))
        self.axes.set_segments([np.array([xi, xi + 0.3 * R[:, c]]) for c in range(3)])
        if log.est_pos is not None and np.all(np.isfinite(log.est_pos[k])):
            _set3(self.est, log.est_pos[k])


def _set3(line, p) -> None:
    p = np.asarray(p).reshape(-1, 3)
    line.set_data_3d(p[:, 0], p[:, 1], p[:, 2])


def animate_flight(log, params, path, *, fps: int = 12, duration: float = 8.0, title: str | None = None,
                   size_px: tuple[int, int] = (720, 360), progress=None) -> dict:
    """Render ``log`` to ``path`` (``.gif`` or ``.mp4``): the whole flight beside a close-up.

    Parameters
    ----------
    log : flightlog.log.FlightLog
    params : VehicleParams
        The vehicle drawn.
    path : str
        Output file; the extension chooses the format (MP4 needs ffmpeg).
    fps : int
        Frames per second of the clip.
    duration : float
        Length of the clip, s; the flight is time-compressed to fit.
    title : str, optional
        Figure title (default: from ``log.meta``).
    size_px : (int, int)
        Frame size in pixels.
    progress : callable, optional
        Called with the frame number after each frame.

    Returns
    -------
    dict
        ``frames``, ``fps``, ``path``, ``bytes``, ``speedup`` (flight seconds per clip second).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = os.fspath(path)
    if fps < 1 or not duration > 0:
        raise AnimateError(f"{path}: fps must be >= 1 and duration > 0 (got fps {fps}, duration {duration})")
    writer = _writer(path, int(fps))
    scene = build_scene(log, params)
    good = np.flatnonzero(scene.finite)
    if good.size == 0:
        raise AnimateError(f"{path}: the log has no row with a finite pose")
    n_frames = max(1, int(round(fps * duration)))
    rows = good[frame_rows(log.t[good], n_frames)]

    dpi = 80
    fig = plt.figure(figsize=(size_px[0] / dpi, size_px[1] / dpi), dpi=dpi)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.03, top=0.88, wspace=0.0)
    panels = [_Panel(fig.add_subplot(1, 2, 1 + i, projection="3d"), log, scene, params, follow=bool(i))
              for i in range(2)]
    panels[0].ax.legend(loc="upper left", fontsize=7, frameon=False)
    panels[1].ax.set_title("close-up", fontsize=8, pad=0)
    head = fig.suptitle("", fontsize=9)
    title = title or ", ".join(str(log.meta[k]) for k in ("mission", "scenario", "controller", "estimator")
                               if log.meta.get(k))
    with writer.saving(fig, path, dpi=dpi):
        for i, k in enumerate(rows):
            for p in panels:
                p.draw(k)
            g = np.degrees(log.x[k, 8:10])
            head.set_text(f"{title}\nt = {log.t[k]:5.1f} s   swing γ1 {g[0]:+5.1f}°  γ2 {g[1]:+5.1f}°   "
                          f"f_R {log.u[k, 0]:4.1f} N  f_L {log.u[k, 1]:4.1f} N")
            writer.grab_frame()
            if progress is not None:
                progress(i + 1)
    plt.close(fig)
    if path.lower().endswith(".gif"):
        _compact_gif(path, fps)
    span_t = float(log.t[good[-1]] - log.t[good[0]])
    return {"frames": n_frames, "fps": int(fps), "path": path, "bytes": os.path.getsize(path),
            "speedup": span_t / (n_frames / fps)}

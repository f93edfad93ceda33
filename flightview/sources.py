"""What a log file says beyond its rows: the DGPS fixes and the text events of a flight.

A SITL CSV/NPZ log holds the true state but not the fixes; the SITL's receiver
(:class:`sitl.gps.DgpsEmulator`) draws fix k from the true state at t_k and
its seeded noise stream only, so :class:`DgpsRedraw`, fed the logged rows,
re-draws exactly the fixes of the flight, given the receiver's parameters and
seed (``meta["seed"]`` and ``params/sensors.yaml`` for a file: a flight run
with ``--set gps.*`` overrides needs the same overrides). A ``.tlog`` carries
the fixes the autopilot reported (GPS_RAW_INT) and its mode, mission item and
status texts, read by :func:`tlog_extras`.
"""

from __future__ import annotations

import os

import numpy as np

__all__ = ["DgpsRedraw", "dgps_fixes", "tlog_extras"]


class DgpsRedraw:
    """The SITL receiver's fixes, re-drawn from the true state row by row.

    Parameters
    ----------
    sensors : sitl.gps.SensorParams
    seed : int
        The SITL's seed (``sitl.seed``; the receiver's streams derive from it).
    """

    def __init__(self, sensors, seed):
        from sitl.gps import DgpsEmulator

        self._rx = DgpsEmulator(sensors, seed=seed)
        self._last_t = -np.inf

    def sample(self, t: float, p_enu, v_enu) -> list[tuple[float, tuple]]:
        """Fixes delivered by time ``t`` as ``(t_available, p_enu)``; repeated times (a final row) add none."""
        if not t > self._last_t or not (np.all(np.isfinite(p_enu)) and np.all(np.isfinite(v_enu))):
            return []
        self._last_t = t
        return [(f.t_available, f.p_enu) for f in self._rx.sample(t, p_enu, v_enu)]


def dgps_fixes(log, sensors=None, seed: int | None = None) -> list[tuple[float, tuple]]:
    """The DGPS fixes of a SITL/sim log, re-drawn (:class:`DgpsRedraw`); [] when the log has no seed.

    The SITL samples its receiver as it sends each frame; the log's last row
    (written after the last period, or at a crash) has no frame and adds no fix.

    Parameters
    ----------
    log : flightlog.log.FlightLog
    sensors : SensorParams, optional
        Default ``params/sensors.yaml``.
    seed : int, optional
        Default ``log.meta["seed"]``.
    """
    seed = log.meta.get("seed") if seed is None else seed
    if seed is None or log.meta.get("source") == "tlog":
        return []
    if sensors is None:
        from sitl.gps import load_sensors

        sensors = load_sensors()
    rx = DgpsRedraw(sensors, int(seed))
    out: list = []
    for t, x in zip(log.t[:-1], log.x[:-1]):       # the last row is logged after the last frame: never sampled
        out += rx.sample(float(t), x[:3], x[10:13])
    return out


def tlog_extras(path, home=None) -> tuple[list, list]:
    """DGPS fixes and text events of a ``.tlog``: ``([(t, p_enu)], [(t, text)])``.

    Times are the autopilot's ``time_boot_ms`` (the simulated time); messages
    without one take the last time seen. Fixes: GPS_RAW_INT converted to ENU
    about ``home`` (default: ``params/sensors.yaml``). Events: changes of the
    HEARTBEAT custom mode (by name), of MISSION_CURRENT's item, and every
    STATUSTEXT.
    """
    from pymavlink import mavutil

    from mavlink_contract.geodesy import geodetic_to_enu, mavlink_to_geodetic
    from mavlink_contract.modes import mode_name

    if home is None:
        from sitl.gps import load_sensors

        home = load_sensors().home
    fixes, events = [], []
    t, mode, item, sysid = 0.0, None, None, None
    conn = mavutil.mavlink_connection(os.fspath(path), robust_parsing=True)
    try:
        while (m := conn.recv_match(type=["ATTITUDE", "GPS_RAW_INT", "HEARTBEAT", "MISSION_CURRENT",
                                          "STATUSTEXT"])) is not None:
            kind = m.get_type()
            if sysid is None and kind == "ATTITUDE":
                sysid = m.get_srcSystem()
            if sysid is None or m.get_srcSystem() != sysid:
                continue
            t = max(t, getattr(m, "time_boot_ms", 0) * 1e-3)
            if kind == "GPS_RAW_INT":
                lat, lon, alt = mavlink_to_geodetic(m.lat, m.lon, m.alt)
                fixes.append((t, tuple(float(c) for c in np.ravel(geodetic_to_enu(lat, lon, alt, home)))))
            elif kind == "HEARTBEAT" and int(m.custom_mode) != mode:
                mode = int(m.custom_mode)
                events.append((t, f"mode {mode_name(mode)}"))
            elif kind == "MISSION_CURRENT" and int(m.seq) != item:
                item = int(m.seq)
                events.append((t, f"mission item {item}"))
            elif kind == "STATUSTEXT":
                text = m.text.decode("ascii", "replace") if isinstance(m.text, bytes) else str(m.text)
                events.append((t, text.rstrip("\x00")))
    finally:
        conn.close()
    return fixes, events

"""Record the autopilot's MAVLink stream to a telemetry log (``.tlog``).

The format is the one QGroundControl and MAVProxy write and that
``mavutil.mavlink_connection("flight.tlog")``, MAVProxy (``--master
flight.tlog``), ``mavlogdump.py`` and :func:`flightlog.from_tlog` read: each
packet exactly as received (sequence numbers and signatures kept), preceded by
its reception time as an 8-byte big-endian count of microseconds since the
Unix epoch. Packets reach the operating system at least every ``flush_s``
(0.5 s) of wall time, so a recorder killed with SIGKILL loses at most that
much; a file cut mid-packet still reads (:func:`flightlog.from_tlog` drops the
cut record and says so in ``meta["warning"]``).
"""

from __future__ import annotations

import struct
import time

__all__ = ["TlogWriter", "record"]


class TlogWriter:
    """Append MAVLink packets with their timestamps to a ``.tlog`` file.

    Parameters
    ----------
    path : str or path-like
        Output file (created or truncated).
    flush_s : float
        Wall-clock seconds between two hand-overs of the buffered packets to
        the operating system.
    clock : callable
        Monotonic clock for ``flush_s`` (seconds).
    """

    def __init__(self, path, flush_s: float = 0.5, clock=time.monotonic):
        self.path = str(path)
        self._f = open(path, "wb")
        self.count = 0
        self.types: dict[str, int] = {}
        self.flush_s = float(flush_s)
        self._clock = clock
        self._flushed_at = clock()

    def write(self, msg, t: float | None = None) -> None:
        """Write one received pymavlink message (BAD_DATA and unknown ids are skipped)."""
        kind = msg.get_type()
        if kind == "BAD_DATA" or self._f is None:
            return
        buf = msg.get_msgbuf()
        if not buf:
            return
        usec = int((time.time() if t is None else t) * 1e6)
        self._f.write(struct.pack(">Q", usec) + bytes(buf))
        self.count += 1
        self.types[kind] = self.types.get(kind, 0) + 1
        self.flush_if_due()

    def flush_if_due(self) -> None:
        """Hand the buffered packets to the OS if ``flush_s`` has passed since the last time."""
        now = self._clock()
        if self._f is not None and now - self._flushed_at >= self.flush_s:
            self._f.flush()
            self._flushed_at = now

    def close(self) -> None:
        """Flush and close (idempotent)."""
        if self._f is not None:
            self._f.close()
            self._f = None

    def __enter__(self) -> "TlogWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def record(client, writer: TlogWriter, duration: float | None = None,
           on_tick=None, tick_s: float = 0.5) -> float:
    """Receive into ``writer`` for ``duration`` s (None: until Ctrl-C); return the time recorded.

    ``client.on_message`` must already feed ``writer.write``; ``on_tick()`` is
    called every ``tick_s`` s (e.g. to refresh a status line). Ctrl-C ends the
    recording without raising.
    """
    t0 = time.monotonic()
    try:
        while duration is None or time.monotonic() - t0 < duration:
            left = tick_s if duration is None else min(tick_s, duration - (time.monotonic() - t0))
            client.pump(max(left, 0.0))
            writer.flush_if_due()          # also when the stream has stopped
            if on_tick is not None:
                on_tick()
    except KeyboardInterrupt:
        pass
    return time.monotonic() - t0

"""Absolute-deadline scheduling for the real-time loops.

A loop that sleeps a relative period oversleeps about 1 ms each time and drifts;
:class:`PeriodicSchedule` instead computes deadline k = t0 + k * period from an
integer counter, sleeps coarsely until shortly before it and spins the rest, and
records lateness and overruns.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np


@dataclass
class LoopStats:
    """Lateness of each wake-up against its deadline (seconds) and overrun count."""

    lateness: list = field(default_factory=list)
    overruns: int = 0
    periods: list = field(default_factory=list)
    first: tuple | None = None     # (deadline index, wake time) of the first wake-up
    last: tuple | None = None      # and of the last

    def summary(self) -> dict:
        """Lateness quantiles, overruns, and two periods: ``mean_period_ms`` is the wall time
        between the first and last wake-ups divided by the deadlines between them (drift
        shows here, skipped deadlines do not); ``mean_wake_interval_ms`` averages the gaps
        between consecutive wake-ups (a skipped deadline lengthens one gap)."""
        late = np.array(self.lateness) * 1e3 if self.lateness else np.zeros(1)
        per = np.array(self.periods) * 1e3 if self.periods else np.zeros(1)
        span = float("nan")
        if self.first is not None and self.last is not None and self.last[0] > self.first[0]:
            span = (self.last[1] - self.first[1]) / (self.last[0] - self.first[0]) * 1e3
        return {"p50_ms": float(np.percentile(late, 50)), "p99_ms": float(np.percentile(late, 99)),
                "max_ms": float(late.max()), "overruns": int(self.overruns), "mean_period_ms": span,
                "mean_wake_interval_ms": float(per.mean()), "samples": len(self.lateness)}


class PeriodicSchedule:
    """Wake-ups at t0 + k * period (time.perf_counter clock).

    ``wait()`` returns when deadline k has come and advances k. If the loop is
    already past the next deadline by more than a period it counts an overrun
    and skips to the first deadline still ahead instead of bursting to catch up.
    """

    def __init__(self, period: float, spin_s: float = 0.0015, keep: int = 200000):
        if period <= 0:
            raise ValueError(f"period must be positive, got {period}")
        self.period = float(period)
        self.spin_s = spin_s
        self.t0 = time.perf_counter()
        self.k = 0
        self.stats = LoopStats()
        self._keep = keep
        self._last_wake: float | None = None

    def deadline(self, k: int | None = None) -> float:
        return self.t0 + (self.k if k is None else k) * self.period

    def wait(self) -> float:
        """Sleep until the next deadline; returns the lateness in seconds."""
        self.k += 1
        target = self.deadline()
        now = time.perf_counter()
        if now - target > self.period:
            # more than a period behind: skip to the first deadline still ahead
            self.stats.overruns += 1
            self.k += int((now - target) // self.period) + 1
            target = self.deadline()
        remaining = target - time.perf_counter()
        if remaining > self.spin_s:
            time.sleep(remaining - self.spin_s)
        while time.perf_counter() < target:
            pass
        wake = time.perf_counter()
        late = wake - target
        if self.stats.first is None:
            self.stats.first = (self.k, wake)
        self.stats.last = (self.k, wake)
        if len(self.stats.lateness) < self._keep:
            self.stats.lateness.append(late)
            if self._last_wake is not None:
                self.stats.periods.append(wake - self._last_wake)
        self._last_wake = wake
        return late

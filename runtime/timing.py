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

    def summary(self) -> dict:
        late = np.array(self.lateness) * 1e3 if self.lateness else np.zeros(1)
        per = np.array(self.periods) * 1e3 if self.periods else np.zeros(1)
        return {"p50_ms": float(np.percentile(late, 50)), "p99_ms": float(np.percentile(late, 99)),
                "max_ms": float(late.max()), "overruns": int(self.overruns),
                "mean_period_ms": float(per.mean()), "samples": len(self.lateness)}


class PeriodicSchedule:
    """Wake-ups at t0 + k * period (time.perf_counter clock).

    ``wait()`` returns when deadline k has come and advances k. If the loop is
    already past the next deadline by a whole period it counts an overrun and
    skips the missed deadlines instead of bursting to catch up.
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
            skipped = int((now - target) // self.period)
            self.stats.overruns += 1
            self.k += skipped
            target = self.deadline()
        remaining = target - time.perf_counter()
        if remaining > self.spin_s:
            time.sleep(remaining - self.spin_s)
        while time.perf_counter() < target:
            pass
        wake = time.perf_counter()
        late = wake - target
        if len(self.stats.lateness) < self._keep:
            self.stats.lateness.append(late)
            if self._last_wake is not None:
                self.stats.periods.append(wake - self._last_wake)
        self._last_wake = wake
        return late

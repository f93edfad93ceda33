"""Where a process's loop spends its wall time: per-stage clocks, and an optional cProfile of the whole run.

:class:`StageClock` charges the wall time since its last lap to a named stage
(one ``perf_counter`` call and one dict update per lap, about 0.1 us), so the
SITL and autopilot loops can always keep it and report their period's
breakdown (``benchmarks/bench_pair.py``).

Two environment variables, for benchmarks and diagnosis (unset: nothing happens):

- ``TILTROTOR_STAGES_DIR=<dir>``: :func:`write_stages` writes a process's stage
  breakdown to ``<dir>/<name>-stages.json`` when its loop ends;
- ``TILTROTOR_PROFILE_DIR=<dir>``: :func:`profiled` runs the loop under cProfile
  and writes ``<dir>/<name>.prof`` (read it with ``python -m pstats``); the
  profiler's overhead makes that run several times slower.
"""

from __future__ import annotations

import json
import os
import time
from contextlib import contextmanager
from pathlib import Path

PROFILE_DIR_ENV = "TILTROTOR_PROFILE_DIR"
STAGES_DIR_ENV = "TILTROTOR_STAGES_DIR"


class StageClock:
    """Wall time per stage: ``lap(stage)`` charges the time since the previous lap (or :meth:`restart`) to it."""

    __slots__ = ("totals", "_t")

    def __init__(self, stages):
        self.totals = dict.fromkeys(stages, 0.0)
        self._t = time.perf_counter()

    def restart(self) -> None:
        """Start timing afresh: the totals zeroed, the time since the last lap charged to nothing."""
        for stage in self.totals:
            self.totals[stage] = 0.0
        self._t = time.perf_counter()

    def lap(self, stage: str) -> None:
        now = time.perf_counter()
        self.totals[stage] += now - self._t
        self._t = now

    def move(self, seconds: float, from_stage: str, to_stage: str) -> None:
        """Re-charge ``seconds`` measured inside one stage to another."""
        self.totals[from_stage] -= seconds
        self.totals[to_stage] += seconds

    def summary(self, periods: int) -> dict:
        """Microseconds per period of each stage and their total, with the period count."""
        n = max(int(periods), 1)
        out = {f"{k}_us": round(v / n * 1e6, 2) for k, v in self.totals.items()}
        out["total_us"] = round(sum(self.totals.values()) / n * 1e6, 2)
        out["periods"] = int(periods)
        return out


def _env_dir(name: str) -> Path | None:
    """The directory named by environment variable ``name``, created, or None when it is not set."""
    d = os.environ.get(name)
    if not d:
        return None
    path = Path(d)
    path.mkdir(parents=True, exist_ok=True)
    return path


@contextmanager
def profiled(name: str):
    """Run the block under cProfile into ``<TILTROTOR_PROFILE_DIR>/<name>.prof`` when the variable is set."""
    d = _env_dir(PROFILE_DIR_ENV)
    if d is None:
        yield
        return
    import cProfile

    prof = cProfile.Profile()
    prof.enable()
    try:
        yield
    finally:
        prof.disable()
        prof.dump_stats(str(d / f"{name}.prof"))


def write_stages(name: str, summary: dict) -> None:
    """``summary`` to ``<TILTROTOR_STAGES_DIR>/<name>-stages.json`` when the variable is set."""
    d = _env_dir(STAGES_DIR_ENV)
    if d is not None:
        (d / f"{name}-stages.json").write_text(json.dumps(summary) + "\n", encoding="utf-8")

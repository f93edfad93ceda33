"""Absolute-deadline scheduling: no drift, overruns counted and skipped."""

import time

from runtime.timing import PeriodicSchedule


def test_deadlines_do_not_drift_and_overruns_are_skipped():
    s = PeriodicSchedule(0.01)
    for k in range(60):
        if k == 30:
            time.sleep(0.035)           # a stall of 3.5 periods
        s.wait()
    st = s.stats.summary()
    assert st["overruns"] >= 1
    assert abs(st["mean_period_ms"] - 10.0) < 0.1     # over deadlines: the stall does not add drift
    assert st["mean_wake_interval_ms"] > 10.3         # the skipped deadlines lengthen one gap
    assert s.k >= 63

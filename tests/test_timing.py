"""Absolute-deadline scheduling: no drift, overruns counted and skipped; waiting for a datagram without spinning."""

import time

from runtime.profiling import StageClock
from runtime.timing import PeriodicSchedule
from runtime.udp import MavUdp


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


def test_waiting_for_a_datagram_sleeps_and_wakes_when_one_arrives():
    """MavUdp.wait without a spin sleeps in poll (no CPU while nothing flows); a spin is bounded by spin_s."""
    rx, tx = MavUdp(1, 25, bind=("127.0.0.1", 0)), None
    try:
        tx = MavUdp(1, 1, remote=("127.0.0.1", rx.port))
        c0, w0 = time.process_time(), time.perf_counter()
        assert rx.wait(0.3) is False
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        assert wall >= 0.29 and cpu < 0.05               # asleep, not polling
        w0 = time.perf_counter()
        assert rx.wait(0.2, spin_s=0.02) is False
        assert 0.19 <= time.perf_counter() - w0 < 0.5
        tx.send(tx.mav.heartbeat_encode(6, 8, 0, 0, 4))
        assert rx.wait(1.0) is True and [m.get_type() for m in rx.recv()] == ["HEARTBEAT"]
    finally:
        rx.close()
        if tx is not None:
            tx.close()


def test_the_stage_clock_charges_each_lap_to_its_stage():
    clock = StageClock(("wait", "work"))
    time.sleep(0.02)
    clock.lap("wait")
    t_end = time.perf_counter() + 0.01
    while time.perf_counter() < t_end:
        pass
    clock.lap("work")
    clock.move(0.004, "work", "wait")
    s = clock.summary(2)
    assert s["periods"] == 2 and abs(s["total_us"] - s["wait_us"] - s["work_us"]) < 0.02
    assert 11_000 <= s["wait_us"] < 20_000 and 2_500 <= s["work_us"] < 6_000     # per period, the 4 ms moved

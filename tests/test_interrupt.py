"""A signal ends a process as Ctrl-C does, also when it lands in a compiled kernel's callback into Python.

There CPython raises ``SystemError`` ("returned a result with an exception set") caused by the
``KeyboardInterrupt`` (seen in a CI run: SIGTERM while numba boxed a kernel's array result).
"""

import pytest

from runtime.interrupt import is_interrupt
from sim.runner import plan_config
from sitl.process import SitlExit, SitlProcess
from sitl.vehicle import SitlVehicle


def _kernel_interrupted() -> SystemError:
    """The exception CPython raises when a KeyboardInterrupt is set inside a C function's callback."""
    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as ki:
            raise SystemError("CPUDispatcher(<function rk4_tension>) returned a result with an exception set") \
                from ki
    except SystemError as exc:
        return exc


def test_an_interrupt_is_recognised_bare_or_through_the_kernels_system_error():
    assert is_interrupt(KeyboardInterrupt())
    assert is_interrupt(_kernel_interrupted())
    outer = SystemError("again")
    outer.__cause__ = _kernel_interrupted()
    assert is_interrupt(outer)
    not_ours = SystemError("a real bug")
    assert not is_interrupt(not_ours)
    caused = SystemError("a real bug")
    caused.__cause__ = ValueError("underneath")
    assert not is_interrupt(caused)
    assert not is_interrupt(ValueError("x"))


def _sitl(tmp_path):
    conf = plan_config([], **{"sitl.spawn": "air"})
    vehicle = SitlVehicle(conf.vehicle, conf.sitl, conf.gps, seed=1)
    return SitlProcess(vehicle, 0, lockstep=True, duration=1.0, log_path=str(tmp_path / "sitl.csv"), say=lambda s: None)


def test_the_sitl_reports_interrupted_and_closes_its_log_when_the_signal_lands_in_a_kernel(tmp_path):
    proc = _sitl(tmp_path)
    proc.end.advance(proc.v.initial_input)           # one row logged before the signal

    def loop():
        raise _kernel_interrupted()
    proc._run_lockstep = loop
    report = proc.run()
    assert report.status is SitlExit.INTERRUPTED
    rows = [line for line in (tmp_path / "sitl.csv").read_text().splitlines() if line and not line.startswith("#")]
    assert len(rows) == 2                             # the header and the row: written out, the file closed


def test_the_sitl_lets_any_other_system_error_through(tmp_path):
    proc = _sitl(tmp_path)

    def loop():
        raise SystemError("a real bug")
    proc._run_lockstep = loop
    with pytest.raises(SystemError, match="a real bug"):
        proc.run()

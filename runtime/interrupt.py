"""Ending a process on a signal as Ctrl-C does, wherever the signal lands.

SIGTERM and SIGHUP raise ``KeyboardInterrupt`` in the main thread (:func:`interrupt_on_signals`), so each loop's
``finally`` closes its log and writes its report. A signal can land while a compiled kernel calls back into
Python (numba boxing an array result calls ``numba.core.serialize._numba_unpickle``); the kernel then returns
with the exception set, and CPython raises ``SystemError`` whose cause is the ``KeyboardInterrupt``.
:func:`is_interrupt` recognises both.
"""

from __future__ import annotations

import signal
import threading


def interrupt_on_signals() -> None:
    """SIGTERM and SIGHUP raise ``KeyboardInterrupt`` (installed from the main thread only)."""
    def handler(signum, frame):
        raise KeyboardInterrupt
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, getattr(signal, "SIGHUP", None)):
            if sig is not None:
                signal.signal(sig, handler)


def is_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` is a ``KeyboardInterrupt``, or the ``SystemError`` of one raised inside a kernel's callback."""
    while isinstance(exc, SystemError):
        exc = exc.__cause__
    return isinstance(exc, KeyboardInterrupt)

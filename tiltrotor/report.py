"""The final report of a process (``--report-json FILE``): one JSON object, written at exit.

``tiltrotor sitl`` and ``tiltrotor autopilot`` write their final figures this
way and ``tiltrotor launch`` reads them, instead of scraping log lines. The
file is written through a temporary file and renamed, so a reader sees either
nothing or the whole object; non-finite numbers are written as ``null``.
"""

from __future__ import annotations

import json
import math
import os

__all__ = ["write_report", "read_report"]


def _clean(v):
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def write_report(path, report: dict) -> None:
    """Write ``report`` (plus ``pid``) to ``path`` as one JSON line, atomically."""
    path = os.fspath(path)
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(json.dumps(_clean({**report, "pid": os.getpid()}), allow_nan=False) + "\n")
    os.replace(tmp, path)


def read_report(path) -> dict | None:
    """The report at ``path``, or None if the process wrote none (killed, or never got that far)."""
    try:
        with open(path, encoding="utf-8") as f:
            obj = json.load(f)
    except (OSError, ValueError):
        return None
    return obj if isinstance(obj, dict) else None

"""A progress bar on the terminal's stderr, or nothing (never in --json output or a pipe)."""

from __future__ import annotations

import contextlib
import sys


@contextlib.contextmanager
def progress_bar(description: str, total: float, enabled: bool = True):
    """Yield ``advance_to(value)``; draws a rich progress bar on stderr when it is a terminal."""
    if not enabled or not sys.stderr.isatty():
        yield lambda value: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
                  TimeRemainingColumn(), console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task(description, total=total)
        yield lambda value: bar.update(task, completed=value)

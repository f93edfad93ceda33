"""The result table of a campaign: one row per flight, a journal while it runs, a CSV when it ends.

Files in the output directory:

``manifest.json``
    campaign id, source file, plan digest, number of flights, factor names.
``flights.jsonl``
    the journal: one JSON row appended (and flushed) per finished flight, in
    completion order; what ``--resume`` reads. A torn last line is ignored.
``table.csv``
    the table: every journal row in flight order, columns
    :data:`ID_COLUMNS`, the factors, every metric of ``sim --json`` flattened with
    dots (``mse.x``, ``est_err.p95.x``), then :data:`TAIL_COLUMNS`. Floats are written
    with ``repr`` (they read back bit for bit); a metric a row lacks is empty.
"""

from __future__ import annotations

import csv
import functools
import json
import math
import subprocess
from pathlib import Path

ID_COLUMNS = ("campaign", "flight", "point", "scenario", "controller", "estimator", "seed")
TAIL_COLUMNS = ("stable", "status", "reason", "t_end", "attempts", "wall_s", "code_version")
# keys of the sim --json object that are identity, not metrics (rate_hz is kept as a metric column)
SUMMARY_IDENTITY = ("scenario", "controller", "estimator", "seed", "stable", "status", "reason", "t_end")
MANIFEST, JOURNAL, TABLE = "manifest.json", "flights.jsonl", "table.csv"


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """``PACKAGE_VERSION+GIT_DESCRIBE`` of the code that flies (``0.1.0+3dede64-dirty``), or the version alone."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        ver = version("tiltrotor-sitl")
    except PackageNotFoundError:
        ver = "unknown"
    root = Path(__file__).resolve().parent.parent
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty", "--tags"], cwd=root, capture_output=True,
                             text=True, timeout=10)
        if out.returncode == 0 and out.stdout.strip():
            return f"{ver}+{out.stdout.strip()}"
    except (OSError, subprocess.SubprocessError):
        pass
    return ver


def flatten(summary: dict, prefix: str = "") -> dict:
    """``{"mse": {"x": 1}}`` -> ``{"mse.x": 1}`` (nested groups joined with dots)."""
    out = {}
    for k, v in summary.items():
        if isinstance(v, dict):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def metric_columns(rows: list[dict], factors: list[str]) -> list[str]:
    """The metric columns of ``rows``: every key that is neither identity, factor nor tail (first seen first)."""
    skip = set(ID_COLUMNS) | set(TAIL_COLUMNS) | set(factors)
    out: dict[str, None] = {}
    for r in rows:
        for k in r:
            if k not in skip:
                out.setdefault(k)
    return list(out)


def columns(rows: list[dict], factors: list[str]) -> list[str]:
    return [*ID_COLUMNS, *factors, *metric_columns(rows, factors), *TAIL_COLUMNS]


class Journal:
    """``flights.jsonl``: finished rows, appended one JSON line at a time and flushed."""

    def __init__(self, directory: Path):
        self.path = Path(directory) / JOURNAL
        self._fh = None

    def read(self) -> dict[int, dict]:
        """Finished rows by flight index (a torn last line, from a killed run, is skipped)."""
        rows: dict[int, dict] = {}
        if not self.path.exists():
            return rows
        for line in self.path.read_text(encoding="utf-8").splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            rows[int(row["flight"])] = row
        return rows

    def append(self, row: dict) -> None:
        if self._fh is None:
            text = self.path.read_bytes() if self.path.exists() else b""
            self._fh = open(self.path, "a", encoding="utf-8")
            if text and not text.endswith(b"\n"):
                self._fh.write("\n")                      # end a torn line so the next row stands alone
        self._fh.write(json.dumps(row) + "\n")
        self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def write_table(directory: Path, rows: dict[int, dict], factors: list[str]) -> Path:
    """``table.csv`` of ``rows`` in flight order."""
    ordered = [rows[k] for k in sorted(rows)]
    cols = columns(ordered, factors)
    path = Path(directory) / TABLE
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in ordered:
            w.writerow(["" if r.get(c) is None else _cell(r[c]) for c in cols])
    tmp.replace(path)
    return path


def _cell(v):
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v)
    return v


def parse_cell(text: str):
    """A CSV cell back to a value: '' -> None, numbers -> float/int, True/False -> bool, else the text."""
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def read_table(path: str | Path) -> tuple[list[str], list[dict]]:
    """``(columns, rows)`` of a ``table.csv`` (or of the directory holding one), cells parsed."""
    path = Path(path)
    if path.is_dir():
        path = path / TABLE
    from dynamics.config import ParamError

    if not path.is_file():
        raise ParamError(path, None, "no campaign table here (run `tiltrotor campaign run` first)")
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        cols = next(reader, None)
        if not cols or cols[:len(ID_COLUMNS)] != list(ID_COLUMNS):
            raise ParamError(path, None, f"not a campaign table (its first columns must be {', '.join(ID_COLUMNS)})")
        rows = [dict(zip(cols, map(parse_cell, rec))) for rec in reader]
    return cols, rows


def same_value(a, b) -> bool:
    """Equality of two cells with NaN equal to NaN."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b

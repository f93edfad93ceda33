"""Flight logs: one sample per control period, in the project's frames (world ENU, SI units).

A :class:`FlightLog` holds the time series that the offline runner, the SITL
process and the ground CLI exchange: the state x = [q, qdot] (20 columns), the
input u = [f_R, f_L, tau_alpha_R, tau_alpha_L], the reference (position and
heading), the disturbance force and, optionally, the estimator's position and
disturbance estimates.

File formats
------------
CSV
    First line a ``#`` comment holding ``meta`` as one JSON object, then the
    header ``t,x,...,gamma_2,x_dot,...,gamma_2_dot,f_R,f_L,tau_alpha_R,
    tau_alpha_L,x_ref,y_ref,z_ref,psi_ref,d_x,d_y,d_z`` (the columns of
    ``sim.runner.RunResult.write_csv``), optionally followed by
    ``x_est,y_est,z_est``, ``dx_est,dy_est,dz_est`` and/or the SITL's cable
    and ground columns ``tension,taut,load_x,load_y,load_z,on_ground``. Readers skip every
    ``#`` line, so the runner's comment-free CSV reads too. Values are printed
    with ``%.9g``; NaN prints as ``nan``. :class:`CsvLogWriter` hands rows to
    the OS every 0.5 s of log time, so a killed writer leaves all but its last
    half second; a file cut mid-row reads without its partial last row and
    with ``meta["warning"]`` saying so.
NPZ
    One array per field (``t``, ``x``, ``u``, ``ref_pos``, ``ref_psi``,
    ``dist``, optionally ``est_pos``, ``est_dist``) and ``meta`` as a JSON
    string; no pickles.
TLOG
    A MAVLink telemetry log (8-byte big-endian microsecond timestamp before
    each packet), read by :func:`from_tlog`; a record cut at the end of the
    file is dropped with ``meta["warning"]``.

Every reader raises :class:`FlightLogError` (a ``ValueError``) with a one-line
message naming the file and the problem.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from dynamics.kinematics import COORDINATE_NAMES, INPUT_NAMES, euler_rates

__all__ = [
    "FlightLog", "FlightLogError", "CsvLogWriter", "read_csv", "read_npz", "read_log", "from_tlog",
    "CSV_COLUMNS", "EST_POS_COLUMNS", "EST_DIST_COLUMNS", "TETHER_COLUMNS", "STATE_COLUMNS", "DEFAULT_SERVO_RANGES",
    "TLOG_NAMED_VALUES",
]

STATE_COLUMNS = tuple(COORDINATE_NAMES) + tuple(f"{n}_dot" for n in COORDINATE_NAMES)
REF_COLUMNS = ("x_ref", "y_ref", "z_ref", "psi_ref")
DIST_COLUMNS = ("d_x", "d_y", "d_z")
#: Mandatory CSV columns, in order (the runner's header).
CSV_COLUMNS = ("t",) + STATE_COLUMNS + tuple(INPUT_NAMES) + REF_COLUMNS + DIST_COLUMNS
#: Optional CSV columns: estimated position (m) and estimated disturbance (N).
EST_POS_COLUMNS = ("x_est", "y_est", "z_est")
EST_DIST_COLUMNS = ("dx_est", "dy_est", "dz_est")
#: Optional CSV columns of the SITL's cable and ground: the tension (N, 0 while slack), taut (1/0), the load's world
#: position (m) and whether a gear point touches the ground (1/0).
TETHER_COLUMNS = ("tension", "taut", "load_x", "load_y", "load_z", "on_ground")

#: Physical range of SERVO_OUTPUT_RAW channels 1..4 (f_R, f_L in N; tau_R, tau_L in N m),
#: mapped linearly from 1000..2000 us.
DEFAULT_SERVO_RANGES = ((0.0, 17.0), (0.0, 17.0), (-1.0, 1.0), (-1.0, 1.0))
#: NAMED_VALUE_FLOAT names understood by :func:`from_tlog` -> (field, column).
TLOG_NAMED_VALUES = {
    "alphaR": ("q", 6), "alphaL": ("q", 7), "gamma1": ("q", 8), "gamma2": ("q", 9),
    "alphaR_dot": ("qd", 6), "alphaL_dot": ("qd", 7), "gamma1_dot": ("qd", 8), "gamma2_dot": ("qd", 9),
    "fR": ("u", 0), "fL": ("u", 1), "tauR": ("u", 2), "tauL": ("u", 3),
    "dx_est": ("est_dist", 0), "dy_est": ("est_dist", 1), "dz_est": ("est_dist", 2),
}

_FMT = "%.9g"


class FlightLogError(ValueError):
    """A flight log that cannot be read or built (the message names the file and the problem)."""


def _as_2d(name: str, a, n: int, k: int) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.ndim == 1 and k == 1:
        arr = arr.reshape(-1, 1)
    if arr.shape != (n, k):
        raise FlightLogError(f"{name}: expected shape ({n}, {k}), got {arr.shape}")
    return arr


@dataclass
class FlightLog:
    """Time series of one flight, one row per control period.

    Attributes
    ----------
    t : (N,) ndarray
        Time, s.
    x : (N, 20) ndarray
        State ``[q, qdot]`` with q = [x, y, z, phi, theta, psi, alpha_R,
        alpha_L, gamma_1, gamma_2] (world ENU, m and rad).
    u : (N, 4) ndarray
        Inputs ``[f_R, f_L, tau_alpha_R, tau_alpha_L]``, N and N m.
    ref_pos : (N, 3) ndarray
        Reference position, world ENU, m.
    ref_psi : (N,) ndarray
        Reference heading, rad.
    dist : (N, 3) ndarray
        Disturbance force, world ENU, N.
    est_pos : (N, 3) ndarray or None
        Estimated position, world ENU, m.
    est_dist : (N, 3) ndarray or None
        Estimated disturbance force, world ENU, N.
    tether : (N, 6) ndarray or None
        The cable and the ground (:data:`TETHER_COLUMNS`), from the SITL.
    meta : dict
        JSON-serialisable description (``scenario``, ``controller``, ``seed``,
        ``rate_hz``, ...).

    Missing quantities are NaN. Arrays are converted to float and checked
    for shape on construction (:class:`FlightLogError` otherwise).
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    ref_pos: np.ndarray
    ref_psi: np.ndarray
    dist: np.ndarray
    est_pos: np.ndarray | None = None
    est_dist: np.ndarray | None = None
    tether: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.t = np.asarray(self.t, dtype=float).reshape(-1)
        n = self.t.shape[0]
        self.x = _as_2d("x", self.x, n, 20)
        self.u = _as_2d("u", self.u, n, 4)
        self.ref_pos = _as_2d("ref_pos", self.ref_pos, n, 3)
        self.ref_psi = _as_2d("ref_psi", self.ref_psi, n, 1).reshape(-1)
        self.dist = _as_2d("dist", self.dist, n, 3)
        if self.est_pos is not None:
            self.est_pos = _as_2d("est_pos", self.est_pos, n, 3)
        if self.est_dist is not None:
            self.est_dist = _as_2d("est_dist", self.est_dist, n, 3)
        if self.tether is not None:
            self.tether = _as_2d("tether", self.tether, n, len(TETHER_COLUMNS))
        self.meta = dict(self.meta or {})

    # --- views ---------------------------------------------------------------

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def q(self) -> np.ndarray:
        """Generalized coordinates, (N, 10)."""
        return self.x[:, :10]

    @property
    def qdot(self) -> np.ndarray:
        """Generalized velocities, (N, 10)."""
        return self.x[:, 10:]

    @property
    def load_hanging(self) -> np.ndarray | None:
        """Rows where the load hangs: a taut cable and the vehicle off the ground (None without tether columns)."""
        if self.tether is None:
            return None
        return (self.tether[:, 1] > 0.5) & (self.tether[:, 5] < 0.5)

    @property
    def columns(self) -> tuple[str, ...]:
        """CSV column names of this log (mandatory ones, then the optional ones present)."""
        cols = CSV_COLUMNS
        if self.est_pos is not None:
            cols += EST_POS_COLUMNS
        if self.est_dist is not None:
            cols += EST_DIST_COLUMNS
        if self.tether is not None:
            cols += TETHER_COLUMNS
        return cols

    def to_array(self) -> np.ndarray:
        """All columns as one (N, len(columns)) array, in :attr:`columns` order."""
        parts = [self.t[:, None], self.x, self.u, self.ref_pos, self.ref_psi[:, None], self.dist]
        if self.est_pos is not None:
            parts.append(self.est_pos)
        if self.est_dist is not None:
            parts.append(self.est_dist)
        if self.tether is not None:
            parts.append(self.tether)
        return np.hstack(parts)

    def column(self, name: str) -> np.ndarray:
        """One column by its CSV name, e.g. ``"gamma_1"`` or ``"x_ref"``."""
        cols = self.columns
        if name not in cols:
            raise KeyError(f"{name!r} is not a column of this log (columns: {', '.join(cols)})")
        return self.to_array()[:, cols.index(name)]

    @classmethod
    def from_array(cls, cols: Sequence[str], data: np.ndarray, meta: Mapping | None = None) -> "FlightLog":
        """Build a log from named columns (any order); see :data:`CSV_COLUMNS`."""
        cols = list(cols)
        idx = {c: i for i, c in enumerate(cols)}
        data = np.asarray(data, dtype=float).reshape(-1, len(cols))

        def take(names):
            return data[:, [idx[c] for c in names]]

        has_pos = EST_POS_COLUMNS[0] in idx
        has_dist = EST_DIST_COLUMNS[0] in idx
        return cls(t=take(("t",))[:, 0], x=take(STATE_COLUMNS), u=take(INPUT_NAMES),
                   ref_pos=take(REF_COLUMNS[:3]), ref_psi=take(REF_COLUMNS[3:])[:, 0],
                   dist=take(DIST_COLUMNS),
                   est_pos=take(EST_POS_COLUMNS) if has_pos else None,
                   est_dist=take(EST_DIST_COLUMNS) if has_dist else None,
                   tether=take(TETHER_COLUMNS) if TETHER_COLUMNS[0] in idx else None,
                   meta=dict(meta or {}))

    # --- files -------------------------------------------------------------------

    def write_csv(self, path, fmt: str = _FMT) -> None:
        """Write the CSV format (meta comment line, header, one row per sample).

        Parameters
        ----------
        path : str or path-like
            Output file.
        fmt : str
            printf format of every value (default ``%.9g``, as the runner).
        """
        with CsvLogWriter(path, self.meta, est_pos=self.est_pos is not None,
                          est_dist=self.est_dist is not None, tether=self.tether is not None, fmt=fmt,
                          flush=False) as w:
            w.write_array(self.to_array())

    def write_npz(self, path) -> None:
        """Write the NPZ format (compressed, no pickles) to exactly ``path``."""
        arrays = {"t": self.t, "x": self.x, "u": self.u, "ref_pos": self.ref_pos, "ref_psi": self.ref_psi,
                  "dist": self.dist, "meta": np.array(_meta_json(self.meta))}
        if self.est_pos is not None:
            arrays["est_pos"] = self.est_pos
        if self.est_dist is not None:
            arrays["est_dist"] = self.est_dist
        if self.tether is not None:
            arrays["tether"] = self.tether
        with open(path, "wb") as f:
            np.savez_compressed(f, **arrays)

    @staticmethod
    def read_csv(path) -> "FlightLog":
        """Read the CSV format; see :func:`read_csv`."""
        return read_csv(path)

    @staticmethod
    def read_npz(path) -> "FlightLog":
        """Read the NPZ format; see :func:`read_npz`."""
        return read_npz(path)


# --- CSV -----------------------------------------------------------------------------


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def _meta_json(meta: Mapping) -> str:
    return json.dumps(dict(meta), default=_json_default, separators=(", ", ": "))


class CsvLogWriter:
    """Stream a CSV flight log row by row (e.g. once per SITL control period).

    Rows are buffered and handed to the operating system (``write`` +
    ``flush``) whenever ``flush_s`` seconds of log time have accumulated, so a
    process killed with SIGKILL leaves a readable log that lacks at most the
    last ``flush_s`` seconds (plus, possibly, one row cut in the middle, which
    :func:`read_csv` drops with a warning).

    Parameters
    ----------
    path : str or path-like
        Output file (overwritten).
    meta : mapping, optional
        Written as JSON on the first (``#``) line.
    est_pos, est_dist, tether : bool
        Add the ``x_est, y_est, z_est`` / ``dx_est, dy_est, dz_est`` / :data:`TETHER_COLUMNS` columns.
    fmt : str
        printf format of every value.
    flush : bool
        Hand rows to the OS every ``flush_s`` of log time (False: only on
        :meth:`close`, for a log written in one go).
    flush_s : float
        Log time (the ``t`` column, s) between two flushes; 0.5 s by default,
        half the one second a crash may cost.

    Examples
    --------
    >>> with CsvLogWriter("flight.csv", {"controller": "nlls"}) as w:   # doctest: +SKIP
    ...     w.write(t, x, u, ref_pos, ref_psi, dist)
    """

    def __init__(self, path, meta: Mapping | None = None, *, est_pos: bool = False, est_dist: bool = False,
                 tether: bool = False, fmt: str = _FMT, flush: bool = True, flush_s: float = 0.5):
        self.path = os.fspath(path)
        self.columns = (CSV_COLUMNS + (EST_POS_COLUMNS if est_pos else ()) + (EST_DIST_COLUMNS if est_dist else ())
                        + (TETHER_COLUMNS if tether else ()))
        self._est_pos, self._est_dist, self._tether = est_pos, est_dist, tether
        self._fmt = fmt
        self._flush = flush
        self.flush_s = float(flush_s)
        self._buf = np.empty((self.BLOCK_ROWS, len(self.columns)))   # rows not yet handed to the OS
        self._n = 0
        self._row_fmt = ",".join([fmt] * len(self.columns)) + "\n"
        self._flushed_t = -math.inf          # log time of the last flush
        self._f = open(self.path, "w", encoding="utf-8", newline="\n")
        self._f.write("# " + _meta_json(meta or {}) + "\n")
        self._f.write(",".join(self.columns) + "\n")
        self._f.flush()

    BLOCK_ROWS = 256

    def write(self, t: float, x, u, ref_pos, ref_psi: float, dist, est_pos=None, est_dist=None, tether=None) -> None:
        """Append one sample (est_pos / est_dist / tether required iff the columns were requested)."""
        if self._n == self.BLOCK_ROWS:
            self._write_block()
        row = self._buf[self._n]
        row[0] = t
        row[1:21] = np.ravel(x)
        row[21:25] = np.ravel(u)
        row[25:28] = np.ravel(ref_pos)
        row[28] = ref_psi
        row[29:32] = np.ravel(dist)
        at = 32
        for wanted, v, name, n in ((self._est_pos, est_pos, "est_pos", 3), (self._est_dist, est_dist, "est_dist", 3),
                                   (self._tether, tether, "tether", len(TETHER_COLUMNS))):
            if wanted:
                if v is None:
                    raise FlightLogError(f"{self.path}: {name} missing in a row of a log with {name} columns")
                row[at:at + n] = np.ravel(v)
                at += n
        self._n += 1
        self._maybe_flush(float(t))

    def write_array(self, rows: np.ndarray) -> None:
        """Append rows already in :attr:`columns` order, shape (M, len(columns))."""
        rows = np.asarray(rows, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != len(self.columns):
            raise FlightLogError(f"{self.path}: rows of {len(self.columns)} values expected, got shape {rows.shape}")
        if not rows.shape[0]:
            return
        for start in range(0, len(rows), self.BLOCK_ROWS):
            chunk = rows[start:start + self.BLOCK_ROWS]
            if self._n + len(chunk) > self.BLOCK_ROWS:
                self._write_block()
            self._buf[self._n:self._n + len(chunk)] = chunk
            self._n += len(chunk)
        self._maybe_flush(float(rows[-1, 0]))

    def _maybe_flush(self, t_last: float) -> None:
        if self._flush and not t_last < self._flushed_t + self.flush_s:    # NaN time: flush too
            self.flush()
            self._flushed_t = t_last

    def _write_block(self) -> None:
        """Format the buffered rows (one ``%`` over the block, as ``numpy.savetxt`` would print them)."""
        if self._n and not self._f.closed:
            self._f.write((self._row_fmt * self._n) % tuple(self._buf[:self._n].ravel().tolist()))
        self._n = 0

    def flush(self) -> None:
        """Format the buffered rows and hand them to the operating system."""
        self._write_block()
        if not self._f.closed:
            self._f.flush()

    def close(self) -> None:
        """Write what is buffered and close the file (idempotent)."""
        if not self._f.closed:
            self.flush()
            self._f.close()

    def __enter__(self) -> "CsvLogWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _check_file(path) -> str:
    p = os.fspath(path)
    if not os.path.exists(p):
        raise FlightLogError(f"{p}: no such file")
    if not os.path.isfile(p):
        raise FlightLogError(f"{p}: not a regular file")
    if os.path.getsize(p) == 0:
        raise FlightLogError(f"{p}: empty file")
    return p


def _check_columns(p: str, cols: list[str]) -> None:
    dup = sorted({c for c in cols if cols.count(c) > 1})
    if dup:
        raise FlightLogError(f"{p}: duplicate column(s) {', '.join(dup)}")
    missing = [c for c in CSV_COLUMNS if c not in cols]
    if missing:
        shown = ", ".join(missing[:6]) + (f" (+{len(missing) - 6} more)" if len(missing) > 6 else "")
        raise FlightLogError(f"{p}: missing column(s) {shown}")
    known = set(CSV_COLUMNS) | set(EST_POS_COLUMNS) | set(EST_DIST_COLUMNS) | set(TETHER_COLUMNS)
    unknown = [c for c in cols if c not in known]
    if unknown:
        raise FlightLogError(f"{p}: unknown column(s) {', '.join(unknown)}")
    for group in (EST_POS_COLUMNS, EST_DIST_COLUMNS, TETHER_COLUMNS):
        present = [c for c in group if c in cols]
        if present and len(present) != len(group):
            absent = [c for c in group if c not in cols]
            raise FlightLogError(f"{p}: column(s) {', '.join(present)} without {', '.join(absent)}")


def read_csv(path) -> FlightLog:
    """Read a CSV flight log (with or without the ``#`` meta line).

    Parameters
    ----------
    path : str or path-like
        A file written by :meth:`FlightLog.write_csv`, :class:`CsvLogWriter`
        or ``sim.runner.RunResult.write_csv``.

    Returns
    -------
    FlightLog
        A file that does not end with a newline was cut while being written
        (the writers end every row with one): its last row is dropped and
        ``meta["warning"]`` says so.

    Raises
    ------
    FlightLogError
        Missing or empty file, undecodable text, bad meta JSON, missing,
        unknown or duplicate columns, a row of the wrong length or a value
        that is not a number (the message gives the line number).
    """
    p = _check_file(path)
    try:
        with open(p, encoding="utf-8") as f:
            text = f.read()
    except UnicodeDecodeError as e:
        raise FlightLogError(f"{p}: not a text CSV file ({e.reason} at byte {e.start})") from None
    meta, header, rows = _split_csv(p, text.splitlines())
    warning = None
    if rows and not text.endswith("\n"):
        ln, cut = rows.pop()
        warning = (f"truncated: line {ln} was cut mid-row ({len(cut.split(','))} of {len(header)} values) "
                   f"and dropped")
    data = _parse_rows(p, header, rows)
    if warning is not None:
        meta = {**meta, "warning": warning}
    try:
        return FlightLog.from_array(header, data, meta)
    except FlightLogError as e:
        raise FlightLogError(f"{p}: {e}") from None


def _split_csv(p: str, lines: list[str]) -> tuple[dict, list[str], list[tuple[int, str]]]:
    """(meta, header, [(line number, data line)]) of a CSV log; checks the meta line and the header."""
    meta: dict = {}
    header = None
    header_line = 0
    rows: list[tuple[int, str]] = []
    for i, line in enumerate(lines, start=1):
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            if i == 1 and s[1:].strip().startswith("{"):
                meta = _meta_comment(p, s[1:].strip(), last=(len(lines) == 1))
            continue
        if header is None:
            header, header_line = [c.strip() for c in s.split(",")], i
            continue
        rows.append((i, s))
    if header is None:
        raise FlightLogError(f"{p}: no header line")
    if all(_is_float(c) for c in header):
        raise FlightLogError(f"{p}: line {header_line}: header expected, found numbers")
    _check_columns(p, header)
    return meta, header, rows


def _meta_comment(p: str, body: str, last: bool) -> dict:
    try:
        meta = json.loads(body)
    except json.JSONDecodeError as e:
        cut = " (the file ends inside it: cut before the header)" if last else ""
        raise FlightLogError(f"{p}: line 1: meta comment is not valid JSON ({e.msg}){cut}") from None
    if not isinstance(meta, dict):
        raise FlightLogError(f"{p}: line 1: meta comment is not a JSON object")
    return meta


def _parse_rows(p: str, header: list[str], rows: list[tuple[int, str]]) -> np.ndarray:
    k = len(header)
    data = np.empty((len(rows), k))
    for j, (ln, s) in enumerate(rows):
        fields = s.split(",")
        if len(fields) != k:
            raise FlightLogError(f"{p}: line {ln}: {len(fields)} values, expected {k}")
        try:
            data[j] = [float(v) for v in fields]
        except ValueError:
            bad = next(c for c, v in zip(header, fields) if not _is_float(v))
            raise FlightLogError(f"{p}: line {ln}: column {bad}: not a number") from None
    return data


def _is_float(v: str) -> bool:
    try:
        float(v)
        return True
    except ValueError:
        return False


# --- NPZ -----------------------------------------------------------------------------


def read_npz(path) -> FlightLog:
    """Read an NPZ flight log written by :meth:`FlightLog.write_npz`.

    Raises
    ------
    FlightLogError
        Missing file, not an NPZ archive, missing arrays, bad shapes or bad meta.
    """
    p = _check_file(path)
    try:
        with np.load(p, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as e:  # zipfile.BadZipFile, OSError, ValueError: all mean "not our format"
        raise FlightLogError(f"{p}: not a readable NPZ archive ({type(e).__name__}: {e})".splitlines()[0]) from None
    required = ("t", "x", "u", "ref_pos", "ref_psi", "dist")
    missing = [k for k in required if k not in arrays]
    if missing:
        raise FlightLogError(f"{p}: missing array(s) {', '.join(missing)}")
    meta: dict = {}
    if "meta" in arrays:
        try:
            meta = json.loads(str(arrays["meta"]))
        except json.JSONDecodeError as e:
            raise FlightLogError(f"{p}: meta is not valid JSON ({e.msg})") from None
        if not isinstance(meta, dict):
            raise FlightLogError(f"{p}: meta is not a JSON object")
    try:
        return FlightLog(**{k: arrays[k] for k in required}, est_pos=arrays.get("est_pos"),
                         est_dist=arrays.get("est_dist"), tether=arrays.get("tether"), meta=meta)
    except (FlightLogError, TypeError, ValueError) as e:
        raise FlightLogError(f"{p}: {e}") from None


def read_log(path) -> FlightLog:
    """Read a flight log, choosing the reader by extension: ``.csv``, ``.npz`` or ``.tlog``."""
    p = os.fspath(path)
    ext = os.path.splitext(p)[1].lower()
    if ext == ".csv":
        return read_csv(p)
    if ext == ".npz":
        return read_npz(p)
    if ext == ".tlog":
        return from_tlog(p)
    raise FlightLogError(f"{p}: unknown log extension {ext or '(none)'!r} (expected .csv, .npz or .tlog)")


# --- MAVLink telemetry log -----------------------------------------------------------

_TLOG_TYPES = ["ATTITUDE", "LOCAL_POSITION_NED", "NAMED_VALUE_FLOAT", "SERVO_OUTPUT_RAW",
               "POSITION_TARGET_LOCAL_NED", "HEARTBEAT"]
# POSITION_TARGET_TYPEMASK bits.
_MASK_X, _MASK_Y, _MASK_Z, _MASK_YAW = 1, 2, 4, 1024


def _series(rows: list) -> tuple[np.ndarray, np.ndarray]:
    """Sort (time, values...) rows by time and drop repeated times (last one wins)."""
    a = np.asarray(rows, dtype=float).reshape(len(rows), -1)
    a = a[np.argsort(a[:, 0], kind="stable")]
    keep = np.append(np.diff(a[:, 0]) > 0, True)
    a = a[keep]
    return a[:, 0], a[:, 1:]


def _resample(ts: np.ndarray, vs: np.ndarray, td: np.ndarray, hold: bool) -> np.ndarray:
    """Values of a series (ts, vs) at times td; NaN where the source has no data.

    ``hold=False`` interpolates linearly; ``hold=True`` keeps the last value
    (setpoints, actuator commands). A value is used at most ``stale`` seconds
    outside the source's samples, with stale = max(2 x median period, 0.05 s)
    (1 s for a hold).
    """
    out = np.full((td.size, vs.shape[1]), np.nan)
    if ts.size == 0:
        return out
    period = float(np.median(np.diff(ts))) if ts.size > 1 else 0.0
    stale = max(2.0 * period, 1.0 if hold else 0.05)
    idx = np.searchsorted(ts, td, side="right") - 1
    if hold:
        ok = (idx >= 0) & (td - ts[np.clip(idx, 0, None)] <= stale)
        out[ok] = vs[idx[ok]]
        return out
    for j in range(vs.shape[1]):
        out[:, j] = np.interp(td, ts, vs[:, j])
    # Beyond either end of the source, or across a gap longer than stale: no data.
    nxt = np.clip(idx + 1, 0, ts.size - 1)
    prev = np.clip(idx, 0, ts.size - 1)
    gap_prev = np.abs(td - ts[prev])
    gap_next = np.abs(ts[nxt] - td)
    near = np.minimum(gap_prev, gap_next) <= stale
    inside = (idx >= 0) & (idx < ts.size - 1) & (ts[nxt] - ts[prev] <= stale)
    bad = ~(near | inside)
    out[bad] = np.nan
    return out


def _unwrap_nan(a: np.ndarray) -> np.ndarray:
    """Continuous angle starting in (-pi, pi], NaNs kept in place."""
    out = a.copy()
    ok = np.isfinite(a)
    if ok.any():
        out[ok] = np.unwrap(np.pi - np.mod(np.pi - a[ok], 2.0 * np.pi))
    return out


def _nvf_name(raw) -> str:
    if isinstance(raw, (bytes, bytearray)):
        raw = raw.decode("ascii", "replace")
    return str(raw).rstrip("\x00").strip()


def from_tlog(path, *, sysid: int | None = None,
              servo_ranges: Sequence[tuple[float, float]] = DEFAULT_SERVO_RANGES) -> FlightLog:
    """Build a flight log from a MAVLink telemetry log (``.tlog``).

    Rows are the ATTITUDE samples (``t = time_boot_ms / 1000``); every other
    stream is resampled onto them (linear for states, last value for inputs
    and setpoints) and is NaN where it has no data.

    Parameters
    ----------
    path : str or path-like
        Telemetry log: each packet preceded by its 8-byte big-endian
        microsecond timestamp (QGroundControl / MAVProxy format).
    sysid : int, optional
        Vehicle system id; default: that of the first ATTITUDE message.
        Messages from other systems (e.g. the ground station) are ignored.
    servo_ranges : sequence of 4 (lo, hi)
        Physical value of SERVO_OUTPUT_RAW channels 1..4 at 1000 and 2000 us
        (used only for inputs without a NAMED_VALUE_FLOAT).

    Returns
    -------
    FlightLog
        Sources and conversions (MAVLink NED/FRD -> project ENU/FLU):

        * LOCAL_POSITION_NED -> x, y, z and their rates: ``x = y_ned``,
          ``y = x_ned``, ``z = -z_ned``;
        * ATTITUDE -> ``phi = roll``, ``theta = -pitch``,
          ``psi = pi/2 - yaw`` (unwrapped); Euler rates from the body rates
          ``(p, -q, -r)_FLU``;
        * NAMED_VALUE_FLOAT (see :data:`TLOG_NAMED_VALUES`) -> alpha_R,
          alpha_L, gamma_1, gamma_2 (rad) and their ``*_dot`` rates, inputs
          ``fR, fL, tauR, tauL`` and the disturbance estimate
          ``dx_est, dy_est, dz_est`` (-> ``est_dist``);
        * SERVO_OUTPUT_RAW servo1..4 -> inputs (0 or 65535 us: unused);
        * POSITION_TARGET_LOCAL_NED -> reference position and heading
          (ignored fields per ``type_mask`` are NaN).

        ``dist`` (the true disturbance) is not on the wire and is NaN. The
        position is what the vehicle reports (its estimate). ``meta`` holds
        ``source``, ``file``, ``sysid``, ``rate_hz``, ``custom_mode`` (last
        HEARTBEAT), per-type message counts and, when the file ends inside a
        record (a recording cut short), ``warning``.

    Raises
    ------
    FlightLogError
        Missing or empty file, a file pymavlink cannot parse, or no ATTITUDE
        message from the vehicle.

    Notes
    -----
    A log spanning an autopilot reboot (``time_boot_ms`` restarting) is
    sorted by ``time_boot_ms``, which mixes the two flights.
    """
    p = _check_file(path)
    streams = _read_tlog_streams(p, sysid)
    ta, a = _series(streams.att)
    n = ta.size
    qv = np.full((n, 10), np.nan)
    qd = np.full((n, 10), np.nan)
    u = np.full((n, 4), np.nan)
    est_dist = np.full((n, 3), np.nan)
    _attitude_columns(a, qv, qd)
    if streams.lpos:
        _position_columns(streams.lpos, ta, qv, qd)
    if streams.servo:
        u[:] = _servo_inputs(streams.servo, ta, servo_ranges)
    _named_value_columns(streams.nvf, ta, {"q": qv, "qd": qd, "u": u, "est_dist": est_dist})
    ref_pos, ref_psi = _reference(streams.target, ta)
    has_est = any(name in streams.nvf for name in ("dx_est", "dy_est", "dz_est"))
    return FlightLog(t=ta, x=np.hstack([qv, qd]), u=u, ref_pos=ref_pos, ref_psi=ref_psi,
                     dist=np.full((n, 3), np.nan), est_dist=est_dist if has_est else None,
                     meta=_tlog_meta(p, streams, ta))


@dataclass
class _TlogStreams:
    """The vehicle's messages of a .tlog, as (time, fields...) rows per stream."""

    sysid: int | None
    att: list = field(default_factory=list)
    lpos: list = field(default_factory=list)
    servo: list = field(default_factory=list)
    target: list = field(default_factory=list)
    nvf: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    custom_mode: int | None = None
    warning: str | None = None

    def take(self, m) -> None:
        """File one message of the vehicle under its stream."""
        kind = m.get_type()
        self.counts[kind] = self.counts.get(kind, 0) + 1
        if kind == "ATTITUDE":
            self.att.append((m.time_boot_ms * 1e-3, m.roll, m.pitch, m.yaw, m.rollspeed, m.pitchspeed,
                             m.yawspeed))
        elif kind == "LOCAL_POSITION_NED":
            self.lpos.append((m.time_boot_ms * 1e-3, m.x, m.y, m.z, m.vx, m.vy, m.vz))
        elif kind == "NAMED_VALUE_FLOAT":
            self.nvf.setdefault(_nvf_name(m.name), []).append((m.time_boot_ms * 1e-3, m.value))
        elif kind == "SERVO_OUTPUT_RAW":
            if getattr(m, "port", 0) == 0:
                self.servo.append((m.time_usec * 1e-6, m.servo1_raw, m.servo2_raw, m.servo3_raw, m.servo4_raw))
        elif kind == "POSITION_TARGET_LOCAL_NED":
            mask, nan = int(m.type_mask), math.nan
            self.target.append((m.time_boot_ms * 1e-3,
                                nan if mask & _MASK_X else m.x, nan if mask & _MASK_Y else m.y,
                                nan if mask & _MASK_Z else m.z, nan if mask & _MASK_YAW else m.yaw))
        elif kind == "HEARTBEAT":
            self.custom_mode = int(m.custom_mode)


def _read_tlog_streams(p: str, sysid: int | None) -> _TlogStreams:
    """Parse the .tlog ``p``; the vehicle is ``sysid`` or the sender of the first ATTITUDE."""
    try:
        from pymavlink import mavutil
    except ImportError as e:  # pragma: no cover - pymavlink is a project dependency
        raise FlightLogError(f"{p}: reading a .tlog needs pymavlink ({e})") from None
    try:
        conn = mavutil.mavlink_connection(p, robust_parsing=True)
    except Exception as e:
        raise FlightLogError(f"{p}: cannot open as a MAVLink log ({e})".splitlines()[0]) from None
    streams = _TlogStreams(sysid)
    pending: list = []  # messages seen before the vehicle's sysid is known
    try:
        while (m := conn.recv_match(type=_TLOG_TYPES)) is not None:
            if streams.sysid is None:
                if m.get_type() != "ATTITUDE":
                    pending.append(m)
                    continue
                streams.sysid = m.get_srcSystem()
                for old in pending:
                    if old.get_srcSystem() == streams.sysid:
                        streams.take(old)
                pending.clear()
            if m.get_srcSystem() == streams.sysid:
                streams.take(m)
    except Exception as e:
        raise FlightLogError(f"{p}: cannot parse MAVLink log ({type(e).__name__}: {e})".splitlines()[0]) from None
    finally:
        try:
            conn.close()
        except Exception:
            pass
    streams.warning = _tlog_tail(p)
    if not streams.att:
        who = "" if streams.sysid is None else f" from system {streams.sysid}"
        raise FlightLogError(f"{p}: no ATTITUDE messages{who}; not a vehicle telemetry log")
    return streams


def _tlog_tail(p: str) -> str | None:
    """A warning when the file ends inside a record (a recording cut mid-packet), else None.

    Walks the records (8-byte time stamp, then a MAVLink 1 or 2 packet whose
    length its header gives); a byte that starts no packet ends the walk
    without an opinion (robust parsing resynchronises on such files).
    """
    with open(p, "rb") as f:
        data = f.read()
    i, n = 0, len(data)
    while i < n:
        head = data[i + 8:i + 11]
        if len(head) >= 1 and head[0] not in (0xFD, 0xFE):
            return None
        if len(head) < 3:
            break
        size = 12 + head[1] + (13 if head[2] & 1 else 0) if head[0] == 0xFD else 8 + head[1]
        if i + 8 + size > n:
            break
        i += 8 + size
    if i < n:
        return f"truncated: the last {n - i} bytes are a cut record and were dropped"
    return None


def _attitude_columns(a: np.ndarray, qv: np.ndarray, qd: np.ndarray) -> None:
    """ATTITUDE (NED/FRD) -> phi = roll, theta = -pitch, psi = pi/2 - yaw (unwrapped), Euler rates."""
    roll, pitch, yaw, rs, ps, ys = a.T
    qv[:, 3], qv[:, 4], qv[:, 5] = roll, -pitch, _unwrap_nan(math.pi / 2 - yaw)
    qd[:, 3], qd[:, 4], qd[:, 5] = euler_rates(qv[:, 3], qv[:, 4], np.array([rs, -ps, -ys]))


def _position_columns(lpos: list, ta: np.ndarray, qv: np.ndarray, qd: np.ndarray) -> None:
    """LOCAL_POSITION_NED -> x = y_ned, y = x_ned, z = -z_ned (and rates), interpolated onto ``ta``."""
    tl, l = _series(lpos)
    r = _resample(tl, l, ta, hold=False)
    qv[:, 0], qv[:, 1], qv[:, 2] = r[:, 1], r[:, 0], -r[:, 2]
    qd[:, 0], qd[:, 1], qd[:, 2] = r[:, 4], r[:, 3], -r[:, 5]


def _servo_inputs(servo: list, ta: np.ndarray, servo_ranges) -> np.ndarray:
    """SERVO_OUTPUT_RAW channels 1..4 (1000..2000 us, 0 / 65535 unused) -> inputs, held onto ``ta``."""
    tsv, sv = _series(servo)
    sv = np.where((sv <= 0) | (sv >= 65535), np.nan, sv)
    r = _resample(tsv, sv, ta, hold=True)
    u = np.full((ta.size, 4), np.nan)
    for j, (lo, hi) in enumerate(servo_ranges):
        u[:, j] = lo + (r[:, j] - 1000.0) / 1000.0 * (hi - lo)
    return u


def _named_value_columns(nvf: dict, ta: np.ndarray, dest: dict) -> None:
    """NAMED_VALUE_FLOAT series of :data:`TLOG_NAMED_VALUES` into their columns (inputs held)."""
    for name, rows in nvf.items():
        if name not in TLOG_NAMED_VALUES:
            continue
        field_name, j = TLOG_NAMED_VALUES[name]
        tn, vn = _series(rows)
        dest[field_name][:, j] = _resample(tn, vn, ta, hold=(field_name == "u"))[:, 0]


def _reference(target: list, ta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """POSITION_TARGET_LOCAL_NED -> reference position (ENU) and heading, held onto ``ta``."""
    n = ta.size
    if not target:
        return np.full((n, 3), np.nan), np.full(n, np.nan)
    tt, tv = _series(target)
    tv[:, 3] = _unwrap_nan(math.pi / 2 - tv[:, 3])
    r = _resample(tt, tv, ta, hold=True)
    return np.column_stack([r[:, 1], r[:, 0], -r[:, 2]]), r[:, 3]


def _tlog_meta(p: str, streams: _TlogStreams, ta: np.ndarray) -> dict:
    rate = 1.0 / float(np.median(np.diff(ta))) if ta.size > 1 else None
    meta = {"source": "tlog", "file": os.path.basename(p), "sysid": int(streams.sysid),
            "rate_hz": None if rate is None else round(rate, 6), "custom_mode": streams.custom_mode,
            "messages": dict(sorted(streams.counts.items()))}
    if streams.warning:
        meta["warning"] = streams.warning
    return meta

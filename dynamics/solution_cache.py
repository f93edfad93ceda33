"""Set-up solutions kept on disk, bit for bit, so a new process does not solve (or import the solver) again.

Two set-up computations are the same for the same inputs and code, and cost a process more than its first
flight's seconds: the hover equilibrium (:mod:`dynamics.equilibrium`: scipy's Levenberg-Marquardt, whose
``scipy.optimize`` import alone takes about 0.5 s) and the LKFUI's steady covariance
(:func:`autopilot.estimation.lkfui.steady_covariance`: a fixed-point iteration, about 0.3 s). Each is asked
through :func:`cached_arrays` with a key of its exact inputs (``repr`` of a float is exact) and the source files
it depends on; the entry's name hashes that key with the files' contents and the versions of numpy, scipy and
pinocchio, so an edit or an upgrade solves afresh. Arrays are stored as ``.npy`` (the same bits back).

A missing, unreadable or corrupt entry is solved again and rewritten, each write atomic (a sweep's workers
may race on one entry); at most :data:`MAX_ENTRIES` are kept (the least recently used go). The directory is
``$TILTROTOR_SOLUTION_CACHE`` or ``~/.cache/tiltrotor-sitl/solutions``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import tempfile
import time
from importlib import metadata
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
MAX_ENTRIES = 512          # entries kept; beyond, the least recently used half goes (a sweep's draws each add one)
PRUNE_EVERY = 64           # a process looks at the directory's size at its first write and every 64th after
_LIBRARIES = ("numpy", "scipy", "pin")
_source_digests: dict[tuple[str, ...], str] = {}


def cache_directory() -> Path:
    return Path(os.environ.get("TILTROTOR_SOLUTION_CACHE") or Path.home() / ".cache" / "tiltrotor-sitl" / "solutions")


def _sources_digest(sources: tuple[str, ...]) -> str:
    """Hash of the contents of ``sources`` (paths relative to the project root, ``dir/*.py`` globs) and the
    libraries' versions; once per process and source list."""
    digest = _source_digests.get(sources)
    if digest is None:
        h = hashlib.sha256()
        for name in _LIBRARIES:
            try:
                h.update(f"{name}={metadata.version(name)};".encode())
            except metadata.PackageNotFoundError:
                h.update(f"{name}=?;".encode())
        for pattern in sources:
            for path in sorted(ROOT.glob(pattern)):
                h.update(f"{path.relative_to(ROOT)}:".encode())
                h.update(path.read_bytes())
        digest = _source_digests[sources] = h.hexdigest()
    return digest


def exact_key(params) -> str:
    """A dataclass's compared fields as text that tells any two values apart (``repr`` of a float is exact)."""
    fields = tuple((f.name, getattr(params, f.name)) for f in dataclasses.fields(params) if f.compare)
    return f"{type(params).__qualname__}{fields!r}"


def entry_path(kind: str, key: str, sources: Iterable[str]) -> Path:
    """The file of one solution: ``kind`` names the computation, ``key`` its exact inputs."""
    h = hashlib.sha256(f"{kind}\n{key}\n{_sources_digest(tuple(sources))}".encode()).hexdigest()[:24]
    return cache_directory() / f"{kind}-{h}.npy"


def cached_arrays(kind: str, key: str, sources: Iterable[str], solve: Callable[[], np.ndarray],
                  valid: Callable[[np.ndarray], bool] | None = None) -> np.ndarray:
    """``solve()`` (a float array), or the bits it returned for the same ``kind``, ``key`` and sources before.

    ``valid(entry)`` checks an entry read back (e.g. that it still solves the equations); ``solve`` may raise,
    nothing is stored then. An entry that cannot be read or is not valid is solved and written again; one that
    cannot be written (a read-only home) leaves the solution uncached.
    """
    path = entry_path(kind, key, sources)
    try:
        with open(path, "rb") as f:
            entry = np.load(f, allow_pickle=False)
        if entry.dtype == np.float64 and (valid is None or valid(entry)):
            _touch(path)
            return entry
    except (OSError, ValueError, EOFError):
        pass
    value = np.asarray(solve(), dtype=float)
    _store(path, value)
    return value


def _touch(path: Path) -> None:
    """Mark an entry used: the pruning keeps the most recently used."""
    try:
        os.utime(path)
    except OSError:
        pass


def _store(path: Path, value: np.ndarray) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-")
        with os.fdopen(fd, "wb") as f:
            np.save(f, value, allow_pickle=False)
        os.replace(tmp, path)
        _writes[0] += 1
        if (_writes[0] - 1) % PRUNE_EVERY == 0:
            _prune(path.parent)
    except OSError:
        pass


_writes = [0]          # entries this process wrote


def _prune(directory: Path) -> None:
    """Keep the :data:`MAX_ENTRIES` most recently used entries: beyond, delete the least recently used half
    (and a killed writer's temporary files older than an hour)."""
    with os.scandir(directory) as it:
        names = [e.name for e in it]
    if len(names) <= MAX_ENTRIES:
        return
    entries = []
    for name in names:
        p = directory / name
        try:
            mtime = p.stat().st_mtime_ns
            if name.startswith(".tmp-") and mtime < time.time_ns() - 3600 * 10**9:
                p.unlink()
            elif name.endswith(".npy"):
                entries.append((mtime, p))
        except OSError:
            pass                         # gone meanwhile: another process pruned it
    entries.sort()
    for _, p in entries[:len(entries) - MAX_ENTRIES // 2]:
        try:
            p.unlink()
        except OSError:
            pass

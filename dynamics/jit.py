"""The compiler of the per-step kernels: numba's ``njit`` with an on-disk cache that cannot go stale.

Numba keys a cached function by its own source file only: a kernel that calls a kernel of another
file keeps the old callee's machine code after that file changes. So every kernel here is cached
under a directory named after the state (size, modification time) of all the files that define
kernels, :data:`KERNEL_FILES`, and numba's version: change any of them and everything recompiles
once (about 20 s), never a mix. The directory is ``$TILTROTOR_JIT_CACHE`` or
``~/.cache/tiltrotor-sitl/numba``, so an installed wheel caches too.

Kernels are compiled with IEEE semantics (no ``fastmath``), on the first call, never at import.

A hot call site may skip numba's per-call type dispatch with :func:`entry_on_first_call`: its first call
binds the site's name to the compiled overload itself.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

import numba
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
#: Every file whose functions are compiled with :func:`kernel` (relative to the project root).
KERNEL_FILES = ("dynamics/kinematics.py", "dynamics/linalg.py", "dynamics/compiled.py", "autopilot/control/cascade.py",
                "autopilot/estimation/filter_kernels.py", "mavlink_contract/wire_values.py",
                "autopilot/control/reference.py", "sim/bounds.py")


def cache_dir() -> Path:
    """Where the compiled kernels of this source state live."""
    h = hashlib.sha256(numba.__version__.encode())
    for rel in KERNEL_FILES:
        path = ROOT / rel
        st = path.stat() if path.exists() else None
        h.update(f"{rel}:{st.st_size if st else -1}:{st.st_mtime_ns if st else -1};".encode())
    base = Path(os.environ.get("TILTROTOR_JIT_CACHE") or Path.home() / ".cache" / "tiltrotor-sitl" / "numba")
    return base / h.hexdigest()[:16]


KEEP_CACHES = 8       # source states whose compiled kernels are kept (the others are deleted)
_COMPILED = "compiled"  # the file scripts/compile_kernels.py leaves in a cache once it has flown every kernel


def mark_compiled() -> None:
    """Note in this source state's cache that every kernel is compiled (``scripts/compile_kernels.py``)."""
    path = cache_dir()
    path.mkdir(parents=True, exist_ok=True)
    (path / _COMPILED).touch()


def is_compiled() -> bool:
    """Whether ``scripts/compile_kernels.py`` has compiled this source state's kernels."""
    return (cache_dir() / _COMPILED).exists()


def _use_cache(path: Path) -> None:
    """Point numba at ``path``; when it is new, drop all but the :data:`KEEP_CACHES` most recently used siblings.

    Using a cache marks it (its mtime), so a checkout in use keeps its kernels however many other
    checkouts (each a source state: the key holds the files' mtimes) compile beside it.
    """
    if path.is_dir():
        try:
            os.utime(path)
        except OSError:
            pass
    else:
        try:
            path.mkdir(parents=True, exist_ok=True)
            others = sorted((p for p in path.parent.iterdir() if p.is_dir() and p != path),
                            key=lambda p: p.stat().st_mtime, reverse=True)
            for old in others[KEEP_CACHES - 1:]:
                shutil.rmtree(old, ignore_errors=True)
        except OSError:
            pass          # an unwritable home: numba then compiles without caching
    numba.config.CACHE_DIR = str(path)


_use_cache(cache_dir())


_FLOAT64 = np.dtype(np.float64)


def float_array(a, _ndarray=np.ndarray, _float64=_FLOAT64):
    """``a`` as a float64 numpy array, as the kernels take it (``a`` itself when it already is one).

    Compared with a dtype instance, not the type ``np.float64``, which ``==`` would convert to one on every call
    (a kernel's result carries an equal dtype that is not numpy's own object, so ``is`` would not do).
    """
    return a if type(a) is _ndarray and a.dtype == _float64 else np.asarray(a, dtype=float)


#: Set (to anything but "" or "0") to check every call of an :func:`entry_on_first_call` site against its first
#: call's argument types; the test suite sets it.
CHECK_ENTRY_TYPES_ENV = "TILTROTOR_CHECK_ENTRY_TYPES"


def entry_on_first_call(kernel, namespace: dict, name: str):
    """A stand-in for the kernel ``kernel`` at one call site, bound as ``namespace[name]`` (the module's globals).

    Its first call goes through numba's dispatcher, which compiles or loads the overload for the arguments'
    types, and then rebinds ``namespace[name]`` to that overload's compiled entry point. Later calls skip the
    dispatcher's type resolution: about 0.5 us a call in a flight, 5 us of a control period's 10 kernel calls.

    The entry point converts its arguments as the overload's types say and does not check an array's number of
    dimensions or layout. So a site may use this only when every call passes the types of its first call:
    arrays the caller builds, or has converted, itself. With the environment variable
    :data:`CHECK_ENTRY_TYPES_ENV` set, every call is checked against the first call's types instead (TypeError
    on a change). Without numba's compiler (``NUMBA_DISABLE_JIT``), or where the first call ran an overload
    compiled for other types (numba converts, e.g., an int for a float), ``namespace[name]`` becomes ``kernel``.
    """
    def first_call(*args):
        result = kernel(*args)
        compiled = getattr(kernel, "overloads", {}).get(tuple(kernel.typeof_pyval(a) for a in args)) \
            if hasattr(kernel, "typeof_pyval") else None
        if compiled is None:               # no compiler, or numba converted the arguments to another overload's
            namespace[name] = kernel
            return result
        entry = compiled.entry_point
        namespace[name] = _type_checked(entry, args, name) if _checking_entry_types() else entry
        return result

    first_call.__name__ = first_call.__qualname__ = name
    first_call.__doc__ = kernel.__doc__
    return first_call


def _checking_entry_types() -> bool:
    return os.environ.get(CHECK_ENTRY_TYPES_ENV, "") not in ("", "0")


def _type_checked(entry, first_args: tuple, name: str):
    """``entry`` behind a check that each call's arguments are of the kinds of ``first_args`` (:func:`_value_kind`)."""
    want = tuple(map(_value_kind, first_args))

    def checked(*args):
        got = tuple(map(_value_kind, args))
        if got != want:
            changed = [f"argument {i}: {a} instead of {b}" for i, (a, b) in enumerate(zip(got, want)) if a != b]
            raise TypeError(f"{name}: the call's arguments differ from its first call's "
                            f"({'; '.join(changed) or f'{len(got)} arguments instead of {len(want)}'})")
        return entry(*args)

    return checked


def _value_kind(a):
    """What an overload's entry point reads of an argument: an array's dtype, dimensions and layout (read-only or
    not, the same code), a scalar's kind."""
    if isinstance(a, np.ndarray):
        f = a.flags
        return a.dtype.str, a.ndim, "C" if f.c_contiguous else ("F" if f.f_contiguous else "A")
    if isinstance(a, (bool, np.bool_)):
        return "bool"
    if isinstance(a, (int, np.integer)):
        return "int"
    if isinstance(a, (float, np.floating)):
        return "float"
    return type(a)


def kernel(fn=None, **options):
    """Compile ``fn`` with numba (nopython, cached under :func:`cache_dir`); ``options`` go to ``numba.njit``
    (e.g. ``inline="always"``). Use as ``@kernel`` or ``@kernel(inline="always")``."""
    if fn is None:
        return lambda f: numba.njit(cache=True, **options)(f)
    return numba.njit(cache=True, **options)(fn)

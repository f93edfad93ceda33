"""The on-disk kernel cache (dynamics/jit.py): which compiled source states are kept."""

import os
import time

import numba

from dynamics import jit


def _checkouts(base):
    """The cache of the checkout in use, made first (oldest), and KEEP_CACHES others made after it."""
    old = time.time() - 1000
    used = base / "used"
    used.mkdir(parents=True)
    os.utime(used, (old, old))
    for i in range(jit.KEEP_CACHES):
        d = base / f"other{i}"
        d.mkdir()
        os.utime(d, (old + 10 + i, old + 10 + i))
    return used


def test_the_cache_in_use_outlives_other_checkouts(tmp_path):
    """Each fresh clone is a new source state (its files' mtimes are in the key); before the caches were kept by
    use, KEEP_CACHES clones evicted the compiled kernels of the checkout in use, whose next `tiltrotor demo` then
    compiled on the SITL's first step, longer than the autopilot waits for a silent SITL (2 s)."""
    saved = numba.config.CACHE_DIR
    try:
        used = _checkouts(tmp_path / "a")
        jit._use_cache(used)                          # the checkout in use runs a process
        jit._use_cache(tmp_path / "a" / "new")        # then another source state compiles
        kept = {p.name for p in (tmp_path / "a").iterdir()}
        assert "used" in kept and len(kept) == jit.KEEP_CACHES
        assert not {"other0", "other1"} & kept       # the least recently used go
        unused = _checkouts(tmp_path / "b")     # the same without the use: the oldest goes
        jit._use_cache(tmp_path / "b" / "new")
        assert not unused.is_dir()
    finally:
        numba.config.CACHE_DIR = saved


def test_a_source_state_is_compiled_once_its_kernels_have_been_flown(tmp_path, monkeypatch):
    """scripts/compile_kernels.py's mark: absent in a new cache (tests/conftest.py then compiles before the
    workers start), present after mark_compiled, in that source state's directory only."""
    monkeypatch.setenv("TILTROTOR_JIT_CACHE", str(tmp_path))
    assert not jit.is_compiled()
    jit.mark_compiled()
    assert jit.is_compiled() and (jit.cache_dir() / "compiled").is_file() and jit.cache_dir().parent == tmp_path

"""The set-up solutions kept on disk (dynamics/solution_cache.py): the same bits as solving, solved again when
anything they depend on changes or the entry is damaged, and a new process that finds them imports no solver."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dynamics import solution_cache as sc

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("TILTROTOR_SOLUTION_CACHE", str(tmp_path))
    return tmp_path


def test_an_entry_gives_back_the_solved_bits_and_solves_once(cache):
    calls = []
    value = np.array([0.1, 1 / 3, -2.5e-300, np.nextafter(1.0, 2.0)])

    def solve():
        calls.append(1)
        return value

    first = sc.cached_arrays("probe", "a", ("dynamics/solution_cache.py",), solve)
    again = sc.cached_arrays("probe", "a", ("dynamics/solution_cache.py",), solve)
    assert calls == [1]
    assert first.tobytes() == again.tobytes() == value.tobytes()
    other = sc.cached_arrays("probe", "b", ("dynamics/solution_cache.py",), lambda: value + 1)
    assert other.tobytes() == (value + 1).tobytes()
    assert len(list(cache.glob("probe-*.npy"))) == 2


def test_a_damaged_entry_is_solved_again_and_rewritten(cache):
    path = sc.entry_path("probe", "k", ("dynamics/*.py",))
    sc.cached_arrays("probe", "k", ("dynamics/*.py",), lambda: np.arange(3.0))
    for damage in (b"", b"\x93NUMPY garbage", path.read_bytes()[:-5]):
        path.write_bytes(damage)
        assert sc.cached_arrays("probe", "k", ("dynamics/*.py",), lambda: np.arange(3.0)).tolist() == [0.0, 1.0, 2.0]
        assert np.load(path).tolist() == [0.0, 1.0, 2.0]


def test_a_failed_solve_stores_nothing(cache):
    def solve():
        raise RuntimeError("no solution")

    with pytest.raises(RuntimeError, match="no solution"):
        sc.cached_arrays("probe", "x", ("dynamics/*.py",), solve)
    assert not list(cache.glob("probe-*"))


def test_the_entry_follows_the_sources_contents(cache, monkeypatch, tmp_path):
    root = tmp_path / "root"
    (root / "pkg").mkdir(parents=True)
    (root / "pkg" / "a.py").write_text("x = 1\n")
    monkeypatch.setattr(sc, "ROOT", root)
    monkeypatch.setattr(sc, "_source_digests", {})
    before = sc.entry_path("probe", "k", ("pkg/*.py",))
    (root / "pkg" / "a.py").write_text("x = 2\n")
    monkeypatch.setattr(sc, "_source_digests", {})
    assert sc.entry_path("probe", "k", ("pkg/*.py",)) != before


def test_the_oldest_entries_go_beyond_the_limit(cache, monkeypatch):
    monkeypatch.setattr(sc, "MAX_ENTRIES", 6)
    monkeypatch.setattr(sc, "PRUNE_EVERY", 1)
    src = ("dynamics/solution_cache.py",)
    for k in range(6):
        sc.cached_arrays("probe", str(k), src, lambda: np.zeros(1))
        os.utime(sc.entry_path("probe", str(k), src), ns=(k * 10**9, k * 10**9))
    sc.cached_arrays("probe", "0", src, lambda: np.ones(1))      # read: the oldest becomes the most recently used
    sc.cached_arrays("probe", "last", src, lambda: np.zeros(1))
    kept = set(cache.glob("probe-*.npy"))
    assert len(kept) == 3            # 7 entries > 6: the 4 least recently used went, half the limit stays
    assert kept == {sc.entry_path("probe", k, src) for k in ("0", "5", "last")}


def test_an_entry_that_fails_its_check_is_solved_again(cache):
    sc.cached_arrays("probe", "v", ("dynamics/*.py",), lambda: np.ones(2))
    got = sc.cached_arrays("probe", "v", ("dynamics/*.py",), lambda: np.full(2, 2.0), valid=lambda z: z[0] == 2.0)
    assert got.tolist() == [2.0, 2.0]
    assert np.load(sc.entry_path("probe", "v", ("dynamics/*.py",))).tolist() == [2.0, 2.0]


def test_a_stale_equilibrium_is_not_flown(cache):
    """An entry that no longer solves the model's equations (as after an edit the key missed) is solved again."""
    from dynamics import equilibrium
    from dynamics.model import TiltrotorModel
    from dynamics.params import load_vehicle

    model = TiltrotorModel(load_vehicle())
    right = equilibrium.hover_equilibrium(model, psi=0.2)
    [path] = cache.glob("hover-*.npy")
    z = np.load(path)
    z[4] += 1e-3                                    # gamma_1 off by a milliradian
    np.save(path, z)
    equilibrium._SOLVED.clear()
    again = equilibrium.hover_equilibrium(model, psi=0.2)
    assert again.q.tobytes() == right.q.tobytes() and np.load(path).tobytes() != z.tobytes()


def test_the_key_tells_one_last_bit_apart():
    from dynamics.params import load_vehicle
    import dataclasses

    p = load_vehicle()
    q = dataclasses.replace(p, l=np.nextafter(p.l, 1.0))
    assert sc.exact_key(p) != sc.exact_key(q) and sc.exact_key(p) == sc.exact_key(load_vehicle())


_PROBE = """
import json, sys
from dynamics.equilibrium import hover_equilibrium
from dynamics.model import TiltrotorModel
from dynamics.params import load_vehicle
from autopilot.estimation.lkfui import load_estimator, steady_covariance
eq = hover_equilibrium(TiltrotorModel(load_vehicle()), psi=0.3)
P = steady_covariance(load_estimator())
print(json.dumps({"q": [v.hex() for v in eq.q.tolist()], "u": [v.hex() for v in eq.u.tolist()],
                  "residual": eq.residual.hex(), "P": [v.hex() for v in P.ravel().tolist()],
                  "scipy.optimize": "scipy.optimize" in sys.modules}))
"""


def test_a_new_process_reads_the_solutions_bit_for_bit_without_the_solver(tmp_path):
    env = {**os.environ, "TILTROTOR_SOLUTION_CACHE": str(tmp_path)}

    def probe() -> dict:
        out = subprocess.run([sys.executable, "-c", _PROBE], cwd=ROOT, env=env, capture_output=True, text=True,
                             timeout=120)
        assert out.returncode == 0, out.stderr
        return json.loads(out.stdout.splitlines()[-1])

    solved = probe()
    entries = {p: p.stat().st_ino for p in tmp_path.glob("*.npy")}
    read = probe()
    assert solved.pop("scipy.optimize") and not read.pop("scipy.optimize")
    assert solved == read
    assert len(entries) == 2 and entries == {p: p.stat().st_ino for p in tmp_path.glob("*.npy")}  # none rewritten
    from dynamics.equilibrium import _solve_hover
    from dynamics.model import TiltrotorModel
    from dynamics.params import load_vehicle
    from autopilot.estimation.lkfui import _iterate_steady, load_estimator

    eq = _solve_hover(TiltrotorModel(load_vehicle()), 0.3, (0.0, 0.0, 0.0), False)
    assert read["q"] == [v.hex() for v in eq.q.tolist()] and read["u"] == [v.hex() for v in eq.u.tolist()]
    prm = load_estimator()
    assert read["P"] == [v.hex() for v in _iterate_steady(prm, prm.filter).ravel().tolist()]

"""Campaigns: the file's schema and errors, the designs, the local pool and a Dask cluster on 127.0.0.1.

The cluster is a real one: ``dask scheduler`` and two ``dask worker`` processes (one
thread each) on 127.0.0.1, started once for the module and stopped (process group
killed) at its end. Workers die for real: the plug-in law of tests/campaign_laws.py
SIGKILLs its own process.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from campaign import DaskEngine, LocalPool, design_points, flights, load_campaign, read_table, run_campaign, validate
from campaign.report import write_report
from campaign.table import same_value
from dynamics.config import ParamError
from tiltrotor.cli import main as cli

ROOT = Path(__file__).resolve().parent.parent
LAWS = Path(__file__).resolve().parent / "campaign_laws.py"
KICK = """name: kick
description: hover with a 0.5 N push on x from 0.2 s to 0.7 s (short, for the campaign tests)
duration: 1.2
controller: nlls
load: hanging
swing_after: 0.0
reference: {type: hold, psi: 0.0}
disturbances:
  - {axis: x, start: 0.2, end: 0.7, force: 0.5}
"""
VOLATILE = ("wall_s",)          # the only cells allowed to differ between engines and runs


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("campaign-files")
    kick = write(d / "kick.yaml", KICK)
    small = write(d / "small.yaml", f"""name: small
scenario: {kick}
controller: [nlls, nlpt]
set: {{sitl.uncertainty: 0.3}}
factors:
  vehicle.l: [0.5, 1.0]
  disturbance.scale: [0.0, 2.0]
seeds: 2
""")
    return {"dir": d, "kick": kick, "small": small}


def table_rows(directory: Path) -> list[dict]:
    return read_table(directory)[1]


def assert_same_table(a: Path, b: Path) -> None:
    cols_a, rows_a = read_table(a)
    cols_b, rows_b = read_table(b)
    assert cols_a == cols_b
    assert len(rows_a) == len(rows_b)
    for ra, rb in zip(rows_a, rows_b):
        for c in cols_a:
            if c not in VOLATILE:
                assert same_value(ra[c], rb[c]), (ra["flight"], c, ra[c], rb[c])


@pytest.fixture(scope="module")
def local_small(files, tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "small"
    with LocalPool(2) as pool:
        res = run_campaign(load_campaign(files["small"]), out, pool)
    return out, res


# ---------------------------------------------------------------------------- the file

@pytest.mark.parametrize("body, key, problem", [
    ("scenario: hover\nfactor: {}\n", "factor", "unknown key"),
    ("controller: nlls\n", "scenario", "exactly one of scenario, mission"),
    ("scenario: hover\nfactors: {vehicle.nope: [1, 2]}\n", "factors.vehicle.nope", "no such key"),
    ("scenario: hover\nfactors: {vehicle.l: {uniform: [0.2, 1.0]}}\n", "factors.vehicle.l", "a grid needs values"),
    ("scenario: hover\ndesign: lhs\nfactors: {vehicle.l: {uniform: [0.2, 1.0]}}\n", "points", "missing key"),
    ("scenario: hover\nfactors: {vehicle.l: {range: [1.0, 0.2], steps: 3}}\n", "factors.vehicle.l.range", "lo < hi"),
    ("scenario: hover\nestimator: ekf\n", "estimator", "not one of truth, lkfui, kf"),
    ("scenario: hover\nseeds: 0\n", "seeds", "integer >= 1"),
    ("scenario: nowhere\n", "scenario", "unknown scenario"),
    ("scenario: hover\nset: {gps.nope: 1}\n", "set", "nope"),
    ("scenario: hover\nfactors: {disturbance.w: [1, 2]}\n", "factors.disturbance.w", "unknown disturbance factor"),
])
def test_bad_campaign_file_is_a_one_line_param_error(tmp_path, body, key, problem):
    path = write(tmp_path / "bad.yaml", body)
    with pytest.raises(ParamError) as err:
        load_campaign(path)
    assert err.value.source == str(path) and err.value.key == key
    assert problem in err.value.problem and "\n" not in str(err.value)


def test_every_point_is_validated_before_anything_flies(tmp_path):
    path = write(tmp_path / "c.yaml", "scenario: hover\nfactors: {vehicle.l: [0.5, -1.0], gps.latency_s: [0, 0.1]}\n")
    c = load_campaign(path)
    with pytest.raises(ParamError) as err:
        validate(c, flights(c))
    assert err.value.key == "point 2 (vehicle.l=-1.0, gps.latency_s=0)"          # grid: first factor slowest
    assert "l" in err.value.problem and "positive" in err.value.problem
    assert cli(["campaign", "run", str(path), "--out", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()                                          # nothing was written


def test_shipped_campaigns_load_and_validate():
    expect = {"montecarlo-nlls": 100, "cable-length": 8 * 2, "dgps-latency": 9 * 2 * 3}
    for name, n in expect.items():
        c = load_campaign(name)
        specs = flights(c)
        validate(c, specs)
        assert len(specs) == n
    mc = load_campaign("montecarlo-nlls")
    assert mc.controllers == ("nlls",) and mc.fixed == ("sitl.uncertainty=0.3",) and mc.seeds == tuple(range(100))
    assert [v for _, v in flights(load_campaign("cable-length"))[-1].values] == [2.0]
    lat = sorted({dict(s.values)["gps.latency_s"] for s in flights(load_campaign("dgps-latency"))})
    assert lat == [0.0, 0.025, 0.05, 0.075, 0.1, 0.125, 0.15, 0.175, 0.2]


# ---------------------------------------------------------------------------- designs

def test_grid_lhs_random_points(tmp_path):
    grid = load_campaign(write(tmp_path / "g.yaml", "scenario: hover\ncontroller: [nlls, nlpt]\nseeds: [4, 9]\n"
                               "factors: {vehicle.l: {range: [0.5, 1.5], steps: 3}, gps.latency_s: [0, 0.1]}\n"))
    pts = design_points(grid)
    assert pts == [{"vehicle.l": a, "gps.latency_s": b} for a in (0.5, 1.0, 1.5) for b in (0, 0.1)]
    specs = flights(grid)
    assert len(specs) == 6 * 2 * 2
    assert [(s.point, s.controller, s.seed) for s in specs[:4]] == [(0, "nlls", 4), (0, "nlls", 9),
                                                                    (0, "nlpt", 4), (0, "nlpt", 9)]
    assert specs[5].overrides == ["vehicle.l=0.5", "gps.latency_s=0.1"]
    n = 20
    body = (f"scenario: hover\ndesign: DESIGN\npoints: {n}\ndesign_seed: 7\n"
            "factors: {vehicle.l: {uniform: [0.25, 2.0]}, vehicle.m4: {loguniform: [0.01, 0.2]}, "
            "gps.latency_s: [0, 0.05, 0.1, 0.2]}\n")
    lhs = design_points(load_campaign(write(tmp_path / "l.yaml", body.replace("DESIGN", "lhs"))))
    l_vals = np.array([p["vehicle.l"] for p in lhs])
    m_vals = np.array([p["vehicle.m4"] for p in lhs])
    # one point in each of the n equal strata of every factor (uniform, log-uniform, four levels of five points)
    assert sorted(np.floor((l_vals - 0.25) / 1.75 * n).astype(int)) == list(range(n))
    assert sorted(np.floor(np.log(m_vals / 0.01) / np.log(20.0) * n).astype(int)) == list(range(n))
    assert sorted(p["gps.latency_s"] for p in lhs) == sorted([0, 0.05, 0.1, 0.2] * 5)
    assert lhs == design_points(load_campaign(tmp_path / "l.yaml"))                 # the design seed fixes it
    rnd = design_points(load_campaign(write(tmp_path / "r.yaml", body.replace("DESIGN", "random"))))
    r_vals = np.array([p["vehicle.l"] for p in rnd])
    assert len(rnd) == n and np.all((r_vals >= 0.25) & (r_vals <= 2.0)) and not np.allclose(r_vals, l_vals)


# ---------------------------------------------------------------------------- local pool, table, report

def test_local_table_has_a_row_per_flight_with_every_column(local_small, files):
    out, res = local_small
    assert (res.flights, res.ran, res.skipped, res.failed) == (16, 16, 0, 0)
    cols, rows = read_table(out)
    assert cols[:9] == ["campaign", "flight", "point", "scenario", "controller", "estimator", "seed", "vehicle.l",
                        "disturbance.scale"]
    for c in ("mse.x", "mse.psi", "iavu.fR", "iavu.tauL", "max_swing.g1", "max_swing.g2", "saturation_s", "stable",
              "status", "reason", "t_end", "attempts", "wall_s", "code_version"):
        assert c in cols
    assert [r["flight"] for r in rows] == list(range(16))
    assert all(r["campaign"] == "small" and r["status"] == "completed" and r["attempts"] == 1 for r in rows)
    assert all(r["t_end"] == pytest.approx(1.2) for r in rows)
    assert rows[0]["code_version"].startswith("0.1.0")
    # the factors act: a 1 N push (scale 2) swings the load more than none, at every law, length and seed
    by = {(r["controller"], r["vehicle.l"], r["seed"], r["disturbance.scale"]): r for r in rows}
    for (law, l, seed, s), r in by.items():
        if s == 0.0:
            assert by[(law, l, seed, 2.0)]["mse.x"] > 3 * r["mse.x"]


def test_report_html_png_and_worst_runs_reproduce_alone(local_small, tmp_path, capsys):
    out, _ = local_small
    page, bad = write_report(out, tmp_path / "report.html", n_worst=3)
    text = page.read_text()
    assert text.count("<img alt=") == 4                           # histograms, 2 factors, stability map
    assert "Worst runs" in text and text.count("<code>tiltrotor sim ") == 3
    png, _ = write_report(out, tmp_path / "report.png", map_dims=("vehicle.l", "controller"))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    rows = {r["flight"]: r for r in table_rows(out)}
    worst_mse = max(r["mse.x"] + r["mse.y"] + r["mse.z"] for r in rows.values())
    assert bad[0]["mse.xyz"] == worst_mse
    # the command of the worst run flies that flight alone: the same metrics, bit for bit
    cmd = bad[0]["command"].split()
    assert cmd[:2] == ["tiltrotor", "sim"] and "--seed" in cmd and "sitl.uncertainty=0.3" in cmd
    capsys.readouterr()
    assert cli([*cmd[1:], "--json"]) == 0
    alone = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    row = rows[bad[0]["flight"]]
    for k in ("x", "y", "z", "psi"):
        assert alone["mse"][k] == row[f"mse.{k}"]
    assert alone["max_swing"]["g2"] == row["max_swing.g2"] and alone["iavu"]["fR"] == row["iavu.fR"]


# ---------------------------------------------------------------------------- resume

def _popen(args, **kw):
    return subprocess.Popen([sys.executable, "-m", "tiltrotor.cli", *args], cwd=ROOT, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, **kw)


def _kill_group(proc) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait(timeout=20)


def test_killed_run_resumed_gives_the_uninterrupted_table(local_small, files, tmp_path, capsys):
    out = tmp_path / "resumed"
    proc = _popen(["campaign", "run", str(files["small"]), "--workers", "1", "--out", str(out), "--json"])
    journal = out / "flights.jsonl"
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if journal.exists() and len(journal.read_text().splitlines()) >= 4:
                break
            time.sleep(0.05)
        else:
            pytest.fail("the campaign wrote no rows in 60 s")
    finally:
        _kill_group(proc)                              # the runner and its worker, mid-run
    done = len([ln for ln in journal.read_text().splitlines() if ln.strip()])
    assert 4 <= done < 16
    assert cli(["campaign", "run", str(files["small"]), "--out", str(out)]) == 2    # not without --resume
    capsys.readouterr()
    assert cli(["campaign", "run", str(files["small"]), "--workers", "2", "--out", str(out), "--resume",
                "--json"]) == 0
    info = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert info["skipped"] >= 4 and info["skipped"] + info["ran"] == 16
    assert_same_table(out, local_small[0])
    changed = write(tmp_path / "small.yaml", files["small"].read_text().replace("seeds: 2", "seeds: 3"))
    with pytest.raises(ParamError, match="another plan"):
        run_campaign(load_campaign(changed), out, LocalPool(1), resume=True)


# ---------------------------------------------------------------------------- worker deaths

def _fragile_campaign(directory: Path, kick: Path) -> Path:
    return write(directory / "fragile.yaml", f"""name: fragile
scenario: {kick}
duration: 0.5
controller: {LAWS}:Fragile
factors:
  vehicle.m4: [0.05, 0.35]
seeds: 3
""")


def _check_fragile_table(out: Path, death: str) -> None:
    rows = table_rows(out)
    assert len(rows) == 6
    dead = [r for r in rows if r["vehicle.m4"] == 0.35]
    alive = [r for r in rows if r["vehicle.m4"] == 0.05]
    for r in dead:                                                        # died on both attempts: recorded failed
        assert (r["status"], r["stable"], r["attempts"]) == ("failed", False, 2)
        assert r["reason"].startswith("worker died on every attempt (attempt 1: ")
        assert "attempt 2: " in r["reason"] and r["reason"].count(death) == 2
        assert r["mse.x"] is None
    assert all(r["status"] == "completed" and r["t_end"] == pytest.approx(0.5) for r in alive)
    assert sorted(r["attempts"] for r in alive) == [1, 1, 2]              # the token killed one flight once


def test_local_pool_worker_killed_retried_once_then_failed(files, tmp_path, monkeypatch):
    token = write(tmp_path / "token", "")
    monkeypatch.setenv("TILTROTOR_TEST_KILL_TOKEN", str(token))
    out = tmp_path / "out"
    with LocalPool(2) as pool:
        run_campaign(load_campaign(_fragile_campaign(tmp_path, files["kick"])), out, pool)
    _check_fragile_table(out, "worker process killed by SIGKILL")
    assert not token.exists()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A Dask scheduler and two single-thread workers on 127.0.0.1 (their process groups killed at the end)."""
    import distributed

    d = tmp_path_factory.mktemp("dask")
    sfile = d / "scheduler.json"
    env = {**os.environ, "TILTROTOR_TEST_KILL_TOKEN": str(d / "token")}
    dask = [sys.executable, "-m", "dask"]
    log = open(d / "cluster.log", "w")
    procs = [subprocess.Popen([*dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(sfile)], env=env, stdout=log, stderr=subprocess.STDOUT,
                              start_new_session=True)]
    try:
        deadline = time.monotonic() + 60
        while not sfile.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert sfile.exists(), (d / "cluster.log").read_text()
        for _ in range(2):
            procs.append(subprocess.Popen([*dask, "worker", "--scheduler-file", str(sfile), "--nthreads", "1",
                                           "--nworkers", "1", "--host", "127.0.0.1", "--no-dashboard",
                                           "--death-timeout", "60"], env=env, stdout=log, stderr=subprocess.STDOUT,
                                          start_new_session=True))
        with distributed.Client(scheduler_file=str(sfile), timeout=30) as client:
            client.wait_for_workers(2, timeout=90)
        yield {"file": str(sfile), "address": json.loads(sfile.read_text())["address"], "token": d / "token"}
    finally:
        for p in reversed(procs):
            try:
                os.killpg(p.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        for p in reversed(procs):
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)
        log.close()


def test_dask_cluster_table_equals_local_pool_row_for_row(cluster, local_small, files, tmp_path, capsys):
    assert cluster["address"].startswith("tcp://127.0.0.1:")
    out = tmp_path / "dask"
    assert cli(["campaign", "run", str(files["small"]), "--engine", "dask", "--address", cluster["address"],
                "--out", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert info["ran"] == 16 and info["engine"].startswith("Dask at tcp://127.0.0.1:") and "2 worker threads" in \
        info["engine"]
    assert_same_table(out, local_small[0])


def test_dask_worker_killed_retried_once_then_failed(cluster, files, tmp_path):
    write(cluster["token"], "")
    out = tmp_path / "out"
    with DaskEngine(cluster["file"]) as engine:
        run_campaign(load_campaign(_fragile_campaign(tmp_path, files["kick"])), out, engine)
        deadline = time.monotonic() + 60                                   # the nannies restart the dead workers
        while len(engine.client.nthreads()) < 2 and time.monotonic() < deadline:
            time.sleep(0.2)
        assert len(engine.client.nthreads()) == 2
    _check_fragile_table(out, "KilledWorker")
    assert not cluster["token"].exists()


def test_cli_errors_name_the_problem(tmp_path, capsys, files):
    assert cli(["campaign", "run", str(tmp_path / "none.yaml")]) == 2
    assert "no such campaign file" in capsys.readouterr().err
    assert cli(["campaign", "run", str(files["small"]), "--address", "tcp://127.0.0.1:1"]) == 2
    assert "use --engine dask" in capsys.readouterr().err
    assert cli(["campaign", "report", str(tmp_path)]) == 2
    assert "no campaign table here" in capsys.readouterr().err
    assert cli(["campaign", "run", "montecarlo-nlls", "--dry-run"]) == 0
    assert "100 flights = 1 points x 1 laws x 1 estimators x 100 seeds" in capsys.readouterr().out

"""Where the flights of a campaign run: a local process pool or a Dask distributed cluster.

Both engines call :func:`run_flight` on one :class:`~campaign.design.FlightSpec` at a
time and hand each finished row to the caller in the parent process. A flight
whose worker process dies (killed, out of memory, node lost) is retried once
(:data:`MAX_ATTEMPTS`), on a fresh worker; if that one dies too the flight is
recorded ``failed`` with both reasons. A flight that raises is recorded
``error`` at once (it would raise again). No other flight is lost: the local
pool gives each worker one flight at a time over its own pipe, and the Dask
engine keeps at most one flight per worker thread in flight, so a dead worker
held only its current one.
"""

from __future__ import annotations

import os
import signal
import time
import uuid
from collections import deque
from dataclasses import replace
from typing import Callable, Iterable

from .design import FlightSpec
from .table import SUMMARY_IDENTITY, code_version, flatten

MAX_ATTEMPTS = 2          # a flight whose worker dies is flown once more, then recorded failed
ENGINES = ("local", "dask")
OnRow = Callable[[dict], None]


def base_row(spec: FlightSpec) -> dict:
    """The identity and factor cells of a flight's row."""
    return {"campaign": spec.campaign, "flight": spec.flight, "point": spec.point,
            "scenario": spec.scenario if spec.scenario is not None else spec.mission,
            "controller": spec.controller, "estimator": spec.estimator, "seed": spec.seed, **dict(spec.values)}


def fly(spec: FlightSpec):
    """The :class:`~sim.runner.RunResult` of one flight, exactly as ``tiltrotor sim`` flies it."""
    from sim.runner import run_mission, run_scenario
    from sim.scenario import load_scenario

    if spec.mission is not None:
        return run_mission(spec.mission, spec.controller, duration=spec.duration or 30.0, seed=spec.seed,
                           estimator=spec.estimator or "lkfui", overrides=spec.overrides)
    sc = load_scenario(spec.scenario)
    if spec.duration:
        sc = replace(sc, duration=spec.duration)
    scale = spec.disturbance_scale
    if scale is not None:
        own = sc.extra.get("disturbance_scale") or {}
        sc = replace(sc, extra={**sc.extra, "disturbance_scale": {ax: float(own.get(ax, 1.0)) * scale[ax]
                                                                  for ax in "xyz"}})
    return run_scenario(sc, spec.controller, seed=spec.seed, rate_hz=spec.rate_hz, gains=spec.gains,
                        overrides=spec.overrides, estimator=spec.estimator)


def run_flight(spec: FlightSpec) -> dict:
    """Fly ``spec`` and return its row (metrics of ``sim --json`` flattened, status, wall time, code version)."""
    t0 = time.perf_counter()
    row = base_row(spec)
    try:
        summary = fly(spec).summary()
    except Exception as exc:                      # recorded, not retried: the same inputs raise again
        row.update(stable=False, status="error", reason=f"{type(exc).__name__}: {exc}")
    else:
        row.update(flatten({k: v for k, v in summary.items() if k not in SUMMARY_IDENTITY}))
        row.update(estimator=summary["estimator"], stable=summary["stable"], status=summary["status"],
                   reason=summary.get("reason", ""), t_end=summary["t_end"])
    row.update(attempts=1, wall_s=round(time.perf_counter() - t0, 4), code_version=code_version())
    return row


def failed_row(spec: FlightSpec, reasons: list[str], wall_s: float) -> dict:
    """The row of a flight that lost its worker on every attempt."""
    text = "; ".join(f"attempt {i + 1}: {r}" for i, r in enumerate(reasons))
    return {**base_row(spec), "stable": False, "status": "failed", "reason": f"worker died on every attempt ({text})",
            "attempts": len(reasons), "wall_s": round(wall_s, 4), "code_version": code_version()}


def _exit_text(code: int | None) -> str:
    if code is None:
        return "worker process lost"
    if code < 0:
        try:
            return f"worker process killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"worker process killed by signal {-code}"
    return f"worker process exited with code {code}"


# ---------------------------------------------------------------------------- local pool

def _pool_worker(conn) -> None:
    """A local worker: flies the specs its pipe brings until None or the parent goes away."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)          # Ctrl-C is the parent's to handle
    while True:
        try:
            spec = conn.recv()
        except (EOFError, OSError):
            return
        if spec is None:
            return
        conn.send(run_flight(spec))


class LocalPool:
    """``workers`` spawned processes on this machine, one flight each at a time over its own pipe.

    Parameters
    ----------
    workers : int
        Processes (default: the machine's cores).
    """

    name = "local"

    def __init__(self, workers: int | None = None):
        self.workers = max(1, workers or os.cpu_count() or 1)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def describe(self) -> str:
        return f"local pool of {self.workers} processes"

    def run(self, specs: Iterable[FlightSpec], on_row: OnRow) -> None:
        """Fly every spec; ``on_row(row)`` in this process as each finishes (completion order)."""
        import multiprocessing as mp
        from multiprocessing.connection import wait

        ctx = mp.get_context("spawn")
        queue = deque((s, 1, [], None) for s in specs)       # spec, attempt, reasons, first dispatch time
        idle: list = []
        busy: dict = {}                                    # conn -> (process, spec, attempt, reasons, t0)
        everyone: list = []

        def start():
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_pool_worker, args=(child,), daemon=True, name="campaign-worker")
            proc.start()
            child.close()
            everyone.append((parent, proc))
            idle.append((parent, proc))

        def died(conn):
            proc, spec, attempt, reasons, t0 = busy.pop(conn)
            conn.close()
            proc.join(timeout=10)
            reasons = [*reasons, _exit_text(proc.exitcode)]
            if attempt < MAX_ATTEMPTS:
                queue.appendleft((spec, attempt + 1, reasons, t0))
            else:
                on_row(failed_row(spec, reasons, time.perf_counter() - t0))
            if queue and len(idle) + len(busy) < self.workers:
                start()

        try:
            for _ in range(min(self.workers, len(queue))):
                start()
            while queue or busy:
                while idle and queue:
                    conn, proc = idle.pop()
                    job = queue.popleft()
                    if job[3] is None:
                        job = (*job[:3], time.perf_counter())
                    try:
                        conn.send(job[0])
                    except OSError:                        # died idle: replace it, the flight was not started
                        queue.appendleft(job)
                        conn.close()
                        start()
                        continue
                    busy[conn] = (proc, *job)
                sentinels = {entry[0].sentinel: c for c, entry in busy.items()}
                for ready in wait([*busy, *sentinels]):
                    conn = sentinels.get(ready, ready)
                    if conn not in busy:
                        continue                           # handled through its pipe or sentinel already
                    proc = busy[conn][0]
                    try:
                        row = conn.recv() if conn.poll() else None
                    except (EOFError, OSError):
                        row = None
                    if row is None:                        # EOF or the sentinel: the process is gone
                        died(conn)
                        continue
                    row["attempts"] = busy.pop(conn)[2]
                    on_row(row)
                    idle.append((conn, proc))
        finally:
            for conn, proc in everyone:
                if proc.is_alive():
                    try:
                        if conn in busy:
                            proc.kill()
                        else:
                            conn.send(None)
                    except OSError:
                        pass
            for conn, proc in everyone:
                proc.join(timeout=10)
                if proc.is_alive():
                    proc.kill()
                    proc.join(timeout=5)
                conn.close()


# ---------------------------------------------------------------------------- Dask distributed

def _no_scheduler_retries(dask_scheduler=None) -> int:
    """On the scheduler: a task whose worker dies fails at once (KilledWorker); the campaign retries it itself."""
    dask_scheduler.allowed_failures = 0
    return 0


class DaskEngine:
    """Flights as tasks of a Dask distributed cluster (``pip install tiltrotor-sitl[cluster]``).

    Parameters
    ----------
    address : str, optional
        Scheduler address (``tcp://host:8786``) or scheduler file (``*.json``) of a running
        cluster (``dask scheduler`` + ``dask worker``, or dask-jobqueue on SLURM/PBS). Without
        it a ``LocalCluster`` of ``workers`` single-threaded processes starts on 127.0.0.1 and
        stops with the engine.
    workers : int, optional
        Workers of the local cluster (default: the machine's cores).
    timeout : float
        Seconds to connect to the scheduler.
    """

    name = "dask"

    def __init__(self, address: str | None = None, workers: int | None = None, timeout: float = 30.0):
        self.address = address
        self.workers = max(1, workers or os.cpu_count() or 1)
        self.timeout = timeout
        self.cluster = None
        self.client = None

    def __enter__(self):
        try:
            import distributed
        except ImportError:
            from dynamics.config import ParamError

            raise ParamError("--engine", "dask", "Dask distributed is not installed: "
                                                 "pip install 'tiltrotor-sitl[cluster]'") from None
        import dask

        if self.address:
            kw = {"scheduler_file": self.address} if self.address.endswith(".json") else {"address": self.address}
            self.client = distributed.Client(**kw, timeout=self.timeout)
        else:
            with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
                self.cluster = distributed.LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                                        host="127.0.0.1", scheduler_port=0, dashboard_address=None)
            self.client = distributed.Client(self.cluster, timeout=self.timeout)
        self.client.run_on_scheduler(_no_scheduler_retries)
        return self

    def __exit__(self, *exc):
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close(timeout=30)
        return False

    def describe(self) -> str:
        where = self.address or "local cluster on 127.0.0.1"
        return f"Dask at {where} ({self.threads()} worker threads)"

    def threads(self) -> int:
        return sum(self.client.nthreads().values())

    def run(self, specs: Iterable[FlightSpec], on_row: OnRow) -> None:
        """Fly every spec on the cluster, at most one per worker thread at a time; ``on_row`` per finished flight."""
        from distributed import as_completed

        token = uuid.uuid4().hex[:8]
        queue = deque((s, 1, [], None) for s in specs)       # spec, attempt, reasons, first submission time
        pending: dict = {}                                 # task key -> (future, job)

        def refill(ac):
            room = max(1, self.threads()) - len(pending)
            while queue and room > 0:
                job = queue.popleft()
                if job[3] is None:
                    job = (*job[:3], time.perf_counter())
                spec, attempt = job[0], job[1]
                fut = self.client.submit(run_flight, spec, pure=False, retries=0,
                                         key=f"campaign-{token}-flight-{spec.flight}-try-{attempt}")
                pending[fut.key] = (fut, job)
                ac.add(fut)
                room -= 1

        ac = as_completed([])
        refill(ac)
        try:
            while pending:
                fut = next(ac)
                _, (spec, attempt, reasons, t0) = pending.pop(fut.key)
                if fut.status == "finished":
                    row = fut.result()
                    row["attempts"] = attempt
                    on_row(row)
                else:
                    if fut.status == "cancelled":
                        why = "the scheduler cancelled the task"
                    else:
                        exc = fut.exception()
                        why = f"{type(exc).__name__}: {exc}"
                    reasons = [*reasons, why]
                    if attempt < MAX_ATTEMPTS:
                        queue.appendleft((spec, attempt + 1, reasons, t0))
                    else:
                        on_row(failed_row(spec, reasons, time.perf_counter() - t0))
                fut.release()
                refill(ac)
        finally:
            if pending:
                self.client.cancel([f for f, _ in pending.values()], force=True)


def make_engine(name: str, *, address: str | None = None, workers: int | None = None):
    """The engine named ``name`` (``local`` or ``dask``)."""
    from dynamics.config import ParamError

    if name == "local":
        if address:
            raise ParamError("--address", address, "the local pool has no address; use --engine dask")
        return LocalPool(workers)
    if name == "dask":
        return DaskEngine(address, workers)
    raise ParamError("--engine", name, f"unknown engine (known: {', '.join(ENGINES)})")

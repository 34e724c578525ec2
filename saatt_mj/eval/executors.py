"""Executors: where a run's episodes execute. The seam between the driver and the workers.

The contract (:class:`Executor`)::

    executor.run(settings, tasks, stop) -> Iterator[EpisodeOutcome]

* ``settings`` (:class:`~saatt_mj.eval.work.WorkerSettings`) is all a worker builds from;
  ``tasks`` the :class:`~saatt_mj.eval.work.EpisodeKey` s to run (each at most once).
* It yields one :class:`~saatt_mj.eval.work.EpisodeOutcome` per episode it finished, in any
  order. An episode whose code raised is an outcome with an ``error:`` row (the worker
  made it); an episode whose worker died (segfault, OOM kill, lost node) is an outcome
  too, made with :func:`~saatt_mj.eval.work.lost_outcome`, and the executor goes on with
  the other tasks on a fresh worker.
* Once ``stop`` is set it yields nothing more and returns soon (in-flight episodes are
  abandoned: they are not in the store, so ``--resume`` runs them).
* Workers that cannot build their world, source or methods raise :class:`WorkerInitError`
  (``is_config``: bad input, exit 2) before any outcome of theirs.
* An executor never writes the run directory (workers write only their recording files
  under ``settings.recordings_tmp``); the driver alone writes the store, as outcomes arrive.
* Closing the iterator early (the driver stops reading) releases the workers.

:class:`InProcessExecutor` runs episodes in the calling process (``--workers 0``);
:class:`LocalProcessExecutor` runs them in ``spawn``ed processes of this machine, one
episode at a time per worker over a pipe. :class:`~saatt_mj.eval.executors_ray.RayExecutor`
(``--executor ray``) runs them as Ray tasks, on this machine or a cluster.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import threading
import traceback
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Any, Protocol

from saatt_mj.errors import ConfigError, SaattError
from saatt_mj.eval.work import (
    EpisodeKey,
    EpisodeOutcome,
    EpisodeWorker,
    WorkerSettings,
    lost_outcome,
)


class WorkerInitError(SaattError):
    """A worker could not build its world, source or methods (``tb``: its traceback)."""

    def __init__(self, text: str, tb: str, is_config: bool) -> None:
        super().__init__(text)
        self.tb = tb
        self.is_config = is_config


class Executor(Protocol):
    """Runs episodes and yields their outcomes (see the module docstring for the contract)."""

    def run(
        self, settings: WorkerSettings, tasks: Sequence[EpisodeKey], stop: threading.Event
    ) -> Iterator[EpisodeOutcome]: ...


def _init_error(exc: BaseException) -> WorkerInitError:
    return WorkerInitError(
        f"{type(exc).__name__}: {exc}",
        traceback.format_exc(),
        isinstance(exc, (SaattError, ImportError)),
    )


class InProcessExecutor:
    """Every episode in the calling process, one after another (``--workers 0``)."""

    name = "local"

    def run(
        self, settings: WorkerSettings, tasks: Sequence[EpisodeKey], stop: threading.Event
    ) -> Iterator[EpisodeOutcome]:
        if not tasks:
            return
        try:
            worker = EpisodeWorker(settings)
        except (SaattError, ImportError) as exc:
            raise _init_error(exc) from exc
        try:
            for key in tasks:
                if stop.is_set():
                    return
                yield worker.run(key)
        finally:
            worker.close()


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _thread_env(n_workers: int) -> dict[str, str]:
    """BLAS/OpenMP threads per worker (cores // workers) unless the user set them."""
    per = str(max(1, default_workers() // max(1, n_workers)))
    return {
        k: per
        for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
        if k not in os.environ
    }


def _worker_main(settings: WorkerSettings, conn: Connection) -> None:
    """Worker process: build once, then run the episodes the parent sends (None: stop)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
    try:
        worker = EpisodeWorker(settings)
    except BaseException as exc:  # noqa: BLE001 - reported to the parent
        err = _init_error(exc)
        conn.send(("init_error", err.is_config, str(err), err.tb))
        return
    conn.send(("ready",))
    parent = mp.parent_process()
    try:
        while True:
            if not conn.poll(1.0):
                if parent is not None and not parent.is_alive():
                    return  # the parent was killed: do not outlive it
                continue
            key = conn.recv()
            if key is None:
                return
            conn.send(("done", worker.run(key)))
    except (EOFError, BrokenPipeError, ConnectionResetError, OSError):
        return
    finally:
        worker.close()


@dataclass
class _Worker:
    proc: Any  # multiprocessing.Process of the spawn context
    conn: Connection
    task: EpisodeKey | None = None
    ready: bool = False


class LocalProcessExecutor:
    """``n_workers`` spawned processes on this machine, one episode each at a time.

    A worker that dies gives its episode a lost outcome and is replaced; three workers
    that die while starting stop the run (:class:`WorkerInitError`).
    """

    MAX_EARLY_DEATHS = 3
    name = "local"

    def __init__(self, n_workers: int) -> None:
        self.n_workers = max(1, int(n_workers))

    def run(
        self, settings: WorkerSettings, tasks: Sequence[EpisodeKey], stop: threading.Event
    ) -> Iterator[EpisodeOutcome]:
        if not tasks:
            return
        pool = _Pool(settings, list(tasks), min(self.n_workers, len(tasks)), stop)
        try:
            yield from pool.outcomes()
        finally:
            pool.shutdown()


class _Pool:
    """The state of one :meth:`LocalProcessExecutor.run`."""

    def __init__(
        self,
        settings: WorkerSettings,
        tasks: list[EpisodeKey],
        n_workers: int,
        stop: threading.Event,
    ) -> None:
        self.ctx = mp.get_context("spawn")
        self.settings = settings
        self.pending = list(reversed(tasks))  # pop() hands them out in order
        self.stop = stop
        self.workers: list[_Worker] = []
        self.env_extra = _thread_env(n_workers)
        self.early_deaths = 0
        for _ in range(n_workers):
            self._start_one()

    def _start_one(self) -> None:
        parent_conn, child_conn = self.ctx.Pipe(duplex=True)
        saved = {k: os.environ.get(k) for k in self.env_extra}
        os.environ.update(self.env_extra)  # inherited by the spawned interpreter
        try:
            proc = self.ctx.Process(
                target=_worker_main, args=(self.settings, child_conn), daemon=True
            )
            proc.start()
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        child_conn.close()
        self.workers.append(_Worker(proc=proc, conn=parent_conn))

    def _assign(self, w: _Worker) -> None:
        """Send ``w`` its next episode, or tell it to stop."""
        if self.pending and not self.stop.is_set():
            key = self.pending.pop()
            try:
                w.conn.send(key)
            except OSError:  # died between episodes: the task waits for another worker
                self.pending.append(key)
                w.task = None
                w.conn.close()
                self._start_one()
                return
            w.task = key
            return
        w.task = None
        try:
            w.conn.send(None)
        except OSError:
            pass  # already gone: nothing to stop
        w.conn.close()

    def _died(self, w: _Worker) -> EpisodeOutcome | None:
        """``w`` vanished: its episode's lost outcome (None if it was idle)."""
        w.proc.join(timeout=1)
        w.conn.close()
        if not w.ready:
            self.early_deaths += 1
            if self.early_deaths >= self.MAX_EARLY_DEATHS:
                raise WorkerInitError(
                    f"worker processes die while starting (exit code {w.proc.exitcode})",
                    "",
                    False,
                )
        if self.pending and not self.stop.is_set():
            self._start_one()
        if w.task is None:
            return None
        key, w.task = w.task, None
        return lost_outcome(
            self.settings, key, f"worker process died (exit code {w.proc.exitcode})"
        )

    def outcomes(self) -> Iterator[EpisodeOutcome]:
        while not self.stop.is_set():
            live = [w for w in self.workers if not w.conn.closed]
            if not live:
                return
            if not self.pending and all(w.task is None for w in live):
                for w in live:
                    self._assign(w)  # nothing left: each is told to stop
                return
            ready = wait([w.conn for w in live] + [w.proc.sentinel for w in live], timeout=0.5)
            if self.stop.is_set():
                return
            for w in live:
                if w.conn in ready:
                    try:
                        msg = w.conn.recv()
                    except (EOFError, OSError):
                        lost = self._died(w)
                        if lost is not None:
                            yield lost
                        continue
                    if msg[0] == "init_error":
                        _, is_config, text, tb = msg
                        raise WorkerInitError(text, tb, is_config)
                    if msg[0] == "ready":
                        w.ready = True
                        self._assign(w)
                    elif msg[0] == "done":
                        w.task = None
                        yield msg[1]
                        self._assign(w)
                elif w.proc.sentinel in ready and not w.conn.poll():
                    lost = self._died(w)
                    if lost is not None:
                        yield lost

    def shutdown(self) -> None:
        """Terminate busy or unfinished workers, join all."""
        for w in self.workers:
            if w.proc.is_alive() and (self.stop.is_set() or w.task is not None or not w.ready):
                w.proc.terminate()
        for w in self.workers:
            w.proc.join(timeout=5)
            if w.proc.is_alive():
                w.proc.kill()
                w.proc.join(timeout=5)
            if not w.conn.closed:
                w.conn.close()


EXECUTORS = ("local", "ray")


def make_executor(
    n_workers: int | None, kind: str = "local", ray_address: str | None = None
) -> Executor:
    """``kind`` local: ``n_workers`` 0 runs in this process, otherwise that many local
    worker processes (None: the core count). ``kind`` ray: Ray tasks
    (:mod:`saatt_mj.eval.executors_ray`) on ``ray_address`` (None: a private local Ray
    with ``n_workers`` CPUs; on a cluster ``n_workers`` caps the episodes in flight)."""
    if kind == "ray":
        from saatt_mj.eval.executors_ray import RayExecutor

        if n_workers is not None and n_workers <= 0:
            raise ConfigError("--workers 0 runs in this process: use --executor local")
        return RayExecutor(
            address=ray_address,
            num_cpus=n_workers if ray_address is None else None,
            max_in_flight=n_workers if ray_address is not None else None,
        )
    if kind != "local":
        raise ConfigError(f"--executor: unknown executor {kind!r}; valid: {list(EXECUTORS)}")
    if n_workers is None:
        n_workers = default_workers()
    if n_workers <= 0:
        return InProcessExecutor()
    return LocalProcessExecutor(n_workers)


__all__ = [
    "EXECUTORS",
    "Executor",
    "InProcessExecutor",
    "LocalProcessExecutor",
    "WorkerInitError",
    "default_workers",
    "make_executor",
]

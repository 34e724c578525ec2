"""The suite driver: decides what to run, hands it to an executor, writes every outcome.

The driver is the only writer of the run directory (:class:`~saatt_mj.eval.store.RunStore`)
and holds its lock for the run's lifetime. It checks a resumed directory (configuration,
damaged or foreign rows and files), decides the model id once, builds the typed
:class:`~saatt_mj.eval.work.WorkerSettings`, and writes each
:class:`~saatt_mj.eval.work.EpisodeOutcome` as it arrives (trajectory, decisions,
recording, then the csv row). Where the episodes execute is the executor's business
(:mod:`saatt_mj.eval.executors`: in this process, local worker processes, a cluster).
"""

from __future__ import annotations

import datetime as _dt
import signal
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from saatt_mj import registry
from saatt_mj.eval.executors import Executor, WorkerInitError, default_workers, make_executor
from saatt_mj.eval.integrity import audit_run, check_resume
from saatt_mj.eval.store import RunStore, episode_name, write_json
from saatt_mj.eval.suite import RunConfig
from saatt_mj.eval.work import EpisodeKey, EpisodeOutcome, WorkerSettings

__all__ = ["RunOutcome", "WorkerInitError", "default_workers", "package_versions", "run_suite"]

_VERSIONED = (
    "saatt_mj",
    "numpy",
    "scipy",
    "mujoco",
    "dm-control",
    "torch",
    "transformers",
    "rerun-sdk",
    "scikit-posthocs",
    "statsmodels",
    "matplotlib",
)


def package_versions() -> dict[str, str | None]:
    """Installed versions of the packages that shape results (None: not installed)."""
    from importlib import metadata

    out: dict[str, str | None] = {"python": sys.version.split()[0]}
    for name in _VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


@dataclass
class RunOutcome:
    """What a run did: finished episodes, whether interrupted, wall time (s)."""

    total: int
    done: int
    ran: int
    interrupted: bool = False
    wall_s: float = 0.0
    errors: list[str] = field(default_factory=list)


class _Progress:
    """finished/total, per-method counts and ETA on stderr (tqdm)."""

    def __init__(self, cfg: RunConfig, done: set[EpisodeKey], enabled: bool) -> None:
        from tqdm import tqdm

        self.per_total = {m: len(cfg.seeds) * len(cfg.scenario_names) for m in cfg.methods}
        self.per_done = {m: sum(1 for k in done if k[1] == m) for m in cfg.methods}
        self.bar = tqdm(
            total=sum(self.per_total.values()),
            initial=len(done),
            file=sys.stderr,
            unit="ep",
            desc=f"{cfg.suite} [{cfg.backend}]",
            disable=not enabled,
            dynamic_ncols=True,
            smoothing=0.0,
            mininterval=0.5,
        )
        self._postfix()

    def _postfix(self) -> None:
        self.bar.set_postfix_str(
            " ".join(f"{m} {self.per_done[m]}/{self.per_total[m]}" for m in self.per_total),
            refresh=False,
        )

    def step(self, method: str) -> None:
        self.per_done[method] = self.per_done.get(method, 0) + 1
        self._postfix()
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def decide_model_id(cfg: RunConfig) -> str | None:
    """run.json's ``model_id``, decided once: the LLM source's model key (its path is
    checked here, so a missing model stops the run before any episode), the source's name
    for other sources, None when no method takes one."""
    if not cfg.uses_hypotheses:
        return None
    if not cfg.uses_llm:
        return cfg.hypotheses
    source = registry.source(cfg.hypotheses).make(**cfg.source_options())
    return str(source.model_id)


class _Interrupt:
    """Ctrl-C sets ``stop`` (finished episodes are written); a second one raises."""

    def __init__(self, stop: threading.Event | None = None) -> None:
        self.stop = stop if stop is not None else threading.Event()
        self._previous: Any = None  # a caller that brings its own event handles Ctrl-C
        self._installed = stop is None and threading.current_thread() is threading.main_thread()

    def __enter__(self) -> _Interrupt:
        if self._installed:
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        if self.stop.is_set():
            raise KeyboardInterrupt
        self.stop.set()
        print(
            "\ninterrupt: stopping after writing finished episodes (Ctrl-C again to force)",
            file=sys.stderr,
        )

    def __exit__(self, *exc: object) -> None:
        if self._installed:
            signal.signal(signal.SIGINT, self._previous)


def _worker_count(workers: int | None, n_tasks: int) -> int:
    n = default_workers() if workers is None else max(0, int(workers))
    return min(n, max(1, n_tasks)) if n > 0 else 0


def run_suite(
    cfg: RunConfig,
    out: Path,
    *,
    workers: int | None = None,
    resume: bool = False,
    progress: bool = True,
    retry_errors: bool = False,
    executor: Executor | None = None,
    stop: threading.Event | None = None,
) -> RunOutcome:
    """Run every episode of ``cfg`` not yet in ``out`` and return what happened.

    ``workers``: local worker processes (None: the core count; 0: in this process), used
    when no ``executor`` is given. ``resume``: finish the run in ``out`` (its configuration
    must match; damaged episodes are run again). ``retry_errors`` (with ``resume``): run
    again the episodes recorded as ``error:``. ``stop``: an event the caller sets to stop
    the run (then this run leaves Ctrl-C to the caller; default: Ctrl-C stops it). Raises
    ``ConfigError`` for bad input (a locked, foreign or unreadable run directory, a model
    that cannot be found) and :class:`WorkerInitError` when workers cannot start.
    """
    store = RunStore(Path(out))
    with store.lock():
        return _run_locked(cfg, store, workers, resume, progress, retry_errors, executor, stop)


def _run_locked(
    cfg: RunConfig,
    store: RunStore,
    workers: int | None,
    resume: bool,
    progress: bool,
    retry_errors: bool,
    executor: Executor | None,
    stop: threading.Event | None = None,
) -> RunOutcome:
    old = check_resume(store, cfg, resume)
    model_id = decide_model_id(cfg)
    if old is not None:
        _check_model(store, old, model_id)
    damaged = audit_run(store, cfg, record=cfg.record) if old is not None else None
    if damaged is not None and damaged.problems:
        print(
            f"--resume: {len(damaged.problems)} problem(s) in {store.root} (damaged episodes "
            f"run again, their rows kept in {store.REJECTED_CSV}):\n  "
            + "\n  ".join(damaged.problems[:20]),
            file=sys.stderr,
        )
    retried = store.prepare(
        drop_errors=resume and retry_errors, drop=damaged.rejected_rows if damaged else ()
    )
    if retried:
        print(f"--retry-errors: running {retried} episode(s) that raised again", file=sys.stderr)
    valid = [EpisodeKey(*k) for k in cfg.episodes()]
    done = {EpisodeKey(*k) for k in store.done_keys()} & set(valid)
    todo = [k for k in valid if k not in done]
    n_workers = _worker_count(workers, len(todo))
    rec_tmp = store.rec_dir / ".partial"
    if cfg.record:
        rec_tmp.mkdir(parents=True, exist_ok=True)
        _save_layout(store.rec_dir, cfg)
    settings = WorkerSettings.from_config(cfg, rec_tmp if cfg.record else None)
    executor = executor or make_executor(n_workers)
    meta: dict[str, Any] = {
        "suite": cfg.suite,
        "config": cfg.to_dict(),
        "identity": cfg.identity(),
        "config_hash": cfg.config_hash(),
        "versions": package_versions(),
        "model_id": model_id,
        "created": (old or {}).get("created", _now()),
        "updated": _now(),
        "status": "running",
        "episodes_total": len(valid),
        "episodes_done": len(done),
        "workers": n_workers,
        "executor": getattr(executor, "name", type(executor).__name__),  # not in the hash
        "recordings": cfg.record,
        "wall_s_sessions": list((old or {}).get("wall_s_sessions", [])),
    }
    write_json(store.run_json, meta)
    outcome = RunOutcome(total=len(valid), done=len(done), ran=0)
    started = time.perf_counter()
    bar = _Progress(cfg, done, progress)
    interrupt = _Interrupt(stop)
    try:
        with interrupt:
            _drive(executor, settings, todo, interrupt, store, outcome, bar)
    finally:
        bar.close()
        store.close()
        outcome.wall_s = time.perf_counter() - started
        outcome.interrupted = interrupt.stop.is_set() or outcome.done < outcome.total
        meta["updated"] = _now()
        meta["episodes_done"] = outcome.done
        meta["status"] = "complete" if outcome.done >= outcome.total else "interrupted"
        meta["wall_s_sessions"].append(round(outcome.wall_s, 3))
        write_json(store.run_json, meta)
        store.clear_partial(rec_tmp)
    return outcome


def _drive(
    executor: Executor,
    settings: WorkerSettings,
    todo: Sequence[EpisodeKey],
    interrupt: _Interrupt,
    store: RunStore,
    outcome: RunOutcome,
    bar: _Progress,
) -> None:
    """Write each outcome the executor yields; Ctrl-C stops it."""
    try:
        for result in executor.run(settings, todo, interrupt.stop):
            _write(store, result, outcome)
            bar.step(result.key.method)
    except KeyboardInterrupt:  # the second Ctrl-C
        interrupt.stop.set()


def _write(store: RunStore, result: EpisodeOutcome, outcome: RunOutcome) -> None:
    name = episode_name(*result.key)
    store.write_episode(name, result.row, result.arrays, result.decisions, result.recording)
    outcome.done += 1
    outcome.ran += 1
    if result.is_error:
        outcome.errors.append(f"{name}: {result.row['failure_reason']}")


def _check_model(store: RunStore, old: dict[str, Any], model_id: str | None) -> None:
    """A resumed run's model must be the one its finished episodes used."""
    from saatt_mj.errors import ConfigError

    before = old.get("model_id")
    if before is not None and model_id is not None and before != model_id:
        raise ConfigError(
            f"--resume refused: {store.root} was made with model {before!r}, this run would "
            f"use {model_id!r}; resume with the original model or use a new --out directory"
        )


def _save_layout(rec_dir: Path, cfg: RunConfig) -> None:
    """The viewer's default layout (layout.rbl), written once per run."""
    from saatt_mj.recording import save_layout

    try:
        save_layout(rec_dir, cfg.params.env.room_width_m, cfg.params.env.room_height_m)
    except OSError as exc:  # the viewer's layout is a convenience
        print(f"warning: could not write {rec_dir}/layout.rbl: {exc!r}", file=sys.stderr)

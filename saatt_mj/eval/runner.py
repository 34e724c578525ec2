"""The suite runner: parallel worker processes, crash-safe output, resumable.

The parent process owns the run directory: it hands one episode at a time to each
worker over a pipe, and writes every finished episode at once (trajectory, decisions,
recording, then the csv row). Workers (``spawn`` context) build their world, hypothesis
source and methods once and reuse them. An episode that raises is recorded as a row
whose ``failure_reason`` starts with ``error:``; it never stops the run.
"""

from __future__ import annotations

import datetime as _dt
import multiprocessing as mp
import os
import signal
import sys
import time
import traceback
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any

from saatt_mj import registry
from saatt_mj.errors import ConfigError, SaattError
from saatt_mj.eval.store import ERROR_PREFIX, RunStore, episode_name, write_json
from saatt_mj.eval.suite import RunConfig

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


# =========================================================================== worker
class _Collector:
    """Keeps observations and commands so a crashed episode still has its trajectory."""

    def __init__(self, inner: list[Any]) -> None:
        self.inner = inner
        self.observations: list[Any] = []
        self.commands: list[tuple[float, float]] = []
        self.decisions: list[Any] = []

    def on_reset(self, layout: Any, obs: Any, world: Any) -> None:
        self.observations = [obs]
        self.commands, self.decisions = [], []
        self._each("on_reset", layout, obs, world)

    def on_step(self, obs: Any, decision: Any, world: Any) -> None:
        self.observations.append(obs)
        self.commands.append((decision.command.a, decision.command.omega))
        self.decisions.append(decision)
        self._each("on_step", obs, decision, world)

    def on_end(self, result: Any) -> None:
        self._each("on_end", result)

    def _each(self, hook: str, *args: Any) -> None:
        for obs in list(self.inner):
            try:
                getattr(obs, hook)(*args)
            except Exception as exc:  # a broken recorder must not break the episode
                print(
                    f"warning: recorder {hook} failed ({exc!r}); recording dropped", file=sys.stderr
                )
                self.inner.remove(obs)


def _make_recorder(path: Path, backend: str, params: Any) -> Any | None:
    """``saatt_mj.recording.EpisodeRecorder`` for one episode (None if not installed)."""
    try:
        from saatt_mj.recording import EpisodeRecorder  # type: ignore[attr-defined]
    except ImportError:
        return None
    try:  # the run writes layout.rbl once itself
        return EpisodeRecorder(path, backend, params, write_layout=False)
    except TypeError:
        return EpisodeRecorder(path, backend)


def _save_layout(rec_dir: Path, params: Any) -> None:
    try:
        from saatt_mj.recording import save_layout  # type: ignore[attr-defined]
    except ImportError:
        return
    try:
        save_layout(rec_dir, params.env.room_width_m, params.env.room_height_m)
    except Exception as exc:  # the viewer's layout is a convenience
        print(f"warning: could not write {rec_dir}/layout.rbl: {exc!r}", file=sys.stderr)


def recorder_available() -> bool:
    try:
        from saatt_mj.recording import EpisodeRecorder  # type: ignore[attr-defined]  # noqa: F401
    except ImportError:
        return False
    return True


class WorkerContext:
    """One worker's world, source and methods, built once and reused."""

    def __init__(self, init: dict[str, Any]) -> None:
        from saatt_mj import scenarios
        from saatt_mj.hypotheses import make_source
        from saatt_mj.nav import make_method
        from saatt_mj.worlds import make_world

        self.init = init
        registry.load_plugins(init.get("plugins"))  # module:attribute methods of the run
        self.params = init["params"]
        self.backend = init["backend"]
        self.specs = {}
        for arg in init["scenarios"]:
            spec = scenarios.load(arg)
            self.specs[spec.name] = spec
        self.world = make_world(self.backend, self.params)
        self.source = None
        if registry.uses_hypotheses(init["methods"]):
            self.source = make_source(init["hypotheses"], **init["source_options"])
        self.methods = {m: make_method(m, self.params, self.source) for m in init["methods"]}
        self.model_id = model_id_of(self.source, init)
        self.rec_tmp = Path(init["rec_tmp"]) if init.get("rec_tmp") else None

    def rebuild_world(self) -> None:
        from saatt_mj.worlds import make_world

        try:
            self.world.close()
        except Exception:
            pass
        self.world = make_world(self.backend, self.params)

    def run(self, task: tuple[str, str, int]) -> dict[str, Any]:
        from saatt_mj.episode import run_episode

        scenario, method_name, seed = task
        name = episode_name(scenario, method_name, seed)
        started = time.perf_counter()
        layout = self.specs[scenario].sample(seed)
        inner: list[Any] = []
        rec_path = None
        if self.rec_tmp is not None:
            rec_path = self.rec_tmp / f"{name}.rrd"
            try:
                rec = _make_recorder(rec_path, self.backend, self.params)
            except Exception as exc:
                print(f"warning: no recording for {name}: {exc!r}", file=sys.stderr)
                rec = None
            if rec is not None:
                inner.append(rec)
        collector = _Collector(inner)
        method = self.methods[method_name]
        try:
            result = run_episode(self.world, method, layout, self.params, collector)
            row = result.csv_row(self.init["suite"], self.backend)
            arrays = result.trajectory.arrays()
            decisions = [d.to_dict() for d in result.decisions]
        except Exception as exc:
            row, arrays, decisions = self._crashed(layout, method_name, collector, exc, started)
            self.rebuild_world()
            try:
                from saatt_mj.nav import make_method

                self.methods[method_name] = make_method(method_name, self.params, self.source)
            except Exception:
                pass
        for rec in inner:
            close = getattr(rec, "close", None)
            if callable(close):
                try:
                    close()
                except Exception:
                    pass
        rec_file = str(rec_path) if rec_path is not None and inner and rec_path.exists() else None
        return {
            "task": task,
            "row": row,
            "arrays": arrays,
            "decisions": decisions,
            "recording": rec_file,
            "model_id": model_id_of(self.source, self.init),
        }

    def _crashed(
        self,
        layout: Any,
        method_name: str,
        collector: _Collector,
        exc: BaseException,
        started: float,
    ) -> tuple[dict[str, Any], dict[str, Any], list[dict[str, Any]]]:
        from saatt_mj.episode import EpisodeResult

        tb = traceback.extract_tb(exc.__traceback__)
        where = f" at {Path(tb[-1].filename).name}:{tb[-1].lineno}" if tb else ""
        result = EpisodeResult.failed(
            layout,
            method_name,
            self.backend,
            self.params,
            f"{ERROR_PREFIX} {type(exc).__name__}: {exc}{where}",
            observations=collector.observations,
            commands=collector.commands,
            decisions=collector.decisions,
            wall_time_s=time.perf_counter() - started,
        )
        decisions = [d.to_dict() for d in result.decisions]
        collector.on_end(result)
        return (
            result.csv_row(self.init["suite"], self.backend),
            result.trajectory.arrays(),
            decisions,
        )

    def close(self) -> None:
        try:
            self.world.close()
        except Exception:
            pass


def model_id_of(source: Any, init: dict[str, Any]) -> str | None:
    """The model id for run.json: the source's ``model_id``, else the LLM path."""
    if source is None:
        return None
    mid = getattr(source, "model_id", None)
    if mid:
        return str(mid)
    if init.get("hypotheses") == "llm":
        return init["source_options"].get("llm_path") or "default"
    return str(getattr(source, "name", init.get("hypotheses")))


def _worker_main(init: dict[str, Any], conn: Connection) -> None:
    """Worker process: build once, then run the episodes the parent sends."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
    try:
        ctx = WorkerContext(init)
    except BaseException as exc:  # noqa: BLE001 - reported to the parent
        conn.send(
            (
                "init_error",
                isinstance(exc, (SaattError, ImportError)),
                f"{type(exc).__name__}: {exc}",
                traceback.format_exc(),
            )
        )
        return
    conn.send(("ready", ctx.model_id))
    parent = mp.parent_process()
    try:
        while True:
            if not conn.poll(1.0):
                if parent is not None and not parent.is_alive():
                    return
                continue
            task = conn.recv()
            if task is None:
                return
            conn.send(("done", ctx.run(task)))
    except (EOFError, BrokenPipeError, ConnectionResetError, OSError):
        return
    finally:
        ctx.close()


# =========================================================================== parent
@dataclass
class _Worker:
    proc: Any
    conn: Connection
    task: tuple[str, str, int] | None = None
    ready: bool = False


@dataclass
class RunOutcome:
    """What a run did: finished episodes, whether interrupted, wall time."""

    total: int
    done: int
    ran: int
    interrupted: bool = False
    wall_s: float = 0.0
    errors: list[str] = field(default_factory=list)


class _Progress:
    """finished/total, per-method counts and ETA on stderr (tqdm)."""

    def __init__(self, cfg: RunConfig, done: set[tuple[str, str, int]], enabled: bool) -> None:
        from tqdm import tqdm

        self.per_total = {m: len(cfg.seeds) * len(cfg.scenario_names) for m in cfg.methods}
        self.per_done = {m: sum(1 for k in done if k[1] == m) for m in cfg.methods}
        total = sum(self.per_total.values())
        self.bar = tqdm(
            total=total,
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


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def _config_diff(old: dict[str, Any], new: dict[str, Any], prefix: str = "") -> list[str]:
    out = []
    for k in sorted(set(old) | set(new)):
        a, b = old.get(k), new.get(k)
        if isinstance(a, dict) and isinstance(b, dict):
            out.extend(_config_diff(a, b, f"{prefix}{k}."))
        elif a != b:
            sa, sb = repr(a), repr(b)
            if len(sa) > 60:
                sa = sa[:57] + "..."
            if len(sb) > 60:
                sb = sb[:57] + "..."
            out.append(f"{prefix}{k}: {sa} -> {sb}")
    return out


def _check_resume(store: RunStore, cfg: RunConfig, resume: bool) -> dict[str, Any] | None:
    old = store.read_run_json()
    has_rows = bool(store.read_rows())
    if not has_rows:
        return None  # nothing finished there (e.g. a run that failed to start): start afresh
    if not resume:
        if has_rows:
            raise ConfigError(
                f"{store.root} already holds a run; pass --resume to finish it, or choose another --out"
            )
        return None
    if old is None:
        if has_rows:
            raise ConfigError(
                f"--resume: {store.root} has episodes.csv but no run.json; cannot check its configuration"
            )
        return None
    if old.get("config_hash") != cfg.config_hash():
        diff = _config_diff(old.get("identity", {}), cfg.identity())
        detail = (
            "; ".join(diff[:8]) + ("; ..." if len(diff) > 8 else "")
            if diff
            else "unknown difference"
        )
        raise ConfigError(
            f"--resume refused: {store.root} was made with a different configuration "
            f"(hash {old.get('config_hash')} vs {cfg.config_hash()}): {detail}. "
            "Resume with the original settings or use a new --out directory."
        )
    return old


def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def run_suite(
    cfg: RunConfig,
    out: Path,
    *,
    workers: int | None = None,
    resume: bool = False,
    progress: bool = True,
    retry_errors: bool = False,
) -> RunOutcome:
    """Run every episode of ``cfg`` not yet in ``out`` (workers=0: in this process).

    ``retry_errors`` (with ``resume``): run again the episodes recorded as ``error:``.
    """
    out = Path(out)
    store = RunStore(out)
    old = _check_resume(store, cfg, resume)
    retried = store.prepare(drop_errors=resume and retry_errors)
    if retried:
        print(f"--retry-errors: running {retried} episode(s) that raised again", file=sys.stderr)
    done = store.done_keys()
    todo = [k for k in cfg.episodes() if k not in done]
    valid = set(cfg.episodes())
    done &= valid
    total = len(valid)
    n_workers = default_workers() if workers is None else max(0, int(workers))
    n_workers = min(n_workers, max(1, len(todo))) if n_workers > 0 else 0
    record = cfg.record and recorder_available()
    if cfg.record and not record:
        print(
            "note: saatt_mj.recording.EpisodeRecorder not available; no recordings written",
            file=sys.stderr,
        )
    rec_tmp = out / "recordings" / ".partial"
    if record:
        rec_tmp.mkdir(parents=True, exist_ok=True)
        _save_layout(out / "recordings", cfg.params)
    meta: dict[str, Any] = {
        "suite": cfg.suite,
        "config": cfg.to_dict(),
        "identity": cfg.identity(),
        "config_hash": cfg.config_hash(),
        "versions": package_versions(),
        "model_id": (old or {}).get("model_id"),
        "created": (old or {}).get("created", _now()),
        "updated": _now(),
        "status": "running",
        "episodes_total": total,
        "episodes_done": len(done),
        "workers": n_workers,
        "recordings": record,
        "wall_s_sessions": list((old or {}).get("wall_s_sessions", [])),
    }
    if cfg.uses_llm and meta["model_id"] is None:
        meta["model_id"] = cfg.llm or "default"
    elif cfg.uses_hypotheses and not cfg.uses_llm:
        meta["model_id"] = cfg.hypotheses
    write_json(store.run_json, meta)
    init = {
        "suite": cfg.suite,
        "params": cfg.params,
        "backend": cfg.backend,
        "scenarios": cfg.scenarios,
        "methods": cfg.methods,
        "hypotheses": cfg.hypotheses,
        "source_options": cfg.source_options(),
        "rec_tmp": str(rec_tmp) if record else None,
        "plugins": registry.plugin_tokens(),
    }
    outcome = RunOutcome(total=total, done=len(done), ran=0)
    started = time.perf_counter()
    bar = _Progress(cfg, done, progress)

    def finish(payload: dict[str, Any]) -> None:
        sc, m, s = payload["task"]
        name = episode_name(sc, m, s)
        store.write_episode_files(
            name, payload["arrays"], payload["decisions"], payload.get("recording")
        )
        row = payload["row"]
        store.append_row(row)
        outcome.done += 1
        outcome.ran += 1
        if str(row.get("failure_reason", "")).startswith(ERROR_PREFIX):
            outcome.errors.append(f"{name}: {row['failure_reason']}")
        if payload.get("model_id") and meta["model_id"] != payload["model_id"]:
            meta["model_id"] = payload["model_id"]
            write_json(store.run_json, meta)
        bar.step(m)

    stop = {"flag": False}
    previous = signal.getsignal(signal.SIGINT)

    def on_sigint(signum: int, frame: Any) -> None:
        if stop["flag"]:
            raise KeyboardInterrupt
        stop["flag"] = True
        print(
            "\ninterrupt: stopping after writing finished episodes (Ctrl-C again to force)",
            file=sys.stderr,
        )

    in_main = _is_main_thread()
    if in_main:
        signal.signal(signal.SIGINT, on_sigint)
    try:
        if todo and n_workers == 0:
            try:
                ctx = WorkerContext(init)
            except (SaattError, ImportError) as exc:
                raise WorkerInitError(
                    f"{type(exc).__name__}: {exc}", traceback.format_exc(), True
                ) from exc
            if ctx.model_id:
                meta["model_id"] = ctx.model_id
            try:
                for task in todo:
                    if stop["flag"]:
                        break
                    finish(ctx.run(task))
            finally:
                ctx.close()
        elif todo:
            _run_parallel(init, todo, n_workers, finish, stop)
    except KeyboardInterrupt:
        stop["flag"] = True
    finally:
        if in_main:
            signal.signal(signal.SIGINT, previous)
        bar.close()
        store.close()
        wall = time.perf_counter() - started
        outcome.wall_s = wall
        outcome.interrupted = stop["flag"] or outcome.done < total
        meta["updated"] = _now()
        meta["episodes_done"] = outcome.done
        meta["status"] = "complete" if outcome.done >= total else "interrupted"
        meta["wall_s_sessions"].append(round(wall, 3))
        write_json(store.run_json, meta)
        if rec_tmp.exists():
            for f in rec_tmp.iterdir():
                try:
                    f.unlink()
                except OSError:
                    pass
            try:
                rec_tmp.rmdir()
            except OSError:
                pass
    return outcome


def _is_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _thread_env(n_workers: int) -> dict[str, str]:
    per = str(max(1, default_workers() // max(1, n_workers)))
    return {
        k: per
        for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
        if k not in os.environ
    }


def _run_parallel(
    init: dict[str, Any],
    todo: list[tuple[str, str, int]],
    n_workers: int,
    finish: Any,
    stop: dict[str, bool],
) -> None:
    ctx = mp.get_context("spawn")
    pending = list(reversed(todo))
    workers: list[_Worker] = []
    env_extra = _thread_env(n_workers)

    def start_one() -> _Worker:
        parent_conn, child_conn = ctx.Pipe(duplex=True)
        saved = {k: os.environ.get(k) for k in env_extra}
        os.environ.update(env_extra)
        try:
            proc = ctx.Process(target=_worker_main, args=(init, child_conn), daemon=True)
            proc.start()
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        child_conn.close()
        w = _Worker(proc=proc, conn=parent_conn)
        workers.append(w)
        return w

    def assign(w: _Worker) -> None:
        if pending and not stop["flag"]:
            task = pending.pop()
            try:
                w.conn.send(task)
            except OSError:  # the worker died between episodes: the task waits for another
                pending.append(task)
                w.task = None
                w.conn.close()
                start_one()
                return
            w.task = task
        else:
            w.task = None
            try:
                w.conn.send(None)
            except OSError:
                pass
            w.conn.close()

    for _ in range(n_workers):
        start_one()
    early_deaths = 0

    def on_death(w: _Worker) -> None:
        nonlocal early_deaths
        if not w.ready:
            early_deaths += 1
            if early_deaths >= 3:
                raise WorkerInitError(
                    f"worker processes die while starting (exit code {w.proc.exitcode})", "", False
                )
        _worker_died(w, finish, init)
        w.conn.close()
        if pending and not stop["flag"]:
            start_one()

    try:
        while not stop["flag"]:
            live = [w for w in workers if not w.conn.closed]
            if not live:
                break
            if not pending and all(w.task is None for w in live):
                for w in live:
                    try:
                        w.conn.send(None)
                    except OSError:
                        pass
                break
            ready = wait([w.conn for w in live] + [w.proc.sentinel for w in live], timeout=0.5)
            if stop["flag"]:
                break
            for w in live:
                if w.conn in ready:
                    try:
                        msg = w.conn.recv()
                    except (EOFError, OSError):
                        on_death(w)
                        continue
                    kind = msg[0]
                    if kind == "init_error":
                        _, is_config, text, tb = msg
                        raise WorkerInitError(text, tb, is_config)
                    if kind == "ready":
                        w.ready = True
                        assign(w)
                    elif kind == "done":
                        finish(msg[1])
                        w.task = None
                        assign(w)
                elif w.proc.sentinel in ready and not w.conn.poll():
                    on_death(w)
    finally:
        for w in workers:
            if w.proc.is_alive() and (stop["flag"] or w.task is not None or not w.ready):
                w.proc.terminate()
        for w in workers:
            w.proc.join(timeout=5)
            if w.proc.is_alive():
                w.proc.kill()
                w.proc.join(timeout=5)
            if not w.conn.closed:
                w.conn.close()


def _worker_died(w: _Worker, finish: Any, init: dict[str, Any]) -> None:
    """A worker vanished (segfault, OOM kill): record its episode as an error row."""
    w.proc.join(timeout=1)
    if w.task is None:
        return
    task, w.task = w.task, None
    sc, m, s = task
    from saatt_mj import scenarios
    from saatt_mj.episode import EpisodeResult

    try:
        spec = next(x for x in (scenarios.load(a) for a in init["scenarios"]) if x.name == sc)
        layout = spec.sample(s)
    except Exception as exc:  # cannot even rebuild the layout: leave the episode to --resume
        print(f"warning: {sc}_{m}_{s} lost with its worker: {exc!r}", file=sys.stderr)
        return
    result = EpisodeResult.failed(
        layout,
        m,
        init["backend"],
        init["params"],
        f"{ERROR_PREFIX} worker process died (exit code {w.proc.exitcode})",
    )
    finish(
        {
            "task": task,
            "row": result.csv_row(init["suite"], init["backend"]),
            "arrays": result.trajectory.arrays(),
            "decisions": [],
            "recording": None,
            "model_id": None,
        }
    )


class WorkerInitError(SaattError):
    """A worker could not build its world, source or methods."""

    def __init__(self, text: str, tb: str, is_config: bool) -> None:
        super().__init__(text)
        self.tb = tb
        self.is_config = is_config

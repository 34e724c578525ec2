"""The Ray executor (``--executor ray``): episodes as Ray tasks on one machine or a cluster.

Each episode is one Ray task (``num_cpus=1``). A Ray worker process builds its
:class:`~saatt_mj.eval.work.EpisodeWorker` (world, hypothesis source, methods; the LLM
loaded once) on its first episode of a run and keeps it for the next ones, so a worker
pays the model load once. Outcomes flow back to the driver, which alone writes the run
directory (:mod:`saatt_mj.eval.runner`), so ``--resume``, the config hash, the atomic
per-episode files and the progress bar work as with local workers. The executor enters
neither the config hash nor the rows: local and Ray runs resume each other.

* **Recordings** travel as bytes: a worker writes its ``.rrd`` in a temporary folder of
  its own node, returns the file's bytes with the outcome and deletes it; the driver puts
  them under ``settings.recordings_tmp``. No shared filesystem is needed.
* **A worker that dies** (segfault, OOM kill, lost node) costs only its episode: Ray runs
  the task once more (``max_retries=1``); a second death gives an ``error:`` row naming
  Ray's reason (:func:`~saatt_mj.eval.work.lost_outcome`). Code that raises inside an
  episode is an ``error:`` row at once, as locally (never retried: the same seed raises
  again).
* **Networking.** Without an address the executor starts a private Ray on this machine
  (``ray.init(address="local")``) with the dashboard off, usage statistics off and every
  Ray server (GCS, raylet, object manager, core workers, agents) bound to 127.0.0.1.
  Ray itself replaces a ``127.0.0.1`` node address by the machine's outward address and
  its gRPC servers then listen on every interface; Ray's own switch for single-machine
  mode (``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``, which makes its node address the
  loopback one) keeps them on 127.0.0.1. With ``--ray-address auto|HOST:PORT`` the driver
  joins that cluster (started with ``ray start``, docs/scale.md) and listens where the
  cluster's own settings say.
* **Paths.** Workers need ``saatt_mj`` (and any ``module:Class`` plug-in) importable, and
  the ``--llm`` weights at the same path on every node; ``--llm-cache`` is per node unless
  it lies on a shared filesystem.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import sys
import tempfile
import threading
import traceback
import uuid
from collections import OrderedDict
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from saatt_mj.errors import ConfigError, SaattError
from saatt_mj.eval.work import (
    EpisodeKey,
    EpisodeOutcome,
    EpisodeWorker,
    WorkerSettings,
    lost_outcome,
)

# Environment of a private local Ray (set before Ray starts its processes, which inherit it).
LOCAL_RAY_ENV = {
    "RAY_USAGE_STATS_ENABLED": "0",  # no usage report sent anywhere
    "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",  # node address 127.0.0.1: servers bind there
}
# Ray gives its (minimal, HTTP-less) dashboard process 60 s and its agents 30 s to come
# up; a busy machine can take longer. Raised unless the user set them.
STARTUP_TIMEOUT_S = 300
SLOW_START_ENV = {
    "RAY_DASHBOARD_STARTUP_TIMEOUT_S": str(STARTUP_TIMEOUT_S),
    "RAY_agent_register_timeout_ms": str(STARTUP_TIMEOUT_S * 1000),
}
MAX_EARLY_LOSSES = 3  # episodes lost before any finished: the workers cannot run at all


def _ray() -> Any:
    try:
        import ray
    except ImportError as exc:  # pragma: no cover - ray is a dependency
        raise ConfigError(
            f"--executor ray needs the ray package ({exc}); run `make setup`"
        ) from exc
    return ray


def check_ray_address(value: str | None) -> str | None:
    """``auto``, ``HOST:PORT`` or ``ray://HOST:PORT`` (None: a private local Ray)."""
    if value is None:
        return None
    text = value.strip()
    if text == "auto":
        return text
    hostport = text.removeprefix("ray://")
    host, sep, port = hostport.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ConfigError(f"--ray-address: expected auto or HOST:PORT, got {value!r}")
    return text


def is_loopback(address: str) -> bool:
    """Whether ``HOST:PORT`` names this machine's loopback interface."""
    host = address.removeprefix("ray://").rpartition(":")[0].strip("[]")
    return host == "localhost" or host == "::1" or host.startswith("127.")


def _use_loopback() -> None:
    """Make this process's Ray node address 127.0.0.1 (and its servers bind there)."""
    os.environ.update(LOCAL_RAY_ENV)
    for k, v in SLOW_START_ENV.items():
        os.environ.setdefault(k, v)
    timeout = int(os.environ["RAY_DASHBOARD_STARTUP_TIMEOUT_S"])
    _ray()
    from ray._private import ray_constants  # read at call time (if ray was imported before)

    ray_constants.ENABLE_RAY_CLUSTER = False
    ray_constants.RAY_DASHBOARD_STARTUP_TIMEOUT_S = timeout


def start_local_ray(num_cpus: int, temp_dir: str | None = None) -> None:
    """A private Ray on this machine: ``num_cpus`` CPUs, dashboard off, 127.0.0.1 only."""
    _use_loopback()
    ray = _ray()
    kwargs: dict[str, Any] = {}
    if temp_dir is not None:
        kwargs["_temp_dir"] = temp_dir
    for attempt in (1, 2):  # Ray's node start has fixed time limits a busy machine can miss
        try:
            ray.init(
                address="local",
                num_cpus=int(num_cpus),
                include_dashboard=False,
                log_to_driver=False,
                configure_logging=False,
                **kwargs,
            )
            return
        except Exception as exc:  # noqa: BLE001 - Ray raises a bare Exception on a slow start
            ray.shutdown()
            if attempt == 2:  # not bad input: exit 1
                from saatt_mj.eval.executors import WorkerInitError

                raise WorkerInitError(
                    f"a local Ray could not start: {exc}", traceback.format_exc(), False
                ) from exc
            print(f"warning: a local Ray did not start ({exc}); trying once more", file=sys.stderr)


# ------------------------------------------------------------------- in the Ray worker
# Per Ray worker process: the workers of the runs it served lately (a sweep's points may
# run at once) and their hypothesis sources, shared by runs with the same source options
# so the LLM loads once per process.
_CACHE: OrderedDict[str, tuple[EpisodeWorker, Path | None]] = OrderedDict()
_SOURCES: OrderedDict[str, Any] = OrderedDict()
MAX_CACHED_RUNS = 8
MAX_CACHED_SOURCES = 2


def _source_key(settings: WorkerSettings) -> str:
    return json.dumps(
        [settings.hypotheses, settings.source_options, settings.plugins],
        sort_keys=True,
        default=str,
    )


def _source_for(settings: WorkerSettings) -> Any:
    key = _source_key(settings)
    if key not in _SOURCES:
        _SOURCES[key] = EpisodeWorker.build_source(settings)
        while len(_SOURCES) > MAX_CACHED_SOURCES:
            _SOURCES.popitem(last=False)
    _SOURCES.move_to_end(key)
    return _SOURCES[key]


def _worker_for(token: str, settings_box: list[Any]) -> EpisodeWorker:
    """This process's worker of the run ``token`` (built on its first episode there)."""
    if token in _CACHE:
        _CACHE.move_to_end(token)
        return _CACHE[token][0]
    settings: WorkerSettings = _ray().get(settings_box[0])
    folder = None
    if settings.recordings_tmp is not None:  # the driver's folder may not exist on this node
        folder = Path(tempfile.mkdtemp(prefix="saatt_rec_"))
        settings = dataclasses.replace(settings, recordings_tmp=folder)
    worker = EpisodeWorker(settings, source=_source_for(settings))
    _CACHE[token] = (worker, folder)
    while len(_CACHE) > MAX_CACHED_RUNS:  # the least recently used run's worker goes
        old, (old_worker, old_folder) = _CACHE.popitem(last=False)
        old_worker.close()
        if old_folder is not None:
            shutil.rmtree(old_folder, ignore_errors=True)
    return worker


def _run_one(token: str, settings_box: list[Any], key: EpisodeKey) -> tuple:
    """One episode: ``("done", outcome, rrd bytes or None)`` or ``("init_error", ...)``."""
    try:
        worker = _worker_for(token, settings_box)
    except BaseException as exc:  # noqa: BLE001 - reported to the driver
        return (
            "init_error",
            isinstance(exc, (SaattError, ImportError)),
            f"{type(exc).__name__}: {exc}",
            traceback.format_exc(),
        )
    outcome = worker.run(EpisodeKey(*key))
    data = None
    if outcome.recording is not None:
        data = Path(outcome.recording).read_bytes()
        Path(outcome.recording).unlink(missing_ok=True)
        outcome.recording = None
    return ("done", outcome, data)


# ------------------------------------------------------------------------ the driver
class RayExecutor:
    """Episodes as Ray tasks (see the module docstring).

    ``address``: None starts a private local Ray with ``num_cpus`` CPUs (default: the
    cores); ``auto`` or ``HOST:PORT`` joins a running cluster. ``max_in_flight``: episodes
    submitted at once (default: twice the cluster's CPUs). A Ray session this executor
    started is shut down by :meth:`close`; one already running in the process is reused.
    """

    name = "ray"

    def __init__(
        self,
        address: str | None = None,
        num_cpus: int | None = None,
        max_in_flight: int | None = None,
    ) -> None:
        self.address = check_ray_address(address)
        self.num_cpus = num_cpus
        self.max_in_flight = max_in_flight
        self._started = False
        self._remote: Any = None
        self._lock = threading.Lock()  # runs of a sweep's points may start at once

    def _connect(self) -> Any:
        with self._lock:
            return self._connect_locked()

    def _connect_locked(self) -> Any:
        ray = _ray()
        if not ray.is_initialized():
            if self.address is None:
                from saatt_mj.eval.executors import default_workers

                start_local_ray(self.num_cpus or default_workers())
            else:
                os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
                if is_loopback(self.address):  # a cluster of this machine only: join it there
                    _use_loopback()
                try:
                    ray.init(address=self.address, log_to_driver=False, configure_logging=False)
                except ConnectionError as exc:
                    raise ConfigError(
                        f"--ray-address {self.address}: no Ray cluster there ({exc})"
                    ) from exc
            self._started = True
        if self._remote is None:
            self._remote = ray.remote(num_cpus=1, max_retries=1, retry_exceptions=False)(_run_one)
        return ray

    def _window(self, ray: Any) -> int:
        if self.max_in_flight:
            return max(1, int(self.max_in_flight))
        cpus = int(ray.cluster_resources().get("CPU", 1))
        return max(2, 2 * cpus)

    def run(
        self, settings: WorkerSettings, tasks: Sequence[EpisodeKey], stop: threading.Event
    ) -> Iterator[EpisodeOutcome]:
        if not tasks:
            return
        ray = self._connect()
        settings = _absolute_paths(settings)
        box = [ray.put(settings)]  # nested: a worker fetches it once, not per episode
        token = uuid.uuid4().hex
        pending = list(reversed(tasks))
        in_flight: dict[Any, EpisodeKey] = {}
        window = self._window(ray)
        finished = lost = 0
        try:
            while (pending or in_flight) and not stop.is_set():
                while pending and len(in_flight) < window:
                    key = pending.pop()
                    in_flight[self._remote.remote(token, box, tuple(key))] = key
                ready, _ = ray.wait(list(in_flight), num_returns=1, timeout=0.5)
                for ref in ready:
                    if stop.is_set():
                        return
                    key = in_flight.pop(ref)
                    outcome, was_lost = self._collect(ray, ref, settings, key)
                    if was_lost:
                        lost += 1
                        if finished == 0 and lost >= MAX_EARLY_LOSSES:
                            from saatt_mj.eval.executors import WorkerInitError

                            raise WorkerInitError(
                                f"Ray workers die before finishing any episode "
                                f"({outcome.row['failure_reason']})",
                                "",
                                False,
                            )
                    else:
                        finished += 1
                    yield outcome
        finally:
            for ref in in_flight:  # abandoned (stop, an error, the driver stopped reading)
                try:
                    ray.cancel(ref, force=True)
                except Exception as exc:  # noqa: BLE001 - the task may just have finished
                    print(f"warning: could not cancel a Ray task: {exc!r}", file=sys.stderr)

    def _collect(
        self, ray: Any, ref: Any, settings: WorkerSettings, key: EpisodeKey
    ) -> tuple[EpisodeOutcome, bool]:
        """The outcome of a finished task and whether Ray gave up on it (a lost outcome)."""
        from saatt_mj.eval.executors import WorkerInitError

        try:
            msg = ray.get(ref)
        except ray.exceptions.RayError as exc:
            reason = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
            reason = f"Ray worker lost twice ({type(exc).__name__}: {reason[:200]})"
            return lost_outcome(settings, key, reason), True
        if msg[0] == "init_error":
            _, is_config, text, tb = msg
            raise WorkerInitError(text, tb, is_config)
        _, outcome, data = msg
        if data is not None and settings.recordings_tmp is not None:
            from saatt_mj.eval.store import atomic_write_bytes, episode_name

            path = settings.recordings_tmp / f"{episode_name(*key)}.rrd"
            path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_bytes(path, data)
            outcome.recording = path
        return outcome, False

    def close(self) -> None:
        """Shut down the Ray session this executor started (a reused one stays)."""
        if self._started:
            _ray().shutdown()
            self._started = False
        self._remote = None


def _absolute_paths(settings: WorkerSettings) -> WorkerSettings:
    """Path options made absolute (a Ray worker's working directory is its own)."""
    opts = dict(settings.source_options)
    for k in ("llm_path", "llm_cache"):
        if opts.get(k):
            opts[k] = str(Path(opts[k]).expanduser().resolve())
    return dataclasses.replace(settings, source_options=opts)


__all__ = [
    "LOCAL_RAY_ENV",
    "RayExecutor",
    "check_ray_address",
    "is_loopback",
    "start_local_ray",
]

"""What an executor runs: typed worker settings, episode keys and outcomes, the episode worker.

:class:`WorkerSettings` is everything a worker needs to build its world, hypothesis source
and methods (picklable: it crosses process boundaries); :class:`EpisodeWorker` builds them
once and turns an :class:`EpisodeKey` into an :class:`EpisodeOutcome` (row, trajectory
arrays, decision dicts, recording file). It never writes the run directory: only the
driver (:mod:`saatt_mj.eval.runner`) does.
"""

from __future__ import annotations

import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from saatt_mj import registry
from saatt_mj.episode import ERROR_PREFIX, EpisodeResult, run_episode
from saatt_mj.params import Params
from saatt_mj.types import Decision, Layout, Observation, World

if TYPE_CHECKING:
    from saatt_mj.eval.suite import RunConfig
    from saatt_mj.scenarios.spec import ScenarioSpec


class EpisodeKey(NamedTuple):
    """One episode of a run: scenario name, method name, seed."""

    scenario: str
    method: str
    seed: int


@dataclass(frozen=True)
class WorkerSettings:
    """What every worker builds from (the driver decides it once per run).

    ``specs``: the run's scenarios, loaded once by the driver; ``recordings_tmp``: where
    workers write ``.rrd`` files before the driver moves them into place (None: no
    recordings); ``plugins``: ``module:attribute`` registry tokens to load in a worker.
    """

    suite: str
    backend: str
    params: Params
    specs: dict[str, ScenarioSpec]
    methods: tuple[str, ...]
    hypotheses: str | None  # None: no method of the run takes a hypothesis source
    source_options: dict[str, Any] = field(default_factory=dict)
    recordings_tmp: Path | None = None
    plugins: dict[str, dict[str, str]] = field(default_factory=dict)

    @classmethod
    def from_config(cls, cfg: RunConfig, recordings_tmp: Path | None) -> WorkerSettings:
        from saatt_mj import scenarios

        specs = getattr(cfg, "specs", None) or {}
        if set(specs) != set(cfg.scenario_names):
            specs = {}
            for arg in cfg.scenarios:
                spec = scenarios.load(arg)
                specs[spec.name] = spec
        return cls(
            suite=cfg.suite,
            backend=cfg.backend,
            params=cfg.params,
            specs=dict(specs),
            methods=tuple(cfg.methods),
            hypotheses=cfg.hypotheses if cfg.uses_hypotheses else None,
            source_options=cfg.source_options(),
            recordings_tmp=recordings_tmp,
            plugins=registry.plugin_tokens(),
        )

    def layout(self, key: EpisodeKey) -> Layout:
        return self.specs[key.scenario].sample(key.seed)


@dataclass
class EpisodeOutcome:
    """One finished (or failed) episode, ready for the store.

    ``row``: the episodes.csv row (:meth:`EpisodeResult.csv_row`); ``arrays``: the
    trajectory npz arrays; ``decisions``: one dict per control step; ``recording``: the
    worker's ``.rrd`` file (None: none written).
    """

    key: EpisodeKey
    row: dict[str, Any]
    arrays: dict[str, np.ndarray]
    decisions: list[dict[str, Any]]
    recording: Path | None = None

    @property
    def is_error(self) -> bool:
        return str(self.row.get("failure_reason", "")).startswith(ERROR_PREFIX)

    @classmethod
    def of(cls, key: EpisodeKey, result: EpisodeResult, suite: str, backend: str) -> EpisodeOutcome:
        return cls(
            key=key,
            row=result.csv_row(suite, backend),
            arrays=result.trajectory.arrays(),
            decisions=[d.to_dict() for d in result.decisions],
        )


def lost_outcome(settings: WorkerSettings, key: EpisodeKey, reason: str) -> EpisodeOutcome:
    """The outcome of an episode whose worker vanished (segfault, OOM kill): an error row."""
    result = EpisodeResult.failed(
        settings.layout(key),
        key.method,
        settings.backend,
        settings.params,
        f"{ERROR_PREFIX} {reason}",
    )
    return EpisodeOutcome.of(key, result, settings.suite, settings.backend)


class _Collector:
    """Keeps observations and commands so a crashed episode still has its trajectory, and
    forwards each step to the recorder (a recorder that raises is dropped, with a warning)."""

    def __init__(self, recorder: Any | None) -> None:
        self.recorder = recorder
        self.observations: list[Observation] = []
        self.commands: list[tuple[float, float]] = []
        self.decisions: list[Decision] = []

    def on_reset(self, layout: Layout, obs: Observation, world: World) -> None:
        self.observations = [obs]
        self.commands, self.decisions = [], []
        self._forward("on_reset", layout, obs, world)

    def on_step(self, obs: Observation, decision: Decision, world: World) -> None:
        self.observations.append(obs)
        self.commands.append((decision.command.a, decision.command.omega))
        self.decisions.append(decision)
        self._forward("on_step", obs, decision, world)

    def on_end(self, result: EpisodeResult) -> None:
        self._forward("on_end", result)

    def close(self) -> bool:
        """Close the recorder; whether its file is complete."""
        return self._forward("close")

    def _forward(self, hook: str, *args: Any) -> bool:
        if self.recorder is None:
            return False
        try:
            getattr(self.recorder, hook)(*args)
        except Exception as exc:  # noqa: BLE001 - a broken recorder must not break the episode
            print(f"warning: recorder {hook} failed ({exc!r}); recording dropped", file=sys.stderr)
            self.recorder = None
            return False
        return True


class EpisodeWorker:
    """One worker's world, hypothesis source and methods, built once and reused.

    Building it loads the LLM (when the run uses one), so a model that cannot load stops
    the run before its first episode.
    """

    def __init__(self, settings: WorkerSettings, source: Any | None = None) -> None:
        """``source``: a hypothesis source built by :meth:`build_source` for settings with
        the same ``hypotheses`` and ``source_options`` (shared, e.g. by a sweep's points in
        one Ray worker, so the LLM loads once); None builds one."""
        from saatt_mj.worlds import make_world

        registry.load_plugins(settings.plugins)  # module:attribute entries of the run
        self.settings = settings
        self.world = make_world(settings.backend, settings.params)
        self.source = source if source is not None else self.build_source(settings)
        self.methods = {m: self._make_method(m) for m in settings.methods}

    @staticmethod
    def build_source(settings: WorkerSettings) -> Any | None:
        """The run's hypothesis source (None: no method takes one), its model loaded now:
        one that cannot load is bad input (exit 2), even with a replay cache, never a row
        of navigation failures."""
        from saatt_mj.hypotheses import make_source

        if settings.hypotheses is None:
            return None
        registry.load_plugins(settings.plugins)
        source = make_source(settings.hypotheses, **settings.source_options)
        if registry.source(settings.hypotheses).uses_llm:
            source.warm_up()
        return source

    def _make_method(self, name: str) -> Any:
        from saatt_mj import nav

        return nav.make_method(name, self.settings.params, self.source)

    def run(self, key: EpisodeKey) -> EpisodeOutcome:
        """Run one episode; code that raises gives an ``error:`` outcome, never an exception."""
        from saatt_mj.eval.store import episode_name
        from saatt_mj.recording import EpisodeRecorder

        key = EpisodeKey(*key)
        s = self.settings
        started = time.perf_counter()
        layout = s.layout(key)
        rec_path = None
        recorder = None
        if s.recordings_tmp is not None:
            rec_path = s.recordings_tmp / f"{episode_name(key.scenario, key.method, key.seed)}.rrd"
            try:  # the run writes layout.rbl once itself
                recorder = EpisodeRecorder(rec_path, s.backend, s.params, write_layout=False)
            except Exception as exc:  # noqa: BLE001 - the episode runs without a recording
                print(f"warning: no recording for {rec_path.name}: {exc!r}", file=sys.stderr)
        collector = _Collector(recorder)
        try:
            result = run_episode(self.world, self.methods[key.method], layout, s.params, collector)
            outcome = EpisodeOutcome.of(key, result, s.suite, s.backend)
        except Exception as exc:  # noqa: BLE001 - recorded as an error row, the run goes on
            outcome = self._crashed(key, layout, collector, exc, started)
            self._rebuild(key.method)
        if collector.close() and rec_path is not None and rec_path.exists():
            outcome.recording = rec_path
        return outcome

    def _crashed(
        self,
        key: EpisodeKey,
        layout: Layout,
        collector: _Collector,
        exc: BaseException,
        started: float,
    ) -> EpisodeOutcome:
        s = self.settings
        tb = traceback.extract_tb(exc.__traceback__)
        where = f" at {Path(tb[-1].filename).name}:{tb[-1].lineno}" if tb else ""
        result = EpisodeResult.failed(
            layout,
            key.method,
            s.backend,
            s.params,
            f"{ERROR_PREFIX} {type(exc).__name__}: {exc}{where}",
            observations=collector.observations,
            commands=collector.commands,
            decisions=collector.decisions,
            wall_time_s=time.perf_counter() - started,
        )
        collector.on_end(result)
        return EpisodeOutcome.of(key, result, s.suite, s.backend)

    def _rebuild(self, method: str) -> None:
        """A fresh world and method after an episode raised (their state is unknown)."""
        from saatt_mj.worlds import make_world

        try:
            self.world.close()
        except Exception as exc:  # noqa: BLE001 - the broken world is dropped either way
            print(f"warning: closing the world after a crash failed: {exc!r}", file=sys.stderr)
        self.world = make_world(self.settings.backend, self.settings.params)
        self.methods[method] = self._make_method(method)

    def close(self) -> None:
        self.world.close()

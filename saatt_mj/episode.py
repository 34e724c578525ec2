"""One episode: a world, a method, a layout -> trajectory, decisions, metrics, csv row.

The core loop of the suite (no evaluation machinery): :func:`run_episode` drives a
method in a world until the goal, the step limit or a world failure, and returns an
:class:`EpisodeResult`. :meth:`EpisodeResult.csv_row` is the one place an episodes.csv
row is built, for finished episodes and for episodes whose code raised or whose worker
died (see :meth:`EpisodeResult.failed`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from saatt_mj.errors import SimulationError
from saatt_mj.metrics import compute_metrics
from saatt_mj.metrics.reading import episode_reading, reacting_now
from saatt_mj.nav.progress import stuck_flags
from saatt_mj.params import Params
from saatt_mj.seeding import stream_rng
from saatt_mj.types import Decision, Layout, Method, Observation, Trajectory, World

# failure_reason of an episode whose code raised (or whose worker died): kept out of
# the statistics.
ERROR_PREFIX = "error:"
# failure_reason of an episode that used all ``max_steps`` steps without reaching the goal.
TIMEOUT = "timeout"
STUCK = "stuck"  # timed out while making no progress (issue 13)


class EpisodeObserver(Protocol):
    """Receives every step of an episode (the rerun recorder implements this)."""

    def on_reset(self, layout: Layout, obs: Observation, world: World) -> None: ...

    def on_step(self, obs: Observation, decision: Decision, world: World) -> None: ...

    def on_end(self, result: EpisodeResult) -> None: ...


@dataclass
class EpisodeResult:
    """Everything one episode produced (``wall_time_s``: wall-clock seconds, NaN if unknown)."""

    layout: Layout
    method: str
    backend: str
    trajectory: Trajectory
    decisions: list[Decision]
    metrics: dict[str, float]
    extras: dict[str, float] = field(default_factory=dict)
    failure_reason: str = ""
    wall_time_s: float = 0.0

    @property
    def is_error(self) -> bool:
        """The episode's code raised (or its worker died): not a navigation outcome."""
        return self.failure_reason.startswith(ERROR_PREFIX)

    def csv_row(self, suite: str, backend: str | None = None) -> dict[str, Any]:
        """The episode's episodes.csv row; ``backend`` defaults to the world's name."""
        return {
            "suite": suite,
            "backend": self.backend if backend is None else backend,
            "scenario": self.layout.scenario,
            "method": self.method,
            "seed": self.layout.seed,
            **self.metrics,
            **self.extras,
            "steps": len(self.trajectory.t) - 1,
            "llm_calls": sum(bool(d.llm_called) for d in self.decisions),
            "failure_reason": self.failure_reason,
            "wall_time_s": round(self.wall_time_s, 3),
        }

    @classmethod
    def failed(
        cls,
        layout: Layout,
        method: str,
        backend: str,
        params: Params,
        reason: str,
        *,
        observations: list[Observation] | None = None,
        commands: list[tuple[float, float]] | None = None,
        decisions: list[Decision] | None = None,
        wall_time_s: float = math.nan,
    ) -> EpisodeResult:
        """An episode that did not finish normally: ``reason`` (``error: ...``), the steps it
        made (``observations``/``commands``; none: it stands at the start), success 0."""
        if observations:
            traj = trajectory_from(observations, commands or [], params.env.dt_s)
        else:
            traj = start_trajectory(layout)
        try:
            metrics = compute_metrics(traj, layout, params.env, params.planner)
        except Exception:  # noqa: BLE001 - the code that broke may be the metrics: NaN cells
            metrics = {}
        metrics["success"] = 0.0
        return cls(
            layout=layout,
            method=method,
            backend=backend,
            trajectory=traj,
            decisions=list(decisions or []),
            metrics=metrics,
            failure_reason=reason,
            wall_time_s=wall_time_s,
        )


def end_reason(
    observations: list[Observation],
    layout: Layout,
    params: Params,
    world_failure: str,
    held: str = "",
) -> str:
    """Why the episode stopped, for ``failure_reason`` ("" when it reached its goal).

    A world failure (collision, a wedged chair...) or an exception is kept as is. An
    episode that used every step without reaching the goal is ``"held: <why>"`` when the
    method says it held on purpose (``held``: a group blocks the way, the goal lies in a
    social bubble), ``"stuck"`` when the chair made no progress over the last stuck
    window (:func:`saatt_mj.nav.progress.stuck_flags`), else ``"timeout"``.
    """
    if world_failure:
        return world_failure
    goal = np.asarray(layout.goal, float)
    at_goal = np.linalg.norm(observations[-1].wheelchair.xy - goal) < params.env.goal_tolerance_m
    if not at_goal and len(observations) - 1 >= params.env.max_steps:
        if held:
            return f"held: {held}"
        xs = [o.wheelchair.x for o in observations]
        ys = [o.wheelchair.y for o in observations]
        env = params.env
        stuck = stuck_flags(xs, ys, layout.goal, params.recovery, env.dt_s, env.goal_tolerance_m)
        return STUCK if stuck[-1] else TIMEOUT
    return ""


def run_episode(
    world: World,
    method: Method,
    layout: Layout,
    params: Params,
    observer: EpisodeObserver | None = None,
) -> EpisodeResult:
    """Drive ``method`` in ``world`` from the layout's start until the goal or step limit.

    The episode ends at the goal (within ``goal_tolerance_m``), after ``max_steps``
    steps (``failure_reason = "timeout"``), or when the world reports a failure or raises
    :class:`SimulationError` (its reason is recorded). Other exceptions propagate: the
    runner records them as ``error:`` rows, kept out of the statistics.
    """
    env = params.env
    started = time.perf_counter()
    method.reset(layout, stream_rng(layout.seed, method.name))
    obs = world.reset(layout)
    if observer is not None:
        observer.on_reset(layout, obs, world)
    observations = [obs]
    reacting = [reacting_now(world)]  # ground truth for the reading metrics, per step
    decisions: list[Decision] = []
    commands: list[tuple[float, float]] = []
    failure = ""
    goal = np.asarray(layout.goal, float)
    for _ in range(env.max_steps):
        if np.linalg.norm(obs.wheelchair.xy - goal) < env.goal_tolerance_m:
            break
        try:
            command, decision = method.act(obs)
            obs = world.step(command)
        except SimulationError as exc:  # the world failed: a navigation outcome
            failure = f"{type(exc).__name__}: {exc}"
            break  # (any other exception, e.g. a source's ModelError, is the caller's error row)
        decisions.append(decision)
        commands.append((command.a, command.omega))
        observations.append(obs)
        reacting.append(reacting_now(world))
        if observer is not None:
            observer.on_step(obs, decision, world)
        reason = world.failure_reason()
        if reason:
            failure = reason
            break
    note = getattr(method, "failure_note", None)  # why a method held on purpose (issue 13)
    failure = end_reason(observations, layout, params, failure, note() if note else "")
    traj = trajectory_from(observations, commands, env.dt_s)
    metrics = compute_metrics(traj, layout, env, params.planner)
    if failure:
        metrics["success"] = 0.0
    extras = dict(world.episode_extras())
    stuck = stuck_flags(
        traj.x, traj.y, layout.goal, params.recovery, env.dt_s, env.goal_tolerance_m
    )
    extras["stuck_steps"] = float(stuck.sum())
    recovery = getattr(method, "recovery", None)
    extras["recoveries"] = float(getattr(recovery, "count", 0))
    method_extras = getattr(method, "episode_extras", None)
    if method_extras is not None:
        extras.update(method_extras())
        extras.update(  # against the layout's true intents and groups
            episode_reading(
                [d.to_dict() for d in decisions], layout, observations, reacting, env.dt_s
            )
        )
    result = EpisodeResult(
        layout=layout,
        method=method.name,
        backend=world.name,
        trajectory=traj,
        decisions=decisions,
        metrics=metrics,
        extras=extras,
        failure_reason=failure,
        wall_time_s=time.perf_counter() - started,
    )
    if observer is not None:
        observer.on_end(result)
    return result


def trajectory_from(
    observations: list[Observation], commands: Iterable[tuple[float, float]], dt_s: float
) -> Trajectory:
    """Stack observations into a :class:`Trajectory` (commands padded with NaN at the end)."""
    commands = list(commands)
    n_ped = len(observations[0].pedestrians)
    ped_xy = np.zeros((len(observations), n_ped, 2))
    for k, o in enumerate(observations):
        for j, p in enumerate(o.pedestrians):
            ped_xy[k, j] = (p.x, p.y)
    cmds = np.full((len(observations), 2), math.nan)
    if commands:
        cmds[: len(commands)] = commands
    wc = [o.wheelchair for o in observations]
    return Trajectory(
        t=np.arange(len(observations)) * dt_s,
        x=np.array([w.x for w in wc]),
        y=np.array([w.y for w in wc]),
        theta=np.array([w.theta for w in wc]),
        v=np.array([w.v for w in wc]),
        omega=np.array([w.omega for w in wc]),
        ped_xy=ped_xy,
        cmd_a=cmds[:, 0],
        cmd_omega=cmds[:, 1],
    )


def start_trajectory(layout: Layout) -> Trajectory:
    """A one-step trajectory at the layout's start (an episode that never stepped)."""
    sx, sy, sth = layout.start
    peds = np.array([p.state_at(0.0)[0] for p in layout.pedestrians], float).reshape(
        1, len(layout.pedestrians), 2
    )
    z = np.zeros(1)
    return Trajectory(
        t=z.copy(),
        x=np.array([sx]),
        y=np.array([sy]),
        theta=np.array([sth]),
        v=z.copy(),
        omega=z.copy(),
        ped_xy=peds,
        cmd_a=np.full(1, np.nan),
        cmd_omega=np.full(1, np.nan),
    )

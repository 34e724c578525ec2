"""Run one episode: a world, a method, a layout -> trajectory, decisions, metrics."""

from __future__ import annotations

import math
import time
import zlib
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from saatt_mj.errors import SaattError
from saatt_mj.metrics import compute_metrics
from saatt_mj.metrics.reading import reading_scores
from saatt_mj.nav.progress import stuck_flags
from saatt_mj.params import Params
from saatt_mj.types import Decision, Layout, Method, Observation, Trajectory, World


class EpisodeObserver(Protocol):
    """Receives every step of an episode (the rerun recorder implements this)."""

    def on_reset(self, layout: Layout, obs: Observation, world: World) -> None: ...

    def on_step(self, obs: Observation, decision: Decision, world: World) -> None: ...

    def on_end(self, result: EpisodeResult) -> None: ...


@dataclass
class EpisodeResult:
    """Everything one episode produced."""

    layout: Layout
    method: str
    backend: str
    trajectory: Trajectory
    decisions: list[Decision]
    metrics: dict[str, float]
    extras: dict[str, float] = field(default_factory=dict)
    failure_reason: str = ""
    wall_time_s: float = 0.0

    def row(self) -> dict[str, Any]:
        """The episode's episodes.csv row (without suite/backend keys)."""
        return {
            "scenario": self.layout.scenario,
            "method": self.method,
            "seed": self.layout.seed,
            **self.metrics,
            **self.extras,
            "steps": len(self.trajectory.t) - 1,
            "llm_calls": sum(d.llm_called for d in self.decisions),
            "failure_reason": self.failure_reason,
            "wall_time_s": round(self.wall_time_s, 3),
        }


def method_rng(seed: int, stream: str) -> np.random.Generator:
    """A generator derived from the episode seed for one named stream of randomness."""
    return np.random.default_rng([int(seed), zlib.crc32(stream.encode())])


def run_episode(
    world: World,
    method: Method,
    layout: Layout,
    params: Params,
    observer: EpisodeObserver | None = None,
) -> EpisodeResult:
    """Drive ``method`` in ``world`` from the layout's start until the goal or step limit.

    The episode ends at the goal (within ``goal_tolerance_m``), after ``max_steps``
    steps, or when the world reports a failure (its reason is recorded).
    """
    env = params.env
    started = time.perf_counter()
    method.reset(layout, method_rng(layout.seed, method.name))
    obs = world.reset(layout)
    if observer is not None:
        observer.on_reset(layout, obs, world)
    observations = [obs]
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
        except SaattError as exc:
            failure = f"{type(exc).__name__}: {exc}"
            break
        decisions.append(decision)
        commands.append((command.a, command.omega))
        observations.append(obs)
        if observer is not None:
            observer.on_step(obs, decision, world)
        reason = world.failure_reason()
        if reason:
            failure = reason
            break
    traj = trajectory_from(observations, commands, env.dt_s)
    metrics = compute_metrics(traj, layout, env, params.planner)
    if failure:
        metrics["success"] = 0.0
    stuck = stuck_flags(traj.x, traj.y, layout.goal, params.recovery, env.dt_s, env.goal_tolerance_m)
    if not failure and not metrics["success"]:
        # Ended at the step limit: say why (H-runner's "timeout", refined by issue 13).
        note = getattr(method, "failure_note", None)
        held = note() if note is not None else ""
        failure = f"held: {held}" if held else ("stuck" if stuck[-1] else "timeout")
    extras = dict(world.episode_extras())
    extras["stuck_steps"] = float(stuck.sum())
    recovery = getattr(method, "recovery", None)
    extras["recoveries"] = float(getattr(recovery, "count", 0))
    method_extras = getattr(method, "episode_extras", None)
    if method_extras is not None:
        extras.update(method_extras())
        extras.update(
            reading_scores(
                (d.to_dict(with_scores=False) for d in decisions),
                {p.id: p.behaviour for p in layout.pedestrians},  # true intents
                layout.groups,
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
    observations: list[Observation], commands: list[tuple[float, float]], dt_s: float
) -> Trajectory:
    """Stack observations into a :class:`Trajectory` (commands padded with NaN at the end)."""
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

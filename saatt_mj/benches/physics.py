"""Throughput of the MuJoCo world: raw MuJoCo, through dm_control, and whole episodes.

``measure()`` returns the ``bench`` fields of issue 3:

* ``mujoco_raw_steps_per_s``: plain ``mujoco.mj_step(model, data)`` calls in a Python
  loop on the compiled scenario C model, from the very states the composer environment
  passes through (wheels at a 1 m/s cruise, the pedestrian walking): the state at the
  start of each control step's physics (inputs set) is recorded once and replayed raw,
  ``n_sub`` steps from each, only the stepping timed.
* ``mujoco_task_steps_per_s``: physics steps per second through the dm_control
  composer environment (``env.step``) over those control steps.
* ``mujoco_overhead_ratio``: task / raw (1.0: no cost beyond the physics itself).
* ``mujoco_world_step_ratio_B`` / ``_C`` (and ``mujoco_world_step_ratio``, the lower):
  ``MujocoWorld.step`` (adapter, environment, validity checks, observation building)
  against the raw replay of its own states, driven by the commands of an A* episode
  of that scenario (seed 0).
* ``mujoco_raw_rest_steps_per_s`` / ``mujoco_overhead_ratio_rest_start``: the earlier
  raw figure, ``mj_step`` from the reset state with the pedestrians standing still (a
  cheaper physics state than the environment's: walking pedestrians, a moving chair),
  and the task over it.
* ``mujoco_episode_rtf``: simulated seconds per wall-clock second of whole episodes
  of A* in scenario C (navigation method and observation building included).

Raw and stepped windows are interleaved so that both see the same machine load; a
ratio is the median over ``repeats`` of the per-window ratios, a throughput the best
window (the development machine is shared).
"""

from __future__ import annotations

import statistics
import time
from typing import Any

import mujoco
import numpy as np

from saatt_mj.params import Params
from saatt_mj.physics.options import PhysicsOptions


def _layout(scenario: str, seed: int):
    from saatt_mj.scenarios import load

    return load(scenario).sample(seed)


def episode_method(params: Params) -> Any:
    """The A* method of the episode figures."""
    from saatt_mj.nav import make_method

    return make_method("astar", params)


def _recorded_states(task, model, run) -> list[np.ndarray]:
    """The full integration state at the start of every control step's physics in ``run()``."""
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    size = mujoco.mj_stateSize(model, spec)
    states: list[np.ndarray] = []

    def record(data) -> None:
        state = np.empty(size)
        mujoco.mj_getState(model, data, state, spec)
        states.append(state)

    task.physics_start_hook = record
    try:
        run()
    finally:
        task.physics_start_hook = None
    return states


def _replay_raw_s(model, states: list[np.ndarray], n_sub: int) -> float:
    """Seconds of ``n_sub`` raw ``mj_step`` calls from each state (setting it untimed)."""
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    data = mujoco.MjData(model)
    step, clock, total = mujoco.mj_step, time.perf_counter, 0.0
    for state in states:
        mujoco.mj_setState(model, data, state, spec)
        t0 = clock()
        for _ in range(n_sub):
            step(model, data)
        total += clock() - t0
    return total


def _timed_s(run) -> float:
    t0 = time.perf_counter()
    run()
    return time.perf_counter() - t0


def world_step_ratio(
    scenario: str, seed: int = 0, repeats: int = 5, options: PhysicsOptions | None = None
) -> float:
    """``MujocoWorld.step`` over the raw replay of its states (see the module docstring)."""
    from saatt_mj.episode import run_episode
    from saatt_mj.physics.world import MujocoWorld

    params = Params()
    layout = _layout(scenario, seed)
    world = MujocoWorld(params, options or PhysicsOptions())
    result = run_episode(world, episode_method(params), layout, params)
    commands = [d.command for d in result.decisions]

    def run() -> None:
        world.reset(layout)
        for command in commands:
            world.step(command)

    task = world.task
    model = world.physics.model.ptr
    n_sub = task.mujoco_steps_per_control_step
    states = _recorded_states(task, model, run)
    ratios = []
    for _ in range(repeats):
        raw_s = _replay_raw_s(model, states, n_sub)
        ratios.append(raw_s / _timed_s(run))
    world.close()
    return statistics.median(ratios)


def measure(
    scenario: str = "C",
    seed: int = 0,
    control_steps: int = 40,
    repeats: int = 5,
    episodes: int = 3,
    options: PhysicsOptions | None = None,
) -> dict[str, Any]:
    """Throughput figures of the MuJoCo world (see the module docstring)."""
    from saatt_mj.episode import run_episode
    from saatt_mj.physics.world import MujocoWorld, make_environment

    params = Params()
    options = options or PhysicsOptions()
    layout = _layout(scenario, seed)
    env = make_environment(layout, options, seed=0, control_timestep_s=params.env.dt_s)
    task = env.task
    n_sub = task.mujoco_steps_per_control_step
    wc = task.wheelchair
    cruise = np.full(2, 1.0 / wc.wheel_radius_m)
    n_phys = control_steps * n_sub

    # Raw MuJoCo and the composer environment, interleaved so that both see the same
    # machine load: the same compiled model, the same states, the same wheel command.
    def run_env() -> None:
        env.reset()
        for _ in range(control_steps):
            env.step(cruise)

    model = env.physics.model.ptr
    states = _recorded_states(task, model, run_env)
    replay_best = task_best = 0.0
    overhead = []
    for _ in range(repeats):
        raw_s = _replay_raw_s(model, states, n_sub)
        task_s = _timed_s(run_env)
        replay_best = max(replay_best, n_phys / raw_s)
        task_best = max(task_best, n_phys / task_s)
        overhead.append(raw_s / task_s)

    # The earlier raw figure: from the reset state, pedestrians standing still.
    env.reset()
    start = mujoco.MjData(model)
    mujoco.mj_copyData(start, model, env.physics.data.ptr)
    wheel_idx = task.wheel_ctrl_indices
    raw_best = nstep_best = rest_task_best = 0.0
    for _ in range(repeats):
        for use_nstep in (False, True):
            data = mujoco.MjData(model)
            mujoco.mj_copyData(data, model, start)
            data.ctrl[wheel_idx] = cruise
            step = mujoco.mj_step
            t0 = time.perf_counter()
            if use_nstep:
                step(model, data, n_phys)
            else:
                for _ in range(n_phys):
                    step(model, data)
            rate = n_phys / (time.perf_counter() - t0)
            if use_nstep:
                nstep_best = max(nstep_best, rate)
            else:
                raw_best = max(raw_best, rate)
        rest_task_best = max(rest_task_best, n_phys / _timed_s(run_env))
    env.close()
    world_ratios = {s: world_step_ratio(s, seed, repeats, options) for s in ("B", "C")}

    # Whole episodes.
    world = MujocoWorld(params, options)
    sim_s = wall_s = 0.0
    method_name = ""
    episode_walls = []
    for k in range(episodes):
        method = episode_method(params)
        method_name = method.name
        result = run_episode(world, method, _layout(scenario, seed + k), params)
        sim_s += float(result.trajectory.t[-1])
        wall_s += result.wall_time_s
        episode_walls.append(round(result.wall_time_s, 3))
    world.close()
    return {
        "mujoco_raw_steps_per_s": round(replay_best, 1),
        "mujoco_task_steps_per_s": round(task_best, 1),
        "mujoco_overhead_ratio": round(round(task_best, 1) / round(replay_best, 1), 3),
        "mujoco_overhead_ratio_median": round(statistics.median(overhead), 3),
        "mujoco_world_step_ratio": round(min(world_ratios.values()), 3),
        **{f"mujoco_world_step_ratio_{s}": round(r, 3) for s, r in world_ratios.items()},
        "mujoco_raw_rest_steps_per_s": round(raw_best, 1),
        "mujoco_overhead_ratio_rest_start": round(rest_task_best / raw_best, 3),
        "mujoco_episode_rtf": round(sim_s / wall_s, 2) if wall_s > 0 else float("nan"),
        "mujoco_raw_nstep_steps_per_s": round(nstep_best, 1),
        "mujoco_physics_timestep_s": float(options.timestep_s),
        "mujoco_episode_method": method_name,
        "mujoco_episode_wall_s": episode_walls,
    }


if __name__ == "__main__":
    import json

    print(json.dumps(measure(), indent=2))

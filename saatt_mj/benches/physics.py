"""Throughput of the MuJoCo world: raw MuJoCo, through dm_control, and whole episodes.

``measure()`` returns the ``bench`` fields of issue 3:

* ``mujoco_raw_steps_per_s``: plain ``mujoco.mj_step(model, data)`` calls in a Python
  loop on the compiled scenario C model, wheels at a 1 m/s cruise.
* ``mujoco_task_steps_per_s``: physics steps per second through the dm_control
  composer environment of the same model and the same wheel command.
* ``mujoco_overhead_ratio``: task / raw.
* ``mujoco_episode_rtf``: simulated seconds per wall-clock second of whole episodes
  of A* in scenario C (navigation method and observation building included).

Each throughput is the best of ``repeats`` windows (the development machine is shared).
"""

from __future__ import annotations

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
    # machine load: the same compiled model, initial state and wheel command.
    env.reset()
    model = env.physics.model.ptr
    start = mujoco.MjData(model)
    mujoco.mj_copyData(start, model, env.physics.data.ptr)
    wheel_idx = task.wheel_ctrl_indices
    raw_best = nstep_best = task_best = 0.0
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
        env.reset()
        t0 = time.perf_counter()
        for _ in range(control_steps):
            env.step(cruise)
        task_best = max(task_best, n_phys / (time.perf_counter() - t0))
    env.close()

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
        "mujoco_raw_steps_per_s": round(raw_best, 1),
        "mujoco_task_steps_per_s": round(task_best, 1),
        "mujoco_overhead_ratio": round(task_best / raw_best, 3),
        "mujoco_episode_rtf": round(sim_s / wall_s, 2) if wall_s > 0 else float("nan"),
        "mujoco_raw_nstep_steps_per_s": round(nstep_best, 1),
        "mujoco_physics_timestep_s": float(options.timestep_s),
        "mujoco_episode_method": method_name,
        "mujoco_episode_wall_s": episode_walls,
    }


if __name__ == "__main__":
    import json

    print(json.dumps(measure(), indent=2))

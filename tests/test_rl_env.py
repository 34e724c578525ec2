"""Gymnasium views of the task: registered on import, check_env clean, semantics (17.9)."""

from __future__ import annotations

import math
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import saatt_mj  # noqa: F401  (registers the environments)


def _checked(env, **kw) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, **kw)
    return [str(w.message) for w in caught]


@pytest.mark.parametrize(("scenario", "world"), [("B", "2d"), ("D_crowd", "2d"), ("C", "mujoco")])
def test_make_and_check_env(scenario, world):
    env = gymnasium.make("saatt_mj/SocialNav-v0", scenario=scenario, world=world)
    assert _checked(env) == []  # not even check_env's recommendations
    env.close()


def test_seeded_resets_and_layouts():
    env = gymnasium.make("saatt_mj/SocialNav-v0", scenario="C", world="2d")
    o1, i1 = env.reset(seed=5)
    o2, i2 = env.reset(seed=5)
    assert np.array_equal(o1, o2) and i1["layout_seed"] == i2["layout_seed"]
    o3, i3 = env.reset(seed=6)
    assert i3["layout_seed"] != i1["layout_seed"] and not np.array_equal(o1, o3)
    _, fixed = env.reset(options={"layout_seed": 3})
    assert fixed["layout_seed"] == 3
    env.close()
    pinned = gymnasium.make("saatt_mj/SocialNav-v0", scenario="C", world="2d", layout_seed=4)
    assert pinned.reset(seed=0)[1]["layout_seed"] == pinned.reset(seed=1)[1]["layout_seed"] == 4


def _steer(obs: np.ndarray) -> np.ndarray:
    """Drive at the goal: turn towards its bearing (chair frame), accelerate to ~1 m/s."""
    v, gx, gy = obs[0], obs[2], obs[3]
    return np.array([np.clip(1.0 - v, -1, 1), np.clip(2.0 * math.atan2(gy, gx), -1, 1)])


def test_reaching_the_goal_terminates_with_the_bonus():
    env = gymnasium.make("saatt_mj/SocialNav-v0", scenario="A", world="2d", layout_seed=0)
    obs, info = env.reset(seed=0)
    start = info["distance_to_goal_m"]
    total, terminated, truncated = 0.0, False, False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(_steer(obs))
        total += reward
    assert terminated and not truncated and info["distance_to_goal_m"] < 0.5
    assert total == pytest.approx(start - info["distance_to_goal_m"] + 10.0, abs=1e-6)


def test_time_limit_truncates():
    env = gymnasium.make("saatt_mj/SocialNav-v0", scenario="A", world="2d", max_steps=5)
    env.reset(seed=0)
    flags = [env.step(np.zeros(2))[2:4] for _ in range(5)]
    assert flags[-1] == (False, True) and all(f == (False, False) for f in flags[:-1])


def test_action_scaling():
    env = gymnasium.make("saatt_mj/SocialNav-v0", scenario="A", world="2d").unwrapped
    assert env.command([0, 0]).a == 0.0 and env.command([0, 0]).omega == 0.0
    assert env.command([-1, -1]).a == env.params.pursuit.a_min_mps2
    assert env.command([1, 1]).a == env.params.pursuit.a_max_mps2
    assert env.command([5, 1]).omega == env.params.env.omega_max_radps  # clipped


def test_wheels_env_terminal_goal_is_terminated():
    env = gymnasium.make("saatt_mj/SocialNavWheels-v0", scenario="A", layout_seed=0)
    _checked(env, skip_render_check=True)  # passes (shimmy's specs are unbounded: warnings)
    env.reset(seed=0)
    hi = env.action_space.high
    terminated = truncated = False
    while not (terminated or truncated):  # both wheels at half speed: straight ahead
        _, reward, terminated, truncated, info = env.step(0.5 * hi)
    assert terminated and not truncated and reward == 1.0  # dm_env discount 0 at the goal
    assert info["timestep.discount"] == 0.0
    env.close()
    short = gymnasium.make("saatt_mj/SocialNavWheels-v0", scenario="C", time_limit_s=0.3)
    short.reset(seed=0)
    out = [short.step(np.zeros(2))[2:4] for _ in range(3)]
    assert out[-1] == (False, True)  # time limit: truncated, not terminated
    short.close()

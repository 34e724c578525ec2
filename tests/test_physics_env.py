"""dm_env conformance of the composer task (dm_env.test_utils.EnvironmentTestMixin)."""

from __future__ import annotations

import unittest

import numpy as np
from dm_env import test_utils

from saatt_mj.physics.world import make_environment
from saatt_mj.scenarios import load


class ScenarioCEnvironmentTest(test_utils.EnvironmentTestMixin, unittest.TestCase):
    """Scenario C (one crossing pedestrian); episodes end by the 1.5 s time limit."""

    def make_object_under_test(self):
        return make_environment(load("C").sample(0), seed=0, time_limit_s=1.5)

    def make_action_sequence(self):
        spec = self.environment.action_spec()
        rng = np.random.default_rng(0)
        for _ in range(40):
            yield rng.uniform(spec.minimum, spec.maximum)


class ScenarioBEnvironmentTest(test_utils.EnvironmentTestMixin, unittest.TestCase):
    """Scenario B (two pedestrians); episodes end when the goal is reached or after 1 s."""

    def make_object_under_test(self):
        return make_environment(
            load("B").sample(1), seed=1, time_limit_s=1.0, terminate_at_goal=True
        )


def test_observation_and_action_specs() -> None:
    env = make_environment(load("B").sample(0), seed=0)
    obs_spec = env.observation_spec()
    assert set(obs_spec) == {"wheelchair/state", "pedestrian_0/pose", "pedestrian_1/pose"}
    assert obs_spec["wheelchair/state"].shape == (16,)
    assert obs_spec["pedestrian_0/pose"].shape == (3,)
    action = env.action_spec()
    assert action.shape == (2,)
    assert np.all(action.maximum > 8.8)  # 1.5 m/s on 0.17 m wheels
    timestep = env.reset()
    assert timestep.first()
    state = timestep.observation["wheelchair/state"]
    layout = env.task.layout
    assert np.allclose(state[:2], layout.start[:2], atol=1e-9)
    env.close()


def test_discount_is_zero_at_the_terminal_goal_and_one_at_the_time_limit() -> None:
    """dm_env: a terminal state has discount 0; a time-limit end (truncation) keeps 1."""
    layout = load("C").sample(0)
    # a tolerance that covers the room: the first step already lies inside the goal
    env = make_environment(
        layout, seed=0, time_limit_s=1.0, terminate_at_goal=True, goal_tolerance_m=100.0
    )
    env.reset()
    ts = env.step(np.zeros(2))
    assert ts.last() and ts.reward == 1.0 and ts.discount == 0.0
    env.close()
    env = make_environment(layout, seed=0, time_limit_s=0.3, terminate_at_goal=True)
    ts = env.reset()
    discounts = []
    while not ts.last():
        ts = env.step(np.zeros(2))
        discounts.append(ts.discount)
    assert discounts == [1.0, 1.0, 1.0]  # ended by the time limit, far from the goal
    env.close()

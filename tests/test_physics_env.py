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


def _run(env, actions, lean: bool) -> list:
    """TimeSteps of ``actions`` (resetting after a LAST), composer's step if not ``lean``."""
    out = [env.reset()]
    for action in actions:
        if not lean:
            env._lean = False  # composer's own loop (reset turns it back on)
        out.append(env.step(action))
    return out


def test_lean_step_gives_composer_steps_timesteps() -> None:
    """The lean step (one fused substep without composer's loop) returns what composer's
    ``Environment.step`` returns: observations, reward, discount, step type, resets."""
    rng = np.random.default_rng(3)
    layout = load("B").sample(0)
    envs = [make_environment(layout, seed=0, time_limit_s=0.75) for _ in range(2)]
    assert envs[0].reset() and envs[0].lean
    spec = envs[0].action_spec()
    actions = [rng.uniform(spec.minimum, spec.maximum) for _ in range(20)]  # two episodes
    lean, plain = _run(envs[0], actions, True), _run(envs[1], actions, False)
    for a, b in zip(lean, plain, strict=True):
        assert (a.step_type, a.reward, a.discount) == (b.step_type, b.reward, b.discount)
        assert a.observation.keys() == b.observation.keys()
        for key, value in a.observation.items():
            np.testing.assert_array_equal(value, b.observation[key], err_msg=key)
    assert sum(ts.last() for ts in lean) == 2
    for env in envs:
        env.close()


def test_lean_step_raises_dm_controls_physics_error() -> None:
    """A warning counted during the last substep: the same PhysicsError message as
    dm_control's ``Physics.check_invalid_state``."""
    import pytest
    from dm_control.rl.control import PhysicsError

    from saatt_mj.physics.world import _raise_new_warnings

    env = make_environment(load("C").sample(0), seed=0)
    env.reset()
    physics = env.physics
    counts = physics.data.warning.number
    before = counts.tolist()
    with pytest.raises(PhysicsError) as theirs, physics.check_invalid_state():
        counts[[1, 3]] += 1
    with pytest.raises(PhysicsError) as ours:
        _raise_new_warnings(physics, before, counts.tolist())
    assert str(ours.value) == str(theirs.value) and "mjWARN_" in str(ours.value)
    _raise_new_warnings(physics, counts.tolist(), counts.tolist())  # nothing new: no error
    env.close()

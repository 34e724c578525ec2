"""Articulated pedestrians inside the MuJoCo world, and facing in both worlds' observations."""

import math

import numpy as np

from saatt_mj.episode import run_episode
from saatt_mj.nav import make_method
from saatt_mj.params import Params, params_from_dict
from saatt_mj.scenarios import load
from saatt_mj.worlds import make_world


def _facing_each_other(obs) -> bool:
    a, b = obs.pedestrians
    to_b = math.atan2(b.y - a.y, b.x - a.x)
    return math.cos(a.yaw - to_b) > 0.98 and math.cos(b.yaw - (to_b + math.pi)) > 0.98


def test_conversing_pair_faces_each_other_and_back_to_back_pair_away_in_both_worlds():
    params = Params()
    for backend in ("2d", "mujoco"):
        world = make_world(backend, params)
        obs = world.reset(load("B").sample(3))
        assert _facing_each_other(obs)
        assert all(p.head_yaw is not None for p in obs.pedestrians)
        obs = world.reset(load("B_back").sample(3))
        a, b = obs.pedestrians
        to_b = math.atan2(b.y - a.y, b.x - a.x)
        assert math.cos(a.yaw - to_b) < -0.98
        world.close()


def test_articulated_pedestrians_run_a_crowd_episode_without_failure():
    params = params_from_dict({"env": {"articulated_pedestrians": True, "max_steps": 60}})
    world = make_world("mujoco", params)
    layout = load("D_crowd").sample(0)
    result = run_episode(world, make_method("astar", params), layout, params)
    # no physics failure: the 60-step episode ends at the step limit (issue 13's reasons)
    assert result.failure_reason in ("", "timeout", "stuck")
    assert len(result.trajectory.t) == 61
    # the posed bodies are really in the physics: segments of every person are above the floor
    physics = world.physics
    heights = [physics.bind(p.root_body).xpos[2] for p in world.task.pedestrians]
    assert np.all(np.asarray(heights) > 0.5)
    world.close()

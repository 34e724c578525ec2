"""Reactive pedestrian behaviours (scenarios.motion) and the issue-8 scenarios."""

import math

import numpy as np
import pytest

from saatt_mj.scenarios import load
from saatt_mj.scenarios.motion import RUSH_FACTOR, YIELD_PATIENCE_S, PedestrianMotion
from saatt_mj.types import PedestrianScript


def _walker(behaviour: str) -> PedestrianMotion:
    script = PedestrianScript(0, ((0.0, 5.0), (10.0, 5.0)), speed_mps=1.0, behaviour=behaviour)
    return PedestrianMotion(script, wheelchair_radius_m=0.4)


def _speeds(motion: PedestrianMotion, chair_xy, steps: int) -> list[float]:
    out = []
    for k in range(steps):
        motion.step(k * 0.1, 0.1, np.asarray(chair_xy(k), float))
        out.append(float(np.linalg.norm(motion.velocity)))
    return out


def test_constant_velocity_ignores_the_chair():
    speeds = _speeds(_walker("constant_velocity"), lambda k: (2.0, 5.0), 20)
    assert speeds == pytest.approx([1.0] * 20)


def test_yielding_pedestrian_slows_and_stops_when_the_chair_is_close_ahead():
    motion = _walker("yield")
    far = _speeds(motion, lambda k: (9.5, 9.5), 5)  # far away, not close
    assert far[-1] == pytest.approx(1.0)
    near = _speeds(motion, lambda k: (motion.position[0] + 1.5, 5.0), 15)
    assert near[-1] < 0.05 and all(b <= a + 1e-12 for a, b in zip(near, near[1:], strict=False))


def test_yielding_pedestrian_walks_on_after_its_patience():
    motion = _walker("yield")
    steps = int(YIELD_PATIENCE_S / 0.1) + 40
    speeds = _speeds(motion, lambda k: (motion.position[0] + 1.5, 5.0), steps)
    assert min(speeds) < 0.05 and speeds[-1] > 0.9


def test_chair_behind_a_yielding_pedestrian_does_not_stop_it():
    motion = _walker("yield")
    speeds = _speeds(motion, lambda k: (motion.position[0] - 1.2, 5.0), 15)
    assert speeds[-1] == pytest.approx(1.0)


def test_rushing_pedestrian_speeds_up_when_the_chair_is_close_ahead():
    motion = _walker("rush")
    speeds = _speeds(motion, lambda k: (motion.position[0] + 2.5, 5.0), 30)
    assert speeds[-1] > 1.4 and speeds[-1] <= RUSH_FACTOR + 1e-9


def test_motion_matches_the_script_for_constant_velocity():
    script = PedestrianScript(0, ((1.0, 1.0), (4.0, 5.0)), speed_mps=0.5, start_delay_s=0.3)
    motion = PedestrianMotion(script)
    for k in range(40):
        motion.step(k * 0.1, 0.1, np.array([9.0, 9.0]))
        p, _ = script.state_at((k + 1) * 0.1)
        assert motion.position == pytest.approx(p, abs=1e-9)


def test_new_scenarios_have_what_they_promise():
    for seed in range(10):
        back = load("B_back").sample(seed)
        assert back.groups == ()
        a, b = back.pedestrians
        to_b = math.atan2(
            b.waypoints[0][1] - a.waypoints[0][1], b.waypoints[0][0] - a.waypoints[0][0]
        )
        # back to back: each faces away from the other
        assert abs(math.cos(a.facing_rad - to_b) + 1.0) < 1e-9
        assert load("C_yield").sample(seed).pedestrians[0].behaviour == "yield"
        assert load("C_rush").sample(seed).pedestrians[0].behaviour == "rush"
        crowd = load("D_crowd").sample(seed)
        assert 8 <= len(crowd.pedestrians) <= 12 and len(crowd.groups) == 1
        assert {p.behaviour for p in crowd.pedestrians} <= {"constant_velocity", "yield", "rush"}
        walkers = [p for p in crowd.pedestrians if p.speed_mps > 0]
        assert all(len(p.waypoints) > 10 for p in walkers)  # they keep walking back and forth


def test_a_walker_is_seen_walking_from_the_first_observation():
    """A walker without a start delay covers speed * dt in the first step: at reset it
    is seen walking (the script's own state at t = 0), not standing; a delayed one stands."""
    from saatt_mj.world2d import World2D

    walker = PedestrianScript(0, ((1.0, 5.0), (9.0, 5.0)), speed_mps=1.2)
    delayed = PedestrianScript(1, ((1.0, 7.0), (9.0, 7.0)), speed_mps=1.2, start_delay_s=2.0)
    assert np.allclose(PedestrianMotion(walker).velocity, (1.2, 0.0))
    assert np.allclose(PedestrianMotion(delayed).velocity, (0.0, 0.0))
    layout = load("C").sample(0)
    obs = World2D().reset(layout)
    for p, script in zip(obs.pedestrians, layout.pedestrians, strict=True):
        _, v = script.state_at(0.0)
        assert (p.vx, p.vy) == pytest.approx(tuple(v))
        if script.speed_mps > 0 and script.start_delay_s <= 0:
            assert math.hypot(p.vx, p.vy) == pytest.approx(script.speed_mps)

"""Behaviour of MujocoWorld on hand-placed scenes: drive, turn, contact, determinism, failure."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from saatt_mj.episode import run_episode
from saatt_mj.errors import ConfigError, SimulationError
from saatt_mj.params import Params
from saatt_mj.physics import MujocoWorld, PhysicsOptions
from saatt_mj.scenarios import load
from saatt_mj.types import Command, Layout, PedestrianScript
from saatt_mj.world2d import World2D

PARAMS = Params()


def _layout(start=(1.0, 5.0, 0.0), goal=(9.5, 5.0), peds=(), seed=0) -> Layout:
    return Layout("test", seed, 10.0, 10.0, start, goal, tuple(peds))


def _drive(world: MujocoWorld, commands) -> list:
    return [world.step(c) for c in commands]


@pytest.fixture(scope="module")
def world():
    w = MujocoWorld(PARAMS)
    yield w
    w.close()


def test_straight_5m_at_1mps_drifts_less_than_5cm(world: MujocoWorld) -> None:
    world.reset(_layout(start=(1.0, 5.0, 0.0)))
    obs = None
    # accelerate to 1.0 m/s (a = 1 m/s^2 for 1 s), then hold until 5 m are covered
    for k in range(100):
        obs = world.step(Command(1.0 if k < 10 else 0.0, 0.0))
        if obs.wheelchair.x >= 6.0:
            break
    assert obs.wheelchair.x >= 6.0
    assert abs(obs.wheelchair.y - 5.0) < 0.05
    assert abs(obs.wheelchair.v - 1.0) < 0.05
    assert world.failure_reason() is None


def test_reaches_top_speed_1_5mps(world: MujocoWorld) -> None:
    world.reset(_layout(start=(0.8, 5.0, 0.0)))
    obs = _drive(world, [Command(1.0, 0.0)] * 30)
    speeds = [o.wheelchair.v for o in obs]
    assert max(speeds) >= 1.45
    assert abs(speeds[-1] - 1.5) < 0.05


def test_turns_in_place_at_1radps_within_10_percent(world: MujocoWorld) -> None:
    world.reset(_layout(start=(5.0, 5.0, 0.0)))
    obs = _drive(world, [Command(0.0, 1.0)] * 40)
    omegas = np.array([o.wheelchair.omega for o in obs[10:]])
    assert abs(omegas.mean() - 1.0) < 0.1
    # yaw actually advanced by about 1 rad/s x 3 s
    thetas = np.unwrap([o.wheelchair.theta for o in obs])
    assert abs((thetas[-1] - thetas[10]) / 3.0 - 1.0) < 0.1
    # in place: the axle midpoint stays put
    assert math.hypot(obs[-1].wheelchair.x - 5.0, obs[-1].wheelchair.y - 5.0) < 0.05


def test_a_chair_driven_into_a_wall_backs_off_and_turns_away(world: MujocoWorld) -> None:
    """Driven at the north wall at 1.5 m/s, the chair stops there while the drive's
    commanded speed stays at 1.5 (a = k_v (v_ref - v) = 0 at v = 0 holds it). The
    back-off recovery brakes while it turns on the spot, so it turns and drives clear;
    holding the command instead keeps it pressed there, unable to turn."""
    from saatt_mj.nav.progress import BackOff

    layout = _layout(start=(5.0, 8.2, math.radians(80.0)), goal=(5.0, 5.0))
    for recover in (False, True):
        obs = world.reset(layout)
        for _ in range(25):
            obs = world.step(Command(1.0, 0.0))
        assert obs.wheelchair.y > 9.45 and abs(obs.wheelchair.v) < 0.05  # at the wall
        pressed = obs.wheelchair
        backing = BackOff(PARAMS, enabled=True)
        for _ in range(150):  # stuck after 5 s, then at most 40 steps of back-off
            step = backing.step(obs) if recover else None
            if recover and step is None and backing.count:
                break  # the back-off is over
            obs = world.step(step[0] if step else Command(0.0, 1.0))
        turned = abs(math.remainder(obs.wheelchair.theta - pressed.theta, math.tau))
        if recover:
            assert backing.count == 1
            assert turned > math.radians(90.0)  # it faces the room
            assert obs.wheelchair.y < pressed.y - 0.1  # and drives back into it
        else:
            assert turned < math.radians(10.0)  # an omega command alone cannot turn it
    assert world.failure_reason() is None


def test_a_chair_facing_a_wall_at_its_start_turns_on_the_spot_first(world: MujocoWorld) -> None:
    """Started 1.1 m from the west wall, facing the south-west corner with the goal
    behind it: pure pursuit turns the chair on the spot, and A* drives to the goal
    without touching a wall. Driving the arc instead (Eqs. 10-11 as written) runs it into
    the wall, where A*, which never reverses, stays."""
    from dataclasses import replace

    from saatt_mj.nav import make_method

    layout = _layout(start=(1.07, 1.32, 3.70), goal=(9.0, 9.0))
    for slow_deg, turn_deg in ((90.0, 90.0), (180.0, 180.0)):
        params = replace(
            PARAMS,
            env=replace(PARAMS.env, max_steps=200),
            pursuit=replace(PARAMS.pursuit, slow_turn_deg=slow_deg, turn_in_place_deg=turn_deg),
        )
        res = run_episode(world, make_method("astar", params), layout, params)
        if turn_deg == 90.0:
            assert res.metrics["success"] == 1.0
            assert res.extras["wall_contact_steps"] == 0
        else:
            assert res.extras["wall_contact_steps"] > 20 and res.metrics["success"] == 0.0


def test_a_chair_at_a_wall_turns_away_before_it_drives(world: MujocoWorld, monkeypatch) -> None:
    """Started 0.45 m from the east wall, heading 34 degrees into it, with the goal up
    and to the west: the rule planner turns the chair on the spot first (v_ref 0), and
    the Ablation arrives without touching the wall. Driving on instead presses its front
    against the wall, whose friction pins it until the back-off (D_crowd seed 3, stop 30)."""
    from saatt_mj.nav import make_method, walls

    layout = _layout(start=(9.55, 4.5, 0.6), goal=(5.0, 9.0))
    params = replace(PARAMS, env=replace(PARAMS.env, max_steps=300))
    res = run_episode(world, make_method("ablation", params), layout, params)
    assert res.metrics["success"] == 1.0 and res.extras["wall_contact_steps"] == 0
    monkeypatch.setattr(walls, "INTO_WALL", 2.0)  # never "into the wall": drive on
    monkeypatch.setattr(walls, "INTO_WALL_TOUCHING", 2.0)
    pinned = run_episode(world, make_method("ablation", params), layout, params)
    assert pinned.extras["wall_contact_steps"] > 20
    assert pinned.metrics["travel_time"] > res.metrics["travel_time"] + 5.0


def test_driving_into_a_pedestrian_registers_contact_and_force(world: MujocoWorld) -> None:
    ped = PedestrianScript(id=0, waypoints=((4.0, 5.0),), facing_rad=math.pi)
    world.reset(_layout(start=(2.0, 5.0, 0.0), peds=[ped]))
    obs = _drive(world, [Command(1.0 if k < 10 else 0.0, 0.0) for k in range(40)])
    extras = world.episode_extras()
    assert extras["contact_steps"] > 0
    assert extras["peak_contact_force_n"] > 50.0
    # the chair cannot drive through the person: centre distance stays near 0.7 m
    d = [
        math.hypot(o.wheelchair.x - o.pedestrians[0].x, o.wheelchair.y - o.pedestrians[0].y)
        for o in obs
    ]
    assert min(d) > 0.6
    assert world.failure_reason() is None


def test_pedestrians_follow_the_script_like_the_2d_world(world: MujocoWorld) -> None:
    layout = load("C").sample(3)
    w2 = World2D(PARAMS.env)
    a, b = world.reset(layout), w2.reset(layout)
    for _ in range(60):  # turn in place: no contact, so the scripts are exact
        assert a.pedestrians == b.pedestrians
        a, b = world.step(Command(0.0, 0.5)), w2.step(Command(0.0, 0.5))
    physics = world.physics
    task = world.task
    q = physics.data.qpos[task._ped_qpos_adr[0]]
    assert np.allclose(q[:2], [a.pedestrians[0].x, a.pedestrians[0].y], atol=1e-6)


def _episode(world: MujocoWorld, layout: Layout):
    from saatt_mj.benches.physics import episode_method

    return run_episode(world, episode_method(PARAMS), layout, PARAMS)


def test_same_seed_twice_gives_identical_trajectories() -> None:
    layout = load("C").sample(4)
    w1, w2 = MujocoWorld(PARAMS), MujocoWorld(PARAMS)
    r1 = _episode(w1, layout)
    _episode(w1, load("C").sample(5))  # reuse of the compiled model must not leak state
    r1b = _episode(w1, layout)
    r2 = _episode(w2, layout)
    for other in (r1b, r2):
        for key, value in r1.trajectory.arrays().items():
            np.testing.assert_array_equal(value, other.trajectory.arrays()[key], err_msg=key)
        assert r1.extras == other.extras
    w1.close()
    w2.close()


UNSTABLE = {
    # explicit Euler with a stiff, unlimited wheel servo: NaN/huge qacc (MuJoCo warning)
    "euler_20ms": PhysicsOptions(
        timestep_s=0.02, integrator="Euler", drive_kv_nms=1e5, drive_torque_limit_nm=1e7
    ),
    # the same, 10 ms, no settling: diverges during the first control steps
    "euler_10ms": PhysicsOptions(
        timestep_s=0.01,
        integrator="Euler",
        drive_kv_nms=3e3,
        drive_torque_limit_nm=1e7,
        settle_s=0.0,
    ),
    # a 50 ms step: the chair is thrown about in the first step
    "euler_50ms": PhysicsOptions(
        timestep_s=0.05,
        integrator="Euler",
        drive_kv_nms=5e4,
        drive_torque_limit_nm=1e7,
        settle_s=0.0,
    ),
}
FAILURE_WORDS = ("mjWARN_", "diverged", "tipped over", "non-finite")


@pytest.mark.parametrize("kind", sorted(UNSTABLE))
def test_unstable_setting_is_caught_and_recorded(kind: str) -> None:
    world = MujocoWorld(PARAMS, UNSTABLE[kind])
    layout = load("A").sample(0)
    result = _episode(world, layout)
    assert any(word in result.failure_reason for word in FAILURE_WORDS), result.failure_reason
    assert world.failure_reason() and world.failure_reason() in result.failure_reason
    assert result.metrics["success"] == 0.0
    assert np.isfinite(result.trajectory.x).all()
    # no observation of a diverged step enters the trajectory
    assert np.all(np.abs(result.trajectory.v) < 5.0)
    with pytest.raises(SimulationError):
        world.step(Command(0.0, 0.0))
    world.close()


def test_tipped_over_chair_ends_the_episode(world: MujocoWorld) -> None:
    world.reset(_layout(start=(5.0, 5.0, 0.0)))
    world.step(Command(0.0, 0.0))
    physics = world.physics
    freejoint = physics.model.ptr.jnt_qposadr[0]
    physics.data.qpos[freejoint + 2] = 0.6  # lift it and lay it on its side
    physics.data.qpos[freejoint + 3 : freejoint + 7] = [math.cos(0.8), math.sin(0.8), 0.0, 0.0]
    physics.forward()
    obs = world.step(Command(0.0, 0.0))
    assert "tipped over" in (world.failure_reason() or "")
    assert math.isfinite(obs.wheelchair.x)
    with pytest.raises(SimulationError):
        world.step(Command(0.0, 0.0))


def test_a_failed_episode_does_not_poison_the_next() -> None:
    layout = load("A").sample(0)
    world = MujocoWorld(PARAMS)
    reference = _episode(world, layout)
    world.reset(layout)  # now break this episode's physics: the chair on its side
    physics = world.physics
    freejoint = physics.model.ptr.jnt_qposadr[0]
    physics.data.qpos[freejoint + 2] = 0.6
    physics.data.qpos[freejoint + 3 : freejoint + 7] = [math.cos(0.8), math.sin(0.8), 0.0, 0.0]
    physics.forward()
    world.step(Command(0.0, 0.0))
    assert "tipped over" in (world.failure_reason() or "")
    again = _episode(world, layout)
    assert again.failure_reason == ""
    np.testing.assert_array_equal(reference.trajectory.x, again.trajectory.x)
    world.close()


def test_bad_options_give_clear_errors() -> None:
    with pytest.raises(ConfigError, match="integrator"):
        PhysicsOptions(integrator="leapfrog")
    with pytest.raises(ConfigError, match="timestep"):
        MujocoWorld(PARAMS, PhysicsOptions(timestep_s=0.03)).reset(load("A").sample(0))


def test_lean_step_gives_composer_steps_episode(monkeypatch) -> None:
    """MujocoWorld.step through env.advance (lean) and through composer's Environment.step
    (forced off), and composer's plain substep loop: the same episode, bit for bit."""
    import saatt_mj.physics.world as world_module

    layout = load("C").sample(0)  # the walker is pushed: contact, off-script body
    lean_world = MujocoWorld(PARAMS)
    lean = _episode(lean_world, layout)
    assert lean_world.env.lean and lean.extras["contact_steps"] > 0
    others = [_episode(MujocoWorld(PARAMS, PhysicsOptions(fused_substeps=False)), layout)]
    monkeypatch.setattr(world_module, "_lean_stepping", lambda env: False)
    plain_world = MujocoWorld(PARAMS)
    others.append(_episode(plain_world, layout))
    assert not plain_world.env.lean
    for other in others:
        for key, value in lean.trajectory.arrays().items():
            np.testing.assert_array_equal(value, other.trajectory.arrays()[key], err_msg=key)
        assert lean.extras == other.extras
        assert lean.failure_reason == other.failure_reason

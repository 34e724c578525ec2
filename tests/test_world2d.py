"""The 2D world: unicycle kinematics, speed and yaw-rate limits, walls, pedestrian scripts."""

from __future__ import annotations

import math

import pytest

from saatt_mj.params import EnvironmentParams
from saatt_mj.types import Command, Layout, PedestrianScript
from saatt_mj.world2d import World2D
from saatt_mj.world2d.kinematics import clamp_to_room, unicycle_step

ENV = EnvironmentParams()


def _world(start=(5.0, 5.0, 0.0), peds=()):
    w = World2D(ENV)
    obs = w.reset(Layout("T", 0, 10.0, 10.0, start, (9.0, 9.0), tuple(peds)))
    return w, obs


def test_table_ii_environment():
    assert (ENV.room_width_m, ENV.room_height_m, ENV.r_wc_m, ENV.r_ped_m) == (10.0, 10.0, 0.4, 0.3)
    assert (ENV.v_max_mps, ENV.omega_max_radps, ENV.dt_s, ENV.max_steps) == (1.5, 1.0, 0.1, 1000)
    assert ENV.goal_tolerance_m == 0.5 and ENV.collision_distance_m == pytest.approx(0.7)


def test_reset_observation():
    w, obs = _world((2.0, 3.0, 0.5))
    wc = obs.wheelchair
    assert (wc.x, wc.y, wc.theta, wc.v, wc.omega) == (2.0, 3.0, 0.5, 0.0, 0.0)
    assert obs.step == 0 and obs.t_s == 0.0 and obs.goal == (9.0, 9.0)


def test_one_step_by_hand():
    # v = 0 + 1.0 * 0.1 = 0.1; theta = 0 + 0.5 * 0.1 = 0.05; x += 0.1 cos(0.05) 0.1 (semi-implicit)
    w, _ = _world((5.0, 5.0, 0.0))
    obs = w.step(Command(a=1.0, omega=0.5))
    wc = obs.wheelchair
    assert wc.v == pytest.approx(0.1)
    assert wc.theta == pytest.approx(0.05)
    assert wc.omega == pytest.approx(0.5)
    assert wc.x == pytest.approx(5.0 + 0.01 * math.cos(0.05))
    assert wc.y == pytest.approx(5.0 + 0.01 * math.sin(0.05))
    assert obs.step == 1 and obs.t_s == pytest.approx(0.1)


def test_straight_drive_distance():
    # a = 1 for 10 steps: v_k = 0.1 k, x = sum 0.1 k * 0.1 = 0.01 * 55 = 0.55
    w, _ = _world((2.0, 5.0, 0.0))
    for _ in range(10):
        obs = w.step(Command(1.0, 0.0))
    assert obs.wheelchair.v == pytest.approx(1.0)
    assert obs.wheelchair.x == pytest.approx(2.55)
    assert obs.wheelchair.y == pytest.approx(5.0)


def test_speed_limits():
    w, _ = _world((1.0, 5.0, 0.0))
    for _ in range(30):
        obs = w.step(Command(a=5.0, omega=0.0))
        assert 0.0 <= obs.wheelchair.v <= 1.5
    assert obs.wheelchair.v == pytest.approx(1.5)
    for _ in range(30):
        obs = w.step(Command(a=-5.0, omega=0.0))
        assert obs.wheelchair.v >= 0.0
    assert obs.wheelchair.v == 0.0  # no reversing
    x = obs.wheelchair.x
    obs = w.step(Command(a=-1.0, omega=0.0))
    assert obs.wheelchair.x == x  # standing still, braking does not move it backwards


def test_yaw_rate_limit():
    w, _ = _world((5.0, 5.0, 0.0))
    obs = w.step(Command(a=0.0, omega=5.0))
    assert obs.wheelchair.omega == 1.0
    assert obs.wheelchair.theta == pytest.approx(0.1)
    obs = w.step(Command(a=0.0, omega=-7.0))
    assert obs.wheelchair.omega == -1.0
    assert obs.wheelchair.theta == pytest.approx(0.0)
    # turning on the spot: 40 steps at the limit = 4 rad, wrapped to [-pi, pi)
    for _ in range(40):
        obs = w.step(Command(0.0, 3.0))
    assert obs.wheelchair.theta == pytest.approx(4.0 - 2 * math.pi)
    assert (obs.wheelchair.x, obs.wheelchair.y) == (5.0, 5.0)


def test_unicycle_step_function():
    x, y, th, v, w = unicycle_step(1.0, 1.0, math.pi / 2, 1.4, 2.0, -3.0, 0.1, 1.5, 1.0)
    assert v == 1.5 and w == -1.0
    assert th == pytest.approx(math.pi / 2 - 0.1)
    assert x == pytest.approx(1.0 + 0.15 * math.cos(th))
    assert y == pytest.approx(1.0 + 0.15 * math.sin(th))


@pytest.mark.parametrize(
    "start, attr, limit",
    [
        ((1.0, 5.0, math.pi), "x", 0.4),  # drive into the left wall
        ((9.0, 5.0, 0.0), "x", 9.6),  # right wall
        ((5.0, 1.0, -math.pi / 2), "y", 0.4),  # bottom wall
        ((5.0, 9.0, math.pi / 2), "y", 9.6),  # top wall
    ],
)
def test_walls_clamp(start, attr, limit):
    w, _ = _world(start)
    for _ in range(40):
        obs = w.step(Command(1.0, 0.0))
        pos = getattr(obs.wheelchair, attr)
        assert 0.4 - 1e-12 <= pos <= 9.6 + 1e-12
    assert getattr(obs.wheelchair, attr) == pytest.approx(limit)
    assert w.episode_extras()["wall_contact_steps"] > 0


def test_wall_slide_keeps_tangential_motion():
    # heading 45 deg into the left wall: x stays at 0.4, y keeps increasing
    w, _ = _world((0.6, 2.0, 3 * math.pi / 4))
    ys = []
    for _ in range(20):
        obs = w.step(Command(1.0, 0.0))
        ys.append(obs.wheelchair.y)
    assert obs.wheelchair.x == pytest.approx(0.4)
    assert all(b > a for a, b in zip(ys, ys[1:], strict=False))


def test_no_wall_contact_in_the_open():
    w, _ = _world((5.0, 5.0, 0.0))
    for _ in range(10):
        w.step(Command(1.0, 0.0))
    assert w.episode_extras()["wall_contact_steps"] == 0


def test_clamp_to_room():
    assert clamp_to_room(-1.0, 5.0, 0.4, 10.0, 10.0) == (0.4, 5.0, True)
    assert clamp_to_room(5.0, 9.9, 0.4, 10.0, 8.0) == (5.0, 7.6, True)
    assert clamp_to_room(5.0, 5.0, 0.4, 10.0, 10.0) == (5.0, 5.0, False)


def test_pedestrians_follow_script():
    walker = PedestrianScript(0, ((1.0, 1.0), (3.0, 1.0), (3.0, 2.0)), speed_mps=1.0)
    late = PedestrianScript(1, ((8.0, 8.0), (8.0, 6.0)), speed_mps=0.5, start_delay_s=1.0)
    still = PedestrianScript(2, ((5.0, 8.0),), facing_rad=1.0)
    w, obs = _world((5.0, 5.0, 0.0), [walker, late, still])
    assert [p.id for p in obs.pedestrians] == [0, 1, 2]
    for _ in range(25):  # t = 2.5 s
        obs = w.step(Command(0.0, 0.0))
    p0, p1, p2 = obs.pedestrians
    # walker: 2 m along x, then 0.5 m up the second segment
    assert (p0.x, p0.y) == pytest.approx((3.0, 1.5))
    assert (p0.vx, p0.vy) == pytest.approx((0.0, 1.0))
    assert p0.yaw == pytest.approx(math.pi / 2)
    # late starter: walked 1.5 s at 0.5 m/s
    assert (p1.x, p1.y) == pytest.approx((8.0, 7.25))
    assert (p1.vx, p1.vy) == pytest.approx((0.0, -0.5))
    assert (p2.x, p2.y, p2.vx, p2.vy, p2.yaw) == pytest.approx((5.0, 8.0, 0.0, 0.0, 1.0))
    for _ in range(25):  # t = 5 s: the walker has finished (3 m) and stands
        obs = w.step(Command(0.0, 0.0))
    p0 = obs.pedestrians[0]
    assert (p0.x, p0.y, p0.vx, p0.vy) == pytest.approx((3.0, 2.0, 0.0, 0.0))

"""Every metric of DESIGN.md on hand-made trajectories (metrics.compute_metrics)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from saatt_mj.metrics import METRIC_NAMES, compute_metrics
from saatt_mj.types import Layout, PedestrianScript, Trajectory

DT = 0.1


def _traj(x, y, v=None, omega=None, theta=None, ped_xy=None):
    x, y = np.asarray(x, float), np.asarray(y, float)
    n = len(x)
    return Trajectory(
        t=np.arange(n) * DT,
        x=x,
        y=y,
        theta=np.zeros(n) if theta is None else np.asarray(theta, float),
        v=np.zeros(n) if v is None else np.asarray(v, float),
        omega=np.zeros(n) if omega is None else np.asarray(omega, float),
        ped_xy=np.zeros((n, 0, 2)) if ped_xy is None else np.asarray(ped_xy, float),
    )


def _layout(goal, peds=(), groups=(), start=(1.0, 2.0, 0.0)):
    return Layout("T", 0, 10.0, 10.0, start, goal, tuple(peds), tuple(groups))


def _standing(pid, x, y):
    return PedestrianScript(pid, ((x, y),))


def _straight():
    """x from 1 to 6 m along y = 2 at 1 m/s: 51 samples, k = 0..50, x = 1 + 0.1 k."""
    k = np.arange(51)
    return 1.0 + 0.1 * k, np.full(51, 2.0)


def test_names():
    m = compute_metrics(_traj(*_straight()), _layout((6.0, 2.0)))
    assert set(m) == set(METRIC_NAMES) and len(METRIC_NAMES) == 8


def test_straight_line():
    x, y = _straight()
    m = compute_metrics(_traj(x, y, v=np.ones(51)), _layout((6.0, 2.0)))
    assert m["path_length"] == pytest.approx(5.0)
    assert m["travel_time"] == pytest.approx(5.0)
    assert m["success"] == 1.0
    assert m["mean_angular_velocity"] == 0.0
    assert m["mean_jerk"] == pytest.approx(0.0, abs=1e-9)
    assert m["collision_count"] == 0.0
    # a diagonal: 3-4-5 triangle in 10 equal steps
    s = np.linspace(0.0, 1.0, 11)
    m = compute_metrics(_traj(1 + 3 * s, 1 + 4 * s), _layout((4.0, 5.0)))
    assert m["path_length"] == pytest.approx(5.0)
    assert m["travel_time"] == pytest.approx(1.0)


def test_success_threshold():
    x, y = _straight()  # ends at (6, 2)
    assert compute_metrics(_traj(x, y), _layout((6.49, 2.0)))["success"] == 1.0
    assert compute_metrics(_traj(x, y), _layout((6.0, 2.49)))["success"] == 1.0
    assert compute_metrics(_traj(x, y), _layout((6.51, 2.0)))["success"] == 0.0
    assert compute_metrics(_traj(x, y), _layout((6.0, 8.0)))["success"] == 0.0
    # passing within 0.5 m of the goal counts even if the trajectory ends elsewhere
    assert compute_metrics(_traj(x, y), _layout((3.0, 2.3)))["success"] == 1.0


def test_back_and_forth_path_length():
    # 0 -> 2 -> 1 along x: |2| + |1| = 3 m, though the net displacement is 1 m
    x = np.concatenate([np.linspace(0.0, 2.0, 21), np.linspace(1.9, 1.0, 10)])
    m = compute_metrics(_traj(x + 1.0, np.full(len(x), 5.0)), _layout((9.0, 9.0)))
    assert m["path_length"] == pytest.approx(3.0)
    assert m["travel_time"] == pytest.approx(3.0)
    assert m["success"] == 0.0


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_circle(sign):
    # radius 2 at v = 1 m/s: omega = v / R = 0.5 rad/s, one full turn in 4 pi s
    r, omega = 2.0, 0.5
    n = 126  # 125 steps of 0.1 s -> 12.5 s
    t = np.arange(n) * DT
    ang = sign * omega * t
    x, y = 5.0 + r * np.cos(ang), 5.0 + r * np.sin(ang)
    m = compute_metrics(
        _traj(x, y, v=np.ones(n), omega=np.full(n, sign * omega), theta=ang + sign * math.pi / 2),
        _layout((9.0, 9.0)),
    )
    assert m["mean_angular_velocity"] == pytest.approx(0.5)
    # chord length of each step: 2 R sin(omega dt / 2)
    assert m["path_length"] == pytest.approx(125 * 2 * r * math.sin(omega * DT / 2))
    assert m["travel_time"] == pytest.approx(12.5)
    assert m["mean_jerk"] == pytest.approx(0.0, abs=1e-9)


def test_mean_angular_velocity_is_mean_of_absolute():
    omega = np.array([1.0, -1.0, 0.5, -0.5, 0.0])
    m = compute_metrics(_traj(np.ones(5), np.ones(5), omega=omega), _layout((9.0, 9.0)))
    assert m["mean_angular_velocity"] == pytest.approx(0.6)


def test_jerk_zero_for_constant_acceleration():
    t = np.arange(31) * DT
    v = 0.05 + 0.7 * t  # a = 0.7 m/s^2 everywhere
    x = 1.0 + 0.05 * t + 0.35 * t**2
    m = compute_metrics(_traj(x, np.full(31, 3.0), v=v), _layout((9.0, 9.0)))
    assert m["mean_jerk"] == pytest.approx(0.0, abs=1e-9)


def test_jerk_of_quadratic_speed():
    # v = 0.5 t^2: dv/dt = t, d2v/dt2 = 1 -> mean |jerk| = 1 m/s^3
    t = np.arange(21) * DT
    m = compute_metrics(_traj(np.ones(21), np.ones(21), v=0.5 * t**2), _layout((9.0, 9.0)))
    assert m["mean_jerk"] == pytest.approx(1.0)
    # a speed step 0 -> 1 m/s in one step: diff2 = [0, 1, -1, 0] -> mean |.| / dt^2 = 0.5 / 0.01
    v = np.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0])
    m = compute_metrics(_traj(np.ones(6), np.ones(6), v=v), _layout((9.0, 9.0)))
    assert m["mean_jerk"] == pytest.approx(50.0)


def _with_peds(x, y, positions):
    ped_xy = np.broadcast_to(np.asarray(positions, float), (len(x), len(positions), 2)).copy()
    return _traj(x, y, ped_xy=ped_xy)


def test_collisions_and_min_distance_one_pedestrian():
    x, y = _straight()
    # pedestrian 0.5 m beside the line at x = 3: distance sqrt((x-3)^2 + 0.25) < 0.7
    # <=> |x - 3| < sqrt(0.24) = 0.49 -> x = 2.6 .. 3.4 -> 9 steps
    peds = [_standing(0, 3.0, 2.5)]
    m = compute_metrics(_with_peds(x, y, [(3.0, 2.5)]), _layout((6.0, 2.0), peds))
    assert m["collision_count"] == 9.0
    assert m["min_ped_distance"] == pytest.approx(0.5)
    assert math.isnan(m["bubble_intrusion_steps"])  # pedestrians but no group


def test_collisions_counted_per_step_not_per_pedestrian():
    x, y = _straight()
    # two pedestrians on both sides of the line at x = 3: same 9 steps, not 18
    pos = [(3.0, 2.5), (3.0, 1.5)]
    peds = [_standing(0, *pos[0]), _standing(1, *pos[1])]
    m = compute_metrics(_with_peds(x, y, pos), _layout((6.0, 2.0), peds))
    assert m["collision_count"] == 9.0
    # a far pedestrian plus a near one: min over all pedestrians
    pos = [(9.0, 9.0), (4.55, 2.0)]
    peds = [_standing(0, *pos[0]), _standing(1, *pos[1])]
    m = compute_metrics(_with_peds(x, y, pos), _layout((6.0, 2.0), peds))
    assert m["min_ped_distance"] == pytest.approx(0.05)
    assert m["collision_count"] == 14.0  # |x - 4.55| < 0.7: x = 3.9 .. 5.2


def test_moving_pedestrian():
    # chair still at (5, 5); pedestrian walks along y = 5.3 from x = 2 to x = 8 at 1 m/s
    n = 61
    xs = 2.0 + 0.1 * np.arange(n)
    ped_xy = np.stack([xs, np.full(n, 5.3)], axis=1)[:, None, :]
    traj = _traj(np.full(n, 5.0), np.full(n, 5.0), ped_xy=ped_xy)
    m = compute_metrics(
        traj, _layout((9.0, 9.0), [PedestrianScript(0, ((2.0, 5.3), (8.0, 5.3)), 1.0)])
    )
    # sqrt(dx^2 + 0.09) < 0.7 <=> |dx| < sqrt(0.4) = 0.632 -> x = 4.4 .. 5.6 -> 13 steps
    assert m["collision_count"] == 13.0
    assert m["min_ped_distance"] == pytest.approx(0.3)


def test_no_pedestrians_gives_nan():
    x, y = _straight()
    m = compute_metrics(_traj(x, y), _layout((6.0, 2.0)))
    assert math.isnan(m["min_ped_distance"])
    assert math.isnan(m["bubble_intrusion_steps"])
    assert m["collision_count"] == 0.0


def test_bubble_intrusion_with_hand_placed_group():
    x, y = _straight()
    # members at (3, 0.95) and (3, 3.05): centre (3, 2), radius 1.05 + 0.3 + 0.15 + 0.15 = 1.65
    # inside <=> |x - 3| < 1.65 -> x = 1.4 .. 4.6 -> 33 steps; no collision (1.05 > 0.7)
    pos = [(3.0, 0.95), (3.0, 3.05)]
    peds = [_standing(0, *pos[0]), _standing(1, *pos[1])]
    m = compute_metrics(_with_peds(x, y, pos), _layout((6.0, 2.0), peds, groups=[(0, 1)]))
    assert m["bubble_intrusion_steps"] == 33.0
    assert m["collision_count"] == 0.0
    assert m["min_ped_distance"] == pytest.approx(1.05)


def test_bubble_intrusion_uses_the_group_columns():
    x, y = _straight()
    # a bystander (id 0) plus the group (ids 1 and 2) placed off the path: no intrusion
    pos = [(3.0, 2.5), (3.0, 6.95), (3.0, 9.05)]
    peds = [_standing(i, *p) for i, p in enumerate(pos)]
    m = compute_metrics(_with_peds(x, y, pos), _layout((6.0, 2.0), peds, groups=[(1, 2)]))
    assert m["bubble_intrusion_steps"] == 0.0
    assert m["collision_count"] == 9.0
    # the group moved onto the path: its bubble is centred at (3, 2) again
    pos = [(9.0, 9.0), (3.0, 0.95), (3.0, 3.05)]
    peds = [_standing(i, *p) for i, p in enumerate(pos)]
    m = compute_metrics(_with_peds(x, y, pos), _layout((6.0, 2.0), peds, groups=[(1, 2)]))
    assert m["bubble_intrusion_steps"] == 33.0


def test_wheelchair_passing_beside_bubble():
    # path along y = 4: distance to the centre (3, 2) is >= 2 > 1.65 -> never inside
    x, _ = _straight()
    y = np.full(51, 4.0)
    pos = [(3.0, 0.95), (3.0, 3.05)]
    peds = [_standing(0, *pos[0]), _standing(1, *pos[1])]
    m = compute_metrics(_with_peds(x, y, pos), _layout((6.0, 4.0), peds, groups=[(0, 1)]))
    assert m["bubble_intrusion_steps"] == 0.0
    assert m["min_ped_distance"] == pytest.approx(0.95)

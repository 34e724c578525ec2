"""Social Force Model (Eq. 12): directions and decay of each force, and the subgoal."""

from __future__ import annotations

import math

import numpy as np
import pytest

from saatt_mj.nav.sfm import SFMMethod, social_force
from saatt_mj.params import Params
from saatt_mj.types import Layout, Observation, PedestrianState, WheelchairState

P = Params()


def _obs(xy, goal, peds=(), theta=0.0):
    return Observation(
        step=0,
        t_s=0.0,
        wheelchair=WheelchairState(xy[0], xy[1], theta, 0.0),
        pedestrians=tuple(PedestrianState(i, x, y, 0.0, 0.0) for i, (x, y) in enumerate(peds)),
        goal=goal,
        room_width_m=10.0,
        room_height_m=10.0,
    )


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def test_goal_attraction_points_to_goal():
    # at the room centre the four wall forces cancel: the net force is the goal force
    obs = _obs((5.0, 5.0), (8.0, 9.0))
    total, parts = social_force(obs, P)
    assert parts["goal"] == pytest.approx(P.sfm.goal_strength * np.array([0.6, 0.8]))
    assert parts["walls"] == pytest.approx([0.0, 0.0], abs=1e-12)
    assert parts["pedestrians"] == pytest.approx([0.0, 0.0])
    assert total == pytest.approx([0.6, 0.8])
    # its magnitude does not depend on the distance to the goal
    _, parts = social_force(_obs((5.0, 5.0), (5.0, 5.5)), P)
    assert parts["goal"] == pytest.approx([0.0, 1.0])


def test_pedestrian_repulsion_points_away():
    for ped in [(6.0, 5.0), (5.0, 3.8), (4.0, 6.0)]:
        _, parts = social_force(_obs((5.0, 5.0), (9.0, 9.0), [ped]), P)
        f = parts["pedestrians"]
        away = _unit(np.array([5.0, 5.0]) - np.array(ped))
        assert _unit(f) == pytest.approx(away)


def test_pedestrian_repulsion_hand_value_and_decay():
    # centre distance 1.7: clearance 1.7 - 0.4 - 0.3 = 1.0 -> 2.0 * exp(-1.0 / 0.5)
    _, parts = social_force(_obs((5.0, 5.0), (9.0, 9.0), [(6.7, 5.0)]), P)
    expected = P.sfm.ped_strength * math.exp(-1.0 / P.sfm.ped_range_m)
    assert parts["pedestrians"] == pytest.approx([-expected, 0.0])
    assert expected == pytest.approx(2.0 * math.exp(-2.0))
    mags = []
    for d in (0.8, 1.2, 2.0, 3.0):
        _, parts = social_force(_obs((5.0, 5.0), (9.0, 9.0), [(5.0, 5.0 + d)]), P)
        mags.append(float(np.linalg.norm(parts["pedestrians"])))
    assert all(a > b for a, b in zip(mags, mags[1:], strict=False))
    # exponential: ratio between clearances 1.3 and 2.3 is exp(-1 / 0.5)
    assert mags[3] / mags[2] == pytest.approx(math.exp(-1.0 / P.sfm.ped_range_m))


def test_pedestrian_forces_add_up():
    # two pedestrians symmetric about the chair cancel; two on one side add
    _, parts = social_force(_obs((5.0, 5.0), (9.0, 9.0), [(6.0, 5.0), (4.0, 5.0)]), P)
    assert parts["pedestrians"] == pytest.approx([0.0, 0.0], abs=1e-12)
    _, one = social_force(_obs((5.0, 5.0), (9.0, 9.0), [(6.0, 5.0)]), P)
    _, two = social_force(_obs((5.0, 5.0), (9.0, 9.0), [(6.0, 5.0), (6.0, 5.0 + 1e-12)]), P)
    assert two["pedestrians"] == pytest.approx(2 * one["pedestrians"], abs=1e-9)


def test_pedestrian_beyond_interaction_radius_ignored():
    _, parts = social_force(
        _obs((5.0, 5.0), (9.0, 9.0), [(5.0, 5.0 + P.sfm.interaction_radius_m + 0.1)]), P
    )
    assert parts["pedestrians"] == pytest.approx([0.0, 0.0])


@pytest.mark.parametrize(
    "xy, normal, clearance",
    [
        ((0.9, 5.0), (1.0, 0.0), 0.5),  # 0.5 m clearance to the left wall
        ((9.2, 5.0), (-1.0, 0.0), 0.4),  # right wall
        ((5.0, 0.6), (0.0, 1.0), 0.2),  # bottom wall
        ((5.0, 9.0), (0.0, -1.0), 0.6),  # top wall
    ],
)
def test_wall_repulsion_along_normal(xy, normal, clearance):
    _, parts = social_force(_obs(xy, (5.0, 5.0)), P)
    f = parts["walls"]
    # the opposite wall is ~9 m away: exp(-8.6 / 0.3) ~ 3e-13, negligible
    expected = P.sfm.wall_strength * math.exp(-clearance / P.sfm.wall_range_m)
    assert f == pytest.approx(expected * np.array(normal), abs=1e-9)


def test_wall_repulsion_decays():
    mags = [
        float(np.linalg.norm(social_force(_obs((x, 5.0), (5.0, 5.0)), P)[1]["walls"]))
        for x in (0.5, 0.7, 1.0, 1.5)
    ]
    assert all(a > b for a, b in zip(mags, mags[1:], strict=False))


def test_subgoal_follows_normalised_force():
    m = SFMMethod(P)
    m.reset(Layout("T", 0, 10.0, 10.0, (5.0, 5.0, 0.0), (8.0, 9.0)), np.random.default_rng(0))
    obs = _obs((5.0, 5.0), (8.0, 9.0))
    _, dec = m.act(obs)
    # force (0.6, 0.8) normalised, subgoal_distance 1 m ahead
    assert dec.waypoint == pytest.approx((5.6, 5.8))
    assert dec.v_ref == P.planner.v_nom_mps
    # a pedestrian straight ahead on the way to the goal bends the subgoal away from it
    obs = _obs((5.0, 5.0), (5.0, 9.0), [(5.2, 6.5)], theta=math.pi / 2)
    _, dec = m.act(obs)
    assert dec.waypoint[0] < 5.0 and dec.waypoint[1] > 5.0
    assert math.dist(dec.waypoint, (5.0, 5.0)) == pytest.approx(P.sfm.subgoal_distance_m)

"""Passing a group closely where its bubble leaves no room at d_stop (nav/detour.py), and
stepping aside while waiting before a group (nav/oncoming.py, ``any_heading``).

Scenes are generated here (passages of random width, pairs by either wall), never the
files in tasks/.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from saatt_mj.nav.planner import make_bubble, plan_detour, rule_plan
from saatt_mj.nav.pure_pursuit import pure_pursuit
from saatt_mj.params import Params
from saatt_mj.world2d.kinematics import clamp_to_room, unicycle_step

P = Params()
ENV, PL = P.env, P.planner
OFF = replace(P, planner=replace(PL, squeeze_past_groups=False))


def _passage(width, west, spacing):
    """A passage ``width`` m wide and 10 m long going north, with a conversing pair lined
    up along one wall (0.1 m from it, body), ``spacing`` m apart, at y = 5."""
    x = ENV.r_ped_m + 0.1
    x = x if west else width - x
    members = [(x, 5.0 - spacing / 2), (x, 5.0 + spacing / 2)]
    return (width, 10.0), members, (width / 2, 1.0), (width / 2, 9.0)


def _drive(start, goal, members, room, params, walker=None, steps=400):
    """Closed loop of the rule planner (SAATT's, the pair's bubble) on the kinematic model.
    ``walker``: (x, y, vx, vy) of a person walking a straight line. Returns the path, the
    smallest clearance (m) between the chair's footprint and a member's body, the
    smallest to the walker's, and the last plan."""
    x, y = start
    theta, v = math.atan2(goal[1] - y, goal[0] - x), 0.0
    bubble = make_bubble(list(enumerate(members)), params)
    path, near, near_walker, plan = [(x, y)], math.inf, math.inf, None
    for k in range(steps):
        if math.dist((x, y), goal) < ENV.goal_tolerance_m:
            break
        peds = [(i, q[0], q[1], ENV.r_ped_m, 0.0, 0.0) for i, q in enumerate(members)]
        if walker is not None:
            wx, wy = walker[0] + walker[2] * k * ENV.dt_s, walker[1] + walker[3] * k * ENV.dt_s
            peds.append((9, wx, wy, ENV.r_ped_m, walker[2], walker[3]))
            near_walker = min(near_walker, math.dist((x, y), (wx, wy)) - ENV.r_wc_m - ENV.r_ped_m)
        plan = rule_plan(x, y, theta, goal, peds, {}, [bubble], True, params, room, True)
        cmd = pure_pursuit(x, y, theta, v, plan.waypoint, plan.v_ref, params.pursuit, plan.brake)
        x, y, theta, v, _ = unicycle_step(
            x, y, theta, v, cmd.a, cmd.omega, ENV.dt_s, ENV.v_max_mps, ENV.omega_max_radps
        )
        x, y, _ = clamp_to_room(x, y, ENV.r_wc_m, room[0], room[1])
        path.append((x, y))
        for q in members:
            near = min(near, math.dist((x, y), q) - ENV.r_wc_m - ENV.r_ped_m)
    return np.array(path), near, near_walker, plan


@pytest.mark.parametrize("west", [True, False])
def test_a_pair_by_the_wall_of_a_narrow_passage_is_passed_closely(west):
    """Passages 2.12-2.25 m wide with a pair by one wall: no room at d_stop from the pair, so
    the paper's rule waits before it for good; the squeeze passes it slowly, outside the
    bubble, its footprint about squeeze_clearance_m from the members' bodies."""
    rng = np.random.default_rng(5 if west else 6)
    for _ in range(6):
        room, members, start, goal = _passage(rng.uniform(2.12, 2.25), west, rng.uniform(0.7, 1.0))
        bubble = make_bubble(list(enumerate(members)), P)
        first = plan_detour(start, goal, [bubble], P, room)
        assert first is not None and first.squeeze and first.mode == "around"
        assert first.v_cap_mps == PL.yield_thresholds.v_slow_mps
        assert "passing closely and slowly" in first.note
        blocked = plan_detour(start, goal, [bubble], OFF, room)
        assert blocked is not None and blocked.mode == "blocked" and not blocked.squeeze

        path, near, _, _ = _drive(start, goal, members, room, P)
        assert math.dist(path[-1], goal) < ENV.goal_tolerance_m, room
        inside = np.linalg.norm(path - np.asarray(bubble.centre), axis=1) < bubble.radius_m
        assert not inside.any()
        assert PL.squeeze_clearance_m - 0.1 < near < PL.d_stop_m
        held, _, _, plan = _drive(start, goal, members, room, OFF)
        assert math.dist(held[-1], goal) > 3.0 and plan.v_ref == 0.0


def test_a_pair_filling_the_passage_still_holds():
    """A pair standing across a 4 m passage fills it with its bubble: the squeeze never
    enters a bubble, so the chair still waits before it."""
    room, members = (4.0, 10.0), [(0.8, 5.0), (3.2, 5.0)]
    b = make_bubble(list(enumerate(members)), P)
    plan = plan_detour((2.0, 1.0), (2.0, 9.0), [b], P, room)
    assert plan is not None and plan.mode == "blocked" and not plan.squeeze


def test_no_squeeze_while_someone_walks_into_the_narrow_way():
    """A person walking down the passage towards the pair: the narrow way is theirs first,
    so the chair waits (blocked) instead of squeezing; once they are past, it squeezes."""
    room, members, start, goal = _passage(2.2, True, 0.9)
    b = make_bubble(list(enumerate(members)), P)
    coming = ((1.7, 8.0, ENV.r_ped_m, 0.0, -0.8),)
    going = ((1.7, 2.0, ENV.r_ped_m, 0.0, -0.8),)  # past the pair, walking away from it
    assert plan_detour(start, goal, [b], P, room, (), coming).mode == "blocked"
    assert plan_detour(start, goal, [b], P, room, (), going).squeeze


def test_waiting_before_a_group_the_chair_steps_out_of_a_walkers_way():
    """The chair waits before a pair that fills the passage, facing the wall at its side; a
    person walks down the passage straight at it. The head-on rule's heading test would
    miss them; waiting, any walker counts, so the chair moves out of their way."""
    room, members = (4.0, 12.0), [(0.8, 7.0), (3.2, 7.0)]
    b = make_bubble(list(enumerate(members)), P)
    x, y, theta = 2.0, 3.6, 0.0  # facing east, across the passage
    peds = [(i, q[0], q[1], ENV.r_ped_m, 0.0, 0.0) for i, q in enumerate(members)]
    peds.append((9, 2.0, 5.9, ENV.r_ped_m, 0.0, -0.8))
    plan = rule_plan(x, y, theta, (2.0, 11.0), peds, {}, [b], True, P, room, True)
    assert plan.detour_plan is not None and plan.detour_plan.hold
    assert "pedestrian 9 walks head-on" in plan.reason
    assert abs(plan.waypoint[0] - x) > 0.3 and plan.v_ref > 0.0
    # not waiting (no group), the same walker at the chair's side is not head-on
    alone = rule_plan(x, y, theta, (2.0, 11.0), peds[2:], {}, [], True, P, room, True)
    assert "head-on" not in alone.reason

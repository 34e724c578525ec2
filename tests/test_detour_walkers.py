"""The detour passes a walking group that crosses the chair's way behind it, on the side
it comes from (``planner.detour_behind_walkers``, nav/detour.py)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from saatt_mj.episode import run_episode
from saatt_mj.hypotheses.oracle import OracleSource
from saatt_mj.nav.planner import make_bubble, plan_detour, rule_plan
from saatt_mj.nav.saatt import SAATTMethod
from saatt_mj.params import Params
from saatt_mj.scenarios.spec import load
from saatt_mj.world2d.world import World2D

P = Params()
# the side rule alone: the bubble where the group is now
STATIC = replace(P, planner=replace(P.planner, detour_predict_s=0.0))
# the planner before the rule: the chair's side, round the bubble where it is
OFF = replace(STATIC, planner=replace(STATIC.planner, detour_behind_walkers=False))
ROOM = (12.0, 10.0)
START, GOAL = (1.0, 5.0), (11.0, 5.0)
# a trio 4-5.6 m ahead, its centre 0.8 m right of the chair's way (y = 5)
TRIO = [(0, (5.0, 3.9)), (1, (5.8, 4.7)), (2, (6.6, 4.1))]


def _side(plan) -> float:
    """+1: the waypoint lies left of the way (north, y > 5), -1 right of it."""
    return 1.0 if plan.waypoint[1] > START[1] else -1.0


def test_a_group_crossing_to_the_left_is_passed_on_the_right():
    b = make_bubble(TRIO, P)
    north = {b.members: (0.0, 1.0)}  # walking across the way, to its left
    plain = plan_detour(START, GOAL, [b], STATIC, ROOM)
    assert plain is not None and _side(plain) > 0  # the chair's side: in front of them
    behind = plan_detour(START, GOAL, [b], STATIC, ROOM, drifts=north)
    assert behind is not None and behind.mode == "around"
    assert _side(behind) < 0 and behind.orbit == 1  # behind them: the group on the left
    assert "behind the walking group" in behind.note
    # the same, mirrored: crossing to the right is passed on the left
    south = {b.members: (0.0, -1.0)}
    assert _side(plan_detour(START, GOAL, [b], STATIC, ROOM, drifts=south)) > 0
    # switched off, or walking along the way, or too slowly across it: the chair's side
    assert _side(plan_detour(START, GOAL, [b], OFF, ROOM, drifts=north)) > 0
    along = {b.members: (-1.0, 0.1)}
    assert _side(plan_detour(START, GOAL, [b], STATIC, ROOM, drifts=along)) > 0
    slow = {b.members: (0.0, 0.15)}
    assert _side(plan_detour(START, GOAL, [b], STATIC, ROOM, drifts=slow)) > 0


def test_behind_without_room_there_the_other_side_is_taken():
    """A wall 1 m below the group: no circle behind it fits, so the chair passes in front."""
    low = [(i, (q[0], q[1] - 2.6)) for i, q in TRIO]  # centre at y = 1.63
    b = make_bubble(low, P)
    start, goal = (1.0, 2.3), (11.0, 2.3)
    plan = plan_detour(start, goal, [b], STATIC, ROOM, drifts={b.members: (0.0, 1.0)})
    assert plan is not None and plan.mode == "around"
    assert plan.waypoint[1] > start[1]  # above the group: the only side with room


def test_rule_plan_reads_the_walk_from_the_members_velocities():
    b = make_bubble(TRIO, P)
    walking = [(i, q[0], q[1], P.env.r_ped_m, 0.1, 1.0) for i, q in TRIO]
    plan = rule_plan(*START, 0.0, GOAL, walking, {}, [b], True, STATIC, ROOM)
    assert plan.detour is not None and plan.detour[1] < START[1]
    # one member standing: not a walking group, the chair's side
    standing = [walking[0][:4] + (0.0, 0.0), *walking[1:]]
    plan = rule_plan(*START, 0.0, GOAL, standing, {}, [b], True, STATIC, ROOM)
    assert plan.detour is not None and plan.detour[1] > START[1]


def test_the_detour_plans_round_where_a_crossing_group_will_be():
    """A trio 3 m to the way's left, walking across it to the right at 1 m/s: where it is
    now it is no obstacle; where it will be when the chair gets there (at v_nom, within
    ``planner.detour_predict_s``) it is, and the chair passes behind it, on its left."""
    trio = [(0, (4.7, 8.0)), (1, (5.5, 8.0)), (2, (6.3, 8.0))]
    b = make_bubble(trio, P)
    south = {b.members: (0.0, -1.0)}
    assert P.planner.detour_predict_s >= 3.0
    assert plan_detour(START, GOAL, [b], STATIC, ROOM, drifts=south) is None
    plan = plan_detour(START, GOAL, [b], P, ROOM, drifts=south)
    assert plan is not None and plan.mode == "around"
    assert plan.bubble.centre[1] < b.centre[1] - 2.0  # moved on 3 s at 1 m/s
    assert plan.waypoint[1] > START[1]  # behind the group: on the side it comes from
    # walking along the way (18 degrees off it), a group is planned round where it is
    ahead = make_bubble(TRIO, P)
    plan = plan_detour(START, GOAL, [ahead], P, ROOM, drifts={ahead.members: (1.5, 0.5)})
    assert plan is not None and plan.bubble == ahead


HALL = """name = "quintet_to_the_wall"
[room]
width_m = 12.0
height_m = 10.0
[start]
x = [1.0, 1.4]
y = [4.8, 5.2]
theta = "toward_goal"
[goal]
x = [10.6, 11.0]
y = [4.8, 5.2]
[[pedestrians]]
kind = "walking_group"
size = 5
spacing_m = [0.7, 0.9]
speed_mps = [0.8, 1.1]
waypoints = [[3.8, 8.2], [8.6, 1.6]]
"""


def _hall(tmp_path: Path, seed: int, params: Params):
    path = tmp_path / "hall.toml"
    path.write_text(HALL)
    layout = load(path).sample(seed)
    method = SAATTMethod(params, OracleSource())
    return run_episode(World2D(params.env), method, layout, params)


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_a_group_of_five_walking_to_a_wall_is_passed_behind(tmp_path, seed):
    """Whole 2D episodes, the truth as the reading: a walking group of five crosses the
    hall towards the south wall. Passed behind, the chair arrives without entering the
    bubble."""
    res = _hall(tmp_path, seed, P)
    assert res.metrics["success"] == 1.0
    assert res.metrics["collision_count"] == 0.0
    assert res.metrics["bubble_intrusion_steps"] == 0.0


def test_passed_on_the_chairs_side_the_group_corners_it_at_the_wall(tmp_path):
    """The same hall with the rule off (seed 4): the chair passes in front of the group,
    meets it at the wall and waits there, inside its bubble, until the time runs out."""
    off = _hall(tmp_path, 4, OFF)
    assert off.metrics["success"] == 0.0
    assert off.metrics["bubble_intrusion_steps"] > 100

"""Overtaking a slower walker ahead who walks the chair's way (nav/overtake.py)."""

from __future__ import annotations

import math
from dataclasses import replace

from saatt_mj.episode import run_episode
from saatt_mj.hypotheses.oracle import OracleSource
from saatt_mj.nav.overtake import overtake
from saatt_mj.nav.planner import make_bubble
from saatt_mj.nav.saatt import SAATTMethod
from saatt_mj.params import Params
from saatt_mj.types import Layout, PedestrianScript
from saatt_mj.world2d.world import World2D

P = Params()
UP = math.pi / 2
CORRIDOR = (3.0, 16.0)
GOAL = (1.5, 15.0)


def _walker(x=1.5, y=4.0, vx=0.0, vy=0.5, pid=0):
    return (pid, x, y, 0.3, vx, vy)


def test_a_slower_walker_ahead_is_overtaken_on_a_lane_beside_their_path():
    lane = overtake(1.5, 1.0, UP, GOAL, [_walker()], [], [], CORRIDOR, P)
    assert lane is not None and lane.pid == 0 and lane.members == (0,)
    # beside their path by at least their personal space, inside the walls' margin
    assert lane.lateral_m >= P.env.r_wc_m + 0.3 + P.planner.m_personal_m - 1e-9
    assert math.isclose(abs(lane.waypoint[0] - 1.5), lane.lateral_m)
    assert P.env.r_wc_m + P.planner.wall_margin_m - 1e-9 <= lane.waypoint[0]
    assert lane.waypoint[0] <= 3.0 - P.env.r_wc_m - P.planner.wall_margin_m + 1e-9
    assert 1.0 < lane.waypoint[1] < 4.0  # ahead of the chair: on the lane before the walker
    assert "walks ahead of the chair, more slowly: overtaking" in lane.note


def test_who_is_not_overtaken():
    # as fast as the chair drives, walking at it, off the chair's way, or behind it
    assert overtake(1.5, 1.0, UP, GOAL, [_walker(vy=1.4)], [], [], CORRIDOR, P) is None
    assert overtake(1.5, 1.0, UP, GOAL, [_walker(vy=-0.5)], [], [], CORRIDOR, P) is None
    assert overtake(1.5, 1.0, UP, (8.0, 15.0), [_walker(x=6.0)], [], [], (10.0, 16.0), P) is None
    assert overtake(1.5, 6.0, UP, GOAL, [_walker()], [], [], CORRIDOR, P) is None
    # too far ahead yet
    assert overtake(1.5, 1.0, UP, GOAL, [_walker(y=9.0)], [], [], CORRIDOR, P) is None
    # someone crossing the corridor would walk into either lane
    crosser = (1, 0.3, 3.0, 0.3, 1.0, 0.0)
    assert overtake(1.5, 1.0, UP, GOAL, [_walker(), crosser], [], [], CORRIDOR, P) is None
    # beside the chair, not in its way: kept as a lane only while the chair heads their way
    beside = [_walker(x=2.6, y=1.2)]
    assert overtake(1.5, 1.0, UP, GOAL, beside, [], [], CORRIDOR, P) is not None
    assert overtake(1.5, 1.0, UP - 1.05, GOAL, beside, [], [], CORRIDOR, P) is None
    # a 1.6 m corridor leaves no lane beside them
    assert overtake(0.8, 1.0, UP, (0.8, 15.0), [_walker(x=0.8)], [], [], (1.6, 16.0), P) is None


def test_a_walking_group_ahead_is_overtaken_as_one_walker():
    """A pair walking the chair's way side by side (0.8 m apart), named a group: the lane
    passes the whole pair, not between them; a lane through a still bystander is refused."""
    pair = [_walker(1.6, 4.0, 0.0, 0.5, 0), _walker(2.4, 4.0, 0.0, 0.5, 1)]
    unit = ((0, 2.0, 4.0, 0.7, 0.0, 0.5), (0, 1))
    lane = overtake(2.0, 1.0, UP, (2.0, 15.0), pair, [], [unit], (4.0, 16.0), P)
    assert lane is not None and lane.members == (0, 1)
    assert not 1.6 - 0.7 < lane.waypoint[0] < 2.4 + 0.7  # beside the pair, not between
    # the pair's own bubble is not in the lane's way; a bystander standing on the lane is
    bubble = make_bubble([(0, (1.6, 4.0)), (1, (2.4, 4.0))], P)
    assert overtake(2.0, 1.0, UP, (2.0, 15.0), pair, [bubble], [unit], (4.0, 16.0), P) is not None
    side = 1.0 if lane.waypoint[0] > 2.0 else -1.0
    blocker = (2, 2.0 + side * lane.lateral_m, 4.5, 0.3, 0.0, 0.0)
    other = overtake(2.0, 1.0, UP, (2.0, 15.0), [*pair, blocker], [], [unit], (4.0, 16.0), P)
    assert other is None or (other.waypoint[0] - 2.0) * side < 0.0


def _slow_walker_corridor(params: Params):
    """A 3 x 16 m corridor; a person 2.5 m ahead of the chair walks its way at 0.5 m/s."""
    walker = PedestrianScript(0, ((1.5, 3.5), (1.5, 15.9)), 0.5)
    layout = Layout("slow_walker", 0, 3.0, 16.0, (1.5, 1.0, UP), GOAL, (walker,))
    return run_episode(World2D(params.env), SAATTMethod(params, OracleSource()), layout, params)


def test_saatt_overtakes_a_slow_walker_in_a_corridor():
    """Whole 2D episodes with the truth as the reading: SAATT passes the walker with no
    contact and arrives well before them; with the rule off it drives behind them."""
    res = _slow_walker_corridor(P)
    assert res.metrics["success"] == 1.0
    assert res.metrics["collision_count"] == 0.0
    assert res.extras["wall_contact_steps"] == 0.0
    # never nearer than the lane's least distance (their personal space), also turning back
    assert res.metrics["min_ped_distance"] >= P.env.r_wc_m + 0.3 + P.planner.m_personal_m
    off = replace(P, planner=replace(P.planner, overtake_slower_walkers=False))
    behind = _slow_walker_corridor(off)
    assert res.metrics["travel_time"] < 0.6 * behind.metrics["travel_time"]

"""Issue 13: SAATT in rooms the paper never drew (walls, wide groups, groups of any size),
stuck detection and recovery, groups in scenario files, the heuristic's facing groups.

Scenes here are generated (random rooms, groups placed by either wall, turned, sizes 2-5),
never the files in tasks/.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from saatt_mj.episode import run_episode
from saatt_mj.errors import ScenarioError
from saatt_mj.hypotheses.base import Scene
from saatt_mj.hypotheses.heuristic import HeuristicSource, facing_groups
from saatt_mj.nav.planner import avoid_radius, make_bubble, plan_detour, rule_plan
from saatt_mj.nav.progress import (
    BackOff,
    ProgressMonitor,
    back_off_heading,
    free_length,
    stuck_flags,
)
from saatt_mj.nav.pure_pursuit import pure_pursuit
from saatt_mj.nav.scorer import rollout_hypothesis
from saatt_mj.params import Params, RecoveryParams
from saatt_mj.scenarios.spec import load
from saatt_mj.types import (
    Command,
    Decision,
    Hypothesis,
    Layout,
    Observation,
    PedestrianScript,
    PedestrianState,
    WheelchairState,
)
from saatt_mj.world2d.kinematics import clamp_to_room, unicycle_step
from saatt_mj.world2d.world import World2D

P = Params()
ENV, PL = P.env, P.planner


def _circle(centre, n, radius, rot=0.0):
    """n member positions on a circle around ``centre``, and their yaws facing it."""
    out = []
    for k in range(n):
        a = rot + 2 * math.pi * k / n
        q = (centre[0] + radius * math.cos(a), centre[1] + radius * math.sin(a))
        out.append((q, math.atan2(centre[1] - q[1], centre[0] - q[0])))
    return out


def _drive(start, goal, members, room, steps=400, bystanders=()):
    """Closed loop of the rule planner with the group's bubble on the kinematic model,
    clamped by the walls as the 2D world does. Returns (xy path, wall steps, last plan)."""
    x, y, theta = start[0], start[1], math.atan2(goal[1] - start[1], goal[0] - start[0])
    v = 0.0
    bubble = make_bubble([(i, q) for i, q in enumerate(members)], P)
    peds = [(i, q[0], q[1], ENV.r_ped_m, 0.0, 0.0) for i, q in enumerate(members)]
    peds += [(100 + j, b[0], b[1], ENV.r_ped_m, 0.0, 0.0) for j, b in enumerate(bystanders)]
    path, wall, plan = [(x, y)], 0, None
    for _ in range(steps):
        if math.dist((x, y), goal) < ENV.goal_tolerance_m:
            break
        plan = rule_plan(x, y, theta, goal, peds, {}, [bubble], True, P, room)
        cmd = pure_pursuit(x, y, theta, v, plan.waypoint, plan.v_ref, P.pursuit)
        x, y, theta, v, _ = unicycle_step(
            x, y, theta, v, cmd.a, cmd.omega, ENV.dt_s, ENV.v_max_mps, ENV.omega_max_radps
        )
        x, y, touched = clamp_to_room(x, y, ENV.r_wc_m, room[0], room[1])
        wall += touched
        path.append((x, y))
    return np.array(path), wall, plan, bubble


def _inside_bubble_steps(path, bubble):
    return int(np.sum(np.linalg.norm(path - np.asarray(bubble.centre), axis=1) < bubble.radius_m))


# --------------------------------------------------------------------- room-aware detour
@pytest.mark.parametrize("wall", ["west", "east", "south", "north"])
def test_pair_by_a_wall_is_passed_on_the_side_with_room(wall):
    """A pair 0.2 m (body) from a wall, the chair starting on the wall's side of the way:
    it passes on the far side, never inside the bubble, never touching the wall."""
    room = (10.0, 10.0)
    # Built for a way going north past a west wall, then rotated onto each wall.
    members = [(0.5, 5.0), (3.5, 5.0)]
    start, goal = (1.5, 1.0), (1.5, 9.0)
    turn = {"west": 0, "south": 3, "east": 2, "north": 1}[wall]

    def rot(q):  # quarter turns counter-clockwise about the room centre
        x, y = q
        for _ in range(turn):
            x, y = 10.0 - y, x
        return (x, y)

    members, start, goal = [rot(q) for q in members], rot(start), rot(goal)
    path, wall_steps, _, bubble = _drive(start, goal, members, room)
    assert math.dist(path[-1], goal) < ENV.goal_tolerance_m
    assert _inside_bubble_steps(path, bubble) == 0
    assert wall_steps == 0
    lo = ENV.r_wc_m + PL.wall_margin_m - 1e-6
    assert path.min() >= lo - 0.05 and path.max() <= 10.0 - lo + 0.05


def test_default_side_kept_when_it_has_room():
    """Open room: the paper's side (the one the chair is on) is kept, at the full circle."""
    b = make_bubble([(0, (3.7, 5.0)), (1, (6.7, 5.0))], P)  # centre 0.2 m right of x = 5
    plan = plan_detour((5.0, 1.0), (5.0, 9.0), [b], P, (10.0, 10.0))
    assert plan is not None and plan.mode == "around"
    assert plan.waypoint[0] < 5.0  # chair is left of the centre: passes left
    assert plan.radius_m == pytest.approx(avoid_radius(b, P))


def test_waypoint_stays_inside_the_room():
    rng = np.random.default_rng(3)
    for _ in range(200):
        room = (rng.uniform(4, 12), rng.uniform(4, 12))
        c = (rng.uniform(1, room[0] - 1), rng.uniform(1, room[1] - 1))
        half = rng.uniform(0.6, 1.6)
        a = rng.uniform(0, math.pi)
        b = make_bubble(
            [
                (0, (c[0] + half * math.cos(a), c[1] + half * math.sin(a))),
                (1, (c[0] - half * math.cos(a), c[1] - half * math.sin(a))),
            ],
            P,
        )
        p = (rng.uniform(0.5, room[0] - 0.5), rng.uniform(0.5, room[1] - 0.5))
        g = (rng.uniform(0.5, room[0] - 0.5), rng.uniform(0.5, room[1] - 0.5))
        plan = plan_detour(p, g, [b], P, room)
        if plan is None:
            continue
        lo = ENV.r_wc_m + PL.wall_margin_m
        assert lo - 1e-9 <= plan.waypoint[0] <= room[0] - lo + 1e-9
        assert lo - 1e-9 <= plan.waypoint[1] <= room[1] - lo + 1e-9


def test_generated_rooms_groups_by_walls_any_size():
    """Random rooms, groups of 2-5 turned at random and pushed towards a random wall (either
    side of the way), start and goal on the way past them: whenever a lane exists on some
    side (checked independently of the planner), the chair reaches the goal without
    entering the bubble or touching a wall."""
    rng = np.random.default_rng(13)
    tried = reached = 0
    for _ in range(40):
        n = int(rng.integers(2, 6))
        radius = rng.uniform(0.8, 1.6) if n > 2 else rng.uniform(1.2, 1.9)
        width = rng.uniform(6.0, 11.0)
        room = (width, 10.0)
        flip = rng.random() < 0.5
        gap = rng.uniform(0.1, 1.2)  # member body to wall
        cx = radius + ENV.r_ped_m + gap
        cx = width - cx if flip else cx
        centre = (cx, rng.uniform(4.0, 6.0))
        members = [q for q, _ in _circle(centre, n, radius, rng.uniform(0, 2 * math.pi))]
        if min(q[0] for q in members) < ENV.r_ped_m or max(q[0] for q in members) > width - 0.3:
            continue
        lane_x = (cx + radius + ENV.r_ped_m + gap) if not flip else (cx - radius - 0.3 - gap)
        sx = min(max(lane_x + rng.uniform(-1.0, 1.0), 0.6), width - 0.6)
        start, goal = (sx, 1.0), (min(max(sx + rng.uniform(-0.5, 0.5), 0.6), width - 0.6), 9.0)
        b = make_bubble(list(enumerate(members)), P)
        free_side = width - (cx + avoid_radius(b, P)) if not flip else cx - avoid_radius(b, P)
        if free_side < ENV.r_wc_m + PL.wall_margin_m + 0.05:
            continue  # no lane at the full circle on the open side: not this test's case
        tried += 1
        path, wall_steps, plan, bubble = _drive(start, goal, members, room, steps=500)
        assert _inside_bubble_steps(path, bubble) == 0, (n, room, centre, start)
        assert wall_steps == 0, (n, room, centre, start)
        reached += math.dist(path[-1], goal) < ENV.goal_tolerance_m
    assert tried >= 20
    assert reached == tried


def test_goal_inside_the_avoidance_circle_pass_then_turn_in():
    """Wide pair (3.8 m apart), goal 3.0 m behind its centre: inside the avoidance circle
    (3.35 m), outside the bubble (2.5 m). The chair goes round and turns in."""
    members = [(3.1, 5.5), (6.9, 5.5)]
    goal = (5.0, 8.5)
    b = make_bubble(list(enumerate(members)), P)
    assert b.radius_m < math.dist(goal, b.centre) < avoid_radius(b, P)
    path, wall_steps, plan, bubble = _drive((5.0, 1.0), goal, members, (10.0, 10.0))
    assert math.dist(path[-1], goal) < ENV.goal_tolerance_m
    assert _inside_bubble_steps(path, bubble) == 0
    assert wall_steps == 0


def test_turning_in_to_the_goal_slows_within_the_approach_distance():
    """Turning in beside the group, the chair slows to v_slow within STOP_APPROACH_M of the
    goal: at v_nom the physical chair's turning circle missed a goal off its heading and
    it went round the group again (MuJoCo stress wide_pair seed 7, trained LLM: 100 s)."""
    from saatt_mj.nav.planner import STOP_APPROACH_M

    members = [(3.1, 5.5), (6.9, 5.5)]
    goal = (5.0, 8.5)
    b = make_bubble(list(enumerate(members)), P)
    near = plan_detour((6.0, 9.2), goal, [b], P, (10.0, 10.0))
    far = plan_detour((8.5, 9.5), goal, [b], P, (10.0, 10.0))
    assert near is not None and far is not None
    assert near.mode == far.mode == "turn_in" and near.waypoint == far.waypoint == goal
    assert math.dist((6.0, 9.2), goal) < STOP_APPROACH_M < math.dist((8.5, 9.5), goal)
    assert near.v_cap_mps == PL.yield_thresholds.v_slow_mps
    assert far.v_cap_mps == math.inf


def test_goal_inside_the_bubble_stops_short_and_says_why():
    members = [(3.5, 6.0), (6.5, 6.0)]
    goal = (5.0, 6.8)  # inside the bubble (radius 2.1 m)
    path, _, plan, bubble = _drive((5.0, 1.0), goal, members, (10.0, 10.0), steps=300)
    assert _inside_bubble_steps(path, bubble) == 0
    assert plan is not None and plan.v_ref == 0.0
    assert plan.detour_plan is not None and plan.detour_plan.mode == "stop_short"
    assert "inside the social bubble" in plan.reason
    assert math.dist(path[-1], goal) > ENV.goal_tolerance_m  # it did not go in


def test_no_room_on_either_side_waits_before_the_group():
    """A 4 m corridor with a pair standing across it: no side has room, the chair holds
    before the group instead of cutting through it."""
    room = (4.0, 10.0)
    members = [(0.8, 5.0), (3.2, 5.0)]
    path, wall_steps, plan, bubble = _drive((2.0, 1.0), (2.0, 9.0), members, room, steps=200)
    assert _inside_bubble_steps(path, bubble) == 0
    assert plan is not None and plan.detour_plan is not None
    assert plan.detour_plan.mode == "blocked" and plan.v_ref == 0.0
    assert "no room on either side" in plan.reason


def test_bystander_closes_a_side():
    """A still bystander standing in the lane on the chair's side sends it round the other
    side (both sides are otherwise open)."""
    members = [(3.7, 5.0), (6.7, 5.0)]  # centre x = 5.2: the chair (x = 5) would pass left
    b = make_bubble(list(enumerate(members)), P)
    r = avoid_radius(b, P)
    bystander = (5.2 - r, 5.0)
    plan = plan_detour((5.0, 1.0), (5.0, 9.0), [b], P, (10.0, 10.0), ((*bystander, 0.3),))
    assert plan is not None and plan.waypoint[0] > 5.0


# ------------------------------------------------------------------ rollouts and walls
def test_rollout_counts_wall_contact_as_collision():
    wc = WheelchairState(0.6, 5.0, math.pi, 1.5)  # 0.2 m from the west wall, driving at it
    obs = Observation(0, 0.0, wc, (), (0.5, 9.0), 10.0, 10.0)
    scored = rollout_hypothesis(obs, Hypothesis.make({}), [], [], P)
    assert scored.n_coll > 0 and scored.s_total < 0
    free = Observation(0, 0.0, WheelchairState(5.0, 2.0, math.pi / 2, 1.0), (), (5.0, 8.0), 10, 10)
    assert rollout_hypothesis(free, Hypothesis.make({}), [], [], P).n_coll == 0


# ------------------------------------------------------------------- stuck and recovery
def test_stuck_flags_and_monitor_agree():
    rec = RecoveryParams()
    rng = np.random.default_rng(0)
    xs = np.concatenate([np.linspace(1, 4, 60), np.full(80, 4.0) + rng.normal(0, 0.005, 80)])
    ys = np.full_like(xs, 2.0)
    flags = stuck_flags(xs, ys, (9.0, 9.0), rec, 0.1, 0.5)
    assert not flags[:100].any() or flags[:100].argmax() >= 50
    assert flags[-1] and flags.sum() > 0
    mon = ProgressMonitor(rec, 0.1, 0.5)
    online = np.array([mon.update((x, y), (9.0, 9.0)) for x, y in zip(xs, ys, strict=True)])
    np.testing.assert_array_equal(online, flags)
    # at the goal it is not stuck
    assert not stuck_flags(xs, ys, (4.0, 2.0), rec, 0.1, 0.5).any()


def test_back_off_points_away_from_the_wall():
    wc = WheelchairState(0.45, 5.0, math.pi, 0.0)
    obs = Observation(0, 0.0, wc, (), (0.5, 9.0), 10.0, 10.0)
    heading, length = back_off_heading(obs, P)
    assert math.cos(heading) > 0.5 and length >= P.recovery.back_off_m


def test_pure_pursuit_turns_on_the_spot_to_a_waypoint_behind():
    """Up to 90 degrees off the heading Eq. 11 as written; beyond, v_ref is 0 (braking
    from 0.5 m/s) while the chair turns at full rate. With the slow-down from 45 degrees,
    at 60 degrees v_ref is 1/3 of the way down to 0. Both limits at 180: Eqs. 10-11 as
    written."""
    pp = P.pursuit

    def at(deg, v=0.5, params=pp):
        r = math.radians(deg)
        return pure_pursuit(0.0, 0.0, 0.0, v, (math.cos(r), math.sin(r)), 1.5, params)

    assert at(30.0).a == pytest.approx(min(pp.k_v * (1.5 - 0.5), pp.a_max_mps2))
    assert at(85.0).a == at(30.0).a
    slowing = replace(pp, slow_turn_deg=45.0)
    assert at(60.0, params=slowing).a == pytest.approx(pp.k_v * (1.5 * 30.0 / 45.0 - 0.5))
    behind = at(120.0)
    assert behind.a == pytest.approx(pp.k_v * (0.0 - 0.5))
    assert behind.omega == pp.omega_max_radps
    paper = replace(pp, slow_turn_deg=180.0, turn_in_place_deg=180.0)
    assert at(120.0, params=paper).a == at(30.0).a
    # a slow-down start past the turn-in-place angle: a plain switch at the latter
    switch = replace(pp, slow_turn_deg=120.0)
    assert at(80.0, params=switch).a == at(30.0).a and at(100.0, params=switch).a < 0.0


def test_a_chair_heading_into_a_wall_turns_on_the_spot_first():
    """At a wall, heading into it, the waypoint away from it: v_ref 0 (turn first); not
    when the chair runs along the wall, is clear of it, or the way lies into it."""
    from saatt_mj.nav.walls import facing_wall

    room = (10.0, 10.0)
    assert facing_wall(9.55, 4.5, 0.6, (5.0, 9.0), room, P)
    assert facing_wall(0.45, 4.5, math.pi - 0.6, (5.0, 9.0), room, P)  # the west wall
    assert not facing_wall(9.55, 4.5, math.pi / 2, (9.5, 9.0), room, P)  # along the wall
    assert not facing_wall(9.0, 4.5, 0.6, (5.0, 9.0), room, P)  # clear of it
    assert facing_wall(9.55, 4.5, 0.6, (9.58, 9.0), room, P)  # turn first to run along it
    assert not facing_wall(9.55, 4.5, 0.6, (9.58, 4.55), room, P)  # the way is the wall
    assert not facing_wall(9.55, 4.5, 0.6, (5.0, 9.0), None, P)  # no walls known
    # 17 degrees off parallel: into the wall only once the chair touches it
    assert facing_wall(9.6, 4.2, math.pi / 2 - 0.3, (9.1, 5.1), room, P)
    assert not facing_wall(9.5, 4.2, math.pi / 2 - 0.3, (9.1, 5.1), room, P)
    plan = rule_plan(9.55, 4.5, 0.6, (5.0, 9.0), [], None, [], False, P, room)
    assert plan.v_ref == 0.0 and "turning away from the wall" in plan.reason
    assert rule_plan(9.0, 4.5, 0.6, (5.0, 9.0), [], None, [], False, P, room).v_ref > 0.0


def test_back_off_drives_clear_of_a_person_the_chair_overlaps():
    """A chair that ran into a still person (0.2 m into their body) can back off: a
    body it already overlaps blocks only the headings that come closer to it."""
    wc = WheelchairState(5.0, 5.0, math.pi / 2, 0.0)
    person = PedestrianState(0, 5.0, 5.5, 0.0, 0.0, 0.3, 0.0)  # 0.5 m < 0.4 + 0.3
    obs = Observation(0, 0.0, wc, (person,), (5.0, 9.0), 10.0, 10.0)
    heading, length = back_off_heading(obs, P)
    assert length >= P.recovery.back_off_m
    assert math.sin(heading) < -0.5  # away from the person, who is north of the chair
    # driving into that person is still blocked, and a body the chair is clear of too
    assert free_length((5.0, 5.0), math.pi / 2, obs, P) == 0.0
    clear = Observation(0, 0.0, wc, (replace(person, y=6.5),), (5.0, 9.0), 10.0, 10.0)
    assert free_length((5.0, 5.0), math.pi / 2, clear, P) == pytest.approx(0.8)


def test_back_off_drives_clear_of_a_wall_the_chair_is_pressed_against():
    """A chair pushed into the north wall's margin (0.39 m from it, the margin ends at
    0.5 m) can back off into the room: that wall blocks only headings that come closer."""
    wc = WheelchairState(5.0, 9.61, math.radians(134.0), 0.0)
    obs = Observation(0, 0.0, wc, (), (4.6, 9.0), 10.0, 10.0)
    heading, length = back_off_heading(obs, P)
    assert length >= P.recovery.back_off_m
    assert math.sin(heading) < -0.5  # into the room
    assert free_length((5.0, 9.61), math.pi / 2, obs, P) == 0.0  # into the wall
    assert free_length((5.0, 9.61), 0.0, obs, P) == 0.0  # along it, as deep inside
    # a chair clear of every margin sees the walls as before: 0.5 m short of them
    assert free_length((5.0, 8.0), math.pi / 2, obs, P, max_m=3.0) == pytest.approx(1.5)


class _Frozen:
    """A method that never moves (a chair wedged for good)."""

    name = "frozen"

    def __init__(self, params):
        self.recovery = BackOff(params, params.recovery.saatt)

    def reset(self, layout, rng):
        self.recovery.reset()

    def act(self, obs):
        backing = self.recovery.step(obs)
        cmd = backing[0] if backing else Command(0.0, 0.0)
        return cmd, Decision(obs.step, self.name, cmd, obs.goal, 0.0)


def test_episode_records_stuck_and_recovery_moves_the_chair():
    params = Params(env=ENV.__class__(max_steps=150))
    layout = Layout("t", 0, 10.0, 10.0, (5.0, 2.0, math.pi / 2), (5.0, 8.0))
    frozen = _Frozen(Params(env=params.env, recovery=RecoveryParams(saatt=False)))
    res = run_episode(World2D(params.env), frozen, layout, params)
    assert res.failure_reason == "stuck"
    assert res.extras["stuck_steps"] == 150 - 50 + 1
    assert res.extras["recoveries"] == 0
    trying = _Frozen(params)
    res = run_episode(World2D(params.env), trying, layout, params)
    assert res.extras["recoveries"] >= 1
    assert np.hypot(np.diff(res.trajectory.x), np.diff(res.trajectory.y)).sum() > 0.5


def test_astar_and_sfm_keep_the_paper_behaviour_by_default():
    from saatt_mj.nav.astar import AStarMethod
    from saatt_mj.nav.sfm import SFMMethod

    assert not AStarMethod(P).recovery.enabled and not SFMMethod(P).recovery.enabled
    on = Params(recovery=RecoveryParams(astar=True, sfm=True))
    assert AStarMethod(on).recovery.enabled and SFMMethod(on).recovery.enabled


# ----------------------------------------------------------------- heuristic's grouping
def _peds(specs):
    return tuple(
        PedestrianState(i, q[0], q[1], v[0], v[1], 0.3, yaw) for i, (q, yaw, v) in enumerate(specs)
    )


def _obs(peds):
    return Observation(0, 0.0, WheelchairState(5.0, 1.0, math.pi / 2, 0.0), peds, (5, 9), 10, 10)


@pytest.mark.parametrize("n", [2, 3, 4, 5])
def test_circles_of_any_size_are_groups(n):
    rng = np.random.default_rng(n)
    for _ in range(10):
        radius = rng.uniform(0.8, 1.5) if n > 2 else rng.uniform(1.0, 2.05)
        members = _circle((5.0, 5.0), n, radius, rng.uniform(0, 2 * math.pi))
        peds = _peds([(q, yaw, (0.0, 0.0)) for q, yaw in members])
        assert facing_groups(_obs(peds), PL) == [list(range(n))]


def test_not_groups_back_to_back_too_far_walking_or_looking_away():
    pair = _circle((5.0, 5.0), 2, 1.5)
    back = _peds([(q, yaw + math.pi, (0.0, 0.0)) for q, yaw in pair])
    assert facing_groups(_obs(back), PL) == []
    far = _peds([(q, yaw, (0.0, 0.0)) for q, yaw in _circle((5.0, 5.0), 2, 2.3)])  # 4.6 m
    assert facing_groups(_obs(far), PL) == []
    walking = _peds([(q, yaw, (0.8, 0.0)) for q, yaw in pair])
    assert facing_groups(_obs(walking), PL) == []
    # a bystander beside a trio, facing away from it, is not a member
    trio = _circle((5.0, 5.0), 3, 1.0)
    peds = _peds([(q, yaw, (0.0, 0.0)) for q, yaw in trio] + [((7.0, 5.0), 0.0, (0.0, 0.0))])
    assert facing_groups(_obs(peds), PL) == [[0, 1, 2]]


def test_wide_pair_grouped_by_the_heuristic_source():
    """3.3-4.0 m apart facing each other: grouped (the fixed 3.6 m used to miss them)."""
    for half in (1.65, 1.8, 2.0):
        peds = _peds([(q, yaw, (0.0, 0.0)) for q, yaw in _circle((5.0, 5.0), 2, half)])
        obs = _obs(peds)
        h = HeuristicSource(PL).base_hypothesis(Scene(obs=obs, history=(obs,)))
        assert h.groups == ((0, 1),)


# ------------------------------------------------------------------ groups in scenarios
def _write(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "g.toml"
    path.write_text(
        'name = "g"\n[room]\nwidth_m = 10.0\nheight_m = 10.0\n'
        "[start]\nx = 5.0\ny = 1.0\n[goal]\nx = 5.0\ny = 9.0\n" + body
    )
    return path


@pytest.mark.parametrize("n", [2, 3, 4, 5])
def test_conversing_group_of_any_size_faces_its_centre_in_the_2d_world(tmp_path, n):
    spec = load(
        _write(
            tmp_path,
            f'[[pedestrians]]\nkind = "conversing_group"\nsize = {n}\nalong = 0.5\n'
            "circle_radius_m = 1.2\nrotation_deg = [0, 360]\n",
        )
    )
    layout = spec.sample(4)
    assert layout.groups == (tuple(range(n)),)
    obs = World2D(ENV).reset(layout)
    centre = np.mean([[p.x, p.y] for p in obs.pedestrians], axis=0)
    for p in obs.pedestrians:
        assert math.dist((p.x, p.y), centre) == pytest.approx(1.2)
        to_c = math.atan2(centre[1] - p.y, centre[0] - p.x)
        assert abs(math.remainder(p.yaw - to_c, 2 * math.pi)) < 1e-6
    assert facing_groups(obs, PL) == [list(range(n))]


def test_walking_group_side_by_side(tmp_path):
    spec = load(
        _write(
            tmp_path,
            '[[pedestrians]]\nkind = "walking_group"\nsize = 3\nspacing_m = 0.8\n'
            "waypoints = [[1.0, 6.0], [9.0, 6.0]]\nspeed_mps = 1.0\n",
        )
    )
    layout = spec.sample(0)
    assert layout.groups == ((0, 1, 2),)
    ys = sorted(p.waypoints[0][1] for p in layout.pedestrians)
    assert ys == pytest.approx([5.2, 6.0, 6.8])
    world = World2D(ENV)
    world.reset(layout)
    obs = world.step(Command(0.0, 0.0))
    obs = world.step(Command(0.0, 0.0))
    assert all(p.vx == pytest.approx(1.0) for p in obs.pedestrians)
    assert facing_groups(obs, PL) == []  # a walking group is no conversation


@pytest.mark.parametrize(
    "body, field",
    [
        ('kind = "conversing_group"\nsize = 6\nalong = 0.5\ncircle_radius_m = 1.5\n', "size"),
        ('kind = "conversing_group"\nsize = 2.5\nalong = 0.5\ncircle_radius_m = 1.5\n', "size"),
        ('kind = "conversing_group"\nsize = 3\nalong = 0.5\n', "circle_radius_m"),
        ('kind = "walking_group"\nsize = 2\nwaypoints = [[1, 5], [9, 5]]\n', "spacing_m"),
        ('kind = "conversing_group"\nsize = 5\nalong = 0.5\ncircle_radius_m = 0.35\n', "overlap"),
    ],
)
def test_group_errors_name_the_field(tmp_path, body, field):
    with pytest.raises(ScenarioError, match=field):
        load(_write(tmp_path, "[[pedestrians]]\n" + body))


def test_conversing_group_in_the_mujoco_world(tmp_path):
    """Five people in a circle build, stand and face their centre in the physics world."""
    pytest.importorskip("mujoco")
    from saatt_mj.worlds import make_mujoco

    spec = load(
        _write(
            tmp_path,
            '[[pedestrians]]\nkind = "conversing_group"\nsize = 5\nalong = 0.5\n'
            "circle_radius_m = 1.3\n",
        )
    )
    layout = spec.sample(0)
    world = make_mujoco(P)
    try:
        obs = world.reset(layout)
        for _ in range(3):
            obs = world.step(Command(0.0, 0.0))
    finally:
        world.close()
    assert len(obs.pedestrians) == 5
    centre = np.mean([[p.x, p.y] for p in obs.pedestrians], axis=0)
    for p in obs.pedestrians:
        to_c = math.atan2(centre[1] - p.y, centre[0] - p.x)
        assert abs(math.remainder(p.yaw - to_c, 2 * math.pi)) < 0.05
    assert facing_groups(obs, PL) == [[0, 1, 2, 3, 4]]


def test_recovery_and_grouping_parameters_from_a_params_table():
    from saatt_mj.errors import ConfigError
    from saatt_mj.nav.saatt import SAATTMethod
    from saatt_mj.params import params_from_dict

    params = params_from_dict({"recovery": {"astar": True}, "planner": {"group_facing_deg": 20}})
    assert params.recovery.astar
    source = HeuristicSource()
    SAATTMethod(params, source)
    assert source.planner.group_facing_deg == 20
    with pytest.raises(ConfigError, match="recovery.sfm"):
        params_from_dict({"recovery": {"sfm": "yes"}})


def test_articulated_trio_faces_its_centre(tmp_path):
    """The mink poser turns each trio member's measured torso to the group centre."""
    pytest.importorskip("mink")
    from saatt_mj.pedestrians import PedestrianPoser
    from saatt_mj.scenarios.motion import PedestrianMotion

    spec = load(
        _write(
            tmp_path,
            '[[pedestrians]]\nkind = "conversing_group"\nsize = 3\nalong = 0.5\n'
            "circle_radius_m = 1.1\nrotation_deg = 40\n",
        )
    )
    layout = spec.sample(0)
    motions = [PedestrianMotion(p) for p in layout.pedestrians]
    poser = PedestrianPoser()
    for _ in range(10):
        poses = poser.step(0.1, motions, layout.groups)
    centre = np.mean([m.position for m in motions], axis=0)
    for m, pose in zip(motions, poses, strict=True):
        to_c = math.atan2(centre[1] - m.position[1], centre[0] - m.position[0])
        assert abs(math.degrees(math.remainder(pose.body_yaw - to_c, 2 * math.pi))) < 10.0


def test_short_arc_near_the_exit_keeps_the_full_circle():
    """Near its exit tangent point the arc holds no tabulated bearing: the circle stays the
    full avoidance circle (it once came out infinite and bent the chair outwards)."""
    b = make_bubble([(0, (3.58, 5.247)), (1, (6.656, 4.71))], P)
    plan = plan_detour((2.9678, 7.2266), (5.64, 8.525), [b], P, (10.0, 10.0))
    assert plan is not None and plan.radius_m == pytest.approx(avoid_radius(b, P))
    no_room = plan_detour((2.9678, 7.2266), (5.64, 8.525), [b], P)
    assert no_room is not None and no_room.waypoint == pytest.approx(plan.waypoint)


def _variant(tmp_path: Path, k: int, rng: np.random.Generator) -> Path:
    """A generated room: the way runs north, south, east or west; a conversing group of
    2-5 stands near one of the side walls (either side), turned at random."""
    w, h = float(rng.uniform(8, 12)), float(rng.uniform(8, 12))
    size = int(rng.integers(2, 6))
    circle = float(rng.uniform(1.3, 1.7) if size == 2 else rng.uniform(0.9, 1.3))
    gap = float(rng.uniform(0.2, 1.0))
    direction = ["north", "south", "east", "west"][k % 4]
    flip = bool(rng.integers(2))
    along = lambda lo, hi: float(rng.uniform(lo, hi))  # noqa: E731
    if direction in ("north", "south"):
        cx = circle + 0.3 + gap if not flip else w - circle - 0.3 - gap
        lane = (cx - circle - 0.6, cx + circle + 0.6)
        sx = float(np.clip(rng.uniform(*lane), 0.8, w - 0.8))
        ys = (1.0, h - 1.0) if direction == "north" else (h - 1.0, 1.0)
        start, goal, centre = (sx, ys[0]), (sx, ys[1]), (cx, along(0.4, 0.6) * h)
    else:
        cy = circle + 0.3 + gap if not flip else h - circle - 0.3 - gap
        lane = (cy - circle - 0.6, cy + circle + 0.6)
        sy = float(np.clip(rng.uniform(*lane), 0.8, h - 0.8))
        xs = (1.0, w - 1.0) if direction == "east" else (w - 1.0, 1.0)
        start, goal, centre = (xs[0], sy), (xs[1], sy), (along(0.4, 0.6) * w, cy)
    path = tmp_path / f"v{k}.toml"
    path.write_text(
        f'name = "v{k}"\n[room]\nwidth_m = {w}\nheight_m = {h}\n'
        f"[start]\nx = {start[0]}\ny = {start[1]}\n[goal]\nx = {goal[0]}\ny = {goal[1]}\n"
        f'[[pedestrians]]\nkind = "conversing_group"\nsize = {size}\n'
        f"x = {centre[0]}\ny = {centre[1]}\ncircle_radius_m = {circle}\n"
        f"rotation_deg = [0, 360]\n"
    )
    return path


def test_saatt_episodes_on_generated_rooms(tmp_path):
    """Whole SAATT episodes (heuristic source, 2D world) in generated rooms: groups of 2-5
    by either wall, the way in each of four directions. Success, no step in the true
    bubble, no wall contact."""
    from saatt_mj.nav.saatt import SAATTMethod

    rng = np.random.default_rng(2026)
    for k in range(8):
        spec = load(_variant(tmp_path, k, rng))
        for seed in range(2):
            layout = spec.sample(seed)
            res = run_episode(World2D(ENV), SAATTMethod(P, HeuristicSource(PL)), layout, P)
            where = (k, seed, layout.room_width_m, layout.room_height_m)
            assert res.metrics["success"] == 1.0, where
            assert res.metrics["bubble_intrusion_steps"] == 0.0, where
            assert res.extras["wall_contact_steps"] == 0.0, where


# ------------------------------------------------------- a lone person in the way
def _lone_plan(person_xy, intents=None, pass_still=True, params=P, goal=(5.0, 9.0)):
    peds = [(0, person_xy[0], person_xy[1], 0.3, 0.0, 0.0)]
    return rule_plan(
        5.0, 1.0, math.pi / 2, goal, peds, intents, [], True, params, (10.0, 10.0), pass_still
    )


def test_saatt_passes_a_lone_still_person_in_its_way():
    """A still person on the way (read as constant velocity) is passed like a group,
    around a bubble of one; the paper's planner (and the Ablation) only slows and stops."""
    plan = _lone_plan((5.2, 4.0), {0: "constant_velocity"})
    assert plan.detour is not None and plan.detour_plan.bubble.members == (0,)
    assert abs(plan.waypoint[0] - 5.0) > 0.3  # off the straight line
    assert "personal space of 0" in plan.reason
    radius = avoid_radius(plan.detour_plan.bubble, P)
    assert radius >= P.env.r_wc_m + 0.3 + P.planner.d_stop_m  # clears the safety stop
    assert _lone_plan((5.2, 4.0), pass_still=False).waypoint == (5.0, 9.0)
    off = Params(planner=PL.__class__(pass_still_people=False))
    assert _lone_plan((5.2, 4.0), params=off).waypoint == (5.0, 9.0)
    # not in the way, or standing by the goal: no detour
    assert _lone_plan((8.0, 4.0)).detour is None
    assert _lone_plan((5.2, 8.2)).detour is None
    # read as yielding, still: they wait for the chair, which passes them
    # (planner.pass_stopped_yielders; off, the paper's yield thresholds and no detour)
    assert _lone_plan((5.2, 4.0), {0: "yield"}).detour is not None
    paper = Params(planner=PL.__class__(pass_stopped_yielders=False))
    assert _lone_plan((5.2, 4.0), {0: "yield"}, params=paper).detour is None
    assert _lone_plan((5.2, 4.0), {0: "rush"}).detour is None


def test_saatt_episode_round_a_person_standing_on_the_line():
    """Whole 2D episodes (oracle source): SAATT drives round a person who stands on the
    straight way and reaches the goal without contact; the Ablation runs into them."""
    from saatt_mj.hypotheses.oracle import OracleSource
    from saatt_mj.nav.saatt import AblationMethod, SAATTMethod

    person = PedestrianScript(0, ((5.1, 5.0),), 0.0, 0.0, 0.3, 0.0)
    layout = Layout("t", 0, 10.0, 10.0, (5.0, 1.0, math.pi / 2), (5.0, 9.0), (person,))
    res = run_episode(World2D(ENV), SAATTMethod(P, OracleSource()), layout, P)
    assert res.metrics["success"] == 1.0 and res.metrics["collision_count"] == 0.0
    assert res.metrics["min_ped_distance"] > P.env.r_wc_m + 0.3 + 0.4
    ablation = run_episode(World2D(ENV), AblationMethod(P), layout, P)
    assert ablation.metrics["min_ped_distance"] < P.env.r_wc_m + 0.3 + 0.2


def test_a_person_standing_just_short_of_the_goal_is_passed_then_turned_in_from():
    """A still person 1.2 m short of the goal on the line to it (the goal inside their
    avoidance circle, outside their bubble of one): the detour passes them and turns in to
    the goal, where the chair drove at them at v_nom and Eq. 8's stop came too late to
    brake. In a whole 2D episode (oracle source) the chair reaches the goal without
    contact; a person with the goal inside their bubble still gets no detour (test
    above)."""
    from saatt_mj.hypotheses.oracle import OracleSource
    from saatt_mj.nav.saatt import SAATTMethod

    plan = _lone_plan((5.0, 7.8), {0: "constant_velocity"})
    assert plan.detour_plan is not None and plan.detour_plan.bubble.members == (0,)
    assert plan.detour_plan.mode == "turn_in"
    assert abs(plan.waypoint[0] - 5.0) > 0.1  # off the straight line through them
    # a still yielder there too (read as yielding late, Eq. 8's slowing came too late)
    assert _lone_plan((5.0, 7.8), {0: "yield"}).detour_plan.mode == "turn_in"
    person = PedestrianScript(0, ((7.6, 4.2),), 0.0)
    for goal_x in (8.6, 8.8):
        layout = Layout("t", 0, 10.0, 8.0, (1.5, 4.3, 0.0), (goal_x, 4.28), (person,))
        res = run_episode(World2D(ENV), SAATTMethod(P, OracleSource()), layout, P)
        assert res.metrics["success"] == 1.0, goal_x
        assert res.metrics["collision_count"] == 0.0, goal_x


def test_a_detour_round_a_lone_person_is_not_a_needless_group_detour():
    from saatt_mj.metrics.reading import reading_scores

    def row(detour_person, groups):
        plan = {"chosen_intents": {"0": "constant_velocity"}, "chosen_groups": groups}
        plan.update(detour=[1.0, 2.0], bubbles=[{"members": g} for g in groups])
        if detour_person is not None:
            plan["detour_person"] = detour_person
        return {"plan": plan}

    false_pair = [[1, 2]]  # the layout's groups: none
    assert reading_scores([row(None, false_pair)], {}, [])["needless_detours"] == 1.0
    assert reading_scores([row(0, false_pair)], {}, [])["needless_detours"] == 0.0


def test_a_tight_arc_is_driven_slowly_only_on_the_way_into_it():
    """A pair by the north wall of a 3.5 m corridor leaves a tight lane beside it: the
    detour runs at v_slow within STOP_APPROACH_M of its circle, but not from 6 m away
    (there a walker coming up behind the crawling chair walked into its back)."""
    from saatt_mj.nav.planner import STOP_APPROACH_M

    b = make_bubble([(0, (10.0, 2.7)), (1, (10.6, 2.7))], P)
    room, goal = (16.0, 3.5), (14.5, 1.75)
    for p, slow in (((2.0, 1.7), False), ((6.0, 1.5), False), ((8.0, 1.0), True)):
        plan = plan_detour(p, goal, [b], P, room)
        assert plan is not None and plan.mode == "around" and not plan.squeeze
        near = math.dist(p, b.centre) - plan.radius_m < STOP_APPROACH_M
        assert near == slow
        assert plan.v_cap_mps == (PL.yield_thresholds.v_slow_mps if slow else math.inf)
        assert ("the wall is close" in plan.note) == slow

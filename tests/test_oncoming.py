"""SAATT steps aside from a walker coming head-on (saatt_mj/nav/oncoming.py): which
walkers count, which side the chair takes, and whole episodes in a corridor."""

from __future__ import annotations

import math
from dataclasses import replace

from saatt_mj.episode import run_episode
from saatt_mj.hypotheses.oracle import OracleSource
from saatt_mj.nav.oncoming import step_aside
from saatt_mj.nav.planner import make_bubble, rule_plan
from saatt_mj.nav.saatt import AblationMethod, SAATTMethod
from saatt_mj.params import Params
from saatt_mj.types import Layout, PedestrianScript
from saatt_mj.world2d.world import World2D

P = Params()
UP = math.pi / 2
ROOM = (10.0, 10.0)


def _walker(x=5.0, y=4.0, vx=0.0, vy=-1.0, pid=0):
    return (pid, x, y, 0.3, vx, vy)


def test_a_walker_coming_head_on_is_stepped_aside_from():
    """Chair at (5, 1) facing +y, a person walking down at it 3 m ahead: the chair's spot
    lies off the walker's path by the passing distance, and it keeps moving (slowly)
    where Eq. 8 alone stops it in the walker's way."""
    peds = [_walker(5.1, 3.0)]
    aside = step_aside(5.0, 1.0, UP, peds, {0: "constant_velocity"}, [], ROOM, P)
    assert aside is not None and aside.pid == 0 and aside.in_path
    passing = P.env.r_wc_m + 0.3 + P.planner.oncoming_margin_m
    assert abs(aside.waypoint[0] - 5.1) >= passing  # off the walker's line
    assert aside.waypoint[1] > 1.0  # still along the way
    assert "walks head-on" in aside.note
    plan = rule_plan(5.0, 1.0, UP, (5.0, 9.0), peds, {0: "constant_velocity"}, [], True, P, ROOM)
    assert plan.d_ped_m < P.planner.d_stop_m + 2.0
    assert plan.waypoint == aside.waypoint and "walks head-on" in plan.reason
    # 0.4 m clearance: Eq. 8 stops (d_stop 0.6); the step aside keeps moving
    close = [_walker(5.1, 2.1)]
    plan = rule_plan(5.0, 1.0, UP, (5.0, 9.0), close, {0: "yield"}, [], True, P, ROOM)
    assert plan.v_ref == P.planner.yield_thresholds.v_slow_mps > 0.0
    off = replace(P, planner=replace(P.planner, step_aside_oncoming=False))
    goal = (5.0, 9.0)
    assert rule_plan(5.0, 1.0, UP, goal, close, {0: "yield"}, [], True, off, ROOM).v_ref == 0.0
    # the Ablation (no lateral steering, no reading) keeps the paper's stop
    assert rule_plan(5.0, 1.0, UP, goal, close, None, [], False, P, ROOM).v_ref == 0.0


def test_who_is_not_stepped_aside_from():
    """Walking away, crossing, behind the chair, far off the chair's line, too far ahead
    in time, standing, or read as rushing (the rush steering's case): no step aside."""
    cv = {0: "constant_velocity"}
    cases = {
        "walking away": _walker(5.0, 3.0, 0.0, 1.0),
        "crossing": _walker(4.0, 3.0, 1.0, 0.0),
        "behind": _walker(5.0, 0.5, 0.0, 1.0),
        "off the line": _walker(7.0, 4.0),
        "met after the horizon": _walker(5.0, 9.5, 0.0, -0.5),
        "standing": _walker(5.0, 3.0, 0.0, 0.0),
    }
    for what, ped in cases.items():
        assert step_aside(5.0, 1.0, UP, [ped], cv, [], ROOM, P) is None, what
    assert step_aside(5.0, 1.0, UP, [_walker(5.0, 3.0)], {0: "rush"}, [], ROOM, P) is None


def test_the_side_with_room_is_taken():
    """The chair's own side of the walker's path first; a wall, a bystander or a group's
    bubble there sends it to the other; no room on either side: None (Eq. 8 stands)."""
    cv = {0: "constant_velocity"}

    def side(x_chair, walker_x, room=ROOM, others=(), bubbles=()):
        peds = [_walker(walker_x, 4.0), *others]
        aside = step_aside(x_chair, 1.0, UP, peds, cv, list(bubbles), room, P)
        return None if aside is None else (1 if aside.waypoint[0] > walker_x else -1)

    assert side(5.2, 5.0) == 1 and side(4.8, 5.0) == -1
    assert side(8.8, 8.9) == -1  # the east wall leaves no room on the chair's own side
    bystander = (1, 6.2, 1.0, 0.3, 0.0, 0.0)
    assert side(5.2, 5.0, others=(bystander,)) == -1
    bubble = make_bubble([(5, (6.3, 0.6)), (6, (6.3, 1.6))], P)
    assert side(5.2, 5.0, bubbles=(bubble,)) == -1
    # a pair walking abreast: beside one walker is in the other's way
    partner = _walker(5.8, 4.0, pid=2)
    assert side(5.3, 5.0, others=(partner,)) == -1
    assert side(5.3, 5.0) == 1
    # a walker inside a chosen group's bubble is not stepped aside from alone: with
    # planner.step_aside_walking_groups the group is, as one walker, else the detour only
    pair = make_bubble([(0, (5.0, 4.0)), (2, (5.8, 4.0))], P)
    peds = [_walker(5.0, 4.0), partner]
    aside = step_aside(5.3, 1.0, UP, peds, cv, [pair], ROOM, P)
    assert aside is not None and aside.members == (0, 2)
    assert not 5.0 - 1.0 < aside.waypoint[0] < 5.8 + 1.0  # beside the pair, not the gap
    off = replace(P, planner=replace(P.planner, step_aside_walking_groups=False))
    assert step_aside(5.3, 1.0, UP, peds, cv, [pair], ROOM, off) is None
    # a 1.6 m corridor: a chair (0.8 m) and a person (0.6 m) cannot pass each other
    assert side(0.8, 0.8, room=(1.6, 10.0)) is None
    # a 3 m corridor has room for a tighter pass than the full passing distance
    aside = step_aside(1.5, 1.0, UP, [_walker(1.4, 4.5)], cv, [], (3.0, 10.0), P)
    assert aside is not None
    assert abs(aside.waypoint[0] - 1.4) >= P.env.r_wc_m + 0.3 + 0.1 - 1e-9
    assert aside.waypoint[0] <= 3.0 - P.env.r_wc_m - P.planner.wall_margin_m + 1e-9


def _corridor(seed_x=1.45):
    """A 3 x 16 m corridor; a person walks the length of it head-on at 1 m/s."""
    walker = PedestrianScript(0, ((1.4, 13.5), (1.5, 1.0)), 1.0)
    return Layout("corridor", 0, 3.0, 16.0, (seed_x, 0.9, UP), (seed_x, 15.0), (walker,))


def test_saatt_passes_a_walker_head_on_in_a_corridor():
    """Whole 2D episodes with the truth as the reading: SAATT passes beside the walker
    with no contact; with the step aside off it stops in the walker's way and is hit,
    as the Ablation is."""
    layout = _corridor()
    res = run_episode(World2D(P.env), SAATTMethod(P, OracleSource()), layout, P)
    assert res.metrics["success"] == 1.0
    assert res.metrics["collision_count"] == 0.0
    assert res.extras["wall_contact_steps"] == 0.0
    off = replace(P, planner=replace(P.planner, step_aside_oncoming=False))
    stopped = run_episode(World2D(P.env), SAATTMethod(off, OracleSource()), layout, off)
    assert stopped.metrics["collision_count"] > 0.0
    ablation = run_episode(World2D(P.env), AblationMethod(P), layout, P)
    assert ablation.metrics["collision_count"] > 0.0


def test_a_walking_group_coming_head_on_is_stepped_aside_from_as_one_walker():
    """A pair walking down at the chair side by side (0.8 m apart), named a group: the chair
    moves off the path of the whole pair, not into the gap beside one member; the rule
    is off with ``planner.step_aside_walking_groups`` and for a pair read as rushing."""
    pair = [_walker(4.7, 4.0, pid=0), _walker(5.5, 4.0, pid=1)]
    bubble = make_bubble([(0, (4.7, 4.0)), (1, (5.5, 4.0))], P)
    cv = {0: "constant_velocity", 1: "constant_velocity"}
    aside = step_aside(5.0, 1.0, UP, pair, cv, [bubble], ROOM, P)
    assert aside is not None and aside.members == (0, 1) and aside.pid == 0
    assert "walking group of 0+1" in aside.note
    passing = P.env.r_wc_m + 0.3 + P.planner.oncoming_margin_m
    # clear of both members' lines by the passing distance, outside the group's bubble
    assert min(abs(aside.waypoint[0] - 4.7), abs(aside.waypoint[0] - 5.5)) >= passing
    assert not 4.7 - passing < aside.waypoint[0] < 5.5 + passing
    assert math.dist(aside.waypoint, bubble.centre) >= bubble.radius_m
    off = replace(P, planner=replace(P.planner, step_aside_walking_groups=False))
    assert step_aside(5.0, 1.0, UP, pair, cv, [bubble], ROOM, off) is None
    rushing = {0: "rush", 1: "constant_velocity"}
    assert step_aside(5.0, 1.0, UP, pair, rushing, [bubble], ROOM, P) is None
    # a still group is the detour's, not a walker
    still = [_walker(4.7, 4.0, 0.0, 0.0, 0), _walker(5.5, 4.0, 0.0, 0.0, 1)]
    assert step_aside(5.0, 1.0, UP, still, cv, [bubble], ROOM, P) is None
    # the planner keeps the chair moving out of the group's way where a member ahead
    # would have stopped it (0.4 m clearance)
    close = [_walker(4.9, 2.1, pid=0), _walker(5.7, 2.1, pid=1)]
    near = make_bubble([(0, (4.9, 2.1)), (1, (5.7, 2.1))], P)
    plan = rule_plan(5.0, 1.0, UP, (5.0, 9.0), close, cv, [near], True, P, ROOM)
    assert "walking group of 0+1" in plan.reason and plan.v_ref > 0.0


def test_a_walking_group_is_met_sooner_by_a_chair_driving_at_it():
    """Four walking abreast down a 5 m corridor at 1 m/s, 7.4 m ahead: a standing chair
    meets them in 7 s, beyond the horizon; driving at them at 1.4 m/s it meets them in
    about 3 s, and steps aside now, not 3 m short of them (where it was too late and the
    oracle reading took 58 collision steps per episode, MuJoCo)."""
    four = [_walker(1.3 + 0.8 * i, 11.0, 0.0, -1.0, pid=i) for i in range(4)]
    bubble = make_bubble([(i, (1.3 + 0.8 * i, 11.0)) for i in range(4)], P)
    cv = {i: "constant_velocity" for i in range(4)}
    corridor = (5.0, 14.0)
    assert step_aside(2.4, 3.6, UP, four, cv, [bubble], corridor, P, v=0.0) is None
    aside = step_aside(2.4, 3.6, UP, four, cv, [bubble], corridor, P, v=1.4)
    assert aside is not None and aside.members == (0, 1, 2, 3) and aside.in_path
    assert not 1.0 < aside.waypoint[0] < 4.0  # beside the four, by a wall
    # a single walker is still met as by a standing chair
    one = [_walker(2.4, 11.0, 0.0, -1.0, pid=0)]
    assert step_aside(2.4, 3.6, UP, one, {0: "constant_velocity"}, [], corridor, P, v=1.4) is None


def test_a_walker_coming_up_behind_is_let_past():
    """Chair at (5, 3) facing +y at 0.5 m/s, a person 2 m behind walking the same way at
    1.4 m/s on nearly the same line: the chair moves across that line (relative to the
    chair) and its waypoint lies ahead along its heading; it does not slow below v_slow
    while in that path, nor drive faster than v_slow once out of it.
    A walker falling behind, walking away, far off the line or standing is not looked at,
    nor is anyone behind without the chair's speed or with the rule off."""
    cv = {0: "constant_velocity"}
    peds = [_walker(5.1, 1.0, 0.0, 1.4)]
    aside = step_aside(5.0, 3.0, UP, peds, cv, [], ROOM, P, v=0.5)
    assert aside is not None and aside.behind and aside.in_path and aside.pid == 0
    passing = P.env.r_wc_m + 0.3 + P.planner.oncoming_margin_m
    assert abs(aside.waypoint[0] - 5.1) >= passing  # off the walker's line
    assert aside.waypoint[1] > 3.0  # ahead: the chair drives on
    assert "comes up behind" in aside.note and "on the right" in aside.note  # chair goes west
    plan = rule_plan(5.0, 3.0, UP, (5.0, 9.0), peds, cv, [], True, P, ROOM, v=0.5)
    assert plan.waypoint == aside.waypoint and plan.v_ref == P.planner.v_nom_mps
    # at 1.5 m/s nobody walking at 1.4 m/s catches it up
    assert (
        "behind"
        not in rule_plan(5.0, 3.0, UP, (5.0, 9.0), peds, cv, [], True, P, ROOM, v=1.5).reason
    )
    # once aside it lets them pass: no faster than v_slow
    beside = rule_plan(6.3, 3.0, UP, (6.3, 9.0), peds, cv, [], True, P, ROOM, v=0.5)
    assert "keeping aside" in beside.reason
    assert beside.v_ref == P.planner.yield_thresholds.v_slow_mps
    # someone crossing behind it (walking 60 degrees off its heading), or coming at it
    # from behind its flank, is not an overtaker
    for crossing in (_walker(4.1, 1.6, 1.2, 0.7), _walker(3.0, 2.5, 1.2, 0.3)):
        assert step_aside(5.0, 3.0, UP, [crossing], cv, [], ROOM, P, v=0.5) is None
    cases = {
        "slower than the chair": _walker(5.1, 1.0, 0.0, 0.4),
        "walking away": _walker(5.1, 1.0, 0.0, -1.0),
        "off the line": _walker(7.0, 1.0, 0.0, 1.4),
        "standing": _walker(5.1, 2.0, 0.0, 0.0),
        "met after the horizon": _walker(5.0, -4.0, 0.0, 1.4),
    }
    for what, ped in cases.items():
        assert step_aside(5.0, 3.0, UP, [ped], cv, [], ROOM, P, v=0.5) is None, what
    assert step_aside(5.0, 3.0, UP, peds, cv, [], ROOM, P) is None  # no speed given
    off = replace(P, planner=replace(P.planner, step_aside_overtakers=False))
    assert step_aside(5.0, 3.0, UP, peds, cv, [], ROOM, off, v=0.5) is None


def test_people_walking_abreast_not_read_as_a_group_are_all_stepped_aside_from():
    """Three people walk down at the chair abreast, 0.8 m apart, the middle one first in
    the list and none grouped: beside the middle one's path lies another's, so the chair
    takes the spot beside an outer one, clear of all three paths (it used to give up, and
    Eq. 8 stopped it in their way)."""
    cv = {0: "constant_velocity", 1: "constant_velocity", 2: "constant_velocity"}
    abreast = [_walker(5.0, 5.0, pid=0), _walker(4.2, 5.0, pid=1), _walker(5.8, 5.0, pid=2)]
    aside = step_aside(5.0, 1.0, UP, abreast, cv, [], ROOM, P)
    assert aside is not None and aside.pid in (1, 2)
    passing = P.env.r_wc_m + 0.3 + P.planner.oncoming_margin_m
    assert not 4.2 - passing < aside.waypoint[0] < 5.8 + passing


def test_a_walking_group_coming_up_behind_is_let_past_as_one_walker():
    """A pair walking side by side (0.8 m apart, named a group) comes up behind the chair
    at 1.4 m/s: the chair moves off the path of the whole pair, outside its bubble, and
    drives on; with ``planner.step_aside_walking_groups`` off the members, being in a
    bubble, are not looked at (the earlier behaviour: the pair walked into the chair)."""
    pair = [_walker(4.7, 1.0, 0.0, 1.4, 0), _walker(5.5, 1.0, 0.0, 1.4, 1)]
    bubble = make_bubble([(0, (4.7, 1.0)), (1, (5.5, 1.0))], P)
    cv = {0: "constant_velocity", 1: "constant_velocity"}
    aside = step_aside(5.0, 3.0, UP, pair, cv, [bubble], ROOM, P, v=0.5)
    assert aside is not None and aside.behind and aside.members == (0, 1)
    assert "walking group of 0+1 comes up behind" in aside.note
    passing = P.env.r_wc_m + 0.3 + P.planner.oncoming_margin_m
    assert not 4.7 - passing < aside.waypoint[0] < 5.5 + passing  # off both members' lines
    assert aside.waypoint[1] > 3.0  # ahead: the chair drives on
    off = replace(P, planner=replace(P.planner, step_aside_walking_groups=False))
    assert step_aside(5.0, 3.0, UP, pair, cv, [bubble], ROOM, off, v=0.5) is None


def test_a_corridor_just_wide_enough_for_two_gives_a_tight_pass(monkeypatch):
    """A 2.6 m corridor, a walker coming head-on along its middle: no spot beside their
    path keeps the wall margin from the walls, so the chair's spot keeps TIGHT_WALL_M from
    them instead of the chair stopping in the walker's way (the pass still keeps
    FREE_GAP_M from the walker); where the corridor is narrower still, Eq. 8's stop stands
    (None)."""
    from saatt_mj.nav import oncoming

    cv = {0: "constant_velocity"}
    walker = [_walker(1.3, 8.9, 0.0, -1.2)]
    aside = step_aside(1.28, 5.4, UP, walker, cv, [], (2.6, 14.0), P)
    assert aside is not None and aside.in_path and "stepping aside" in aside.note
    assert abs(aside.waypoint[0] - 1.3) >= P.env.r_wc_m + 0.3 + oncoming.FREE_GAP_M - 1e-9
    assert P.env.r_wc_m <= aside.waypoint[0] <= 2.6 - P.env.r_wc_m  # inside the walls
    narrower = [_walker(1.1, 8.9, 0.0, -1.2)]
    assert step_aside(1.1, 5.4, UP, narrower, cv, [], (2.2, 14.0), P) is None
    # with the tight wall margin as wide as the planner's, nothing fits there
    monkeypatch.setattr(oncoming, "TIGHT_WALL_M", P.planner.wall_margin_m)
    assert step_aside(1.28, 5.4, UP, walker, cv, [], (2.6, 14.0), P) is None
    monkeypatch.undo()
    # a whole 2D episode (the truth as the reading) collides less than with the rule off
    script = PedestrianScript(0, ((1.4, 13.7), (1.2, 0.4)), 1.2)
    layout = Layout("narrow", 0, 2.6, 14.0, (1.25, 1.1, UP), (1.3, 12.2), (script,))
    res = run_episode(World2D(P.env), SAATTMethod(P, OracleSource()), layout, P)
    off = replace(P, planner=replace(P.planner, step_aside_oncoming=False))
    stopped = run_episode(World2D(P.env), SAATTMethod(off, OracleSource()), layout, off)
    assert res.metrics["success"] == 1.0
    assert res.metrics["collision_count"] < stopped.metrics["collision_count"]


def _overtaken(params):
    """A 3.5 x 16 m corridor; the chair drives at params' v_nom, a person starts 4 m
    behind it on almost its line and walks the corridor's length at 1.3 m/s."""
    walker = PedestrianScript(0, ((0.3, 1.6), (15.5, 1.6)), 1.3)
    layout = Layout("overtaken", 0, 16.0, 3.5, (4.3, 1.75, 0.0), (14.5, 1.75), (walker,))
    return run_episode(World2D(params.env), SAATTMethod(params, OracleSource()), layout, params)


def test_saatt_lets_a_faster_walker_past_in_a_corridor():
    """Whole 2D episodes with a chair slower than the walker behind it (v_nom 0.6 m/s):
    SAATT moves aside and the walker passes with no contact; with the rule off the walker
    walks into the chair's back."""
    slow = replace(P, planner=replace(P.planner, v_nom_mps=0.6))
    res = _overtaken(slow)
    assert res.metrics["success"] == 1.0
    assert res.metrics["collision_count"] == 0.0
    assert res.extras["wall_contact_steps"] == 0.0
    off = replace(slow, planner=replace(slow.planner, step_aside_overtakers=False))
    assert _overtaken(off).metrics["collision_count"] > 0.0

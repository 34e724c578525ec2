"""The rule-based motion planner shared by SAATT and the Ablation (Eqs. 8-9).

Pure functions over plain numbers so that SAATT's rollouts can call them cheaply.
``d_ped`` is the clearance to the nearest pedestrian ahead of the wheelchair (centre
distance minus both radii; "ahead" = within ``ahead_half_angle_deg`` of the heading).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from saatt_mj.nav.bubbles import Bubble as Bubble
from saatt_mj.nav.bubbles import Vec as Vec
from saatt_mj.nav.bubbles import avoid_radius as avoid_radius
from saatt_mj.nav.bubbles import bubble_radius as bubble_radius
from saatt_mj.nav.bubbles import lone_person_bubbles as lone_person_bubbles
from saatt_mj.nav.bubbles import make_bubble as make_bubble
from saatt_mj.nav.detour import STOP_APPROACH_M as STOP_APPROACH_M
from saatt_mj.nav.detour import DetourPlan as DetourPlan
from saatt_mj.nav.detour import detour_waypoint as detour_waypoint
from saatt_mj.nav.detour import plan_detour as plan_detour
from saatt_mj.nav.oncoming import FREE_GAP_M, group_units, step_aside, walking_units
from saatt_mj.nav.overtake import overtake
from saatt_mj.nav.walls import clamp_into_room, facing_wall
from saatt_mj.params import IntentThresholds, Params


@dataclass(frozen=True)
class PlanOutput:
    """A planner decision: waypoint (m), v_ref (m/s) and why."""

    waypoint: Vec
    v_ref: float
    d_ped_m: float
    nearest_id: int | None
    intent: str
    detour: Vec | None
    lateral: bool
    reason: str
    detour_plan: DetourPlan | None = None
    brake: bool = False  # brake at a_min: turning on the spot away from a wall


def thresholds_for(intent: str, params: Params) -> IntentThresholds | None:
    """Eq. 8's intent-dependent thresholds; None for constant velocity (v_nom)."""
    if intent == "yield":
        return params.planner.yield_thresholds
    if intent == "rush":
        return params.planner.rush_thresholds
    return None


def v_ref_for(intent: str, d_ped_m: float, params: Params) -> float:
    """Eq. 8 (``eq:v_ref``) plus the safety stop at d_stop that applies to every intent."""
    pl = params.planner
    th = thresholds_for(intent, params)
    if th is None:
        return 0.0 if d_ped_m < pl.d_stop_m else pl.v_nom_mps
    if d_ped_m < th.d_stop_m:
        return 0.0
    if d_ped_m < th.d_slow_m:
        return th.v_slow_mps
    return pl.v_nom_mps


SQUEEZE_FLOOR_M = 0.05  # passing closely, a still person nearer than this still stops it (m)
SQUEEZE_SIDE_DEG = 60.0  # beyond this bearing from the heading a still person is beside (deg)
_BESIDE_COS = math.cos(math.radians(SQUEEZE_SIDE_DEG))


def _nearest_ahead(
    x: float,
    y: float,
    theta: float,
    peds: list[tuple[int, float, float, float, float, float]],
    params: Params,
    still_floor_m: float = 0.0,
    still_cos: float | None = None,
    among: frozenset[int] | None = None,
    passing: frozenset[int] = frozenset(),
) -> tuple[float, int | None, Vec | None]:
    """(d_ped m, its id, where it will be after ``rush_prediction_s`` at alpha_rush times
    its velocity) of the nearest pedestrian ahead (``peds`` as in :func:`rule_plan`). With
    ``still_cos``, a still pedestrian (of ``among``; None: anyone) whose bearing's cosine
    from the heading is at most ``still_cos`` counts only when their clearance is below
    ``still_floor_m``. The walkers in ``passing`` (being overtaken on a lane beside their
    path) count only within ``FREE_GAP_M``."""
    pl, env = params.planner, params.env
    cos_limit = math.cos(math.radians(pl.ahead_half_angle_deg))
    hx, hy = math.cos(theta), math.sin(theta)
    d_ped, nearest, near_xy = math.inf, None, None
    for pid, px, py, pr, pvx, pvy in peds:
        dx, dy = px - x, py - y
        dist = math.hypot(dx, dy)
        bearing_cos = (dx * hx + dy * hy) / dist if dist > 1e-9 else 1.0
        if bearing_cos < cos_limit:
            continue
        clearance = dist - env.r_wc_m - pr
        if pid in passing and clearance >= FREE_GAP_M:
            continue
        if (
            still_cos is not None
            and clearance >= still_floor_m
            and bearing_cos <= still_cos
            and math.hypot(pvx, pvy) < pl.still_speed_mps
            and (among is None or pid in among)
        ):
            continue
        if clearance < d_ped:
            lead = pl.rush_prediction_s * params.rollout.alpha_rush
            d_ped, nearest, near_xy = clearance, pid, (px + pvx * lead, py + pvy * lead)
    return d_ped, nearest, near_xy


def _stopped_yielders(
    peds: list[tuple[int, float, float, float, float, float]],
    intents: dict[int, str] | None,
    params: Params,
) -> frozenset[int]:
    """Ids of the still pedestrians read as yielding, members of a chosen group too: they
    wait for the chair to pass, which passes them slowly (``planner.pass_stopped_yielders``;
    empty when off or with no reading). For a member only Eq. 8's stop changes: the
    detour round the group keeps its clearance from every member."""
    pl = params.planner
    if not (pl.pass_stopped_yielders and pl.pass_still_people) or intents is None:
        return frozenset()
    return frozenset(
        q[0]
        for q in peds
        if intents.get(q[0]) == "yield" and math.hypot(q[4], q[5]) < pl.still_speed_mps
    )


def _eq8(
    nearest: int | None,
    d_ped_m: float,
    intents: dict[int, str] | None,
    params: Params,
    stopped: frozenset[int] = frozenset(),
) -> tuple[str, float]:
    """The intent read for the nearest pedestrian ahead and Eq. 8's v_ref (m/s) for it.
    A yielder among ``stopped`` (still, to be passed: ``planner.pass_stopped_yielders``)
    is passed slowly: the constant-velocity stop at d_stop, the yield set's v_slow within
    its d_slow."""
    intent = "constant_velocity"
    if nearest is not None and intents is not None:
        intent = intents.get(nearest, "constant_velocity")
    if intent == "yield" and nearest in stopped:
        th = params.planner.yield_thresholds
        v = v_ref_for("constant_velocity", d_ped_m, params)
        return intent, min(v, th.v_slow_mps) if d_ped_m < th.d_slow_m else v
    return intent, v_ref_for(intent, d_ped_m, params)


def _plan_route(
    p: Vec,
    goal: Vec,
    route: list[Bubble],
    lone: list[Bubble],
    params: Params,
    room: tuple[float, float] | None,
    others: tuple[tuple[float, float, float], ...],
    movers: tuple[tuple[float, float, float, float, float], ...],
    drifts: dict[tuple[int, ...], Vec] | None = None,
) -> tuple[DetourPlan | None, list[Bubble]]:
    """:func:`plan_detour` over the bubbles of ``route``, and the bubbles of one (of
    ``lone``) left out of it: a lone person with no room to pass on either side gets no
    detour (the paper's planner: slow, stop, and the recovery), never a wait that lasts as
    long as they stand there."""
    blocked: list[Bubble] = []
    dplan = plan_detour(p, goal, route, params, room, others, movers, drifts)
    while dplan is not None and dplan.mode == "blocked" and dplan.bubble in lone:
        blocked.append(dplan.bubble)
        route = [b for b in route if b != dplan.bubble]
        dplan = plan_detour(p, goal, route, params, room, others, movers, drifts)
    return dplan, blocked


def _walking_drifts(
    peds: list[tuple[int, float, float, float, float, float]],
    bubbles: list[Bubble],
    params: Params,
) -> dict[tuple[int, ...], Vec] | None:
    """Per bubble's ``members``: their mean velocity (m/s) where every member is seen
    walking (the walking groups of :func:`group_units`; ``peds`` as in :func:`rule_plan`);
    None with ``planner.detour_behind_walkers`` off and ``planner.detour_predict_s`` 0 (the
    detour then ignores how groups walk)."""
    pl = params.planner
    if not (pl.detour_behind_walkers or pl.detour_predict_s > 0.0) or not bubbles:
        return None
    return {members: (u[4], u[5]) for u, members in group_units(peds, bubbles, params)}


def rule_plan(
    x: float,
    y: float,
    theta: float,
    goal: Vec,
    peds: list[tuple[int, float, float, float, float, float]],
    intents: dict[int, str] | None,
    bubbles: list[Bubble],
    lateral_steering: bool,
    params: Params,
    room: tuple[float, float] | None = None,
    pass_still: bool = False,
    v: float | None = None,
) -> PlanOutput:
    """Waypoint and v_ref for the wheelchair at (x, y, theta).

    ``peds``: (id, x, y, radius, vx, vy) of every pedestrian; ``intents``: the chosen
    hypothesis's intent per id (None: all constant velocity, as in the Ablation);
    ``bubbles``: social bubbles to route around; ``lateral_steering``: steer away from
    a pedestrian expected to rush (SAATT only): away from where it will be after
    ``rush_prediction_s`` at alpha_rush times its velocity, i.e. behind it. ``room``
    (width, height) m makes the detour keep the chair's footprint inside the walls and
    pick the side with room (:func:`plan_detour`); still pedestrians outside the bubbles
    count as bystanders there. ``pass_still`` (SAATT, with ``planner.pass_still_people``):
    a still pedestrian outside the bubbles whom ``intents`` reads as constant velocity is
    passed like a group, around a bubble of one (:func:`lone_person_bubbles`). With
    ``lateral_steering`` and ``planner.step_aside_oncoming``, the chair steps out of the
    path of a walker not read as rushing who walks head-on at it
    (:func:`saatt_mj.nav.oncoming.step_aside`; while the chair waits before a group, from
    any walker coming at it). Where a bubble leaves no room at d_stop, the detour passes
    it closely and slowly (``planner.squeeze_past_groups``, :func:`plan_detour`); still
    people it passes that way, and (with ``pass_still``) still people of a bubble beside
    the chair, then stop it only within ``SQUEEZE_FLOOR_M``. With ``pass_still``, a still
    pedestrian read as yielding is passed like a still bystander, at the yield set's
    v_slow within its d_slow (``planner.pass_stopped_yielders``). ``v`` (the chair's speed,
    m/s; with ``planner.step_aside_overtakers``): the chair also moves out of the path of a
    walker overtaking it, at no less than v_slow, and once out of their path drives on at
    no more than v_slow, so that they pass. With ``pass_still`` and
    ``planner.overtake_slower_walkers``, a slower walker (or a walking group named as one)
    ahead on the chair's way is overtaken on a lane beside their path where there is room
    (:func:`saatt_mj.nav.overtake.overtake`), unless a detour round people standing in the
    way is needed first. At a wall and heading into it, the chair turns on the spot first,
    braking (:func:`saatt_mj.nav.walls.facing_wall`; needs ``room``).
    """
    pl = params.planner
    lone = lone_person_bubbles(peds, intents, bubbles, params, goal) if pass_still else []
    # SAATT: a slower walker ahead on the chair's way is overtaken where there is room
    ahead = None
    # the walking groups, each one walker, for the overtake and the step aside (None: the
    # step aside, if it runs, builds them)
    overtaking = pass_still and pl.overtake_slower_walkers
    units = walking_units(peds, bubbles, params) if overtaking else None
    if overtaking:
        ahead = overtake(x, y, theta, goal, peds, list(bubbles) + lone, units, room, params)
    overtaken = frozenset(ahead.members) if ahead is not None else frozenset()
    # SAATT, after a close pass (the squeeze below): a still person of a bubble beside the
    # chair no longer stops it; Eq. 8 keeps everyone within SQUEEZE_SIDE_DEG of the heading
    passed = frozenset(m for b in list(bubbles) + lone for m in b.members)
    beside = _BESIDE_COS if pass_still and pl.squeeze_past_groups and passed else None
    d_ped, nearest, near_xy = _nearest_ahead(
        x, y, theta, peds, params, SQUEEZE_FLOOR_M, beside, passed, overtaken
    )
    stopped = _stopped_yielders(peds, intents, params) if pass_still else frozenset()
    intent, v_ref = _eq8(nearest, d_ped, intents, params, stopped)

    dplan = None
    if bubbles or lone:
        in_groups = {m for b in bubbles for m in b.members}
        still = pl.still_speed_mps
        others = tuple(
            (q[1], q[2], q[3])
            for q in peds
            if q[0] not in in_groups and math.hypot(q[4], q[5]) < still
        )
        movers = tuple(
            (q[1], q[2], q[3], q[4], q[5]) for q in peds if math.hypot(q[4], q[5]) >= still
        )
        everyone = list(bubbles) + lone
        drifts = _walking_drifts(peds, bubbles, params)
        # the walking group overtaken is passed on its lane, not round its bubble
        route = [b for b in everyone if not (ahead and set(b.members) <= overtaken)]
        args = (lone, params, room, others, movers, drifts)
        dplan, blocked = _plan_route((x, y), goal, route, *args)
        if dplan is not None and ahead is not None:
            # a detour round people standing in the way comes first: no overtaking then
            ahead, overtaken = None, frozenset()
            dplan, blocked = _plan_route((x, y), goal, everyone, *args)
            d_ped, nearest, near_xy = _nearest_ahead(
                x, y, theta, peds, params, SQUEEZE_FLOOR_M, beside, passed
            )
            intent, v_ref = _eq8(nearest, d_ped, intents, params, stopped)
        lone = [b for b in lone if b not in blocked]
    detour = None if dplan is None else dplan.waypoint
    if dplan is not None and dplan.squeeze:
        # the squeeze's circle keeps planner.squeeze_clearance_m from the still people it
        # passes: Eq. 8's stop at d_stop would halt the chair beside them for good
        d_ped, nearest, near_xy = _nearest_ahead(
            x, y, theta, peds, params, SQUEEZE_FLOOR_M, 1.0, None
        )
        intent, v_ref = _eq8(nearest, d_ped, intents, params, stopped)
    v_eq8 = v_ref
    held = dplan is not None and dplan.hold
    if dplan is not None:
        v_ref = 0.0 if dplan.hold else min(v_ref, dplan.v_cap_mps)
    waypoint = detour if detour is not None else goal
    if ahead is not None:
        waypoint = ahead.waypoint
    lateral = False
    if (
        lateral_steering
        and intent == "rush"
        and near_xy is not None
        and d_ped < pl.rush_active_distance_m
    ):
        wx, wy = waypoint[0] - x, waypoint[1] - y
        norm = math.hypot(wx, wy)
        if norm > 1e-9:
            ux, uy = wx / norm, wy / norm
            nx, ny = -uy, ux  # left normal of the way
            if (near_xy[0] - x) * nx + (near_xy[1] - y) * ny > 0:
                nx, ny = -nx, -ny  # predicted pedestrian on the left: steer right
            reach = min(pl.waypoint_lookahead_m, norm)
            # within a lookahead of the goal the offset shrinks with the distance left, so
            # the chair still arrives: the full offset beside the goal ran it on past the
            # goal into the wall at 1.4 m/s (D_crowd seed 21, MuJoCo)
            to_goal = math.hypot(goal[0] - x, goal[1] - y)
            offset = pl.rush_lateral_offset_m * min(1.0, to_goal / pl.waypoint_lookahead_m)
            # inside the walls by the chair's footprint: a sideways point beyond them
            # drove the chair into the wall by the goal, where it wedged (it cannot reverse)
            waypoint = clamp_into_room(
                (x + ux * reach + nx * offset, y + uy * reach + ny * offset), room, params
            )
            lateral = True
    aside = None
    if not lateral and lateral_steering and pl.step_aside_oncoming and intents is not None:
        # waiting before a group, the chair's heading says nothing of who walks at it
        aside = step_aside(
            x, y, theta, peds, intents, list(bubbles) + lone, room, params, held, v, units
        )
    if aside is not None and aside.behind:
        waypoint = aside.waypoint
        v_slow = pl.yield_thresholds.v_slow_mps
        if not aside.in_path:
            # aside: slow, so that they pass soon (side by side at one speed in a
            # corridor, the chair was pushed past its goal into the end wall)
            v_ref = min(v_ref, v_slow)
        elif v_eq8 > 0.0:
            # stopping for them would bring them on sooner: out of their path, not slower
            # than v_slow (Eq. 8's stop for someone ahead stands)
            v_ref = max(v_ref, v_slow)
    elif aside is not None:
        waypoint = aside.waypoint
        if aside.in_path and not (v_eq8 == 0.0 and nearest not in aside.members):
            # standing still in the path of someone who keeps walking is a collision
            # waiting: keep moving, slowly, out of it (unless another person ahead stops us)
            v_ref = pl.yield_thresholds.v_slow_mps

    at_wall = facing_wall(x, y, theta, waypoint, room, params)
    if at_wall:
        v_ref = 0.0  # driving on would press the chair's front against the wall

    parts = []
    if nearest is not None and d_ped < 3.0:
        parts.append(f"pedestrian {nearest} {intent.replace('_', ' ')} at {d_ped:.1f} m clearance")
    parts.append(
        "stopping"
        if v_ref == 0.0
        else ("slowing to" if v_ref < pl.v_nom_mps else "driving at") + f" {v_ref:.2f} m/s"
    )
    if lateral:
        parts.append("steering away from the rushing pedestrian")
    if aside is not None:
        parts.append(aside.note)
    if at_wall:
        parts.append("turning away from the wall on the spot")
    if ahead is not None:
        parts.append(ahead.note)
    if dplan is not None:
        parts.append(dplan.note)
    return PlanOutput(
        waypoint, v_ref, d_ped, nearest, intent, detour, lateral, "; ".join(parts), dplan, at_wall
    )

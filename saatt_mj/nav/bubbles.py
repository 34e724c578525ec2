"""Social bubbles for the rule planner (Eq. 9): a group's bubble, the avoidance circle a
detour keeps from it, and the bubbles of one for lone still people (beyond the paper).
:mod:`saatt_mj.nav.planner` plans the detours round them."""

from __future__ import annotations

import math
from dataclasses import dataclass

from saatt_mj.params import Params

Vec = tuple[float, float]

GOAL_MARGIN_M = 0.1  # a goal this far outside the bubble can be reached without entering it


@dataclass(frozen=True)
class Bubble:
    """A social bubble (Eq. 9): centre (m), radius (m) and the member ids."""

    centre: Vec
    radius_m: float
    members: tuple[int, ...]
    extent_m: float = 0.0  # largest member distance from the centre (m)
    member_xy: tuple[Vec, ...] = ()  # member positions (m), in ``members`` order

    def to_dict(self) -> dict:
        return {"centre": list(self.centre), "radius": self.radius_m, "members": list(self.members)}


def bubble_radius(p1: Vec, p2: Vec, r_ped_m: float, m_personal_m: float, m_group_m: float) -> float:
    """Eq. 9: half the member distance plus r_ped + m_personal + m_group (m)."""
    return 0.5 * math.dist(p1, p2) + r_ped_m + m_personal_m + m_group_m


def make_bubble(members: list[tuple[int, Vec]], params: Params) -> Bubble:
    """The bubble of a group: for two members exactly Eq. 9; for more, the centroid and
    the largest member distance from it in place of half the pair distance."""
    xs = [p for _, p in members]
    cx = sum(p[0] for p in xs) / len(xs)
    cy = sum(p[1] for p in xs) / len(xs)
    half = max(math.dist((cx, cy), p) for p in xs)
    pl = params.planner
    ordered = sorted(members, key=lambda m: m[0])
    return Bubble(
        (cx, cy),
        half + params.env.r_ped_m + pl.m_personal_m + pl.m_group_m,
        tuple(i for i, _ in ordered),
        half,
        tuple((float(q[0]), float(q[1])) for _, q in ordered),
    )


def avoid_radius(b: Bubble, params: Params) -> float:
    """The full avoidance circle (m): bubble + clearance, and enough to keep the chair's
    clearance from the outermost member above d_stop (see docs/paper_mapping.md)."""
    pl, env = params.planner, params.env
    return max(
        b.radius_m + pl.detour_clearance_m,
        b.extent_m + env.r_ped_m + env.r_wc_m + pl.d_stop_m + 0.5 * pl.detour_clearance_m,
    )


def lone_person_bubbles(
    peds: list[tuple[int, float, float, float, float, float]],
    intents: dict[int, str] | None,
    bubbles: list[Bubble],
    params: Params,
    goal: Vec,
) -> list[Bubble]:
    """A bubble of one per still pedestrian outside ``bubbles`` whom ``intents`` reads as
    constant velocity, or as yielding (``planner.pass_stopped_yielders``: a yielder who
    has stopped waits for the chair to pass) (``peds`` as in :func:`rule_plan`): the
    planner passes a person standing in its way, with the clearance it keeps from a
    group's outermost member, instead of stopping before them. The bubble (r_ped + r_wc +
    m_personal) is where the chair's centre may not go even where walls or bystanders
    shrink the detour: its footprint then keeps m_personal from the person. A person
    standing beside the goal, within the avoidance circle of it but with the goal outside
    the bubble, gets one too: the detour passes them on the shorter free arc and turns in
    to the goal (``turn_in``). Without it the chair drove at them at v_nom, and Eq. 8's stop
    at d_stop came too late to brake (a person 1.2 m before the goal: 23-25 collision steps
    per episode, MuJoCo; a yielder read as yielding only 0.8 m away, likewise). A person
    with the goal inside the bubble gets none: the chair drives up to the goal as the
    paper's planner does (stopping d_stop short of them), never holds off it for as long as
    they stand there. Beyond the paper (``planner.pass_still_people``;
    docs/paper_mapping.md)."""
    pl = params.planner
    if not pl.pass_still_people:
        return []
    in_groups = {m for b in bubbles for m in b.members}
    passed = ("constant_velocity", "yield") if pl.pass_stopped_yielders else ("constant_velocity",)
    out = []
    for pid, px, py, pr, pvx, pvy in peds:
        if pid in in_groups or math.hypot(pvx, pvy) >= pl.still_speed_mps:
            continue
        if intents is not None and intents.get(pid, "constant_velocity") not in passed:
            continue
        radius = pr + params.env.r_wc_m + pl.m_personal_m
        b = Bubble((px, py), radius, (pid,), 0.0, ((px, py),))
        if math.dist(goal, (px, py)) > radius + GOAL_MARGIN_M:
            out.append(b)
    return out

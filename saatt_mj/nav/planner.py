"""The rule-based motion planner shared by SAATT and the Ablation (Eqs. 8-9).

Pure functions over plain numbers so that SAATT's rollouts can call them cheaply.
``d_ped`` is the clearance to the nearest pedestrian ahead of the wheelchair (centre
distance minus both radii; "ahead" = within ``ahead_half_angle_deg`` of the heading).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from saatt_mj.params import IntentThresholds, Params

Vec = tuple[float, float]


@dataclass(frozen=True)
class Bubble:
    """A social bubble (Eq. 9): centre (m), radius (m) and the member ids."""

    centre: Vec
    radius_m: float
    members: tuple[int, ...]
    extent_m: float = 0.0  # largest member distance from the centre (m)

    def to_dict(self) -> dict:
        return {"centre": list(self.centre), "radius": self.radius_m, "members": list(self.members)}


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
    return Bubble(
        (cx, cy),
        half + params.env.r_ped_m + pl.m_personal_m + pl.m_group_m,
        tuple(sorted(i for i, _ in members)),
        half,
    )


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


def detour_waypoint(p: Vec, goal: Vec, bubbles: list[Bubble], params: Params) -> Vec | None:
    """A waypoint along the tangent of the first bubble that blocks the way to the goal.

    The avoidance circle has the bubble's radius plus ``detour_clearance_m``, and at least
    the radius that keeps the chair's clearance from every member above ``d_stop``
    (members at the bubble's rim would otherwise trigger the safety stop on the detour).
    A bubble blocks when the segment to the goal passes within that circle, its centre
    lies ahead and the goal lies outside it. The wheelchair passes on the side it is
    already on.
    """
    pl = params.planner
    gx, gy = goal[0] - p[0], goal[1] - p[1]
    seg_len = math.hypot(gx, gy)
    if seg_len < 1e-9:
        return None
    ux, uy = gx / seg_len, gy / seg_len
    best: tuple[float, Vec] | None = None
    env = params.env
    for b in bubbles:
        r_avoid = max(
            b.radius_m + pl.detour_clearance_m,
            b.extent_m + env.r_ped_m + env.r_wc_m + pl.d_stop_m + 0.5 * pl.detour_clearance_m,
        )
        if math.dist(goal, b.centre) <= r_avoid:
            continue
        wx, wy = b.centre[0] - p[0], b.centre[1] - p[1]
        along = wx * ux + wy * uy
        if along <= 0.0:
            continue
        t = min(along, seg_len)
        lateral = math.hypot(wx - t * ux, wy - t * uy)
        if lateral >= r_avoid:
            continue
        dist = math.hypot(wx, wy)
        side = 1.0 if (ux * wy - uy * wx) > 0 else -1.0  # +1: centre left of the way, pass right
        bx, by = wx / max(dist, 1e-9), wy / max(dist, 1e-9)
        if dist > r_avoid:
            beta = -side * math.asin(r_avoid / dist)
            dx = bx * math.cos(beta) - by * math.sin(beta)
            dy = bx * math.sin(beta) + by * math.cos(beta)
        else:  # inside the avoidance ring: move along the circle and outwards
            dx, dy = (-side * -by) - 0.5 * bx, (-side * bx) - 0.5 * by
            norm = math.hypot(dx, dy)
            dx, dy = dx / norm, dy / norm
        reach = pl.detour_lookahead_m
        wp = (p[0] + dx * reach, p[1] + dy * reach)
        if best is None or along < best[0]:
            best = (along, wp)
    return None if best is None else best[1]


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
) -> PlanOutput:
    """Waypoint and v_ref for the wheelchair at (x, y, theta).

    ``peds``: (id, x, y, radius, vx, vy) of every pedestrian; ``intents``: the chosen
    hypothesis's intent per id (None: all constant velocity, as in the Ablation);
    ``bubbles``: social bubbles to route around; ``lateral_steering``: steer away from
    a pedestrian expected to rush (SAATT only): away from where it will be after
    ``rush_prediction_s`` at alpha_rush times its velocity, i.e. behind it.
    """
    pl, env = params.planner, params.env
    cos_limit = math.cos(math.radians(pl.ahead_half_angle_deg))
    hx, hy = math.cos(theta), math.sin(theta)
    d_ped, nearest, near_xy = math.inf, None, None
    for pid, px, py, pr, pvx, pvy in peds:
        dx, dy = px - x, py - y
        dist = math.hypot(dx, dy)
        if dist > 1e-9 and (dx * hx + dy * hy) / dist < cos_limit:
            continue
        clearance = dist - env.r_wc_m - pr
        if clearance < d_ped:
            lead = pl.rush_prediction_s * params.rollout.alpha_rush
            d_ped, nearest, near_xy = clearance, pid, (px + pvx * lead, py + pvy * lead)
    intent = "constant_velocity"
    if nearest is not None and intents is not None:
        intent = intents.get(nearest, "constant_velocity")
    v_ref = v_ref_for(intent, d_ped, params)

    detour = detour_waypoint((x, y), goal, bubbles, params) if bubbles else None
    waypoint = detour if detour is not None else goal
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
            waypoint = (
                x + ux * reach + nx * pl.rush_lateral_offset_m,
                y + uy * reach + ny * pl.rush_lateral_offset_m,
            )
            lateral = True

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
    if detour is not None:
        parts.append(
            "detouring around the social bubble of "
            + ", ".join("+".join(str(m) for m in b.members) for b in bubbles)
        )
    return PlanOutput(waypoint, v_ref, d_ped, nearest, intent, detour, lateral, "; ".join(parts))

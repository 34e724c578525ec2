"""Overtaking a slower walker ahead who walks the chair's way (SAATT, beyond the paper).

Eq. 8 slows and stops the chair for whoever is ahead, and a walking group's bubble is a
detour round people who stand still. So behind a person or a walking group who walks
the chair's way more slowly, the chair crawled the whole corridor behind them (a walker
at 0.5 m/s in a 3 m corridor: 22 s to the goal against A*'s 9 s), or waited before the
group's bubble, which moved on with them. Where there is room beside their path, the
chair now passes them as people do: out to a lane beside their path, past them at the
lane's distance, and back to its way once they are behind it.

Pure functions over plain numbers (positions m, velocities m/s), like the planner, so
that SAATT's rollouts can call them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from saatt_mj.nav.bubbles import Bubble, Vec
from saatt_mj.nav.oncoming import AIM_BEYOND_M, AIM_STEP_M, KEEP_M, TIGHT_WALL_M, clear_of
from saatt_mj.nav.walls import clamp_into_room, inside_walls
from saatt_mj.params import Params

RANGE_M = 4.0  # a walker this far ahead (clearance, m) or nearer is overtaken
LEAD_M = 1.5  # the lane's waypoint lies this far ahead of the chair along it (m)
LANE_STEP_M = 0.25  # the lane is checked for room every this many metres along it
SPEED_SHARE = 2.0 / 3.0  # overtake a walker no faster than this share of v_nom along the way
HALF_ANGLE_DEG = 25.0  # a walker within this of the chair's way walks its way (deg)
HORIZON_STEP_S = 0.5  # others' straight paths are checked against the lane this often (s)


@dataclass(frozen=True)
class Overtake:
    """The lane past a slower walker ahead: ``waypoint`` (m) on it, the walker's ``pid``
    (a walking group: its lowest member) and ``members``, the lane's distance from their
    path (``lateral_m``), and ``note`` for the rationale."""

    waypoint: Vec
    pid: int
    members: tuple[int, ...]
    lateral_m: float
    note: str


def _ahead_of(
    x: float,
    y: float,
    theta: float,
    goal: Vec,
    unit: tuple[int, float, float, float, float, float],
    params: Params,
) -> tuple[float, float] | None:
    """(clearance ahead m, lateral offset m from the chair's way) of ``unit`` (id, x, y,
    radius, vx, vy) when it walks the chair's way to ``goal`` (within ``HALF_ANGLE_DEG``)
    at no more than ``SPEED_SHARE`` of v_nom along it, within
    ``RANGE_M`` ahead of the chair and short of the goal, and is in the way: the chair's
    straight way passes nearer than r_wc + its radius + ``planner.oncoming_margin_m``
    (and they are d_stop or more ahead), or the chair is already on a lane beside their
    path (between their personal space and :func:`lane_distance` from it, heading within
    ``HALF_ANGLE_DEG`` of their way) and not yet ``KEEP_M`` past them. Turning back to
    its way while still beside them took the chair within 0.12 m of them."""
    pl, env = params.planner, params.env
    _, px, py, pr, vx, vy = unit
    gx, gy = goal[0] - x, goal[1] - y
    to_goal = math.hypot(gx, gy)
    speed = math.hypot(vx, vy)
    if to_goal < 1e-9 or speed < pl.still_speed_mps:
        return None
    ux, uy = gx / to_goal, gy / to_goal
    if vx * ux + vy * uy < math.cos(math.radians(HALF_ANGLE_DEG)) * speed:
        return None  # not walking the chair's way
    if vx * ux + vy * uy > SPEED_SHARE * pl.v_nom_mps:
        return None  # hardly slower than the chair: it follows them
    dx, dy = px - x, py - y
    along = dx * ux + dy * uy
    clearance = math.hypot(dx, dy) - env.r_wc_m - pr
    if along >= to_goal or clearance > RANGE_M:
        return None
    lateral = ux * dy - uy * dx  # left of the way: positive
    if (
        along > 0.0
        and abs(lateral) < env.r_wc_m + pr + pl.oncoming_margin_m
        and clearance >= pl.d_stop_m
    ):
        # (not from within d_stop: a crosser the chair touched in MuJoCo moved its way
        # for a moment, and Eq. 8's stop is what holds there)
        return clearance, lateral
    # on the lane already: keep to it until they are KEEP_M behind the chair
    beside = abs((vx * dy - vy * dx) / speed)  # the chair's distance from their path
    on_lane = env.r_wc_m + pr + pl.m_personal_m - AIM_STEP_M <= beside
    heading_along = vx * math.cos(theta) + vy * math.sin(theta)
    parallel = heading_along >= math.cos(math.radians(HALF_ANGLE_DEG)) * speed
    if on_lane and parallel and beside <= lane_distance(pr, params) + AIM_STEP_M:
        if along > -(env.r_wc_m + pr + KEEP_M):
            return clearance, lateral
    return None


def lane_distance(radius_m: float, params: Params) -> float:
    """The lane's full distance from the path of a walker of ``radius_m`` (m): r_wc +
    radius + ``planner.oncoming_margin_m`` + ``AIM_BEYOND_M``."""
    return params.env.r_wc_m + radius_m + params.planner.oncoming_margin_m + AIM_BEYOND_M


def _lane_free(
    q: Vec,
    members: tuple[int, ...],
    peds: list[tuple[int, float, float, float, float, float]],
    bubbles: list[Bubble],
    room: tuple[float, float] | None,
    params: Params,
    wall_m: float | None,
) -> bool:
    """Whether the chair's footprint at ``q`` is inside the walls (the wall margin, or
    ``wall_m``), d_stop clear of every pedestrian but ``members`` (so that Eq. 8 does not
    stop it on the lane), and outside every bubble."""
    if not inside_walls(q, room, params, wall_m):
        return False
    if not clear_of(q, peds, members, params.planner.d_stop_m, params):
        return False
    return all(math.dist(q, b.centre) >= b.radius_m for b in bubbles)


def _paths_ahead(
    members: tuple[int, ...],
    peds: list[tuple[int, float, float, float, float, float]],
    params: Params,
) -> list[tuple[float, float, float]]:
    """(x, y, reach m) of everyone walking (not of ``members``) on their straight path,
    every ``HORIZON_STEP_S`` up to ``planner.oncoming_horizon_s``: a lane the chair's
    footprint comes within d_stop of (the reach) is theirs first. In a 7 x 7 m room with
    eight walkers an overtake begun among them cost up to 100 collision steps."""
    pl, env = params.planner, params.env
    n = int(pl.oncoming_horizon_s / HORIZON_STEP_S)
    out = []
    for pid, px, py, pr, vx, vy in peds:
        if pid in members or math.hypot(vx, vy) < pl.still_speed_mps:
            continue
        reach = env.r_wc_m + pr + pl.d_stop_m
        out.extend(
            (px + vx * k * HORIZON_STEP_S, py + vy * k * HORIZON_STEP_S, reach)
            for k in range(n + 1)
        )
    return out


def overtake(
    x: float,
    y: float,
    theta: float,
    goal: Vec,
    peds: list[tuple[int, float, float, float, float, float]],
    bubbles: list[Bubble],
    units: list[tuple[tuple[int, float, float, float, float, float], tuple[int, ...]]],
    room: tuple[float, float] | None,
    params: Params,
) -> Overtake | None:
    """The lane past the nearest slower walker ahead (:func:`_ahead_of`; a walking group
    of ``units``, from :func:`saatt_mj.nav.oncoming.group_units`, is one walker as wide as
    the group; people in the other ``bubbles`` are left to the detour), or None: nobody
    to overtake, or no room beside their path.

    The lane runs along the walker's direction at r_wc + their radius +
    ``planner.oncoming_margin_m`` + ``AIM_BEYOND_M`` from their path, or as near as fits
    down to their personal space (r_wc + radius + ``planner.m_personal_m``), on the
    chair's own side of their path first. It must be free (:func:`_lane_free`: walls,
    everyone else, bubbles) from beside the chair to ``LEAD_M`` past the walker (or past
    the chair, if it leads), and nobody else may be walking into it (:func:`_paths_ahead`);
    where the wall margin leaves no room, ``TIGHT_WALL_M`` from the walls. The waypoint
    lies on it ``LEAD_M`` ahead of the chair.
    """
    grouped = {m for b in bubbles for m in b.members}
    candidates = [(q, (q[0],)) for q in peds if q[0] not in grouped] + list(units)
    best = None
    for unit, members in candidates:
        met = _ahead_of(x, y, theta, goal, unit, params)
        if met is not None and (best is None or met[0] < best[0]):
            best = (met[0], met[1], unit, members)
    if best is None:
        return None
    _, lateral, (pid, px, py, pr, vx, vy), members = best
    pl, env = params.planner, params.env
    speed = math.hypot(vx, vy)
    wx, wy = vx / speed, vy / speed  # their walking direction
    nx, ny = -wy, wx  # left normal of their path
    chair_along = (x - px) * wx + (y - py) * wy  # negative: the chair is behind them
    chair_side = (x - px) * nx + (y - py) * ny
    own = 1 if chair_side > 0.0 or (chair_side == 0.0 and lateral < 0.0) else -1
    full = lane_distance(pr, params)
    least = env.r_wc_m + pr + pl.m_personal_m
    n_aims = max(0, int((full - least) / AIM_STEP_M)) + 1
    lead_along = max(chair_along, 0.0) + LEAD_M
    n_checks = max(1, int(math.ceil((lead_along - min(chair_along, 0.0)) / LANE_STEP_M)))
    # the waypoint: LEAD_M along the lane from beside the chair, so that the chair is on
    # the lane before it comes up beside them
    wp_along = chair_along + LEAD_M
    others = [b for b in bubbles if not set(b.members) <= set(members)]
    # only what can reach the lanes' rectangle (their path's frame: along s0..s1, across
    # +-full) is checked; the rest could not fail a check anyway (a speed-up only)
    s0, s1 = min(chair_along, 0.0), lead_along

    def near(qx: float, qy: float, reach: float) -> bool:
        a, b = (qx - px) * wx + (qy - py) * wy, (qx - px) * nx + (qy - py) * ny
        return math.hypot(max(s0 - a, 0.0, a - s1), max(abs(b) - full, 0.0)) < reach + 1e-6

    d_stop = pl.d_stop_m
    close = [q for q in peds if near(q[1], q[2], env.r_wc_m + q[3] + d_stop)]
    coming = [c for c in _paths_ahead(members, peds, params) if near(*c)]
    for wall_m in (None, TIGHT_WALL_M):
        for side in (own, -own):
            for k in range(n_aims):
                off = side * (full - k * AIM_STEP_M)
                lane = [
                    (
                        px + wx * s + nx * off,
                        py + wy * s + ny * off,
                    )
                    for s in (s0 + j * (s1 - s0) / n_checks for j in range(n_checks + 1))
                ]
                if all(
                    _lane_free(q, members, close, others, room, params, wall_m) for q in lane
                ) and not any(
                    math.hypot(cx - lx, cy - ly) < reach
                    for cx, cy, reach in coming
                    for lx, ly in lane
                ):
                    wp = clamp_into_room(
                        (px + wx * wp_along + nx * off, py + wy * wp_along + ny * off), room, params
                    )
                    who = (
                        f"pedestrian {pid}"
                        if len(members) == 1
                        else "the walking group of " + "+".join(map(str, members))
                    )
                    hand = "left" if off < 0.0 else "right"
                    note = (
                        f"{who} walks ahead of the chair, more slowly: overtaking with them"
                        f" on the {hand} ({abs(off):.2f} m from their path)"
                    )
                    return Overtake(wp, pid, members, abs(off), note)
    return None

"""The room-aware detour round a social bubble (Eq. 9) for the rule planner.

Eq. 9 only says the planner "computes a detour waypoint around the group's social
bubble"; how this reads it is in docs/paper_mapping.md. Pure functions over plain numbers
(positions m, radii m, speeds m/s), like the planner, so that SAATT's rollouts can call
them.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

from saatt_mj.nav.bubbles import GOAL_MARGIN_M, Bubble, Vec, avoid_radius
from saatt_mj.nav.walls import clamp_into_room, inside_walls
from saatt_mj.params import Params

DETOUR_ANGLE_SAMPLES = 24  # bearings around a bubble where the free radius is tabulated
DETOUR_RADIUS_STEP_M = 0.05  # radius grid of that table (m)
STOP_MARGIN_M = 0.5  # a stop point lies this far outside the bubble (room to coast)
# slow down this close to a stop point, a turned-in goal, a blocking circle or a tight arc (m)
STOP_APPROACH_M = 2.0
# a walking group crosses the way when its walk is this far or more from the way's line (deg)
CROSSING_MIN_DEG = 30.0
_CROSSING_SIN = math.sin(math.radians(CROSSING_MIN_DEG))


@dataclass(frozen=True)
class DetourPlan:
    """How the planner gets past one social bubble.

    ``mode``: ``around`` (tangent detour, goal beyond the circle), ``turn_in`` (the goal lies
    inside the avoidance circle: pass the group, then turn in towards the goal along a
    line that stays outside the bubble), ``stop_short`` (the goal lies inside the bubble:
    stop at the nearest free point outside it), ``blocked`` (no side has room: wait before
    the group). ``orbit``: +1 passes the group counter-clockwise (group on the chair's
    left), -1 clockwise. ``radius_m``: the circle the chair keeps from the bubble centre;
    ``hold``: v_ref must be 0 (arrived at the stop point, or blocked); ``v_cap_mps``: the
    slow approach to such a stop, or to a goal turned in to (v_slow of the yield set
    within ``STOP_APPROACH_M``), so that the chair neither coasts into the bubble nor
    swings past the goal. ``note`` says why.
    """

    waypoint: Vec
    bubble: Bubble
    mode: str
    orbit: int
    radius_m: float
    hold: bool
    note: str
    v_cap_mps: float = math.inf  # speed limit while closing in on a stop (m/s)
    # passing with planner.squeeze_clearance_m instead of d_stop (no room for more)
    squeeze: bool = False


def _point_free(
    q: Vec,
    b: Bubble,
    room: tuple[float, float] | None,
    others: tuple[tuple[float, float, float], ...],
    params: Params,
    clear_m: float | None = None,
) -> bool:
    """Whether the chair centred at ``q`` keeps its footprint in the room by the wall
    margin, and ``clear_m`` (default d_stop + 0.05 m) from the bodies of the group's
    members and of still bystanders."""
    pl, env = params.planner, params.env
    if not inside_walls(q, room, params):
        return False
    need = env.r_wc_m + (pl.d_stop_m + 0.05 if clear_m is None else clear_m)
    for m in b.member_xy:
        if math.dist(q, m) < need + env.r_ped_m:
            return False
    for ox, oy, r in others:
        if math.hypot(q[0] - ox, q[1] - oy) < need + r:
            return False
    return True


@functools.lru_cache(maxsize=256)
def _free_radii(
    b: Bubble,
    room: tuple[float, float] | None,
    others: tuple[tuple[float, float, float], ...],
    params: Params,
    clear_m: float | None = None,
) -> tuple[tuple[float, float], ...]:
    """Per bearing (``DETOUR_ANGLE_SAMPLES`` of them, from +x counter-clockwise): the
    smallest and largest radius (m) on the grid up to the avoidance radius where the chair
    is free (see :func:`_point_free`, with ``clear_m``) and outside the bubble; (inf, -inf)
    where none is."""
    r_full = avoid_radius(b, params)
    r_low = b.radius_m + GOAL_MARGIN_M
    n_r = max(1, int(math.floor((r_full - r_low) / DETOUR_RADIUS_STEP_M)))
    radii = [r_full - k * DETOUR_RADIUS_STEP_M for k in range(n_r + 1)]
    out = []
    for a in range(DETOUR_ANGLE_SAMPLES):
        phi = 2.0 * math.pi * a / DETOUR_ANGLE_SAMPLES
        ex, ey = math.cos(phi), math.sin(phi)
        free = [
            r
            for r in radii
            if _point_free(
                (b.centre[0] + ex * r, b.centre[1] + ey * r), b, room, others, params, clear_m
            )
        ]
        out.append((min(free), max(free)) if free else (math.inf, -math.inf))
    return tuple(out)


def _arc_radius(
    table: tuple[tuple[float, float], ...], phi_from: float, phi_to: float, orbit: int
) -> tuple[float, float]:
    """(radius, arc angle): the largest radius that is free at every tabulated bearing
    passed going from ``phi_from`` to ``phi_to`` in the ``orbit`` direction (-inf when
    none is), and the arc's angle (rad)."""
    n = len(table)
    span = ((phi_to - phi_from) * orbit) % (2.0 * math.pi)
    step = 2.0 * math.pi / n
    lo, hi = -math.inf, math.inf
    k0 = phi_from / step
    first = math.floor(k0) if orbit < 0 else math.ceil(k0)
    j = 0
    while abs(first + orbit * j - k0) * step <= span + 1e-9:  # bearings within the arc
        r_lo, r_hi = table[int(first + orbit * j) % n]
        lo, hi = max(lo, r_lo), min(hi, r_hi)
        j += 1
    return (hi if hi >= lo else -math.inf), span


def _toward_orbit(p: Vec, c: Vec, radius: float, orbit: int) -> tuple[float, float]:
    """Unit heading from ``p`` that follows the circle (c, radius) in the orbit direction:
    the tangent from outside, along the circle and outwards from inside it."""
    wx, wy = c[0] - p[0], c[1] - p[1]
    dist = math.hypot(wx, wy)
    bx, by = wx / max(dist, 1e-9), wy / max(dist, 1e-9)
    if dist > radius:
        beta = -orbit * math.asin(radius / dist)
        return (
            bx * math.cos(beta) - by * math.sin(beta),
            bx * math.sin(beta) + by * math.cos(beta),
        )
    dx, dy = (-orbit * -by) - 0.5 * bx, (-orbit * bx) - 0.5 * by
    norm = math.hypot(dx, dy)
    return dx / norm, dy / norm


def _tangent_angle(dist_m: float, radius_m: float) -> float:
    """Angle (rad) at the circle centre between a point at ``dist_m`` and its tangent point."""
    return math.acos(radius_m / dist_m) if dist_m > radius_m else 0.0


def _members(b: Bubble) -> str:
    return "+".join(str(m) for m in b.members)


def _bubble_words(b: Bubble) -> str:
    """What a note calls the bubble: a group's social bubble, or a lone person's space."""
    if len(b.members) == 1:
        return f"the personal space of {b.members[0]}, standing in the way"
    return f"the social bubble of {_members(b)}"


def _who(b: Bubble) -> str:
    return "the person" if len(b.members) == 1 else "the group"


def plan_detour(
    p: Vec,
    goal: Vec,
    bubbles: list[Bubble],
    params: Params,
    room: tuple[float, float] | None = None,
    others: tuple[tuple[float, float, float], ...] = (),
    movers: tuple[tuple[float, float, float, float, float], ...] = (),
    drifts: dict[tuple[int, ...], Vec] | None = None,
) -> DetourPlan | None:
    """The detour around the first bubble that stands in the way to the goal, or None.

    Eq. 9 only says the planner "computes a detour waypoint around the group's social
    bubble"; the readings here are documented in docs/paper_mapping.md:

    * The avoidance circle is :func:`avoid_radius`. A bubble is in the way when the
      segment to the goal passes within it and its centre lies ahead, or when the goal
      lies inside it.
    * Side: the chair passes on the side it is already on when that side has room for
      the full circle (the room's walls by ``wall_margin_m`` beyond the chair's footprint,
      the members and still bystanders by d_stop). Otherwise the side whose free circle is
      larger (then the shorter arc); the circle shrinks to what is free, never into the
      bubble. With no room on either side the chair waits before the group (``blocked``).
    * Goal inside the avoidance circle, outside the bubble: pass on the shorter free arc,
      then turn in once the straight line to the goal stays outside the circle through
      the goal (``turn_in``). Goal inside the bubble: stop at the free point nearest the
      goal outside the bubble (``stop_short``); the goal cannot be reached socially.
    * With no room on either side at d_stop from the people, the chair passes closer
      (``planner.squeeze_clearance_m``), slowly, still never entering the bubble, when
      nobody walking (``movers``) is heading into the space round it (``squeeze``).
    * A walking group that crosses the way (``drifts``: its members' mean velocity, m/s,
      per bubble's ``members``; :func:`_crossing`) is planned round where it will be when
      the chair reaches it at v_nom (at most ``planner.detour_predict_s`` ahead, and not
      onto the goal), and passed behind, on the side it comes from, where that side has
      room (``planner.detour_behind_walkers``): passing on the chair's side, in front of a
      group still short of the chair's line, the chair met the group where it walked to
      (a wall there cornered it).
    * ``room`` (width, height) m; ``others``: (x, y, radius) of still bystanders;
      ``movers``: (x, y, radius, vx, vy) of the pedestrians walking.
    """
    gx, gy = goal[0] - p[0], goal[1] - p[1]
    seg_len = math.hypot(gx, gy)
    if seg_len < 1e-9:
        return None
    ux, uy = gx / seg_len, gy / seg_len
    best: tuple[float, Bubble, Vec, str, Vec | None] | None = None
    for b in bubbles:
        drift = None if drifts is None else drifts.get(b.members)
        if drift is not None and _crossing(gx, gy, drift, params):
            moved = _moved_on(b, drift, p, (ux, uy), params)
            # where the group will be, unless it walks over the goal: a goal it will
            # have walked past is no reason to stop short of it now
            if math.dist(goal, moved.centre) > avoid_radius(moved, params):
                b = moved
        r_avoid = avoid_radius(b, params)
        d_goal = math.dist(goal, b.centre)
        wx, wy = b.centre[0] - p[0], b.centre[1] - p[1]
        along = wx * ux + wy * uy
        if d_goal > r_avoid:
            if along <= 0.0:
                continue
            t = min(along, seg_len)
            if math.hypot(wx - t * ux, wy - t * uy) >= r_avoid:
                continue
            mode, target = "around", goal
        elif d_goal > b.radius_m + GOAL_MARGIN_M:
            mode, target = "turn_in", goal
        else:
            mode, target = "stop_short", _stop_point(p, goal, b, room, others, params)
        if best is None or along < best[0]:
            best = (along, b, target, mode, drift)
    if best is None:
        return None
    _, b, target, mode, drift = best
    return _route(p, goal, target, mode, b, params, room, others, movers, drift)


def _stop_point(
    p: Vec,
    goal: Vec,
    b: Bubble,
    room: tuple[float, float] | None,
    others: tuple[tuple[float, float, float], ...],
    params: Params,
) -> Vec:
    """The free point (:func:`_point_free`) nearest the goal, ``STOP_MARGIN_M`` or more
    outside the bubble and within the avoidance circle: first along the ray from the
    centre through the goal, else at any tabulated bearing; the chair's own position if
    none is free."""
    dx, dy = goal[0] - b.centre[0], goal[1] - b.centre[1]
    norm = math.hypot(dx, dy)
    if norm < 1e-6:
        dx, dy = p[0] - b.centre[0], p[1] - b.centre[1]
        norm = max(math.hypot(dx, dy), 1e-9)
    r_full = avoid_radius(b, params)
    r_low = min(b.radius_m + STOP_MARGIN_M, r_full)
    bearings = [math.atan2(dy, dx)] + [
        2.0 * math.pi * a / DETOUR_ANGLE_SAMPLES for a in range(DETOUR_ANGLE_SAMPLES)
    ]
    best: tuple[float, Vec] | None = None
    for k, phi in enumerate(bearings):
        r = r_low
        while r <= r_full + 1e-9:
            q = (b.centre[0] + math.cos(phi) * r, b.centre[1] + math.sin(phi) * r)
            if _point_free(q, b, room, others, params):
                if k == 0:
                    return q
                d = math.dist(q, goal)
                if best is None or d < best[0]:
                    best = (d, q)
                break
            r += DETOUR_RADIUS_STEP_M
    return p if best is None else best[1]


def _arc_options(
    arcs: tuple[float, float, float, float],
    default: int,
    r_full: float,
    table: tuple[tuple[float, float], ...] | None,
) -> list[tuple[int, float, float]]:
    """(orbit, radius, arc angle) for the default side first, then the other: the arc the
    chair follows from its tangent point to the target's (``arcs``: the chair's and the
    target's distance (m) and bearing (rad) from the bubble centre), at the largest radius
    up to ``r_full`` that ``table`` (:func:`_free_radii`; None: no limit) leaves free on
    it, -inf where none is."""
    d_p, phi_p, d_t, phi_t = arcs
    options = []
    for orbit in (default, -default):
        phi_from = phi_p + orbit * _tangent_angle(d_p, r_full)
        phi_to = phi_t - orbit * _tangent_angle(d_t, r_full)
        if table is None:
            radius, span = r_full, ((phi_to - phi_from) * orbit) % (2.0 * math.pi)
        else:
            radius, span = _arc_radius(table, phi_from % (2.0 * math.pi), phi_to, orbit)
            radius = min(radius, r_full)  # no bearing within a short arc: the full circle
        options.append((orbit, radius, span))
    return options


def _someone_coming(
    c: Vec,
    r_full: float,
    movers: tuple[tuple[float, float, float, float, float], ...],
    params: Params,
) -> bool:
    """Whether one of ``movers`` (x, y, radius, vx, vy) walks, on its straight path within
    ``planner.oncoming_horizon_s``, into the avoidance circle ``r_full`` round ``c``: the
    narrow way past the people there is theirs first (a squeeze waits for them)."""
    horizon = params.planner.oncoming_horizon_s
    for mx, my, mr, vx, vy in movers:
        rx, ry = c[0] - mx, c[1] - my
        speed2 = vx * vx + vy * vy
        t = 0.0 if speed2 < 1e-12 else min(max((rx * vx + ry * vy) / speed2, 0.0), horizon)
        if math.hypot(rx - vx * t, ry - vy * t) < r_full + mr:
            return True
    return False


def _route(
    p: Vec,
    goal: Vec,
    target: Vec,
    mode: str,
    b: Bubble,
    params: Params,
    room: tuple[float, float] | None,
    others: tuple[tuple[float, float, float], ...],
    movers: tuple[tuple[float, float, float, float, float], ...] = (),
    drift: Vec | None = None,
) -> DetourPlan:
    pl, env = params.planner, params.env
    c = b.centre
    r_full = avoid_radius(b, params)
    table = (
        _free_radii(b, room, others, params)
        if (room is not None or others or b.member_xy)
        else None
    )
    phi_p = math.atan2(p[1] - c[1], p[0] - c[0]) % (2.0 * math.pi)
    phi_t = math.atan2(target[1] - c[1], target[0] - c[0]) % (2.0 * math.pi)
    if mode != "around":
        # The straight line to the target stays outside the circle through the target
        # once the target is that line's point nearest the centre: turn in.
        tx, ty = target[0] - c[0], target[1] - c[1]
        near_stop = mode == "stop_short" and math.dist(p, target) < STOP_MARGIN_M + 0.5
        if near_stop or (p[0] - target[0]) * tx + (p[1] - target[1]) * ty >= 0.0:
            to_stop = math.dist(p, target)
            arrived = to_stop < 0.5 * env.goal_tolerance_m or math.dist(p, c) < math.dist(target, c)
            hold = mode == "stop_short" and arrived
            # Slow within STOP_APPROACH_M of a stop point, and of a goal turned in to from
            # beside the group: at v_nom the chair's turning circle can miss a goal that
            # lies off its heading, and it would go round the group again.
            v_cap = pl.yield_thresholds.v_slow_mps if to_stop < STOP_APPROACH_M else math.inf
            note = (
                f"turning in to the goal beside {_bubble_words(b)}"
                if mode == "turn_in"
                else f"the goal lies inside {_bubble_words(b)}: "
                + ("stopped short at its edge" if hold else "stopping short at its edge")
            )
            return DetourPlan(target, b, mode, 0, math.dist(target, c), hold, note, v_cap)
    # The paper's side: the one the chair is already on relative to the way to the target.
    gx, gy = target[0] - p[0], target[1] - p[1]
    wx, wy = c[0] - p[0], c[1] - p[1]
    default = 1 if (gx * wy - gy * wx) > 0 else -1
    behind = _behind_orbit(gx, gy, drift, params)
    if behind:
        default = behind
    arcs = (math.dist(p, c), phi_p, math.dist(target, c), phi_t)
    options = _arc_options(arcs, default, r_full, table)
    squeeze = False
    if mode == "around" and options[0][1] >= r_full - 1e-9:
        chosen = options[0]
    elif behind and options[0][1] > -math.inf:
        chosen = options[0]  # behind a walking group, on what circle there is room for
    else:
        feasible = [o for o in options if o[1] > -math.inf]
        if (
            not feasible
            and table is not None
            and pl.squeeze_past_groups
            and not _someone_coming(c, r_full, movers, params)
        ):
            # no room at d_stop from the people: pass closer, slowly, rather than wait
            # before people who do not move (never into the bubble itself)
            tight = _free_radii(b, room, others, params, pl.squeeze_clearance_m)
            feasible = [o for o in _arc_options(arcs, default, r_full, tight) if o[1] > -math.inf]
            squeeze = bool(feasible)
        if not feasible:
            d_c = math.dist(p, c)
            hold = d_c <= r_full + pl.detour_lookahead_m
            note = (
                f"{_bubble_words(b)} leaves no room on either side "
                f"(walls, bystanders): waiting before {_who(b)}"
            )
            wp = (
                p
                if hold
                else clamp_into_room(
                    (
                        p[0] + (c[0] - p[0]) / d_c * pl.detour_lookahead_m,
                        p[1] + (c[1] - p[1]) / d_c * pl.detour_lookahead_m,
                    ),
                    room,
                    params,
                )
            )
            v_cap = (
                pl.yield_thresholds.v_slow_mps
                if d_c <= r_full + pl.detour_lookahead_m + STOP_APPROACH_M
                else math.inf
            )
            return DetourPlan(wp, b, "blocked", 0, r_full, hold, note, v_cap)
        if mode == "around":
            feasible.sort(key=lambda o: (-round(o[1], 6), o[2]))
        else:
            feasible.sort(key=lambda o: (o[2], -o[1]))
        chosen = feasible[0]
    orbit, radius, _ = chosen
    v_cap = pl.yield_thresholds.v_slow_mps if squeeze else math.inf
    if (
        room is not None
        and math.dist(p, c) - radius < STOP_APPROACH_M
        and _tight_lane(c, radius + pl.tight_lane_m, p, target, orbit, room, params)
    ):
        # slow on the tight arc and on the way into it, not all the way from afar: 8 m
        # short of a pair by a corridor's wall the chair crawled at v_slow, and a walker
        # coming up behind it walked into its back for 10 s
        v_cap = pl.yield_thresholds.v_slow_mps
    dx, dy = _toward_orbit(p, c, radius, orbit)
    reach = pl.detour_lookahead_m
    wp = clamp_into_room((p[0] + dx * reach, p[1] + dy * reach), room, params)
    keep = "left" if orbit > 0 else "right"
    if mode == "around":
        note = f"detouring around {_bubble_words(b)}"
    elif mode == "turn_in":
        note = f"passing {_bubble_words(b)} before turning in to the goal"
    else:
        note = f"the goal lies inside {_bubble_words(b)}: going round to stop short at its edge"
    if squeeze:
        note += (
            f" with {_who(b)} on the {keep}: no room to keep d_stop from them, so passing"
            f" closely and slowly (circle {radius:.2f} m)"
        )
    elif behind and orbit == behind:
        note += f" behind the walking group, on the side it comes from (circle {radius:.2f} m)"
    elif radius < r_full - 1e-9 or orbit != default:
        note += f" with {_who(b)} on the {keep}, where there is room (circle {radius:.2f} m)"
    if v_cap < math.inf and not squeeze:
        note += ", slowly: the wall is close"
    return DetourPlan(wp, b, mode, orbit, radius, False, note, v_cap, squeeze)


def _moved_on(b: Bubble, drift: Vec, p: Vec, u: Vec, params: Params) -> Bubble:
    """``b`` moved on at ``drift`` (m/s) for the time the chair needs at v_nom to reach
    its centre along the way ``u`` (unit), at most ``planner.detour_predict_s``."""
    pl = params.planner
    along = (b.centre[0] - p[0]) * u[0] + (b.centre[1] - p[1]) * u[1]
    t = min(max(along / max(pl.v_nom_mps, 1e-9), 0.0), pl.detour_predict_s)
    if t <= 0.0:
        return b
    dx, dy = drift[0] * t, drift[1] * t
    return Bubble(
        (b.centre[0] + dx, b.centre[1] + dy),
        b.radius_m,
        b.members,
        b.extent_m,
        tuple((q[0] + dx, q[1] + dy) for q in b.member_xy),
    )


def _behind_orbit(gx: float, gy: float, drift: Vec | None, params: Params) -> int:
    """The orbit that passes behind a group walking at ``drift`` (m/s) across the way
    (gx, gy) (m): +1 (group on the chair's left) when it walks to the way's left; 0 when
    it does not cross at ``planner.detour_behind_cross_mps`` or more, or the rule is off."""
    if drift is None or not params.planner.detour_behind_walkers:
        return 0
    return _crossing(gx, gy, drift, params)


def _crossing(gx: float, gy: float, drift: Vec, params: Params) -> int:
    """+1 / -1: a group walking at ``drift`` (m/s) crosses the way (gx, gy) (m) to its
    left / right, at ``planner.detour_behind_cross_mps`` or more across it and at
    ``CROSSING_MIN_DEG`` or more from it; 0 otherwise (walking along the way, towards
    the chair or with it, is for the step aside and the overtake)."""
    pl = params.planner
    norm = math.hypot(gx, gy)
    if norm < 1e-9:
        return 0
    across = (gx * drift[1] - gy * drift[0]) / norm  # speed towards the way's left (m/s)
    if abs(across) < max(pl.detour_behind_cross_mps, _CROSSING_SIN * math.hypot(*drift)):
        return 0
    return 1 if across > 0 else -1


def _tight_lane(
    c: Vec,
    radius: float,
    p: Vec,
    target: Vec,
    orbit: int,
    room: tuple[float, float],
    params: Params,
) -> bool:
    """Whether a circle of ``radius`` around ``c`` leaves the room's margin anywhere on the
    arc the chair follows (its tangent point to the target's, every 15 degrees)."""
    env, pl = params.env, params.planner
    lo = env.r_wc_m + pl.wall_margin_m
    phi_p = math.atan2(p[1] - c[1], p[0] - c[0])
    phi_t = math.atan2(target[1] - c[1], target[0] - c[0])
    phi_from = phi_p + orbit * _tangent_angle(math.dist(p, c), radius)
    phi_to = phi_t - orbit * _tangent_angle(math.dist(target, c), radius)
    span = ((phi_to - phi_from) * orbit) % (2.0 * math.pi)
    n = int(span / math.radians(15.0)) + 1
    for k in range(n + 1):
        phi = phi_from + orbit * span * k / n
        qx, qy = c[0] + radius * math.cos(phi), c[1] + radius * math.sin(phi)
        if not (lo <= qx <= room[0] - lo and lo <= qy <= room[1] - lo):
            return True
    return False


def detour_waypoint(
    p: Vec,
    goal: Vec,
    bubbles: list[Bubble],
    params: Params,
    room: tuple[float, float] | None = None,
    others: tuple[tuple[float, float, float], ...] = (),
) -> Vec | None:
    """The waypoint of :func:`plan_detour` (None: no bubble in the way)."""
    plan = plan_detour(p, goal, bubbles, params, room, others)
    return None if plan is None else plan.waypoint

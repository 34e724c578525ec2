"""Stepping aside from a person walking head-on at the chair, or coming up behind it
(SAATT, beyond the paper).

Eq. 8 slows and then stops the chair for a constant-velocity pedestrian ahead. A person
who keeps walking straight at a stopped chair walks into it: in a 3 m corridor with one
walker coming head-on that cost ~24 collision steps per episode. SAATT's reading is what
says the person will keep coming, so for a walker read as ``constant_velocity`` or
``yield`` (a yielder slows, to alpha_yield of its speed, but keeps coming; a rusher has
its own lateral steering) whose straight path meets the chair, the planner moves the
chair out of that path, to the side with room. Eq. 8 never looks behind the chair, and a
walker coming up behind a chair that slows (before a group, in a corridor) walked into its
back: the chair moves across that walker's path as well and drives on.

Pure functions over plain numbers (positions m, velocities m/s, times s), like the
planner, so that SAATT's rollouts can call them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from saatt_mj.nav.bubbles import Bubble, Vec
from saatt_mj.nav.walls import clamp_into_room, inside_walls
from saatt_mj.params import Params

AIM_BEYOND_M = 0.15  # the step aside aims this far past the passing distance (m)
KEEP_M = 0.3  # stay aside until the walker's path is this far past the passing distance (m)
FREE_GAP_M = 0.1  # the chair's spot beside the path keeps this gap to others (m)
# where no spot keeps the wall margin (a corridor just wide enough for two), the chair's
# spot keeps this much from the walls instead (m)
TIGHT_WALL_M = 0.03
AIM_STEP_M = 0.05  # where the passing distance does not fit, try this much less each time (m)
SIDE_AHEAD_M = 1.0  # the waypoint lies this far along the way past the spot beside the path
# walkers met within this long of the first one met walk abreast of them: where the first
# one's path has no room beside it, a spot beside one of theirs is tried (s)
ABREAST_S = 0.5


@dataclass(frozen=True)
class StepAside:
    """Where the chair goes to let an oncoming walker pass.

    ``waypoint`` (m); ``pid`` the walker (a walking group: its lowest member);
    ``in_path``: the chair is not yet at its spot beside the walker's path (it keeps
    moving, slowly, instead of Eq. 8's stop); ``note`` says why, for the rationale;
    ``members``: the walker's ids (a walking group's members, else ``(pid,)``);
    ``behind``: the walker overtakes the chair (:func:`_from_behind`), which lets it past
    and drives on.
    """

    waypoint: Vec
    pid: int
    in_path: bool
    note: str
    members: tuple[int, ...] = ()
    behind: bool = False


# a pedestrian walking against the chair's heading: (id, x, y, radius, ux, uy, speed), with
# (ux, uy) its unit walking direction and speed in m/s
Walker = tuple[int, float, float, float, float, float, float]


def _against(
    walker: tuple[int, float, float, float, float, float],
    theta: float,
    params: Params,
    any_heading: bool = False,
) -> Walker | None:
    """``walker`` (id, x, y, radius, vx, vy) as a :data:`Walker` if it walks against the
    chair's heading ``theta`` (rad): faster than standing, within
    ``planner.oncoming_half_angle_deg`` of straight at the chair (with ``any_heading``,
    whenever it walks); else None."""
    pl = params.planner
    pid, px, py, pr, vx, vy = walker
    speed = math.hypot(vx, vy)
    if speed < pl.still_speed_mps:
        return None
    cos_lim = -1.0 if any_heading else math.cos(math.radians(pl.oncoming_half_angle_deg))
    if -(vx * math.cos(theta) + vy * math.sin(theta)) / speed < cos_lim:
        return None
    return (pid, px, py, pr, vx / speed, vy / speed, speed)


def _walkers_against(
    theta: float,
    peds: list[tuple[int, float, float, float, float, float]],
    params: Params,
    any_heading: bool = False,
) -> list[Walker]:
    """The pedestrians walking against the chair's heading ``theta`` (:func:`_against`)."""
    return [w for q in peds if (w := _against(q, theta, params, any_heading)) is not None]


def group_units(
    peds: list[tuple[int, float, float, float, float, float]],
    bubbles: list[Bubble],
    params: Params,
) -> list[tuple[tuple[int, float, float, float, float, float], tuple[int, ...]]]:
    """Each bubble of two or more members who all walk as one pedestrian (id, x, y,
    radius, vx, vy): the lowest member's id, the members' mean position and velocity, as
    wide as the group (the farthest member's distance across the walking direction plus
    the largest body radius); with the members' ids (sorted)."""
    if not bubbles:
        return []
    still = params.planner.still_speed_mps
    by_id = {q[0]: q for q in peds}
    out = []
    for b in bubbles:
        members = [by_id[m] for m in b.members if m in by_id]
        if len(members) < 2 or len(members) != len(b.members):
            continue
        if any(math.hypot(q[4], q[5]) < still for q in members):
            continue
        n = len(members)
        cx, cy = sum(q[1] for q in members) / n, sum(q[2] for q in members) / n
        vx, vy = sum(q[4] for q in members) / n, sum(q[5] for q in members) / n
        speed = math.hypot(vx, vy)
        if speed < 1e-9:
            continue
        ux, uy = vx / speed, vy / speed
        across = max(abs(ux * (q[2] - cy) - uy * (q[1] - cx)) for q in members)
        width = across + max(q[3] for q in members)
        out.append(((min(b.members), cx, cy, width, vx, vy), tuple(sorted(b.members))))
    return out


def walking_units(
    peds: list[tuple[int, float, float, float, float, float]],
    bubbles: list[Bubble],
    params: Params,
) -> list[tuple[tuple[int, float, float, float, float, float], tuple[int, ...]]]:
    """:func:`group_units` where ``planner.step_aside_walking_groups`` is on, else none."""
    return group_units(peds, bubbles, params) if params.planner.step_aside_walking_groups else []


def _walking_groups(
    theta: float,
    units: list[tuple[tuple[int, float, float, float, float, float], tuple[int, ...]]],
    intents: dict[int, str],
    params: Params,
    any_heading: bool = False,
) -> dict[Walker, tuple[int, ...]]:
    """Of the walking groups ``units`` (:func:`group_units`), those none of them read as
    rushing that walk against the chair's heading (:func:`_against`), each as one walker;
    with the members' ids."""
    out = {}
    for unit, members in units:
        if any(intents.get(m, "constant_velocity") == "rush" for m in members):
            continue
        pid, cx, cy, width, vx, vy = unit
        walker = _against((pid, cx, cy, 0.0, vx, vy), theta, params, any_heading)
        if walker is None:
            continue
        _, _, _, _, ux, uy, speed = walker
        out[(pid, cx, cy, width, ux, uy, speed)] = members
    return out


def _meeting(
    x: float, y: float, w: Walker, params: Params, closing_mps: float = 0.0
) -> tuple[float, float] | None:
    """(s until walker ``w`` is level with the chair's centre at (x, y), the signed miss m,
    > 0 with the chair left of its path) if that comes within
    ``planner.oncoming_horizon_s`` and the miss within the passing distance + ``KEEP_M``;
    else None. ``closing_mps``: how fast the chair drives towards the walker along their
    path (m/s; 0: the chair standing)."""
    pl, env = params.planner, params.env
    _, px, py, pr, ux, uy, speed = w
    rx, ry = x - px, y - py
    t_meet = (rx * ux + ry * uy) / (speed + max(closing_mps, 0.0))
    if t_meet <= 0.0 or t_meet > pl.oncoming_horizon_s:
        return None  # walking away, or met too late to matter now
    miss = ux * ry - uy * rx
    if abs(miss) >= env.r_wc_m + pr + pl.oncoming_margin_m + KEEP_M:
        return None
    return t_meet, miss


def _oncoming(
    x: float,
    y: float,
    theta: float,
    walkers: list[Walker],
    intents: dict[int, str],
    grouped: frozenset[int],
    params: Params,
    any_heading: bool = False,
    groups: tuple[Walker, ...] = (),
    v: float = 0.0,
) -> list[tuple[Walker, float, float]]:
    """Of ``walkers`` (:func:`_walkers_against`) read as anything but rushing and in no
    bubble (their groups are the detour's), and of the walking ``groups`` (each one
    walker, :func:`_walking_groups`), those ahead of the chair whose straight path
    passes within the passing distance + ``KEEP_M`` of the chair's centre within
    ``planner.oncoming_horizon_s``, in the order they are met (at a tie, singles before
    groups, each in the given order). Each with the signed miss (m), > 0 when the chair
    lies to the left of the walker's path, and the time until they meet (s): for a
    group, with the chair driving on at ``v`` (m/s) towards it, for a single walker as if
    the chair stood (four walking abreast in a 5 m corridor, timed as by a standing chair,
    came within the horizon only 4 m away, too late for the chair driving at them to get
    beside them)."""
    hx, hy = math.cos(theta), math.sin(theta)
    met_all = []
    singles = [
        w
        for w in walkers
        if w[0] not in grouped and intents.get(w[0], "constant_velocity") != "rush"
    ]
    timed = [(w, 0.0) for w in singles] + [(w, -v * (hx * w[4] + hy * w[5])) for w in groups]
    for w, closing in timed:
        if (x - w[1]) * hx + (y - w[2]) * hy > 0.0 and not any_heading:
            continue  # the walker is behind the chair
        met = _meeting(x, y, w, params, closing)
        if met is not None:
            met_all.append((w, met[1], met[0]))
    met_all.sort(key=lambda m: m[2])  # stable: ties keep the order above
    return met_all


def _from_behind(
    x: float,
    y: float,
    theta: float,
    v: float,
    peds: list[tuple[int, float, float, float, float, float]],
    grouped: frozenset[int],
    params: Params,
    groups: list[tuple[tuple[int, float, float, float, float, float], tuple[int, ...]]] = (),
) -> tuple[Walker, float, tuple[int, ...]] | None:
    """The overtaker, whatever it is read as: a walker in no bubble, or a walking group as
    one walker (``groups``: :func:`group_units`), behind the chair (within
    ``planner.oncoming_half_angle_deg`` of straight behind it) and walking its way (within
    that angle of its heading), that comes within the passing distance + ``KEEP_M`` of the
    chair's centre soonest, within ``planner.oncoming_horizon_s``, walking straight on
    while the chair drives straight on at ``v`` (m/s). Returned as a :data:`Walker` moving
    along its velocity relative to the chair (its path is the line it draws in the chair's
    frame), with the signed miss (m) as in :func:`_oncoming` and the members' ids.
    Eq. 8 never sees such a walker, and a chair that slowed before a group was walked into
    from behind for 10 s. People crossing behind the chair are left out: in crowds,
    stepping aside for them too cost travel time and social space."""
    pl = params.planner
    hx, hy = math.cos(theta), math.sin(theta)
    cos_lim = math.cos(math.radians(pl.oncoming_half_angle_deg))
    best = None
    singles = [(q, (q[0],)) for q in peds if q[0] not in grouped]
    for (pid, px, py, pr, vx, vy), members in singles + list(groups):
        walking = math.hypot(vx, vy)
        if walking < pl.still_speed_mps:
            continue
        dx, dy = px - x, py - y
        dist = math.hypot(dx, dy)
        if dist < 1e-9 or -(dx * hx + dy * hy) < cos_lim * dist:
            continue  # not behind the chair
        if vx * hx + vy * hy < cos_lim * walking:
            continue  # not walking the chair's way
        rvx, rvy = vx - v * hx, vy - v * hy  # its velocity in the chair's frame
        speed = math.hypot(rvx, rvy)
        if speed < pl.still_speed_mps:
            continue
        w = (pid, px, py, pr, rvx / speed, rvy / speed, speed)
        met = _meeting(x, y, w, params)  # None: falling behind, or too far back or off
        if met is not None and (best is None or met[0] < best[0]):
            best = (met[0], (w, met[1], members))
    return None if best is None else best[1]


def clear_of(
    q: Vec,
    peds: list[tuple[int, float, float, float, float, float]],
    skip: tuple[int, ...],
    gap_m: float,
    params: Params,
) -> bool:
    """Whether the chair's footprint at ``q`` keeps ``gap_m`` (m) from the body of every
    pedestrian of ``peds`` (id, x, y, radius, vx, vy) but those in ``skip``."""
    r = params.env.r_wc_m
    return all(
        pid in skip or math.dist(q, (px, py)) >= r + pr + gap_m for pid, px, py, pr, _, _ in peds
    )


def _free(
    q: Vec,
    walker: int,
    peds: list[tuple[int, float, float, float, float, float]],
    walkers: list[Walker],
    bubbles: list[Bubble],
    room: tuple[float, float] | None,
    params: Params,
    wall_m: float | None = None,
) -> bool:
    """Whether the chair's footprint at ``q`` is inside the walls (with the wall margin,
    or ``wall_m``), outside every bubble, ``FREE_GAP_M`` clear of every pedestrian but the
    walker, and ``FREE_GAP_M`` clear of the straight path ahead of every other of
    ``walkers`` (a spot beside one walker of a pair is in the other's way)."""
    r = params.env.r_wc_m
    if not inside_walls(q, room, params, wall_m) or not clear_of(
        q, peds, (walker,), FREE_GAP_M, params
    ):
        return False
    for pid, px, py, pr, ux, uy, _ in walkers:
        rx, ry = q[0] - px, q[1] - py
        ahead = rx * ux + ry * uy  # along their walk, m
        if pid != walker and ahead > 0.0 and abs(ux * ry - uy * rx) < r + pr + FREE_GAP_M:
            return False
    return all(math.dist(q, b.centre) >= b.radius_m for b in bubbles)


def _spot_beside(
    x: float,
    y: float,
    walker: Walker,
    miss: float,
    peds: list[tuple[int, float, float, float, float, float]],
    walkers: list[Walker],
    bubbles: list[Bubble],
    room: tuple[float, float] | None,
    params: Params,
) -> tuple[int, float, Vec] | None:
    """(side: +1 left of the walker's path; the pass it gives, m; the chair's spot) beside
    the path of ``walker``, as :func:`step_aside` describes: first keeping the wall margin
    from the walls, then (where nothing fits) ``TIGHT_WALL_M``. In a corridor just wide
    enough for two, the chair otherwise stayed in the walker's way, stopped there, and was
    walked into. None: nothing fits."""
    pid, _, _, pr, ux, uy, _ = walker
    aim = params.env.r_wc_m + pr + params.planner.oncoming_margin_m + AIM_BEYOND_M
    nx, ny = -uy, ux  # left normal of the walker's path
    own = 1 if miss >= 0.0 else -1
    least = params.env.r_wc_m + pr + FREE_GAP_M  # the closest pass that is no collision
    n_aims = max(0, int((aim - least) / AIM_STEP_M)) + 1
    for wall_m in (None, TIGHT_WALL_M):
        for side in sorted((own, -own), key=lambda s: abs(s * aim - miss)):
            # the full passing distance where the room allows, else as much of it as fits
            for k in range(n_aims):
                target = aim - k * AIM_STEP_M
                shift = side * target - miss if side * miss < target else 0.0  # along (nx, ny)
                spot = (x + nx * shift, y + ny * shift)
                if _free(spot, pid, peds, walkers, bubbles, room, params, wall_m):
                    return side, target, spot
    return None


def step_aside(
    x: float,
    y: float,
    theta: float,
    peds: list[tuple[int, float, float, float, float, float]],
    intents: dict[int, str],
    bubbles: list[Bubble],
    room: tuple[float, float] | None,
    params: Params,
    any_heading: bool = False,
    v: float | None = None,
    units: list[tuple[tuple[int, float, float, float, float, float], tuple[int, ...]]]
    | None = None,
) -> StepAside | None:
    """The step aside from the first oncoming walker (:func:`_oncoming`), or None: nobody
    walks at the chair, or neither side of the walker's path has room for the chair
    (walls, bystanders, bubbles; then Eq. 8's stop stands). ``any_heading`` (the chair
    waits before a group): walkers count whatever the chair's heading, and behind it too.
    ``v`` (the chair's speed, m/s) times the meeting with a walking group head-on
    (:func:`_oncoming`). With none oncoming, ``v`` and
    ``planner.step_aside_overtakers``: the same from a walker overtaking the chair
    (:func:`_from_behind`), whose path is its line relative to the chair; the waypoint then
    lies ahead along the chair's heading.

    The chair's spot beside the path is its centre moved across the path to the passing
    distance + ``AIM_BEYOND_M``, or as far as fits down to a pass ``FREE_GAP_M`` clear of a
    collision (where the wall margin leaves no room, ``TIGHT_WALL_M`` from the walls:
    :func:`_spot_beside`); the side is the one that moves it least, the chair's own side of
    the path first when both cost the same. A walking group overtaking the chair is one
    walker, as one coming head-on is.
    """
    walkers = _walkers_against(theta, peds, params, any_heading)
    grouped = frozenset(m for b in bubbles for m in b.members)
    # the walking groups, each one walker (planner.step_aside_walking_groups)
    if units is None:
        units = walking_units(peds, bubbles, params)
    groups = _walking_groups(theta, units, intents, params, any_heading)
    coming = (
        _oncoming(
            x, y, theta, walkers, intents, grouped, params, any_heading, tuple(groups), v or 0.0
        )
        if walkers or groups
        else []
    )
    # the first one met, and those met within ABREAST_S of them
    candidates = [
        (w, miss, groups.get(w, (w[0],)))
        for w, miss, t_meet in coming
        if t_meet - coming[0][2] <= ABREAST_S
    ]
    behind = False
    if not candidates and v is not None and params.planner.step_aside_overtakers:
        overtaker = _from_behind(x, y, theta, v, peds, grouped, params, units)
        if overtaker is not None:
            candidates, behind = [overtaker], True
    # the walker met first; where its path has no room on either side (the middle one of
    # people walking abreast, not read as a group), the next one met within ABREAST_S: a
    # spot beside the outermost keeps clear of the others' paths too (one met seconds later
    # is no reason to leave the way now: in D_crowd that took the chair into worse routes)
    placed = None
    for walker, miss, members in candidates:  # noqa: B007 - the one placed is used below
        placed = _spot_beside(x, y, walker, miss, peds, walkers, bubbles, room, params)
        if placed is not None:
            break
    if placed is None:
        return None  # no room beside anyone's path: Eq. 8's stop stands
    side, target, spot = placed
    pid, _, _, pr, ux, uy, _ = walker
    passing = params.env.r_wc_m + pr + params.planner.oncoming_margin_m
    # along the way: against the walker's direction (a walking group: the chair's own
    # heading; a group seen coming at an angle may turn, and against its direction
    # took the chair across its way), past the spot, but short of any bubble (a
    # waypoint inside one steered the chair into a group; the spot is free)
    # (a walker from behind: the chair's heading too, driving on as it lets them past)
    single = len(members) == 1 and not behind
    ax, ay = (-ux, -uy) if single else (math.cos(theta), math.sin(theta))
    for ahead in (SIDE_AHEAD_M, 0.5 * SIDE_AHEAD_M, 0.0):
        wp = clamp_into_room((spot[0] + ax * ahead, spot[1] + ay * ahead), room, params)
        if all(math.dist(wp, b.centre) >= b.radius_m for b in bubbles):
            break
    # the walker's side as the chair sees it, facing against the walker (from behind:
    # facing their way)
    hand = "left" if (side > 0) != behind else "right"
    # not yet at the spot (or the full passing distance): still in the walker's way
    in_path = side * miss < min(passing, target - AIM_STEP_M)
    who = (
        f"pedestrian {pid}"
        if len(members) == 1
        else "the walking group of " + "+".join(map(str, members))
    )
    if behind:
        note = (
            f"{who} comes up behind the chair: "
            + ("moving aside" if in_path else "keeping aside")
            + f" to let them pass on the {hand}"
        )
    else:
        note = (
            f"{who} walks head-on at the chair: "
            + ("stepping aside" if in_path else "keeping aside")
            + f", passing with them on the {hand}"
        )
    return StepAside(wp, pid, in_path, note, members, behind)

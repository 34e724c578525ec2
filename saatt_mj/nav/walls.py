"""The room's walls as the rule planner sees them (positions m, angles rad).

The room is the rectangle [0, width] x [0, height]; the chair is a disc of ``env.r_wc_m``.
"""

from __future__ import annotations

import math

from saatt_mj.nav.bubbles import Vec
from saatt_mj.params import Params

WALL_NEAR_M = 0.15  # the chair's edge this close to a wall counts as at it (m)
# heading's component along the wall's outward normal above which driving on pushes the
# chair into the wall (about 17 degrees off parallel); a MuJoCo chair that pushes harder
# than this is pinned by the wall's friction and cannot turn (D_crowd seed 3, stop 30)
INTO_WALL = 0.3
WALL_TOUCH_M = 0.05  # the chair's edge this close to a wall touches it (m): then a
# heading 3 degrees into the wall grinds along it (D_crowd seed 3 again, 17 degrees off it)
INTO_WALL_TOUCHING = 0.05


def clamp_into_room(q: Vec, room: tuple[float, float] | None, params: Params) -> Vec:
    """``q`` moved inside the walls by the chair's footprint plus ``planner.wall_margin_m``."""
    if room is None:
        return q
    lo = params.env.r_wc_m + params.planner.wall_margin_m
    return (min(max(q[0], lo), room[0] - lo), min(max(q[1], lo), room[1] - lo))


def inside_walls(
    q: Vec, room: tuple[float, float] | None, params: Params, wall_m: float | None = None
) -> bool:
    """Whether the chair centred at ``q`` keeps its footprint ``wall_m`` (default
    ``planner.wall_margin_m``) inside the walls; True without a room."""
    if room is None:
        return True
    lo = params.env.r_wc_m + (params.planner.wall_margin_m if wall_m is None else wall_m)
    return lo <= q[0] <= room[0] - lo and lo <= q[1] <= room[1] - lo


def facing_wall(
    x: float,
    y: float,
    theta: float,
    waypoint: Vec,
    room: tuple[float, float] | None,
    params: Params,
) -> bool:
    """Whether the chair at (x, y), heading ``theta``, is at a wall and heading into it
    (its heading's component along the wall's outward normal above ``INTO_WALL``, or
    above ``INTO_WALL_TOUCHING`` once it touches the wall) while its waypoint lies less
    into it: then it should turn on the spot, braking, before it drives (v_ref 0).
    Driving on there presses the chair's front against the wall."""
    if room is None:
        return False
    near = params.env.r_wc_m + WALL_NEAR_M
    hx, hy = math.cos(theta), math.sin(theta)
    dx, dy = waypoint[0] - x, waypoint[1] - y
    norm = math.hypot(dx, dy)
    if norm < 1e-9:
        return False
    # (distance from the centre to the wall, its outward normal)
    for dist, nx, ny in (
        (x, -1.0, 0.0),
        (room[0] - x, 1.0, 0.0),
        (y, 0.0, -1.0),
        (room[1] - y, 0.0, 1.0),
    ):
        if dist >= near:
            continue
        into = INTO_WALL_TOUCHING if dist < params.env.r_wc_m + WALL_TOUCH_M else INTO_WALL
        if hx * nx + hy * ny > into and (dx * nx + dy * ny) / norm < into:
            return True
    return False

"""Whether a layout's goal can be reached: the load-time reachability check."""

from __future__ import annotations

import math

import numpy as np

from saatt_mj.limits import DEFAULT_GOAL_TOLERANCE_M, REACH_GRID_M, WHEELCHAIR_RADIUS_M
from saatt_mj.types import Layout


def goal_reachable(layout: Layout, cell_m: float = REACH_GRID_M) -> bool:
    """Whether the chair's centre can get from the start to within the goal tolerance.

    A grid of ``cell_m`` cells over the room: a cell is free when the chair (radius
    0.4 m) placed there keeps off the walls and off every still pedestrian (one that
    never moves: speed 0 or a single waypoint); moving people are ignored. 8-connected.
    """
    from scipy import ndimage

    w, h = layout.room_width_m, layout.room_height_m
    r = WHEELCHAIR_RADIUS_M
    xs = (np.arange(int(math.ceil(w / cell_m))) + 0.5) * cell_m
    ys = (np.arange(int(math.ceil(h / cell_m))) + 0.5) * cell_m
    gx, gy = np.meshgrid(xs, ys, indexing="xy")
    free = (gx >= r) & (gx <= w - r) & (gy >= r) & (gy <= h - r)
    for ped in layout.pedestrians:
        if ped.speed_mps > 0 and len(set(ped.waypoints)) > 1:
            continue
        px, py = ped.waypoints[0]
        free &= np.hypot(gx - px, gy - py) >= r + ped.radius_m
    sx, sy = layout.start[:2]
    i0 = min(int(sy / cell_m), len(ys) - 1)
    j0 = min(int(sx / cell_m), len(xs) - 1)
    free[i0, j0] = True
    labels, _ = ndimage.label(free, structure=np.ones((3, 3), dtype=bool))
    near_goal = np.hypot(gx - layout.goal[0], gy - layout.goal[1]) <= DEFAULT_GOAL_TOLERANCE_M
    return bool(np.any(labels[near_goal & free] == labels[i0, j0]))

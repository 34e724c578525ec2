"""Metrics exactly as DESIGN.md defines them (dt = 0.1 s, per control step)."""

from __future__ import annotations

import math

import numpy as np

from saatt_mj.params import EnvironmentParams, PlannerParams
from saatt_mj.types import Layout, Trajectory

METRIC_NAMES: tuple[str, ...] = (
    "success",
    "collision_count",
    "min_ped_distance",
    "bubble_intrusion_steps",
    "travel_time",
    "path_length",
    "mean_angular_velocity",
    "mean_jerk",
)


def bubble_of_group(
    positions: np.ndarray, r_ped_m: float, m_personal_m: float, m_group_m: float
) -> tuple[np.ndarray, float]:
    """Centre (2,) and radius (m) of a group's social bubble, Eq. 9 (``eq:bubble``).

    For two members: the midpoint and half their distance plus r_ped + m_personal +
    m_group. For more members the centre is their centroid and the half-distance is
    the largest member distance from it.
    """
    positions = np.asarray(positions, float)
    centre = positions.mean(axis=0)
    half_span = float(np.max(np.linalg.norm(positions - centre, axis=1)))
    return centre, half_span + r_ped_m + m_personal_m + m_group_m


def compute_metrics(
    traj: Trajectory,
    layout: Layout,
    env: EnvironmentParams | None = None,
    planner: PlannerParams | None = None,
) -> dict[str, float]:
    """The eight metrics of one episode (NaN where undefined)."""
    env = env or EnvironmentParams()
    planner = planner or PlannerParams()
    xy = np.stack([traj.x, traj.y], axis=1)
    goal = np.asarray(layout.goal, float)
    reached = np.linalg.norm(xy - goal, axis=1) < env.goal_tolerance_m
    # The episode runs at most max_steps steps, so any recorded step is within the limit.
    success = bool(reached[: env.max_steps + 1].any())

    ped_xy = np.asarray(traj.ped_xy, float)
    if ped_xy.ndim == 3 and ped_xy.shape[1] > 0:
        dists = np.linalg.norm(ped_xy - xy[:, None, :], axis=2)  # (T, N)
        nearest = dists.min(axis=1)
        collision_count = int(np.sum(nearest < env.collision_distance_m))
        min_ped_distance = float(nearest.min())
    else:
        collision_count = 0
        min_ped_distance = math.nan

    if layout.groups:
        inside = np.zeros(len(xy), dtype=bool)
        ids = [p.id for p in layout.pedestrians]
        for group in layout.groups:
            cols = [ids.index(i) for i in group]
            for k in range(len(xy)):
                c, r = bubble_of_group(
                    ped_xy[k, cols], env.r_ped_m, planner.m_personal_m, planner.m_group_m
                )
                inside[k] |= bool(np.linalg.norm(xy[k] - c) < r)
        bubble_intrusion_steps = float(np.sum(inside))
    else:
        bubble_intrusion_steps = math.nan

    v = np.asarray(traj.v, float)
    if len(v) >= 3:
        mean_jerk = float(np.mean(np.abs(np.diff(v, n=2))) / env.dt_s**2)
    else:
        mean_jerk = 0.0
    return {
        "success": float(success),
        "collision_count": float(collision_count),
        "min_ped_distance": min_ped_distance,
        "bubble_intrusion_steps": bubble_intrusion_steps,
        "travel_time": float(traj.t[-1]),
        "path_length": float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1))),
        "mean_angular_velocity": float(np.mean(np.abs(traj.omega))),
        "mean_jerk": mean_jerk,
    }

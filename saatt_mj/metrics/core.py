"""Metrics exactly as docs/architecture.md defines them (dt = 0.1 s, per control step).

Each metric is a function of one :class:`EpisodeData`, registered (label, unit,
direction, when defined) in :mod:`saatt_mj.registry`; :func:`compute_metrics` runs them all.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from saatt_mj import registry
from saatt_mj.params import EnvironmentParams, PlannerParams
from saatt_mj.types import Layout, Trajectory

# The paper's eight metrics: the registry's built-in metrics, in csv order.
METRIC_NAMES: tuple[str, ...] = tuple(registry.names("metric", builtin_only=True))


def rmse(err: np.ndarray, other: np.ndarray | None = None) -> float:
    """Root mean square of ``err`` (or of ``err - other``) over its finite entries; NaN
    when none is finite."""
    d = (
        np.asarray(err, float)
        if other is None
        else np.asarray(err, float) - np.asarray(other, float)
    )
    d = d[np.isfinite(d)]
    return float(np.sqrt(np.mean(d**2))) if d.size else math.nan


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


@dataclass
class EpisodeData:
    """One episode as the metric functions see it (derived arrays computed once)."""

    traj: Trajectory
    layout: Layout
    env: EnvironmentParams
    planner: PlannerParams

    @functools.cached_property
    def xy(self) -> np.ndarray:
        """Wheelchair centre per step (T, 2), m."""
        return np.stack([self.traj.x, self.traj.y], axis=1)

    @functools.cached_property
    def ped_xy(self) -> np.ndarray:
        return np.asarray(self.traj.ped_xy, float)

    @functools.cached_property
    def nearest_ped_m(self) -> np.ndarray | None:
        """Centre distance to the nearest pedestrian per step (T,), m; None without any."""
        ped_xy = self.ped_xy
        if ped_xy.ndim == 3 and ped_xy.shape[1] > 0:
            return np.linalg.norm(ped_xy - self.xy[:, None, :], axis=2).min(axis=1)
        return None


def success(ep: EpisodeData) -> float:
    """1.0 when the chair came within ``goal_tolerance_m`` of the goal, else 0.0."""
    goal = np.asarray(ep.layout.goal, float)
    reached = np.linalg.norm(ep.xy - goal, axis=1) < ep.env.goal_tolerance_m
    # The episode runs at most max_steps steps, so any recorded step is within the limit.
    return float(bool(reached[: ep.env.max_steps + 1].any()))


def collision_count(ep: EpisodeData) -> float:
    """Steps with a centre distance below ``collision_distance_m`` to any pedestrian."""
    nearest = ep.nearest_ped_m
    if nearest is None:
        return float(0)
    return float(int(np.sum(nearest < ep.env.collision_distance_m)))


def min_ped_distance(ep: EpisodeData) -> float:
    """Smallest centre distance to any pedestrian (m); NaN without pedestrians."""
    nearest = ep.nearest_ped_m
    return math.nan if nearest is None else float(nearest.min())


def bubble_intrusion_steps(ep: EpisodeData) -> float:
    """Steps inside a true group's bubble (Eq. 9); NaN without a group."""
    layout, xy = ep.layout, ep.xy
    if not layout.groups:
        return math.nan
    inside = np.zeros(len(xy), dtype=bool)
    ids = [p.id for p in layout.pedestrians]
    for group in layout.groups:
        cols = [ids.index(i) for i in group]
        for k in range(len(xy)):
            c, r = bubble_of_group(
                ep.ped_xy[k, cols], ep.env.r_ped_m, ep.planner.m_personal_m, ep.planner.m_group_m
            )
            inside[k] |= bool(np.linalg.norm(xy[k] - c) < r)
    return float(np.sum(inside))


def travel_time(ep: EpisodeData) -> float:
    """t of the last step (s)."""
    return float(ep.traj.t[-1])


def path_length(ep: EpisodeData) -> float:
    """Sum of the step lengths (m)."""
    return float(np.sum(np.linalg.norm(np.diff(ep.xy, axis=0), axis=1)))


def mean_angular_velocity(ep: EpisodeData) -> float:
    """Mean of |omega| (rad/s)."""
    return float(np.mean(np.abs(ep.traj.omega)))


def mean_jerk(ep: EpisodeData) -> float:
    """Mean of |diff(diff(v))| / dt^2 (m/s^3); 0 for fewer than three steps."""
    v = np.asarray(ep.traj.v, float)
    if len(v) >= 3:
        return float(np.mean(np.abs(np.diff(v, n=2))) / ep.env.dt_s**2)
    return 0.0


def compute_metrics(
    traj: Trajectory,
    layout: Layout,
    env: EnvironmentParams | None = None,
    planner: PlannerParams | None = None,
) -> dict[str, float]:
    """Every registered metric of one episode, in csv order (NaN where undefined)."""
    ep = EpisodeData(traj, layout, env or EnvironmentParams(), planner or PlannerParams())
    out: dict[str, float] = {}
    for info in registry.metrics():
        fn = _loaded(info.compute) if isinstance(info.compute, str) else info.compute
        out[info.key] = float(fn(ep))
    return out


@functools.cache
def _loaded(token: str) -> Callable[[EpisodeData], float]:
    return registry.load_object(token, f"metric {token!r}")

"""Social Force Model baseline, Eq. 12 (``eq:sfm``).

F = F_goal + sum_i F_ped,i + sum_j F_wall,j. The goal force is a unit vector towards
the goal times ``goal_strength``; each pedestrian pushes with ``ped_strength *
exp(-clearance / ped_range_m)`` along the line from its centre to the wheelchair's
(clearance = centre distance - r_wc - r_ped); each of the four walls pushes along its
normal with ``wall_strength * exp(-clearance / wall_range_m)``. The net force is
normalised into a subgoal ``subgoal_distance_m`` ahead, tracked by pure pursuit at v_nom.
"""

from __future__ import annotations

import math

import numpy as np

from saatt_mj.nav.progress import BackOff, recovery_decision
from saatt_mj.nav.pure_pursuit import pure_pursuit
from saatt_mj.params import Params
from saatt_mj.types import Command, Decision, ForceTrace, Layout, Observation


def social_force(obs: Observation, params: Params) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Net force (2,) on the wheelchair and its parts (goal, pedestrians, walls)."""
    sfm, env = params.sfm, params.env
    p = obs.wheelchair.xy
    to_goal = obs.goal_xy - p
    dist = float(np.linalg.norm(to_goal))
    f_goal = sfm.goal_strength * (to_goal / dist if dist > 1e-9 else np.zeros(2))
    f_ped = np.zeros(2)
    for ped in obs.pedestrians:
        away = p - ped.xy
        d = float(np.linalg.norm(away))
        if d < 1e-9 or d > sfm.interaction_radius_m:
            continue
        clearance = d - env.r_wc_m - ped.radius_m
        f_ped += sfm.ped_strength * math.exp(-clearance / sfm.ped_range_m) * away / d
    f_wall = np.zeros(2)
    walls = (
        (p[0], np.array([1.0, 0.0])),
        (obs.room_width_m - p[0], np.array([-1.0, 0.0])),
        (p[1], np.array([0.0, 1.0])),
        (obs.room_height_m - p[1], np.array([0.0, -1.0])),
    )
    for distance, normal in walls:
        clearance = distance - env.r_wc_m
        f_wall += sfm.wall_strength * math.exp(-clearance / sfm.wall_range_m) * normal
    total = f_goal + f_ped + f_wall
    return total, {"goal": f_goal, "pedestrians": f_ped, "walls": f_wall}


class SFMMethod:
    """Follows the normalised social force as a short-horizon subgoal."""

    name = "sfm"

    def __init__(self, params: Params) -> None:
        self.params = params
        # Off by default: the paper's SFM has no recovery (params.recovery.sfm).
        self.recovery = BackOff(params, params.recovery.sfm)

    def reset(self, layout: Layout, rng: np.random.Generator) -> None:
        del layout, rng  # deterministic
        self.recovery.reset()

    def act(self, obs: Observation) -> tuple[Command, Decision]:
        backing = self.recovery.step(obs)
        if backing is not None:
            return recovery_decision(self.name, obs, backing, "SFM: ")
        force, parts = social_force(obs, self.params)
        wc = obs.wheelchair
        norm = float(np.linalg.norm(force))
        direction = (
            force / norm if norm > 1e-9 else np.array([math.cos(wc.theta), math.sin(wc.theta)])
        )
        to_goal = float(np.linalg.norm(obs.goal_xy - wc.xy))
        reach = min(self.params.sfm.subgoal_distance_m, max(to_goal, 1e-3))
        subgoal = wc.xy + direction * reach
        v_ref = self.params.planner.v_nom_mps
        cmd = pure_pursuit(
            wc.x, wc.y, wc.theta, wc.v, (subgoal[0], subgoal[1]), v_ref, self.params.pursuit
        )
        decision = Decision(
            step=obs.step,
            method=self.name,
            command=cmd,
            waypoint=(float(subgoal[0]), float(subgoal[1])),
            v_ref=v_ref,
            rationale="SFM: follow the net social force",
            plan=ForceTrace(force.round(4), tuple((k, v.round(4)) for k, v in parts.items())),
        )
        return cmd, decision

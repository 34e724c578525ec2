"""A tiny planner and metric from outside the package, for tests/test_registry.py.

``StraightToGoal`` drives pure pursuit straight at the goal, ignoring everyone;
``FINAL_GOAL_DISTANCE`` is a metric entry (distance to the goal at the last step, m).
"""

from __future__ import annotations

import math

import numpy as np

from saatt_mj.nav.pure_pursuit import pure_pursuit
from saatt_mj.registry import MetricInfo
from saatt_mj.types import Command, Decision, Layout, Observation


class StraightToGoal:
    """Straight at the goal at the nominal speed."""

    name = "straight"
    display_name = "Straight"
    color = "#9467bd"

    def __init__(self, params) -> None:
        self.params = params

    def reset(self, layout: Layout, rng: np.random.Generator) -> None:
        del layout, rng

    def act(self, obs: Observation) -> tuple[Command, Decision]:
        wc = obs.wheelchair
        v_ref = self.params.planner.v_nom_mps
        cmd = pure_pursuit(wc.x, wc.y, wc.theta, wc.v, obs.goal, v_ref, self.params.pursuit)
        return cmd, Decision(obs.step, self.name, cmd, obs.goal, v_ref, "straight at the goal")


def final_goal_distance(ep) -> float:
    """Distance from the last position to the goal (m)."""
    x, y = ep.xy[-1]
    return math.dist((x, y), ep.layout.goal)


FINAL_GOAL_DISTANCE = MetricInfo(
    "final_goal_distance",
    final_goal_distance,
    label="Final Goal Distance (m)",
    short="Final goal dist",
    category="Efficiency",
    unit="m",
)

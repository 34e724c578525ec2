"""The bench fields of the MuJoCo world (a short smoke run, not a measurement)."""

from __future__ import annotations

import math

from saatt_mj.benches.physics import measure


def test_measure_returns_the_issue_fields() -> None:
    out = measure(control_steps=5, repeats=1, episodes=1)
    for key in (
        "mujoco_raw_steps_per_s",
        "mujoco_task_steps_per_s",
        "mujoco_overhead_ratio",
        "mujoco_episode_rtf",
    ):
        assert isinstance(out[key], float) and math.isfinite(out[key]) and out[key] > 0, key
    assert out["mujoco_overhead_ratio"] == round(
        out["mujoco_task_steps_per_s"] / out["mujoco_raw_steps_per_s"], 3
    )
    assert out["mujoco_episode_method"] in ("astar", "go_to_goal")

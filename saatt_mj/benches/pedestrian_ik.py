"""``ped_ik_ms``: median wall time of posing one pedestrian for one control step.

Measured on a ``D_crowd`` layout (walkers with all three behaviours and a conversing
pair) while a wheelchair drives straight from start to goal at 0.8 m/s: every
pedestrian is posed each 0.1 s step with :meth:`PedestrianPoser.pose` and each call is
timed on its own. The first step of each pedestrian (solved from the neutral pose with
``first_iters``) is left out, as in an episode it happens once.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

import numpy as np

from saatt_mj.pedestrians.facing import as_sample, facing_targets
from saatt_mj.pedestrians.poser import PedestrianPoser
from saatt_mj.scenarios import load
from saatt_mj.scenarios.motion import PedestrianMotion

CONTROL_DT_S = 0.1


def measure_ped_ik(
    steps: int = 100, scenario: str = "D_crowd", seed: int = 0, details: bool = False
) -> dict[str, Any]:
    """``{"ped_ik_ms": median ms}`` (with ``details``: p95, walking/standing medians,
    mean iterations, worst foot and head errors)."""
    layout = load(scenario).sample(seed)
    poser = PedestrianPoser()
    motions = [PedestrianMotion(s) for s in layout.pedestrians]
    wc = np.array(layout.start[:2], float)
    goal = np.array(layout.goal, float)
    times: list[float] = []
    walking: list[float] = []
    standing: list[float] = []
    iterations: list[int] = []
    foot_err = head_err = 0.0
    for k in range(steps):
        gap = goal - wc
        wc = wc + CONTROL_DT_S * 0.8 * gap / max(float(np.linalg.norm(gap)), 1e-9)
        for m in motions:
            m.step(k * CONTROL_DT_S, CONTROL_DT_S, wc)
        samples = [as_sample(m) for m in motions]
        facing = facing_targets(samples, layout.groups, poser.still_speed_mps)
        for s in samples:
            started = time.perf_counter()
            pose = poser.pose(CONTROL_DT_S, s, facing[s.id])
            ms = (time.perf_counter() - started) * 1000.0
            if k == 0:
                continue
            times.append(ms)
            (standing if pose.standing else walking).append(ms)
            iterations.append(pose.iterations)
            foot_err = max(foot_err, float(pose.foot_error_m.max()))
            head_err = max(head_err, float(np.degrees(pose.head_error_rad)))
    out: dict[str, Any] = {"ped_ik_ms": round(statistics.median(times), 3)}
    if details:
        out.update(
            ped_ik_p95_ms=round(sorted(times)[int(0.95 * (len(times) - 1))], 3),
            ped_ik_walking_ms=round(statistics.median(walking), 3) if walking else None,
            ped_ik_standing_ms=round(statistics.median(standing), 3) if standing else None,
            ped_ik_mean_iterations=round(float(np.mean(iterations)), 2),
            ped_ik_max_foot_error_m=round(foot_err, 4),
            ped_ik_max_head_error_deg=round(head_err, 2),
            ped_ik_samples=len(times),
        )
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(measure_ped_ik(details=True)))

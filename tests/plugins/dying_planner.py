"""A planner whose worker process dies on cue, for tests/test_eval_ray.py.

``DiesOnCue`` drives like :class:`straight_planner.StraightToGoal`. When the environment
variable ``SAATT_TEST_DIE_DIR`` names a folder, the process running it SIGKILLs itself at
step 3 of seed 1 on its first attempt only, and of seed 2 on every attempt; each attempt
is counted in ``<dir>/<scenario>_<seed>.attempts``. Without the variable it never dies.
"""

from __future__ import annotations

import os
import signal
from pathlib import Path

from straight_planner import StraightToGoal


class DiesOnCue(StraightToGoal):
    name = "dies"
    display_name = "Dies"
    color = "#8c564b"

    def reset(self, layout, rng) -> None:
        self.seed = layout.seed
        self.scenario = layout.scenario

    def act(self, obs):
        folder = os.environ.get("SAATT_TEST_DIE_DIR")
        if folder and obs.step == 3 and self.seed in (1, 2):
            marker = Path(folder) / f"{self.scenario}_{self.seed}.attempts"
            attempts = len(marker.read_text()) if marker.exists() else 0
            with open(marker, "a") as f:
                f.write("x")
            if self.seed == 2 or attempts == 0:
                os.kill(os.getpid(), signal.SIGKILL)
        return super().act(obs)

"""Physics fidelity: the same suite on the MuJoCo world and on the paper's 2D world.

``python -m saatt_mj.fidelity`` runs (or reuses) the suite on each backend, pairs the
episodes by scenario, method and seed, measures how far the trajectories and metrics
depart, why (command tracking), whether Table I's rankings survive, and fits a
calibrated 2D drive response (``--calibrate``). See ``docs/fidelity.md``.
"""

from saatt_mj.fidelity.core import FidelityResult, run_fidelity
from saatt_mj.fidelity.report import write_report

__all__ = ["FidelityResult", "run_fidelity", "write_report"]

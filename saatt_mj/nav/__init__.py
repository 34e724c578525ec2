"""Navigation methods: Observation -> Command (+ Decision). All share pure pursuit."""

from __future__ import annotations

from saatt_mj.errors import ConfigError
from saatt_mj.hypotheses.base import HypothesisSource
from saatt_mj.params import Params
from saatt_mj.types import Method

METHODS: tuple[str, ...] = ("saatt", "astar", "sfm", "ablation")


def make_method(name: str, params: Params, hypotheses: HypothesisSource | None = None) -> Method:
    """A fresh method by name; ``hypotheses`` is SAATT's source (required for saatt)."""
    if name == "astar":
        from saatt_mj.nav.astar import AStarMethod

        return AStarMethod(params)
    if name == "sfm":
        from saatt_mj.nav.sfm import SFMMethod

        return SFMMethod(params)
    if name == "ablation":
        from saatt_mj.nav.saatt import AblationMethod

        return AblationMethod(params)
    if name == "saatt":
        if hypotheses is None:
            raise ConfigError(
                "method 'saatt' needs a hypothesis source (--hypotheses llm|heuristic)"
            )
        from saatt_mj.nav.saatt import SAATTMethod

        return SAATTMethod(params, hypotheses)
    raise ConfigError(f"unknown method {name!r}; valid: {list(METHODS)}")

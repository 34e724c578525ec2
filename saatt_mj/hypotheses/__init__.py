"""Hypothesis sources for SAATT: ``heuristic`` (rule-based) and ``llm`` (local HF model)."""

from __future__ import annotations

from typing import Any

from saatt_mj.errors import ConfigError
from saatt_mj.hypotheses.base import GenerationResult, HypothesisSource, Scene, fallback_hypothesis

SOURCES: tuple[str, ...] = ("llm", "heuristic")

__all__ = [
    "SOURCES",
    "GenerationResult",
    "HypothesisSource",
    "Scene",
    "fallback_hypothesis",
    "make_source",
]


def make_source(name: str, **options: Any) -> HypothesisSource:
    """A hypothesis source by name; ``options`` go to the source (e.g. llm_path, llm_cache)."""
    if name == "heuristic":
        from saatt_mj.hypotheses.heuristic import HeuristicSource

        return HeuristicSource()
    if name == "llm":
        from saatt_mj.hypotheses.llm import LLMSource

        return LLMSource(**options)
    raise ConfigError(f"unknown hypothesis source {name!r}; valid: {list(SOURCES)}")

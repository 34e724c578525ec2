"""Hypothesis sources for SAATT: ``heuristic`` (rule-based) and ``llm`` (local HF model).

The sources are entries of :mod:`saatt_mj.registry`; docs/extending.md shows how to add one.
"""

from __future__ import annotations

from typing import Any

from saatt_mj import registry
from saatt_mj.hypotheses.base import GenerationResult, HypothesisSource, Scene, fallback_hypothesis

SOURCES: tuple[str, ...] = tuple(registry.names("source", builtin_only=True))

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
    return registry.source(name).make(**options)

"""The hypothesis-source interface: Scene -> k Hypotheses (used by SAATT only)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from saatt_mj.types import Hypothesis, Observation


@dataclass(frozen=True)
class Scene:
    """What a hypothesis source sees: the current observation and recent history.

    ``history`` holds the observations of the last few seconds, oldest first, ending
    with ``obs``. ``seed`` is the episode seed, ``call_index`` counts calls within it.
    """

    obs: Observation
    history: tuple[Observation, ...]
    seed: int = 0
    call_index: int = 0
    dt_s: float = 0.1


@dataclass
class GenerationResult:
    """Hypotheses plus what the source wants logged (prompt, raw output, latency...)."""

    hypotheses: list[Hypothesis]
    record: dict[str, Any] = field(default_factory=dict)
    fallbacks: int = 0


class HypothesisSource(Protocol):
    """Generates up to k hypotheses for the visible pedestrians of a scene."""

    name: str

    def generate(
        self, scene: Scene, k: int, temperature: float, rng: np.random.Generator
    ) -> GenerationResult: ...


def fallback_hypothesis(ped_ids: list[int], reason: str) -> Hypothesis:
    """The recorded fallback: every pedestrian constant_velocity, no groups."""
    return Hypothesis.make(
        {i: "constant_velocity" for i in ped_ids}, [], f"fallback: {reason}", fallback=True
    )

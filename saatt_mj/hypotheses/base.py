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
    with ``obs``. ``memory`` holds a longer stretch the same way (the last
    ``cues.MEMORY_S``; empty: ``history`` only), from which the reaction cue (who gave
    way to the chair, who sped up ahead of it) is read. ``seed`` is the episode seed,
    ``call_index`` counts calls within it.
    """

    obs: Observation
    history: tuple[Observation, ...]
    seed: int = 0
    call_index: int = 0
    dt_s: float = 0.1
    memory: tuple[Observation, ...] = ()


@dataclass
class GenerationResult:
    """Hypotheses plus what the source wants logged (prompt, raw output, latency...).

    ``counts``: how many of the k samples gave each hypothesis, in the same order (None:
    one each, e.g. a source that lists every sample). SAATT's scorer breaks near-ties by
    it (``rollout.tie_margin``).
    """

    hypotheses: list[Hypothesis]
    record: dict[str, Any] = field(default_factory=dict)
    fallbacks: int = 0
    counts: list[int] | None = None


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


FALLBACK_REASON_MAX_CHARS = 600  # a fallback's rationale names the error it replaces


def sanitize_text(text: Any, max_chars: int | None = None, one_line: bool = False) -> str:
    """``text`` as a string any UTF-8 writer accepts: lone surrogates (``"\ud800"``)
    become U+FFFD; with ``one_line`` control characters become spaces; cut to
    ``max_chars``. Applied once where model or cache text enters."""
    s = text if isinstance(text, str) else str(text)
    if not s.isascii():
        s = "".join("\ufffd" if 0xD800 <= ord(c) <= 0xDFFF else c for c in s)
    if one_line and any(ord(c) < 32 or ord(c) == 127 for c in s):
        s = "".join(" " if ord(c) < 32 or ord(c) == 127 else c for c in s)
    return s if max_chars is None else s[:max_chars]


def hypothesis_problem(h: Any) -> str | None:
    """Why ``h`` cannot be used at all (None: it can)."""
    from saatt_mj.types import INTENTS

    if not isinstance(h, Hypothesis):
        return f"not a Hypothesis: {type(h).__name__}"
    for pid, intent in h.intents:
        if intent not in INTENTS:
            return f"unknown intent {intent!r} for pedestrian {pid}; valid: {list(INTENTS)}"
    return None


def check_result(result: Any, ped_ids: list[int], k: int) -> GenerationResult:
    """A source's answer checked where it enters SAATT (issue 11.8).

    Hypotheses with an unknown intent (or not Hypothesis objects) are dropped and count
    as fallbacks; intents and group members of pedestrians that are not visible are
    removed (a group left with fewer than 2 members goes); a fallback count outside
    [0, k] (or not an integer) is refused and replaced by the number of dropped answers;
    a call that yields no usable hypothesis gets the recorded fallback hypothesis and
    counts k fallbacks. ``counts`` that are not one positive integer per hypothesis are
    dropped (each hypothesis then counts once). Every change is noted in
    ``record["checks"]``.
    """
    from saatt_mj.hypotheses.llm.schema import RATIONALE_MAX_CHARS

    visible = {int(i) for i in ped_ids}
    notes: list[str] = []
    if not isinstance(result, GenerationResult):
        notes.append(f"the source returned {type(result).__name__}, not a GenerationResult")
        result = GenerationResult([], {}, 0)
    record = dict(result.record) if isinstance(result.record, dict) else {}
    fallbacks = result.fallbacks
    if isinstance(fallbacks, bool) or not isinstance(fallbacks, int) or not 0 <= fallbacks <= k:
        notes.append(f"fallback count {fallbacks!r} refused (must be an integer in [0, {k}])")
        fallbacks = 0
    kept: list[Hypothesis] = []
    hyps = result.hypotheses if isinstance(result.hypotheses, (list, tuple)) else []
    counts = _checked_counts(result.counts, len(hyps), notes)
    kept_counts: list[int] = []
    for h, n in zip(hyps, counts, strict=True):
        problem = hypothesis_problem(h)
        if problem is not None:
            notes.append(f"hypothesis dropped: {problem}")
            fallbacks += 1
            continue
        kept_counts.append(n)
        intents = {pid: intent for pid, intent in h.intents if pid in visible}
        groups = [[m for m in g if m in visible] for g in h.groups]
        groups = [g for g in groups if len(set(g)) >= 2]
        limit = FALLBACK_REASON_MAX_CHARS if h.fallback else RATIONALE_MAX_CHARS
        rationale = sanitize_text(h.rationale, limit, one_line=True)
        if len(intents) != len(h.intents) or len(groups) != len(h.groups):
            absent = sorted({pid for pid, _ in h.intents} - visible)
            notes.append(f"ids of pedestrians not visible removed: {absent}")
        elif rationale != h.rationale:
            notes.append(f"rationale sanitised (at most {limit} characters)")
        else:
            kept.append(h)
            continue
        kept.append(Hypothesis.make(intents, groups, rationale, fallback=bool(h.fallback)))
    if not kept:
        notes.append("no usable hypothesis: the call counts as a fallback")
        kept = [fallback_hypothesis(sorted(visible), "the source returned no usable hypothesis")]
        kept_counts = [k]
        fallbacks = k
    fallbacks = min(fallbacks, k)
    if notes:
        record["checks"] = notes
    return GenerationResult(kept, record, fallbacks, kept_counts)


def _checked_counts(counts: Any, n: int, notes: list[str]) -> list[int]:
    """A source's per-hypothesis sample counts, or one each where they are not usable."""
    if counts is None:
        return [1] * n
    ok = (
        isinstance(counts, (list, tuple))
        and len(counts) == n
        and all(not isinstance(c, bool) and isinstance(c, int) and c >= 1 for c in counts)
    )
    if not ok:
        notes.append(
            f"sample counts refused (one positive integer per hypothesis): {counts!r}"[:300]
        )
        return [1] * n
    return [int(c) for c in counts]

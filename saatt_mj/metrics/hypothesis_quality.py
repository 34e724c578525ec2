"""Hypothesis-quality figures from decision logs (issue 4, item 7).

Input: ``Decision.to_dict()`` dicts of SAATT episodes of one scenario (or several,
grouped by :func:`quality_by_scenario`). An LLM call is a decision carrying an ``llm``
record; its ``hypotheses`` list holds the distinct hypotheses with their ``count`` among
the k samples. The chosen hypothesis is ``hypotheses[chosen]`` of the decision's scored
list.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping
from typing import Any

from saatt_mj.types import INTENTS


def _names_group(groups: Iterable[Iterable[int]], pair: tuple[int, ...]) -> bool:
    want = {int(i) for i in pair}
    return any(want <= {int(i) for i in g} for g in groups or [])


def quality_figures(
    decisions: Iterable[Mapping[str, Any]], pair: tuple[int, ...] = (0, 1)
) -> dict[str, Any]:
    """Figures for one scenario's decisions.

    Returns:
        ``llm_calls``; ``pair_named_call_rate`` (share of calls with at least one
        hypothesis grouping ``pair``, the scenario-B conversing pair) and
        ``pair_named_sample_rate`` (share of the k samples doing so);
        ``chosen_decisions``, ``chosen_group_rate`` (share of decisions whose chosen
        hypothesis has a group, which triggers SAATT's bubble detour) and
        ``chosen_pair_rate`` (its group is ``pair``); ``intent_distribution`` over all
        samples' per-pedestrian intents and ``chosen_intent_distribution``;
        ``fallback_sample_rate`` and ``distinct_hypotheses_mean``; per control step
        (decisions with a ``plan``): ``detour_step_rate`` (SAATT's plan detours around a
        bubble) and ``chosen_group_step_rate`` (the hypothesis in force has a group).
    """
    calls = 0
    calls_naming = 0
    samples = 0
    samples_naming = 0
    fallbacks = 0
    distinct = 0
    intents: Counter[str] = Counter()
    chosen_n = chosen_group = chosen_pair = 0
    chosen_intents: Counter[str] = Counter()
    steps = detour_steps = group_steps = 0
    for d in decisions:
        plan = d.get("plan")
        if isinstance(plan, Mapping):
            steps += 1
            detour_steps += plan.get("detour") is not None
            group_steps += bool(plan.get("chosen_groups"))
        rec = d.get("llm")
        if isinstance(rec, Mapping) and rec.get("hypotheses") is not None:
            hyps = rec["hypotheses"]
            calls += 1
            distinct += len(hyps)
            named = False
            for h in hyps:
                c = int(h.get("count", 1))
                samples += c
                if h.get("fallback"):
                    fallbacks += c
                if _names_group(h.get("groups", []), pair):
                    samples_naming += c
                    named = True
                for intent in h.get("intents", {}).values():
                    intents[intent] += c
            calls_naming += named
        scored = d.get("hypotheses")
        chosen = d.get("chosen")
        if scored and chosen is not None and 0 <= int(chosen) < len(scored):
            h = scored[int(chosen)]
            chosen_n += 1
            chosen_group += bool(h.get("groups"))
            chosen_pair += _names_group(h.get("groups", []), pair)
            for intent in h.get("intents", {}).values():
                chosen_intents[intent] += 1

    def dist(c: Counter[str]) -> dict[str, float]:
        total = sum(c.values())
        return {i: (c[i] / total if total else 0.0) for i in INTENTS}

    def rate(a: int, b: int) -> float:
        return a / b if b else float("nan")

    return {
        "llm_calls": calls,
        "pair_named_call_rate": rate(calls_naming, calls),
        "pair_named_sample_rate": rate(samples_naming, samples),
        "chosen_decisions": chosen_n,
        "chosen_group_rate": rate(chosen_group, chosen_n),
        "chosen_pair_rate": rate(chosen_pair, chosen_n),
        "intent_distribution": dist(intents),
        "chosen_intent_distribution": dist(chosen_intents),
        "fallback_sample_rate": rate(fallbacks, samples),
        "steps": steps,
        "detour_step_rate": rate(detour_steps, steps),
        "chosen_group_step_rate": rate(group_steps, steps),
        "distinct_hypotheses_mean": rate(distinct, calls),
    }


def quality_by_scenario(
    decisions_by_scenario: Mapping[str, Iterable[Mapping[str, Any]]],
    pairs: Mapping[str, tuple[int, ...]] | None = None,
) -> dict[str, dict[str, Any]]:
    """:func:`quality_figures` per scenario; ``pairs`` gives each scenario's true group."""
    pairs = pairs or {}
    return {
        name: quality_figures(decs, pairs.get(name, (0, 1)))
        for name, decs in decisions_by_scenario.items()
    }

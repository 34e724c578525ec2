"""Reading people right: SAATT's chosen hypotheses against the pedestrians' true intents
and the scenario's true groups (issue 8). Works on Decision.to_dict() rows, so hand-made
decision logs can be scored too.

* ``intent_accuracy``: share of decisions whose chosen hypothesis gives every visible
  pedestrian its true intent.
* ``group_precision``: named groups that are true groups / named groups (over decisions).
* ``group_recall``: true groups named / true groups (over decisions).
* ``needless_detours``: detours started around people who are not a true group.
NaN where undefined (no decisions, no named groups, no true groups).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any


def reading_scores(
    decisions: Iterable[dict[str, Any]],
    true_intents: dict[int, str],
    true_groups: Sequence[Sequence[int]],
) -> dict[str, float]:
    """Score the chosen hypotheses of one episode's decision rows."""
    truth_groups = {tuple(sorted(g)) for g in true_groups}
    seen = n_dec = correct = 0
    named_total = named_true = 0
    true_total = true_named = 0
    needless = 0
    detouring_around: tuple | None = None
    for d in decisions:
        plan = d.get("plan") or {}
        if "chosen_intents" not in plan:
            continue
        seen += 1
        intents = {int(k): v for k, v in plan["chosen_intents"].items()}
        groups = {tuple(sorted(int(i) for i in g)) for g in plan.get("chosen_groups", [])}
        if true_intents:
            n_dec += 1
            correct += all(
                intents.get(pid, "constant_velocity") == t for pid, t in true_intents.items()
            )
        named_total += len(groups)
        named_true += len(groups & truth_groups)
        true_total += len(truth_groups)
        true_named += len(truth_groups & groups)
        if plan.get("detour") is not None:
            around = tuple(sorted(tuple(b.get("members", [])) for b in plan.get("bubbles", [])))
            if around != detouring_around and any(
                tuple(sorted(m)) not in truth_groups for m in around
            ):
                needless += 1
            detouring_around = around
        else:
            detouring_around = None
    return {
        "intent_accuracy": correct / n_dec if n_dec else math.nan,
        "group_precision": named_true / named_total if named_total else math.nan,
        "group_recall": true_named / true_total if true_total else math.nan,
        "needless_detours": float(needless) if seen else math.nan,
    }

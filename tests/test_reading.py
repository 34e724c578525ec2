"""Intent and group scores on hand-made decision logs (metrics.reading)."""

import math

from saatt_mj.metrics.reading import reading_scores


def _row(intents, groups=(), detour=None, bubbles=()):
    return {
        "plan": {
            "chosen_intents": {str(k): v for k, v in intents.items()},
            "chosen_groups": [list(g) for g in groups],
            "detour": detour,
            "bubbles": [{"members": list(m)} for m in bubbles],
        }
    }


def test_intent_accuracy_counts_decisions_with_every_intent_right():
    rows = [
        _row({0: "yield", 1: "rush"}),
        _row({0: "yield", 1: "constant_velocity"}),
        _row({0: "rush", 1: "rush"}),
        _row({0: "yield", 1: "rush"}),
    ]
    scores = reading_scores(rows, {0: "yield", 1: "rush"}, [])
    assert scores["intent_accuracy"] == 0.5


def test_group_precision_and_recall():
    rows = [
        _row({0: "constant_velocity"}, groups=[(0, 1)]),
        _row({0: "constant_velocity"}, groups=[(0, 1), (2, 3)]),
        _row({0: "constant_velocity"}),
    ]
    scores = reading_scores(rows, {0: "constant_velocity"}, [(1, 0)])
    assert scores["group_precision"] == 2 / 3  # 3 named, 2 of them true
    assert scores["group_recall"] == 2 / 3  # true group named in 2 of 3 decisions


def test_needless_detours_count_onsets_around_non_groups():
    rows = [
        _row({}, detour=[1, 1], bubbles=[(2, 3)]),
        _row({}, detour=[1, 1], bubbles=[(2, 3)]),
        _row({}),
        _row({}, detour=[1, 1], bubbles=[(2, 3)]),
        _row({}, detour=[1, 1], bubbles=[(0, 1)]),
    ]
    scores = reading_scores(rows, {}, [(0, 1)])
    assert scores["needless_detours"] == 2.0


def test_undefined_scores_are_nan():
    scores = reading_scores([], {}, [])
    assert all(math.isnan(v) for v in scores.values())

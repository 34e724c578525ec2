"""The paper's statistics on synthetic paired data with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from saatt_mj.eval.paper_table import PAPER_TABLE_I, compare
from saatt_mj.eval.stats import (
    METRIC_BY_KEY,
    METRICS,
    analyze,
    analyze_cell,
    group_methods,
    parse_ranking,
    ranking_text,
)

M = ["saatt", "astar", "sfm", "ablation"]
TT = METRIC_BY_KEY["travel_time"]
MPD = METRIC_BY_KEY["min_ped_distance"]


def _base(n: int = 30, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(5, 10, size=(n, 1))


def test_clearly_better_method_ranks_first_and_green():
    rng = np.random.default_rng(1)
    base = _base()
    data = base + np.hstack([-3 + rng.normal(0, 0.1, (30, 1)), rng.normal(0, 0.1, (30, 3))])
    cell = analyze_cell(data, M, TT)
    assert cell["class"] == "green"
    assert cell["groups"][0] == ["saatt"]
    assert cell["ranking"].startswith("SAATT, ")
    assert cell["test"]["name"] == "friedman" and cell["test"]["p"] < 1e-6
    assert cell["posthoc"]["p_adjust"] == "holm"


def test_clearly_worse_saatt_is_red_and_direction_respected():
    rng = np.random.default_rng(2)
    base = _base()
    data = base + np.hstack([-3 + rng.normal(0, 0.1, (30, 1)), rng.normal(0, 0.1, (30, 3))])
    # min_ped_distance: higher is better, so the lowest (SAATT here) ranks last.
    cell = analyze_cell(data, M, MPD)
    assert cell["class"] == "red"
    assert cell["groups"][-1] == ["saatt"]


def test_four_identical_methods_are_gray():
    data = np.repeat(_base(), 4, axis=1)
    cell = analyze_cell(data, M, TT)
    assert cell["class"] == "gray"
    assert cell["ranking"] is None


def test_four_methods_from_one_distribution_are_gray():
    rng = np.random.default_rng(3)
    data = _base() + rng.normal(0, 1, (30, 4))
    cell = analyze_cell(data, M, TT)
    assert cell["test"]["p"] >= 0.05
    assert cell["class"] == "gray"


def test_two_tied_two_apart_gives_slash_grouping():
    rng = np.random.default_rng(4)
    base = _base()
    tied = base + rng.normal(0, 0.1, (30, 1))
    data = np.hstack(
        [
            tied,
            base + 6 + rng.normal(0, 0.1, (30, 1)),
            base + 3 + rng.normal(0, 0.1, (30, 1)),
            tied.copy(),
        ]
    )
    cell = analyze_cell(data, M, TT)
    assert cell["class"] == "green"
    assert [set(g) for g in cell["groups"]] == [{"saatt", "ablation"}, {"sfm"}, {"astar"}]
    assert parse_ranking(cell["ranking"]) == parse_ranking("SAATT/Ablation, SFM, A*")
    assert "/" in cell["ranking"]


def test_tied_pair_behind_others_is_red():
    rng = np.random.default_rng(5)
    base = _base()
    tied = base + 5 + rng.normal(0, 0.1, (30, 1))
    data = np.hstack(
        [
            tied,
            base + rng.normal(0, 0.1, (30, 1)),
            tied.copy(),
            base + 2 + rng.normal(0, 0.1, (30, 1)),
        ]
    )
    cell = analyze_cell(data, M, TT)
    assert cell["class"] == "red"
    assert [set(g) for g in cell["groups"]] == [{"astar"}, {"ablation"}, {"saatt", "sfm"}]


def test_grouping_rule_needs_every_member():
    p = {a: {b: 1.0 for b in "abc"} for a in "abc"}
    p["a"]["c"] = p["c"]["a"] = 0.01  # a~b, b~c, but a differs from c
    assert group_methods(["a", "b", "c"], p) == [["a", "b"], ["c"]]
    assert ranking_text([["saatt"], ["ablation", "sfm"], ["astar"]]) == "SAATT, Ablation/SFM, A*"


def test_constant_data_is_undefined():
    cell = analyze_cell(np.zeros((30, 4)), M, METRIC_BY_KEY["collision_count"])
    assert cell["class"] == "undefined"
    assert "constant" in cell["reason"]


def test_success_cochran_q():
    x = np.ones((30, 4))
    assert analyze_cell(x, M, METRIC_BY_KEY["success"])["class"] == "undefined"
    x[:15, 1] = 0  # A* fails half of the seeds
    cell = analyze_cell(x, M, METRIC_BY_KEY["success"])
    assert cell["test"]["name"] == "cochran_q" and cell["test"]["p"] < 0.05
    assert cell["class"] == "green"
    assert cell["groups"][-1] == ["astar"]
    y = np.ones((30, 4))
    y[0, 2] = 0  # one failure: not significant
    assert analyze_cell(y, M, METRIC_BY_KEY["success"])["class"] == "gray"


def test_shapiro_reported_per_method():
    rng = np.random.default_rng(6)
    cell = analyze_cell(rng.exponential(1, (30, 4)), M, TT)
    assert set(cell["shapiro"]) == set(M)
    assert all(0 <= cell["shapiro"][m]["p"] <= 1 for m in M)


def _rows(scenario: str, values: dict[str, np.ndarray], peds: bool, group: bool) -> list[dict]:
    rows = []
    for m, v in values.items():
        for s, x in enumerate(v):
            rows.append(
                {
                    "scenario": scenario,
                    "method": m,
                    "seed": str(s),
                    "success": "1.0",
                    "collision_count": "0.0",
                    "min_ped_distance": str(x) if peds else "nan",
                    "bubble_intrusion_steps": str(x) if group else "nan",
                    "travel_time": str(x),
                    "path_length": str(x),
                    "mean_angular_velocity": str(x),
                    "mean_jerk": str(x),
                    "failure_reason": "",
                }
            )
    return rows


def test_undefined_cells_without_pedestrians_or_group():
    rng = np.random.default_rng(7)
    vals = {m: rng.uniform(1, 2, 10) for m in M}
    stats = analyze(_rows("A", vals, peds=False, group=False), M, ["A"])
    cells = stats["cells"]["A"]
    for key in ("collision_count", "min_ped_distance", "bubble_intrusion_steps"):
        assert cells[key]["class"] == "undefined"
    assert cells["travel_time"]["class"] in ("gray", "green", "red")


def test_errored_episodes_are_left_out():
    vals = {m: np.linspace(1, 2, 10) + i for i, m in enumerate(M)}
    rows = _rows("C", vals, peds=True, group=False)
    rows[0]["failure_reason"] = "error: RuntimeError: boom"
    stats = analyze(rows, M, ["C"])
    assert stats["cells"]["C"]["travel_time"]["n_blocks"] == 9
    assert len(stats["errored_episodes"]) == 1


def test_paper_table_compares_with_itself():
    cells = {}
    for sc in "ABC":
        cells[sc] = {}
        for m in METRICS:
            cls, rank = PAPER_TABLE_I[m.key][sc]
            cells[sc][m.key] = {"class": cls, "ranking": rank or None}
    cmp = compare({"cells": cells})
    assert cmp["n_cells"] == 24
    assert cmp["class_agree"] == 24 and cmp["ranking_agree"] == 24
    cells["B"]["travel_time"] = {"class": "green", "ranking": "SAATT, A*"}
    cells["A"]["collision_count"] = {"class": "undefined", "ranking": None}
    cmp = compare({"cells": cells})
    assert cmp["class_agree"] == 23


def test_stats_json_has_no_nan():
    import json

    from saatt_mj.eval.store import dumps

    rng = np.random.default_rng(8)
    stats = analyze(_rows("B", {m: rng.uniform(1, 2, 8) for m in M}, True, True), M, ["B"])
    text = dumps(stats)
    assert "NaN" not in text
    json.loads(text)
    assert not math.isnan(stats["summary"]["B"]["travel_time"]["saatt"]["mean"])


@pytest.mark.parametrize("k", [2, 3])
def test_fewer_methods(k):
    rng = np.random.default_rng(9)
    base = _base()
    data = base + np.hstack([-3 + rng.normal(0, 0.1, (30, 1)), rng.normal(0, 0.1, (30, k - 1))])
    cell = analyze_cell(data, M[:k], TT)
    assert cell["class"] == "green" and cell["groups"][0] == ["saatt"]

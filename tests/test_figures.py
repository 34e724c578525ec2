"""The figures' scaling, clipping and interval rules (issue 17.4), without a run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from saatt_mj.eval.figures import clip_limits, radar_values, wilson_interval


def _summary(values: dict[str, dict[str, float]]) -> dict:
    return {k: {m: {"mean": v, "n": 3} for m, v in per.items()} for k, per in values.items()}


def test_radar_scale_is_the_relative_gap_to_the_best():
    methods = ["saatt", "astar", "sfm"]
    summ = _summary(
        {
            "travel_time": {"saatt": 20.0, "astar": 20.2, "sfm": 30.0},  # lower is better
            "min_ped_distance": {"saatt": 1.0, "astar": 0.5, "sfm": 1.0},  # higher is better
            "success": {"saatt": 1.0, "astar": 1.0, "sfm": 1.0},  # equal: all on the ring
            "collision_count": {"saatt": 0.0, "astar": 0.0, "sfm": 0.0},  # all zero
        }
    )
    keys = list(summ)
    vals = radar_values(summ, methods, keys)
    tt, mpd, succ, coll = ({m: vals[m][i] for m in methods} for i in range(4))
    assert tt["saatt"] == 1.0 and tt["astar"] == pytest.approx(1 - 0.2 / 30)
    assert tt["sfm"] == pytest.approx(1 - 10 / 30)
    assert mpd["saatt"] == mpd["sfm"] == 1.0 and mpd["astar"] == pytest.approx(0.5)
    assert set(succ.values()) == {1.0} and set(coll.values()) == {1.0}


def test_radar_missing_value_is_nan_not_zero():
    summ = _summary({"travel_time": {"saatt": 10.0, "astar": float("nan")}})
    vals = radar_values(summ, ["saatt", "astar"], ["travel_time"])
    assert vals["saatt"] == [1.0] and math.isnan(vals["astar"][0])


def test_one_far_outlier_clips_the_panel():
    rng = np.random.default_rng(0)
    data = [rng.integers(0, 6, 30).astype(float) for _ in range(3)]
    assert clip_limits(data) is None  # ordinary spread: draw everything
    data[1][4] = 639.0  # one A* episode pushed along for 639 steps
    lo, hi = clip_limits(data)
    assert hi < 50 and lo <= 0.0
    low = [np.full(30, 1.2) + rng.normal(0, 0.05, 30), np.array([1.1, 1.3, 0.01] + [1.2] * 27)]
    lo, hi = clip_limits(low, factor=3.0) or (None, None)
    assert lo is not None and lo > 0.01  # an outlier below is clipped too


def test_wilson_interval():
    lo, hi = wilson_interval(3, 3)
    assert hi == 1.0 and lo == pytest.approx(0.4385, abs=1e-3)
    lo, hi = wilson_interval(15, 30)
    assert lo == pytest.approx(0.3315, abs=1e-3) and hi == pytest.approx(0.6685, abs=1e-3)
    assert wilson_interval(0, 0) == (0.0, 0.0)

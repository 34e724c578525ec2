"""Same seed -> identical layout and identical episodes; different seeds -> different ones."""

from __future__ import annotations

import math

import numpy as np
import pytest

from saatt_mj.episode import run_episode
from saatt_mj.hypotheses import make_source
from saatt_mj.nav import METHODS, make_method
from saatt_mj.params import Params
from saatt_mj.scenarios import load
from saatt_mj.world2d import World2D

P = Params()
ARRAYS = ("t", "x", "y", "theta", "v", "omega", "ped_xy", "cmd_a", "cmd_omega")


def _run(scenario, method, seed, method_obj=None):
    layout = load(scenario).sample(seed)
    m = method_obj or make_method(method, P, make_source("heuristic"))
    return run_episode(World2D(P.env), m, layout, P), m


def _assert_same(r1, r2):
    assert r1.layout == r2.layout
    a1, a2 = r1.trajectory.arrays(), r2.trajectory.arrays()
    assert set(a1) == set(a2) >= set(ARRAYS)
    for key in a1:
        # exact equality (NaN padding of the commands compares equal)
        np.testing.assert_array_equal(a1[key], a2[key], err_msg=key)
    assert set(r1.metrics) == set(r2.metrics)
    for key, value in r1.metrics.items():
        other = r2.metrics[key]
        assert (math.isnan(value) and math.isnan(other)) or value == other, key
    assert r1.extras == r2.extras
    assert len(r1.decisions) == len(r2.decisions)
    for d1, d2 in zip(r1.decisions, r2.decisions, strict=True):
        assert d1.command == d2.command
        assert d1.waypoint == d2.waypoint and d1.v_ref == d2.v_ref
        assert d1.llm_called == d2.llm_called and d1.chosen == d2.chosen
        assert d1.rationale == d2.rationale
        assert [s.s_total for s in d1.scored] == [s.s_total for s in d2.scored]


@pytest.mark.parametrize("scenario", ["A", "B", "C"])
@pytest.mark.parametrize("method", METHODS)
def test_same_seed_identical_episodes(scenario, method):
    r1, _ = _run(scenario, method, 4)
    r2, _ = _run(scenario, method, 4)
    _assert_same(r1, r2)
    assert len(r1.trajectory.t) > 10
    assert r1.trajectory.ped_xy.shape[1] == {"A": 0, "B": 2, "C": 1}[scenario]


@pytest.mark.parametrize("method", METHODS)
def test_reused_method_object_gives_the_same_episode(method):
    """reset() must clear everything a method keeps between episodes."""
    fresh, _ = _run("C", method, 2)
    _, m = _run("B", method, 5)  # an unrelated episode first
    reused, _ = _run("C", method, 2, method_obj=m)
    _assert_same(fresh, reused)


def test_different_seeds_different_layouts_and_episodes():
    for name in ("A", "B", "C"):
        spec = load(name)
        assert spec.sample(0) != spec.sample(1)
    r0, _ = _run("C", "saatt", 0)
    r1, _ = _run("C", "saatt", 1)
    assert r0.layout != r1.layout
    assert not (
        len(r0.trajectory.x) == len(r1.trajectory.x)
        and np.array_equal(r0.trajectory.x, r1.trajectory.x)
    )


def test_saatt_uses_the_hypothesis_source():
    r, _ = _run("B", "saatt", 0)
    called = [d.step for d in r.decisions if d.llm_called]
    assert called and called[0] == 0
    # consecutive calls respect dt_min
    assert all(b - a >= P.trigger.dt_min_steps for a, b in zip(called, called[1:], strict=False))
    first = r.decisions[0]
    assert len(first.scored) == P.trigger.k
    assert first.chosen is not None and 0 <= first.chosen < P.trigger.k
    assert first.scored[first.chosen].s_total == max(s.s_total for s in first.scored)

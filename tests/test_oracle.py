"""The oracle hypothesis source: the layout's true intents and groups, on any layout."""

import numpy as np
import pytest

from saatt_mj.errors import ConfigError
from saatt_mj.hypotheses import SOURCES, Scene, make_source
from saatt_mj.hypotheses.oracle import OracleSource
from saatt_mj.types import Layout, Observation, PedestrianScript, PedestrianState, WheelchairState


def _layout(behaviours, groups=()):
    peds = tuple(
        PedestrianScript(i, ((2.0 + i, 5.0), (2.0 + i, 9.0)), 1.0, behaviour=b)
        for i, b in enumerate(behaviours)
    )
    return Layout("hand", 7, 10.0, 10.0, (5.0, 1.0, 1.57), (5.0, 9.0), peds, tuple(groups))


def _scene(ids):
    peds = tuple(PedestrianState(i, 2.0 + i, 5.0, 0.0, 1.0) for i in ids)
    obs = Observation(0, 0.0, WheelchairState(5.0, 1.0, 1.57, 0.0), peds, (5.0, 9.0), 10.0, 10.0)
    return Scene(obs=obs, history=(obs,))


def test_oracle_is_a_registered_source():
    assert "oracle" in SOURCES
    assert isinstance(make_source("oracle"), OracleSource)


def test_oracle_answers_the_true_intents_and_visible_groups():
    src = OracleSource()
    src.reset(_layout(["yield", "rush", "constant_velocity", "yield"], groups=[(2, 3), (0, 1)]))
    rng = np.random.default_rng(0)
    state = rng.bit_generator.state
    res = src.generate(_scene([0, 1, 2, 3]), k=8, temperature=0.7, rng=rng)
    assert rng.bit_generator.state == state  # the episode's random stream is untouched
    assert len(res.hypotheses) == 1 and res.fallbacks == 0
    h = res.hypotheses[0]
    assert dict(h.intents) == {0: "yield", 1: "rush", 2: "constant_velocity", 3: "yield"}
    assert set(h.groups) == {(0, 1), (2, 3)}
    assert h.rationale == "oracle"
    assert res.record["hypotheses"][0]["count"] == 8


def test_oracle_drops_groups_with_fewer_than_two_visible_members():
    src = OracleSource()
    src.reset(_layout(["constant_velocity"] * 4, groups=[(0, 1, 2)]))
    h = src.generate(_scene([1, 3]), 8, 0.7, np.random.default_rng(0)).hypotheses[0]
    assert dict(h.intents) == {1: "constant_velocity", 3: "constant_velocity"}
    assert h.groups == ()
    h = src.generate(_scene([0, 2, 3]), 8, 0.7, np.random.default_rng(0)).hypotheses[0]
    assert h.groups == ((0, 2),)


def test_oracle_reads_each_new_layout():
    src = OracleSource()
    src.reset(_layout(["yield"]))
    assert src.generate(_scene([0]), 8, 0.7, None).hypotheses[0].intents == ((0, "yield"),)
    src.reset(_layout(["rush"]))
    assert src.generate(_scene([0]), 8, 0.7, None).hypotheses[0].intents == ((0, "rush"),)


def test_oracle_without_a_layout_or_with_unknown_people_is_a_clear_error():
    src = OracleSource()
    with pytest.raises(ConfigError, match="reset"):
        src.generate(_scene([0]), 8, 0.7, None)
    src.reset(_layout(["yield"]))
    with pytest.raises(ConfigError, match=r"\[5\]"):
        src.generate(_scene([0, 5]), 8, 0.7, None)
    with pytest.raises(ConfigError, match="behaviour 'dance'"):
        src.reset(_layout(["dance"]))


def test_saatt_with_the_oracle_reads_every_decision_right():
    from saatt_mj import scenarios
    from saatt_mj.nav import make_method
    from saatt_mj.params import Params
    from saatt_mj.world2d import World2D

    try:
        from saatt_mj.episode import run_episode
    except ImportError:  # before the episode loop moved
        from saatt_mj.eval.episode import run_episode

    params = Params()
    for name in ("B", "C_yield"):
        layout = scenarios.load(name).sample(3)
        method = make_method("saatt", params, make_source("oracle"))
        result = run_episode(World2D(params.env), method, layout, params)
        assert result.extras["intent_accuracy"] == 1.0
        if layout.groups:
            assert result.extras["group_precision"] == 1.0
            assert result.extras["group_recall"] == 1.0

"""Near-ties of the rollout scorer go to the hypothesis most samples gave
(``rollout.tie_margin``, ``nav.scorer.choose_hypothesis``)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from saatt_mj.hypotheses.base import GenerationResult, check_result
from saatt_mj.nav.saatt import SAATTMethod
from saatt_mj.nav.scorer import choose_hypothesis
from saatt_mj.params import Params
from saatt_mj.types import (
    Hypothesis,
    Layout,
    Observation,
    PedestrianState,
    ScoredHypothesis,
    WheelchairState,
)

P = Params()
PAPER = replace(P, rollout=replace(P.rollout, tie_margin=0.0))


def _scored(*totals: float) -> list[ScoredHypothesis]:
    h = Hypothesis.make({0: "constant_velocity"}, [], "x")
    return [ScoredHypothesis(h, 1.0, 0.5, 0, False, t) for t in totals]


def test_scores_within_the_margin_go_to_the_better_supported_hypothesis():
    ro = P.rollout  # tie_margin 0.5
    assert choose_hypothesis(_scored(-10.0, -10.3), [1, 7], ro) == 1
    assert choose_hypothesis(_scored(-10.0, -10.6), [1, 7], ro) == 0  # outside the margin
    assert choose_hypothesis(_scored(-10.3, -10.0), [4, 4], ro) == 1  # equal support: best
    assert choose_hypothesis(_scored(-10.0, -10.0), [4, 4], ro) == 0  # then the first
    # margin 0: the paper's argmax, support ignored
    assert choose_hypothesis(_scored(-10.0, -10.3), [1, 7], PAPER.rollout) == 0
    assert choose_hypothesis(_scored(-10.3, -10.0, -10.0), [9, 1, 7], PAPER.rollout) == 1


class _TwoReadings:
    """Two readings of the same scene: no group, or the far pair P1-P2 as a group."""

    name = "two-readings"

    def __init__(self, counts):
        self.counts = counts

    def generate(self, scene, k, temperature, rng):
        ids = {p.id: "constant_velocity" for p in scene.obs.pedestrians}
        plain = Hypothesis.make(ids, [], "no group")
        group = Hypothesis.make(ids, [[1, 2]], "P1 and P2 stand face to face, a group.")
        return GenerationResult([plain, group], counts=list(self.counts))


def _chosen_groups(params, counts):
    """SAATTMethod's first decision in a room where the pair stands far off the route, so
    that both readings roll out alike (equal S_total)."""
    m = SAATTMethod(params, _TwoReadings(counts))
    m.reset(Layout("T", 0, 10.0, 10.0, (1.0, 1.0, 0.0), (9.0, 1.0)), np.random.default_rng(0))
    obs = Observation(
        step=0,
        t_s=0.0,
        wheelchair=WheelchairState(1.0, 1.0, 0.0, 0.0),
        pedestrians=(
            PedestrianState(1, 2.0, 8.5, 0.0, 0.0, 0.3, 0.0),
            PedestrianState(2, 3.0, 8.5, 0.0, 0.0, 0.3, math.pi),
        ),
        goal=(9.0, 1.0),
        room_width_m=10.0,
        room_height_m=10.0,
    )
    _, dec = m.act(obs)
    scores = [s.s_total for s in dec.scored]
    assert scores[0] == scores[1]  # the premise: a tie
    return [list(g) for g in dec.plan.chosen.groups]


def test_saatt_takes_the_reading_most_samples_gave_when_scores_tie():
    assert _chosen_groups(P, [1, 7]) == [[1, 2]]
    assert _chosen_groups(P, [7, 1]) == []
    assert _chosen_groups(PAPER, [1, 7]) == []  # the paper's argmax: the first


def test_check_result_keeps_counts_aligned_and_refuses_bad_ones():
    ok = Hypothesis.make({0: "yield"}, [], "a")
    bad = Hypothesis.make({0: "dance"}, [], "b")
    other = Hypothesis.make({0: "rush"}, [], "c")
    res = check_result(GenerationResult([ok, bad, other], counts=[5, 2, 1]), [0], 8)
    assert res.hypotheses == [ok, other] and res.counts == [5, 1]
    assert res.fallbacks == 1
    for counts in ([5, 2], [5, 0, 1], [5.0, 2, 1], "522"):
        res = check_result(GenerationResult([ok, bad, other], counts=counts), [0], 8)
        assert res.counts == [1, 1]
        assert any("sample counts refused" in n for n in res.record["checks"])
    none = check_result(GenerationResult([ok, other]), [0], 8)
    assert none.counts == [1, 1] and "checks" not in none.record

"""Scene generators v8 and v9 (label rules v8, v9): walking groups of 2-5 and conversing
groups of 5, the sizes the scenario schema allows, labelled as one group; v9's texts trimmed
to the evaluation's budget; v7's scenes unchanged."""

from __future__ import annotations

import collections
import json

import numpy as np
import pytest

from saatt_mj.train import sample_kind
from saatt_mj.training import TRAIN_SEED_BASE
from saatt_mj.training.dataset import episode_samples
from saatt_mj.training.labels import label_rules
from saatt_mj.training.scenes import sample_layout

SEEDS = range(TRAIN_SEED_BASE, TRAIN_SEED_BASE + 120)


def _walking_groups(layout):
    return [g for g in layout.groups if layout.pedestrians[g[0]].speed_mps > 0]


def test_v8_scenes_hold_walking_groups_of_every_size_abreast_inside_the_room():
    sizes = collections.Counter()
    conversing = collections.Counter()
    for seed in SEEDS:
        lay = sample_layout(seed, "v8")
        w, h = lay.room_width_m, lay.room_height_m
        for g in lay.groups:
            if lay.pedestrians[g[0]].speed_mps == 0:
                conversing[len(g)] += 1
        for g in _walking_groups(lay):
            sizes[len(g)] += 1
            members = [lay.pedestrians[i] for i in g]
            assert len({(m.speed_mps, m.start_delay_s) for m in members}) == 1
            starts = np.array([m.waypoints[0] for m in members])
            ends = np.array([m.waypoints[-1] for m in members])
            d = ends[0] - starts[0]
            d /= np.hypot(*d)
            # abreast: the same place along the way, 0.6-1.1 m apart across it
            assert np.ptp(starts @ d) < 1e-6
            across = np.sort(starts @ np.array([-d[1], d[0]]))
            assert np.all((np.diff(across) > 0.6 - 1e-6) & (np.diff(across) < 1.1 + 1e-6))
            for x, y in np.vstack([starts, ends]):
                assert 0.4 - 1e-6 <= x <= w - 0.4 + 1e-6 and 0.4 - 1e-6 <= y <= h - 0.4 + 1e-6
            assert np.all(np.hypot(*(ends - starts).T) >= 2.0 - 1e-6)
    assert set(sizes) == {2, 3, 4, 5}
    assert 5 in conversing


def test_v7_scenes_have_walking_pairs_only_and_v8_is_another_generator():
    for seed in SEEDS[:60]:
        assert all(len(g) == 2 for g in _walking_groups(sample_layout(seed, "v7")))
    assert sample_layout(SEEDS[0]) == sample_layout(SEEDS[0], "v7")
    assert sample_layout(SEEDS[0], "v8").description == "saatt-train-scenes-v8"
    with pytest.raises(ValueError, match="v8"):
        sample_layout(SEEDS[0], "v10")


def test_a_walking_trio_or_larger_is_labelled_one_group_and_drawn_as_its_own_kind():
    rules = label_rules("v8")
    assert rules.scenes == "v8" and rules.big_groups and rules.drop_contradicting
    found = None
    for seed in SEEDS:
        lay = sample_layout(seed, "v8")
        big = [g for g in _walking_groups(lay) if len(g) >= 3]
        if not big:
            continue
        for s in episode_samples(seed, labels="v8"):
            # the sample lists ids as the layout's; a group is one whole labelled group
            named = [g for g in s.groups if len(g) >= 3 and set(g) <= set(big[0])]
            if named:
                found = (s, named[0])
                break
        if found:
            break
    assert found is not None, "no v8 sample names a walking group of three or more"
    s, group = found
    answer = json.loads(s.answer)
    links = {i: answer[f"P{i}"]["with"] for i in group}
    assert all(v != "none" and int(v[1:]) in group for v in links.values())
    assert sample_kind(s, big_groups=True) == "big_group"
    assert sample_kind(s) != "big_group"  # v7's kinds are as before


def test_v9_trims_scene_texts_to_the_evaluations_budget_and_keeps_large_groups():
    from saatt_mj.hypotheses.llm.loader import load_tokenizer
    from saatt_mj.train import MAX_SCENE_TOKENS, MAX_UNIT_SCENE_TOKENS

    rules = label_rules("v9")
    assert rules.budget_tokens == MAX_SCENE_TOKENS and rules.scenes == "v9"
    assert label_rules("v8").budget_tokens is None
    tok = load_tokenizer(None)
    big_walking = over_budget = 0
    for seed in SEEDS[:40]:
        lay = sample_layout(seed, "v9")
        walking = {tuple(sorted(g)) for g in _walking_groups(lay) if len(g) >= 4}
        if not walking:
            continue
        for s in episode_samples(seed, labels="v9"):
            n = len(tok.encode(s.user))
            big_walking += any(tuple(sorted(g)) in walking for g in s.groups)
            if n > MAX_SCENE_TOKENS:
                # only a unit the budget cannot split stays longer: one group, listed whole
                over_budget += 1
                assert n <= MAX_UNIT_SCENE_TOKENS
                assert len(s.groups) == 1 and set(s.groups[0]) == set(s.listed)
        if big_walking >= 3 and over_budget:
            break
    assert big_walking >= 3 and over_budget >= 1

"""The trained prompt keeps to the longest scene its adapter was trained on (issue 12):
a crowd is described by fewer, nearer people instead of a text the model never read."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from saatt_mj.errors import ModelError
from saatt_mj.hypotheses.base import Scene
from saatt_mj.hypotheses.cues import scene_cues
from saatt_mj.hypotheses.llm import loader
from saatt_mj.hypotheses.llm.prompt import SceneBudget, build_trained_prompt, trained_scene_text
from saatt_mj.types import Observation, PedestrianState, WheelchairState


def _words(text: str) -> int:
    return len(text.split())


def _room(walkers: int, pair: bool = True) -> Scene:
    """Walkers crossing ahead of W in all directions, and a pair standing face to face
    4 m ahead; 2 s of history."""
    rng = np.random.default_rng(walkers)
    pos = rng.uniform(1.0, 9.0, size=(walkers, 2))
    heading = rng.uniform(-math.pi, math.pi, size=walkers)
    speed = rng.uniform(0.6, 1.3, size=walkers)
    hist = []
    for step in range(21):
        t = (step - 20) * 0.1
        peds = [
            PedestrianState(
                i,
                float(pos[i, 0] + speed[i] * math.cos(heading[i]) * t),
                float(pos[i, 1] + speed[i] * math.sin(heading[i]) * t),
                float(speed[i] * math.cos(heading[i])),
                float(speed[i] * math.sin(heading[i])),
                yaw=float(heading[i]),
            )
            for i in range(walkers)
        ]
        if pair:
            peds += [
                PedestrianState(walkers, 4.4, 5.0, 0.0, 0.0, yaw=0.0),
                PedestrianState(walkers + 1, 5.6, 5.0, 0.0, 0.0, yaw=math.pi),
            ]
        wc = WheelchairState(5.0, 1.0 + 0.1 * step, math.pi / 2, 1.0)
        hist.append(Observation(step, 2.0 + t, wc, tuple(peds), (5.0, 9.0), 10.0, 10.0))
    return Scene(hist[-1], tuple(hist), memory=tuple(hist))


def test_a_crowd_is_described_within_the_budget_by_its_nearest_people_groups_whole():
    scene = _room(10)
    full_text, _, full, _ = trained_scene_text(scene)
    pair = {10, 11}  # face to face, 1.2 m apart: a group's cluster
    assert len(full) == 6 and pair <= set(full)
    budget = SceneBudget(int(_words(full_text) * 0.7), _words)
    text, _, listed, _ = trained_scene_text(scene, budget=budget)
    assert _words(text) <= budget.max_tokens < _words(full_text)
    assert 1 <= len(listed) < len(full) and set(listed) <= set(full)
    assert f"{12 - len(listed)} more, " in text  # the others are counted
    assert pair <= set(listed)  # a group's members stay, described together
    # the singles left out are the farthest of those the full text described
    dist = {i: p.dist_w_m for i, p in scene_cues(scene).peds.items()}
    kept = [i for i in listed if i not in pair]
    dropped = [i for i in full if i not in listed]
    assert kept and max(dist[i] for i in kept) <= min(dist[i] for i in dropped)


def test_a_scene_that_fits_is_unchanged_and_a_tiny_budget_keeps_one_unit():
    scene = _room(2, pair=False)
    plain = build_trained_prompt(scene)
    assert build_trained_prompt(scene, SceneBudget(10_000, _words)) == plain
    lone = build_trained_prompt(_room(6, pair=False), SceneBudget(1, _words))
    dist = {i: p.dist_w_m for i, p in scene_cues(_room(6, pair=False)).peds.items()}
    assert lone.listed == (min(dist, key=dist.get),)  # the nearest person
    tiny = build_trained_prompt(_room(10), SceneBudget(1, _words))
    assert tiny.listed == (10, 11)  # the group outlasts the singles, whole
    # the answer's schema follows the described people: partners and rationale clauses
    assert dict(tiny.partners) == {10: (11,), 11: (10,)}
    named = {int(m) for c in tiny.clauses or () for m in re.findall(r"P(\d+)", c.text)}
    assert named <= set(tiny.listed)


def _adapter(tmp_path, manifest: object) -> str:
    tmp_path.mkdir(exist_ok=True)
    (tmp_path / loader.ADAPTER_CONFIG).write_text("{}")
    (tmp_path / loader.ADAPTER_WEIGHTS).write_bytes(b"x" * 10)
    if manifest is not None:
        (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    return str(tmp_path)


@pytest.mark.parametrize("value", [0, -5, "240", 2.5, True, [240]])
def test_a_bad_max_scene_tokens_in_the_manifest_is_refused(tmp_path, value):
    from saatt_mj.hypotheses.llm import LLMSource

    path = _adapter(tmp_path, {"max_scene_tokens": value})
    with pytest.raises(ModelError, match="max_scene_tokens"):
        LLMSource(llm_path=path)


def test_the_source_takes_the_budget_from_the_adapters_manifest(tmp_path):
    from saatt_mj.hypotheses.llm import LLMSource

    def budget(name: str, manifest: object) -> int | None:
        return LLMSource(llm_path=_adapter(tmp_path / name, manifest)).max_scene_tokens

    assert budget("a", {"max_scene_tokens": 90}) == 90
    assert budget("b", {}) is None
    assert budget("c", None) is None
    committed = json.loads((loader.trained_adapter_dir() / "manifest.json").read_text())
    assert LLMSource(llm_path="trained").max_scene_tokens == committed["max_scene_tokens"]


def test_the_source_keeps_a_crowds_prompt_within_the_budget(tiny_backend):
    from saatt_mj.hypotheses.llm import LLMSource

    src = LLMSource(backend=tiny_backend, trained_prompt=True, max_rationale_tokens=4)
    scene = _room(10)
    full = src.generate(scene, 2, 0.7, np.random.default_rng(0), use_cache=False).record
    count = len(tiny_backend.tokenizer.encode(full["prompt"]))
    src.max_scene_tokens = count - 40
    cut = src.generate(scene, 2, 0.7, np.random.default_rng(0), use_cache=False).record
    assert len(tiny_backend.tokenizer.encode(cut["prompt"])) <= count - 40
    assert len(cut["answered"]) < len(full["answered"])
    assert cut["max_scene_tokens"] == count - 40 and "max_scene_tokens" not in full


def test_trimming_keeps_a_person_who_reacted_to_w_before_nearer_ones_who_did_not():
    from types import SimpleNamespace

    from saatt_mj.hypotheses.cues import PairCue, SceneCues
    from saatt_mj.hypotheses.llm.prompt import _trimmed

    dist = {0: 1.0, 1: 1.5, 2: 2.0, 3: 2.5, 4: 3.0, 5: 3.2, 6: 3.5}
    # 2 sped up 6 s ago; 6 gave way 1 s ago (new: SAATT's trigger called for it)
    reaction = {2: ("sped up", 6.0), 6: ("gave way", 1.0)}
    peds = {
        i: SimpleNamespace(
            id=i,
            dist_w_m=d,
            reaction=reaction.get(i, ("", math.inf))[0],
            reaction_age_s=reaction.get(i, ("", math.inf))[1],
        )
        for i, d in dist.items()
    }
    cues = SceneCues(peds=peds, pairs=(PairCue(4, 5, 1.2, "face to face"),), clusters=((4, 5),))
    listed = [0, 1, 2, 3, 4, 5, 6]
    order = []
    while (fewer := _trimmed(cues, listed)) != []:
        order.append(sorted(set(listed) - set(fewer)))
        listed = fewer
    # uncued singles farthest first, then the one whose reaction is older, then the one
    # whose reaction is new; the group's pair last, whole
    assert order == [[3], [1], [0], [2], [6]]
    assert listed == [4, 5]

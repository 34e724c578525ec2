"""The training-scene generator, its labels and rationales, the trained prompt, the
tokenisation of targets, and the adapter's loading rules (issue 12.1-12.3)."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from saatt_mj.errors import ModelError
from saatt_mj.hypotheses.base import Scene
from saatt_mj.hypotheses.cues import (
    MEMORY_S,
    MOTION_PHRASES,
    REACTION_PHRASES,
    RELATION_PHRASES,
    scene_cues,
)
from saatt_mj.hypotheses.llm import loader, model_key
from saatt_mj.hypotheses.llm.prompt import (
    MAX_LISTED_WITH_NEIGHBOURS,
    build_prompt,
    build_trained_prompt,
)
from saatt_mj.hypotheses.llm.schema import parse_answer
from saatt_mj.training import (
    DEFAULT_LABELS,
    GENERATOR_VERSIONS,
    HELDOUT_SEED_BASE,
    TRAIN_SEED_BASE,
)
from saatt_mj.training.dataset import episode_samples, episode_scenes, generate
from saatt_mj.training.labels import contradicts_cue, intent_label, label_rules
from saatt_mj.training.scenes import MAX_PEDESTRIANS, rotate_layout, sample_layout
from saatt_mj.types import Observation, PedestrianState, WheelchairState

SEEDS = range(TRAIN_SEED_BASE, TRAIN_SEED_BASE + 40)


def test_layouts_are_seeded_and_inside_their_room():
    kinds_seen = set()
    for seed in SEEDS:
        a, b = sample_layout(seed), sample_layout(seed)
        assert a == b
        assert len(a.pedestrians) <= MAX_PEDESTRIANS
        ids = [p.id for p in a.pedestrians]
        assert ids == list(range(len(ids)))
        for p in a.pedestrians:
            for x, y in p.waypoints:
                assert -1e-6 <= x <= a.room_width_m + 1e-6
                assert -1e-6 <= y <= a.room_height_m + 1e-6
        for g in a.groups:
            assert len(g) >= 2 and set(g) <= set(ids)
            kinds_seen.add("walking" if a.pedestrians[g[0]].speed_mps > 0 else "still")
        for p in a.pedestrians:
            kinds_seen.add(p.behaviour)
    assert {"yield", "rush", "constant_velocity", "walking", "still"} <= kinds_seen
    assert sample_layout(SEEDS[0]) != sample_layout(SEEDS[1])


def test_quarter_turns_keep_the_layout_in_the_room():
    lay = sample_layout(SEEDS[3])
    for k in range(4):
        r = rotate_layout(lay, k)
        x, y, _ = r.start
        assert 0 <= x <= r.room_width_m and 0 <= y <= r.room_height_m
        d0 = math.dist(lay.start[:2], lay.goal)
        assert math.isclose(math.dist(r.start[:2], r.goal), d0, rel_tol=1e-9)
    back = rotate_layout(rotate_layout(lay, 2), 2)
    assert back.start[:2] == pytest.approx(lay.start[:2])
    assert back.goal == pytest.approx(lay.goal)


def test_intent_label_reveals_a_reaction_nearby_in_time_or_seen_in_the_scene():
    reacting = [False] * 200
    reacting[50:60] = [True] * 10
    assert intent_label("constant_velocity", reacting, 55, 0.1, "gave way") == ("constant_velocity")
    assert intent_label("yield", reacting, 55, 0.1) == "yield"
    assert intent_label("yield", reacting, 50, 0.1) == "yield"  # from its start
    assert intent_label("yield", reacting, 65, 0.1) == "yield"  # 0.5 s after its end
    # before the reaction starts, a reactive walker looks like any other
    assert intent_label("yield", reacting, 49, 0.1) == "constant_velocity"
    assert intent_label("yield", reacting, 35, 0.1) == "constant_velocity"
    assert intent_label("rush", reacting, 20, 0.1) == "constant_velocity"
    # after the reaction: known only while the scene shows it (its reaction cue)
    assert intent_label("rush", reacting, 80, 0.1) == "constant_velocity"
    assert intent_label("rush", reacting, 80, 0.1, "sped up") == "rush"
    assert intent_label("rush", reacting, 80, 0.1, "gave way") == "constant_velocity"
    assert intent_label("yield", reacting, 120, 0.1, "gave way") == "yield"
    assert intent_label("yield", reacting, 220, 0.1, "gave way") == "yield"  # 16 s after
    # rules v7: the label follows the cue wherever it is shown, whenever the cue saw it;
    # rules v6 (the committed adapter's): only within MEMORY_S (20 s) of the reaction
    reacting += [False] * 100
    assert intent_label("yield", reacting, 270, 0.1, "gave way") == "yield"
    assert intent_label("yield", reacting, 270, 0.1) == "constant_velocity"
    v6 = label_rules("v6").cue_memory_s
    assert v6 == MEMORY_S and label_rules("v7").cue_memory_s is None
    assert intent_label("yield", reacting, 220, 0.1, "gave way", v6) == "yield"
    assert intent_label("yield", reacting, 270, 0.1, "gave way", v6) == "constant_velocity"


def test_label_rules_are_named_and_an_unknown_name_is_refused():
    committed = json.loads((loader.trained_adapter_dir() / "manifest.json").read_text())
    assert label_rules().name == DEFAULT_LABELS == committed["label_rules"] == "v7"
    assert label_rules("v7").generator_version == GENERATOR_VERSIONS["v7"]
    with pytest.raises(ValueError, match="v6"):
        label_rules("v5")
    with pytest.raises(ValueError, match="unknown label rules"):
        list(generate(range(TRAIN_SEED_BASE, TRAIN_SEED_BASE + 2), workers=2, labels="v10"))


def test_a_label_that_contradicts_the_reaction_cue_shown_is_found():
    assert contradicts_cue("constant_velocity", "gave way")  # a walker whose way ends by W
    assert contradicts_cue("rush", "gave way") and contradicts_cue("yield", "sped up")
    assert not contradicts_cue("yield", "gave way") and not contradicts_cue("rush", "sped up")
    assert not contradicts_cue("constant_velocity", "")


def test_training_samples_leave_out_labels_that_contradict_a_cue_shown():
    # these training episodes hold people whose labels contradict a cue shown (found with
    # the chair driving as of stop 40, the only two among the first 200; a change to how
    # SAATT drives moves such moments)
    seeds = [TRAIN_SEED_BASE + i for i in (94, 136)]
    every = [
        p for seed in seeds for p in episode_scenes(seed, keep_contradicting=True, labels="v7")
    ]
    left_out = [(scene, s) for scene, s in every if s.cue_contradictions]
    assert len({s.seed for _, s in left_out}) >= 2
    for scene, s in left_out:  # each names a listed person whose label is not its cue's
        reactions = {i: scene_cues(scene).peds[i].reaction for i in s.cue_contradictions}
        for i, cue in reactions.items():
            assert i in s.listed and cue in REACTION_PHRASES
            assert s.intents[i] != {"gave way": "yield", "sped up": "rush"}[cue]
    kept = [s for seed in seeds for s in episode_samples(seed, labels="v7")]
    assert kept and all(not s.cue_contradictions for s in kept)
    assert len(kept) == len(every) - len(left_out)
    # rules v6 keep every sample, on the same scenes: only labels differ
    v6 = [s for seed in seeds for s in episode_samples(seed, labels="v6")]
    assert len(v6) == len(every) and any(s.cue_contradictions for s in v6)
    assert [(s.seed, s.step, s.user) for s in v6] == [(s.seed, s.step, s.user) for _, s in every]


@pytest.fixture(scope="module")
def samples():
    out = []
    for seed in SEEDS:
        out.extend(episode_samples(seed))
    return out


def test_targets_parse_and_agree_with_their_labels(samples):
    assert len(samples) > 100
    for s in samples:
        h = parse_answer(s.answer, s.listed)
        assert dict(h.intents) == s.intents
        assert [list(g) for g in h.groups] == s.groups
        assert len(s.listed) <= MAX_LISTED_WITH_NEIGHBOURS
        assert set(s.listed) <= set(s.behaviours)


def test_rationales_are_sentences_naming_only_listed_pedestrians(samples):
    phrases = set(MOTION_PHRASES.values()) | set(RELATION_PHRASES.values())
    phrases |= {"heads for W's path"} | set(REACTION_PHRASES.values())
    for s in samples:
        r = json.loads(s.answer)["rationale"]
        assert r.endswith(".") and r[0].isupper()
        assert len(r.split()) <= 16
        named = {int(m) for m in re.findall(r"P(\d+)", r)}
        assert named <= set(s.listed), (r, s.listed)
        assert any(p in r for p in phrases) or r == "No one is near W.", r


def test_rationale_motion_phrases_match_the_cues():
    checked = 0
    for seed in list(SEEDS)[:15]:
        for scene, s in episode_scenes(seed):
            cues = scene_cues(scene)
            r = json.loads(s.answer)["rationale"]
            for m in re.finditer(r"P(\d+) (stands still|stops|slows down|speeds up)", r):
                motion = {v: k for k, v in MOTION_PHRASES.items()}[m.group(2)]
                assert cues.peds[int(m.group(1))].motion == motion
                checked += 1
            for m in re.finditer(r"P(\d+) and P(\d+) (stand face to face|stand back to back)", r):
                rel = {v: k for k, v in RELATION_PHRASES.items()}[m.group(3)]
                assert cues.pair(int(m.group(1)), int(m.group(2))).relation == rel
                checked += 1
            for m in re.finditer(r"P(\d+) (gave way to W|sped up ahead of W)", r):
                reaction = {v: k for k, v in REACTION_PHRASES.items()}[m.group(2)]
                assert cues.peds[int(m.group(1))].reaction == reaction
                checked += 1
    assert checked > 5


def test_training_and_heldout_seeds_are_far_from_evaluation_seeds():
    assert TRAIN_SEED_BASE >= 10**6 and HELDOUT_SEED_BASE >= TRAIN_SEED_BASE + 10**5


def _crowd_scene(n: int) -> Scene:
    rng = np.random.default_rng(n)
    pos = rng.uniform(1.0, 9.0, size=(n, 2))
    hist = []
    for step in range(21):
        peds = tuple(
            PedestrianState(i, float(pos[i, 0]), float(pos[i, 1]), 0.0, 0.0, yaw=float(i))
            for i in range(n)
        )
        wc = WheelchairState(5.0, 1.0 + 0.05 * step, math.pi / 2, 1.0)
        hist.append(Observation(step, step * 0.1, wc, peds, (5.0, 9.0), 10.0, 10.0))
    return Scene(hist[-1], tuple(hist))


def test_trained_prompt_grows_with_the_people_that_matter_not_with_all_pairs():
    lengths = {}
    for n in (2, 6, 12):
        scene = _crowd_scene(n)
        p = build_trained_prompt(scene)
        assert len(p.listed) <= MAX_LISTED_WITH_NEIGHBOURS
        assert p.few_shot == ()
        base = build_prompt(scene)
        assert len(p.user) < len(base.user)
        lengths[n] = len(p.user)
        # the nearest pedestrian is always described
        nearest = min(scene.obs.pedestrians, key=lambda q: math.dist((q.x, q.y), (5.0, 2.0)))
        assert nearest.id in p.listed
    assert lengths[12] < 2.5 * lengths[6]
    assert "more, " in build_trained_prompt(_crowd_scene(12)).user


def test_targets_tokenise_as_the_engine_feeds_them(tokenizer, samples):
    from saatt_mj.training.lora import encode_sample

    def lonely(x):
        return sum(not x.partners[i] for i in x.listed)

    for s in (
        next(x for x in samples if len(x.listed) >= 2 and lonely(x) == 0),
        next(x for x in samples if len(x.listed) >= 2 and lonely(x) > 0),
    ):
        enc = encode_sample(tokenizer, s.messages(), s.answer, s.listed, s.partners)
        text = tokenizer.decode(enc.ids)
        assert text.endswith(s.answer[: -len('"}')])
        free = [tokenizer.decode([t]) for t, m in zip(enc.ids, enc.loss_mask, strict=True) if m]
        rationale = json.loads(s.answer)["rationale"]
        assert "".join(free).endswith(rationale)
        # one free token per intent; per group link, one for "none" or "P", and one for
        # the digit when two or more partners remain; a link of someone without a
        # partner ("none") is forced
        links = json.loads(s.answer)
        expected = len(s.listed) + sum(
            (1 if s.partners[i] else 0)
            + (1 if len(s.partners[i]) >= 2 and links[f"P{i}"]["with"] != "none" else 0)
            for i in s.listed
        )
        assert len(free) - len(tokenizer.encode(rationale)) == expected


def test_adapter_names_and_errors(tmp_path):
    assert loader.is_base(None) and loader.is_base("base") and not loader.is_base("trained")
    assert loader.adapter_dir("trained") == loader.trained_adapter_dir()
    assert loader.adapter_dir(str(tmp_path)) is None
    (tmp_path / loader.ADAPTER_CONFIG).write_text("{}")
    assert loader.adapter_dir(str(tmp_path)) == tmp_path
    with pytest.raises(ModelError, match="adapter_model.safetensors"):
        loader.resolve_path(str(tmp_path))
    (tmp_path / loader.ADAPTER_WEIGHTS).write_bytes(b"x" * 10)
    key = model_key(str(tmp_path))
    assert key.startswith(f"lora:{tmp_path.name}:") and key.endswith(model_key(None))
    (tmp_path / loader.ADAPTER_WEIGHTS).write_bytes(b"y" * 10)
    assert model_key(str(tmp_path)) != key  # named by the weights' hash
    assert model_key("base") == model_key(None)


def test_target_rationales_pass_the_rationale_checker():
    """The composer and metrics/faithful.py share the cue vocabulary: the targets are
    faithful, except (known, about 1 % of targets) an accidental face-to-face pair that is
    not a true group, which the composer calls "not a group" and the checker, reading only
    the observation, takes for a group."""
    from saatt_mj.metrics.faithful import check_rationale

    n = 0
    for seed in list(SEEDS)[:20]:
        for scene, s in episode_scenes(seed):
            r = json.loads(s.answer)["rationale"]
            v = check_rationale(r, scene)
            n += 1
            if not v.faithful:
                assert "face to face, not a group" in r, (r, v.problems)
    assert n > 50


def _walker_scene(speeds, y=3.0, x=7.0):
    """A pedestrian walking toward -x at the given speeds (one per 0.1 s step), at
    (``x``, ``y``): by default 2 m in front of the wheelchair W (at (5, 3), driving +x),
    which it faces."""
    from saatt_mj.types import Observation, PedestrianState, WheelchairState

    obs = []
    for k, v in enumerate(speeds):
        ped = PedestrianState(0, x, y, -v, 0.0, 0.3, math.pi)
        wc = WheelchairState(5.0, 3.0, 0.0, 0.0)
        obs.append(Observation(k, k * 0.1, wc, (ped,), (9.0, 3.0), 10.0, 10.0))
    return Scene(obs=obs[-1], history=tuple(obs[-31:]), dt_s=0.1, memory=tuple(obs))


def test_reaction_cue_reads_giving_way_and_speeding_up_but_not_a_restart_or_a_dip():
    from saatt_mj.hypotheses.cues import reaction_cues

    steady = [0.8] * 20
    assert reaction_cues(_walker_scene(steady + [0.8] * 10)) == {}
    assert reaction_cues(_walker_scene(steady + [0.8 * 0.7**k for k in range(10)])) == {
        0: "gave way"
    }
    assert (
        reaction_cues(_walker_scene(steady + [0.8 * (1.6 - 0.6 * 0.7**k) for k in range(10)]))[0]
        == "sped up"
    )
    # walking on after a stop, or after a brief slow-down, is not speeding up
    restart = [0.0] * 20 + [0.8 * (1 - 0.7**k) for k in range(15)]
    assert reaction_cues(_walker_scene(restart)) == {}
    dip = steady + [0.55] * 10 + [0.8] * 10
    assert reaction_cues(_walker_scene(dip)) == {}
    # the first reaction counts: a yielder picking up again after giving way walks on
    stop = [0.8 * 0.7**k for k in range(10)] + [0.0] * 20
    resume = [0.35] * 20 + [0.35 * (1.8 - 0.8 * 0.7**k) for k in range(10)]
    assert reaction_cues(_walker_scene([0.35] * 20 + resume)) == {0: "sped up"}
    assert reaction_cues(_walker_scene(steady + stop + resume)) == {0: "gave way"}
    # stopping near W but off its course (2.5 m beside W's path) is no reaction
    assert reaction_cues(_walker_scene(steady + stop, y=5.5)) == {}
    # how long ago the first reaction showed: 3 s of walking on after it add 3 s
    from saatt_mj.hypotheses.cues import scene_cues, timed_reactions

    kind, age = timed_reactions(_walker_scene(steady + stop))[0]
    kind_later, age_later = timed_reactions(_walker_scene(steady + stop + resume))[0]
    assert kind == kind_later == "gave way" and 0.0 <= age < 3.0
    assert age_later == pytest.approx(age + 3.0)
    assert scene_cues(_walker_scene(steady + stop)).peds[0].reaction_age_s == age
    assert scene_cues(_walker_scene(steady)).peds[0].reaction_age_s == math.inf
    # a person W touches is pushed, not reacting: no cue while it touched W (0.75 m
    # between centres: 0.05 m from the footprints) in the two lags before the change
    from saatt_mj.hypotheses.cues import W_RADIUS_M
    from saatt_mj.params import EnvironmentParams

    assert W_RADIUS_M == EnvironmentParams().r_wc_m
    shove = steady + [0.8 * (1.6 - 0.6 * 0.7**k) for k in range(10)]
    assert reaction_cues(_walker_scene(shove, x=5.75)) == {}
    assert reaction_cues(_walker_scene(steady + stop, x=5.75)) == {}
    assert reaction_cues(_walker_scene(shove, x=5.85))[0] == "sped up"  # 0.15 m: not touching


def test_a_speed_up_in_the_first_second_seen_is_read_as_sped_up():
    """An encounter that starts at once (the crossers of C meet W within 2 s): with no
    frames before the first lag, the oldest frame stands for "walking steadily before"."""
    from saatt_mj.hypotheses.cues import reaction_cues

    rush = [0.7] + [0.7 * (1.6 - 0.6 * 0.7**k) for k in range(15)]
    assert reaction_cues(_walker_scene(rush)) == {0: "sped up"}
    assert reaction_cues(_walker_scene([0.8 * 0.7**k for k in range(15)])) == {0: "gave way"}
    # starting from a standstill is still no reaction
    assert reaction_cues(_walker_scene([0.0] + [0.8 * (1 - 0.7**k) for k in range(15)])) == {}


def test_a_rusher_is_near_w_once_it_has_sped_up_not_a_second_before():
    """A rusher reacts when W is 3.7 m off (3 m clearance) and closes about 1.5 m in the
    lag: "near" (REACT_NEAR_M) is judged after the change, when it is within 4 m."""
    from saatt_mj.hypotheses.cues import REACT_NEAR_M, reaction_cues
    from saatt_mj.types import Observation, PedestrianState, WheelchairState

    speeds = [0.76] * 20 + [0.76 * (1.6 - 0.6 * 0.7**k) for k in range(10)]
    x, obs = 11.7, []
    for k, v in enumerate(speeds):
        x -= v * 0.1
        wx = 5.0 + 0.05 * k  # W drives toward the person, slowly
        ped = PedestrianState(0, x, 3.0, -v, 0.0, 0.3, math.pi)
        obs.append(
            Observation(k, k * 0.1, WheelchairState(wx, 3.0, 0.0, 0.5), (ped,), (12.0, 3.0), 14, 8)
        )
    then, now = obs[-11], obs[-1]
    assert then.pedestrians[0].x - then.wheelchair.x > REACT_NEAR_M  # far 1 s before
    assert now.pedestrians[0].x - now.wheelchair.x < REACT_NEAR_M
    scene = Scene(obs=now, history=tuple(obs[-31:]), dt_s=0.1, memory=tuple(obs))
    assert reaction_cues(scene) == {0: "sped up"}


def test_a_person_w_touched_is_read_by_its_gait_before_the_touch():
    """In MuJoCo the chair shoves a person it touches (and the body drifts back to its
    path after): its speed then is W's doing. For TOUCH_HOLD_S after the touch the cues
    give the motion and speed from just before it."""
    from saatt_mj.hypotheses.cues import TOUCH_HOLD_S, scene_cues
    from saatt_mj.types import Observation, PedestrianState, WheelchairState

    def scene(speeds, touching):
        obs = []
        for k, (v, t) in enumerate(zip(speeds, touching, strict=True)):
            x = 5.7 if t else 7.0  # 0.7 m from W's centre: touching its footprint
            ped = PedestrianState(0, x, 3.0, -v, 0.0, 0.3, math.pi)
            wc = WheelchairState(5.0, 3.0, 0.0, 0.0)
            obs.append(Observation(k, k * 0.1, wc, (ped,), (9.0, 3.0), 10.0, 10.0))
        return Scene(obs=obs[-1], history=tuple(obs[-31:]), dt_s=0.1, memory=tuple(obs))

    steady, shoved = [0.6] * 30, [0.6 + 0.05 * k for k in range(1, 11)]
    during = scene_cues(scene(steady + shoved, [False] * 30 + [True] * 10)).peds[0]
    assert (during.motion, during.touched) == ("walking steady", True)
    assert during.speed_mps == pytest.approx(0.6)
    drifting = [1.1] * 15
    after = scene_cues(scene(steady + shoved + drifting, [False] * 30 + [True] * 10 + [False] * 15))
    assert (after.peds[0].motion, after.peds[0].speed_mps) == ("walking steady", 0.6)
    # past TOUCH_HOLD_S the person is read as it walks now
    later = int(TOUCH_HOLD_S / 0.1) + 1
    past = scene_cues(
        scene(steady + shoved + [1.1] * later, [False] * 30 + [True] * 10 + [False] * later)
    ).peds[0]
    assert (past.touched, past.speed_mps) == (False, pytest.approx(1.1))
    # the same shove without a touch is a speed-up
    free = scene_cues(scene(steady + shoved, [False] * 40)).peds[0]
    assert (free.motion, free.touched) == ("speeding up", False)
    # a person that had stopped (a yielder W drove into) is read as it is now: there is no
    # walk for the push to hide, and "stopping" held for seconds would be a false sight
    stopped = [0.0] * 30 + [0.05 * k for k in range(1, 11)]
    pushed = scene_cues(scene(stopped, [False] * 30 + [True] * 10)).peds[0]
    assert (pushed.touched, pushed.speed_mps) == (False, pytest.approx(0.5))


def _two_people_scene(walk_first: bool):
    """P0 at (3, 5) and P1 at (5, 5), standing face to face for the last 3 s; with
    ``walk_first``, they walked toward each other (1 m/s) for the 5 s before that."""
    obs = []
    for k in range(80):
        t = k * 0.1
        moving = walk_first and k < 50
        v = 1.0 if moving else 0.0
        dx = (50 - k) * 0.1 if moving else 0.0
        p0 = PedestrianState(0, 3.0 - dx, 5.0, v, 0.0, 0.3, 0.0)
        p1 = PedestrianState(1, 5.0 + dx, 5.0, -v, 0.0, 0.3, math.pi)
        wc = WheelchairState(4.0, 1.0, math.pi / 2, 0.5)
        obs.append(Observation(k, t, wc, (p0, p1), (4.0, 9.0), 10.0, 10.0))
    return Scene(obs=obs[-1], history=tuple(obs[-31:]), dt_s=0.1, memory=tuple(obs))


def test_face_to_face_needs_people_who_stood_throughout_the_memory():
    settled = scene_cues(_two_people_scene(walk_first=False))
    assert settled.pair(0, 1).relation == "face to face"
    assert settled.clusters == ((0, 1),)
    # two walkers who stopped facing each other (to let W pass, say) are not a circle
    stopped = scene_cues(_two_people_scene(walk_first=True))
    assert stopped.peds[0].motion == "still" and not stopped.peds[0].settled
    assert stopped.pair(0, 1).relation == ""
    assert stopped.clusters == ()


def _pair_that_walked_together(abreast: bool):
    """P0 and P1 walked north together at 1 m/s for 5 s (abreast 0.8 m apart, or one
    2 m behind the other), then stopped and turned to face each other for 3 s."""
    obs = []
    for k in range(80):
        moving = k < 50
        v = 1.0 if moving else 0.0
        y = 1.0 + 0.1 * min(k, 50)
        behind = 0.0 if abreast else 2.0
        if moving:
            p0 = PedestrianState(0, 4.6, y, 0.0, v, 0.3, math.pi / 2)
            p1 = PedestrianState(1, 5.4, y - behind, 0.0, v, 0.3, math.pi / 2)
        else:
            yaw0 = math.atan2(-behind, 0.8)
            p0 = PedestrianState(0, 4.6, y, 0.0, 0.0, 0.3, yaw0)
            p1 = PedestrianState(1, 5.4, y - behind, 0.0, 0.0, 0.3, yaw0 + math.pi)
        wc = WheelchairState(2.0, 1.0, math.pi / 2, 0.5)
        obs.append(Observation(k, k * 0.1, wc, (p0, p1), (2.0, 9.0), 10.0, 10.0))
    return Scene(obs=obs[-1], history=tuple(obs[-31:]), dt_s=0.1, memory=tuple(obs))


def test_a_pair_that_walked_together_and_stopped_face_to_face_is_a_group():
    """v6.3: a walking group that arrives and turns to talk shows a group at once; two
    people who only shared a heading, one behind the other, do not."""
    from saatt_mj.hypotheses.cues import walked_together

    arrived = _pair_that_walked_together(abreast=True)
    cues = scene_cues(arrived)
    assert not cues.peds[0].settled and walked_together(arrived, 0, 1)
    assert cues.pair(0, 1).relation == "face to face"
    assert cues.clusters == ((0, 1),)
    apart = _pair_that_walked_together(abreast=False)
    assert not walked_together(apart, 0, 1)
    assert scene_cues(apart).pair(0, 1).relation == ""
    # walking toward each other is not walking together (the test above)
    assert not walked_together(_two_people_scene(walk_first=True), 0, 1)


def test_partners_are_the_listed_pairs_that_show_a_groups_relation():
    from saatt_mj.hypotheses.cues import PairCue, SceneCues
    from saatt_mj.hypotheses.llm.prompt import listed_partners

    pairs = (
        PairCue(0, 1, 2.0, "face to face"),
        PairCue(0, 2, 2.0, "back to back"),
        PairCue(1, 3, 1.0, "walking together"),
        PairCue(2, 3, 2.0, "walking toward each other"),
        PairCue(2, 4, 1.0, "side by side"),
        PairCue(3, 4, 3.0, ""),
    )
    cues = SceneCues(peds={}, pairs=pairs)
    assert listed_partners(cues, [0, 1, 2, 3, 4]) == {
        0: (1,),
        1: (0, 3),
        2: (),
        3: (1,),
        4: (),
    }
    assert listed_partners(cues, [0, 2, 3]) == {0: (), 2: (), 3: ()}


def test_the_prompt_describes_group_looking_partners_before_other_neighbours():
    from types import SimpleNamespace

    from saatt_mj.hypotheses.cues import PairCue, SceneCues
    from saatt_mj.hypotheses.llm.prompt import MAX_LISTED, listed_pedestrians

    # ids 0-3 are the nearest four; 5 stands face to face with 0, 3 m apart (a conversing
    # pair); 6 and 7 walk toward 1 and 3, closer pairs that do not look like groups
    dist = {0: 2.8, 1: 2.2, 2: 1.0, 3: 2.1, 5: 5.4, 6: 3.3, 7: 3.2}
    peds = {
        i: SimpleNamespace(id=i, dist_w_m=d, reaction="", ahead_of_w=True) for i, d in dist.items()
    }
    pairs = (
        PairCue(1, 6, 1.2, "walking toward each other"),
        PairCue(3, 7, 1.2, "walking toward each other"),
        PairCue(0, 5, 3.0, "face to face"),
        PairCue(2, 6, 3.2, "walking toward each other"),
    )
    assert MAX_LISTED == 4
    listed = listed_pedestrians(None, SceneCues(peds=peds, pairs=pairs, clusters=((0, 5),)))
    # the pair 0-5 as one unit; 2, 3, 1 and 7 the four nearest others (6 has no place left)
    assert listed == [0, 1, 2, 3, 5, 7]


def test_the_prompt_describes_a_group_whole_even_beyond_the_four_nearest():
    from types import SimpleNamespace

    from saatt_mj.hypotheses.cues import PairCue, SceneCues
    from saatt_mj.hypotheses.llm.prompt import MAX_LISTED_WITH_NEIGHBOURS, listed_pedestrians

    # a crowd: walkers 0-4 nearer than the conversing pair 8-9 that stands ahead of W
    dist = {0: 1.0, 1: 1.2, 2: 1.4, 3: 1.6, 4: 1.8, 8: 3.0, 9: 3.4}
    peds = {
        i: SimpleNamespace(id=i, dist_w_m=d, reaction="", ahead_of_w=True) for i, d in dist.items()
    }
    pairs = (PairCue(8, 9, 3.0, "face to face"), PairCue(3, 4, 1.0, "walking toward each other"))
    cues = SceneCues(peds=peds, pairs=pairs, clusters=((8, 9),))
    assert listed_pedestrians(None, cues) == [0, 1, 2, 3, 8, 9]
    # a trio beyond four walkers does not fit the six places: it is not described by halves
    dist3 = {**dist, 7: 3.2}
    peds3 = {
        i: SimpleNamespace(id=i, dist_w_m=d, reaction="", ahead_of_w=True) for i, d in dist3.items()
    }
    trio = SceneCues(peds=peds3, pairs=pairs, clusters=((7, 8, 9),))
    assert listed_pedestrians(None, trio) == [0, 1, 2, 3, 4]
    # a linked chain longer than the prompt holds is read as single walkers, nearest first
    chain = tuple(range(MAX_LISTED_WITH_NEIGHBOURS + 1))
    pedsc = {
        i: SimpleNamespace(id=i, dist_w_m=1.0 + i, reaction="", ahead_of_w=True) for i in chain
    }
    long = SceneCues(peds=pedsc, pairs=(), clusters=(chain,))
    assert listed_pedestrians(None, long) == [0, 1, 2, 3]


def test_the_prompt_describes_a_person_whose_reaction_shows_ahead_of_w_before_nearer_ones():
    from types import SimpleNamespace

    from saatt_mj.hypotheses.cues import PairCue, SceneCues
    from saatt_mj.hypotheses.llm.prompt import listed_pedestrians

    # walkers 0-4 nearer than 6, who gave way to W ahead of it, and 7, who sped up and is
    # behind W now; the conversing pair 8-9 stands farther still
    dist = {0: 1.0, 1: 1.2, 2: 1.4, 3: 1.6, 4: 1.8, 6: 2.6, 7: 2.0, 8: 3.0, 9: 3.4}
    react = {6: "gave way", 7: "sped up"}
    peds = {
        i: SimpleNamespace(
            id=i, dist_w_m=d, reaction=react.get(i, ""), reaction_age_s=5.0, ahead_of_w=i != 7
        )
        for i, d in dist.items()
    }
    cues = SceneCues(peds=peds, pairs=(PairCue(8, 9, 3.0, "face to face"),), clusters=((8, 9),))
    # 6 takes the place of the fourth nearest walker; the pair keeps its two places; 7's
    # reaction is over (W has passed it), so it is a single like any other
    assert listed_pedestrians(None, cues) == [0, 1, 2, 6, 8, 9]
    # the training scenes' choice (prompt v5): the nearest four
    assert listed_pedestrians(None, cues, reactions_first=False) == [0, 1, 2, 3, 8, 9]
    # a reaction seen just now counts wherever the person is (SAATT called for it)
    peds[7].reaction_age_s = 1.0
    assert listed_pedestrians(None, cues) == [0, 1, 6, 7, 8, 9]
    # with more reactions ahead than places, the nearest of them
    many = {i: SimpleNamespace(**{**vars(p), "reaction": "gave way"}) for i, p in peds.items()}
    many_cues = SceneCues(peds=many, pairs=cues.pairs, clusters=cues.clusters)
    assert listed_pedestrians(None, many_cues) == [0, 1, 2, 3, 8, 9]


def test_with_may_name_only_a_partner_of_a_listed_pair():
    from saatt_mj.hypotheses.llm.schema import answer_schema
    from saatt_mj.training.labels import group_links
    from saatt_mj.training.lora import _segments

    partners = {0: (1,), 1: (0, 2), 2: (1,), 3: ()}
    schema = answer_schema([0, 1, 2, 3], None, partners)
    withs = {
        k: v["properties"]["with"]["enum"] for k, v in schema["properties"].items() if k[0] == "P"
    }
    assert withs == {
        "P0": ["none", "P1"],
        "P1": ["none", "P0", "P2"],
        "P2": ["none", "P1"],
        "P3": ["none"],
    }
    assert answer_schema([0, 1, 2, 3])["properties"]["P3"]["properties"]["with"]["enum"] == [
        "none",
        "P0",
        "P1",
        "P2",
    ]
    # a true group {0, 1, 2} seen as the listed pairs 0-1 and 1-2 (0-2 is not listed)
    layout = sample_layout(TRAIN_SEED_BASE)
    layout = type(layout)(**{**layout.__dict__, "groups": ((0, 1, 2), (3, 4))})
    links, groups = group_links(layout, [0, 1, 2, 3], partners)
    assert links == {0: "P1", 1: "P0", 2: "P1", 3: "none"}  # P3's mate P4 is not listed
    assert groups == [[0, 1, 2]]
    answer = answer_text_for(links)
    withs_fed = [
        (text, opts)
        for text, free, opts in _segments(answer, [0, 1, 2, 3], partners)
        if free and "none" in opts
    ]
    assert withs_fed == [
        ("P1", ["none", "P1"]),
        ("P0", ["none", "P0", "P2"]),
        ("P1", ["none", "P1"]),
        ("none", ["none"]),
    ]


def answer_text_for(links):
    from saatt_mj.training.labels import answer_text

    cues = {i: ("still", None) for i in links}
    return answer_text(sorted(links), cues, dict.fromkeys(links, "constant_velocity"), links, "x.")


@pytest.mark.slow
def test_train_command_end_to_end_writes_a_loadable_adapter(tmp_path, monkeypatch, capsys):
    """``python -m saatt_mj.train`` on one episode and one step: the adapter, curve and
    manifest (naming its dtype and the prompt version) are written, the LLM source
    loads the adapter and answers a scene with it, and ``--resume`` reuses the samples."""
    import json

    import numpy as np

    from saatt_mj import train
    from saatt_mj.hypotheses.llm import LLMSource
    from saatt_mj.hypotheses.llm.prompt import TRAINED_PROMPT_VERSION

    out = tmp_path / "adapter"
    args = ["--out", str(out), "--train-episodes", "1", "--heldout-episodes", "1"]
    args += ["--samples", "4", "--steps", "1", "--batch-size", "2", "--dtype", "float32"]
    assert train.main(args + ["--labels", "v7"]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["train_dtype"] == "float32"
    assert manifest["label_rules"] == "v7"
    assert manifest["generator_version"] == GENERATOR_VERSIONS["v7"]
    assert manifest["prompt_version"] == TRAINED_PROMPT_VERSION
    assert manifest["samples_trained"] == 4 and (out / "loss.csv").is_file()
    scenes = episode_scenes(TRAIN_SEED_BASE)
    scene = next(sc for sc, _ in scenes if sc.obs.pedestrians)
    src = LLMSource(llm_path=str(out), llm_dtype="float32")
    res = src.generate(scene, 2, 0.7, np.random.default_rng(0), use_cache=False)
    assert res.fallbacks == 0 and res.hypotheses
    assert res.record["model_id"].startswith("lora:adapter:")
    # a resumed run takes the samples it wrote instead of generating episodes again
    from saatt_mj.training import dataset

    def no_generation(*args, **kwargs):
        raise AssertionError("episodes generated again on --resume")

    monkeypatch.setattr(dataset, "generate", no_generation)
    assert train.main(args + ["--labels", "v7", "--resume"]) == 0
    assert "resuming with the samples in" in capsys.readouterr().out
    again = json.loads((out / "manifest.json").read_text())
    assert again["samples_generated"] == manifest["samples_generated"]
    assert again["resumed_at_step"] == 1
    # samples that differ from the saved run's are refused, never trained on
    lines = (out / "data" / "train.jsonl").read_text().splitlines()
    (out / "data" / "train.jsonl").write_text("\n".join(lines[1:] + lines[:1]) + "\n")
    assert train.main(args + ["--labels", "v7", "--resume"]) == 2
    assert "training samples differ" in capsys.readouterr().err
    # other settings than the samples were drawn with: generated again, not reused
    assert train._reuse_samples(out / "data", "other settings", 0) is None
    for bad in (["--dtype", "float16"], ["--labels", "v10"]):
        with pytest.raises(SystemExit):
            train.main(["--out", str(out), *bad])


@pytest.mark.parametrize(
    "offset,expected",
    [
        ((0.0, 0.8), "walking together"),  # abreast, 0.8 m apart: a walking pair
        ((0.3, 1.2), "walking together"),  # abreast, a little staggered
        ((1.2, 0.0), ""),  # one behind the other: a file, not a pair
        ((1.0, 0.9), ""),  # diagonal, 1.35 m apart, 1 m along the way
        ((0.0, 1.6), ""),  # abreast but too far apart
    ],
)
def test_walking_together_needs_walking_abreast(offset, expected):
    """Two walkers at the same velocity are "walking together" only side by side (v6.2)."""
    from saatt_mj.hypotheses.cues import pair_relation

    along, across = offset
    a = PedestrianState(0, 3.0, 5.0, 1.0, 0.0, 0.3, 0.0)  # walking +x at 1 m/s
    b = PedestrianState(1, 3.0 + along, 5.0 + across, 1.05, 0.0, 0.3, 0.0)
    assert pair_relation(a, b, "walking steady", "walking steady") == expected
    assert pair_relation(b, a, "walking steady", "walking steady") == expected


def _two_walkers(converge_steps: int, abreast_steps: int) -> Scene:
    """Walkers 0 and 1 going +x at 1 m/s: 1 crosses in from 2 m to the side for
    ``converge_steps`` (0.1 s each), then both walk 0.8 m apart for ``abreast_steps``."""
    frames = []
    for k in range(converge_steps + abreast_steps):
        x = 1.0 + 0.1 * k
        if k < converge_steps:
            y1, vy1 = 5.0 + 2.0 - 1.2 * k / converge_steps, -1.2 / (converge_steps * 0.1)
        else:
            y1, vy1 = 5.8, 0.0
        a = PedestrianState(0, x, 5.0, 1.0, 0.0, 0.3, 0.0)
        b = PedestrianState(1, x, y1, 1.0, vy1, 0.3, math.atan2(vy1, 1.0))
        wc = WheelchairState(5.0, 1.0, math.pi / 2, 0.0)
        frames.append(Observation(k, k * 0.1, wc, (a, b), (5.0, 9.0), 10.0, 10.0))
    return Scene(obs=frames[-1], history=tuple(frames[-31:]), dt_s=0.1, memory=tuple(frames))


def test_strangers_abreast_for_a_moment_are_not_walking_together():
    from saatt_mj.hypotheses.cues import WALK_TOGETHER_S, scene_cues

    def relation(scene: Scene, **kw) -> str:
        (pair,) = scene_cues(scene, **kw).pairs
        return pair.relation

    assert WALK_TOGETHER_S == 3.0
    # crossed in 1 s ago, abreast since: two strangers whose ways met
    crossed = _two_walkers(converge_steps=20, abreast_steps=10)
    assert relation(crossed) == ""
    assert relation(crossed, apart_s=0.0) == "walking together"  # the training scenes' rule
    # abreast for the last 3.5 s (crossed in before that), or all the time seen: a pair
    assert relation(_two_walkers(converge_steps=20, abreast_steps=35)) == "walking together"
    assert relation(_two_walkers(converge_steps=0, abreast_steps=5)) == "walking together"


def test_generation_in_worker_processes_gives_the_same_samples_in_order():
    seeds = range(TRAIN_SEED_BASE + 50, TRAIN_SEED_BASE + 54)
    one = [s.to_dict() for s in generate(seeds, keep_contradicting=True)]
    two = [s.to_dict() for s in generate(seeds, keep_contradicting=True, workers=2)]
    assert one and one == two
    v7 = [s.to_dict() for s in generate(seeds, keep_contradicting=True, labels="v7")]
    assert [s.to_dict() for s in generate(seeds, workers=2, labels="v7")] == [
        d for d in v7 if not d["cue_contradictions"]
    ]


def test_heldout_writes_the_manifest_of_the_adapter_it_measures(tmp_path, capsys):
    import json as _json

    from saatt_mj.training import heldout

    assert heldout.adapter_dir_of("base") is None
    assert heldout.adapter_dir_of("trained,base") == loader.trained_adapter_dir()
    (tmp_path / "manifest.json").write_text(_json.dumps({"label_rules": "v7"}))
    assert heldout.adapter_dir_of(f"base,{tmp_path}") == tmp_path
    assert heldout.adapter_label_rules(tmp_path) == "v7"
    assert heldout.adapter_label_rules(None) == heldout.DEFAULT_LABELS
    assert heldout.main(["--llm", "base", "--write-manifest"]) == 2
    assert "needs an adapter directory" in capsys.readouterr().err

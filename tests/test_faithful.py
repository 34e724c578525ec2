"""The rationale checker (metrics.faithful) on hand-written true and false rationales."""

import math

import pytest

from saatt_mj.hypotheses.base import Scene
from saatt_mj.metrics.faithful import check_rationale, split_clauses
from saatt_mj.types import Observation, PedestrianState, WheelchairState

DT = 0.1


def _scene(peds):
    """peds: id -> (x, y, heading_deg, speed_now, speed_2s_ago, facing_deg or None).

    The history holds 2 s of observations whose speed changes linearly; a still person
    (both speeds 0) faces ``facing_deg``. The wheelchair W is at (5, 1) heading +y.
    """
    history = []
    for k in range(21):
        t = k * DT
        states = []
        for i, (x, y, heading, now, then, facing) in peds.items():
            speed = then + (now - then) * k / 20
            h = math.radians(heading)
            yaw = math.radians(facing) if facing is not None else h
            states.append(
                PedestrianState(i, x, y, speed * math.cos(h), speed * math.sin(h), 0.3, yaw)
            )
        wc = WheelchairState(5.0, 1.0, math.pi / 2, 0.8)
        history.append(Observation(k, t, wc, tuple(states), (5.0, 9.0), 10.0, 10.0))
    return Scene(obs=history[-1], history=tuple(history), dt_s=DT)


# Scenes: C (one crosser walking steadily toward -x), its yielder (slowing), its rusher;
# B (two people standing face to face), B_back (standing back to back), a walking pair.
CROSSER = _scene({0: (8.0, 5.0, 180, 1.0, 1.0, None)})
YIELDER = _scene({0: (8.0, 5.0, 180, 0.4, 1.0, None)})
RUSHER = _scene({0: (8.0, 5.0, 180, 1.6, 1.0, None)})
STOPPED = _scene({0: (8.0, 5.0, 180, 0.0, 0.0, 60)})  # W lies at 233 deg
FACE_TO_FACE = _scene({0: (3.5, 5.0, 0, 0, 0, 0), 1: (6.5, 5.0, 0, 0, 0, 180)})
BACK_TO_BACK = _scene({0: (3.5, 5.0, 0, 0, 0, 180), 1: (6.5, 5.0, 0, 0, 0, 0)})
WALKING_PAIR = _scene({0: (3.0, 5.0, 90, 1.0, 1.0, None), 1: (3.8, 5.0, 90, 1.0, 1.0, None)})
CIRCLE = _scene(
    {
        0: (4.0, 5.0, 0, 0, 0, 0),
        1: (6.0, 5.0, 0, 0, 0, 180),
        2: (5.0, 6.0, 0, 0, 0, 270),
    }
)
NOBODY = _scene({})
AWAY = _scene({0: (8.0, 5.0, 0, 1.0, 1.0, None)})  # walks off toward +x, away from W's path
# 2.5 m from W with W ahead: slowing to a fifth (gave way)
GAVE_WAY = _scene({0: (6.5, 3.0, 180, 0.2, 1.0, None)})


def _speeds_scene(speeds):
    """One pedestrian at (6.5, 3) walking toward -x at ``speeds`` (one per step), W at
    (5, 1) heading +y."""
    history = []
    for k, v in enumerate(speeds):
        ped = PedestrianState(0, 6.5, 3.0, -v, 0.0, 0.3, math.pi)
        wc = WheelchairState(5.0, 1.0, math.pi / 2, 0.8)
        history.append(Observation(k, k * DT, wc, (ped,), (5.0, 9.0), 10.0, 10.0))
    return Scene(obs=history[-1], history=tuple(history[-21:]), dt_s=DT, memory=tuple(history))


# walking steadily at 1 m/s, then speeding up to 1.6 m/s (sped up)
SPED_UP = _speeds_scene([1.0] * 20 + [1.6 - 0.6 * 0.7**k for k in range(12)])

TRUE = [
    (CROSSER, "P0 walks on at a steady pace."),
    (CROSSER, "P0 walks on steadily, so W keeps its speed."),
    (CROSSER, "P0 crosses at a steady pace and W passes behind it."),
    (CROSSER, "Pedestrian 0 will keep its pace."),  # the heuristic's (a prediction)
    (CROSSER, "P0 will yield to W."),  # an intent: not checked here
    (CROSSER, "P0 does not stop."),
    (YIELDER, "P0 slows down for W, so W goes first."),
    (YIELDER, "P0 is slowing down and does not hurry."),
    (RUSHER, "P1 hurries to cross first.".replace("P1", "P0")),
    (RUSHER, "P0 speeds up to cross before W."),
    (STOPPED, "P0 stands still and waits."),
    (STOPPED, "P0 faces away from W."),
    (FACE_TO_FACE, "P0 and P1 talk face to face, so W passes around them."),
    (FACE_TO_FACE, "P0 and P1 stand face to face; they are a group."),
    (FACE_TO_FACE, "P0 faces P1, and P1 faces P0."),
    (FACE_TO_FACE, "Pedestrians 0+1 are conversing, so i keep out of their space."),
    (BACK_TO_BACK, "P0 and P1 stand back to back, so they are not a group."),
    (BACK_TO_BACK, "P0 and P1 stand still; they are strangers."),
    (BACK_TO_BACK, "P0 and P1 are not talking."),
    (WALKING_PAIR, "P0 and P1 walk together side by side."),
    (WALKING_PAIR, "P0 and P1 walk together, so W keeps out of their way."),
    (CIRCLE, "P0, P1 and P2 stand face to face in a group."),
    (CIRCLE, "P0, P1 and P2 stand face to face, a group."),  # the training targets' form
    (BACK_TO_BACK, "P0 and P1 stand back to back, not a group."),
    (WALKING_PAIR, "P0 and P1 walk together, a group."),
    (CROSSER, "P0 heads for W's path and may yield."),
    (CROSSER, "P0 crosses W's path."),
    (STOPPED, "P0 does not head for W's path."),
    (CROSSER, "No one is near W."),  # not "nobody visible": not checked
    (NOBODY, "Nobody is around."),
    (NOBODY, "No pedestrians are visible; heading to the goal."),
    (CROSSER, "oracle"),
    (CROSSER, "fallback: the answer was cut off"),
    (FACE_TO_FACE, "P0 and P1 talk to each other face each other; they are not"),
    (BACK_TO_BACK, "P0 and P1 are going back-to-back, so the other is not"),
    (FACE_TO_FACE, "P0-P1 stand face-to-face."),
    (GAVE_WAY, "P0 gave way to W, so it yields."),
    (GAVE_WAY, "P0 slows down with W ahead, so it yields."),
    (SPED_UP, "P0 sped up ahead of W, so it rushes."),
]

FALSE = [
    # the base model today: few-shot words about a second person in a one-person scene
    (CROSSER, "P0 and P1 stand back to back, thus.", "P1"),
    (CROSSER, "P0 and P1 go to face the other, so they are not a", "P1"),
    (CROSSER, "p3 walks on.", "P3"),
    (CROSSER, "Pedestrian 2 will keep its pace.", "P2"),
    # motion contradicting the observation
    (CROSSER, "P0 slows down for W, and P0 hurries to cross first.", "motion"),
    (CROSSER, "P0 stands still.", "motion"),
    (YIELDER, "P0 walks on at a steady pace.", "motion"),
    (YIELDER, "P0 speeds up.", "motion"),
    (RUSHER, "P0 slows down for W.", "motion"),
    (STOPPED, "P0 walks toward W's path.", "motion"),
    (FACE_TO_FACE, "P0 and P1 walk together.", "motion"),
    # facing
    (STOPPED, "P0 faces W.", "faces"),
    (FACE_TO_FACE, "P0 faces W.", "faces"),
    (FACE_TO_FACE, "P0 and P1 stand back to back, so they are not a group.", "back to back"),
    (BACK_TO_BACK, "P0 and P1 talk face to face, so W passes around them.", "face to face"),
    (CROSSER, "P0 stands face to face.", "two"),
    # groups
    (BACK_TO_BACK, "Pedestrians 0+1 are conversing, so i keep out of their space.", "group"),
    (BACK_TO_BACK, "P0 and P1 are a group.", "group"),
    (FACE_TO_FACE, "P0 and P1 are not a group.", "group"),
    (FACE_TO_FACE, "P0 is alone.", "group"),
    (FACE_TO_FACE, "P0 and P1 stand face to face, not a group.", "group"),
    (BACK_TO_BACK, "P0 and P1 stand back to back, a group.", "group"),
    (CROSSER, "P0 talks with P0.", "group"),
    (NOBODY, "P0 walks on.", "P0"),
    (CROSSER, "Nobody is around.", "visible"),
    (AWAY, "P0 heads for W's path.", "closest approach"),
    # reactions (what it did earlier) that the scene does not show
    (CROSSER, "P0 gave way to W, so it yields.", "reaction"),
    (YIELDER, "P0 gave way to W.", "reaction"),  # slowing, but 5 m from W
    (SPED_UP, "P0 gave way to W.", "reaction"),
    (GAVE_WAY, "P0 sped up ahead of W, so it rushes.", "reaction"),
    # what the base model wrote in B_back and B (2D, seed 0)
    (BACK_TO_BACK, "P0-M and-P1 talk face-to-face, so", "face to face"),
    (BACK_TO_BACK, "P0 and P1 walk to the other person, so we are no longer", "motion"),
    (FACE_TO_FACE, "P0 and P1 stand back to each other, so they are not a", "back to"),
    (BACK_TO_BACK, "P0 and P1 are standing in front of each other.", "facing each other"),
]


@pytest.mark.parametrize("scene,text", TRUE, ids=[t for _, t in TRUE])
def test_true_rationales_are_faithful(scene, text):
    verdict = check_rationale(text, scene)
    assert verdict.faithful, verdict.problems


@pytest.mark.parametrize("scene,text,why", FALSE, ids=[t for _, t, _ in FALSE])
def test_false_rationales_are_not_faithful_and_say_why(scene, text, why):
    verdict = check_rationale(text, scene)
    assert not verdict.faithful
    assert any(why in p for p in verdict.problems), verdict.problems


def test_statements_are_counted_and_chair_clauses_not_checked():
    v = check_rationale("P0 and P1 stand back to back, so they are not a group.", BACK_TO_BACK)
    assert v.statements == 4  # two "stand", "back to back", "not a group"
    # a plan of the chair's, even naming people: only the names are checked
    v = check_rationale("W slows down and passes between P0 and P1.", BACK_TO_BACK)
    assert v.faithful and v.statements == 0


def test_clauses_take_subjects_from_names_and_pronouns():
    clauses = split_clauses("P0 slows down and P1 speeds up, so they are not a group.")
    assert [c.subject for c in clauses] == [((0,),), ((1,),), ((1,),)]
    assert clauses[2].inherited
    clauses = split_clauses("P0 and P1 stand back to back")
    assert clauses[0].subject == ((0, 1),)
    clauses = split_clauses("pedestrians 0+1 and 2+3 are conversing")
    assert clauses[0].subject == ((0, 1), (2, 3))


def test_not_a_group_is_refuted_only_by_links_between_the_people_named():
    # P1 stands 3 m from P0 and from P2 and faces between them; each faces P1: one
    # cluster P0-P1-P2, yet P0 and P2 (4.6 m apart) show no group relation themselves
    chain = _scene(
        {
            0: (1.702, 3.072, 0, 0, 0, 40),
            1: (4.0, 5.0, 0, 0, 0, 270),
            2: (6.298, 3.072, 0, 0, 0, 140),
        }
    )
    assert check_rationale("P0, P1 and P2 stand face to face, a group.", chain).faithful
    assert check_rationale("P0 and P2 are not a group.", chain).faithful
    assert not check_rationale("P0 and P1 are not a group.", chain).faithful
    assert not check_rationale("P0 and P2 are a group.", CROSSER).faithful  # P2 unseen


def test_the_training_targets_rationales_are_faithful_to_their_scenes():
    """The checker and the training-target composer read the same cues: every composed
    rationale of a few training episodes (both drivers) passes, except the one form the
    two disagree on by design (a face-to-face pair that is not a true group: "not a
    group" is not what the observation shows)."""
    import json

    from saatt_mj.training import dataset

    checked = 0
    for seed in (100, 101, 102, 103, 104, 105, 12):
        for scene, sample in dataset.episode_scenes(seed):
            text = json.loads(sample.answer)["rationale"]
            verdict = check_rationale(text, scene)
            checked += 1
            if "face to face, not a group" in text:
                continue
            assert verdict.faithful, (seed, scene.obs.step, text, verdict.problems)
            assert verdict.statements >= 1 or text == "No one is near W."
    assert checked >= 20

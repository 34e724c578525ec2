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


# ----------------------------------------------------------------- issue 12 figures
from saatt_mj.metrics.reading import (  # noqa: E402
    call_figures,
    faithful_share,
    reacting_accuracy,
    reaction_onsets,
)


def _dec(step, intents, called=False, hyps=None, rationale="", source="heuristic"):
    d = {"step": step, "llm_called": called, "plan": {"chosen_intents": intents}}
    if called:
        d["llm"] = {"source": source}
        d["hypotheses"] = hyps or []
        d["plan"]["chosen_rationale"] = rationale
    return d


def test_reaction_onsets_and_missing_data():
    assert reaction_onsets([frozenset(), {1}, set(), {1, 0}]) == {1: 1, 0: 3}
    assert reaction_onsets([frozenset(), None]) is None


def test_intent_accuracy_reacting_counts_only_decisions_after_a_reaction():
    truth = {0: "yield", 1: "constant_velocity"}
    rows = [
        _dec(0, {"0": "constant_velocity", "1": "constant_velocity"}),  # before: left out
        _dec(1, {"0": "constant_velocity", "1": "constant_velocity"}),
        _dec(2, {"0": "yield", "1": "constant_velocity"}),
        _dec(3, {"0": "yield", "1": "rush"}),
    ]
    assert reacting_accuracy(rows, truth, {0: 1}) == 1 / 3
    assert math.isnan(reacting_accuracy(rows, truth, {}))  # nobody reacted
    assert math.isnan(reacting_accuracy(rows, truth, None))  # the world did not say


def test_intent_accuracy_reacting_leaves_out_a_reactive_person_not_yet_reacting():
    truth = {0: "yield", 1: "rush"}
    rows = [_dec(5, {"0": "yield", "1": "constant_velocity"})]
    assert reacting_accuracy(rows, truth, {0: 2}) == 1.0  # P1 looks steady until step 9
    assert reacting_accuracy(rows, truth, {0: 2, 1: 4}) == 0.0


def test_intent_accuracy_reacting_calls_scores_only_readings_made_after_the_reaction():
    truth = {0: "yield"}
    rows = [
        _dec(0, {"0": "constant_velocity"}, True),  # call before the reaction
        _dec(1, {"0": "constant_velocity"}),  # reaction at 1: acts on the call at 0
        _dec(2, {"0": "rush"}),
        _dec(3, {"0": "yield"}, True),  # the next call reads it
        _dec(4, {"0": "yield"}),
        _dec(5, {"0": "rush"}),
    ]
    assert reacting_accuracy(rows, truth, {0: 1}) == 2 / 5
    assert reacting_accuracy(rows, truth, {0: 1}, by_call=True) == 2 / 3
    assert math.isnan(reacting_accuracy(rows[:3], truth, {0: 1}, by_call=True))


def test_coverage_and_distinct_hypotheses_per_call():
    truth = {0: "rush"}
    h = lambda i, g=(): {"intents": {"0": i}, "groups": [list(x) for x in g]}  # noqa: E731
    rows = [
        _dec(0, {"0": "rush"}, True, [h("rush"), h("rush"), h("yield")]),
        _dec(1, {"0": "rush"}),  # not a call
        _dec(2, {"0": "yield"}, True, [h("yield"), h("yield", [(0, 1)])]),
        _dec(3, {}, True, [], source="none"),  # nobody visible: the source was not called
    ]
    figs = call_figures(rows, truth)
    assert figs["hypothesis_coverage"] == 0.5
    assert figs["distinct_hypotheses"] == 2.0  # {rush, yield}; {yield, yield+group}
    nan = call_figures([_dec(0, {})], truth)
    assert math.isnan(nan["hypothesis_coverage"]) and math.isnan(nan["distinct_hypotheses"])


def test_knowable_figures_score_what_a_reader_could_know_at_each_call():
    """A rusher reacts at steps 2-3 and walks on steadily (no cue left): it is knowably a
    rusher from step 2 to 1 s after, a steady walker before and after. A second rusher,
    reacting throughout, is visible but not answered for, so it is not scored."""
    from saatt_mj.metrics.reading import knowable_figures
    from saatt_mj.types import Observation, PedestrianState, WheelchairState

    wc = WheelchairState(5.0, 1.0, 1.57, 0.5)
    obs = [
        Observation(
            k,
            k * 0.1,
            wc,
            (
                PedestrianState(0, 2.0 + 0.1 * k, 5.0, 1.0, 0.0),
                PedestrianState(1, 8.0, 8.0, 0.0, -1.0),
            ),
            (5, 9),
            10,
            10,
        )
        for k in range(30)
    ]
    reacting = [{1} | ({0} if k in (2, 3) else set()) for k in range(30)]
    truth = {0: "rush", 1: "rush"}
    h = lambda i: {"intents": {"0": i, "1": "constant_velocity"}}  # noqa: E731
    cv, rush = "constant_velocity", "rush"
    rows = [
        _dec(0, {"0": rush}, True, [h(rush), h(cv)]),  # before: knowably steady
        _dec(3, {"0": rush}, True, [h(rush)]),  # reacting: a rusher
        _dec(12, {"0": cv}, True, [h(cv)]),  # 0.9 s after: still knowably a rusher
        _dec(25, {"0": cv}, True, [h(rush), h(cv)]),  # 2.2 s after, no cue: steady
    ]
    for d in rows:
        d["llm"]["answered"] = [0]
    figs = knowable_figures(rows, truth, obs, reacting)
    assert figs["intent_accuracy_knowable"] == 2 / 4  # right at 3 and 25
    # accuracy scores the source's most frequent reading, not Eq. 7's choice
    rows[0]["llm"]["hypotheses"] = [{**h(rush), "count": 3}, {**h(cv), "count": 5}]
    assert knowable_figures(rows, truth, obs, reacting)["intent_accuracy_knowable"] == 3 / 4
    assert figs["hypothesis_coverage_knowable"] == 3 / 4  # the call at 12 misses
    # without "answered" every visible pedestrian is scored (P1 reacts throughout)
    for d in rows:
        del d["llm"]["answered"]
    assert knowable_figures(rows, truth, obs, reacting)["hypothesis_coverage_knowable"] == 0.0
    nan = knowable_figures(rows, truth, obs, [None] * 30)
    assert math.isnan(nan["intent_accuracy_knowable"])


def test_rationale_faithful_share_checks_each_call_against_its_own_scene():
    from saatt_mj.types import Observation, PedestrianState, WheelchairState

    wc = WheelchairState(5.0, 1.0, 1.57, 0.5)
    obs = [
        Observation(k, k * 0.1, wc, (PedestrianState(0, 8.0, 5.0, -1.0, 0.0),), (5, 9), 10, 10)
        for k in range(3)
    ]
    rows = [
        _dec(0, {"0": "constant_velocity"}, True, rationale="P0 walks on steadily."),
        _dec(1, {"0": "constant_velocity"}),
        _dec(2, {"0": "constant_velocity"}, True, rationale="P0 and P1 stand back to back."),
    ]
    assert faithful_share(rows, obs) == 0.5
    assert math.isnan(faithful_share(rows, []))


def test_worlds_expose_who_reacts_and_the_episode_scores_it():
    from saatt_mj import scenarios
    from saatt_mj.episode import run_episode
    from saatt_mj.hypotheses import make_source
    from saatt_mj.nav import make_method
    from saatt_mj.params import Params
    from saatt_mj.world2d import World2D

    params = Params()
    layout = scenarios.load("C_yield").sample(0)
    world = World2D(params.env)
    assert world.pedestrians_reacting() == frozenset()
    method = make_method("saatt", params, make_source("oracle"))
    result = run_episode(world, method, layout, params)
    ex = result.extras
    assert ex["intent_accuracy_reacting"] == 1.0  # the oracle knows the yielder
    assert ex["hypothesis_coverage"] == 1.0 and ex["distinct_hypotheses"] == 1.0
    # the oracle names the yielder before its reaction can be seen: not what is knowable
    assert 0.0 < ex["intent_accuracy_knowable"] < 1.0
    assert ex["rationale_faithful"] == 1.0  # "oracle" states nothing false
    method = make_method("saatt", params, make_source("heuristic"))
    result = run_episode(World2D(params.env), method, layout, params)
    ex = result.extras
    assert 0.0 <= ex["intent_accuracy_reacting"] <= 1.0  # the yielder did react
    assert ex["distinct_hypotheses"] > 1.0  # the heuristic perturbs its base reading


def test_report_reading_section_has_every_new_figure():
    from saatt_mj.eval.reading import COLUMNS, reading_md

    entry = {c: 0.5 for c in COLUMNS}
    entry.update(episodes=3, rationale_faithful=0.25, intent_accuracy_reacting=math.nan)
    entry["quality"] = {"chosen_intent_distribution": {}, "pair_named_call_rate": 1.0}
    md = "\n".join(reading_md({"C_yield": entry}, "oracle"))
    for col in (
        "intent_accuracy_reacting",
        "hypothesis_coverage",
        "distinct_hypotheses",
        "rationale_faithful",
    ):
        assert col in COLUMNS
    assert "source: oracle" in md and "after reaction" in md and "faithful" in md
    # calls, coverage, knowable accuracy, knowable coverage, distinct, faithful
    assert "| C_yield | 0.50 | 0.50 | 0.50 | 0.50 | 0.50 | 0.25 |" in md
    assert "| C_yield | 3 | 0.50 | – |" in md  # undefined after-reaction accuracy shows as –


def test_both_worlds_report_the_same_reactions_as_ground_truth():
    """A yielder walking at the parked chair reacts; both worlds say so at the same steps,
    and nothing of it is in the observation."""
    from saatt_mj.params import Params
    from saatt_mj.physics import MujocoWorld
    from saatt_mj.types import Command, Layout, PedestrianScript
    from saatt_mj.world2d import World2D

    params = Params()
    yielder = PedestrianScript(0, ((5.0, 7.0), (5.0, 0.5)), 1.0, behaviour="yield")
    walker = PedestrianScript(1, ((1.0, 8.0), (9.0, 8.0)), 1.0)
    layout = Layout("react", 0, 10.0, 10.0, (5.0, 1.0, math.pi / 2), (5.0, 9.0), (yielder, walker))
    w2, mj = World2D(params.env), MujocoWorld(params)
    try:
        seen = []
        for world in (w2, mj):
            world.reset(layout)
            seen.append([world.pedestrians_reacting()])
            for _ in range(60):
                obs = world.step(Command(0.0, 0.0))
                seen[-1].append(world.pedestrians_reacting())
            assert "reacting" not in repr(obs)
    finally:
        mj.close()
    onsets = [reaction_onsets(s) for s in seen]
    # the MuJoCo chair is where its physics put it, a few mm off the layout's start
    assert set(onsets[0]) == set(onsets[1]) == {0}  # the yielder reacts, the walker never
    assert abs(onsets[0][0] - onsets[1][0]) <= 2
    assert seen[0][0] == seen[1][0] == frozenset()


def test_runs_side_by_side_per_scenario(tmp_path):
    import json

    import pytest

    from saatt_mj.errors import SaattError
    from saatt_mj.eval.reading import compare_md, main

    for name, faithful in (("h", 0.25), ("o", 1.0)):
        d = tmp_path / name
        d.mkdir()
        source = {"h": "heuristic", "o": "oracle"}[name]
        (d / "run.json").write_text(json.dumps({"config": {"hypotheses": source}}))
        (d / "hypotheses.json").write_text(
            json.dumps({"B_back": {"episodes": 2, "rationale_faithful": faithful, "x": None}})
        )
    lines = compare_md([tmp_path / "h", tmp_path / "o"])
    assert lines[0].startswith("| scenario | source |") and "faithful" in lines[0]
    assert lines[2].startswith("| B_back | heuristic | 2 |") and "0.25" in lines[2]
    assert lines[3].startswith("| B_back | oracle | 2 |") and "1.00" in lines[3]
    assert "–" in lines[2]  # a figure missing from the summary
    with pytest.raises(SaattError, match="hypotheses.json"):
        compare_md([tmp_path / "missing"])
    assert main([str(tmp_path / "missing")]) == 2


def test_report_shows_the_committed_adapters_held_out_figures_beside_the_reading():
    import json

    from saatt_mj.eval.reading import COLUMNS, heldout_figures_of, reading_md
    from saatt_mj.hypotheses.llm.loader import trained_adapter_dir

    ad = trained_adapter_dir()
    sha = json.loads((ad / "manifest.json").read_text())["adapter_sha256"]
    figs = heldout_figures_of(f"lora:{ad.name}:{sha[:16]}@SmolLM2")
    assert figs is not None and figs["llm"] == "trained" and figs["calls"] > 0
    # another adapter, another hash, the base model: nothing to show
    assert heldout_figures_of(f"lora:other:{sha[:16]}@SmolLM2") is None
    assert heldout_figures_of(f"lora:{ad.name}:0000000000000000@SmolLM2") is None
    assert heldout_figures_of("SmolLM2-135M-Instruct.Q4_1.gguf") is None
    entry = {c: 0.5 for c in COLUMNS}
    entry.update(episodes=3, quality={"chosen_intent_distribution": {}})
    md = "\n".join(reading_md({"C": entry}, "llm", {"calls": 36, "intent_accuracy": 0.991}))
    assert "held-out seeds (36 calls" in md and "intent accuracy 0.99" in md
    assert "held-out" not in "\n".join(reading_md({"C": entry}, "llm"))

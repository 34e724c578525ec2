"""Replay caches and hypotheses are checked where they enter (issue 11, items 7 and 8)."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from saatt_mj.hypotheses.base import GenerationResult, check_result, sanitize_text
from saatt_mj.types import Hypothesis

FUZZ = Path(__file__).resolve().parent / "fuzz"


def _replay_corpus():
    spec = importlib.util.spec_from_file_location("replay_corpus", FUZZ / "replay_corpus.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["replay_corpus"] = mod
    spec.loader.exec_module(mod)
    return mod


# ------------------------------------------------------------------ item 7: replay
def test_every_corrupt_cache_entry_is_a_recorded_fallback_never_a_crash(tmp_path):
    """32 entries (20 MB rationale, wrong types, truncated, binary, lone surrogates...)
    replayed by a source without a model: each is a hit or a recorded fallback."""
    corpus = _replay_corpus()
    results = corpus.run(tmp_path)
    wrong = [(label, exp, got, detail) for label, exp, got, detail in results if exp != got]
    assert wrong == []
    assert len(results) >= 30


def test_replayed_text_is_sanitised_once_where_it_enters(tmp_path):
    corpus = _replay_corpus()
    from saatt_mj.hypotheses.llm import LLMSource

    results = {r[0]: r for r in corpus.run(tmp_path)}
    assert results["surrogate_rationale"][2] == "hit"
    src = LLMSource(
        llm_path=str(tmp_path / "no-model"), llm_cache=str(tmp_path / "surrogate_rationale")
    )
    out = src.generate(corpus.scene(), corpus.K, 0.7, np.random.default_rng(0))
    assert out.record["cache"] == "hit"
    (h,) = out.hypotheses
    assert h.rationale == "bad \ufffd text"
    json.dumps(out.record, ensure_ascii=False).encode("utf-8")  # writable everywhere


def test_rejected_entry_names_its_reason(tmp_path):
    corpus = _replay_corpus()
    corpus.run(tmp_path)
    from saatt_mj.hypotheses.llm import LLMSource

    src = LLMSource(llm_path=str(tmp_path / "no-model"), llm_cache=str(tmp_path / "rationale_20MB"))
    out = src.generate(corpus.scene(), corpus.K, 0.7, np.random.default_rng(0))
    assert out.record["cache"] == "rejected" and out.fallbacks == corpus.K
    assert "more than the limit" in out.record["cache_rejected"]
    assert all(h.fallback for h in out.hypotheses)


def test_sanitize_text():
    assert sanitize_text("ok") == "ok"
    assert sanitize_text("a\ud800b\udfff") == "a\ufffdb\ufffd"
    assert sanitize_text("a\x00b\nc\x7f", one_line=True) == "a b c "
    assert sanitize_text("a\nb") == "a\nb"  # prompts keep their lines
    assert sanitize_text("é 😀") == "é 😀"
    assert sanitize_text("x" * 10, 4) == "xxxx"


# -------------------------------------------------------------- item 8: hypotheses
def _result(hyps, fallbacks=0):
    return GenerationResult(list(hyps), {"source": "test"}, fallbacks)


def test_unknown_intent_is_dropped_and_counted():
    good = Hypothesis.make({0: "yield", 1: "rush"}, [], "fine")
    bad = Hypothesis.make({0: "teleport", 1: "rush"}, [], "bad")
    out = check_result(_result([bad, good]), [0, 1], 8)
    assert out.hypotheses == [good] and out.fallbacks == 1
    assert "unknown intent 'teleport'" in out.record["checks"][0]


def test_absent_pedestrians_are_removed():
    h = Hypothesis.make({0: "yield", 1: "rush", 7: "yield"}, [[0, 7], [0, 1]], "seen")
    out = check_result(_result([h]), [0, 1], 8)
    (kept,) = out.hypotheses
    assert kept.intents == ((0, "yield"), (1, "rush")) and kept.groups == ((0, 1),)
    assert "[7]" in out.record["checks"][0] and out.fallbacks == 0


@pytest.mark.parametrize("count", [-1, 9, 10**9, True, 2.5, "3", None])
def test_bad_fallback_counts_are_refused(count):
    h = Hypothesis.make({0: "yield"}, [], "x")
    out = check_result(_result([h], count), [0], 8)
    assert out.fallbacks == 0 and out.hypotheses == [h]
    assert "refused" in out.record["checks"][0]


def test_a_call_with_no_hypothesis_counts_as_a_fallback():
    out = check_result(_result([]), [0, 3], 8)
    (h,) = out.hypotheses
    assert h.fallback and dict(h.intents) == {0: "constant_velocity", 3: "constant_velocity"}
    assert out.fallbacks == 8
    out = check_result(None, [0], 8)
    assert out.fallbacks == 8 and out.hypotheses[0].fallback


def test_valid_results_pass_unchanged():
    h = Hypothesis.make({0: "yield", 1: "rush"}, [[0, 1]], "P0 and P1 talk.")
    fb = Hypothesis.make({0: "constant_velocity", 1: "constant_velocity"}, [], "fallback: x", True)
    res = GenerationResult([h, fb], {"source": "llm", "k": 8}, 2)
    out = check_result(res, [0, 1], 8)
    assert out.hypotheses == [h, fb] and out.fallbacks == 2 and out.record == res.record


class _HostileSource:
    """Returns garbage: unknown intents, absent ids, a negative fallback count."""

    name = "hostile"

    def generate(self, scene, k, temperature, rng):
        ids = [p.id for p in scene.obs.pedestrians]
        return GenerationResult(
            [Hypothesis.make({i: "moonwalk" for i in ids}, [], "\ud800")], {}, -5
        )


def test_saatt_survives_a_hostile_source_and_counts_its_fallbacks():
    from saatt_mj.episode import run_episode
    from saatt_mj.nav import make_method
    from saatt_mj.params import Params
    from saatt_mj.scenarios import load
    from saatt_mj.world2d import World2D

    params = Params()
    params = dataclasses.replace(params, env=dataclasses.replace(params.env, max_steps=40))
    layout = load("B").sample(0)
    method = make_method("saatt", params, _HostileSource())
    result = run_episode(World2D(params.env), method, layout, params)
    row = result.row() if callable(getattr(result, "row", None)) else {}
    calls = method._calls
    assert calls >= 1
    assert method.llm_fallbacks == calls * params.trigger.k
    assert all(h.fallback for h in method._hypotheses)
    if "llm_fallbacks" in row:
        assert float(row["llm_fallbacks"]) == calls * params.trigger.k

"""Grounded rationales: the clause language, its parser inside the JSON schema, the clauses
the scene's cues give, and the trained source writing only those (issue 12)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from lmformatenforcer import CharacterLevelParserConfig, JsonSchemaParser

from saatt_mj.hypotheses.cues import scene_cues
from saatt_mj.hypotheses.llm.grounding import (
    MAX_CLAUSE_CHARS,
    GroundedRationale,
    clauses_for_row,
    rationale_clauses,
    row_reading,
)
from saatt_mj.hypotheses.llm.language import ClauseLanguage, FieldLanguageParser
from saatt_mj.hypotheses.llm.prompt import build_trained_prompt
from saatt_mj.hypotheses.llm.rationale import RATIONALE_KEY
from saatt_mj.hypotheses.llm.sampling import _forced_walk
from saatt_mj.hypotheses.llm.schema import RATIONALE_MAX_CHARS, answer_schema
from saatt_mj.metrics.faithful import check_rationale
from saatt_mj.training import TRAIN_SEED_BASE
from saatt_mj.training.dataset import episode_scenes

SEEDS = range(TRAIN_SEED_BASE, TRAIN_SEED_BASE + 24)


def test_clause_language_takes_one_or_two_listed_clauses_and_nothing_else():
    lang = ClauseLanguage(["P1 stands still", "P1 stands still, not alone", "P12 stops"])
    assert lang.accepts("P1 stands still.")
    assert lang.accepts("P12 stops, and P1 stands still, not alone.")
    assert lang.accepts("P1 stands still, not alone.")  # a clause that extends another
    assert not lang.accepts("P1 stands still")  # no full stop
    assert not lang.accepts("P1 stops.")
    assert not lang.accepts("P12 stops, and P12 stops, and P1 stands still.")  # 3 clauses
    state = lang.start
    for ch in "P1":
        state = lang.step(state, ch)
    assert lang.allowed(state) == " 2"  # the space is a real choice here
    assert not lang.step(state, "x")
    assert lang.max_chars == 2 * len("P1 stands still, not alone") + len(", and ") + 1
    with pytest.raises(ValueError):
        ClauseLanguage(['P0 says "hi"'])
    with pytest.raises(ValueError):
        ClauseLanguage([])


def _config() -> CharacterLevelParserConfig:
    return CharacterLevelParserConfig(max_consecutive_whitespaces=1, force_json_field_order=True)


def _schema_parser(select):
    schema = answer_schema([0], {0: ("still", None)}, {0: ()})
    parser = FieldLanguageParser(JsonSchemaParser(schema), RATIONALE_KEY, select)
    parser.config = _config()
    return parser


def test_field_parser_limits_only_the_rationale_and_forces_what_is_unique():
    lang = ClauseLanguage(["P0 stands still", "P0 heads for W's path"])
    seen = []

    def select(text):
        seen.append(text)
        return lang

    parser = _schema_parser(select)
    head = '{"P0":{"motion":"still","intent":"yield","with":"none"},"rationale":"'
    for ch in head:
        assert ch in parser.get_allowed_characters() or ch == '"'
        parser = parser.add_character(ch)
    assert seen == [head] and parser.in_field
    assert parser.get_allowed_characters() == "P"
    forced, parser, finished = _forced_walk(parser)
    assert forced == "P0 " and not finished  # the space is forced text, not skipped
    assert parser.get_allowed_characters() == "hs"
    with pytest.raises(ValueError):
        parser.add_character("x")
    for ch in "stands still":
        parser = parser.add_character(ch)
    assert '"' not in parser.get_allowed_characters()  # a sentence needs its full stop
    forced, parser, finished = _forced_walk(parser.add_character("."))
    # after the full stop only the closing quote and the JSON's end remain
    assert forced == '"}' and finished
    assert not parser.in_field and parser.can_end()


def test_field_parser_leaves_the_field_free_when_no_language_applies():
    parser = _schema_parser(lambda text: None)
    for ch in '{"P0":{"motion":"still","intent":"yield","with":"none"},"rationale":"':
        parser = parser.add_character(ch)
    assert not parser.in_field
    assert {"P", "x", " ", "!"} <= set(parser.get_allowed_characters())


def test_row_reading_and_the_clauses_a_row_may_use():
    prefix = (
        '{"P0":{"motion":"still","intent":"yield","with":"P1"},'
        '"P1":{"motion":"still","intent":"constant_velocity","with":"P0"},'
        '"P2":{"motion":"walking steady","intent":"rush","with":"none"},' + RATIONALE_KEY
    )
    intents, groups = row_reading(prefix, [0, 1, 2])
    assert intents == {0: "yield", 1: "constant_velocity", 2: "rush"} and groups == [[0, 1]]
    from saatt_mj.hypotheses.llm.grounding import Clause

    clauses = [
        Clause("P0 stands still"),
        Clause("P0 gave way to W, so it yields", ("intent", 0, "yield")),
        Clause("P2 heads for W's path", ("intent", 2, "constant_velocity")),
        Clause("P2 heads for W's path and may rush", ("intent", 2, "rush")),
        Clause("P0 and P1 stand face to face, a group", ("group", (0, 1))),
        Clause("P1 and P2 stand back to back, not a group", ("apart", 1, 2)),
    ]
    assert clauses_for_row(clauses, intents, groups) == [
        "P0 stands still",
        "P0 gave way to W, so it yields",
        "P2 heads for W's path and may rush",
        "P0 and P1 stand face to face, a group",
    ]
    rule = GroundedRationale(clauses, [0, 1, 2])
    lang = rule.language(prefix)
    assert lang is not None and lang.accepts("P0 gave way to W, so it yields.")
    assert rule.language(prefix) is lang  # one language per reading, built once
    assert rule.language(prefix[:-1]) is None  # not at the rationale's opener


@pytest.fixture(scope="module")
def tiny_backend_trained(tiny_backend):
    """The LLM source on the tiny random Llama (conftest), with the trained prompt."""
    from saatt_mj.hypotheses.llm import LLMSource

    return LLMSource(backend=tiny_backend, trained_prompt=True)


def _scenes_sample():
    """A few training scenes with several listed people (crowded ones first)."""
    out = []
    for seed in range(TRAIN_SEED_BASE, TRAIN_SEED_BASE + 6):
        out.extend(episode_scenes(seed))
    out.sort(key=lambda x: -len(x[1].listed))
    return out[:3] + out[len(out) // 2 : len(out) // 2 + 2]


@pytest.fixture(scope="module")
def scenes():
    out = []
    for seed in SEEDS:
        out.extend(episode_scenes(seed))
    return out


def test_every_grounded_clause_passes_the_rationale_checker(scenes):
    """The clauses come from the cues; metrics/faithful.py reads the scene its own way.
    Every clause (and so every sentence of one or two of them) must pass it."""
    n = 0
    for scene, sample in scenes:
        cues = scene_cues(scene)
        for clause in rationale_clauses(cues, sample.listed, scene):
            verdict = check_rationale(clause.text + ".", scene)
            assert verdict.faithful, (clause.text, verdict.problems)
            assert len(clause.text) <= MAX_CLAUSE_CHARS
            n += 1
    assert n > 500


def test_the_training_targets_are_sentences_of_their_rows_languages(scenes):
    """The trained model learnt compose_rationale's sentences; the grounded language of a
    row with the target's intents and groups contains them, except the known false
    clause "face to face, not a group" (see test_training), which it leaves out."""
    n = excluded = 0
    for scene, s in scenes:
        target = json.loads(s.answer)["rationale"]
        prompt = build_trained_prompt(scene)
        prefix = s.answer[: s.answer.index(RATIONALE_KEY) + len(RATIONALE_KEY)]
        lang = GroundedRationale(prompt.clauses, s.listed).language(prefix)
        assert lang is not None and lang.max_chars <= RATIONALE_MAX_CHARS
        if "face to face, not a group" in target:
            excluded += 1
            assert not lang.accepts(target)
            continue
        assert lang.accepts(target), (target, lang.clauses)
        n += 1
    assert n > 100 and excluded <= 0.03 * n


def test_the_trained_source_writes_only_grounded_faithful_rationales(tiny_backend_trained):
    """Even a randomly initialised model, on the trained prompt, can only write sentences
    of its rows' languages: every rationale passes the checker, and none falls back."""
    from saatt_mj.hypotheses.llm.grounding import row_reading

    n = 0
    for scene, s in _scenes_sample():
        result = tiny_backend_trained.generate(scene, 8, 0.7, np.random.default_rng(n))
        assert result.fallbacks == 0, result.record["errors"]
        assert result.record["rationale_rule"] == "grounded"
        prompt = build_trained_prompt(scene)
        rule = GroundedRationale(prompt.clauses, s.listed)
        for raw in result.record["raw"]:
            text = raw["text"]
            head = text[: text.index(RATIONALE_KEY) + len(RATIONALE_KEY)]
            rationale = json.loads(text)["rationale"]
            assert rule.language(head).accepts(rationale), rationale
            assert check_rationale(rationale, scene).faithful, rationale
            intents, groups = row_reading(head, s.listed)
            assert intents  # the row's reading was parsed
            n += 1
    assert n >= 10

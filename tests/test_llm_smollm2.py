"""Exactly one call through the real default model (SmolLM2-135M-Instruct, CPU)."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("transformers")

from saatt_mj.benches.llm import bench_scenes  # noqa: E402
from saatt_mj.errors import ModelError  # noqa: E402
from saatt_mj.hypotheses.llm import LLMSource, loader  # noqa: E402
from saatt_mj.types import INTENTS  # noqa: E402


def test_one_call_through_smollm2(tmp_path):
    try:
        loader.resolve_path(None)
    except ModelError as exc:  # pragma: no cover - the wheel is a dependency
        pytest.skip(str(exc))
    scene = bench_scenes(1, scenarios=("B",))[0]  # the conversing pair
    src = LLMSource(llm_cache=tmp_path)
    result = src.generate(scene, 8, 0.7, np.random.default_rng(0))
    rec = result.record
    assert result.fallbacks == 0, rec["errors"]
    assert sum(h["count"] for h in rec["hypotheses"]) == 8
    for h in result.hypotheses:
        assert [pid for pid, _ in h.intents] == [0, 1]
        assert all(i in INTENTS for _, i in h.intents)
        assert h.rationale and not h.rationale.startswith("fallback")
    for raw in rec["raw"]:
        json.loads(raw["text"])
    assert rec["prompt_tokens"] > 0 and rec["generated_tokens"] > 0 and rec["latency_s"] > 0
    assert "P0" in rec["prompt"] and "P1" in rec["prompt"]
    # the loaded model is cached per process: a second source reuses it
    assert loader.load_backend(None) is src.backend()
    # the default model is converted once to safetensors
    assert any(loader.model_dir_for(None).glob("*.safetensors"))

"""Latency of one LLM call (k hypotheses with rationales) on scenario B and C scenes.

``measure()`` returns the ``bench`` fields of issue 4: ``llm_call_p50_s``,
``llm_call_p95_s``, ``llm_tokens_per_s`` and ``llm_budget_ratio`` (p95 over the
paper's dt_min = 15 steps = 1.5 s), plus context (model, dtype, threads, calls).
``measure_section()`` (the bench's ``llm`` section) measures the suites' default model
(``--llm trained``: its prompt, answer and grounded rationale) and, beside it with the
suffix ``_base``, the few-shot base model (``--llm base``) on the same scenes.
Run it as ``python -m saatt_mj.benches.llm``.
"""

from __future__ import annotations

import json
import os
import time
from typing import Any

import numpy as np

BUDGET_S = 1.5  # dt_min = 15 control steps of 0.1 s (Table II)


def bench_scenes(n_per_scenario: int = 6, scenarios: tuple[str, ...] = ("B", "C")) -> list[Any]:
    """Scenes where SAATT would call the LLM: the wheelchair driving toward the people."""
    from saatt_mj.hypotheses.base import Scene
    from saatt_mj.scenarios import load
    from saatt_mj.types import Command
    from saatt_mj.world2d import World2D

    scenes = []
    for name in scenarios:
        spec = load(name)
        for i in range(n_per_scenario):
            seed = i // 2
            call_step = (5, 25)[i % 2]
            world = World2D()
            obs = world.reset(spec.sample(seed))
            history = [obs]
            for _ in range(call_step):
                obs = world.step(Command(a=1.0 if obs.wheelchair.v < 1.5 else 0.0, omega=0.0))
                history.append(obs)
            scenes.append(Scene(obs=obs, history=tuple(history[-30:]), seed=seed, call_index=i % 2))
    return scenes


def measure(
    n_per_scenario: int = 6,
    llm_path: str | None = None,
    llm_dtype: str = "auto",
    k: int = 8,
    temperature: float = 0.7,
    **source_options: Any,
) -> dict[str, Any]:
    """Time full calls after one warm-up call; returns the bench fields and context."""
    import torch

    from saatt_mj.hypotheses.llm import LLMSource

    src = LLMSource(llm_path=llm_path, llm_dtype=llm_dtype, **source_options)
    scenes = bench_scenes(n_per_scenario)
    t0 = time.perf_counter()
    src.warm_up(scenes[0])
    warm_s = time.perf_counter() - t0
    load_before = os.getloadavg()[0]
    lat, cpu, toks, forwards, distinct, fallbacks = [], [], [], [], [], 0
    for i, scene in enumerate(scenes):
        res = src.generate(scene, k, temperature, np.random.default_rng(1000 + i), use_cache=False)
        lat.append(res.record["latency_s"])
        cpu.append(res.record.get("cpu_s", 0.0))
        toks.append(res.record.get("generated_tokens", 0))
        forwards.append(res.record.get("forward_calls", 0))
        distinct.append(len(res.hypotheses))
        fallbacks += res.fallbacks
    lat_a = np.asarray(lat)
    p95 = float(np.percentile(lat_a, 95))
    return {
        "llm_call_p50_s": float(np.percentile(lat_a, 50)),
        "llm_call_p95_s": p95,
        "llm_tokens_per_s": float(np.sum(toks) / np.sum(lat_a)),
        "llm_budget_ratio": p95 / BUDGET_S,
        "llm_calls": len(lat),
        "llm_call_max_s": float(lat_a.max()),
        "llm_forward_passes_mean": float(np.mean(forwards)),
        "llm_distinct_hypotheses_mean": float(np.mean(distinct)),
        "llm_fallbacks": int(fallbacks),
        "llm_call_cpu_p50_s": float(np.percentile(cpu, 50)),
        "load_average_1min": [load_before, os.getloadavg()[0]],
        "llm_warmup_s": warm_s,
        "llm_model": src.model_id,
        "llm_dtype": src.dtype,
        "llm_k": k,
        "llm_temperature": temperature,
        "torch_threads": torch.get_num_threads(),
    }


BASE_FIELDS = (
    "llm_call_p50_s",
    "llm_call_p95_s",
    "llm_budget_ratio",
    "llm_forward_passes_mean",
    "llm_distinct_hypotheses_mean",
    "llm_fallbacks",
    "llm_tokens_per_s",
    "llm_model",
)
DEFAULT_LLM = "trained"  # the suites' model (eval/*.toml: llm = "trained")


def measure_section() -> dict[str, Any]:
    """The default model's figures, and the base model's with the suffix ``_base``."""
    out = measure(llm_path=DEFAULT_LLM)
    base = measure(llm_path=None)
    out.update({f"{k}_base": base[k] for k in BASE_FIELDS})
    return out


if __name__ == "__main__":
    print(json.dumps(measure_section(), indent=1))

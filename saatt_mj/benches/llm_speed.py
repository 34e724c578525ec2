"""Speed of the LLM engine: one decode step, crowd calls, calls under CPU contention.

Fields (bench sections ``llm_speed`` and ``llm_contention``):

* ``llm_forward_ms``: one decode step of one row (one new token after the fixed prefix
  and a scene, about 1400 cached tokens), warm, with the runner the engine uses (the
  lean Llama runner where it applies) and, as the engine's constrained steps do, the
  output layer for the allowed ids only (here the first tokens of the three intents;
  runner v3); median of ``steps`` steps. Next to it, measured interleaved in the same
  loop so all see the same machine load: ``llm_forward_ms_full_head`` (the same runner,
  every logit), ``llm_forward_ms_hf`` (the model's own ``transformers`` forward) and the
  CPU time of each (``*_cpu_ms``, less sensitive to other processes).
* ``llm_call_p95_s_12ped``: p95 latency of full calls (k = 8, temperature 0.7) of the
  trained adapter (the suites' model) on scenario D_crowd scenes with 12 visible
  pedestrians; ``..._12ped_base``: the same for the few-shot base model.
* ``llm_contention_ratio``: p95 latency of full calls (the trained model, the suites'
  default) on the B/C bench scenes while one
  CPU-bound process (started and stopped here) competes for the cores, over the p95
  without it, measured in alternating blocks. ``llm_contention_ratio_adaptive``: the
  same with ``adaptive_threads=True``.

Every figure comes with the 1-minute load average around it: on a shared machine the
wall-clock figures move with the load.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import statistics
import time
from typing import Any

import numpy as np

from saatt_mj.benches.llm import bench_scenes


def _busy_loop(stop_at: float) -> None:  # pragma: no cover - runs in a child process
    x = 0
    while time.time() < stop_at:
        x += 1


def crowd_scenes(n: int = 4, n_peds: int = 12, max_seed: int = 400) -> list[Any]:
    """Scenes of scenario D_crowd with ``n_peds`` pedestrians, wheelchair driving up to them."""
    from saatt_mj.hypotheses.base import Scene
    from saatt_mj.scenarios import load
    from saatt_mj.types import Command
    from saatt_mj.world2d import World2D

    spec = load("D_crowd")
    scenes = []
    for seed in range(max_seed):
        layout = spec.sample(seed)
        if len(layout.pedestrians) != n_peds:
            continue
        world = World2D()
        obs = world.reset(layout)
        history = [obs]
        for _ in range(10):
            obs = world.step(Command(a=1.0 if obs.wheelchair.v < 1.5 else 0.0, omega=0.0))
            history.append(obs)
        if len(obs.pedestrians) == n_peds:
            scenes.append(Scene(obs=obs, history=tuple(history[-30:]), seed=seed, call_index=0))
        if len(scenes) >= n:
            break
    return scenes


def forward_ms(steps: int = 20, dtype: str = "auto") -> dict[str, Any]:
    """One-row decode steps with the engine's runner and with the model's own forward
    (``dtype``: the source's ``llm_dtype``)."""
    import torch

    from saatt_mj.hypotheses.llm import LLMSource
    from saatt_mj.hypotheses.llm.engine import decoder_for, prompt_ids
    from saatt_mj.hypotheses.llm.prompt import build_prompt
    from saatt_mj.hypotheses.llm.runner import HFRunner

    src = LLMSource(llm_dtype=dtype)
    backend = src.backend()
    scene = bench_scenes(1)[0]
    prompt = build_prompt(scene)
    prefix, rest, _ = prompt_ids(backend.tokenizer, prompt.prefix_messages(), prompt.user)
    ids = prefix + rest
    engine_runner = decoder_for(backend).runner
    hf = HFRunner(backend.model, backend.tokenizer)
    runners = {"engine": engine_runner, "full_head": engine_runner, "hf": hf}
    intents = ("yield", "rush", "constant_velocity")
    first = sorted({backend.tokenizer.encode(w, add_special_tokens=False)[0] for w in intents})
    out_ids = {"engine": [[torch.tensor(first)]], "full_head": None, "hf": None}
    wall: dict[str, list[float]] = {k: [] for k in runners}
    cpu: dict[str, list[float]] = {k: [] for k in runners}
    load0 = os.getloadavg()[0]
    with torch.inference_mode():
        state = {}
        for name, r in runners.items():
            cache = r.new_cache(len(ids) + steps + 8)
            _, attn = r.forward([ids], [0], None, cache)
            state[name] = (cache, attn)
        for step in range(steps + 2):
            for name, r in runners.items():
                cache, attn = state[name]
                t0, c0 = time.perf_counter(), time.process_time()
                _, attn = r.forward(
                    [[ids[step % len(ids)]]], [len(ids) + step], attn, cache, None, out_ids[name]
                )
                if step >= 2:  # two warm-up steps
                    wall[name].append(time.perf_counter() - t0)
                    cpu[name].append(time.process_time() - c0)
                state[name] = (cache, attn)
    med = {k: 1000.0 * statistics.median(v) for k, v in wall.items()}
    med_cpu = {k: 1000.0 * statistics.median(v) for k, v in cpu.items()}
    return {
        "llm_forward_ms": round(med["engine"], 2),
        "llm_forward_cpu_ms": round(med_cpu["engine"], 2),
        "llm_forward_ms_full_head": round(med["full_head"], 2),
        "llm_forward_cpu_ms_full_head": round(med_cpu["full_head"], 2),
        "llm_forward_ms_hf": round(med["hf"], 2),
        "llm_forward_cpu_ms_hf": round(med_cpu["hf"], 2),
        "llm_forward_min_ms": round(1000.0 * min(wall["engine"]), 2),
        "llm_forward_min_ms_hf": round(1000.0 * min(wall["hf"]), 2),
        "llm_runner": getattr(engine_runner, "name", "?"),
        "llm_forward_dtype": src.dtype,
        "llm_forward_cached_tokens": len(ids),
        "llm_forward_load_average_1min": [load0, os.getloadavg()[0]],
        "torch_threads": torch.get_num_threads(),
    }


def _calls(src: Any, scenes: list[Any], seed0: int) -> list[dict[str, Any]]:
    out = []
    for i, scene in enumerate(scenes):
        res = src.generate(scene, 8, 0.7, np.random.default_rng(seed0 + i), use_cache=False)
        out.append(res.record)
    return out


def crowd_p95(
    n: int = 4, llm: str = "trained", suffix: str = "", dtype: str = "auto"
) -> dict[str, Any]:
    """Full calls of model ``llm`` (the suites' trained adapter by default) on
    12-pedestrian crowd scenes; field names end in ``_12ped`` + ``suffix``."""
    from saatt_mj.hypotheses.llm import LLMSource

    src = LLMSource(llm_path=llm, llm_dtype=dtype)
    scenes = crowd_scenes(n)
    if not scenes:
        raise RuntimeError("no D_crowd layout with 12 visible pedestrians in seeds 0-399")
    src.warm_up(scenes[0])
    load0 = os.getloadavg()[0]
    recs = _calls(src, scenes, 2000)
    lat = np.array([r["latency_s"] for r in recs])
    figures = {
        "llm_call_p95_s_12ped": round(float(np.percentile(lat, 95)), 3),
        "llm_call_p50_s_12ped": round(float(np.percentile(lat, 50)), 3),
        "llm_forward_passes_mean_12ped": float(np.mean([r["forward_calls"] for r in recs])),
        "llm_prompt_tokens_mean_12ped": float(np.mean([r["prompt_tokens"] for r in recs])),
        "llm_calls_12ped": len(recs),
        "llm_dtype_12ped": src.dtype,
        "llm_12ped_load_average_1min": [load0, os.getloadavg()[0]],
    }
    return {k + suffix: v for k, v in figures.items()}


def measure_speed() -> dict[str, Any]:
    """The ``llm_speed`` section: forward step and crowd calls."""
    return {**forward_ms(), **crowd_p95(), **crowd_p95(llm="base", suffix="_base")}


def contention_ratio(
    n_calls: int = 6,
    blocks: int = 2,
    adaptive: tuple[bool, ...] = (False, True),
    llm: str | None = "trained",
) -> dict[str, Any]:
    """p95 of calls with one competing CPU-bound process over p95 without (alternating)."""
    from saatt_mj.hypotheses.llm import LLMSource

    scenes = bench_scenes(max(1, n_calls // 2))
    out: dict[str, Any] = {"llm_contention_load_average_1min": [os.getloadavg()[0]]}
    ctx = mp.get_context("spawn")
    for adapt in adaptive:
        src = LLMSource(llm_path=llm, adaptive_threads=adapt)
        src.warm_up(scenes[0])
        lat: dict[bool, list[float]] = {False: [], True: []}
        for block in range(2 * blocks):
            busy = block % 2 == 1
            proc = None
            if busy:
                proc = ctx.Process(target=_busy_loop, args=(time.time() + 600.0,), daemon=True)
                proc.start()
                time.sleep(0.5)
            try:
                recs = _calls(src, scenes, 3000 + 100 * block)
            finally:
                if proc is not None:
                    proc.terminate()
                    proc.join(5.0)
            lat[busy] += [r["latency_s"] for r in recs]
        p_quiet = float(np.percentile(lat[False], 95))
        p_busy = float(np.percentile(lat[True], 95))
        tag = "_adaptive" if adapt else ""
        out[f"llm_contention_ratio{tag}"] = round(p_busy / p_quiet, 3)
        out[f"llm_contention_p95_quiet_s{tag}"] = round(p_quiet, 3)
        out[f"llm_contention_p95_busy_s{tag}"] = round(p_busy, 3)
    out["llm_contention_load_average_1min"].append(os.getloadavg()[0])
    return out


if __name__ == "__main__":
    print(json.dumps({**measure_speed(), **contention_ratio()}, indent=1))

"""``ray_throughput_ratio``: episodes/s through Ray (2 CPUs) over the local runner (2 workers).

The same episodes both ways: the 2D world with the heuristic source, scenarios A, B, C,
every built-in method, seeds 0-4 (60 episodes), no recordings, no report. Each way runs
``run_suite`` into a fresh directory (the driver writes every episode either way):

* local: ``run_suite(..., workers=2)``: two spawned worker processes, their start included
  (the local runner starts them for every run);
* ray: ``run_suite(..., executor=RayExecutor())`` on a private Ray of 2 CPUs started
  before the clock (a cluster is started once per session or sweep; its start is
  ``ray_start_s``); the Ray workers' first episode (imports, building the world) is timed.

Two rounds, local then ray each time. ``ray_throughput_ratio`` compares the first round,
where both start cold (fresh local processes; Ray workers that have not yet imported
the project): ray episodes/s over local episodes/s, target >= 0.9. In the second round
the Ray workers are warm, as in a sweep's later points (``ray_throughput_ratio_warm``).
Also ``ray_episodes_per_s``, ``local_episodes_per_s`` (first round) and ``ray_start_s``.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any


def measure(rounds: int = 2, seeds: str = "0-4") -> dict[str, Any]:
    import ray

    from saatt_mj.eval.executors_ray import RayExecutor, start_local_ray
    from saatt_mj.eval.runner import run_suite
    from saatt_mj.eval.suite import load_suite, resolve

    cfg = resolve(
        load_suite("paper"),
        backend="2d",
        hypotheses="heuristic",
        scenarios="A,B,C",
        seeds=seeds,
        record=False,
    )
    n = len(cfg.episodes())
    started_here = not ray.is_initialized()
    t0 = time.perf_counter()
    if started_here:
        start_local_ray(2)
    ray_start = time.perf_counter() - t0
    walls: dict[str, list[float]] = {"local": [], "ray": []}
    try:
        with tempfile.TemporaryDirectory(prefix="bench_ray_") as tmp:
            for i in range(rounds):
                for way in ("local", "ray"):
                    out = Path(tmp) / f"{way}{i}"
                    t = time.perf_counter()
                    if way == "local":
                        res = run_suite(cfg, out, workers=2, progress=False)
                    else:
                        res = run_suite(cfg, out, progress=False, executor=RayExecutor())
                    walls[way].append(time.perf_counter() - t)
                    if res.done != n or res.errors:
                        raise RuntimeError(f"{way}: {res.done}/{n} episodes, {res.errors[:2]}")
    finally:
        if started_here:
            ray.shutdown()
    local, remote = walls["local"], walls["ray"]
    out_fields = {
        "ray_throughput_ratio": round(local[0] / remote[0], 3),
        "ray_episodes_per_s": round(n / remote[0], 2),
        "local_episodes_per_s": round(n / local[0], 2),
        "ray_start_s": round(ray_start, 1),
    }
    if rounds > 1:
        out_fields["ray_throughput_ratio_warm"] = round(min(local[1:]) / min(remote[1:]), 3)
    return out_fields

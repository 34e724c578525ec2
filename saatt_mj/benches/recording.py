"""Recording overhead: episode wall time with an :class:`EpisodeRecorder` / without.

``measure()`` runs a few 2D episodes of SAATT (heuristic hypotheses, so no model is
needed) with and without recording, interleaved and repeated, and compares the medians.
Rerun's one-time start-up cost in a process (importing its encoders, about 0.2-0.5 s) is
paid once by a warm-up episode before timing and reported on its own as
``recording_first_write_s``. ``python -m saatt_mj.benches.recording [--all-methods]
[--mujoco]`` prints the JSON.
"""

from __future__ import annotations

import json
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from saatt_mj.episode import run_episode
from saatt_mj.params import Params
from saatt_mj.recording import EpisodeRecorder, recording_path


def _make_method(name: str, params: Params) -> Any:
    from saatt_mj import registry
    from saatt_mj.hypotheses import make_source

    entry = registry.method(name)
    return entry.make(params, make_source("heuristic") if entry.uses_hypotheses else None)


def measure(
    scenarios: tuple[str, ...] = ("B", "C"),
    seeds: tuple[int, ...] = (0, 1),
    method: str = "saatt",
    repeats: int = 5,
    params: Params | None = None,
    backend: str = "2d",
) -> dict[str, Any]:
    """Wall time of 2D episodes with recording / without.

    Each episode runs back to back with and without a recorder (alternating which goes
    first), ``repeats`` times. The headline ``recording_overhead_ratio`` is the sum over
    the episodes of their median wall time with recording over the same without (the
    medians make it robust to other load on a shared machine);
    ``recording_overhead_ratio_cpu`` is the ratio of process CPU time. Returns a dict of
    ``recording_*`` fields.
    """
    from saatt_mj import scenarios as scen
    from saatt_mj.worlds import make_world

    params = params or Params()
    worlds: dict[bool, Any] = {}  # one world per arm, reused as the runner does
    layouts = [scen.load(s).sample(seed) for s in scenarios for seed in seeds]

    cpu: dict[bool, list[float]] = {True: [], False: []}

    def episode(layout: Any, rec_path: Path | None) -> float:
        observer = EpisodeRecorder(rec_path, backend, params) if rec_path is not None else None
        world = worlds.get(rec_path is not None)
        if world is None:
            world = worlds[rec_path is not None] = make_world(backend, params)
        t0, c0 = time.perf_counter(), time.process_time()
        run_episode(world, _make_method(method, params), layout, params, observer)
        cpu[rec_path is not None].append(time.process_time() - c0)
        return time.perf_counter() - t0

    with tempfile.TemporaryDirectory(prefix="saatt_rec_bench_") as tmp:
        out = Path(tmp)
        warm = out / "recordings" / "warmup.rrd"  # also writes the run's layout.rbl once
        t0 = time.perf_counter()
        episode(layouts[0], warm)
        first = time.perf_counter() - t0
        base = episode(layouts[0], None)  # warm the method's own caches as well
        for i, layout in enumerate(layouts[1:]):  # and every layout once in both arms
            episode(layout, warm.with_name(f"warmup{i}.rrd"))
            episode(layout, None)
        cpu[True].clear()
        cpu[False].clear()
        ratios: list[float] = []
        with_s: list[float] = []
        without_s: list[float] = []
        per_with: list[list[float]] = [[] for _ in layouts]
        per_without: list[list[float]] = [[] for _ in layouts]
        sizes: list[int] = []
        for rep in range(repeats):
            for i, layout in enumerate(layouts):
                # a fresh file each time, as in a run (replacing a file costs extra)
                path = recording_path(out, layout.scenario, method, layout.seed)
                path = path.with_name(f"{path.stem}_r{rep}.rrd")
                if (rep + i) % 2 == 0:
                    w = episode(layout, path)
                    wo = episode(layout, None)
                else:
                    wo = episode(layout, None)
                    w = episode(layout, path)
                with_s.append(w)
                without_s.append(wo)
                per_with[i].append(w)
                per_without[i].append(wo)
                ratios.append(w / wo)
                sizes.append(path.stat().st_size)
    n = len(layouts)
    out_fields = {
        # each episode's median wall time with recording, summed, over the same without
        "recording_overhead_ratio": round(
            sum(statistics.median(v) for v in per_with)
            / sum(statistics.median(v) for v in per_without),
            3,
        ),
        "recording_overhead_ratio_paired_median": round(statistics.median(ratios), 3),
        "recording_overhead_ratio_of_totals": round(sum(with_s) / sum(without_s), 3),
        # the same ratio in process CPU time: what the recording costs, whatever else
        # runs on the machine
        "recording_overhead_ratio_cpu": round(sum(cpu[True]) / sum(cpu[False]), 3),
        "recording_episode_wall_s_with": round(statistics.median(with_s), 4),
        "recording_episode_wall_s_without": round(statistics.median(without_s), 4),
        "recording_ms_per_episode": round(
            1000 * statistics.median(w - wo for w, wo in zip(with_s, without_s, strict=True)), 2
        ),
        "recording_first_write_s": round(first - base, 3),
        "recording_bytes_per_episode": int(statistics.mean(sizes)) if sizes else 0,
        "recording_bench_episodes": [f"{lay.scenario}_{method}_{lay.seed}" for lay in layouts],
        "recording_bench_pairs": repeats * n,
        "recording_bench_backend": backend,
    }
    for world in worlds.values():
        world.close()
    return out_fields


def measure_mujoco(repeats: int = 3) -> dict[str, Any]:
    """The headline ratio on the MuJoCo world (B and C, seed 0): the paper's setting."""
    r = measure(seeds=(0,), repeats=repeats, backend="mujoco")
    return {
        "recording_overhead_ratio_mujoco": r["recording_overhead_ratio"],
        "recording_ms_per_episode_mujoco": r["recording_ms_per_episode"],
        "recording_episode_wall_s_without_mujoco": r["recording_episode_wall_s_without"],
    }


def measure_all_methods(repeats: int = 3) -> dict[str, Any]:
    """The same ratio for each of the four methods (B and C, seed 0): the baselines'
    2D episodes take a few milliseconds, so a recording's fixed cost weighs more there."""
    out: dict[str, Any] = {}
    for method in ("saatt", "ablation", "astar", "sfm"):
        r = measure(seeds=(0,), method=method, repeats=repeats)
        out[f"recording_overhead_ratio_{method}"] = r["recording_overhead_ratio"]
        out[f"recording_ms_per_episode_{method}"] = r["recording_ms_per_episode"]
        out[f"recording_episode_wall_s_without_{method}"] = r["recording_episode_wall_s_without"]
    return out


if __name__ == "__main__":
    import sys

    fields = measure()
    if "--all-methods" in sys.argv[1:]:
        fields.update(measure_all_methods())
    if "--mujoco" in sys.argv[1:]:
        fields.update(measure_mujoco())
    print(json.dumps(fields, indent=2))

"""Benchmarks: ``python -m saatt_mj.bench`` prints one JSON object.

Fields (each issue names its own): ``world2d_episode_rtf`` (simulated s per wall s,
A* in scenario C, median of episodes), ``saatt_step_ms`` (median wall time of one SAATT
control step with the heuristic source, rollouts included), the MuJoCo, LLM and
recording figures, and ``paper_suite_wall_s`` with ``--suite-timing``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
import traceback
from collections.abc import Callable
from typing import Any

import numpy as np

from saatt_mj.eval.episode import run_episode
from saatt_mj.hypotheses import make_source
from saatt_mj.nav import make_method
from saatt_mj.params import Params
from saatt_mj.scenarios import load
from saatt_mj.world2d import World2D


def world2d_rtf(episodes: int = 7) -> dict[str, float]:
    """A* in scenario C on the 2D world: median simulated seconds per wall second."""
    params, spec = Params(), load("C")
    rtfs = []
    for seed in range(episodes):
        started = time.perf_counter()
        result = run_episode(
            World2D(params.env), make_method("astar", params), spec.sample(seed), params
        )
        rtfs.append(result.trajectory.t[-1] / (time.perf_counter() - started))
    return {"world2d_episode_rtf": round(statistics.median(rtfs), 1)}


def saatt_step(episodes: int = 3) -> dict[str, float]:
    """Median wall time (ms) of one SAATT step (heuristic source) in scenarios B and C."""
    params = Params()
    times = []
    for name in ("B", "C"):
        spec = load(name)
        for seed in range(episodes):
            method = make_method("saatt", params, make_source("heuristic"))
            world = World2D(params.env)
            layout = spec.sample(seed)
            obs = world.reset(layout)
            method.reset(layout, np.random.default_rng(seed))
            for _ in range(60):
                started = time.perf_counter()
                command, _ = method.act(obs)
                times.append((time.perf_counter() - started) * 1000.0)
                obs = world.step(command)
    return {
        "saatt_step_ms": round(statistics.median(times), 3),
        "saatt_step_p95_ms": round(sorted(times)[int(0.95 * len(times))], 3),
    }


def _physics() -> dict[str, Any]:
    from saatt_mj.physics.bench import measure

    return measure()


def _llm() -> dict[str, Any]:
    from saatt_mj.hypotheses.llm.bench import measure

    return measure()


def _recording() -> dict[str, Any]:
    from saatt_mj.recording.bench import measure, measure_mujoco

    return {**measure(), **measure_mujoco()}


def _pedestrian_ik() -> dict[str, Any]:
    from saatt_mj.pedestrians.bench import measure_ped_ik

    return measure_ped_ik()


def _suite_timing() -> dict[str, Any]:
    from saatt_mj.eval.timing import paper_suite_wall_s

    return {"paper_suite_wall_s": round(paper_suite_wall_s(), 1)}


SECTIONS: dict[str, Callable[[], dict[str, Any]]] = {
    "world2d": world2d_rtf,
    "saatt": saatt_step,
    "physics": _physics,
    "llm": _llm,
    "recording": _recording,
    "pedestrian_ik": _pedestrian_ik,
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m saatt_mj.bench",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--only", default="", help=f"comma-separated sections of {sorted(SECTIONS)}"
    )
    parser.add_argument(
        "--suite-timing",
        action="store_true",
        help="also run the full paper suite once and report paper_suite_wall_s",
    )
    args = parser.parse_args(argv)
    chosen = [s for s in args.only.split(",") if s] or list(SECTIONS)
    unknown = sorted(set(chosen) - set(SECTIONS))
    if unknown:
        parser.error(f"unknown section(s) {unknown}; valid: {sorted(SECTIONS)}")
    sections = {name: SECTIONS[name] for name in chosen}
    if args.suite_timing:
        sections["suite_timing"] = _suite_timing
    out: dict[str, Any] = {}
    for name, fn in sections.items():
        try:
            out.update(fn())
        except Exception as exc:  # a broken section is reported, the others still run
            out[f"{name}_error"] = f"{type(exc).__name__}: {exc}"
            traceback.print_exc(file=sys.stderr)
    print(json.dumps(out, indent=2, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""``python -m saatt_mj.bench`` (or ``python -m saatt_mj.benches``) prints one JSON object.

Sections (``--only`` picks some; all run by default) and their fields:

  world2d        world2d_episode_rtf: simulated s per wall s, A* in scenario C (median)
  saatt          saatt_step_ms: one SAATT control step, heuristic source, rollouts included
  physics        mujoco_raw_steps_per_s, mujoco_task_steps_per_s, mujoco_overhead_ratio,
                 mujoco_world_step_ratio(_B, _C), mujoco_episode_rtf; _rest_start: raw
                 stepping from rest, the earlier definition (saatt_mj/benches/physics.py)
  llm            llm_call_p50_s, llm_call_p95_s, llm_tokens_per_s, llm_budget_ratio (the
                 suites' trained model; _base: the few-shot base model, same scenes)
  llm_speed      llm_forward_ms (one decode step of 1 row, warm, output layer for 3 ids;
                 _full_head: every logit; _hf: the model's own forward; interleaved),
                 llm_call_p95_s_12ped (D_crowd, 12 pedestrians)
  llm_contention llm_contention_ratio: call p95 with one competing CPU-bound process
                 over p95 without (the bench starts and stops it); _adaptive likewise
  recording      recording_overhead_ratio(_cpu), recording_ms_per_episode,
                 recording_first_write_s, and the same on MuJoCo
  pedestrian_ik  ped_ik_ms: posing one articulated pedestrian for one control step
  ray            ray_throughput_ratio: episodes/s through Ray (2 CPUs) / local runner (2
                 workers), same 60 2D episodes; ray_episodes_per_s, local_episodes_per_s
  --suite-timing paper_suite_wall_s: the whole paper suite as `make eval` runs it (minutes)

A section that fails is reported as ``<section>_error`` and the others still run. Each
module's docstring (saatt_mj/benches/<section>.py) says exactly how it measures.
"""

from __future__ import annotations

import argparse
import json
import sys
import traceback
from collections.abc import Callable
from typing import Any

from saatt_mj.benches.world2d import saatt_step, world2d_rtf


def _physics() -> dict[str, Any]:
    from saatt_mj.benches.physics import measure

    return measure()


def _llm() -> dict[str, Any]:
    from saatt_mj.benches.llm import measure_section

    return measure_section()


def _llm_speed() -> dict[str, Any]:
    from saatt_mj.benches.llm_speed import measure_speed

    return measure_speed()


def _llm_contention() -> dict[str, Any]:
    from saatt_mj.benches.llm_speed import contention_ratio

    return contention_ratio()


def _recording() -> dict[str, Any]:
    from saatt_mj.benches.recording import measure, measure_mujoco

    return {**measure(), **measure_mujoco()}


def _pedestrian_ik() -> dict[str, Any]:
    from saatt_mj.benches.pedestrian_ik import measure_ped_ik

    return measure_ped_ik()


def _ray() -> dict[str, Any]:
    from saatt_mj.benches.ray_throughput import measure

    return measure()


def _suite_timing() -> dict[str, Any]:
    from saatt_mj.benches.suite_timing import paper_suite_wall_s

    return {"paper_suite_wall_s": round(paper_suite_wall_s(), 1)}


SECTIONS: dict[str, Callable[[], dict[str, Any]]] = {
    "world2d": world2d_rtf,
    "saatt": saatt_step,
    "physics": _physics,
    "llm": _llm,
    "llm_speed": _llm_speed,
    "llm_contention": _llm_contention,
    "recording": _recording,
    "pedestrian_ik": _pedestrian_ik,
    "ray": _ray,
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

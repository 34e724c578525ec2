"""Running a sweep: every point a normal run directory, resumable point by point.

``OUT/sweep.json`` lists the points (name, overrides, run directory, config hash);
``OUT/points/<point>/`` is an ordinary run directory (episodes.csv, run.json, ...), so
``python -m saatt_mj.eval --report-only OUT/points/<point>`` and ``view`` work on it. A
point whose directory holds a run is resumed (its configuration must match, as with
``--resume``); a complete one runs nothing. One executor serves every point, so a Ray
session (and its workers' loaded models) is started once per sweep.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from saatt_mj.eval.executors import Executor
from saatt_mj.eval.store import write_json
from saatt_mj.sweep.spec import Point, Sweep

POINTS_DIR = "points"


@dataclass
class SweepOutcome:
    """What a sweep did: points complete, interrupted, errors per point, wall time (s)."""

    points: int
    complete: int = 0
    interrupted: bool = False
    wall_s: float = 0.0
    errors: dict[str, int] = field(default_factory=dict)


def point_dir(out: Path, point: Point) -> Path:
    return Path(out) / POINTS_DIR / point.name


def write_manifest(sweep: Sweep, out: Path, flags: dict[str, Any]) -> Path:
    """``OUT/sweep.json``: the sweep's source, flags and every point's overrides and hash."""
    points = []
    for pt in sweep.points:
        cfg = sweep.config(pt, **flags)
        points.append(
            {
                "name": pt.name,
                "values": pt.values,
                "dir": str(Path(POINTS_DIR) / pt.name),
                "config_hash": cfg.config_hash(),
            }
        )
    path = Path(out) / "sweep.json"
    write_json(
        path,
        {
            "name": sweep.name,
            "source": sweep.source,
            "description": sweep.description,
            "mode": sweep.mode,
            "parameters": sweep.parameters,
            "base_values": sweep.base_values(),
            "flags": {k: v for k, v in flags.items() if v is not None},
            "points": points,
        },
    )
    return path


def run_sweep(
    sweep: Sweep,
    out: Path,
    executor: Executor,
    *,
    flags: dict[str, Any] | None = None,
    progress: bool = True,
) -> SweepOutcome:
    """Run every point of ``sweep`` not yet complete under ``out`` with ``executor``."""
    from saatt_mj.eval.runner import run_suite

    flags = dict(flags or {})
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_manifest(sweep, out, flags)
    result = SweepOutcome(points=len(sweep.points))
    started = time.perf_counter()
    for i, pt in enumerate(sweep.points, 1):
        cfg = sweep.config(pt, **flags)
        print(f"sweep {sweep.name}: point {i}/{len(sweep.points)} {pt.name}", file=sys.stderr)
        outcome = run_suite(
            cfg, point_dir(out, pt), resume=True, progress=progress, executor=executor
        )
        if outcome.errors:
            result.errors[pt.name] = len(outcome.errors)
        if outcome.interrupted:
            result.interrupted = True
            break
        result.complete += 1
    result.wall_s = time.perf_counter() - started
    return result

"""Running a sweep: every point a normal run directory, resumable point by point.

``OUT/sweep.json`` lists the points (name, overrides, run directory, config hash);
``OUT/points/<point>/`` is an ordinary run directory (episodes.csv, run.json, ...), so
``python -m saatt_mj.eval --report-only OUT/points/<point>`` and ``view`` work on it. A
point whose directory holds a run is resumed (its configuration must match, as with
``--resume``); a complete one runs nothing. One executor serves every point, so a Ray
session (and its workers' loaded models) is started once per sweep.
"""

from __future__ import annotations

import signal
import sys
import threading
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
    points_at_once: int = 1,
) -> SweepOutcome:
    """Run every point of ``sweep`` not yet complete under ``out`` with ``executor``.

    ``points_at_once`` > 1 runs that many points concurrently (threads, each its own run
    directory and driver) so a cluster larger than one point's episodes stays busy;
    Ctrl-C then stops them all (finished episodes are kept, as in one run).
    """
    flags = dict(flags or {})
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_manifest(sweep, out, flags)
    result = SweepOutcome(points=len(sweep.points))
    started = time.perf_counter()
    if points_at_once <= 1:
        _sequential(sweep, out, executor, flags, progress, result)
    else:
        _concurrent(sweep, out, executor, flags, points_at_once, result)
    result.wall_s = time.perf_counter() - started
    return result


def _record(result: SweepOutcome, pt: Point, outcome: Any) -> None:
    if outcome.errors:
        result.errors[pt.name] = len(outcome.errors)
    if outcome.interrupted:
        result.interrupted = True
    else:
        result.complete += 1


def _sequential(
    sweep: Sweep,
    out: Path,
    executor: Executor,
    flags: dict[str, Any],
    progress: bool,
    result: SweepOutcome,
) -> None:
    from saatt_mj.eval.runner import run_suite

    for i, pt in enumerate(sweep.points, 1):
        cfg = sweep.config(pt, **flags)
        print(f"sweep {sweep.name}: point {i}/{len(sweep.points)} {pt.name}", file=sys.stderr)
        outcome = run_suite(
            cfg, point_dir(out, pt), resume=True, progress=progress, executor=executor
        )
        _record(result, pt, outcome)
        if outcome.interrupted:
            return


def _concurrent(
    sweep: Sweep,
    out: Path,
    executor: Executor,
    flags: dict[str, Any],
    n: int,
    result: SweepOutcome,
) -> None:
    from concurrent.futures import ThreadPoolExecutor, as_completed

    from saatt_mj.eval.runner import run_suite

    stop = threading.Event()

    def one(pt: Point) -> Any:
        if stop.is_set():
            return None
        cfg = sweep.config(pt, **flags)
        return run_suite(
            cfg, point_dir(out, pt), resume=True, progress=False, executor=executor, stop=stop
        )

    def on_sigint(signum: int, frame: Any) -> None:
        if stop.is_set():
            raise KeyboardInterrupt
        stop.set()
        print("\ninterrupt: stopping every point after writing finished episodes", file=sys.stderr)

    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, on_sigint) if main else None
    failure: BaseException | None = None
    try:
        with ThreadPoolExecutor(max_workers=n, thread_name_prefix="sweep-point") as pool:
            futures = {pool.submit(one, pt): pt for pt in sweep.points}
            for done, fut in enumerate(as_completed(futures), 1):
                pt = futures[fut]
                try:
                    outcome = fut.result()
                except BaseException as exc:  # noqa: BLE001 - the others stop, then it is raised
                    stop.set()
                    failure = failure or exc
                    continue
                if outcome is None:
                    result.interrupted = True
                    continue
                _record(result, pt, outcome)
                print(
                    f"sweep {sweep.name}: {done}/{len(sweep.points)} points done ({pt.name}: "
                    f"{outcome.done}/{outcome.total} episodes)",
                    file=sys.stderr,
                )
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
    if failure is not None:
        raise failure

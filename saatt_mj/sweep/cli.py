"""``python -m saatt_mj.sweep SWEEP.toml``: run a parameter sweep, write sensitivity.md."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from saatt_mj.errors import ConfigError, SaattError

EPILOG = """\
examples:
  python -m saatt_mj.sweep sweeps/quick.toml                 2D, heuristic, under a minute
  python -m saatt_mj.sweep sweeps/table2.toml --executor ray --ray-address auto
  python -m saatt_mj.sweep sweeps/table2.toml --only trigger.d_risk_m,planner.d_stop_m
  python -m saatt_mj.sweep sweeps/quick.toml --report-only   redo sensitivity.md and figures

output (DIR, default runs/sweep_<name>): sweep.json, points/<point>/ (a run directory
each), sensitivity.md, sensitivity.json, figures/sens_<parameter>.png|pdf.
Exit codes: 0 done, 1 failure, 2 bad input, 130 interrupted (run again to resume).
"""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m saatt_mj.sweep",
        description=(
            "Run a parameter sweep (a base suite plus parameter overrides; each point a normal, "
            "resumable run directory) and report how each metric and each Table I cell "
            "responds to each parameter."
        ),
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("sweep", metavar="SWEEP.toml", help="sweep file (sweeps/*.toml)")
    p.add_argument("--out", metavar="DIR", help="output directory (default: runs/sweep_<name>)")
    p.add_argument(
        "--executor",
        choices=("local", "ray"),
        default="local",
        help="where episodes run: local worker processes or Ray tasks (docs/scale.md); one "
        "executor serves every point",
    )
    p.add_argument(
        "--ray-address",
        metavar="auto|HOST:PORT",
        help="with --executor ray: join this cluster instead of a private Ray on 127.0.0.1",
    )
    p.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="local worker processes, or the CPUs of a private Ray (default: the cores)",
    )
    p.add_argument(
        "--points-at-once",
        type=int,
        default=1,
        metavar="N",
        help="run N points concurrently (for a cluster larger than one point; default 1)",
    )
    for flag in ("backend", "scenarios", "methods", "seeds", "hypotheses"):
        p.add_argument(f"--{flag}", metavar="VALUE", help=f"override the sweep's {flag}")
    p.add_argument(
        "--only",
        metavar="LIST",
        help="comma list of the sweep's parameters: run only their points (and the base)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-report", action="store_true", help="run points only")
    p.add_argument(
        "--report-only", action="store_true", help="rewrite sensitivity.md from finished points"
    )
    return p


def _error(msg: str) -> int:
    print(f"error: {msg}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        from saatt_mj.eval.cli import check_out_dir
        from saatt_mj.eval.executors import make_executor
        from saatt_mj.sweep.spec import load_sweep

        check_out_dir(args.out)
        if args.ray_address is not None and args.executor != "ray":
            raise ConfigError("--ray-address only works with --executor ray")
        if args.points_at_once < 1:
            raise ConfigError(f"--points-at-once must be >= 1, got {args.points_at_once}")
        if args.workers is not None and args.workers < 0:
            raise ConfigError(f"--workers must be >= 0, got {args.workers}")
        sweep = load_sweep(args.sweep)
        if args.only:
            keep = [k.strip() for k in args.only.split(",") if k.strip()]
            unknown = [k for k in keep if k not in sweep.parameters]
            if unknown:
                raise ConfigError(
                    f"--only: {unknown} not varied by the sweep; it varies {sweep.parameters}"
                )
            sweep.points = [
                pt for pt in sweep.points if not pt.values or set(pt.values) & set(keep)
            ]
            sweep.parameters = [k for k in sweep.parameters if k in keep]
        flags = {
            k: getattr(args, k) for k in ("backend", "scenarios", "methods", "seeds", "hypotheses")
        }
        for pt in sweep.points:  # the overrides must fit every point before anything runs
            try:
                sweep.config(pt, **flags)
            except ConfigError as exc:
                raise ConfigError(f"point {pt.name}: {exc}") from exc
        out = Path(args.out) if args.out else Path("runs") / f"sweep_{sweep.name}"
    except SaattError as exc:
        return _error(str(exc))
    if not args.report_only:
        from saatt_mj.eval.executors import WorkerInitError
        from saatt_mj.sweep.run import run_sweep

        executor = None
        try:
            executor = make_executor(args.workers, args.executor, args.ray_address)
            result = run_sweep(
                sweep,
                out,
                executor,
                flags=flags,
                progress=not args.no_progress,
                points_at_once=args.points_at_once,
            )
        except WorkerInitError as exc:
            print(f"error: a worker could not start: {exc}", file=sys.stderr)
            return 2 if exc.is_config else 1
        except SaattError as exc:
            return _error(str(exc))
        finally:
            if executor is not None and hasattr(executor, "close"):
                executor.close()
        print(
            f"sweep {sweep.name}: {result.complete}/{result.points} points complete in {out} "
            f"({result.wall_s:.1f} s)",
            file=sys.stderr,
        )
        if result.errors:
            print(f"episodes that raised, per point: {result.errors}", file=sys.stderr)
        if result.interrupted:
            print("interrupted: run the same command again to resume", file=sys.stderr)
            return 130
        if args.no_report:
            return 0
    try:
        from saatt_mj.sweep.sensitivity import write_sensitivity

        paths = write_sensitivity(sweep, out, flags)
    except SaattError as exc:
        return _error(str(exc))
    print(
        f"wrote {', '.join(str(p) for p in paths[:2])} and {len(paths) - 2} figure files",
        file=sys.stderr,
    )
    return 0

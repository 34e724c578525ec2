"""``python -m saatt_mj.eval``: run a suite; write stats.json, report.md, table.tex, figures."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from saatt_mj.errors import ConfigError, SaattError
from saatt_mj.eval.selection import add_selection_flags, choices, selection
from saatt_mj.limits import WORKERS_PER_CORE

EPILOG = """\
examples:
  python -m saatt_mj.eval                          the paper suite (360 episodes, MuJoCo, LLM)
  python -m saatt_mj.eval --suite quick            3 seeds, for a first look
  python -m saatt_mj.eval --backend 2d --hypotheses heuristic --seeds 0-29 --out runs/paper2d
  python -m saatt_mj.eval --out runs/paper --resume       finish an interrupted run
  python -m saatt_mj.eval --executor ray --ray-address auto   on a Ray cluster (docs/scale.md)
  python -m saatt_mj.eval --report-only runs/paper        redo stats, report and figures

output (DIR): episodes.csv (one row per episode), trajectories/<scenario>_<method>_<seed>.npz,
decisions/<scenario>_<method>_<seed>.jsonl, recordings/*.rrd, run.json, stats.json, report.md,
table.tex, figures/*.png|pdf.  Exit codes: 0 done, 1 failure, 2 bad input, 130 interrupted.
"""


def build_parser() -> argparse.ArgumentParser:
    c = choices()
    p = argparse.ArgumentParser(
        prog="python -m saatt_mj.eval",
        description=(
            "Run an evaluation suite (scenarios x methods x seeds) in parallel, resumably, and "
            "report the SAATT Nav paper's metrics, statistics (Shapiro-Wilk, Friedman, Conover "
            "post-hoc with Holm adjustment, Cochran's Q), Table I, and figures. Flags override "
            "the suite file."
        ),
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_selection_flags(p, c)
    p.add_argument(
        "--backend",
        metavar="NAME",
        help=f"world: {c['backends']} (mujoco: physics; 2d: the paper's kinematic world; "
        "2d-calibrated: 2d with the drive response fitted to mujoco)",
    )
    p.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="parallel worker processes (default: the core count; 0: run in this process)",
    )
    p.add_argument(
        "--executor",
        choices=("local", "ray"),
        default="local",
        help="where episodes run: local worker processes, or Ray tasks (a private Ray on this "
        "machine, or the cluster of --ray-address; docs/scale.md). Not part of the "
        "configuration: local and ray runs resume each other",
    )
    p.add_argument(
        "--ray-address",
        metavar="auto|HOST:PORT",
        help="with --executor ray: join this Ray cluster (started with `ray start`) instead of "
        "a private local Ray (which listens on 127.0.0.1 only)",
    )
    p.add_argument("--out", metavar="DIR", help="run directory (default: runs/<suite>)")
    p.add_argument(
        "--resume",
        action="store_true",
        help="finish an interrupted run in --out (refused if its configuration differs)",
    )
    p.add_argument(
        "--retry-errors",
        action="store_true",
        help="with --resume: run again the episodes whose code raised "
        "(failure_reason 'error: ...')",
    )
    p.add_argument("--no-record", action="store_true", help="do not write rerun recordings")
    p.add_argument(
        "--no-report", action="store_true", help="run episodes only; skip stats, report and figures"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument(
        "--report-only",
        metavar="DIR",
        help="recompute stats.json, report.md, table.tex and figures of an existing run",
    )
    return p


def check_out_dir(value: str | None, flag: str = "--out") -> None:
    """Refuse an empty path, a file, a device (/dev/null) or an unwritable directory."""
    if value is None:
        return
    if not value.strip():
        raise ConfigError(f"{flag}: empty path; give a run directory")
    path = Path(value).expanduser()
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{flag}: {value!r} is not a directory (a file or device)")
    probe = path
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise ConfigError(f"{flag}: {value!r} cannot be created: {str(probe)!r} is not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ConfigError(f"{flag}: {str(probe)!r} is not writable")


def check_flags(args: argparse.Namespace) -> None:
    """The flags' own limits (docs/limits.md), before anything is loaded."""
    check_out_dir(args.out)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    cores = cores or 1
    if args.workers is not None and args.workers < 0:
        raise ConfigError(f"--workers must be >= 0, got {args.workers}")
    if args.workers is not None and args.workers > WORKERS_PER_CORE * cores:
        raise ConfigError(
            f"--workers {args.workers}: more than {WORKERS_PER_CORE} x the {cores} core(s) "
            f"of this machine (at most {WORKERS_PER_CORE * cores})"
        )
    if getattr(args, "ray_address", None) is not None:
        if getattr(args, "executor", "local") != "ray":
            raise ConfigError("--ray-address only works with --executor ray")
        from saatt_mj.eval.executors_ray import check_ray_address

        check_ray_address(args.ray_address)
    if getattr(args, "executor", "local") == "ray" and args.workers == 0:
        raise ConfigError("--workers 0 runs in this process: use --executor local")
    if args.retry_errors and not args.resume:
        raise ConfigError("--retry-errors only works with --resume (it re-runs a run's errors)")


def flag_warnings(args: argparse.Namespace, cfg: object) -> list[str]:
    """Flags that the resolved configuration ignores."""
    out = []
    uses_llm = getattr(cfg, "uses_llm", True)
    for flag, value in (
        ("--llm", args.llm),
        ("--llm-cache", getattr(args, "llm_cache", None)),
        ("--llm-dtype", getattr(args, "llm_dtype", None)),
    ):
        if value and not uses_llm:
            out.append(
                f"{flag} is ignored: no method asks the LLM (hypotheses "
                f"{getattr(cfg, 'hypotheses', '?')!r}; use --hypotheses llm with saatt)"
            )
    return out


def _error(msg: str) -> int:
    print(f"error: {msg}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.report_only:
        return report_only(Path(args.report_only))
    try:
        from saatt_mj.eval.suite import load_suite, resolve

        check_flags(args)
        suite = load_suite(args.suite)
        cfg = resolve(
            suite,
            backend=args.backend,
            **selection(args),
            record=False if args.no_record else None,
        )
    except SaattError as exc:
        return _error(str(exc))
    for warning in flag_warnings(args, cfg):
        print(f"warning: {warning}", file=sys.stderr)
    out = Path(args.out) if args.out else Path("runs") / cfg.suite
    from saatt_mj.eval.runner import WorkerInitError, run_suite

    t0 = time.perf_counter()
    executor = None
    try:
        if args.executor != "local":
            from saatt_mj.eval.executors import make_executor

            executor = make_executor(args.workers, args.executor, args.ray_address)
        outcome = run_suite(
            cfg,
            out,
            workers=args.workers,
            resume=args.resume,
            progress=not args.no_progress,
            retry_errors=args.retry_errors,
            executor=executor,
        )
    except WorkerInitError as exc:
        print(f"error: a worker could not start: {exc}", file=sys.stderr)
        if exc.tb and not exc.is_config:
            print(exc.tb, file=sys.stderr)
        return 2 if exc.is_config else 1
    except SaattError as exc:
        return _error(str(exc))
    finally:
        if executor is not None and hasattr(executor, "close"):
            executor.close()
    msg = (
        f"{outcome.done}/{outcome.total} episodes in {out} "
        f"({outcome.ran} run now, {outcome.wall_s:.1f} s)"
    )
    if outcome.errors:
        msg += f"; {len(outcome.errors)} episode(s) raised, see failure_reason in episodes.csv"
    print(msg, file=sys.stderr)
    if outcome.interrupted:
        print(
            f"interrupted: finish with  python -m saatt_mj.eval --out {out} --resume  (same flags)",
            file=sys.stderr,
        )
        return 130
    if args.no_report:
        return 0
    rc = report_only(out)
    print(f"total {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return rc


def report_only(run_dir: Path) -> int:
    """Stats, report and figures from an existing run directory."""
    if not (run_dir / "episodes.csv").is_file():
        return _error(f"{run_dir}: no episodes.csv (not a run directory)")
    try:
        from saatt_mj.eval.integrity import audit_run
        from saatt_mj.eval.report import write_all
        from saatt_mj.eval.store import RunStore

        store = RunStore(run_dir)
        with store.lock():
            problems = audit_run(store).problems
            if problems:
                listing = "\n  ".join(problems[:50])
                more = f"\n  ... and {len(problems) - 50} more" if len(problems) > 50 else ""
                return _error(
                    f"{run_dir} is damaged ({len(problems)} problem(s)); `--resume` with the "
                    f"run's flags runs the damaged episodes again:\n  {listing}{more}"
                )
            paths = write_all(run_dir)
    except SaattError as exc:
        return _error(str(exc))
    figs = [p for p in paths if p.parent.name == "figures"]
    others = [p.name for p in paths if p.parent.name != "figures"]
    print(f"wrote {', '.join(others)} and {len(figs)} figure files in {run_dir}", file=sys.stderr)
    return 0

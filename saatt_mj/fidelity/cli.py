"""Command line of ``python -m saatt_mj.fidelity``."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from saatt_mj.errors import SaattError
from saatt_mj.eval.selection import add_selection_flags, selection

EPILOG = """\
examples:
  python -m saatt_mj.fidelity --out runs/fidelity                       MuJoCo vs 2D, paper suite
  python -m saatt_mj.fidelity --out runs/fidelity --calibrate           + fit and run 2d-calibrated
  python -m saatt_mj.fidelity --seeds 0-4 --scenarios A,C --workers 2   a short look
  python -m saatt_mj.fidelity --reuse mujoco=runs/paper --out runs/fid  pair with `make eval`'s run
  python -m saatt_mj.fidelity --hypotheses heuristic --out runs/fid_h   no LLM, no decoder noise

The first backend is the world under test, the others are models of it; differences are
world minus model. Runs live in DIR/<backend>/ (ordinary run directories, reused when
their run.json config hash matches and they are complete, resumed when unfinished).
output: DIR/fidelity.md, DIR/fidelity.csv (one row per paired episode and model),
DIR/fidelity.json, DIR/figures/*.png.  Exit codes: 0 done, 1 failure, 2 bad input, 130 interrupted.
"""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m saatt_mj.fidelity",
        description=(
            "Run a suite on the MuJoCo world and on the paper's 2D world, pair the episodes, "
            "and report trajectory and metric deviations, command tracking, whether Table I "
            "survives, and a calibrated 2D drive response."
        ),
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_selection_flags(p, llm_cache=False)
    p.add_argument(
        "--out",
        default="runs/fidelity",
        metavar="DIR",
        help="output folder (default: runs/fidelity)",
    )
    p.add_argument(
        "--backends",
        default="mujoco,2d",
        metavar="LIST",
        help="world under test first, then its models (default: mujoco,2d)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=1,
        metavar="N",
        help="worker processes per run (default 1; 0: in this process)",
    )
    p.add_argument(
        "--calibrate",
        action="store_true",
        help="fit the 2D drive response to the first backend's run, write it to "
        "calibration_path(), run 2d-calibrated and report what it closes",
    )
    p.add_argument(
        "--reuse",
        action="append",
        default=[],
        metavar="BACKEND=DIR",
        help="use a finished run directory for a backend (its config must match)",
    )
    p.add_argument(
        "--keep-stale",
        action="store_true",
        help="reuse DIR/<backend> runs even if the world/method sources or MJCF changed since",
    )
    p.add_argument("--progress", action="store_true", help="progress bars on stderr")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from saatt_mj.fidelity.core import run_fidelity
    from saatt_mj.fidelity.report import write_report

    backends = tuple(b.strip() for b in args.backends.split(",") if b.strip())
    reuse = {}
    for item in args.reuse:
        if "=" not in item:
            print(f"error: --reuse wants BACKEND=DIR, got {item!r}", file=sys.stderr)
            return 2
        b, d = item.split("=", 1)
        reuse[b.strip()] = Path(d)
    if args.workers < 0:
        print(f"error: --workers must be >= 0, got {args.workers}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    try:
        res = run_fidelity(
            Path(args.out),
            suite=args.suite,
            backends=backends,
            calibrate=args.calibrate,
            workers=args.workers,
            **selection(args),
            reuse=reuse,
            progress=args.progress,
            keep_stale=args.keep_stale,
        )
        paths = write_report(res)
    except KeyboardInterrupt:
        print("interrupted: run the same command again to resume", file=sys.stderr)
        return 130
    except SaattError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for comp in res.comparisons:
        t = comp.table
        print(
            f"{comp.world} vs {comp.model}: {len(comp.rows)} pairs, Table I cells changed "
            f"{t['n_changed']}/{t['n_cells']}",
            file=sys.stderr,
        )
    print(
        f"wrote {paths[1]} ({len(paths) - 3} figures) in {time.perf_counter() - t0:.1f} s",
        file=sys.stderr,
    )
    return 0

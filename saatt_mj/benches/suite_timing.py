"""Wall time of the paper suite, for ``python -m saatt_mj.bench --suite-timing``.

Never run by default: the full suite takes minutes.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path


def paper_suite_wall_s(
    out_dir: str | Path | None = None,
    workers: int | None = None,
    suite: str = "paper",
    extra_args: list[str] | None = None,
) -> float:
    """Run ``suite`` (default settings: MuJoCo, LLM, recordings, report and figures) like
    ``make eval`` and return its wall time in seconds.

    Args:
        out_dir: run directory (must not hold a run); a temporary one if None.
        workers: worker processes (default: the core count, as the CLI).
        suite: suite name or path (``paper`` for the bench field ``paper_suite_wall_s``).
        extra_args: more CLI flags (e.g. ``["--backend", "2d"]``).

    Raises:
        RuntimeError: if the run does not finish (exit code != 0).
    """
    from saatt_mj.eval.cli import main

    def once(out: Path) -> float:
        args = ["--suite", suite, "--out", str(out), "--no-progress"]
        if workers is not None:
            args += ["--workers", str(workers)]
        args += list(extra_args or [])
        t0 = time.perf_counter()
        rc = main(args)
        wall = time.perf_counter() - t0
        if rc != 0:
            raise RuntimeError(f"suite {suite!r} did not finish (exit code {rc}) in {out}")
        return wall

    if out_dir is not None:
        return once(Path(out_dir))
    with tempfile.TemporaryDirectory(prefix="saatt_suite_") as tmp:
        return once(Path(tmp) / "run")

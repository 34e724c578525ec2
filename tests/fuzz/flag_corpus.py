"""Hostile command-line flags for ``python -m saatt_mj.eval``, run in this process.

Outcomes: ``error`` (exit 2, one ``error:`` line), ``warned`` (runs, with a ``warning:``
line), ``ran`` (runs, nothing said), ``traceback`` (an exception), ``other`` (another exit
code). Each case runs one tiny 2D episode (A*, 5 steps) when it is accepted.

    python tests/fuzz/flag_corpus.py       (works against any checkout on PYTHONPATH)
"""

from __future__ import annotations

import contextlib
import io
import os
import tempfile
from pathlib import Path

BASE = ["--backend", "2d", "--hypotheses", "heuristic", "--methods", "astar", "--seeds", "0"]
BASE += ["--scenarios", "A", "--no-record", "--no-report", "--no-progress", "--workers", "0"]


def cases(tmp: Path) -> list[tuple[str, list[str], str]]:
    """(label, extra flags, expected outcome)."""
    a_file = tmp / "a_file.txt"
    a_file.write_text("x")
    spaced = tmp / "my scenarios" / "A copy.toml"
    spaced.parent.mkdir(exist_ok=True)
    spaced.write_text((Path(__file__).resolve().parents[2] / "tasks" / "A.toml").read_text())
    out = "RUN"  # replaced by a run directory of the case's own
    return [
        ("out_empty", ["--out", ""], "error"),
        ("out_file", ["--out", str(a_file)], "error"),
        ("out_dev_null", ["--out", "/dev/null"], "error"),
        ("out_under_a_file", ["--out", str(a_file / "sub")], "error"),
        ("seeds_huge_range", ["--out", out, "--seeds", "0-99999999999"], "error"),
        ("seeds_overflow", ["--out", out, "--seeds", "9" * 5000], "error"),
        ("seeds_past_max", ["--out", out, "--seeds", "4294967296"], "error"),
        ("seeds_empty", ["--out", out, "--seeds", ""], "error"),
        ("seeds_negative", ["--out", out, "--seeds", "-3"], "error"),
        ("workers_huge", ["--out", out, "--workers", "100000"], "error"),
        ("workers_negative", ["--out", out, "--workers", "-1"], "error"),
        ("retry_without_resume", ["--out", out, "--retry-errors"], "error"),
        ("llm_with_heuristic", ["--out", out, "--llm", "/nonexistent/model"], "warned"),
        ("llm_cache_with_heuristic", ["--out", out, "--llm-cache", str(tmp / "c")], "warned"),
        ("scenario_path_with_spaces", ["--out", out, "--scenarios", str(spaced)], "ran"),
        ("params_missing", ["--out", out, "--params", str(tmp / "none.toml")], "error"),
        ("backend_unknown", ["--out", out, "--backend", "3d"], "error"),
    ]


def run_one(argv: list[str], cwd: Path) -> tuple[str, str]:
    from saatt_mj.eval.cli import main

    err = io.StringIO()
    old = os.getcwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            rc = main(argv)
    except SystemExit as exc:  # argparse
        rc = exc.code
    except Exception as exc:  # noqa: BLE001 - counting tracebacks is the point
        return "traceback", f"{type(exc).__name__}: {str(exc)[:120]}"
    finally:
        os.chdir(old)
    text = err.getvalue().strip()
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if rc == 2 and lines and lines[0].startswith("error:") and len(lines) == 1:
        return "error", lines[0][:160]
    if rc == 0:
        warned = [ln for ln in lines if ln.startswith("warning:")]
        return ("warned", warned[0][:160]) if warned else ("ran", lines[-1][:160] if lines else "")
    return "other", f"rc {rc}: {text[-160:]}"


def run(tmp: Path | None = None) -> list[tuple[str, str, str, str]]:
    with tempfile.TemporaryDirectory() as d:
        root = Path(tmp or d)
        short = root / "short.toml"
        short.write_text("[env]\nmax_steps = 5\n")
        results = []
        for label, extra, expected in cases(root):
            extra = [str(root / f"run_{label}") if x == "RUN" else x for x in extra]
            argv = [*BASE, "--params", str(short), *extra]
            outcome, detail = run_one(argv, root)
            results.append((label, expected, outcome, detail))
        return results


def main() -> None:
    results = run()
    for label, expected, outcome, detail in results:
        print(f"{label:28s} expected {expected:7s} got {outcome:9s} {detail!r}")
    ok = sum(1 for _, e, o, _ in results if e == o)
    tb = sum(1 for *_, o, _ in results if o == "traceback")
    silent = sum(1 for _, e, o, _ in results if o == "ran" and e != "ran")
    print(f"flags: tried {len(results)}, as expected {ok}, tracebacks {tb}, silently run {silent}")


if __name__ == "__main__":
    main()

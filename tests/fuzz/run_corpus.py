"""Load every file of the fuzz corpus in this process and count the outcomes.

Outcomes per file: ``accepted`` (it loads), ``clean`` (a SaattError whose message is
one line and names the file), ``unclear`` (a SaattError without the file or on several
lines), ``traceback`` (any other exception), ``hang`` (more than ``limit_s`` seconds).

    python tests/fuzz/run_corpus.py [--seed 0] [--show traceback,unclear]

Works against any checkout on PYTHONPATH (used for the before/after table).
"""

from __future__ import annotations

import argparse
import importlib.util
import signal
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent


def _corpus_module() -> Any:
    spec = importlib.util.spec_from_file_location("make_corpus", HERE / "make_corpus.py")
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    sys.modules["make_corpus"] = mod
    spec.loader.exec_module(mod)
    return mod


class _Hang(Exception):
    pass


def _alarm(signum: int, frame: Any) -> None:
    raise _Hang


def load_one(kind: str, path: Path) -> Any:
    """Load one file the way the suite does (suites are also resolved)."""
    if kind == "scenario":
        from saatt_mj.scenarios import load

        return load(path)
    if kind == "suite":
        from saatt_mj.eval.suite import load_suite, resolve

        return resolve(load_suite(path))
    from saatt_mj.eval.suite import load_params_file

    return load_params_file(path)


def classify(kind: str, path: Path, limit_s: float = 10.0) -> tuple[str, str, float]:
    """(outcome, message, seconds) of loading ``path``."""
    from saatt_mj.errors import SaattError

    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, limit_s)
    t0 = time.perf_counter()
    try:
        load_one(kind, path)
        outcome, msg = "accepted", ""
    except _Hang:
        outcome, msg = "hang", f"more than {limit_s} s"
    except SaattError as exc:
        msg = str(exc)
        one_line = "\n" not in msg and "\r" not in msg
        outcome = "clean" if one_line and (str(path) in msg or path.name in msg) else "unclear"
    except Exception as exc:  # noqa: BLE001 - counting tracebacks is the point
        outcome, msg = "traceback", f"{type(exc).__name__}: {exc}"
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    return outcome, msg, time.perf_counter() - t0


def run(seed: int = 0, directory: Path | None = None) -> list[tuple[Any, str, str, float]]:
    """Write the corpus for ``seed`` to ``directory`` and classify every file."""
    cases = _corpus_module().generate(seed)
    with tempfile.TemporaryDirectory() as tmp:
        d = directory or Path(tmp)
        d.mkdir(parents=True, exist_ok=True)
        results = []
        for case in cases:
            path = d / case.filename
            path.write_bytes(case.data)
            outcome, msg, secs = classify(case.kind, path)
            results.append((case, outcome, msg, secs))
        return results


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--show", default="traceback,hang,unclear")
    args = ap.parse_args()
    results = run(args.seed)
    show = set(args.show.split(","))
    for case, outcome, msg, secs in results:
        if outcome in show:
            print(f"{outcome:9s} {case.kind:8s} {case.label:50s} {secs:5.1f}s {msg[:160]!r}")
    counts: dict[str, Counter] = {}
    for case, outcome, _, _ in results:
        counts.setdefault(case.kind, Counter())[outcome] += 1
    for kind, c in counts.items():
        print(
            f"{kind}: tried {sum(c.values())}, clean {c['clean']}, unclear {c['unclear']}, "
            f"traceback {c['traceback']}, hang {c['hang']}, accepted {c['accepted']}"
        )
    slow = max(results, key=lambda r: r[3])
    print(f"slowest: {slow[0].label} {slow[3]:.2f} s")


if __name__ == "__main__":
    main()

"""The fuzz corpus (tests/fuzz/make_corpus.py, seed 0): every mutated scenario, suite and
params file either loads or is refused with a one-line message naming the file; no
tracebacks, nothing past 10 s. A handful also go through the CLI in a subprocess."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

FUZZ = Path(__file__).resolve().parent / "fuzz"


def _module(name: str):
    spec = importlib.util.spec_from_file_location(name, FUZZ / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


corpus = _module("make_corpus")
runner = _module("run_corpus")


def test_corpus_is_deterministic_and_large():
    a, b = corpus.generate(0), corpus.generate(0)
    assert [(c.kind, c.label, c.data) for c in a] == [(c.kind, c.label, c.data) for c in b]
    assert len(a) >= 500 and len({c.filename for c in a}) == len(a)
    assert {c.kind for c in a} == {"scenario", "suite", "params"}
    assert corpus.generate(1) != a


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    return runner.run(0, tmp_path_factory.mktemp("corpus"))


def test_no_tracebacks_no_hangs_every_error_names_its_file(results):
    bad = [(c.filename, o, m[:200]) for c, o, m, _ in results if o not in ("accepted", "clean")]
    assert bad == []
    assert max(secs for *_, secs in results) < 10.0


def test_corpus_exercises_both_outcomes(results):
    per_kind: dict[str, Counter] = {}
    for case, outcome, _, _ in results:
        per_kind.setdefault(case.kind, Counter())[outcome] += 1
    for kind, counts in per_kind.items():
        assert counts["clean"] >= 50, (kind, counts)
        assert counts["accepted"] >= 5, (kind, counts)


def test_targeted_values_are_refused(results):
    """Every value aimed at a stated limit (TARGETED in make_corpus) is refused."""
    accepted = [c.filename for c, o, _, _ in results if c.label.startswith("t") and o != "clean"]
    assert accepted == []


def _cli(args: list[str], tmp: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "saatt_mj.eval", "--backend", "2d", "--hypotheses", "heuristic"]
    cmd += ["--methods", "astar", "--seeds", "0", "--no-record", "--no-report", "--no-progress"]
    cmd += ["--workers", "0", "--out", str(tmp / "run"), *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env)


def test_a_handful_through_the_cli(results, tmp_path):
    """Refused files exit 2 with exactly one stderr line naming the file; no traceback."""
    picked: dict[str, list] = {}
    for case, outcome, _, _ in results:
        if outcome == "clean" and len(picked.setdefault(case.kind, [])) < 2:
            picked[case.kind].append(case)
    flag = {"scenario": "--scenarios", "suite": "--suite", "params": "--params"}
    for kind, cases in picked.items():
        for case in cases:
            path = tmp_path / case.filename
            path.write_bytes(case.data)
            proc = _cli([flag[kind], str(path)], tmp_path)
            lines = proc.stderr.strip().splitlines()
            assert proc.returncode == 2, (case.filename, proc.stderr[-500:])
            assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr[-500:]
            assert case.filename in lines[0]
            assert "Traceback" not in proc.stderr


def test_an_accepted_mutation_runs(results, tmp_path):
    case = next(c for c, o, _, _ in results if c.kind == "scenario" and o == "accepted")
    path = tmp_path / case.filename
    path.write_bytes(case.data)
    params = tmp_path / "short.toml"
    params.write_text("[env]\nmax_steps = 20\n")
    proc = _cli(["--scenarios", str(path), "--params", str(params)], tmp_path)
    assert proc.returncode == 0, proc.stderr[-1000:]
    assert "1/1 episodes" in proc.stderr

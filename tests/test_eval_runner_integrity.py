"""Run-directory integrity (issue 11.3-6, 11.11): model up front, one writer, damage found."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from saatt_mj.episode import TIMEOUT, run_episode
from saatt_mj.errors import ConfigError, ModelError
from saatt_mj.eval.cli import main as eval_main
from saatt_mj.eval.runner import run_suite
from saatt_mj.eval.store import RunLocked, RunStore, row_digest
from saatt_mj.eval.suite import load_suite, resolve

REPO = Path(__file__).resolve().parents[1]


def _cfg(**kw):
    args = dict(
        backend="2d",
        scenarios="B",
        methods="astar,sfm",
        seeds="0-1",
        hypotheses="heuristic",
        record=False,
    )
    args.update(kw)
    return resolve(load_suite("paper"), **args)


@pytest.fixture(scope="module")
def good_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("good") / "run"
    outcome = run_suite(_cfg(), out, workers=0, progress=False)
    assert outcome.done == 4 and not outcome.errors
    return out


@pytest.fixture
def run_copy(good_run, tmp_path) -> Path:
    out = tmp_path / "run"
    shutil.copytree(good_run, out)
    return out


def _report_only(out: Path, capsys) -> tuple[int, str]:
    rc = eval_main(["--report-only", str(out)])
    return rc, capsys.readouterr().err


def _resume(out: Path):
    return run_suite(_cfg(), out, workers=0, resume=True, progress=False)


# ------------------------------------------------------------------ damage
def _rewrite_cell(out: Path, key: tuple[str, str, str], column: str, value: str) -> None:
    path = out / "episodes.csv"
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        header, rows = reader.fieldnames, list(reader)
    for r in rows:
        if (r["scenario"], r["method"], r["seed"]) == key:
            r[column] = value
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, header, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)


DAMAGES = {
    "npz missing": lambda out: (out / "trajectories" / "B_sfm_1.npz").unlink(),
    "jsonl truncated": lambda out: (out / "decisions" / "B_sfm_1.jsonl").write_bytes(
        (out / "decisions" / "B_sfm_1.jsonl").read_bytes()[:100]
    ),
    "npz bytes changed": lambda out: (out / "trajectories" / "B_sfm_1.npz").write_bytes(
        (out / "trajectories" / "B_sfm_1.npz").read_bytes()[:-8] + b"\0" * 8
    ),
    "success abc": lambda out: _rewrite_cell(out, ("B", "sfm", "1"), "success", "abc"),
    "metric edited": lambda out: _rewrite_cell(out, ("B", "sfm", "1"), "travel_time", "1.0"),
}


@pytest.mark.parametrize("damage", sorted(DAMAGES))
def test_damaged_episode_is_refused_by_report_only_and_rerun_by_resume(
    damage, run_copy, good_run, capsys, episode_rows, without_wall_time
):
    DAMAGES[damage](run_copy)
    rc, err = _report_only(run_copy, capsys)
    assert rc == 2, err
    assert "damaged" in err and "B/sfm/1" in err
    assert not (run_copy / "stats.json").exists()
    outcome = _resume(run_copy)
    assert outcome.ran == 1 and outcome.done == 4
    assert without_wall_time(episode_rows(run_copy)) == without_wall_time(episode_rows(good_run))
    assert (run_copy / "episodes.rejected.csv").exists() or damage.startswith(("npz", "jsonl"))


def test_conflicting_duplicate_never_replaces_the_finished_row(
    run_copy, good_run, capsys, episode_rows, without_wall_time
):
    lines = (run_copy / "episodes.csv").read_text().splitlines()
    header = next(csv.reader([lines[0]]))
    first = dict(zip(header, next(csv.reader([lines[1]])), strict=True))
    forged = dict(first, success="0.0" if first["success"] == "1.0" else "1.0")
    forged["row_sha256"] = row_digest(forged)  # a consistent row: only its key collides
    with open(run_copy / "episodes.csv", "a", newline="") as f:
        csv.DictWriter(f, header, lineterminator="\n").writerow(forged)
    rc, err = _report_only(run_copy, capsys)
    assert rc == 2 and "conflicting duplicate" in err
    outcome = _resume(run_copy)
    assert outcome.ran == 0
    assert without_wall_time(episode_rows(run_copy)) == without_wall_time(episode_rows(good_run))
    assert "0.0" in (run_copy / "episodes.rejected.csv").read_text()


def test_row_outside_the_configuration_is_reported(
    run_copy, good_run, capsys, episode_rows, without_wall_time
):
    lines = (run_copy / "episodes.csv").read_text().splitlines()
    foreign = lines[1].replace(",B,astar,0,", ",B,astar,7,", 1)
    assert foreign != lines[1]
    (run_copy / "episodes.csv").write_text("\n".join([*lines, foreign]) + "\n")
    rc, err = _report_only(run_copy, capsys)
    assert rc == 2 and "not an episode of this run" in err
    _resume(run_copy)
    assert without_wall_time(episode_rows(run_copy)) == without_wall_time(episode_rows(good_run))


@pytest.mark.parametrize("content", [b"\x00\xff\xfe binary", b'{"suite": "paper", "conf'])
def test_damaged_run_json_is_a_clear_error(content, run_copy, capsys):
    (run_copy / "run.json").write_bytes(content)
    rc, err = _report_only(run_copy, capsys)
    assert rc == 2 and "run.json: damaged" in err and "Traceback" not in err
    with pytest.raises(ConfigError, match="run.json: damaged"):
        _resume(run_copy)


# ------------------------------------------------------------------ one writer
def test_second_writer_is_refused_with_the_holders_pid(tmp_path):
    out = tmp_path / "run"
    import os

    with RunStore(out).lock():
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "saatt_mj.eval",
                "--backend",
                "2d",
                "--scenarios",
                "B",
                "--methods",
                "astar",
                "--seeds",
                "0",
                "--no-record",
                "--no-report",
                "--no-progress",
                "--workers",
                "0",
                "--out",
                str(out),
            ],
            cwd=REPO,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert proc.returncode == 2, proc.stderr
        assert f"pid {os.getpid()}" in proc.stderr
        assert not (out / "episodes.csv").exists()
        with pytest.raises(RunLocked):
            run_suite(_cfg(), out, workers=0, progress=False)
    # released: the run goes ahead
    assert run_suite(_cfg(seeds="0"), out, workers=0, progress=False).done == 2


# ------------------------------------------------------------------ the model
def test_model_that_cannot_load_stops_the_run_before_any_episode(tmp_path, capsys):
    bad = tmp_path / "model"
    bad.mkdir()
    (bad / "config.json").write_text('{"model_type": "llama"}')
    (bad / "model.safetensors").write_bytes(b"not a safetensors file")
    for extra in ([], ["--llm-cache", str(tmp_path / "cache")]):
        out = tmp_path / f"run{len(extra)}"
        rc = eval_main(
            [
                "--backend",
                "2d",
                "--scenarios",
                "A",
                "--methods",
                "saatt",
                "--seeds",
                "0-2",
                "--hypotheses",
                "llm",
                "--llm",
                str(bad),
                *extra,
                "--workers",
                "0",
                "--no-record",
                "--no-report",
                "--no-progress",
                "--out",
                str(out),
            ]
        )
        err = capsys.readouterr().err
        assert rc == 2, err
        assert str(bad) in err
        assert not RunStore(out).read_rows()


class _FailingSource:
    """A hypothesis source whose model breaks at its second call."""

    name = "heuristic"

    def __init__(self) -> None:
        self.calls = 0

    def generate(self, scene, k, temperature, rng):
        self.calls += 1
        if self.calls > 1:
            raise ModelError("weights vanished")
        from saatt_mj.hypotheses.heuristic import HeuristicSource

        return HeuristicSource().generate(scene, k, temperature, rng)


def test_source_failing_mid_run_is_an_error_row_out_of_the_statistics(tmp_path, monkeypatch):
    import saatt_mj.hypotheses as hyp

    monkeypatch.setattr(hyp, "make_source", lambda name, **kw: _FailingSource())
    cfg = _cfg(methods="saatt", seeds="0")
    out = tmp_path / "run"
    outcome = run_suite(cfg, out, workers=0, progress=False)
    (row,) = RunStore(out).read_rows()
    assert row["failure_reason"].startswith("error: ModelError: weights vanished")
    assert outcome.errors
    from saatt_mj.eval.stats import analyze

    stats = analyze(RunStore(out).read_rows())
    assert len(stats["errored_episodes"]) == 1
    assert "weights vanished" in json.dumps(stats["errored_episodes"])


# ------------------------------------------------------------------ timeout
def test_episode_at_the_step_limit_is_a_timeout():
    from saatt_mj import scenarios
    from saatt_mj.nav import make_method
    from saatt_mj.params import Params, params_from_dict
    from saatt_mj.world2d import World2D

    params = params_from_dict({"env": {"max_steps": 5}}, Params())
    layout = scenarios.load("B").sample(0)
    result = run_episode(World2D(params.env), make_method("astar", params), layout, params)
    assert len(result.trajectory.t) == 6
    assert result.failure_reason == TIMEOUT and result.metrics["success"] == 0.0
    full = Params()
    result = run_episode(World2D(full.env), make_method("astar", full), layout, full)
    assert result.failure_reason == "" and result.metrics["success"] == 1.0


# ------------------------------------------------------------------ recordings
def test_verify_catches_bytes_changed_inside_a_recording(tmp_path, episode_rows):
    from saatt_mj.view.launcher import verify

    out = tmp_path / "run"
    run_suite(_cfg(methods="astar", seeds="0", record=True), out, workers=0, progress=False)
    rrd = out / "recordings" / "B_astar_0.rrd"
    assert rrd.exists() and episode_rows(out)[("B", "astar", "0")]["rrd_sha256"]
    _, problems = verify(out)
    assert problems == []
    data = bytearray(rrd.read_bytes())
    mid = len(data) // 2
    data[mid : mid + 64] = bytes(b ^ 0xFF for b in data[mid : mid + 64])
    rrd.write_bytes(bytes(data))
    _, problems = verify(out)
    assert any("hash does not match" in p for p in problems), problems
    # --resume finds it as well and records the episode again
    outcome = run_suite(
        _cfg(methods="astar", seeds="0", record=True), out, workers=0, resume=True, progress=False
    )
    assert outcome.ran == 1
    assert verify(out)[1] == []
    assert np.load(out / "trajectories" / "B_astar_0.npz")["t"][0] == 0

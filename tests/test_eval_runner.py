"""The suite runner: SIGKILL mid-way + --resume, changed config refused, crashing episodes."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from saatt_mj.errors import ConfigError
from saatt_mj.eval.runner import run_suite
from saatt_mj.eval.store import REQUIRED_COLUMNS, RunStore
from saatt_mj.eval.suite import load_suite, resolve

REPO = Path(__file__).resolve().parents[1]
CHECK_RUN = Path("/work/shared/tools/check_run.py")
ARGS = [
    "--backend",
    "2d",
    "--scenarios",
    "B,C",
    "--methods",
    "astar,sfm",
    "--seeds",
    "0-5",
    "--no-record",
    "--no-report",
    "--no-progress",
]
N_EPISODES = 2 * 2 * 6


def _cli(out: Path, *extra: str, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "saatt_mj.eval", *ARGS, "--out", str(out), *extra],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        **kw,
    )


def _n_lines(path: Path) -> int:
    try:
        return max(0, path.read_text().count("\n") - 1)
    except OSError:
        return 0


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ref") / "run"
    proc = _cli(out, "--workers", "2")
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    return out


def test_uninterrupted_run_is_complete(reference, episode_rows):
    rows = episode_rows(reference)
    assert len(rows) == N_EPISODES
    with open(reference / "episodes.csv") as f:
        header = next(csv.reader(f))
    assert header[: len(REQUIRED_COLUMNS)] == list(REQUIRED_COLUMNS)
    for sc, m, s in rows:
        npz = np.load(reference / "trajectories" / f"{sc}_{m}_{s}.npz")
        for key in ("t", "x", "y", "theta", "v", "omega", "ped_xy"):
            assert key in npz.files
        assert npz["t"][0] == 0 and npz["ped_xy"].shape[0] == len(npz["t"])
        lines = (reference / "decisions" / f"{sc}_{m}_{s}.jsonl").read_text().splitlines()
        assert len(lines) == len(npz["t"]) - 1
        json.loads(lines[0])
    meta = json.loads((reference / "run.json").read_text())
    assert meta["status"] == "complete" and meta["config_hash"]
    assert meta["versions"]["numpy"] and meta["config"]["backend"] == "2d"
    if CHECK_RUN.exists():
        res = subprocess.run(
            [sys.executable, str(CHECK_RUN), str(reference), str(N_EPISODES)],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert res.returncode == 0, res.stdout


def test_sigkill_then_resume_matches_uninterrupted(
    tmp_path, reference, episode_rows, without_wall_time
):
    out = tmp_path / "run"
    proc = _cli(out, "--workers", "1")
    deadline = time.time() + 120
    while _n_lines(out / "episodes.csv") < 3:
        assert proc.poll() is None, proc.communicate()[1]
        assert time.time() < deadline
        time.sleep(0.005)
    os.kill(proc.pid, signal.SIGKILL)  # the parent only: its worker must notice and exit
    proc.wait(timeout=30)
    try:
        os.killpg(proc.pid, 0)
        t0 = time.time()
        while time.time() - t0 < 15:
            os.killpg(proc.pid, 0)
            time.sleep(0.2)
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail("worker outlived its killed parent by 15 s")
    except ProcessLookupError:
        pass
    partial = episode_rows(out)
    assert 3 <= len(partial) < N_EPISODES, "the run was not killed mid-way"
    # Simulate a half-written last line and a duplicated row.
    with open(out / "episodes.csv", "a") as f:
        first = (out / "episodes.csv").read_text().splitlines()[1]
        f.write(first + "\n" + "paper,2d,C,astar,5,1.0,0.0,0.7")
    proc = _cli(out, "--workers", "2", "--resume")
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    resumed = episode_rows(out)
    assert len(resumed) == N_EPISODES
    assert without_wall_time(resumed) == without_wall_time(episode_rows(reference))
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "complete" and meta["episodes_done"] == N_EPISODES
    assert not list(out.rglob(".*.tmp"))


def test_resume_with_changed_config_is_refused(reference, tmp_path, episode_rows):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "saatt_mj.eval",
            *ARGS,
            "--out",
            str(reference),
            "--resume",
            "--seeds",
            "0-6",
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "--resume refused" in proc.stderr and "different configuration" in proc.stderr
    assert "seeds" in proc.stderr
    # without --resume an existing run is never overwritten
    proc = subprocess.run(
        [sys.executable, "-m", "saatt_mj.eval", *ARGS, "--out", str(reference)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and "already holds a run" in proc.stderr
    assert len(episode_rows(reference)) == N_EPISODES


class _Boom:
    """A stub method that drives straight and raises at step 5 of seed 1."""

    name = "astar"

    def reset(self, layout, rng):
        self.seed = layout.seed

    def act(self, obs):
        from saatt_mj.types import Command, Decision

        if self.seed == 1 and obs.step == 5:
            raise RuntimeError("boom\nsecond line")
        cmd = Command(a=0.5, omega=0.0)
        return cmd, Decision(
            step=obs.step, method=self.name, command=cmd, waypoint=obs.goal, v_ref=1.0
        )


def test_crashing_episode_is_a_row_not_a_dead_run(tmp_path, monkeypatch):
    import saatt_mj.nav as nav

    monkeypatch.setattr(nav, "make_method", lambda name, params, hypotheses=None: _Boom())
    cfg = resolve(
        load_suite("paper"),
        backend="2d",
        scenarios="C",
        methods="astar",
        seeds="0-2",
        hypotheses="heuristic",
        record=False,
    )
    out = tmp_path / "run"
    outcome = run_suite(cfg, out, workers=0, progress=False)
    assert outcome.done == 3 and len(outcome.errors) == 1
    rows = RunStore(out).read_rows()
    bad = [r for r in rows if r["seed"] == "1"][0]
    assert bad["failure_reason"].startswith("error: RuntimeError: boom | second line")
    assert bad["success"] == "0.0" and bad["steps"] == "5"
    npz = np.load(out / "trajectories" / "C_astar_1.npz")
    assert len(npz["t"]) == 6
    assert all(r["failure_reason"] == "" for r in rows if r["seed"] != "1")
    # resuming a complete run runs nothing
    again = run_suite(cfg, out, workers=0, resume=True, progress=False)
    assert again.ran == 0 and again.done == 3
    with pytest.raises(ConfigError, match="already holds a run"):
        run_suite(cfg, out, workers=0, progress=False)


def test_ctrl_c_leaves_consistent_files(tmp_path, reference, episode_rows, without_wall_time):
    out = tmp_path / "run"
    proc = _cli(out, "--workers", "1")
    deadline = time.time() + 120
    while _n_lines(out / "episodes.csv") < 2:
        assert proc.poll() is None and time.time() < deadline
        time.sleep(0.005)
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole group
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "--resume" in err
    text = (out / "episodes.csv").read_text()
    assert text.endswith("\n")
    rows = episode_rows(out)
    for sc, m, s in rows:
        assert (out / "trajectories" / f"{sc}_{m}_{s}.npz").exists()
    assert json.loads((out / "run.json").read_text())["status"] == "interrupted"
    proc = _cli(out, "--workers", "2", "--resume")
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert without_wall_time(episode_rows(out)) == without_wall_time(episode_rows(reference))


def _children(pid: int) -> list[int]:
    try:
        return [int(x) for x in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def test_killed_worker_is_replaced_and_run_completes(
    tmp_path, reference, episode_rows, without_wall_time
):
    out = tmp_path / "run"
    proc = _cli(out, "--workers", "2")
    deadline = time.time() + 120
    while _n_lines(out / "episodes.csv") < 2:
        assert proc.poll() is None and time.time() < deadline
        time.sleep(0.005)
    kids = _children(proc.pid)
    workers = [k for k in kids if "resource_tracker" not in Path(f"/proc/{k}/cmdline").read_text()]
    if workers:
        os.kill(workers[-1], signal.SIGKILL)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    rows = episode_rows(out)
    assert len(rows) == N_EPISODES
    errors = [k for k, r in rows.items() if r["failure_reason"].startswith("error:")]
    assert len(errors) <= 1
    if errors:
        assert "worker process died" in rows[errors[0]]["failure_reason"]
    # --retry-errors runs them again; the result then equals the uninterrupted run
    proc = _cli(out, "--workers", "1", "--resume", "--retry-errors")
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert without_wall_time(episode_rows(out)) == without_wall_time(episode_rows(reference))

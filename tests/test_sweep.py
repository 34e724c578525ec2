"""python -m saatt_mj.sweep: sweep files, points as run directories, resume, sensitivity."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from saatt_mj.errors import ConfigError
from saatt_mj.eval.executors import InProcessExecutor
from saatt_mj.eval.stats import parse_ranking
from saatt_mj.eval.store import RunStore
from saatt_mj.sweep.run import point_dir, run_sweep
from saatt_mj.sweep.sensitivity import bootstrap_mean
from saatt_mj.sweep.spec import load_sweep

REPO = Path(__file__).resolve().parents[1]

TINY = """
name = "tiny"
suite = "quick"
[base]
backend = "2d"
hypotheses = "heuristic"
scenarios = ["C"]
methods = ["saatt", "astar", "sfm"]
seeds = "0-3"
record = false
[vary]
"planner.d_stop_m" = [0.3]
"trigger.k" = { scale = [0.5] }
"""


def _write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_sweep_file_points_and_names(tmp_path):
    sweep = load_sweep(_write(tmp_path, TINY))
    assert [p.name for p in sweep.points] == ["base", "planner.d_stop_m-0.3", "trigger.k-4"]
    assert sweep.points[2].values == {"trigger.k": 4}  # 8 x 0.5, an integer stays one
    cfg = sweep.config(sweep.points[1])
    assert cfg.params.planner.d_stop_m == 0.3 and cfg.params.trigger.k == 8
    assert cfg.suite == "tiny" and cfg.backend == "2d" and cfg.seeds == (0, 1, 2, 3)
    grid = (
        TINY.split("[vary]")[0] + '[grid]\n"planner.d_stop_m" = [0.3, 0.6]\n"trigger.k" = [4, 8]\n'
    )
    g = load_sweep(_write(tmp_path, grid, "g.toml"))
    assert len(g.points) == 1 + 4  # base + every combination
    assert "planner.d_stop_m-0.3__trigger.k-4" in [p.name for p in g.points]


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (('"trigger.k"', '"trigger.kk"'), "field 'vary.trigger.kk': unknown parameter"),
        (("[0.3]", "[-1.0]"), "planner.d_stop_m = -1.0 is outside"),
        (("[0.3]", "[]"), "non-empty list"),
        (("scale = [0.5]", "scale = ['x']"), "scale factors must be numbers"),
        (('suite = "quick"', 'suite = "nope"'), "unknown suite"),
        (('seeds = "0-3"', 'seeds = "3-0"'), "runs backwards"),
        (("[base]", "[base]\nworkers = 2"), "field 'base': unknown key"),
        (("[vary]", "[grid]\n[vary]"), "exactly one of"),
    ],
)
def test_bad_sweep_files_are_one_line_errors(tmp_path, edit, message):
    path = _write(tmp_path, TINY.replace(*edit))
    with pytest.raises(ConfigError) as info:
        load_sweep(path)
    text = str(info.value)
    assert message in text and str(path) in text and "\n" not in text


def test_bootstrap_mean_interval():
    const = bootstrap_mean([2.0, 2.0, 2.0])
    assert const["mean"] == const["lo"] == const["hi"] == 2.0
    v = np.random.default_rng(1).normal(5.0, 1.0, 30)
    a, b = bootstrap_mean(v), bootstrap_mean(v)
    assert a == b  # a fixed generator: the same rows give the same interval
    assert a["lo"] < a["mean"] < a["hi"] and a["hi"] - a["lo"] < 1.5
    assert bootstrap_mean([np.nan, 1.0])["n"] == 1


def test_sweep_runs_resumes_and_reports(tmp_path):
    sweep_file = _write(tmp_path, TINY)
    out = tmp_path / "out"
    res = subprocess.run(
        [sys.executable, "-m", "saatt_mj.sweep", str(sweep_file), "--out", str(out)]
        + ["--workers", "0", "--no-progress"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stderr
    sweep = load_sweep(sweep_file)
    for pt in sweep.points:  # every point a normal, complete run directory
        meta = RunStore(point_dir(out, pt)).read_run_json()
        assert meta["status"] == "complete" and meta["episodes_done"] == 12
    d_stop = RunStore(point_dir(out, sweep.points[1])).read_run_json()
    assert d_stop["config"]["params"]["planner"]["d_stop_m"] == 0.3
    manifest = json.loads((out / "sweep.json").read_text())
    assert [p["name"] for p in manifest["points"]] == [p.name for p in sweep.points]
    # resumable point by point: a finished sweep runs nothing again
    before = (point_dir(out, sweep.points[0]) / "episodes.csv").read_bytes()
    again = run_sweep(sweep, out, InProcessExecutor(), progress=False)
    assert again.complete == 3
    assert (point_dir(out, sweep.points[0]) / "episodes.csv").read_bytes() == before
    # sensitivity: a change is listed exactly where a point's cell differs from the base
    md = (out / "sensitivity.md").read_text()
    assert "## Which Table I cells change across the range" in md
    result = json.loads((out / "sensitivity.json").read_text())
    base = result["cells"]["base"]
    for key, par in result["parameters"].items():
        for pt in par["points"]:
            for sc, metrics in result["cells"][pt["name"]].items():
                for metric, cell in metrics.items():
                    b = base[sc][metric]
                    differs = cell["class"] != b["class"] or (
                        cell["ranking"] != b["ranking"]
                        and (
                            cell["ranking"] is None
                            or b["ranking"] is None
                            or parse_ranking(cell["ranking"]) != parse_ranking(b["ranking"])
                        )
                    )
                    listed = [
                        d
                        for d in par["changes"].get(sc, {}).get(metric, [])
                        if d["value"] == pt["value"]
                    ]
                    assert bool(listed) == differs, (key, pt["name"], sc, metric)
    stats = result["metrics"]["base"]["C"]["travel_time"]["saatt"]
    assert stats["n"] == 4 and stats["lo"] <= stats["mean"] <= stats["hi"]
    for key in result["parameters"]:
        assert (out / "figures" / f"sens_{key}.png").stat().st_size > 10_000
    # bad flags: one line, exit 2, nothing run
    res = subprocess.run(
        [sys.executable, "-m", "saatt_mj.sweep", str(sweep_file), "--only", "nope"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 2 and "--only" in res.stderr


def test_shipped_sweeps_load():
    for name in ("quick", "table2"):
        sweep = load_sweep(REPO / "sweeps" / f"{name}.toml")
        assert sweep.points[0].name == "base" and len(sweep.points) >= 4
    t2 = load_sweep(REPO / "sweeps" / "table2.toml")
    assert len(t2.parameters) == 17 and len(t2.points) == 35

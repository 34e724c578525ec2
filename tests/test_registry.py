"""The registries: built-in entries, plug-in planners and metrics from outside the package."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from saatt_mj import registry
from saatt_mj.errors import ConfigError
from saatt_mj.eval.stats import METRICS
from saatt_mj.params import Params

PLUGINS = Path(__file__).parent / "plugins"


def _env_with_plugins(*extra: Path) -> dict[str, str]:
    paths = [str(PLUGINS), *map(str, extra), os.environ.get("PYTHONPATH", "")]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in paths if p)}


def test_builtin_entries_carry_what_the_rest_needs():
    assert registry.names("method")[:4] == ["saatt", "astar", "sfm", "ablation"]
    assert registry.proposed_method() == "saatt"
    assert [registry.display(m) for m in ("saatt", "astar")] == ["SAATT", "A*"]
    colors = [registry.color(m) for m in registry.names("method", builtin_only=True)]
    assert len(set(colors)) == len(colors)
    assert registry.uses_hypotheses(["astar", "saatt"]) and not registry.uses_hypotheses(["sfm"])
    assert registry.source("llm").uses_llm and not registry.source("heuristic").uses_llm
    assert registry.world("2d").identity_dict() is None
    assert "tau_v_s" in registry.world("2d-calibrated").identity_dict()
    # Table I's order and the csv order are both kept
    assert [m.key for m in METRICS][:3] == [
        "collision_count",
        "min_ped_distance",
        "bubble_intrusion_steps",
    ]
    assert registry.names("metric", builtin_only=True)[0] == "success"
    assert registry.metric("success").binary
    assert registry.metric("min_ped_distance").higher_is_better
    assert registry.metric("bubble_intrusion_steps").defined_when == "group"


def test_unknown_names_and_bad_tokens_are_clear_errors():
    with pytest.raises(ConfigError, match=r"unknown method 'orca'; valid: \['saatt'"):
        registry.method("orca")
    with pytest.raises(ConfigError, match="cannot import module 'no_such_module'"):
        registry.method("no_such_module:Planner")
    with pytest.raises(ConfigError, match="has no 'Nope'"):
        registry.method("saatt_mj.nav.astar:Nope")
    with pytest.raises(ConfigError, match="expected a MethodInfo or a factory with a 'name'"):
        registry.method("saatt_mj.nav.astar:math")  # a module, not a planner
    with pytest.raises(ConfigError, match="needs a hypothesis source"):
        registry.method("saatt").make(Params())


def test_a_name_is_registered_once():
    entry = registry.MethodInfo("astar", "saatt_mj.nav.sfm:SFMMethod")
    with pytest.raises(ConfigError, match="method 'astar' is already registered"):
        registry.register(entry)
    with pytest.raises(ConfigError, match="method name"):
        registry.register(registry.MethodInfo("bad/name", "x:y"))


def test_plugin_planner_from_outside_the_package_runs_in_a_suite(tmp_path):
    """``--methods module:Class`` in a worker process (``--workers 1`` spawns one)."""
    out = tmp_path / "run"
    cmd = [
        sys.executable,
        "-m",
        "saatt_mj.eval",
        "--backend",
        "2d",
        "--scenarios",
        "A",
        "--methods",
        "straight_planner:StraightToGoal,astar",
        "--seeds",
        "0",
        "--workers",
        "1",
        "--no-record",
        "--out",
        str(out),
    ]
    proc = subprocess.run(cmd, env=_env_with_plugins(), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    by_method = {r["method"]: r for r in rows}
    assert set(by_method) == {"straight", "astar"}
    assert by_method["straight"]["failure_reason"] == ""
    assert float(by_method["straight"]["success"]) == 1.0  # scenario A is an empty room
    assert "Straight" in (out / "report.md").read_text()
    assert json.loads((out / "stats.json").read_text())["display"]["straight"] == "Straight"


def test_entry_points_add_a_planner_and_a_metric(tmp_path):
    """An installed distribution's entry points (here a bare .dist-info on the path)."""
    dist = tmp_path / "straight_planner-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: straight-planner\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(
        "[saatt_mj.methods]\nstraight = straight_planner:StraightToGoal\n\n"
        "[saatt_mj.metrics]\nfinal_goal_distance = straight_planner:FINAL_GOAL_DISTANCE\n"
    )
    out = tmp_path / "run"
    cmd = [
        sys.executable,
        "-m",
        "saatt_mj.eval",
        "--backend",
        "2d",
        "--scenarios",
        "A",
        "--methods",
        "straight,astar",
        "--seeds",
        "0-1",
        "--workers",
        "0",
        "--no-record",
        "--no-report",
        "--out",
        str(out),
    ]
    env = _env_with_plugins(tmp_path)
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    assert {r["method"] for r in rows} == {"straight", "astar"}
    for r in rows:  # the plug-in metric is a column, computed for every episode
        assert 0.0 <= float(r["final_goal_distance"]) < Params().env.goal_tolerance_m
    # statistics and the report's tables take it from the registry too
    script = f"""
import csv
from saatt_mj.eval.report import summary_md, table_i_md
from saatt_mj.eval.stats import analyze
rows = list(csv.DictReader(open({str(out / "episodes.csv")!r})))
stats = analyze(rows)
print(stats["cells"]["A"]["final_goal_distance"]["direction"])
print("\\n".join(table_i_md(stats) + summary_md(stats)))
"""
    proc = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.startswith("low to high")
    assert "Final Goal Distance (m)" in proc.stdout and "Straight" in proc.stdout
    listed = subprocess.run(
        [sys.executable, "-m", "saatt_mj.eval", "--help"],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert "straight" in listed.stdout


def test_llm_dtype_goes_only_to_sources_that_take_it():
    """The run's dtype reaches the built-in LLM source; a plug-in LLM source whose factory
    takes no ``llm_dtype`` (written before the option existed) is not handed one."""

    def old_source(llm_path=None, llm_cache=None):
        return None

    def open_source(**options):
        return None

    assert registry.source("llm").accepts("llm_dtype")
    assert not registry.SourceInfo("old", old_source, uses_llm=True).accepts("llm_dtype")
    assert registry.SourceInfo("open", open_source, uses_llm=True).accepts("llm_dtype")
    assert not registry.source("heuristic").accepts("llm_dtype")

"""Suite files, seed specs, the command line's errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from saatt_mj.errors import ConfigError
from saatt_mj.eval.cli import main
from saatt_mj.eval.suite import format_seeds, load_suite, parse_seeds, resolve

REPO = Path(__file__).resolve().parents[1]


def test_shipped_suites():
    paper = load_suite("paper")
    assert paper.backend == "mujoco" and paper.hypotheses == "llm"
    assert paper.scenarios == ["A", "B", "C"]
    assert paper.methods == ["saatt", "astar", "sfm", "ablation"]
    assert paper.seeds == tuple(range(30))
    quick = load_suite("quick")
    assert quick.seeds == (0, 1, 2) and quick.methods == paper.methods
    cfg = resolve(paper)
    assert len(cfg.episodes()) == 360


@pytest.mark.parametrize(
    "text,expected",
    [
        ("0-29", tuple(range(30))),
        ("0,3,5", (0, 3, 5)),
        ("0-2,10", (0, 1, 2, 10)),
        ([4, 1], (1, 4)),
        (7, (7,)),
        ("3,3", (3,)),
    ],
)
def test_parse_seeds(text, expected):
    assert parse_seeds(text) == expected


@pytest.mark.parametrize("bad", ["", "a-b", "5-1", "-3", [1.5], True, "1;2"])
def test_parse_seeds_errors(bad):
    with pytest.raises(ConfigError, match="seeds"):
        parse_seeds(bad)


def test_format_seeds():
    assert format_seeds((0, 1, 2, 5, 7, 8)) == "0-2,5,7-8"


def _suite(tmp_path: Path, body: str) -> Path:
    p = tmp_path / "s.toml"
    p.write_text(body)
    return p


@pytest.mark.parametrize(
    "body,field",
    [
        ('name = "x"\nmethods = ["saatt", "dwa"]\n', "methods"),
        ('name = "x"\nbackend = "bullet"\n', "backend"),
        ('name = "x"\nseeds = "0-x"\n', "seeds"),
        ('name = "x"\nhypotheses = "crystal-ball"\n', "hypotheses"),
        ('name = "x"\nrecord = "yes"\n', "record"),
        ('name = "x"\nworkers = 3\n', "workers"),
        ('description = "no name"\n', "name"),
        ('name = "x"\n[params]\nrollout = {horizon = 3}\n', "horizon"),
        ('name = "x"\n[params.rollout]\nhorizon_steps = "long"\n', "horizon_steps"),
        ('name = "x"\nscenarios = "A,,B"\nmethods = 3\n', "methods"),
        ('name = "x"\nseeds = [0, 1\n', "TOML"),
    ],
)
def test_malformed_suite_names_the_field(tmp_path, body, field):
    with pytest.raises(ConfigError) as err:
        load_suite(_suite(tmp_path, body))
    assert field in str(err.value)
    assert "s.toml" in str(err.value)


def test_unknown_scenario_in_suite(tmp_path):
    suite = load_suite(_suite(tmp_path, 'name = "x"\nscenarios = ["A", "Q"]\n'))
    with pytest.raises(ConfigError, match="scenarios.*'Q'"):
        resolve(suite)


def test_overrides_and_params_file(tmp_path):
    pf = tmp_path / "p.toml"
    pf.write_text("[rollout]\nhorizon_steps = 20\n")
    cfg = resolve(
        load_suite("paper"),
        backend="2d",
        methods="astar,sfm",
        seeds="0,3",
        scenarios="C",
        hypotheses="heuristic",
        params_file=str(pf),
    )
    assert cfg.backend == "2d" and cfg.methods == ["astar", "sfm"] and cfg.seeds == (0, 3)
    assert cfg.params.rollout.horizon_steps == 20
    assert cfg.episodes() == [
        ("C", "astar", 0),
        ("C", "sfm", 0),
        ("C", "astar", 3),
        ("C", "sfm", 3),
    ]
    base = resolve(
        load_suite("paper"),
        backend="2d",
        methods="astar,sfm",
        seeds="0,3",
        scenarios="C",
        hypotheses="heuristic",
    )
    assert cfg.config_hash() != base.config_hash()
    # --llm only matters when SAATT runs on the LLM; --workers/--no-record never enter the hash
    assert (
        base.config_hash()
        == resolve(
            load_suite("paper"),
            backend="2d",
            methods="astar,sfm",
            seeds="0,3",
            scenarios="C",
            hypotheses="llm",
            record=False,
        ).config_hash()
    )


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--methods", "saatt,dwa"], "unknown method 'dwa'"),
        (["--backend", "bullet"], "--backend"),
        (["--scenarios", "A,Z"], "unknown scenario 'Z'"),
        (["--seeds", "x"], "--seeds"),
        (["--suite", "nosuch"], "unknown suite"),
        (["--hypotheses", "crystal-ball"], "--hypotheses"),
    ],
)
def test_cli_bad_input_exit_code_2(args, needle, capsys, tmp_path):
    rc = main(args + ["--out", str(tmp_path / "run")])
    assert rc == 2
    assert needle in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_help_explains_every_flag():
    out = subprocess.run(
        [sys.executable, "-m", "saatt_mj.eval", "--help"],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=60,
    )
    assert out.returncode == 0
    for flag in (
        "--suite",
        "--backend",
        "--scenarios",
        "--methods",
        "--seeds",
        "--hypotheses",
        "--llm",
        "--llm-cache",
        "--workers",
        "--out",
        "--resume",
        "--no-record",
        "--params",
        "--report-only",
    ):
        assert flag in out.stdout


def test_report_only_on_missing_dir(tmp_path, capsys):
    assert main(["--report-only", str(tmp_path)]) == 2
    assert "episodes.csv" in capsys.readouterr().err


def test_user_suite_file_and_suite_timing(tmp_path):
    from saatt_mj.benches.suite_timing import paper_suite_wall_s

    suite = _suite(
        tmp_path,
        'name = "tiny"\nbackend = "2d"\nscenarios = ["A"]\n'
        'methods = ["astar", "sfm"]\nseeds = "0-1"\nhypotheses = "heuristic"\n'
        "record = false\n[params.env]\nmax_steps = 400\n",
    )
    out = tmp_path / "run"
    wall = paper_suite_wall_s(out_dir=out, workers=0, suite=str(suite))
    assert wall > 0
    meta = json.loads((out / "run.json").read_text())
    assert meta["suite"] == "tiny" and meta["config"]["params"]["env"]["max_steps"] == 400
    assert (out / "report.md").is_file() and (out / "table.tex").is_file()


def test_scenario_path_and_bad_params_file(tmp_path, capsys):
    spec = (REPO / "tasks" / "C.toml").read_text().replace('name = "C"', 'name = "Cmine"', 1)
    path = tmp_path / "mine.toml"
    path.write_text(spec)
    cfg = resolve(load_suite("paper"), scenarios=f"A,{path}", methods="astar")
    assert cfg.scenario_names == ["A", "Cmine"]
    bad = tmp_path / "bad.toml"
    bad.write_text("[rollout]\nhorizon = 3\n")
    assert main(["--params", str(bad), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "horizon" in err


def test_llm_dtype_from_suite_and_flag(tmp_path):
    """The suite's llm_dtype, overridden by --llm-dtype, reaches the LLM source and the
    run's identity; "auto" is resolved for this machine; a bad value is refused."""
    from saatt_mj.hypotheses.llm.loader import resolve_dtype

    body = 'name = "d"\nscenarios = ["C"]\nmethods = ["saatt"]\nllm_dtype = "float32"\n'
    p = _suite(tmp_path, body)
    cfg = resolve(load_suite(str(p)), seeds="0")
    assert cfg.llm_dtype == "float32"
    assert cfg.source_options()["llm_dtype"] == "float32"
    assert cfg.identity()["llm_dtype"] == "float32"
    flagged = resolve(load_suite(str(p)), seeds="0", llm_dtype="bfloat16")
    assert flagged.source_options()["llm_dtype"] == "bfloat16"
    assert flagged.config_hash() != cfg.config_hash()
    auto = resolve(load_suite("paper"), seeds="0", scenarios="C")
    assert auto.llm_dtype == resolve_dtype("auto") in ("bfloat16", "float32")
    # the heuristic source takes no dtype, and its runs' identity names none
    heur = resolve(load_suite(str(p)), seeds="0", hypotheses="heuristic")
    assert "llm_dtype" not in heur.source_options() and "llm_dtype" not in heur.identity()
    with pytest.raises(ConfigError, match="--llm-dtype"):
        resolve(load_suite(str(p)), llm_dtype="half")
    bad = _suite(tmp_path, 'name = "d"\nllm_dtype = "float16"\n')
    with pytest.raises(ConfigError, match="field 'llm_dtype'"):
        load_suite(str(bad))

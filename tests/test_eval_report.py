"""Report, LaTeX table and figures from a small real run (2D world, heuristic SAATT)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from saatt_mj.eval.cli import main
from saatt_mj.eval.runner import run_suite
from saatt_mj.eval.stats import METRICS
from saatt_mj.eval.suite import load_suite, resolve

FIGURES = (
    [f"radar_{s}" for s in "ABC"]
    + ["overlay", "rationale_C"]
    + [f"box_{m.key}" for m in METRICS]
    + [f"cd_{s}" for s in "ABC"]
)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("report") / "run"
    cfg = resolve(
        load_suite("quick"),
        backend="2d",
        methods="saatt,astar",
        seeds="0-2",
        hypotheses="heuristic",
        record=False,
    )
    outcome = run_suite(cfg, out, workers=0, progress=False)
    assert outcome.done == 18 and not outcome.errors
    assert main(["--report-only", str(out)]) == 0
    return out


def test_every_figure_written_and_non_empty(run_dir):
    for stem in FIGURES:
        for ext in ("png", "pdf"):
            path = run_dir / "figures" / f"{stem}.{ext}"
            assert path.is_file(), path
            assert path.stat().st_size > 1000, path
    assert not list((run_dir / "figures").glob(".*"))


def test_report_and_table(run_dir):
    md = (run_dir / "report.md").read_text()
    assert "## Table I (this run)" in md and "Beside the paper's Table I" in md
    assert "cells agree" in md and "holm" in md
    assert "median [IQR]" in md and "±" in md
    for m in METRICS:
        assert m.label in md
    tex = (run_dir / "table.tex").read_text()
    assert "\\toprule" in tex and "\\midrule" in tex and "\\bottomrule" in tex
    assert "\\cellcolor{saattgray}" in tex and "\\providecolor" not in tex
    assert (run_dir / "table_column.tex").is_file()
    assert tex.count("\\\\") >= len(METRICS) + 1


def test_stats_json(run_dir):
    stats = json.loads((run_dir / "stats.json").read_text())
    assert stats["p_adjust"] == "holm" and stats["scenarios"] == ["A", "B", "C"]
    assert stats["methods"] == ["saatt", "astar"]
    a = stats["cells"]["A"]
    assert a["collision_count"]["class"] == "undefined"
    assert a["bubble_intrusion_steps"]["class"] == "undefined"
    assert stats["cells"]["C"]["bubble_intrusion_steps"]["class"] == "undefined"
    agreement = stats["paper_table_i"]["agreement"]
    assert agreement["n_cells"] == 24 and 0 <= agreement["class_agree"] <= 24


def test_rationale_uses_llm_refreshes(run_dir):
    lines = (run_dir / "decisions" / "C_saatt_0.jsonl").read_text().splitlines()
    decisions = [json.loads(x) for x in lines]
    assert any(d["llm_called"] for d in decisions)


def test_figures_are_print_ready(run_dir):
    """TrueType (Type 42) fonts in every PDF, never Type 3; one-column figures 3.5 in wide,
    page-wide ones 7.16 in (PNG at 200 dpi; bbox_inches='tight' trims a little)."""
    import shutil
    import subprocess

    from PIL import Image

    pdfs = sorted((run_dir / "figures").glob("*.pdf"))
    assert len(pdfs) == len(FIGURES)
    for pdf in pdfs:
        data = pdf.read_bytes()
        assert b"/Type3" not in data, pdf.name
        assert b"/FontFile2" in data, pdf.name  # embedded TrueType
        if shutil.which("pdffonts"):
            out = subprocess.run(["pdffonts", str(pdf)], capture_output=True, text=True).stdout
            assert "Type 3" not in out and "TrueType" in out, (pdf.name, out)
    for stem, width_in in (
        ("radar_A", 3.5),
        ("cd_C", 3.5),
        ("rationale_C", 3.5),
        ("overlay", 7.16),
    ):
        w = Image.open(run_dir / "figures" / f"{stem}.png").size[0] / 200
        assert 0.8 * width_in <= w <= 1.05 * width_in, (stem, w)
    w = Image.open(run_dir / "figures" / "box_travel_time.png").size[0] / 200
    assert 0.85 * 7.16 <= w <= 1.05 * 7.16, w


def test_episodes_parquet_is_typed_and_versioned(run_dir):
    import math

    import pyarrow as pa
    import pyarrow.parquet as pq

    from saatt_mj.eval.parquet import SCHEMA_VERSION
    from saatt_mj.eval.store import RunStore

    table = pq.read_table(run_dir / "episodes.parquet")
    meta = table.schema.metadata
    assert meta[b"saatt_mj.schema_version"] == SCHEMA_VERSION.encode()
    run_json = json.loads((run_dir / "run.json").read_text())
    assert meta[b"saatt_mj.config_hash"].decode() == run_json["config_hash"]
    rows = RunStore(run_dir).read_rows()
    assert table.num_rows == len(rows) == 18
    schema = table.schema
    assert schema.field("seed").type == pa.int64() and schema.field("steps").type == pa.int64()
    assert schema.field("method").type == pa.string() and schema.field("errored").type == pa.bool_()
    for m in METRICS:
        assert schema.field(m.key).type == pa.float64(), m.key
    assert schema.field("travel_time").metadata[b"unit"] == b"s"
    data = table.to_pylist()
    by_name = {d["episode"]: d for d in data}
    for r in rows:
        d = by_name[f"{r['scenario']}_{r['method']}_{r['seed']}"]
        assert d["seed"] == int(r["seed"]) and d["steps"] == int(r["steps"])
        for m in METRICS:
            want = float(r[m.key]) if r[m.key] not in ("", None) else math.nan
            assert (math.isnan(want) and math.isnan(d[m.key])) or d[m.key] == want
    # scenario A has no pedestrians: its minimum pedestrian distance is NaN (not 0, not null)
    assert all(math.isnan(d["min_ped_distance"]) for d in data if d["scenario"] == "A")
    import pandas as pd

    df = pd.read_parquet(run_dir / "episodes.parquet")
    assert df.groupby("method")["success"].mean().between(0, 1).all()

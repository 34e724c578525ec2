"""table.tex fits a two-column paper: table* at 7.16 in, the one-column table at 3.5 in.

The structure is checked always; where a TeX engine (pdflatex) is installed the tables
are also compiled in an IEEE-sized page and measured (and their colours sampled when
poppler's pdftoppm is there too).
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from saatt_mj.eval.report import TEX_COLORS_RGB, TEX_WIDTH_IN, table_tex, tex_preview_document
from saatt_mj.eval.stats import METRICS

RANKINGS = ["SAATT, Ablation, SFM, A*", "Ablation/SAATT/SFM/A*", "A*, SFM/Ablation/SAATT"]


def synthetic_stats(n_scenarios: int) -> dict:
    """Stats with the longest rankings the four methods can make, every class present."""
    classes = ["green", "red", "gray", "undefined"]
    scen = [f"S{i}_long_name" for i in range(n_scenarios)]
    cells = {
        sc: {
            m.key: {
                "class": classes[(i + j) % 4],
                "ranking": RANKINGS[(i + j) % 3]
                if classes[(i + j) % 4] in ("green", "red")
                else "",
                "reason": "",
            }
            for j, m in enumerate(METRICS)
        }
        for i, sc in enumerate(scen)
    }
    return {"scenarios": scen, "methods": ["saatt", "astar", "sfm", "ablation"], "cells": cells}


def _rows(tex: str) -> list[str]:
    body = tex.split("\\midrule", 1)[1].split("\\bottomrule")[0]
    return [r for r in body.split("\\\\") if "\\cellcolor" in r]


@pytest.mark.parametrize("layout", ["page", "column"])
def test_structure(layout):
    stats = synthetic_stats(3)
    tex = table_tex(stats, "Caption with 50% & under_score", layout)
    env = "table*" if layout == "page" else "table"
    assert f"\\begin{{{env}}}" in tex and f"\\end{{{env}}}" in tex
    assert "\\begin{tabularx}{\\linewidth}" in tex  # exactly the line width, X columns wrap
    assert "\\providecolor" not in tex
    r, g, b = TEX_COLORS_RGB["saattgray"]
    assert (r, g, b) == (225, 225, 225) and "\\definecolor{saattgray}{RGB}{225,225,225}" in tex
    assert "50\\% \\& under\\_score" in tex
    rows = _rows(tex)
    assert len(rows) == len(METRICS)
    n_cols = 3 + (2 if layout == "page" else 1)
    for row in rows:  # every row has one cell per column (no & inside cells)
        assert row.count("&") == n_cols - 1, row
    assert tex.count("\\cellcolor{saattgreen}") and tex.count("\\cellcolor{saattred}")
    # a group holding SAATT and Ablation (not significantly different) is bold
    assert "\\textbf{Ablation/\\allowbreak{}SAATT/\\allowbreak{}SFM/\\allowbreak{}A*}" in tex
    assert "\\textbf{SAATT," not in tex


def test_unknown_layout_is_refused():
    with pytest.raises(ValueError, match="layout"):
        table_tex(synthetic_stats(1), "x", "poster")


def _tex_engine() -> str | None:
    return shutil.which("pdflatex")


def _ink_width_in(png: Path, dpi: int) -> tuple[float, np.ndarray]:
    from PIL import Image

    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    ink = (img < 250).any(axis=2)
    cols = np.flatnonzero(ink.any(axis=0))
    return (cols[-1] - cols[0] + 1) / dpi, img


@pytest.mark.skipif(_tex_engine() is None, reason="no TeX engine (pdflatex) installed")
@pytest.mark.parametrize(
    ("layout", "n_scenarios"), [("page", 3), ("page", 7), ("column", 3), ("column", 5)]
)
def test_compiles_to_the_stated_width(tmp_path, layout, n_scenarios):
    (tmp_path / "table.tex").write_text(table_tex(synthetic_stats(n_scenarios), "T.", layout))
    (tmp_path / "doc.tex").write_text(tex_preview_document("table.tex", layout))
    proc = subprocess.run(
        [_tex_engine(), "-interaction=nonstopmode", "-halt-on-error", "doc.tex"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    log = (tmp_path / "doc.log").read_text(errors="replace")
    assert proc.returncode == 0, log[-3000:]
    assert not re.search(r"Overfull \\hbox", log), re.findall(r"Overfull \\hbox.*", log)
    if shutil.which("pdftoppm") is None:
        return  # compiled without an overfull box; the pixel measurement needs poppler
    dpi = 144
    subprocess.run(
        ["pdftoppm", "-r", str(dpi), "-png", "doc.pdf", "page"], cwd=tmp_path, check=True
    )
    page = sorted(tmp_path.glob("page-*.png"))[-1]  # a table* floats to the last page
    width, img = _ink_width_in(page, dpi)
    stated = TEX_WIDTH_IN[layout]
    assert stated * 0.97 <= width <= stated + 2 / dpi, (layout, width)
    # the gray cells are exactly RGB 225 (xcolor's own lightgray would give 191)
    # (fills are flat areas: count pixels; anti-aliased text leaves a few of any gray)
    flat = img.reshape(-1, 3)
    gray_225 = int((flat == 225).all(axis=1).sum())
    gray_191 = int((flat == 191).all(axis=1).sum())
    assert gray_225 > 2000 and gray_191 < gray_225 / 50, (gray_225, gray_191)
    for name in ("saattgreen", "saattred"):
        rgb = np.array(TEX_COLORS_RGB[name])
        assert (flat == rgb).all(axis=1).sum() > 2000, name

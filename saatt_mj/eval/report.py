"""stats.json, report.md (Table I style, per-method summaries, ours beside the paper's
Table I) and table.tex (booktabs) from a run directory."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from saatt_mj.errors import ConfigError
from saatt_mj.eval.paper_table import PAPER_TABLE_I, compare
from saatt_mj.eval.reading import heldout_figures_of, reading_md, reading_summary
from saatt_mj.eval.stats import METRICS, analyze, display
from saatt_mj.eval.store import ERROR_PREFIX, RunStore, as_float, atomic_write_text, write_json

MARK = {"green": "🟩", "red": "🟥", "gray": "⬜", "undefined": "▫️"}
# Table I's cell colours, defined (not \providecolor'd: xcolor already defines
# "lightgray" as RGB 191) under names of our own so they cannot clash with a paper's.
TEX_COLORS_RGB = {
    "saattgray": (225, 225, 225),
    "saattgreen": (200, 240, 200),
    "saattred": (245, 200, 200),
}
TEX_COLOR = {
    "green": "saattgreen",
    "red": "saattred",
    "gray": "saattgray",
    "undefined": "saattgray",
}
# The two layouts of table.tex: a two-column paper's full width (table*, IEEE \textwidth
# 7.16 in) and one column (table, IEEE \columnwidth 3.5 in).
TEX_WIDTH_IN = {"page": 7.16, "column": 3.5}


def _cell_md(cell: dict[str, Any]) -> str:
    cls = cell["class"]
    if cls == "undefined":
        return f"{MARK[cls]} undefined ({cell.get('reason', '')})"
    if cls == "gray":
        return f"{MARK[cls]} no significant difference"
    return f"{MARK[cls]} {cell['ranking']}"


def _num(v: Any, digits: int = 3) -> str:
    f = as_float(v)
    if not math.isfinite(f):
        return "–"
    if f != 0 and (abs(f) >= 1e4 or abs(f) < 1e-3):
        return f"{f:.{digits}g}"
    text = f"{f:.{digits}f}"
    return text.rstrip("0").rstrip(".") if "." in text else text


def _p(v: Any) -> str:
    f = as_float(v)
    if not math.isfinite(f):
        return "–"
    return f"{f:.2g}" if f < 0.001 else f"{f:.3f}"


def _config_lines(run_json: dict[str, Any] | None, rows: list[dict[str, Any]]) -> list[str]:
    rj = run_json or {}
    cfg = rj.get("config", {})
    versions = rj.get("versions", {})
    vtext = ", ".join(f"{k} {v}" for k, v in versions.items() if v)
    scen = ", ".join(s["name"] if isinstance(s, dict) else str(s) for s in cfg.get("scenarios", []))
    lines = [
        f"- suite **{rj.get('suite', '?')}**, backend **{cfg.get('backend', '?')}**, "
        f"scenarios {scen}, methods {', '.join(display(m) for m in cfg.get('methods', []))}, "
        f"seeds {cfg.get('seeds_text', '?')}",
        f"- SAATT hypotheses: {cfg.get('hypotheses') or '–'}; model: {rj.get('model_id') or '–'}",
        f"- episodes: {len(rows)} of {rj.get('episodes_total', '?')} ({rj.get('status', '?')}); "
        f"config hash `{rj.get('config_hash', '?')}`",
        "- wall time of run sessions (s): "
        + (", ".join(str(x) for x in rj.get("wall_s_sessions", [])) or "–"),
        f"- versions: {vtext or '–'}",
    ]
    return lines


def table_i_md(stats: dict[str, Any]) -> list[str]:
    scen = stats["scenarios"]
    out = ["| Category | Metric | " + " | ".join(scen) + " |", "|---|---|" + "---|" * len(scen)]
    last = None
    for m in METRICS:
        cat = m.category if m.category != last else ""
        last = m.category
        cells = [_cell_md(stats["cells"][sc][m.key]) for sc in scen]
        out.append(f"| {cat} | {m.label} ({m.direction}) | " + " | ".join(cells) + " |")
    return out


def summary_md(stats: dict[str, Any]) -> list[str]:
    out: list[str] = []
    methods = stats["methods"]
    for sc in stats["scenarios"]:
        out += [
            f"### Scenario {sc}",
            "",
            "| Metric | " + " | ".join(display(m) for m in methods) + " |",
            "|---|" + "---|" * len(methods),
        ]
        for metric in METRICS:
            summ = stats["summary"][sc][metric.key]
            cells = []
            for m in methods:
                s = summ[m]
                if not s["n"]:
                    cells.append("–")
                elif metric.key == "success":
                    k = round(s["mean"] * s["n"])
                    cells.append(f"{k}/{s['n']} ({100 * s['mean']:.0f} %)")
                else:
                    cells.append(
                        f"{_num(s['median'])} [{_num(s['q1'])}, {_num(s['q3'])}]<br>"
                        f"{_num(s['mean'])} ± {_num(s['sd'])}"
                    )
            out.append(f"| {metric.label} | " + " | ".join(cells) + " |")
        out.append("")
    return out


def tests_md(stats: dict[str, Any]) -> list[str]:
    methods = stats["methods"]
    out = [
        "| Scenario | Metric | n seeds | omnibus test, p | Shapiro-Wilk p ("
        + ", ".join(display(m) for m in methods)
        + ") | mean rank ("
        + ", ".join(display(m) for m in methods)
        + ") |",
        "|---|---|---|---|---|---|",
    ]
    for sc in stats["scenarios"]:
        for metric in METRICS:
            c = stats["cells"][sc][metric.key]
            if c["class"] == "undefined" and not c.get("n_blocks"):
                out.append(f"| {sc} | {metric.label} | – | {c.get('reason', '')} | – | – |")
                continue
            t = c.get("test") or {}
            test = f"{t.get('name', '–')}, {_p(t.get('p'))}" if t else c.get("reason", "–")
            sh = ", ".join(_p((c.get("shapiro", {}).get(m) or {}).get("p")) for m in methods)
            mr = c.get("mean_ranks") or {}
            ranks = ", ".join(_num(mr.get(m), 2) for m in methods) if mr else "–"
            out.append(
                f"| {sc} | {metric.label} | {c.get('n_blocks', 0)} | {test} | {sh} | {ranks} |"
            )
    return out


def comparison_md(cmp: dict[str, Any]) -> list[str]:
    out = [
        "| Metric | Scenario | Ours | Paper (Table I) | class agrees | ranking agrees |",
        "|---|---|---|---|---|---|",
    ]
    label = {m.key: m.label for m in METRICS}
    for c in cmp["cells"]:
        ours = f"{MARK[c['ours_class']]} {c['ours_class']}" + (
            f": {c['ours_ranking']}" if c["ours_ranking"] else ""
        )
        paper = f"{MARK[c['paper_class']]} {c['paper_class']}" + (
            f": {c['paper_ranking']}" if c["paper_ranking"] else ""
        )
        out.append(
            f"| {label[c['metric']]} | {c['scenario']} | {ours} | {paper} | "
            f"{'yes' if c['class_agrees'] else 'no'} | {'yes' if c['ranking_agrees'] else 'no'} |"
        )
    return out


def _tex_escape(s: str) -> str:
    return (
        s.replace("\\", r"\textbackslash{}")
        .replace("&", r"\&")
        .replace("%", r"\%")
        .replace("_", r"\_")
        .replace("#", r"\#")
        .replace("^", r"\^{}")
    )


def _tex_breakable(name: str) -> str:
    """A name that may break after "_" or "-" in a narrow column (long scenario names)."""
    return _tex_escape(name).replace("\\_", "\\_\\allowbreak{}").replace("-", "-\\allowbreak{}")


def _tex_ranking(ranking: str, bold: set[str]) -> str:
    """A ranking "SAATT, Ablation/SFM, A*" as TeX that may break after "," and "/"; a group
    holding every ``bold`` method (SAATT tied with its ablation) is set in bold."""
    parts = []
    for group in ranking.split(", "):
        names = group.split("/")
        text = "/\\allowbreak{}".join(_tex_escape(n) for n in names)
        if bold and bold <= set(names):
            text = r"\textbf{" + text + "}"
        parts.append(text)
    return ",\\allowbreak{} ".join(parts)


def _tex_bold_methods(stats: dict[str, Any]) -> set[str]:
    """Display names of the proposed method and its ablation (bold where tied)."""
    from saatt_mj import registry

    names = {registry.display(m) for m in stats.get("methods", []) if m in ("saatt", "ablation")}
    return names if len(names) == 2 else set()


def table_tex(stats: dict[str, Any], caption: str, layout: str = "page") -> str:
    """Table I as LaTeX (booktabs, ``xcolor``'s ``\\cellcolor``, ``tabularx``).

    ``layout="page"``: a ``table*`` as wide as a two-column paper's text
    (``\\textwidth``, 7.16 in in IEEE's templates); ``"column"``: a ``table`` one column
    wide (``\\columnwidth``, 3.5 in), the categories as row headings. Rankings wrap
    inside their cells, so the table is exactly the line width at any number of
    scenarios; needs ``\\usepackage{booktabs,tabularx}`` and ``\\usepackage[table]{xcolor}``.
    """
    if layout not in TEX_WIDTH_IN:
        raise ValueError(f"layout must be one of {sorted(TEX_WIDTH_IN)}, got {layout!r}")
    page = layout == "page"
    scen = stats["scenarios"]
    bold = _tex_bold_methods(stats)
    env = "table*" if page else "table"
    # 8 pt (page) / 7 pt (column) text; one step smaller when many scenarios share the width
    many = len(scen) > (5 if page else 3)
    size = (
        ("\\scriptsize" if many else "\\footnotesize")
        if page
        else ("\\tiny" if many else "\\scriptsize")
    )
    ragged = ">{\\raggedright\\arraybackslash}"
    # fixed label columns, the scenarios share the rest equally (X)
    if page:
        spec = f"@{{}}{ragged}p{{0.1\\linewidth}}{ragged}p{{0.25\\linewidth}}" + (
            f"{ragged}X" * len(scen)
        )
    else:
        spec = f"@{{}}{ragged}p{{0.27\\linewidth}}" + f"{ragged}X" * len(scen)
    # no @{} on the right: colortbl's fill covers a cell's padding, and the last
    # column's must lie inside the table (with @{} it would stick out by \tabcolsep)
    lines = [
        f"% Table I style results ({layout} width: {TEX_WIDTH_IN[layout]} in in a two-column "
        "IEEE paper).",
        "% Needs \\usepackage{booktabs}, \\usepackage{tabularx} and \\usepackage[table]{xcolor}.",
        *(
            f"\\definecolor{{{name}}}{{RGB}}{{{r},{g},{b}}}"
            for name, (r, g, b) in TEX_COLORS_RGB.items()
        ),
        f"\\begin{{{env}}}[t]",
        "\\centering",
        f"\\caption{{{_tex_escape(caption)}}}",
        f"\\label{{tab:result_ours{'' if page else '_column'}}}",
        size,
        f"\\setlength{{\\tabcolsep}}{{{'1.5pt' if many else '3pt'}}}",
        f"\\begin{{tabularx}}{{\\linewidth}}{{{spec}}}",
        "\\toprule",
        ("\\textbf{Category} & " if page else "")
        + "\\textbf{Metric} & "
        + " & ".join(f"\\textbf{{{_tex_breakable(s)}}}" for s in scen)
        + " \\\\",
        "\\midrule",
    ]
    last = None
    ncols = len(scen) + (2 if page else 1)
    for m in METRICS:
        new_cat = m.category != last
        if last is not None and new_cat:
            lines.append("\\midrule")
        if new_cat and not page:
            lines.append(
                f"\\multicolumn{{{ncols}}}{{@{{}}l}}{{\\textit{{{_tex_escape(m.category)}}}}} \\\\"
            )
        cat = f"\\textbf{{{_tex_escape(m.category)}}}" if new_cat else ""
        last = m.category
        label = _tex_escape(m.label).replace("m/s\\^{}3", "m/s$^3$")
        arrow = "$\\uparrow$" if "high to low" in m.direction else "$\\downarrow$"
        label = f"{label} ({m.direction})" if page else f"{label} {arrow}"
        cells = []
        for sc in scen:
            c = stats["cells"][sc][m.key]
            color = TEX_COLOR[c["class"]]
            if c["class"] in ("green", "red") and c.get("ranking"):
                text = _tex_ranking(c["ranking"], bold)
            elif c["class"] == "undefined":
                text = "undefined" if page else "--"
            else:
                text = ""
            cells.append(f"\\cellcolor{{{color}}}{text}")
        row = (f"{cat} & " if page else "") + f"{label} & " + " & ".join(cells) + " \\\\"
        lines.append(row)
    note = (
        "Gray: no statistically significant difference (Friedman, or Cochran's Q for "
        "success, $p \\ge 0.05$); green: SAATT ranked first; red: otherwise. Methods "
        "separated by ``/'' are not significantly different (Conover post-hoc, "
        "Holm-adjusted). SAATT/Ablation ties in bold. "
        + (
            "``undefined'': the metric does not exist in the scenario or the data are constant."
            if page
            else "$\\downarrow$/$\\uparrow$: lower/higher is better; --: undefined in the "
            "scenario (or constant data)."
        )
    )
    lines += [
        "\\bottomrule",
        "\\end{tabularx}",
        f"\\par\\smallskip\\parbox{{\\linewidth}}{{{note}}}",
        f"\\end{{{env}}}",
        "",
    ]
    return "\n".join(lines)


def tex_preview_document(table_file: str, layout: str = "page") -> str:
    """A stand-alone LaTeX document that sets ``table_file`` as in a two-column IEEE paper
    (letter paper, 7.16 in text width, 0.33 in column gap: 3.5 in columns), for a look
    or a width check without the paper itself."""
    return "\n".join(
        [
            "\\documentclass[10pt,twocolumn]{article}",
            "\\usepackage[letterpaper,textwidth=7.16in,columnsep=0.16in,top=0.75in,bottom=1in]{geometry}",
            "\\usepackage{booktabs,tabularx}",
            "\\usepackage[table]{xcolor}",
            "\\pagestyle{empty}",
            "\\begin{document}",
            f"\\input{{{table_file}}}",
            "\\null" if layout == "page" else "",
            "\\end{document}",
            "",
        ]
    )


def write_all(run_dir: Path) -> list[Path]:
    """Recompute stats.json, report.md, table.tex and figures/ for ``run_dir``."""
    run_dir = Path(run_dir)
    store = RunStore(run_dir)
    rows = store.read_rows()
    if not rows:
        raise ConfigError(f"{run_dir}/episodes.csv holds no episodes")
    run_json = store.read_run_json()
    cfg = (run_json or {}).get("config", {})
    present_m = {r["method"] for r in rows}
    present_s = {r["scenario"] for r in rows}
    methods = [m for m in cfg.get("methods", []) if m in present_m] or None
    scen_names = [s["name"] if isinstance(s, dict) else s for s in cfg.get("scenarios", [])]
    scenarios = [s for s in scen_names if s in present_s] or None
    stats = analyze(rows, methods, scenarios)
    cmp = compare(stats)
    stats["paper_table_i"] = {"cells": PAPER_TABLE_I, "agreement": cmp}
    written = []
    write_json(run_dir / "stats.json", stats)
    written.append(run_dir / "stats.json")
    from saatt_mj.eval.parquet import write_episodes_parquet

    written.append(write_episodes_parquet(run_dir, rows))

    backend = cfg.get("backend", "?")
    title = f"Evaluation report: suite {(run_json or {}).get('suite', '?')} on the {backend} world"
    errored = [r for r in rows if str(r.get("failure_reason", "")).startswith(ERROR_PREFIX)]
    failed = [r for r in rows if r.get("failure_reason") and r not in errored]
    md = [f"# {title}", ""]
    md += _config_lines(run_json, rows) + [""]
    md += [
        "## Table I (this run)",
        "",
        'Rankings best first; methods joined by "/" are not significantly different. '
        f"{MARK['gray']} no significant difference across methods (Friedman, or Cochran's Q "
        f"for success, p >= {stats['alpha']}), {MARK['green']} SAATT ranked first, "
        f"{MARK['red']} otherwise, {MARK['undefined']} undefined. Post-hoc: Conover for "
        f"unreplicated blocked data, p adjusted by **{stats['p_adjust']}**. "
        f"Ranking rule: {stats['ranking_rule']}.",
        "",
    ]
    md += table_i_md(stats) + [""]
    md += [
        "## Beside the paper's Table I",
        "",
        f"**{cmp['class_agree']} of {cmp['n_cells']} cells agree** in class "
        f"(gray / green / red; our undefined cells count as gray, as the paper draws them); "
        f"**{cmp['ranking_agree']} of {cmp['n_cells']}** also agree in the full ranking.",
        "",
    ]
    md += comparison_md(cmp) + [""]
    reading = reading_summary(run_dir, rows, cfg.get("scenario_sources", {}))
    if reading:
        write_json(run_dir / "hypotheses.json", reading)
        written.append(run_dir / "hypotheses.json")
        heldout = heldout_figures_of(cfg.get("llm")) if cfg.get("hypotheses") == "llm" else None
        md += reading_md(reading, str(cfg.get("hypotheses") or "?"), heldout)
    md += ["## Per method: median [IQR] and mean ± sd", ""]
    md += summary_md(stats)
    md += [
        "## Tests",
        "",
        "Shapiro-Wilk per method (p < 0.05: not normal), omnibus test per cell "
        "over the seeds where every method has a value.",
        "",
    ]
    md += tests_md(stats) + [""]
    if errored or failed:
        md += ["## Episodes with a failure reason", ""]
        if errored:
            md.append(
                f"{len(errored)} episode(s) raised an exception and are left out of the statistics:"
            )
            md += [
                f"- {r['scenario']} {r['method']} seed {r['seed']}: {r['failure_reason']}"
                for r in errored[:50]
            ]
        if failed:
            md.append(
                f"{len(failed)} episode(s) failed: ended by the world, or at the step limit "
                "(timeout, stuck, held) (kept, success = 0):"
            )
            md += [
                f"- {r['scenario']} {r['method']} seed {r['seed']}: {r['failure_reason']}"
                for r in failed[:50]
            ]
        md.append("")

    from saatt_mj.eval.figures import write_figures

    figs = write_figures(run_dir, rows, stats, run_json)
    md += ["## Figures", ""]
    md += [f"![{p.stem}](figures/{p.name})" for p in figs if p.suffix == ".png"] + [""]
    atomic_write_text(run_dir / "report.md", "\n".join(md))
    caption = f"Performance comparison across scenarios ({backend} world, this run)."
    atomic_write_text(run_dir / "table.tex", table_tex(stats, caption, "page"))
    atomic_write_text(run_dir / "table_column.tex", table_tex(stats, caption, "column"))
    written += [run_dir / "report.md", run_dir / "table.tex", run_dir / "table_column.tex"] + figs
    return written

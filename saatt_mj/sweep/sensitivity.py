"""What a sweep found: ``sensitivity.md``, ``sensitivity.json`` and ``figures/sens_*.png|pdf``.

For each varied parameter, the points along it are the base point plus the points that
change only that parameter (a one-at-a-time slice; for a grid, the slice through the
base values, or every point when the grid has no such slice). Along each slice:

* every Table I metric per method and scenario: the mean over the seeds with its 95 %
  bootstrap interval (``scipy.stats.bootstrap``, percentile method, 2000 resamples, a
  fixed generator so the same rows give the same intervals), drawn against the value;
* every Table I cell (scenario x metric) classified at each point by the suite's own
  statistics (:func:`saatt_mj.eval.stats.analyze`: Friedman / Conover-Holm, Cochran's Q,
  the ranking rule and the green / red / gray classes), and the cells whose class or
  ranking differs from the base point's listed: the fragile conclusions.

Episodes recorded as ``error:`` are left out, as in the suite's statistics.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from saatt_mj import registry
from saatt_mj.errors import ConfigError
from saatt_mj.eval.stats import analyze, parse_ranking
from saatt_mj.eval.store import ERROR_PREFIX, RunStore, as_float, write_json
from saatt_mj.sweep.run import point_dir
from saatt_mj.sweep.spec import BASE_POINT, Point, Sweep

CONFIDENCE = 0.95
N_RESAMPLES = 2000
BOOT_SEED = 0


def bootstrap_mean(values: Any) -> dict[str, Any]:
    """Mean and 95 % percentile-bootstrap interval of the finite ``values``."""
    from scipy.stats import bootstrap

    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    out: dict[str, Any] = {"n": int(len(v)), "mean": None, "lo": None, "hi": None}
    if len(v) == 0:
        return out
    out["mean"] = float(v.mean())
    if len(v) < 2 or np.ptp(v) == 0:
        out["lo"] = out["hi"] = float(v.mean())  # nothing to resample: no spread
        return out
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = bootstrap(
            (v,),
            np.mean,
            confidence_level=CONFIDENCE,
            n_resamples=N_RESAMPLES,
            method="percentile",
            rng=np.random.default_rng(BOOT_SEED),
        )
    out["lo"] = float(res.confidence_interval.low)
    out["hi"] = float(res.confidence_interval.high)
    return out


def _slice(sweep: Sweep, key: str, base_values: dict[str, Any]) -> list[Point]:
    """The points along ``key`` with every other varied parameter at its base value."""

    def others_at_base(pt: Point) -> bool:
        return all(
            pt.values.get(k, base_values[k]) == base_values[k] for k in sweep.parameters if k != key
        )

    pts = [pt for pt in sweep.points if others_at_base(pt)]
    if len({_value(pt, key, base_values) for pt in pts}) < 2:
        pts = list(sweep.points)  # a grid without a slice through the base: every point
    return sorted(pts, key=lambda pt: _sort_key(_value(pt, key, base_values)))


def _value(pt: Point, key: str, base_values: dict[str, Any]) -> Any:
    return pt.values.get(key, base_values[key])


def _sort_key(v: Any) -> tuple:
    return (0, float(v), "") if isinstance(v, (int, float)) else (1, 0.0, str(v))


def _load_points(sweep: Sweep, out: Path) -> dict[str, dict[str, Any]]:
    """Rows and Table I statistics of every point that has episodes."""
    found: dict[str, dict[str, Any]] = {}
    for pt in sweep.points:
        d = point_dir(out, pt)
        if not (d / "episodes.csv").is_file():
            continue
        rows = RunStore(d).read_rows()
        if not rows:
            continue
        meta = RunStore(d).read_run_json() or {}
        cfg = meta.get("config", {})
        methods = [m for m in cfg.get("methods", []) if m in {r["method"] for r in rows}] or None
        names = [s["name"] if isinstance(s, dict) else s for s in cfg.get("scenarios", [])]
        scenarios = [s for s in names if s in {r["scenario"] for r in rows}] or None
        found[pt.name] = {
            "rows": rows,
            "stats": analyze(rows, methods, scenarios),
            "complete": meta.get("status") == "complete",
        }
    return found


def _metric_table(rows: list[dict[str, str]], scenarios: list[str], methods: list[str]) -> dict:
    """scenario -> metric -> method -> bootstrap_mean of the non-error rows."""
    ok = [r for r in rows if not str(r.get("failure_reason", "")).startswith(ERROR_PREFIX)]
    out: dict[str, Any] = {}
    for sc in scenarios:
        out[sc] = {}
        for metric in registry.table_metrics():
            out[sc][metric.key] = {
                m: bootstrap_mean(
                    [
                        as_float(r.get(metric.key))
                        for r in ok
                        if r["scenario"] == sc and r["method"] == m
                    ]
                )
                for m in methods
            }
    return out


def _same_ranking(a: str | None, b: str | None) -> bool:
    if a is None or b is None:
        return a == b
    return parse_ranking(a) == parse_ranking(b)


def analyse(sweep: Sweep, out: Path) -> dict[str, Any]:
    """The sensitivity.json object (needs the base point's episodes)."""
    points = _load_points(sweep, Path(out))
    if BASE_POINT not in points:
        raise ConfigError(f"{out}: the base point has no episodes yet; run the sweep first")
    base_stats = points[BASE_POINT]["stats"]
    methods, scenarios = base_stats["methods"], base_stats["scenarios"]
    base_values = sweep.base_values()
    metrics = {pt: _metric_table(p["rows"], scenarios, methods) for pt, p in points.items()}
    cells = {
        pt: {
            sc: {
                k: {"class": c["class"], "ranking": c.get("ranking")}
                for k, c in p["stats"]["cells"].get(sc, {}).items()
            }
            for sc in scenarios
        }
        for pt, p in points.items()
    }
    params: dict[str, Any] = {}
    for key in sweep.parameters:
        along = [pt for pt in _slice(sweep, key, base_values) if pt.name in points]
        changes: dict[str, dict[str, list[dict[str, Any]]]] = {}
        for sc in scenarios:
            for metric in registry.table_metrics():
                base_cell = cells[BASE_POINT][sc].get(metric.key, {})
                diffs = []
                for pt in along:
                    cell = cells[pt.name][sc].get(metric.key, {})
                    cls_changed = cell.get("class") != base_cell.get("class")
                    rank_changed = not _same_ranking(cell.get("ranking"), base_cell.get("ranking"))
                    if cls_changed or rank_changed:
                        diffs.append(
                            {
                                "value": _value(pt, key, base_values),
                                "class": cell.get("class"),
                                "ranking": cell.get("ranking"),
                                "class_changed": cls_changed,
                            }
                        )
                if diffs:
                    changes.setdefault(sc, {})[metric.key] = diffs
        params[key] = {
            "base_value": base_values[key],
            "points": [
                {
                    "name": pt.name,
                    "value": _value(pt, key, base_values),
                    "complete": points[pt.name]["complete"],
                }
                for pt in along
            ],
            "changes": changes,
        }
    return {
        "sweep": sweep.name,
        "source": sweep.source,
        "mode": sweep.mode,
        "methods": methods,
        "scenarios": scenarios,
        "bootstrap": {
            "confidence": CONFIDENCE,
            "n_resamples": N_RESAMPLES,
            "method": "percentile (scipy.stats.bootstrap)",
        },
        "points_found": sorted(points),
        "points_missing": [pt.name for pt in sweep.points if pt.name not in points],
        "points_incomplete": sorted(n for n, p in points.items() if not p["complete"]),
        "parameters": params,
        "metrics": metrics,
        "cells": cells,
    }


# ----------------------------------------------------------------------- sensitivity.md
def _fmt(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _markdown(
    sweep: Sweep, result: dict[str, Any], flags: dict[str, Any], figures: list[str]
) -> str:
    methods, scenarios = result["methods"], result["scenarios"]
    base_cells = result["cells"][BASE_POINT]
    table_metrics = list(registry.table_metrics())
    md = [f"# Sensitivity: sweep {sweep.name}", ""]
    if sweep.description:
        md += [sweep.description, ""]
    given = {k: v for k, v in flags.items() if v is not None}
    md += [
        f"- sweep file: `{sweep.source}` ({sweep.mode}); "
        f"base suite `{Path(sweep.suite.source).name}`",
        f"- base overrides: {sweep.base_flags or '{}'}; command-line overrides: {given or '{}'}",
        f"- points: {len(result['points_found'])} with episodes of {len(sweep.points)}"
        + (f"; missing: {', '.join(result['points_missing'])}" if result["points_missing"] else "")
        + (
            f"; incomplete: {', '.join(result['points_incomplete'])}"
            if result["points_incomplete"]
            else ""
        ),
        f"- methods: {', '.join(registry.display(m) for m in methods)}; "
        f"scenarios: {', '.join(scenarios)}",
        "- intervals: 95 % percentile bootstrap of the mean over the seeds "
        f"({N_RESAMPLES} resamples); Table I classes from the suite's own statistics "
        "(docs/eval.md)",
        "",
        "## Table I at the base point",
        "",
        "| metric | " + " | ".join(scenarios) + " |",
        "|---|" + "---|" * len(scenarios),
    ]
    for metric in table_metrics:
        cells = []
        for sc in scenarios:
            c = base_cells[sc].get(metric.key, {})
            cells.append(
                f"{c.get('class', '?')}" + (f": {c['ranking']}" if c.get("ranking") else "")
            )
        md.append(f"| {metric.label} | " + " | ".join(cells) + " |")
    md += ["", "## Which Table I cells change across the range", ""]
    md += [
        "Per cell and parameter: the values at which the cell's class (green / red / gray / "
        "undefined) or its ranking differs from the base point. **Bold**: the new class; plain: "
        "the new ranking, same class. A blank cell is stable over the whole range.",
        "",
    ]
    params = result["parameters"]
    md.append(
        "| cell | base | class changes (parameter = value: new class) | ranking changes only |"
    )
    md.append("|---|---|---|---|")
    fragile: dict[str, list[str]] = {}
    rank_only: dict[str, list[str]] = {}
    for sc in scenarios:
        for metric in table_metrics:
            label = f"{sc} {metric.short}".replace("|", "\\|")  # inside a table cell
            base_cell = base_cells[sc].get(metric.key, {})
            base = base_cell.get("class", "?")
            classes, ranks = [], []
            for key in params:
                for d in params[key]["changes"].get(sc, {}).get(metric.key, []):
                    where = f"{key} = {_fmt(d['value'])}"
                    if d["class_changed"]:
                        rank = f" ({d['ranking']})" if d["ranking"] else ""
                        classes.append(f"**{where}: {d['class']}**{rank}")
                        fragile.setdefault(label, [])
                        if key not in fragile[label]:
                            fragile[label].append(key)
                    else:
                        ranks.append(f"{where}: {d['ranking'] or '-'}")
                        rank_only.setdefault(label, [])
                        if key not in rank_only[label]:
                            rank_only[label].append(key)
            if base_cell.get("ranking"):
                base += f" ({base_cell['ranking']})"
            md.append(f"| {label} | {base} | {'; '.join(classes)} | {'; '.join(ranks)} |")
    n_cells = len(scenarios) * len(table_metrics)
    md += ["", "## Summary", ""]
    md.append(
        f"- {len(fragile)} of {n_cells} cells change class somewhere in the range"
        + (":" if fragile else ".")
    )
    for label, keys in fragile.items():
        md.append(f"  - {label}: {', '.join(keys)}")
    only = {k: v for k, v in rank_only.items() if k not in fragile}
    md.append(f"- {len(only)} more change only their ranking" + (":" if only else "."))
    for label, keys in only.items():
        md.append(f"  - {label}: {', '.join(keys)}")
    md.append(f"- {n_cells - len(fragile) - len(only)} cells keep class and ranking everywhere.")
    md += ["", "## Metrics against each parameter", ""]
    md.append(
        "Mean over the seeds per method with its 95 % bootstrap interval (shaded); the "
        "dashed line marks the base value. One figure per parameter: a row per metric, a "
        "column per scenario."
    )
    md.append("")
    for key, stem in zip(params, figures, strict=True):
        md.append(f"- `{key}` (base {_fmt(params[key]['base_value'])}): `figures/{stem}.png`")
    md.append("")
    return "\n".join(md)


def _figure(result: dict[str, Any], key: str, figdir: Path) -> tuple[str, list[Path]]:
    from saatt_mj.plotting import PAGE_IN, pyplot, save_figure

    plt = pyplot()
    methods, scenarios = result["methods"], result["scenarios"]
    metrics = list(registry.table_metrics())
    par = result["parameters"][key]
    xs = [p["value"] for p in par["points"]]
    numeric = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in xs)
    pos = xs if numeric else list(range(len(xs)))
    fig, axes = plt.subplots(
        len(metrics),
        len(scenarios),
        figsize=(PAGE_IN, 1.05 * len(metrics) + 0.6),
        squeeze=False,
        sharex=True,
    )
    for i, metric in enumerate(metrics):
        for j, sc in enumerate(scenarios):
            ax = axes[i][j]
            for m in methods:
                stats = [result["metrics"][p["name"]][sc][metric.key][m] for p in par["points"]]
                mean = [s["mean"] if s["mean"] is not None else math.nan for s in stats]
                lo = [s["lo"] if s["lo"] is not None else math.nan for s in stats]
                hi = [s["hi"] if s["hi"] is not None else math.nan for s in stats]
                color = registry.color(m)
                ax.plot(pos, mean, marker="o", color=color, label=registry.display(m))
                ax.fill_between(pos, lo, hi, color=color, alpha=0.18, linewidth=0)
            if numeric:
                ax.axvline(par["base_value"], color="0.5", linestyle="--", linewidth=0.6)
            if i == 0:
                ax.set_title(f"scenario {sc}")
            if j == 0:
                ax.set_ylabel(
                    metric.short + (f" ({metric.unit})" if metric.unit else ""), fontsize=7
                )
            if i == len(metrics) - 1:
                ax.set_xlabel(key)
                if not numeric:
                    ax.set_xticks(pos, [str(x) for x in xs])
    fig.align_ylabels([row[0] for row in axes])
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", ncol=len(methods), bbox_to_anchor=(0.5, 1.0))
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    stem = "sens_" + "".join(c if c.isalnum() or c in "._-" else "_" for c in key)
    return stem, save_figure(fig, figdir, stem)


def write_sensitivity(sweep: Sweep, out: Path, flags: dict[str, Any] | None = None) -> list[Path]:
    """Write sensitivity.md, sensitivity.json and one figure per parameter; their paths."""
    out = Path(out)
    result = analyse(sweep, out)
    figdir = out / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    stems, figs = [], []
    for key in result["parameters"]:
        stem, paths = _figure(result, key, figdir)
        stems.append(stem)
        figs += paths
    md = out / "sensitivity.md"
    md.write_text(_markdown(sweep, result, flags or {}, stems))
    js = out / "sensitivity.json"
    write_json(js, result)
    return [md, js, *figs]

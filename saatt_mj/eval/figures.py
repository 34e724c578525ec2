"""The paper's figures from a run directory (matplotlib, Agg), each as PNG and PDF.

Sized for print (:mod:`saatt_mj.plotting`): one column (3.5 in) or the full page width
(7.16 in) at 7-8 pt text; PDFs embed TrueType (Type 42) fonts.

* ``radar_<scenario>`` (column): Fig. 2. Each metric's radius is 1 minus the method's gap
  to the best method, relative to the metric's magnitude: ``1 - |v - best| / max|v|``
  (means over the seeds). The best method sits on the outer ring, a method 1 % worse
  at 0.99, and a metric where every method is equal puts all on the ring. Methods differ
  in line style and marker as well as colour, so identical curves stay visible.
* ``overlay`` (Fig. 3) and ``rationale_<scenario>`` (Fig. 4), the per-episode scenes:
  :mod:`saatt_mj.eval.figures_scene`.
* ``box_<metric>`` (page, or column for one or two scenarios): per scenario, a box plot
  per method with every episode as a dot; a success metric (0/1) as the success rate
  with its 95 % Wilson interval; a panel whose values are all equal as that value with
  a note; values far beyond the whiskers as a count at the panel's edge (with the
  largest value) so that one outlier does not squash the others.
* ``cd_<scenario>`` (column): a critical-difference diagram per metric (mean within-seed
  rank, 1 = best; a bar joins methods the post-hoc test does not separate), drawn with
  ``scikit_posthocs.critical_difference_diagram``.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from saatt_mj import registry
from saatt_mj.eval.figures_scene import overlay, rationale
from saatt_mj.eval.figures_style import _color, _plt, _save, _style
from saatt_mj.eval.stats import METRIC_BY_KEY, METRICS, display
from saatt_mj.eval.store import ERROR_PREFIX, as_float
from saatt_mj.plotting import COLUMN_IN, PAGE_IN

# Colours and short metric names come from the registry (one entry per method / metric).
COLORS = {m: registry.color(m) for m in registry.names("method", builtin_only=True)}
SHORT = {m.key: m.short for m in METRICS}
OUTLIER_FACTOR = 3.0  # a panel is clipped when its range exceeds the whiskers' this many times


# ---------------------------------------------------------------------------- radar
def radar_values(
    summary: dict[str, dict[str, dict[str, Any]]], methods: list[str], metrics: list[str]
) -> dict[str, list[float]]:
    """Per method, ``1 - |mean - best| / max|mean|`` for each of ``metrics`` (in order).

    ``best`` is the best method's mean in the metric's direction; 1 is best, a method
    10 % worse than the best sits at 0.9, a metric equal for every method gives 1 for all;
    NaN where a method has no value.
    """
    out: dict[str, list[float]] = {m: [] for m in methods}
    for key in metrics:
        higher = METRIC_BY_KEY[key].higher_is_better if key in METRIC_BY_KEY else False
        means = np.array([as_float(summary[key][m]["mean"]) for m in methods], float)
        finite = means[np.isfinite(means)]
        best = (finite.max() if higher else finite.min()) if finite.size else math.nan
        scale = float(np.abs(finite).max()) if finite.size else 0.0
        for m, v in zip(methods, means, strict=True):
            if not math.isfinite(v):
                out[m].append(math.nan)
            elif scale <= 1e-12:
                out[m].append(1.0)
            else:
                out[m].append(float(min(1.0, max(0.0, 1.0 - abs(v - best) / scale))))
    return out


def _fmt(v: float) -> str:
    if not math.isfinite(v):
        return "–"
    if abs(v) < 1e-9:  # float noise of an exact zero (e.g. a straight drive's |omega|)
        return "0"
    return f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"


def radar(stats: dict[str, Any], scenario: str, fig_dir: Path) -> list[Path]:
    plt = _plt()
    methods = stats["methods"]
    summ = stats["summary"][scenario]
    cells = stats["cells"][scenario]
    metrics = [
        m.key
        for m in METRICS
        if cells[m.key]["reason"]
        not in ("no pedestrians in this scenario", "no social group in this scenario")
        and any(summ[m.key][x]["n"] for x in methods)
    ]
    fig = plt.figure(figsize=(COLUMN_IN, COLUMN_IN + 0.55))
    ax = fig.add_axes([0.19, 0.17, 0.62, 0.62], polar=True)
    if len(metrics) >= 3:
        vals = radar_values(summ, methods, metrics)
        angles = np.linspace(0, 2 * np.pi, len(metrics), endpoint=False).tolist()
        for m in methods:
            st = _style(methods, m)
            v = vals[m] + vals[m][:1]
            ax.plot(
                angles + angles[:1],
                v,
                color=st["color"],
                ls=st["ls"],
                marker=st["marker"],
                ms=3.5,
                lw=1.3,
                label=display(m),
                clip_on=False,
            )
        labels = []
        for k in metrics:
            means = [as_float(summ[k][x]["mean"]) for x in methods]
            finite = [v for v in means if math.isfinite(v)]
            higher = METRIC_BY_KEY[k].higher_is_better
            best = (max(finite) if higher else min(finite)) if finite else math.nan
            unit = METRIC_BY_KEY[k].unit
            unit = f" {unit}" if unit and unit != "steps" else ""
            labels.append(f"{SHORT.get(k, k)}\nbest {_fmt(best)}{unit}")
        ax.set_xticks(angles)
        ax.set_xticklabels(labels, fontsize=6.5)
        ax.tick_params(axis="x", pad=6)
        ax.set_ylim(0, 1.0)
        ax.set_yticks([0.25, 0.5, 0.75, 1.0])
        ax.set_yticklabels(["0.25", "0.5", "0.75", "1"], fontsize=5.5, color="0.4")
        ax.set_rlabel_position(90 / len(metrics))
        ax.grid(lw=0.4, color="0.8")
        fig.legend(
            *ax.get_legend_handles_labels(),
            loc="lower center",
            ncol=min(4, len(methods)),
            bbox_to_anchor=(0.5, 0.0),
            handlelength=2.2,
        )
    else:
        ax.set_axis_off()
        ax.text(0.5, 0.5, "fewer than 3 defined metrics", ha="center", transform=ax.transAxes)
    fig.suptitle(
        f"Scenario {scenario}: 1 - gap to the best method, relative (outer = best)",
        y=0.98,
        fontsize=8,
    )
    return _save(fig, fig_dir, f"radar_{scenario}")


# -------------------------------------------------------------------------- boxes
def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The 95 % Wilson score interval of a rate k/n (0, 0 for n = 0)."""
    if n <= 0:
        return 0.0, 0.0
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def clip_limits(
    data: list[np.ndarray], factor: float = OUTLIER_FACTOR
) -> tuple[float, float] | None:
    """The y range to draw when values far beyond the whiskers would squash the boxes.

    Whiskers are Tukey's (1.5 IQR, within the data) over every method's values; when the
    data reach more than ``factor`` whisker-spans beyond them (above or below), the range
    is clipped to the whiskers plus a margin. None: draw everything.
    """
    lo_w, hi_w, lo_d, hi_d = math.inf, -math.inf, math.inf, -math.inf
    for d in data:
        if not len(d):
            continue
        q1, q3 = np.percentile(d, [25, 75])
        iqr = q3 - q1
        lo_w = min(lo_w, float(d[d >= q1 - 1.5 * iqr].min()))
        hi_w = max(hi_w, float(d[d <= q3 + 1.5 * iqr].max()))
        lo_d, hi_d = min(lo_d, float(d.min())), max(hi_d, float(d.max()))
    if not math.isfinite(lo_w):
        return None
    span = max(hi_w - lo_w, 1e-9 + 0.05 * max(abs(hi_w), abs(lo_w)))
    if (hi_d - lo_d) <= factor * span:
        return None
    top = hi_w + 0.25 * span if hi_d - hi_w > (factor - 1) * span / 2 else hi_d + 0.05 * span
    bottom = lo_w - 0.25 * span if lo_w - lo_d > (factor - 1) * span / 2 else lo_d - 0.05 * span
    return bottom, top


def _box_panel(ax: Any, data: list[np.ndarray], methods: list[str], metric: Any) -> None:
    positions = np.arange(1, len(methods) + 1)
    allv = (
        np.concatenate([d for d in data if len(d)]) if any(len(d) for d in data) else np.array([])
    )
    count_like = metric.unit == "steps" or metric.binary
    if allv.size and np.ptp(allv) == 0.0:
        v = float(allv[0])
        for pos, d, m in zip(positions, data, methods, strict=True):
            if len(d):
                ax.plot([pos - 0.3, pos + 0.3], [v, v], color=_color(m), lw=2)
        half = 1.0 if count_like else max(0.1 * abs(v), 0.1)
        lo, hi = v - half, v + half
        if count_like and v >= 0:
            lo = v - 0.1  # counts: nothing below the value is possible
        ax.set_ylim(lo, hi)
        ax.text(
            0.5,
            0.9,
            f"every episode: {_fmt(v)}",
            ha="center",
            va="top",
            transform=ax.transAxes,
            fontsize=6.5,
            color="0.3",
        )
        return
    bp = ax.boxplot(
        [d if len(d) else [np.nan] for d in data],
        positions=positions,
        patch_artist=True,
        widths=0.55,
        showfliers=False,
        medianprops={"color": "black", "lw": 1.4},
        whiskerprops={"lw": 0.7},
        capprops={"lw": 0.7},
        boxprops={"lw": 0.7},
    )
    for patch, m in zip(bp["boxes"], methods, strict=True):
        patch.set_facecolor(_color(m))
        patch.set_alpha(0.35)
    rng = np.random.default_rng(0)  # fixed jitter: the same figure on every run
    limits = clip_limits(data)
    for pos, d, m in zip(positions, data, methods, strict=True):
        if not len(d):
            continue
        x = pos + rng.uniform(-0.17, 0.17, len(d))
        shown = np.ones(len(d), bool)
        if limits is not None:
            shown = (d >= limits[0]) & (d <= limits[1])
        ax.scatter(x[shown], d[shown], s=4, color=_color(m), edgecolor="none", alpha=0.8, zorder=3)
        if limits is not None:
            for side, mask, y, va in (
                ("above", d > limits[1], limits[1], "top"),
                ("below", d < limits[0], limits[0], "bottom"),
            ):
                if mask.any():
                    extreme = d[mask].max() if side == "above" else d[mask].min()
                    ax.plot(
                        pos,
                        y,
                        marker="^" if side == "above" else "v",
                        color=_color(m),
                        ms=4,
                        clip_on=False,
                        zorder=4,
                    )
                    ax.annotate(
                        f"{int(mask.sum())} off scale\n"
                        f"({'max' if side == 'above' else 'min'} {_fmt(extreme)})",
                        (pos, y),
                        textcoords="offset points",
                        xytext=(0, -4 if va == "top" else 4),
                        ha="center",
                        va=va,
                        fontsize=5,
                        color="0.2",
                    )
    if limits is not None:
        ax.set_ylim(*limits)


def _success_panel(ax: Any, data: list[np.ndarray], methods: list[str]) -> None:
    positions = np.arange(1, len(methods) + 1)
    for pos, d, m in zip(positions, data, methods, strict=True):
        if not len(d):
            continue
        k, n = int(round(float(np.sum(d)))), len(d)
        lo, hi = wilson_interval(k, n)
        rate = k / n
        ax.bar(pos, rate, width=0.55, color=_color(m), alpha=0.45, edgecolor=_color(m), lw=0.7)
        ax.errorbar(pos, rate, yerr=[[rate - lo], [hi - rate]], color="black", lw=0.8, capsize=2)
        ax.text(pos, min(hi, 1.0) + 0.03, f"{k}/{n}", ha="center", va="bottom", fontsize=6)
    ax.set_ylim(0, 1.18)
    ax.set_yticks([0, 0.25, 0.5, 0.75, 1.0])


def boxes(rows: list[dict[str, Any]], stats: dict[str, Any], fig_dir: Path) -> list[Path]:
    plt = _plt()
    methods, scen = stats["methods"], stats["scenarios"]
    out: list[Path] = []
    ok = [r for r in rows if not str(r.get("failure_reason", "")).startswith(ERROR_PREFIX)]
    n = max(1, len(scen))
    ncols = min(n, 4)
    nrows = math.ceil(n / ncols)
    width = PAGE_IN if n > 2 else COLUMN_IN
    for metric in METRICS:
        fig, axes = plt.subplots(
            nrows, ncols, figsize=(width, 2.0 * nrows + 0.3), squeeze=False, layout="constrained"
        )
        flat = list(axes.flat)
        for ax in flat[len(scen) :]:
            ax.set_axis_off()
        for ax, sc in zip(flat, scen, strict=False):
            data = []
            for m in methods:
                v = np.array(
                    [
                        as_float(r.get(metric.key))
                        for r in ok
                        if r["scenario"] == sc and r["method"] == m
                    ]
                )
                data.append(v[np.isfinite(v)])
            cell = stats["cells"][sc][metric.key]
            if not any(len(d) for d in data):
                ax.text(
                    0.5,
                    0.5,
                    textwrap.fill(cell.get("reason") or "no data", 24),
                    ha="center",
                    va="center",
                    transform=ax.transAxes,
                    fontsize=6.5,
                )
                ax.set_xticks([])
                ax.set_yticks([])
            else:
                if metric.binary:
                    _success_panel(ax, data, methods)
                else:
                    _box_panel(ax, data, methods, metric)
                ax.set_xticks(range(1, len(methods) + 1), [display(m) for m in methods])
                ax.tick_params(axis="x", labelsize=6.5, length=0)
                ax.set_xlim(0.4, len(methods) + 0.6)
            title = f"{sc}"
            if cell.get("ranking"):
                title += f": {cell['ranking']}"
            elif cell.get("class") == "gray":
                title += ": n.s."
            ax.set_title(textwrap.fill(title, 34), fontsize=7)
            ax.grid(axis="y", lw=0.3, color="0.85")
            ax.set_axisbelow(True)
        label = METRIC_BY_KEY[metric.key].label + (" (rate, 95 % CI)" if metric.binary else "")
        for row in axes:
            row[0].set_ylabel(label, fontsize=7)
        fig.suptitle(f"{METRIC_BY_KEY[metric.key].label} ({metric.direction})")
        out += _save(fig, fig_dir, f"box_{metric.key}")
    return out


# ------------------------------------------------------ critical difference diagrams
def cd_diagram(stats: dict[str, Any], scenario: str, fig_dir: Path) -> list[Path]:
    """Critical-difference diagrams of ``scenario``: one row per metric with ranks."""
    import pandas as pd
    import scikit_posthocs as sp

    plt = _plt()
    methods = stats["methods"]
    cells = stats["cells"][scenario]
    rowsdef = [m for m in METRICS if cells[m.key].get("mean_ranks")]
    n = max(1, len(rowsdef))
    fig, axes = plt.subplots(
        n, 1, figsize=(COLUMN_IN, 0.25 + 0.8 * n), squeeze=False, layout="constrained"
    )
    if not rowsdef:
        axes[0][0].set_axis_off()
        axes[0][0].text(
            0.5,
            0.5,
            "no metric with ranks in this scenario",
            ha="center",
            transform=axes[0][0].transAxes,
        )
    names = {m: display(m) for m in methods}
    palette = {names[m]: _color(m) for m in methods}
    for ax, metric in zip(axes[:, 0], rowsdef, strict=False):
        c = cells[metric.key]
        ranks = {names[m]: float(r) for m, r in c["mean_ranks"].items() if m in names}
        present = [m for m in methods if names[m] in ranks]
        pmat = (c.get("posthoc") or {}).get("p_adjusted")
        sig = pd.DataFrame(
            1.0, index=[names[m] for m in present], columns=[names[m] for m in present]
        )
        if pmat:
            for a in present:
                for b in present:
                    if a != b:
                        sig.loc[names[a], names[b]] = float(pmat.get(a, {}).get(b, 1.0))
        sp.critical_difference_diagram(
            pd.Series(ranks),
            sig,
            ax=ax,
            alpha=float(stats.get("alpha", 0.05)),
            color_palette=palette,
            label_props={"fontsize": 6},
            marker_props={"s": 12},
            elbow_props={"linewidth": 0.7},
            crossbar_props={"linewidth": 1.6, "color": "0.2"},
        )
        ax.tick_params(axis="x", labelsize=6, pad=1)
        test = c.get("test") or {}
        p = test.get("p")
        tname = {"friedman": "Friedman", "wilcoxon": "Wilcoxon", "cochran_q": "Cochran's Q"}.get(
            test.get("name", ""), test.get("name", "")
        )
        ax.set_title(
            f"{metric.label}: {tname} p = {p:.2g}" if p is not None else metric.label,
            fontsize=6.5,
            loc="left",
            pad=2,
        )
    fig.suptitle(
        f"Scenario {scenario}: mean rank per metric (1 = best; bars: not different)", fontsize=7.5
    )
    return _save(fig, fig_dir, f"cd_{scenario}")


def write_figures(
    run_dir: Path,
    rows: list[dict[str, Any]],
    stats: dict[str, Any],
    run_json: dict[str, Any] | None,
) -> list[Path]:
    """Every figure into ``run_dir/figures``; returns the files written."""
    fig_dir = run_dir / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    out: list[Path] = []
    for sc in stats["scenarios"]:
        out += radar(stats, sc, fig_dir)
    out += overlay(run_dir, rows, stats, run_json, fig_dir)
    rat = "C" if "C" in stats["scenarios"] else None
    if rat is None:
        peds = [
            sc
            for sc in stats["scenarios"]
            if stats["cells"][sc]["min_ped_distance"]["class"] != "undefined"
        ]
        rat = peds[-1] if peds else (stats["scenarios"][-1] if stats["scenarios"] else None)
    if rat is not None:
        out += rationale(run_dir, rows, stats, run_json, fig_dir, rat)
    out += boxes(rows, stats, fig_dir)
    for sc in stats["scenarios"]:
        out += cd_diagram(stats, sc, fig_dir)
    return out

"""The paper's figures from a run directory (matplotlib, Agg), each as PNG and PDF.

Sized for print (:mod:`saatt_mj.plotting`): one column (3.5 in) or the full page width
(7.16 in) at 7-8 pt text; PDFs embed TrueType (Type 42) fonts.

* ``radar_<scenario>`` (column): Fig. 2. Each metric's radius is 1 minus the method's gap
  to the best method, relative to the metric's magnitude: ``1 - |v - best| / max|v|``
  (means over the seeds). The best method sits on the outer ring, a method 1 % worse
  at 0.99, and a metric where every method is equal puts all on the ring. Methods differ
  in line style and marker as well as colour, so identical curves stay visible.
* ``overlay`` (page): Fig. 3, all methods' trajectories for one representative seed per
  scenario (the seed whose travel time and path length lie closest to the medians).
* ``rationale_<scenario>`` (column): Fig. 4, SAATT's trajectory with every hypothesis
  refresh numbered, the chosen intents, and the rationales listed below the map.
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

import json
import math
import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from saatt_mj import registry
from saatt_mj.eval.stats import METRIC_BY_KEY, METRICS, display
from saatt_mj.eval.store import ERROR_PREFIX, as_float, episode_name
from saatt_mj.plotting import COLUMN_IN, PAGE_IN, pyplot, save_figure

# Colours and short metric names come from the registry (one entry per method / metric).
COLORS = {m: registry.color(m) for m in registry.names("method", builtin_only=True)}
SHORT = {m.key: m.short for m in METRICS}
LINESTYLES = ("-", "--", ":", "-.")
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")
OUTLIER_FACTOR = 3.0  # a panel is clipped when its range exceeds the whiskers' this many times


def _plt():
    return pyplot()


def _save(fig: Any, fig_dir: Path, stem: str) -> list[Path]:
    return save_figure(fig, fig_dir, stem)


def _color(m: str) -> str:
    return registry.color(m)


def _style(methods: list[str], m: str) -> dict[str, Any]:
    """Colour, line style and marker of method ``m`` (by its position in ``methods``)."""
    i = methods.index(m) if m in methods else 0
    return {
        "color": _color(m),
        "ls": LINESTYLES[i % len(LINESTYLES)],
        "marker": MARKERS[i % len(MARKERS)],
    }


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


def load_npz(run_dir: Path, scenario: str, method: str, seed: int) -> dict[str, np.ndarray] | None:
    path = run_dir / "trajectories" / f"{episode_name(scenario, method, seed)}.npz"
    if not path.exists():
        return None
    with np.load(path) as d:
        return {k: d[k] for k in d.files}


def representative_seed(
    rows: list[dict[str, Any]], scenario: str, methods: list[str]
) -> int | None:
    """The seed whose travel time and path length lie closest to each method's median."""
    ok = [
        r
        for r in rows
        if r["scenario"] == scenario
        and not str(r.get("failure_reason", "")).startswith(ERROR_PREFIX)
    ]
    by = {(r["method"], int(r["seed"])): r for r in ok}
    seeds = sorted({int(r["seed"]) for r in ok if all((m, int(r["seed"])) in by for m in methods)})
    if not seeds:
        return None
    score = np.zeros(len(seeds))
    for key in ("travel_time", "path_length"):
        for m in methods:
            v = np.array([as_float(by[(m, s)][key]) for s in seeds])
            med = np.nanmedian(v)
            spread = np.nanstd(v) or 1.0
            score += np.nan_to_num(np.abs(v - med) / spread, nan=10.0)
    return seeds[int(np.argmin(score))]


def _layout(run_json: dict[str, Any] | None, scenario: str, seed: int) -> Any | None:
    try:
        from saatt_mj import scenarios

        src = ((run_json or {}).get("config", {}).get("scenario_sources", {}) or {}).get(
            scenario, scenario
        )
        return scenarios.load(src).sample(seed)
    except Exception:
        return None


def _draw_scene(ax: Any, layout: Any, traj_any: dict[str, np.ndarray] | None, params: Any) -> None:
    from matplotlib.patches import Circle, Rectangle

    if layout is not None:
        ax.add_patch(
            Rectangle(
                (0, 0), layout.room_width_m, layout.room_height_m, fill=False, lw=1.0, color="k"
            )
        )
        ax.plot(*layout.start[:2], marker="o", color="k", ms=4, zorder=5)
        ax.annotate(
            "start", layout.start[:2], textcoords="offset points", xytext=(4, -8), fontsize=6
        )
        ax.add_patch(Circle(layout.goal, 0.5, fill=False, ls="--", color="k"))
        ax.plot(*layout.goal, marker="*", color="gold", mec="k", ms=8, mew=0.5, zorder=5)
        ax.annotate("goal", layout.goal, textcoords="offset points", xytext=(5, 3), fontsize=6)
        ax.set_xlim(-0.2, layout.room_width_m + 0.2)
        ax.set_ylim(-0.2, layout.room_height_m + 0.2)
        if layout.groups and params is not None:
            from saatt_mj.metrics import bubble_of_group

            ids = [p.id for p in layout.pedestrians]
            for g in layout.groups:
                pos = np.array([layout.pedestrians[ids.index(i)].state_at(0.0)[0] for i in g])
                c, r = bubble_of_group(
                    pos, params.env.r_ped_m, params.planner.m_personal_m, params.planner.m_group_m
                )
                ax.add_patch(Circle(c, r, color="purple", alpha=0.12, lw=0))
                ax.add_patch(Circle(c, r, fill=False, color="purple", ls=":", lw=1))
    if traj_any is not None and traj_any["ped_xy"].ndim == 3:
        peds = traj_any["ped_xy"]
        r_ped = params.env.r_ped_m if params is not None else 0.3
        for j in range(peds.shape[1]):
            path = peds[:, j]
            ax.plot(path[:, 0], path[:, 1], color="0.45", lw=0.7, ls="--")
            ax.add_patch(Circle(path[0], r_ped, color="0.6", alpha=0.6))
            ax.add_patch(Circle(path[-1], r_ped, fill=False, color="0.3"))
            if np.linalg.norm(path[-1] - path[0]) > 0.2:
                ax.annotate(
                    "",
                    path[-1],
                    path[max(0, len(path) - 6)],
                    arrowprops={"arrowstyle": "->", "color": "0.3"},
                )
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def _params(run_json: dict[str, Any] | None) -> Any:
    try:
        from saatt_mj.params import params_from_dict

        return params_from_dict((run_json or {}).get("config", {}).get("param_overrides", {}) or {})
    except Exception:
        from saatt_mj.params import Params

        return Params()


def read_decisions(run_dir: Path, scenario: str, method: str, seed: int) -> list[dict[str, Any]]:
    path = run_dir / "decisions" / f"{episode_name(scenario, method, seed)}.jsonl"
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return out


def _chosen_text(d: dict[str, Any]) -> tuple[str, str]:
    hyps = d.get("hypotheses") or []
    chosen = d.get("chosen")
    h = hyps[chosen] if isinstance(chosen, int) and 0 <= chosen < len(hyps) else None
    if h is None:
        return "", d.get("rationale", "") or ""
    intents = ", ".join(f"ped {k}: {v}" for k, v in (h.get("intents") or {}).items())
    if h.get("groups"):
        intents += "; groups " + " ".join("{" + ",".join(map(str, g)) + "}" for g in h["groups"])
    return intents, h.get("rationale") or d.get("rationale", "") or ""


# ------------------------------------------------------------------------ overlay
def overlay(
    run_dir: Path,
    rows: list[dict[str, Any]],
    stats: dict[str, Any],
    run_json: dict[str, Any] | None,
    fig_dir: Path,
) -> list[Path]:
    plt = _plt()
    methods, scen = stats["methods"], stats["scenarios"]
    params = _params(run_json)
    n = max(1, len(scen))
    ncols = min(n, 3)
    nrows = math.ceil(n / ncols)
    width = PAGE_IN if n > 1 else COLUMN_IN
    panel = width / ncols
    fig, axes = plt.subplots(
        nrows,
        ncols,
        figsize=(width, nrows * (0.86 * panel + 0.8) + 0.3),
        squeeze=False,
        layout="constrained",
    )
    by = {(r["scenario"], r["method"], int(r["seed"])): r for r in rows}
    flat = list(axes.flat)
    for ax in flat[len(scen) :]:
        ax.set_axis_off()
    for ax, sc in zip(flat, scen, strict=False):
        seed = representative_seed(rows, sc, methods)
        if seed is None:
            ax.set_axis_off()
            ax.set_title(f"Scenario {sc}: no complete seed")
            continue
        trajs = {m: load_npz(run_dir, sc, m, seed) for m in methods}
        first = next((t for t in trajs.values() if t is not None), None)
        _draw_scene(ax, _layout(run_json, sc, seed), first, params)
        for m in methods:
            t = trajs[m]
            if t is None:
                continue
            r = by.get((sc, m, seed), {})
            st = _style(methods, m)
            label = (
                f"{display(m)}: {as_float(r.get('collision_count')):.0f} coll., "
                f"{as_float(r.get('travel_time')):.1f} s, {as_float(r.get('path_length')):.1f} m"
            )
            ax.plot(t["x"], t["y"], color=st["color"], ls=st["ls"], lw=1.3, label=label)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=1, fontsize=6)
        ax.set_title(f"Scenario {sc}, seed {seed}")
    fig.suptitle("Trajectories of all methods for a representative seed")
    return _save(fig, fig_dir, "overlay")


# ---------------------------------------------------------------------- rationale
def rationale(
    run_dir: Path,
    rows: list[dict[str, Any]],
    stats: dict[str, Any],
    run_json: dict[str, Any] | None,
    fig_dir: Path,
    scenario: str = "C",
) -> list[Path]:
    """The map (one column wide) with the numbered refreshes, their rationales below it."""
    plt = _plt()
    params = _params(run_json)
    method = "saatt"
    cand = [r for r in rows if r["scenario"] == scenario and r["method"] == method]
    seed = representative_seed(rows, scenario, [method]) if cand else None
    if seed is None:
        fig, ax = plt.subplots(figsize=(COLUMN_IN, 1.0))
        ax.set_axis_off()
        ax.text(0.5, 0.5, f"no SAATT episode in scenario {scenario}", ha="center")
        return _save(fig, fig_dir, f"rationale_{scenario}")
    traj = load_npz(run_dir, scenario, method, seed)
    decisions = read_decisions(run_dir, scenario, method, seed)
    lines: list[str] = []
    marks: list[tuple[int, int, str]] = []  # (number, step, intents)
    wrap = 66
    if traj is not None:
        refresh = [d for d in decisions if d.get("llm_called")]
        dt = float(traj["t"][1] - traj["t"][0]) if len(traj["t"]) > 1 else 0.1
        for i, d in enumerate(refresh, 1):
            k = min(int(d.get("step", 0)), len(traj["x"]) - 1)
            intents, why = _chosen_text(d)
            intents = intents.replace("constant_velocity", "const. vel.")
            marks.append((i, k, intents))
            head = f"{i}. t = {k * dt:.1f} s" + (f"  [{intents}]" if intents else "")
            if d.get("llm") and isinstance(d["llm"], dict) and d["llm"].get("fallback"):
                head += " (fallback)"
            lines.extend(textwrap.wrap(head, wrap, subsequent_indent="     "))
            if why:
                lines.extend(
                    textwrap.wrap(why, wrap, initial_indent="   ", subsequent_indent="   ")[:2]
                )
        if not refresh:
            lines.append("no hypothesis refresh (llm_called) recorded in this episode")
    max_lines = 26  # the text stays under ~2.7 in: the figure fits a column's height
    if len(lines) > max_lines:
        lines = lines[: max_lines - 1] + [f"... ({len(lines) - max_lines + 1} more lines)"]
    src = (run_json or {}).get("model_id") or "?"
    text = "\n".join([f"Hypothesis refreshes (source: {src})"] + lines)
    line_in = 6.0 * 1.25 / 72  # 6 pt monospace lines
    text_h = (len(lines) + 1.5) * line_in
    map_h = COLUMN_IN * 0.88
    pad = 0.5  # x tick labels and axis label under the map (in)
    height = map_h + pad + text_h + 0.3
    fig = plt.figure(figsize=(COLUMN_IN, height))
    ax = fig.add_axes([0.14, (text_h + pad) / height, 0.84, map_h / height])
    tx = fig.add_axes([0.02, 0.0, 0.96, text_h / height])
    tx.set_axis_off()
    _draw_scene(ax, _layout(run_json, scenario, seed), traj, params)
    if traj is not None:
        ax.plot(traj["x"], traj["y"], color=_color(method), lw=1.5, label="SAATT")
        for i, k, intents in marks:
            x, y = traj["x"][k], traj["y"][k]
            ax.plot(x, y, "o", color="white", mec="k", mew=0.6, ms=7, zorder=6)
            ax.text(x, y, str(i), ha="center", va="center", fontsize=5, zorder=7)
            if traj["ped_xy"].ndim == 3 and traj["ped_xy"].shape[1]:
                for p in traj["ped_xy"][k]:
                    ax.plot(*p, "x", color="0.2", ms=3, mew=0.6)
                    ax.annotate(
                        str(i),
                        p,
                        textcoords="offset points",
                        xytext=(2, 3),
                        fontsize=4.5,
                        color="0.3",
                    )
            if intents:
                ax.annotate(
                    intents,
                    (x, y),
                    textcoords="offset points",
                    xytext=(7 if i % 2 else -7, 0),
                    ha="left" if i % 2 else "right",
                    va="center",
                    fontsize=5,
                    color="darkgreen",
                    bbox={
                        "boxstyle": "round,pad=0.15",
                        "fc": "white",
                        "ec": "0.7",
                        "lw": 0.4,
                        "alpha": 0.85,
                    },
                )
        ax.legend(loc="lower right", fontsize=6)
    ax.set_title(f"SAATT, scenario {scenario}, seed {seed}")
    tx.text(0, 1, text, va="top", ha="left", family="monospace", fontsize=6, transform=tx.transAxes)
    return _save(fig, fig_dir, f"rationale_{scenario}")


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

"""The paper's figures from a run directory (matplotlib, Agg), each as PNG and PDF.

* ``radar_<scenario>``: Fig. 2, per-metric means min-max scaled across methods; the
  complement (1 - scaled) for every metric but success and minimum pedestrian distance,
  so the outer ring is better. A metric equal for all methods sits at 0.5.
* ``overlay``: Fig. 3, all methods' trajectories for one representative seed per scenario
  (the seed whose travel time and path length lie closest to the per-method medians).
* ``rationale_<scenario>``: Fig. 4, SAATT's trajectory in scenario C with every LLM
  refresh (decisions with ``llm_called``) numbered, and the chosen intents and rationale.
* ``box_<metric>``: box plots per metric, one panel per scenario.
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

# Colours and short metric names come from the registry (one entry per method / metric).
COLORS = {m: registry.color(m) for m in registry.names("method", builtin_only=True)}
SHORT = {m.key: m.short for m in METRICS}


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, fig_dir: Path, stem: str) -> list[Path]:
    out = []
    for ext in ("png", "pdf"):
        path = fig_dir / f"{stem}.{ext}"
        tmp = fig_dir / f".{stem}.tmp.{ext}"
        fig.savefig(tmp, dpi=130 if ext == "png" else None, bbox_inches="tight")
        tmp.replace(path)
        out.append(path)
    _plt().close(fig)
    return out


def _color(m: str) -> str:
    return registry.color(m)


# ---------------------------------------------------------------------------- radar
def radar_values(
    summary: dict[str, dict[str, dict[str, Any]]], methods: list[str], metrics: list[str]
) -> dict[str, list[float]]:
    """Min-max scaled means per method (outer = better), in ``metrics`` order."""
    out: dict[str, list[float]] = {m: [] for m in methods}
    for key in metrics:
        means = np.array([as_float(summary[key][m]["mean"]) for m in methods], float)
        lo, hi = np.nanmin(means), np.nanmax(means)
        for m, v in zip(methods, means, strict=True):
            if not math.isfinite(v):
                s = 0.0
            elif hi - lo <= 1e-12 * max(1.0, abs(hi)):
                s = 0.5
            else:
                s = (v - lo) / (hi - lo)
                if not registry.metric(key).higher_is_better:
                    s = 1.0 - s
            out[m].append(float(s))
    return out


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
    fig = plt.figure(figsize=(5.2, 5.2))
    ax = fig.add_subplot(111, polar=True)
    if len(metrics) >= 3:
        vals = radar_values(summ, methods, metrics)
        angles = np.linspace(0, 2 * np.pi, len(metrics), endpoint=False).tolist()
        for m in methods:
            v = vals[m] + vals[m][:1]
            ax.plot(angles + angles[:1], v, color=_color(m), lw=2, label=display(m))
            ax.fill(angles + angles[:1], v, color=_color(m), alpha=0.08)
        ax.set_xticks(angles)
        ax.set_xticklabels([SHORT.get(k, k) for k in metrics], fontsize=8)
        ax.set_ylim(0, 1.05)
        ax.set_yticks([0.25, 0.5, 0.75, 1.0])
        ax.set_yticklabels([])
        ax.legend(loc="upper right", bbox_to_anchor=(1.25, 1.12), fontsize=8)
    else:
        ax.set_axis_off()
        ax.text(0.5, 0.5, "fewer than 3 defined metrics", ha="center", transform=ax.transAxes)
    ax.set_title(f"Scenario {scenario} (min-max scaled means, outer = better)", fontsize=10, pad=22)
    return _save(fig, fig_dir, f"radar_{scenario}")


# ------------------------------------------------------------------------ overlay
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
                (0, 0), layout.room_width_m, layout.room_height_m, fill=False, lw=1.5, color="k"
            )
        )
        ax.plot(*layout.start[:2], marker="o", color="k", ms=7, zorder=5)
        ax.annotate(
            "start", layout.start[:2], textcoords="offset points", xytext=(6, -10), fontsize=7
        )
        ax.add_patch(Circle(layout.goal, 0.5, fill=False, ls="--", color="k"))
        ax.plot(*layout.goal, marker="*", color="gold", mec="k", ms=13, zorder=5)
        ax.annotate("goal", layout.goal, textcoords="offset points", xytext=(6, 4), fontsize=7)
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
            ax.plot(path[:, 0], path[:, 1], color="0.45", lw=1, ls="--")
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
    fig, axes = plt.subplots(
        1, max(1, len(scen)), figsize=(5.0 * max(1, len(scen)), 6.6), squeeze=False
    )
    by = {(r["scenario"], r["method"], int(r["seed"])): r for r in rows}
    for ax, sc in zip(axes[0], scen, strict=False):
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
            label = (
                f"{display(m)}: coll {as_float(r.get('collision_count')):.0f}, "
                f"{as_float(r.get('travel_time')):.1f} s, {as_float(r.get('path_length')):.2f} m"
            )
            ax.plot(t["x"], t["y"], color=_color(m), lw=2, label=label)
        ax.legend(
            fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=1, frameon=False
        )
        ax.set_title(f"Scenario {sc}, seed {seed}", fontsize=10)
    fig.suptitle("Trajectories of all methods for a representative seed", fontsize=11)
    return _save(fig, fig_dir, "overlay")


# ---------------------------------------------------------------------- rationale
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


def rationale(
    run_dir: Path,
    rows: list[dict[str, Any]],
    stats: dict[str, Any],
    run_json: dict[str, Any] | None,
    fig_dir: Path,
    scenario: str = "C",
) -> list[Path]:
    plt = _plt()
    params = _params(run_json)
    method = registry.proposed_method() or "saatt"
    cand = [r for r in rows if r["scenario"] == scenario and r["method"] == method]
    seed = representative_seed(rows, scenario, [method]) if cand else None
    fig = plt.figure(figsize=(12, 5.6))
    ax = fig.add_axes([0.04, 0.1, 0.42, 0.8])
    tx = fig.add_axes([0.50, 0.05, 0.48, 0.9])
    tx.set_axis_off()
    if seed is None:
        ax.set_axis_off()
        ax.set_title(f"no SAATT episode in scenario {scenario}")
        return _save(fig, fig_dir, f"rationale_{scenario}")
    traj = load_npz(run_dir, scenario, method, seed)
    decisions = read_decisions(run_dir, scenario, method, seed)
    _draw_scene(ax, _layout(run_json, scenario, seed), traj, params)
    lines: list[str] = []
    if traj is not None:
        ax.plot(traj["x"], traj["y"], color=_color(method), lw=2.2, label="SAATT")
        refresh = [d for d in decisions if d.get("llm_called")]
        dt = float(traj["t"][1] - traj["t"][0]) if len(traj["t"]) > 1 else 0.1
        for i, d in enumerate(refresh, 1):
            k = min(int(d.get("step", 0)), len(traj["x"]) - 1)
            x, y = traj["x"][k], traj["y"][k]
            ax.plot(x, y, "o", color="white", mec="k", ms=11, zorder=6)
            ax.text(x, y, str(i), ha="center", va="center", fontsize=7, zorder=7)
            intents, why = _chosen_text(d)
            if traj["ped_xy"].ndim == 3 and traj["ped_xy"].shape[1]:
                for p in traj["ped_xy"][k]:
                    ax.plot(*p, "x", color="0.2", ms=5)
                    ax.annotate(
                        str(i),
                        p,
                        textcoords="offset points",
                        xytext=(2, 4),
                        fontsize=6,
                        color="0.3",
                    )
            if intents:
                short = intents.replace("constant_velocity", "const. vel.")
                ax.annotate(
                    short,
                    (x, y),
                    textcoords="offset points",
                    xytext=(10 if i % 2 else -10, 0),
                    ha="left" if i % 2 else "right",
                    va="center",
                    fontsize=6.5,
                    color="darkgreen",
                    bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "0.7", "alpha": 0.8},
                )
            head = f"{i}. t = {k * dt:.1f} s" + (f"  [{intents}]" if intents else "")
            if d.get("llm") and isinstance(d["llm"], dict) and d["llm"].get("fallback"):
                head += " (fallback)"
            lines.append(head)
            if why:
                lines.extend("     " + w for w in textwrap.wrap(why, 78)[:3])
        if not refresh:
            lines.append("no hypothesis refresh (llm_called) recorded in this episode")
        ax.legend(fontsize=8, loc="lower right")
    max_lines = 40
    if len(lines) > max_lines:
        lines = lines[: max_lines - 1] + [f"... ({len(lines) - max_lines + 1} more lines)"]
    src = (run_json or {}).get("model_id") or "?"
    head = [f"Hypothesis refreshes (llm_called), source: {src}", ""]
    tx.text(0, 1, "\n".join(head + lines), va="top", ha="left", family="monospace", fontsize=7.2)
    ax.set_title(f"SAATT, scenario {scenario}, seed {seed}", fontsize=10)
    return _save(fig, fig_dir, f"rationale_{scenario}")


# -------------------------------------------------------------------------- boxes
def boxes(rows: list[dict[str, Any]], stats: dict[str, Any], fig_dir: Path) -> list[Path]:
    plt = _plt()
    methods, scen = stats["methods"], stats["scenarios"]
    out: list[Path] = []
    ok = [r for r in rows if not str(r.get("failure_reason", "")).startswith(ERROR_PREFIX)]
    for metric in METRICS:
        fig, axes = plt.subplots(
            1, max(1, len(scen)), figsize=(3.6 * max(1, len(scen)), 3.6), squeeze=False
        )
        for ax, sc in zip(axes[0], scen, strict=False):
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
                    cell.get("reason") or "no data",
                    ha="center",
                    va="center",
                    transform=ax.transAxes,
                    fontsize=8,
                )
                ax.set_xticks([])
            else:
                bp = ax.boxplot(
                    [d if len(d) else [np.nan] for d in data], patch_artist=True, widths=0.6
                )
                for patch, m in zip(bp["boxes"], methods, strict=True):
                    patch.set_facecolor(_color(m))
                    patch.set_alpha(0.5)
                ax.set_xticks(range(1, len(methods) + 1), [display(m) for m in methods], fontsize=8)
            title = f"{sc}"
            if cell.get("ranking"):
                title += f": {cell['ranking']}"
            elif cell.get("class") == "gray":
                title += ": n.s."
            ax.set_title(title, fontsize=8)
        axes[0][0].set_ylabel(METRIC_BY_KEY[metric.key].label, fontsize=8)
        fig.suptitle(f"{METRIC_BY_KEY[metric.key].label} ({metric.direction})", fontsize=10)
        fig.tight_layout()
        out += _save(fig, fig_dir, f"box_{metric.key}")
    return out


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
    return out

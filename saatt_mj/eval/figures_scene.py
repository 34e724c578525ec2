"""Per-episode scene figures of a run directory: the trajectories drawn on the room.

Sized and saved as the other figures (:mod:`saatt_mj.eval.figures`).

* ``overlay`` (page): Fig. 3, all methods' trajectories for one representative seed per
  scenario (the seed whose travel time and path length lie closest to the medians).
* ``rationale_<scenario>`` (column): Fig. 4, SAATT's trajectory with every hypothesis
  refresh numbered, the chosen intents, and the rationales listed below the map.
"""

from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from saatt_mj.eval.figures_style import _color, _plt, _save, _style
from saatt_mj.eval.stats import display
from saatt_mj.eval.store import ERROR_PREFIX, as_float, episode_name
from saatt_mj.plotting import COLUMN_IN, PAGE_IN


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

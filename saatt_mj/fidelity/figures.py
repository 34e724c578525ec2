"""Fidelity figures (matplotlib Agg, PNG) in ``DIR/figures/``.

* ``traj_<scenario>.png``: the world's and each model's trajectory per method for the
  scenario's representative seed (the seed whose mean position error over the methods is
  closest to the scenario's median), pedestrians of the world run in grey;
* ``deviation_box.png``: distributions of position error, Fréchet distance and
  travel-time difference per scenario and method, one colour per model;
* ``tracking_<backend>.png``: commanded vs achieved v and omega over time, one row per
  method (representative episode), and the pooled cross-correlation by lag;
* ``tracking_summary.png``: per method tracking rmse and latency on every backend;
* ``calibration.png``: position error to the world before and after calibration.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from saatt_mj.eval.stats import display
from saatt_mj.eval.store import as_float
from saatt_mj.fidelity.deviation import load_trajectory
from saatt_mj.fidelity.tracking import commanded_series
from saatt_mj.plotting import pyplot, save_figure

MODEL_STYLE = {
    "2d": ("#1f77b4", "--"),
    "2d-calibrated": ("#2ca02c", ":"),
    "mujoco": ("#d62728", "-."),
}
WORLD_COLOR = "#222222"


def _plt():
    return pyplot()


def _save(fig: Any, path: Path) -> Path:
    return save_figure(fig, path.parent, path.stem, ("png",))[0]


def _style(model: str, i: int) -> tuple[str, str]:
    extra = ["#9467bd", "#8c564b", "#e377c2"]
    return MODEL_STYLE.get(model, (extra[i % len(extra)], "--"))


def representative_seeds(rows: list[dict[str, Any]]) -> dict[str, int]:
    """Per scenario, the seed whose mean (over methods) position error is nearest the median."""
    by: dict[str, dict[int, list[float]]] = {}
    for r in rows:
        by.setdefault(r["scenario"], {}).setdefault(int(r["seed"]), []).append(
            as_float(r["pos_err_mean_m"])
        )
    out = {}
    for sc, seeds in by.items():
        means = {s: float(np.nanmean(v)) for s, v in seeds.items() if np.any(np.isfinite(v))}
        if not means:
            continue
        med = float(np.median(list(means.values())))
        out[sc] = min(means, key=lambda s: (abs(means[s] - med), s))
    return out


def trajectory_figures(res: Any, fig_dir: Path) -> list[Path]:
    plt = _plt()
    comp0 = res.comparisons[0] if res.comparisons else None
    if comp0 is None or not comp0.rows:
        return []
    rep = representative_seeds(comp0.rows)
    methods = list(dict.fromkeys(r["method"] for r in comp0.rows))
    paths = []
    for sc, seed in rep.items():
        fig, axes = plt.subplots(1, len(methods), figsize=(3.6 * len(methods), 3.8), squeeze=False)
        for ax, m in zip(axes[0], methods, strict=True):
            tw = load_trajectory(res.world.path, sc, m, seed)
            if tw is None:
                ax.set_axis_off()
                continue
            ped = np.asarray(tw["ped_xy"], float)
            for j in range(ped.shape[1] if ped.ndim == 3 else 0):
                ax.plot(ped[:, j, 0], ped[:, j, 1], color="#bbbbbb", lw=0.8)
                ax.plot(ped[-1, j, 0], ped[-1, j, 1], "o", color="#bbbbbb", ms=3)
            ax.plot(tw["x"], tw["y"], color=WORLD_COLOR, lw=1.8, label=res.world.backend)
            for i, comp in enumerate(res.comparisons):
                tm = load_trajectory(res.models[comp.model].path, sc, m, seed)
                if tm is None:
                    continue
                c, ls = _style(comp.model, i)
                ax.plot(tm["x"], tm["y"], color=c, ls=ls, lw=1.5, label=comp.model)
            ax.plot(tw["x"][0], tw["y"][0], "s", color="k", ms=5)
            row = next(
                (
                    r
                    for r in comp0.rows
                    if r["scenario"] == sc and r["method"] == m and int(r["seed"]) == seed
                ),
                None,
            )
            sub = (
                f"\nerr {row['pos_err_mean_m']:.2f} m, Fréchet {row['frechet_m']:.2f} m"
                if row
                else ""
            )
            ax.set_title(f"{display(m)}{sub}", fontsize=9)
            ax.set_aspect("equal")
            ax.set_xlim(0, 10)
            ax.set_ylim(0, 10)
            ax.tick_params(labelsize=7)
        axes[0][0].legend(fontsize=7, loc="lower right")
        fig.suptitle(
            f"Scenario {sc}, seed {seed}: {res.world.backend} (solid) vs models", fontsize=10
        )
        paths.append(_save(fig, fig_dir / f"traj_{sc}.png"))
    return paths


def deviation_box(res: Any, fig_dir: Path) -> list[Path]:
    plt = _plt()
    if not res.comparisons or not any(c.rows for c in res.comparisons):
        return []
    keys = [
        ("pos_err_mean_m", "mean position error (m)"),
        ("frechet_m", "Fréchet distance (m)"),
        ("travel_time_diff_s", f"travel time {res.world.backend} - model (s)"),
    ]
    rows0 = res.comparisons[0].rows
    groups = list(dict.fromkeys((r["scenario"], r["method"]) for r in rows0))
    fig, axes = plt.subplots(
        len(keys),
        1,
        figsize=(max(6, 0.55 * len(groups) * len(res.comparisons) + 2), 2.6 * len(keys)),
        squeeze=False,
    )
    n = len(res.comparisons)
    width = 0.8 / n
    for ax, (key, label) in zip(axes[:, 0], keys, strict=True):
        for i, comp in enumerate(res.comparisons):
            data = []
            for g in groups:
                v = np.array(
                    [as_float(r[key]) for r in comp.rows if (r["scenario"], r["method"]) == g]
                )
                data.append(v[np.isfinite(v)] if len(v) else np.array([]))
            pos = np.arange(len(groups)) + (i - (n - 1) / 2) * width
            c, _ = _style(comp.model, i)
            keep = [k for k, d in enumerate(data) if len(d)]
            if keep:
                bp = ax.boxplot(
                    [data[k] for k in keep],
                    positions=pos[keep],
                    widths=width * 0.9,
                    patch_artist=True,
                    showfliers=True,
                    flierprops={"markersize": 2},
                )
                for b in bp["boxes"]:
                    b.set_facecolor(c)
                    b.set_alpha(0.55)
            ax.plot([], [], color=c, lw=6, alpha=0.55, label=f"vs {comp.model}")
        if key == "travel_time_diff_s":
            ax.axhline(0, color="k", lw=0.6)
            ax.set_yscale("symlog", linthresh=1.0)  # stuck episodes run to the step limit
        ax.set_xticks(np.arange(len(groups)))
        ax.set_xticklabels([f"{sc}\n{display(m)}" for sc, m in groups], fontsize=7)
        ax.set_ylabel(label, fontsize=8)
        ax.tick_params(axis="y", labelsize=7)
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"Per-episode deviation of the models from {res.world.backend}", fontsize=10)
    return [_save(fig, fig_dir / "deviation_box.png")]


def _rep_episode(rows: list[dict[str, Any]], method: str) -> dict[str, Any] | None:
    """The method's episode with the median v tracking rmse (prefer ones with pedestrians)."""
    cand = [
        r for r in rows if r["method"] == method and math.isfinite(as_float(r["track_rmse_v_mps"]))
    ]
    if not cand:
        return None
    cand.sort(key=lambda r: (as_float(r["track_rmse_v_mps"]), r["scenario"], r["seed"]))
    return cand[len(cand) // 2]


def tracking_figure(res: Any, backend: str, run_path: Path, fig_dir: Path) -> list[Path]:
    plt = _plt()
    rows = res.tracking.get(backend, [])
    methods = list(dict.fromkeys(r["method"] for r in rows))
    if not methods:
        return []
    fig, axes = plt.subplots(
        len(methods), 3, figsize=(13, 2.4 * len(methods)), squeeze=False, layout="constrained"
    )
    for row_ax, m in zip(axes, methods, strict=True):
        ep = _rep_episode(rows, m)
        if ep is None:
            for ax in row_ax:
                ax.set_axis_off()
            continue
        tr = load_trajectory(run_path, ep["scenario"], m, ep["seed"])
        s = commanded_series(tr, res.dt_s, res.v_max_mps, res.omega_max_radps)
        t = np.asarray(tr["t"], float)
        # command k takes effect at t[k+1]
        tc = t + res.dt_s
        row_ax[0].plot(tc, s["u_v"], color="#1f77b4", lw=1.2, label="commanded")
        row_ax[0].plot(t, s["x_v"], color="#d62728", lw=1.2, label="achieved")
        row_ax[0].set_ylabel(f"{display(m)}\nv (m/s)", fontsize=8)
        row_ax[0].set_title(
            f"{ep['scenario']} seed {ep['seed']}: rmse {ep['track_rmse_v_mps']:.3f} m/s", fontsize=8
        )
        row_ax[1].plot(tc, s["u_w"], color="#1f77b4", lw=1.2, label="commanded")
        row_ax[1].plot(t, s["x_w"], color="#d62728", lw=1.2, label="achieved")
        row_ax[1].set_ylabel("omega (rad/s)", fontsize=8)
        row_ax[1].set_title(f"rmse {ep['track_rmse_omega_radps']:.3f} rad/s", fontsize=8)
        xc = res.xcorr.get(backend, {}).get(m, {})
        for w, c in (("v", "#1f77b4"), ("omega", "#ff7f0e")):
            vals = np.asarray(xc.get(w, []), float)
            if len(vals):
                row_ax[2].plot(
                    np.arange(len(vals)) * res.dt_s,
                    vals,
                    "o-",
                    color=c,
                    ms=3,
                    label=f"d{w} (all episodes)",
                )
        row_ax[2].set_ylabel("cross-corr.", fontsize=8)
        row_ax[2].set_ylim(-0.2, 1.05)
        for ax in row_ax:
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    axes[0][2].legend(fontsize=7)
    axes[-1][0].set_xlabel("t (s)", fontsize=8)
    axes[-1][1].set_xlabel("t (s)", fontsize=8)
    axes[-1][2].set_xlabel("lag (s): achieved after commanded", fontsize=8)
    fig.suptitle(f"Command tracking on {backend}", fontsize=10)
    return [_save(fig, fig_dir / f"tracking_{backend}.png")]


def tracking_summary(res: Any, fig_dir: Path) -> list[Path]:
    plt = _plt()
    backends = list(res.tracking)
    methods = list(dict.fromkeys(r["method"] for b in backends for r in res.tracking[b]))
    if not methods:
        return []
    keys = [
        ("track_rmse_v_mps", "v rmse (m/s)"),
        ("track_rmse_omega_radps", "omega rmse (rad/s)"),
        ("track_latency_omega_steps", "omega latency (steps)"),
    ]
    fig, axes = plt.subplots(1, len(keys), figsize=(4.2 * len(keys), 3.0), squeeze=False)
    width = 0.8 / max(1, len(backends))
    for ax, (key, label) in zip(axes[0], keys, strict=True):
        for i, b in enumerate(backends):
            med = []
            for m in methods:
                v = np.array([as_float(r[key]) for r in res.tracking[b] if r["method"] == m])
                v = v[np.isfinite(v)]
                med.append(float(np.median(v)) if len(v) else 0.0)
            c = WORLD_COLOR if b == res.world.backend else _style(b, i)[0]
            ax.bar(
                np.arange(len(methods)) + (i - (len(backends) - 1) / 2) * width,
                med,
                width * 0.9,
                color=c,
                alpha=0.7,
                label=b,
            )
        ax.set_xticks(np.arange(len(methods)))
        ax.set_xticklabels([display(m) for m in methods], fontsize=8)
        ax.set_title(f"median {label}", fontsize=9)
        ax.tick_params(labelsize=7)
    axes[0][0].legend(fontsize=7)
    return [_save(fig, fig_dir / "tracking_summary.png")]


def calibration_figure(res: Any, fig_dir: Path) -> list[Path]:
    plt = _plt()
    comps = {c.model: c for c in res.comparisons}
    if "2d" not in comps or "2d-calibrated" not in comps:
        return []
    scen = list(dict.fromkeys(r["scenario"] for r in comps["2d"].rows))
    fig, ax = plt.subplots(figsize=(max(5, 1.8 * len(scen) + 1), 3.2))
    for i, name in enumerate(("2d", "2d-calibrated")):
        data = []
        for sc in scen:
            v = np.array(
                [as_float(r["pos_err_mean_m"]) for r in comps[name].rows if r["scenario"] == sc]
            )
            data.append(v[np.isfinite(v)])
        pos = np.arange(len(scen)) + (i - 0.5) * 0.38
        bp = ax.boxplot(
            data, positions=pos, widths=0.34, patch_artist=True, flierprops={"markersize": 2}
        )
        for b in bp["boxes"]:
            b.set_facecolor(_style(name, i)[0])
            b.set_alpha(0.6)
        ax.plot([], [], color=_style(name, i)[0], lw=6, alpha=0.6, label=name)
    ax.set_xticks(np.arange(len(scen)))
    ax.set_xticklabels(scen)
    ax.set_ylabel(f"mean position error to {res.world.backend} (m)", fontsize=8)
    ax.legend(fontsize=8)
    ax.set_title("Before and after calibration", fontsize=10)
    return [_save(fig, fig_dir / "calibration.png")]


def write_figures(res: Any, fig_dir: Path) -> list[Path]:
    fig_dir.mkdir(parents=True, exist_ok=True)
    paths = trajectory_figures(res, fig_dir)
    paths += deviation_box(res, fig_dir)
    paths += tracking_figure(res, res.world.backend, res.world.path, fig_dir)
    paths += tracking_summary(res, fig_dir)
    paths += calibration_figure(res, fig_dir)
    return paths

"""Draw a scenario's sampled layouts before running it (one panel per seed).

Each panel shows the room, the wheelchair's start (its 0.4 m footprint and heading), the
goal with its tolerance circle, every pedestrian at t = 0 (body radius, facing), the path
it walks (dashed, arrow at the end of the first leg; walkers shuttle between two points),
its true behaviour (cv / yield / rush), and each true social group's bubble (Eq. 9).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from saatt_mj.plotting import PAGE_IN, PNG_DPI, pyplot
from saatt_mj.types import Layout

BEHAVIOUR_COLOR = {"constant_velocity": "#ff7f0e", "yield": "#2ca02c", "rush": "#d62728"}
BEHAVIOUR_SHORT = {"constant_velocity": "cv", "yield": "yield", "rush": "rush"}


def draw_layout(ax: Any, layout: Layout, params: Any = None) -> None:
    """One layout on ``ax`` (metres, equal aspect)."""
    from matplotlib.patches import Circle, FancyArrow, Rectangle

    from saatt_mj.metrics import bubble_of_group
    from saatt_mj.params import Params

    params = params or Params()
    env, planner = params.env, params.planner
    w, h = layout.room_width_m, layout.room_height_m
    ax.add_patch(Rectangle((0, 0), w, h, fill=False, lw=1.0, color="k"))
    sx, sy, sth = layout.start
    ax.add_patch(Circle((sx, sy), env.r_wc_m, color="#1f77b4", alpha=0.35, lw=0))
    ax.add_patch(
        FancyArrow(
            sx, sy, 0.7 * math.cos(sth), 0.7 * math.sin(sth), width=0.06, color="#1f77b4", lw=0
        )
    )
    ax.add_patch(Circle(layout.goal, env.goal_tolerance_m, fill=False, ls="--", color="k", lw=0.7))
    ax.plot(*layout.goal, marker="*", color="gold", mec="k", mew=0.5, ms=8, zorder=5)
    by_id = {p.id: p for p in layout.pedestrians}
    for g in layout.groups:
        pos = np.array([by_id[i].state_at(0.0)[0] for i in g if i in by_id])
        if len(pos) >= 2:
            c, r = bubble_of_group(pos, env.r_ped_m, planner.m_personal_m, planner.m_group_m)
            ax.add_patch(Circle(c, r, color="purple", alpha=0.12, lw=0))
            ax.add_patch(Circle(c, r, fill=False, color="purple", ls=":", lw=0.8))
    for p in layout.pedestrians:
        colour = BEHAVIOUR_COLOR.get(p.behaviour, "0.4")
        pos0 = np.asarray(p.state_at(0.0)[0], float)
        wps = np.asarray(p.waypoints, float)
        moving = p.speed_mps > 0 and len(wps) > 1
        if moving:
            # walkers shuttle between two points: draw each distinct leg once
            legs = wps if len(wps) <= 3 else wps[:2]  # a shuttle: its first leg
            ax.plot(legs[:, 0], legs[:, 1], ls="--", lw=0.7, color=colour)
            d = wps[1] - wps[0]
            if np.linalg.norm(d) > 1e-6:
                tip = wps[0] + 0.6 * d
                ax.annotate(
                    "",
                    tip + 0.05 * d / np.linalg.norm(d),
                    tip - 0.3 * d / np.linalg.norm(d),
                    arrowprops={"arrowstyle": "->", "color": colour, "lw": 0.8},
                )
        ax.add_patch(Circle(pos0, p.radius_m, color=colour, alpha=0.55, lw=0))
        if p.facing_rad is not None:
            f = p.facing_rad
            ax.plot(
                [pos0[0], pos0[0] + 0.5 * math.cos(f)],
                [pos0[1], pos0[1] + 0.5 * math.sin(f)],
                color="k",
                lw=0.8,
            )
        label = f"{p.id}" + (f" {BEHAVIOUR_SHORT.get(p.behaviour, p.behaviour)}" if moving else "")
        ax.annotate(label, pos0, textcoords="offset points", xytext=(4, 4), fontsize=5.5)
    ax.set_xlim(-0.2, w + 0.2)
    ax.set_ylim(-0.2, h + 0.2)
    ax.set_aspect("equal")
    ax.tick_params(labelsize=6)


def preview(spec: Any, seeds: list[int], out: Path, ncols: int | None = None) -> Path:
    """Draw ``spec``'s layouts for ``seeds`` into ``out`` (PNG, or PDF by the suffix)."""
    plt = pyplot()
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    n = max(1, len(seeds))
    ncols = ncols or min(n, 3)
    nrows = math.ceil(n / ncols)
    panel = PAGE_IN / ncols
    fig, axes = plt.subplots(
        nrows,
        ncols,
        figsize=(PAGE_IN, nrows * panel * spec.height_m / spec.width_m + 0.8),
        squeeze=False,
        layout="constrained",
    )
    for ax in list(axes.flat)[len(seeds) :]:
        ax.set_axis_off()
    for ax, seed in zip(axes.flat, seeds, strict=False):
        layout = spec.sample(int(seed))
        draw_layout(ax, layout)
        ax.set_title(f"seed {seed}: {len(layout.pedestrians)} pedestrian(s)", fontsize=7)
    handles = [
        Patch(color="#1f77b4", alpha=0.35, label="start (chair footprint, heading)"),
        Line2D([], [], marker="*", color="gold", mec="k", ls="", label="goal (tolerance)"),
        *(
            Patch(color=c, alpha=0.55, label=f"pedestrian: {BEHAVIOUR_SHORT[b]}")
            for b, c in BEHAVIOUR_COLOR.items()
        ),
        Patch(color="purple", alpha=0.2, label="group bubble (Eq. 9)"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=6)
    title = f"Scenario {spec.name}"
    if spec.description:
        title += f": {spec.description}"
    import textwrap

    fig.suptitle(textwrap.fill(title, 110), fontsize=7.5)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.stem}.tmp{out.suffix}")
    fig.savefig(tmp, dpi=PNG_DPI if out.suffix.lower() == ".png" else None, bbox_inches="tight")
    tmp.replace(out)
    plt.close(fig)
    return out

"""Per-episode deviation between two worlds' runs of the same (scenario, method, seed).

* time-aligned position error: |p_world(t_k) - p_model(t_k)| per control step, the shorter
  trajectory padded with its last pose (the chair waits at its end point);
* a timing-free path-shape distance: the discrete Fréchet distance between the two paths
  resampled at equal arc-length spacing (so a chair that is only slower has distance ~0);
* travel-time difference and the difference (world minus model: e.g. MuJoCo minus 2D) of
  every Table I metric;
* flips of success and of collision-free (collision_count == 0): "lost" where the model
  world has it and the world under test does not, "gained" the other way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from saatt_mj.eval.stats import METRICS
from saatt_mj.eval.store import ERROR_PREFIX, as_float, episode_name

METRIC_KEYS: tuple[str, ...] = tuple(m.key for m in METRICS)
RESAMPLE_SPACING_M = 0.05
RESAMPLE_MAX_POINTS = 600


def load_trajectory(
    run_dir: Path, scenario: str, method: str, seed: int
) -> dict[str, np.ndarray] | None:
    """The arrays of one episode's ``trajectories/<name>.npz`` (None if missing)."""
    path = Path(run_dir) / "trajectories" / f"{episode_name(scenario, method, seed)}.npz"
    if not path.is_file():
        return None
    with np.load(path) as z:
        return {k: np.asarray(z[k]) for k in z.files}


def _xy(traj: dict[str, np.ndarray]) -> np.ndarray:
    return np.column_stack([np.asarray(traj["x"], float), np.asarray(traj["y"], float)])


def aligned_position_error(xy_a: np.ndarray, xy_b: np.ndarray) -> np.ndarray:
    """Per-step distance (m) between two (T, 2) paths on one clock, the shorter padded."""
    n = max(len(xy_a), len(xy_b))
    if n == 0:
        return np.zeros(0)

    def pad(p: np.ndarray) -> np.ndarray:
        if len(p) == n:
            return p
        return np.vstack([p, np.repeat(p[-1:], n - len(p), axis=0)])

    return np.linalg.norm(pad(xy_a) - pad(xy_b), axis=1)


def resample_by_arclength(
    xy: np.ndarray, spacing_m: float = RESAMPLE_SPACING_M, max_points: int = RESAMPLE_MAX_POINTS
) -> np.ndarray:
    """Points at equal arc-length spacing along a polyline (ends kept, stops removed)."""
    xy = np.asarray(xy, float)
    if len(xy) <= 1:
        return xy.copy()
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = float(s[-1])
    if total <= 1e-12:
        return xy[:1].copy()
    n = int(min(max(2, math.ceil(total / spacing_m) + 1), max_points))
    keep = np.concatenate([[True], seg > 1e-12])  # strictly increasing s for interp
    sq, xq = s[keep], xy[keep]
    targets = np.linspace(0.0, total, n)
    return np.column_stack([np.interp(targets, sq, xq[:, 0]), np.interp(targets, sq, xq[:, 1])])


def discrete_frechet(p: np.ndarray, q: np.ndarray) -> float:
    """Discrete Fréchet distance (m) between (n, 2) and (m, 2) point sequences.

    Dynamic programme over anti-diagonals (each diagonal is one numpy operation):
    ``c[i, j] = max(d[i, j], min(c[i-1, j], c[i-1, j-1], c[i, j-1]))``.
    """
    p = np.asarray(p, float)
    q = np.asarray(q, float)
    n, m = len(p), len(q)
    if n == 0 or m == 0:
        return math.nan
    d = np.sqrt(((p[:, None, :] - q[None, :, :]) ** 2).sum(axis=2))
    c = np.full((n, m), np.inf)
    c[0, 0] = d[0, 0]
    for s in range(1, n + m - 1):
        i = np.arange(max(0, s - m + 1), min(n - 1, s) + 1)
        j = s - i
        best = np.full(len(i), np.inf)
        up = i > 0
        best[up] = np.minimum(best[up], c[i[up] - 1, j[up]])
        left = j > 0
        best[left] = np.minimum(best[left], c[i[left], j[left] - 1])
        diag = up & left
        best[diag] = np.minimum(best[diag], c[i[diag] - 1, j[diag] - 1])
        c[i, j] = np.maximum(d[i, j], best)
    return float(c[-1, -1])


def path_shape_distance(xy_a: np.ndarray, xy_b: np.ndarray) -> float:
    """Fréchet distance of the two paths resampled by arc length (timing-free)."""
    return discrete_frechet(resample_by_arclength(xy_a), resample_by_arclength(xy_b))


@dataclass(frozen=True)
class Pair:
    """One episode of the world under test (e.g. MuJoCo) and its twin in a model world (2D)."""

    scenario: str
    method: str
    seed: int
    world_row: dict[str, Any]
    model_row: dict[str, Any]


def _key(r: dict[str, Any]) -> tuple[str, str, int]:
    return (str(r["scenario"]), str(r["method"]), int(r["seed"]))


def pair_rows(world_rows: list[dict[str, Any]], model_rows: list[dict[str, Any]]) -> list[Pair]:
    """Episodes present in both runs, neither errored, in the world run's order."""
    ok = lambda r: not str(r.get("failure_reason", "")).startswith(ERROR_PREFIX)  # noqa: E731
    model = {_key(r): r for r in model_rows if ok(r)}
    out = []
    for r in world_rows:
        k = _key(r)
        if ok(r) and k in model:
            out.append(Pair(k[0], k[1], k[2], r, model[k]))
    return out


def _flip(a: bool, b: bool) -> str:
    if a == b:
        return ""
    return "lost" if a and not b else "gained"


def episode_deviation(
    pair: Pair, world_traj: dict[str, np.ndarray], model_traj: dict[str, np.ndarray]
) -> dict[str, Any]:
    """The deviation row of one paired episode (differences are world minus model)."""
    xa, xb = _xy(world_traj), _xy(model_traj)
    err = aligned_position_error(xa, xb)
    out: dict[str, Any] = {
        "scenario": pair.scenario,
        "method": pair.method,
        "seed": pair.seed,
        "pos_err_mean_m": float(err.mean()) if len(err) else math.nan,
        "pos_err_max_m": float(err.max()) if len(err) else math.nan,
        "pos_err_final_m": float(np.linalg.norm(xa[-1] - xb[-1]))
        if len(xa) and len(xb)
        else math.nan,
        "frechet_m": path_shape_distance(xa, xb),
        "travel_time_world_s": as_float(pair.world_row.get("travel_time")),
        "travel_time_model_s": as_float(pair.model_row.get("travel_time")),
    }
    out["travel_time_diff_s"] = out["travel_time_world_s"] - out["travel_time_model_s"]
    for key in METRIC_KEYS:
        a, b = as_float(pair.world_row.get(key)), as_float(pair.model_row.get(key))
        out[f"d_{key}"] = a - b if (math.isfinite(a) and math.isfinite(b)) else math.nan
    sa, sb = (
        as_float(pair.world_row.get("success")) > 0.5,
        as_float(pair.model_row.get("success")) > 0.5,
    )
    ca = as_float(pair.world_row.get("collision_count")) == 0
    cb = as_float(pair.model_row.get("collision_count")) == 0
    out["success_world"], out["success_model"] = int(sa), int(sb)
    # "lost": the model world succeeds (or is collision-free) but the world under test does not.
    out["success_flip"] = _flip(sb, sa)
    has_peds = math.isfinite(as_float(pair.world_row.get("min_ped_distance")))
    out["collision_free_flip"] = _flip(cb, ca) if has_peds else ""
    return out


def deviations(world_dir: Path, model_dir: Path, pairs: list[Pair]) -> list[dict[str, Any]]:
    """Deviation rows for every pair whose two trajectories exist."""
    rows = []
    for p in pairs:
        ta = load_trajectory(world_dir, p.scenario, p.method, p.seed)
        tb = load_trajectory(model_dir, p.scenario, p.method, p.seed)
        if ta is None or tb is None or len(ta["x"]) == 0 or len(tb["x"]) == 0:
            continue
        rows.append(episode_deviation(p, ta, tb))
    return rows

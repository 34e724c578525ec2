"""Command tracking: what the navigation asked for against what the chair did.

Indexing of a trajectory npz (one entry per control step): the command ``cmd_a[k],
cmd_omega[k]`` is issued at step k and moves the chair from state k to state k+1; the
last entry is NaN. The commanded speed integrates the acceleration like the kinematic
model and the MuJoCo adapter do: ``v_cmd[k+1] = clip(v_cmd[k] + cmd_a[k] dt, 0, v_max)``,
``v_cmd[0] = v[0]``; the commanded yaw rate is ``clip(cmd_omega[k], +-omega_max)``.

Series are returned "per command": ``u[k]`` is the target set by command k and ``x[k]``
the measured state before it, so the ideal 2D world has ``x[k+1] == u[k]`` and
:func:`saatt_mj.world2d.response.fit_time_constant` applies directly.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from saatt_mj.metrics.core import rmse

MAX_LAG_STEPS = 10


def commanded_series(
    traj: dict[str, np.ndarray], dt_s: float, v_max_mps: float, omega_max_radps: float
) -> dict[str, np.ndarray]:
    """Per-command targets and measured states: u_v, x_v, u_w, x_w (length T, NaN-padded)."""
    v = np.asarray(traj["v"], float)
    w = np.asarray(traj["omega"], float)
    n = len(v)
    a = np.asarray(traj.get("cmd_a", np.full(n, np.nan)), float)
    cw = np.asarray(traj.get("cmd_omega", np.full(n, np.nan)), float)
    u_v = np.full(n, np.nan)
    vc = float(v[0]) if n else 0.0
    for k in range(n):
        if not math.isfinite(a[k]):
            continue
        vc = min(max(vc + a[k] * dt_s, 0.0), v_max_mps)
        u_v[k] = vc
    u_w = np.clip(cw, -omega_max_radps, omega_max_radps)
    return {"u_v": u_v, "x_v": v, "u_w": u_w, "x_w": w}


def _achieved_next(x: np.ndarray) -> np.ndarray:
    """x[k+1] aligned with command k (NaN at the end)."""
    out = np.full(len(x), np.nan)
    out[:-1] = x[1:]
    return out


def xcorr_by_lag(u: np.ndarray, x: np.ndarray, max_lag: int = MAX_LAG_STEPS) -> np.ndarray:
    """Normalised cross-correlation of the increments of ``u`` (command k) and of the
    achieved ``x[k+1]`` at lags 0..max_lag steps (achieved later than commanded)."""
    du = np.diff(np.asarray(u, float))
    dx = np.diff(_achieved_next(np.asarray(x, float)))
    out = np.full(max_lag + 1, np.nan)
    for lag in range(max_lag + 1):
        a = du[: len(du) - lag] if lag else du
        b = dx[lag:]
        ok = np.isfinite(a) & np.isfinite(b)
        if ok.sum() < 5:
            continue
        a0, b0 = a[ok] - a[ok].mean(), b[ok] - b[ok].mean()
        den = math.sqrt(float(np.dot(a0, a0)) * float(np.dot(b0, b0)))
        if den > 1e-12:
            out[lag] = float(np.dot(a0, b0) / den)
    return out


def latency_steps(u: np.ndarray, x: np.ndarray, max_lag: int = MAX_LAG_STEPS) -> float:
    """Lag (control steps) of the cross-correlation peak; NaN when nothing correlates."""
    c = xcorr_by_lag(u, x, max_lag)
    if not np.any(np.isfinite(c)) or np.nanmax(c) <= 0.05:
        return math.nan
    return float(np.nanargmax(c))


def episode_tracking(
    traj: dict[str, np.ndarray], dt_s: float, v_max_mps: float, omega_max_radps: float
) -> dict[str, Any]:
    """Tracking figures of one episode (rmse, bias, latency, shares of shortfall)."""
    s = commanded_series(traj, dt_s, v_max_mps, omega_max_radps)
    xv_next, xw_next = _achieved_next(s["x_v"]), _achieved_next(s["x_w"])
    ev = xv_next - s["u_v"]
    ew = xw_next - s["u_w"]
    okv, okw = np.isfinite(ev), np.isfinite(ew)
    cruise = okv & (s["u_v"] > 0.5 * v_max_mps)
    ratio = xv_next[cruise] / s["u_v"][cruise]
    turning = okw & (np.abs(s["u_w"]) > 0.2 * omega_max_radps)
    wratio = xw_next[turning] / s["u_w"][turning]
    a_cmd = np.asarray(traj.get("cmd_a", np.full(len(s["x_v"]), np.nan)), float)
    a_ach = np.full(len(a_cmd), np.nan)
    a_ach[:-1] = np.diff(s["x_v"]) / dt_s
    oka = np.isfinite(a_cmd) & np.isfinite(a_ach)
    return {
        "track_rmse_v_mps": rmse(xv_next, s["u_v"]),
        "track_rmse_omega_radps": rmse(xw_next, s["u_w"]),
        "track_bias_v_mps": float(np.mean(ev[okv])) if okv.any() else math.nan,
        "track_latency_v_steps": latency_steps(s["u_v"], s["x_v"]),
        "track_latency_omega_steps": latency_steps(s["u_w"], s["x_w"]),
        "cruise_speed_ratio": float(np.median(ratio)) if len(ratio) else math.nan,
        "turn_rate_ratio": float(np.median(wratio)) if len(wratio) else math.nan,
        "share_v_short": float(np.mean(ev[okv] < -0.1)) if okv.any() else math.nan,
        "share_omega_off": float(np.mean(np.abs(ew[okw]) > 0.1)) if okw.any() else math.nan,
        "share_accel_short": (
            float(
                np.mean(np.abs(a_ach[oka]) < 0.5 * np.abs(a_cmd[oka]) - 1e-9)
                if np.any(np.abs(a_cmd[oka]) > 1e-6)
                else 0.0
            )
            if oka.any()
            else math.nan
        ),
    }


def pooled_xcorr(
    trajs: list[dict[str, np.ndarray]],
    dt_s: float,
    v_max_mps: float,
    omega_max_radps: float,
    which: str,
    max_lag: int = MAX_LAG_STEPS,
) -> np.ndarray:
    """Cross-correlation by lag of many episodes (``which`` = "v" or "omega"), pooled."""
    us, xs = [], []
    gap = np.full(max_lag + 2, np.nan)
    for tr in trajs:
        s = commanded_series(tr, dt_s, v_max_mps, omega_max_radps)
        u, x = (s["u_v"], s["x_v"]) if which == "v" else (s["u_w"], s["x_w"])
        us += [u, gap]
        xs += [x, gap]
    if not us:
        return np.full(max_lag + 1, np.nan)
    return xcorr_by_lag(np.concatenate(us), np.concatenate(xs), max_lag)

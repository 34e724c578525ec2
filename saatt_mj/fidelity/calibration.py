"""Fit the 2D world's first-order drive response to a measured world's trajectories.

For each candidate dead time d (control steps) both lags are fitted with the lead's
:func:`saatt_mj.world2d.response.fit_time_constant` on the commanded targets delayed by
d (``max_delay=0``), and the d with the smallest summed *relative* residual (rmse over
the spread of the measured increments) wins, since the 2D world has one dead time for
both channels. Episodes are concatenated with NaN gaps so no step mixes two episodes.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from saatt_mj.fidelity.tracking import commanded_series
from saatt_mj.world2d.response import FirstOrderResponse, fit_time_constant

MAX_DELAY_STEPS = 5


def _stack(
    trajs: list[dict[str, np.ndarray]],
    dt_s: float,
    v_max_mps: float,
    omega_max_radps: float,
    max_delay: int,
) -> dict[str, np.ndarray]:
    gap = np.full(max_delay + 2, np.nan)
    parts: dict[str, list[np.ndarray]] = {"u_v": [], "x_v": [], "u_w": [], "x_w": []}
    for tr in trajs:
        s = commanded_series(tr, dt_s, v_max_mps, omega_max_radps)
        for k in parts:
            parts[k] += [s[k], gap]
    return {k: np.concatenate(v) if v else np.zeros(0) for k, v in parts.items()}


def _delayed(u: np.ndarray, d: int) -> np.ndarray:
    if d == 0:
        return u
    return np.concatenate([np.full(d, np.nan), u[:-d]])


def _spread(x: np.ndarray) -> float:
    dx = np.diff(x)
    dx = dx[np.isfinite(dx)]
    return float(np.std(dx)) if len(dx) > 2 else 0.0


def fit_series(
    u_v: np.ndarray,
    x_v: np.ndarray,
    u_w: np.ndarray,
    x_w: np.ndarray,
    dt_s: float,
    max_delay: int = MAX_DELAY_STEPS,
) -> dict[str, Any]:
    """Joint fit of tau_v, tau_omega and one dead time from per-command series."""
    sv, sw = _spread(x_v), _spread(x_w)
    trials = []
    for d in range(max_delay + 1):
        tv, _, rv = fit_time_constant(_delayed(u_v, d), x_v, dt_s, max_delay=0)
        tw, _, rw = fit_time_constant(_delayed(u_w, d), x_w, dt_s, max_delay=0)
        score = 0.0
        used = 0
        for r, s in ((rv, sv), (rw, sw)):
            if math.isfinite(r) and s > 0:
                score += r / s
                used += 1
        trials.append(
            {
                "delay_steps": d,
                "tau_v_s": tv,
                "tau_omega_s": tw,
                "rmse_v": rv,
                "rmse_omega": rw,
                "score": score if used else math.inf,
            }
        )
    best = min(trials, key=lambda t: (t["score"], t["delay_steps"]))
    return {**best, "trials": trials}


def fit_response(
    trajs: list[dict[str, np.ndarray]],
    dt_s: float,
    v_max_mps: float,
    omega_max_radps: float,
    source: str = "fidelity fit",
    max_delay: int = MAX_DELAY_STEPS,
) -> tuple[FirstOrderResponse, dict[str, Any]]:
    """The FirstOrderResponse that best maps commanded to measured v and omega."""
    s = _stack(trajs, dt_s, v_max_mps, omega_max_radps, max_delay)
    fit = fit_series(s["u_v"], s["x_v"], s["u_w"], s["x_w"], dt_s, max_delay)
    fit["n_episodes"] = len(trajs)
    fit["n_steps"] = int(np.isfinite(s["u_v"]).sum())
    resp = FirstOrderResponse(
        tau_v_s=round(float(fit["tau_v_s"]), 4),
        tau_omega_s=round(float(fit["tau_omega_s"]), 4),
        delay_steps=int(fit["delay_steps"]),
        source=source,
    )
    return resp, fit


def simulate_response(
    u: np.ndarray, tau_s: float, delay_steps: int, dt_s: float, x0: float = 0.0
) -> np.ndarray:
    """The measured series a first-order lag with dead time gives for targets ``u``
    (the World2D convention: x[k+1] = x[k] + g (u[k - d] - x[k]), zero target before)."""
    g = 1.0 if tau_s <= 0 else 1.0 - math.exp(-dt_s / tau_s)
    u = np.asarray(u, float)
    x = np.zeros(len(u))
    if len(u):
        x[0] = x0
    for k in range(len(u) - 1):
        target = u[k - delay_steps] if k - delay_steps >= 0 else 0.0
        x[k + 1] = x[k] + g * (target - x[k])
    return x


def same_response(a: FirstOrderResponse, b: FirstOrderResponse) -> bool:
    return (
        math.isclose(a.tau_v_s, b.tau_v_s, abs_tol=1e-9)
        and math.isclose(a.tau_omega_s, b.tau_omega_s, abs_tol=1e-9)
        and a.delay_steps == b.delay_steps
    )


def load_or_none(path: Path) -> FirstOrderResponse | None:
    try:
        return FirstOrderResponse.load(path)
    except Exception:
        return None

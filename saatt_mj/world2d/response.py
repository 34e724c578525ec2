"""A first-order drive response for a calibrated 2D world, and its fit from measurements.

The ideal 2D world applies (a, omega) instantly. A real chair lags: its speed follows the
commanded speed v_cmd (integrated from a) with time constant ``tau_v_s`` and its yaw
rate follows the commanded omega with ``tau_omega_s``, after ``delay_steps`` control steps.
Exact discretisation: x[k+1] = x[k] + (1 - exp(-dt / tau)) (u[k - delay] - x[k]).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from saatt_mj.errors import ConfigError


@dataclass(frozen=True)
class FirstOrderResponse:
    """Time constants (s) and dead time (control steps) of the drive response."""

    tau_v_s: float = 0.0
    tau_omega_s: float = 0.0
    delay_steps: int = 0
    source: str = "ideal"

    def gain(self, tau_s: float, dt_s: float) -> float:
        """Fraction of the remaining error closed in one step (1 for tau = 0)."""
        return 1.0 if tau_s <= 0.0 else 1.0 - math.exp(-dt_s / tau_s)

    def save(self, path: Path) -> None:
        lines = [
            f"{k} = {v!r}" if not isinstance(v, str) else f'{k} = "{v}"'
            for k, v in asdict(self).items()
        ]
        Path(path).write_text(
            "# first-order drive response fitted by saatt_mj.fidelity\n" + "\n".join(lines) + "\n"
        )

    @staticmethod
    def load(path: Path) -> FirstOrderResponse:
        path = Path(path)
        if not path.is_file():
            raise ConfigError(
                f"calibration file {path} not found; "
                "create it with `python -m saatt_mj.fidelity --calibrate`"
            )
        try:
            data = tomllib.loads(path.read_text())
            return FirstOrderResponse(
                tau_v_s=float(data["tau_v_s"]),
                tau_omega_s=float(data["tau_omega_s"]),
                delay_steps=int(data.get("delay_steps", 0)),
                source=str(data.get("source", str(path))),
            )
        except (tomllib.TOMLDecodeError, KeyError, ValueError) as exc:
            raise ConfigError(f"calibration file {path} is malformed: {exc}") from exc


def fit_time_constant(
    command: np.ndarray, measured: np.ndarray, dt_s: float, max_delay: int = 5
) -> tuple[float, int, float]:
    """Least-squares fit of tau (s) and delay (steps) to x[k+1]-x[k] = g (u[k-d] - x[k]).

    Returns (tau_s, delay_steps, rmse). ``command`` and ``measured`` are per-step series of
    the same length; NaN entries are ignored.
    """
    u = np.asarray(command, float)
    x = np.asarray(measured, float)
    best = (0.0, 0, math.inf)
    for d in range(max_delay + 1):
        uk = u[: len(u) - 1 - d] if d else u[:-1]
        xk = x[d:-1]
        dx = x[d + 1 :] - xk
        err = uk - xk
        ok = np.isfinite(err) & np.isfinite(dx)
        if ok.sum() < 3 or float(np.dot(err[ok], err[ok])) < 1e-12:
            continue
        g = float(np.dot(err[ok], dx[ok]) / np.dot(err[ok], err[ok]))
        g = min(max(g, 1e-6), 1.0)
        rmse = float(np.sqrt(np.mean((dx[ok] - g * err[ok]) ** 2)))
        if rmse < best[2] - 1e-12:
            tau = 0.0 if g >= 1.0 else -dt_s / math.log(1.0 - g)
            best = (tau, d, rmse)
    return best

"""Navigation command (a, omega) -> wheel-speed targets (differential-drive inverse kinematics)."""

from __future__ import annotations

import math

import numpy as np

from saatt_mj.types import Command


class DiffDriveAdapter:
    """Integrates the commanded speed like the kinematic model, then splits it per wheel.

    ``v_cmd <- clip(v_cmd + a dt, 0, v_max)``, ``omega_cmd = clip(omega, +-omega_max)``;
    left/right wheel speed (rad/s) = ``(v_cmd -+ omega_cmd * track / 2) / radius``.
    """

    def __init__(
        self,
        wheel_radius_m: float,
        track_m: float,
        dt_s: float,
        v_max_mps: float,
        omega_max_radps: float,
        max_wheel_speed_radps: float = np.inf,
    ) -> None:
        self.wheel_radius_m = float(wheel_radius_m)
        self.track_m = float(track_m)
        self.dt_s = float(dt_s)
        self.v_max_mps = float(v_max_mps)
        self.omega_max_radps = float(omega_max_radps)
        self.max_wheel_speed_radps = float(max_wheel_speed_radps)
        self.v_cmd = 0.0
        self.omega_cmd = 0.0

    def reset(self, v0_mps: float = 0.0) -> None:
        self.v_cmd = float(np.clip(v0_mps, 0.0, self.v_max_mps))
        self.omega_cmd = 0.0

    def wheel_speeds(self, v_mps: float, omega_radps: float) -> np.ndarray:
        """(left, right) wheel speeds (rad/s) for body speed v (m/s) and yaw rate (rad/s)."""
        half = 0.5 * omega_radps * self.track_m
        wheels = np.array([v_mps - half, v_mps + half]) / self.wheel_radius_m
        return np.clip(wheels, -self.max_wheel_speed_radps, self.max_wheel_speed_radps)

    def __call__(self, command: Command) -> np.ndarray:
        """Advance the commanded speed by one control step and return wheel targets."""
        # Scalar min/max: the same values as np.clip on finite floats, without numpy's
        # per-call overhead (this runs every control step).
        a, w = float(command.a), float(command.omega)
        a = a if math.isfinite(a) else 0.0
        w = w if math.isfinite(w) else 0.0
        self.v_cmd = min(max(self.v_cmd + a * self.dt_s, 0.0), self.v_max_mps)
        self.omega_cmd = min(max(w, -self.omega_max_radps), self.omega_max_radps)
        half = 0.5 * self.omega_cmd * self.track_m
        r, top = self.wheel_radius_m, self.max_wheel_speed_radps
        left, right = (self.v_cmd - half) / r, (self.v_cmd + half) / r
        return np.array([min(max(left, -top), top), min(max(right, -top), top)])

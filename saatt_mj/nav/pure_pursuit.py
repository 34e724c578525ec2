"""Pure pursuit, Eqs. 10-11 (``eq:omega``, ``eq:accel``), shared by every method."""

from __future__ import annotations

import math

from saatt_mj.geometry import wrap_angle
from saatt_mj.params import PursuitParams
from saatt_mj.types import Command


def pure_pursuit(
    x: float,
    y: float,
    theta: float,
    v: float,
    waypoint: tuple[float, float],
    v_ref: float,
    params: PursuitParams,
) -> Command:
    """omega = k_theta wrap(theta_desired - theta), a = k_v (v_ref - v), both clipped."""
    theta_desired = math.atan2(waypoint[1] - y, waypoint[0] - x)
    omega = params.k_theta * wrap_angle(theta_desired - theta)
    a = params.k_v * (v_ref - v)
    return Command(
        a=min(max(a, params.a_min_mps2), params.a_max_mps2),
        omega=min(max(omega, params.omega_min_radps), params.omega_max_radps),
    )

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
    brake: bool = False,
) -> Command:
    """omega = k_theta wrap(theta_desired - theta), a = k_v (v_ref - v), both clipped.

    Not in the paper: a waypoint more than ``params.turn_in_place_deg`` off the heading is
    behind the chair: v_ref 0, so it brakes and turns on the spot instead of driving a wide
    arc; with ``params.slow_turn_deg`` below that, v_ref falls linearly between the two.
    ``brake``: a = a_min whatever v is. Against a wall the measured v is 0 while the
    MuJoCo drive's commanded speed is not, and k_v (0 - v) = 0 would leave the wheels
    pushing (``physics/adapter.py``; the planner's turn away from a wall asks for it)."""
    theta_desired = math.atan2(waypoint[1] - y, waypoint[0] - x)
    error = wrap_angle(theta_desired - theta)
    omega = params.k_theta * error
    off_deg = abs(math.degrees(error))
    if off_deg > params.turn_in_place_deg:
        v_ref = 0.0
    elif off_deg > params.slow_turn_deg:
        turn = params.turn_in_place_deg
        v_ref *= (turn - off_deg) / (turn - params.slow_turn_deg)
    a = params.a_min_mps2 if brake else params.k_v * (v_ref - v)
    return Command(
        a=min(max(a, params.a_min_mps2), params.a_max_mps2),
        omega=min(max(omega, params.omega_min_radps), params.omega_max_radps),
    )

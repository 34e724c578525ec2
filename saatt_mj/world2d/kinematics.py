"""The kinematic wheelchair model, written once: the 2D world and SAATT's rollouts step it.

Differential drive (unicycle) driven by (a, omega): v is clipped to [0, v_max] and
omega to [-omega_max, omega_max]; semi-implicit Euler with step dt (s).
"""

from __future__ import annotations

import math


def unicycle_step(
    x: float,
    y: float,
    theta: float,
    v: float,
    a: float,
    omega: float,
    dt_s: float,
    v_max_mps: float,
    omega_max_radps: float,
) -> tuple[float, float, float, float, float]:
    """One step: returns (x, y, theta, v, omega) after ``dt_s`` seconds."""
    v_new = min(max(v + a * dt_s, 0.0), v_max_mps)
    w = min(max(omega, -omega_max_radps), omega_max_radps)
    theta_new = (theta + w * dt_s + math.pi) % (2.0 * math.pi) - math.pi
    return (
        x + v_new * math.cos(theta_new) * dt_s,
        y + v_new * math.sin(theta_new) * dt_s,
        theta_new,
        v_new,
        w,
    )


def clamp_to_room(
    x: float, y: float, radius_m: float, width_m: float, height_m: float
) -> tuple[float, float, bool]:
    """Keep a disc inside the walls; returns (x, y, touched_wall)."""
    cx = min(max(x, radius_m), width_m - radius_m)
    cy = min(max(y, radius_m), height_m - radius_m)
    return cx, cy, (cx != x or cy != y)

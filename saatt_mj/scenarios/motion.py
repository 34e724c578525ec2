"""Pedestrian motion over an episode: scripted paths plus reactive behaviours.

Both worlds step the same :class:`PedestrianMotion` objects, so a layout moves its
pedestrians identically in 2D and in MuJoCo (as long as the wheelchair is in the same
place). Behaviours (the pedestrian's true intent, recorded every step):

* ``constant_velocity``: walks its path at the scripted speed, whatever happens.
* ``yield``: when the wheelchair comes within ``YIELD_CLEARANCE_M`` ahead of it, slows
  down to a stop and waits until the way is clear, or at most ``YIELD_PATIENCE_S`` (then
  it walks on, so that a chair waiting for it does not wait forever).
* ``rush``: when the wheelchair comes within ``RUSH_CLEARANCE_M`` ahead of it, speeds up
  to ``RUSH_FACTOR`` times its speed to pass first.

At t = 0 a motion is in its script's own state (``PedestrianScript.state_at(0)``): a walker
without a start delay is already walking, so the first observation shows its velocity.
"""

from __future__ import annotations

import math

import numpy as np

from saatt_mj.types import PedestrianScript

YIELD_CLEARANCE_M = 2.0
RUSH_CLEARANCE_M = 3.0
RUSH_FACTOR = 1.6
YIELD_PATIENCE_S = 2.5
SPEED_RESPONSE = 0.3  # fraction of the speed-factor error closed per 0.1 s step


def _norm(v: np.ndarray) -> float:
    """``np.linalg.norm(v)`` of a float64 vector as that computes it (``sqrt(v.dot(v))``),
    without its Python bookkeeping; anything else goes to ``np.linalg.norm``."""
    if type(v) is np.ndarray and v.ndim == 1 and v.dtype == np.float64:
        return math.sqrt(v.dot(v))
    return float(np.linalg.norm(v))


class PedestrianMotion:
    """One pedestrian's progress along its script (arc length s, m) with its behaviour."""

    def __init__(self, script: PedestrianScript, wheelchair_radius_m: float = 0.4) -> None:
        self.script = script
        self.r_wc = wheelchair_radius_m
        self.s_m = 0.0
        self.factor = 1.0
        self.reacting = False
        self.waited_s = 0.0
        # at t = 0 the script's own state: a walker without a start delay is walking
        # (it covers speed * dt in the first step), so it is seen walking, not standing
        self.position, self.velocity = script.state_at(0.0)
        self._yaw_of: np.ndarray | None = None  # the velocity array _yaw was computed for
        self._yaw = 0.0

    @property
    def behaviour(self) -> str:
        return self.script.behaviour

    def _at(self, s_m: float, speed_mps: float) -> tuple[np.ndarray, np.ndarray]:
        position, direction = self.script.point_at(s_m)
        return position, direction * speed_mps

    def step(self, t_s: float, dt_s: float, wheelchair_xy: np.ndarray) -> None:
        """Advance from time ``t_s`` to ``t_s + dt_s`` given where the wheelchair is."""
        script = self.script
        walking = t_s + dt_s > script.start_delay_s and script.speed_mps > 0.0
        target = 1.0
        self.reacting = False
        if walking and script.behaviour != "constant_velocity":
            heading = self.velocity if _norm(self.velocity) > 1e-9 else self._direction()
            rel = np.asarray(wheelchair_xy, float) - self.position
            dist = _norm(rel)
            clearance = dist - self.r_wc - script.radius_m
            ahead = dist > 1e-9 and float(np.dot(rel, heading)) > 0.0
            if script.behaviour == "yield" and ahead and clearance < YIELD_CLEARANCE_M:
                if self.waited_s < YIELD_PATIENCE_S:
                    target, self.reacting = 0.0, True
                    self.waited_s += dt_s
            elif script.behaviour == "rush" and ahead and clearance < RUSH_CLEARANCE_M:
                target, self.reacting = RUSH_FACTOR, True
        self.factor += SPEED_RESPONSE * (target - self.factor)
        speed = script.speed_mps * self.factor if walking else 0.0
        if walking:
            moving_time = min(dt_s, t_s + dt_s - script.start_delay_s)
            self.s_m += speed * moving_time
        self.position, self.velocity = self._at(self.s_m, speed)

    def _direction(self) -> np.ndarray:
        _, v = self._at(self.s_m, 1.0)
        return v

    def yaw(self) -> float:
        """Body yaw (rad): walking direction, else the script's facing.

        Kept until ``step`` replaces the velocity (both worlds ask several times a step)."""
        velocity = self.velocity
        if velocity is not self._yaw_of:
            self._yaw, self._yaw_of = self._yaw_now(), velocity
        return self._yaw

    def _yaw_now(self) -> float:
        if _norm(self.velocity) > 1e-6:
            return math.atan2(self.velocity[1], self.velocity[0])
        if self.script.facing_rad is not None:
            return self.script.facing_rad
        d = self._direction()
        return math.atan2(d[1], d[0]) if _norm(d) > 0 else 0.0

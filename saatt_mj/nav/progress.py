"""Stuck detection and the back-off recovery (issue 13; beyond the paper).

The chair is *stuck* at step k when it moved less than ``min_progress_m`` (net
displacement) over the last ``window_s`` seconds while farther than the goal tolerance
from the goal. :func:`stuck_flags` applies that rule to a whole trajectory (the episode's
``stuck_steps`` column); :class:`ProgressMonitor` applies the same rule online.

:class:`BackOff` is the recovery that SAATT and the rule planner (Ablation) use by default
and A*/SFM only when ``params.recovery.astar`` / ``.sfm`` is set: once stuck, the chair
turns on the spot towards the freest direction (walls, pedestrians and the bubbles it
knows), drives ``back_off_m`` that way at ``back_off_speed_mps`` and hands back to its
planner, which plans again from there. The chair cannot reverse (v >= 0 in both worlds),
so "backing off" means turning away and driving clear.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

import numpy as np

from saatt_mj.geometry import wrap_angle
from saatt_mj.nav.pure_pursuit import pure_pursuit
from saatt_mj.params import Params, RecoveryParams
from saatt_mj.types import Command, Decision, Observation, RecoveryTrace

BACK_OFF_HEADINGS = 16  # candidate directions, evenly spaced
TURN_FIRST_RAD = math.radians(45.0)  # turn on the spot until the heading error is below this


def window_steps(recovery: RecoveryParams, dt_s: float) -> int:
    """The stuck window in control steps."""
    return max(1, int(round(recovery.window_s / dt_s)))


def stuck_flags(
    x: np.ndarray,
    y: np.ndarray,
    goal: tuple[float, float],
    recovery: RecoveryParams,
    dt_s: float,
    goal_tolerance_m: float,
) -> np.ndarray:
    """Per step of a trajectory: stuck (bool array, False for the first window)."""
    xy = np.stack([np.asarray(x, float), np.asarray(y, float)], axis=1)
    n = window_steps(recovery, dt_s)
    out = np.zeros(len(xy), dtype=bool)
    if len(xy) <= n:
        return out
    moved = np.linalg.norm(xy[n:] - xy[:-n], axis=1)
    away = np.linalg.norm(xy[n:] - np.asarray(goal, float), axis=1) >= goal_tolerance_m
    out[n:] = (moved < recovery.min_progress_m) & away
    return out


class ProgressMonitor:
    """Online :func:`stuck_flags`: feed one position per control step."""

    def __init__(self, recovery: RecoveryParams, dt_s: float, goal_tolerance_m: float) -> None:
        self.recovery = recovery
        self.goal_tolerance_m = goal_tolerance_m
        self._n = window_steps(recovery, dt_s)
        self._xy: deque[tuple[float, float]] = deque(maxlen=self._n + 1)

    def clear(self) -> None:
        """Forget the history (after a recovery, or while holding on purpose)."""
        self._xy.clear()

    def update(self, xy: tuple[float, float], goal: tuple[float, float]) -> bool:
        """Record the position; True when the chair is stuck now."""
        self._xy.append((float(xy[0]), float(xy[1])))
        if len(self._xy) <= self._n:
            return False
        moved = math.dist(self._xy[0], self._xy[-1])
        return moved < self.recovery.min_progress_m and math.dist(xy, goal) >= (
            self.goal_tolerance_m
        )


def free_length(
    p: tuple[float, float],
    heading: float,
    obs: Observation,
    params: Params,
    circles: Sequence[tuple[float, float, float]] = (),
    max_m: float = 3.0,
    step_m: float = 0.1,
) -> float:
    """How far (m) the chair can drive from ``p`` along ``heading`` with its footprint
    inside the room by the wall margin, clear of every pedestrian's body and outside
    every ``(x, y, radius)`` circle (bubbles); checked every ``step_m``.

    A body the footprint already overlaps at ``p`` (a person the chair ran into, or who
    walked into it) blocks only the points that come closer to it, so the chair can still
    drive clear of it (as for a bubble it starts inside). So does a wall whose margin the
    chair is already inside (pressed against it, or pushed there): it blocks only the
    points nearer to it than ``p``."""
    env, pl = params.env, params.planner
    lo = env.r_wc_m + pl.wall_margin_m
    hx, hy = math.cos(heading), math.sin(heading)

    def wall_depths(q: tuple[float, float]) -> tuple[float, float, float, float]:
        """How far (m) ``q`` lies inside each wall's margin (west, east, south, north)."""
        return (
            lo - q[0],
            q[0] - (obs.room_width_m - lo),
            lo - q[1],
            q[1] - (obs.room_height_m - lo),
        )

    depths0 = wall_depths(p)
    # (x, y, contact distance, distance from p or None when p is clear of the body)
    bodies = []
    for o in obs.pedestrians:
        reach = env.r_wc_m + o.radius_m
        d0 = math.hypot(p[0] - o.x, p[1] - o.y)
        bodies.append((o.x, o.y, reach, d0 if d0 < reach else None))
    start_inside = any(math.hypot(p[0] - cx, p[1] - cy) < r for cx, cy, r in circles)
    d = 0.0
    while d + step_m <= max_m:
        q = (p[0] + hx * (d + step_m), p[1] + hy * (d + step_m))
        if any(dq > 0.0 and dq >= d0 for dq, d0 in zip(wall_depths(q), depths0, strict=True)):
            break
        if any(
            (dq := math.hypot(q[0] - ox, q[1] - oy)) < reach and (d0 is None or dq <= d0)
            for ox, oy, reach, d0 in bodies
        ):
            break
        inside = any(math.hypot(q[0] - cx, q[1] - cy) < r for cx, cy, r in circles)
        if inside and not start_inside:
            break
        d += step_m
    return d


def back_off_heading(
    obs: Observation, params: Params, circles: Sequence[tuple[float, float, float]] = ()
) -> tuple[float, float]:
    """(heading rad, free length m): the direction with the most free room, ties broken
    towards pointing away from the nearest obstacles (walls within 1 m, pedestrians)."""
    wc = obs.wheelchair
    p = (wc.x, wc.y)
    ax, ay = 0.0, 0.0
    for o in obs.pedestrians:
        dx, dy = wc.x - o.x, wc.y - o.y
        d = max(math.hypot(dx, dy), 1e-6)
        w = math.exp(-(d - params.env.r_wc_m - o.radius_m))
        ax, ay = ax + w * dx / d, ay + w * dy / d
    for dist, nx, ny in (
        (wc.x, 1.0, 0.0),
        (obs.room_width_m - wc.x, -1.0, 0.0),
        (wc.y, 0.0, 1.0),
        (obs.room_height_m - wc.y, 0.0, -1.0),
    ):
        w = math.exp(-(dist - params.env.r_wc_m))
        ax, ay = ax + w * nx, ay + w * ny
    away = math.atan2(ay, ax) if math.hypot(ax, ay) > 1e-9 else wc.theta + math.pi
    cap = params.recovery.back_off_m + 0.5
    best = None
    for k in range(BACK_OFF_HEADINGS):
        heading = 2.0 * math.pi * k / BACK_OFF_HEADINGS
        length = min(free_length(p, heading, obs, params, circles, cap), cap)
        score = (round(length, 6), math.cos(heading - away))
        if best is None or score > best[0]:
            best = (score, heading, length)
    assert best is not None
    return best[1], best[2]


class BackOff:
    """The recovery state machine: idle until stuck, then one back-off manoeuvre."""

    def __init__(self, params: Params, enabled: bool) -> None:
        self.params = params
        self.enabled = enabled
        env = params.env
        self.monitor = ProgressMonitor(params.recovery, env.dt_s, env.goal_tolerance_m)
        self.target: tuple[float, float] | None = None
        self.steps = 0
        self.count = 0  # recoveries started this episode

    def reset(self) -> None:
        self.monitor.clear()
        self.target = None
        self.steps = 0
        self.count = 0

    @property
    def active(self) -> bool:
        return self.target is not None

    def step(
        self, obs: Observation, circles: Sequence[tuple[float, float, float]] = ()
    ) -> tuple[Command, tuple[float, float], float, str] | None:
        """(command, waypoint, v_ref, why) while backing off; None: let the planner drive."""
        if not self.enabled:
            return None
        wc = obs.wheelchair
        stuck = self.monitor.update((wc.x, wc.y), obs.goal)
        rec = self.params.recovery
        if self.target is None:
            if not stuck:
                return None
            heading, length = back_off_heading(obs, self.params, circles)
            reach = max(0.0, min(rec.back_off_m, length - 0.1))
            self.target = (wc.x + math.cos(heading) * reach, wc.y + math.sin(heading) * reach)
            self.steps = 0
            self.count += 1
        assert self.target is not None
        self.steps += 1
        if math.dist((wc.x, wc.y), self.target) < 0.2 or self.steps > rec.max_steps:
            self.target = None
            self.monitor.clear()
            return None
        err = wrap_angle(math.atan2(self.target[1] - wc.y, self.target[0] - wc.x) - wc.theta)
        v_ref = 0.0 if abs(err) > TURN_FIRST_RAD else rec.back_off_speed_mps
        cmd = pure_pursuit(wc.x, wc.y, wc.theta, wc.v, self.target, v_ref, self.params.pursuit)
        if v_ref == 0.0:
            # Turning on the spot brakes at full: the drive integrates ``a`` into its
            # commanded speed, and a chair held by a wall keeps that speed and pushes on
            # (measured v = 0 gives a = k_v (0 - 0) = 0). In MuJoCo it then cannot turn;
            # in the 2D world a stuck chair's speed is about 0 and only stops sooner.
            cmd = Command(a=self.params.pursuit.a_min_mps2, omega=cmd.omega)
        why = (
            f"stuck (moved < {rec.min_progress_m:g} m in {rec.window_s:g} s): backing off to "
            f"({self.target[0]:.2f}, {self.target[1]:.2f}), then planning again"
        )
        return cmd, self.target, v_ref, why

    def hold(self) -> None:
        """The planner holds on purpose (waiting before a group): not stuck."""
        self.monitor.clear()


def recovery_decision(
    method: str,
    obs: Observation,
    backing: tuple[Command, tuple[float, float], float, str],
    label: str = "",
) -> tuple[Command, Decision]:
    """The (command, Decision) of one back-off step (``backing`` from :meth:`BackOff.step`);
    the rationale reads ``"<label>recovery: <why>"``."""
    cmd, target, v_ref, why = backing
    return cmd, Decision(
        step=obs.step,
        method=method,
        command=cmd,
        waypoint=target,
        v_ref=v_ref,
        rationale=f"{label}recovery: {why}",
        plan=RecoveryTrace(target),
    )

"""Data passed between the boxes of the data flow.

Units: metres, seconds, radians; velocities in m/s and rad/s. Angles are world-frame
yaw, counter-clockwise from +x. Pedestrian ids are small integers, stable per layout.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np

Intent = Literal["yield", "rush", "constant_velocity"]
INTENTS: tuple[str, ...] = ("yield", "rush", "constant_velocity")


# --------------------------------------------------------------------------- layout
@dataclass(frozen=True)
class PedestrianScript:
    """A pedestrian's scripted motion: walk the waypoints at ``speed_mps``, then stand.

    A single waypoint means a person standing still. ``start_delay_s`` delays the walk.
    ``facing_rad`` is the body yaw while standing (None: face the walking direction).
    """

    id: int
    waypoints: tuple[tuple[float, float], ...]
    speed_mps: float = 0.0
    start_delay_s: float = 0.0
    radius_m: float = 0.3
    facing_rad: float | None = None
    behaviour: str = "constant_velocity"

    @functools.cached_property
    def _path(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Waypoints (n, 2), segment lengths (n - 1,) and cumulative arc length (n,)."""
        pts = np.asarray(self.waypoints, float)
        lengths = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        return pts, lengths, np.concatenate([[0.0], np.cumsum(lengths)])

    def point_at(self, s_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Position (2,) after ``s_m`` metres along the path and the unit walking
        direction there (zero at the end of the path or for a single waypoint)."""
        pts, lengths, cum = self._path
        if len(pts) == 1 or cum[-1] <= 0.0:
            return pts[0].copy(), np.zeros(2)
        if s_m >= cum[-1]:
            return pts[-1].copy(), np.zeros(2)
        k = int(np.searchsorted(cum, s_m, side="right") - 1)
        k = min(max(k, 0), len(lengths) - 1)
        while lengths[k] <= 0.0 and k < len(lengths) - 1:  # skip repeated waypoints
            k += 1
        direction = (pts[k + 1] - pts[k]) / max(lengths[k], 1e-12)
        return pts[k] + direction * (s_m - cum[k]), direction

    def state_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Position (2,) and velocity (2,) at time ``t_s`` of the unreacting script."""
        if self.speed_mps <= 0.0:
            return np.asarray(self.waypoints[0], float).copy(), np.zeros(2)
        position, direction = self.point_at(max(0.0, t_s - self.start_delay_s) * self.speed_mps)
        moving = t_s >= self.start_delay_s
        return position, direction * self.speed_mps * moving


@dataclass(frozen=True)
class Layout:
    """One sampled episode layout; identical for every method and every world."""

    scenario: str
    seed: int
    room_width_m: float
    room_height_m: float
    start: tuple[float, float, float]  # x, y, theta
    goal: tuple[float, float]
    pedestrians: tuple[PedestrianScript, ...] = ()
    groups: tuple[tuple[int, ...], ...] = ()  # true social groups (pedestrian ids)
    description: str = ""


# ----------------------------------------------------------------------- observation
@dataclass(frozen=True)
class WheelchairState:
    """Wheelchair pose (m, rad) and body velocities (m/s forward, rad/s yaw rate)."""

    x: float
    y: float
    theta: float
    v: float
    omega: float = 0.0

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y])


@dataclass(frozen=True)
class PedestrianState:
    """An observed pedestrian: centre (m), velocity (m/s), radius (m), body yaw (rad)."""

    id: int
    x: float
    y: float
    vx: float
    vy: float
    radius_m: float = 0.3
    yaw: float = 0.0
    head_yaw: float | None = None

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y])

    @property
    def velocity(self) -> np.ndarray:
        return np.array([self.vx, self.vy])

    @property
    def speed(self) -> float:
        return math.hypot(self.vx, self.vy)


@dataclass(frozen=True)
class Observation:
    """What a navigation method sees at one control step."""

    step: int
    t_s: float
    wheelchair: WheelchairState
    pedestrians: tuple[PedestrianState, ...]
    goal: tuple[float, float]
    room_width_m: float
    room_height_m: float

    @property
    def goal_xy(self) -> np.ndarray:
        return np.asarray(self.goal, float)


@dataclass(frozen=True)
class Command:
    """A navigation command: linear acceleration a (m/s^2) and yaw rate omega (rad/s)."""

    a: float
    omega: float


class World(Protocol):
    """A simulated world (2D kinematic or MuJoCo physics)."""

    name: str

    def reset(self, layout: Layout) -> Observation: ...

    def step(self, command: Command) -> Observation: ...

    def failure_reason(self) -> str | None:
        """Why the episode must end early (diverged physics...), or None."""
        ...

    def episode_extras(self) -> dict[str, float]:
        """Per-episode extra columns only this world can measure (may be empty)."""
        ...

    def close(self) -> None: ...


# -------------------------------------------------------------------------- decisions
@dataclass(frozen=True)
class Hypothesis:
    """An intent per visible pedestrian, recognised social groups, a rationale."""

    intents: tuple[tuple[int, str], ...]  # (pedestrian id, intent), sorted by id
    groups: tuple[tuple[int, ...], ...] = ()
    rationale: str = ""
    fallback: bool = False

    def intent_of(self, ped_id: int) -> str:
        for pid, intent in self.intents:
            if pid == ped_id:
                return intent
        return "constant_velocity"

    def to_dict(self) -> dict[str, Any]:
        return {
            "intents": {str(pid): intent for pid, intent in self.intents},
            "groups": [list(g) for g in self.groups],
            "rationale": self.rationale,
            "fallback": self.fallback,
        }

    @staticmethod
    def make(
        intents: dict[int, str],
        groups: list[list[int]] | tuple = (),
        rationale: str = "",
        fallback: bool = False,
    ) -> Hypothesis:
        return Hypothesis(
            intents=tuple(sorted((int(k), str(v)) for k, v in intents.items())),
            groups=tuple(tuple(sorted(int(i) for i in g)) for g in groups),
            rationale=rationale,
            fallback=fallback,
        )


@dataclass(frozen=True)
class ScoredHypothesis:
    """A hypothesis with its rollout scores (Eqs. 5-7)."""

    hypothesis: Hypothesis
    s_safety: float
    s_progress: float
    n_coll: int
    bubble_violation: bool
    s_total: float

    def to_dict(self) -> dict[str, Any]:
        return {
            **self.hypothesis.to_dict(),
            "s_safety": self.s_safety,
            "s_progress": self.s_progress,
            "n_coll": self.n_coll,
            "bubble_violation": self.bubble_violation,
            "s_total": self.s_total,
        }


@dataclass
class Decision:
    """What a method decided at one step, and why (for logs and recordings)."""

    step: int
    method: str
    command: Command
    waypoint: tuple[float, float]
    v_ref: float
    rationale: str = ""
    scored: list[ScoredHypothesis] = field(default_factory=list)
    chosen: int | None = None
    llm_called: bool = False
    llm_record: dict[str, Any] | None = None
    plan: dict[str, Any] = field(default_factory=dict)

    @property
    def chosen_hypothesis(self) -> Hypothesis | None:
        if self.chosen is None or not self.scored:
            return None
        return self.scored[self.chosen].hypothesis

    def to_dict(self, with_scores: bool = True) -> dict[str, Any]:
        out: dict[str, Any] = {
            "step": self.step,
            "method": self.method,
            "a": self.command.a,
            "omega": self.command.omega,
            "waypoint": list(self.waypoint),
            "v_ref": self.v_ref,
            "rationale": self.rationale,
            "chosen": self.chosen,
            "llm_called": self.llm_called,
            "plan": _jsonable(self.plan),
        }
        if with_scores and self.scored:
            out["hypotheses"] = [s.to_dict() for s in self.scored]
        if self.llm_record is not None:
            out["llm"] = self.llm_record
        return out


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


class Method(Protocol):
    """A navigation method: Observation -> Command, plus a Decision record."""

    name: str

    def reset(self, layout: Layout, rng: np.random.Generator) -> None: ...

    def act(self, obs: Observation) -> tuple[Command, Decision]: ...


# ------------------------------------------------------------------------ trajectory
@dataclass
class Trajectory:
    """Control-rate record of one episode (one entry per control step, t[0] = 0)."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    ped_xy: np.ndarray  # (T, N, 2)
    cmd_a: np.ndarray | None = None
    cmd_omega: np.ndarray | None = None

    def arrays(self) -> dict[str, np.ndarray]:
        out = {k: getattr(self, k) for k in ("t", "x", "y", "theta", "v", "omega", "ped_xy")}
        if self.cmd_a is not None:
            out["cmd_a"] = self.cmd_a
        if self.cmd_omega is not None:
            out["cmd_omega"] = self.cmd_omega
        return out


def wrap_angle(angle: float) -> float:
    """Normalise an angle to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi

"""Data passed between the boxes of the data flow.

Units: metres, seconds, radians; velocities in m/s and rad/s. Angles are world-frame
yaw, counter-clockwise from +x. Pedestrian ids are small integers, stable per layout.
"""

from __future__ import annotations

import bisect
import functools
import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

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

    @functools.cached_property
    def _segments(self) -> tuple[list[float], list[float], list[np.ndarray]]:
        """``_path``'s lengths and cumulative arc length as Python floats, and every
        segment's unit direction (what ``point_at`` used to compute at each call)."""
        pts, lengths, cum = self._path
        directions = [(pts[k + 1] - pts[k]) / max(lengths[k], 1e-12) for k in range(len(lengths))]
        return lengths.tolist(), cum.tolist(), directions

    def point_at(self, s_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Position (2,) after ``s_m`` metres along the path and the unit walking
        direction there (zero at the end of the path or for a single waypoint)."""
        pts = self._path[0]
        lengths, cum, directions = self._segments
        if len(pts) == 1 or cum[-1] <= 0.0:
            return pts[0].copy(), np.zeros(2)
        if s_m >= cum[-1]:
            return pts[-1].copy(), np.zeros(2)
        # bisect_right: np.searchsorted(cum, s_m, side="right") on the same floats
        k = bisect.bisect_right(cum, s_m) - 1
        k = min(max(k, 0), len(lengths) - 1)
        while lengths[k] <= 0.0 and k < len(lengths) - 1:  # skip repeated waypoints
            k += 1
        direction = directions[k]
        return pts[k] + direction * (s_m - cum[k]), direction.copy()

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


# ------------------------------------------------------------------ what a world draws
@dataclass(frozen=True, eq=False)
class SceneGeom:
    """A shape of a body, in the body's frame: ``kind`` is box, sphere, ellipsoid,
    capsule, cylinder or mesh; ``size`` as MuJoCo's ``geom_size`` (m, half sizes);
    ``color`` RGBA 0-255; ``mesh`` (vertices (n, 3) float32, faces (m, 3) uint32)."""

    kind: str
    size: tuple[float, ...]
    translation: tuple[float, float, float]
    quat_xyzw: tuple[float, float, float, float]
    color: tuple[int, int, int, int]
    mesh: tuple[np.ndarray, np.ndarray] | None = None
    gid: int = -1

    def key(self) -> tuple:
        """What identifies the shape's drawing (meshes by their geom id)."""
        return (
            self.translation,
            self.quat_xyzw,
            self.kind,
            self.size,
            self.color,
            self.gid if self.mesh is not None else -1,
        )


@dataclass(frozen=True, eq=False)
class SceneEntity:
    """A moving thing a world draws with its own shapes: the wheelchair (``ped_id``
    None) or a pedestrian. ``bodies`` are (column in :meth:`World.body_poses`, name)
    with the root first; ``geoms`` are (index into ``bodies``, shape)."""

    ped_id: int | None
    bodies: tuple[tuple[int, str], ...]
    geoms: tuple[tuple[int, SceneGeom], ...]


@dataclass(frozen=True, eq=False)
class WorldScene:
    """What a recorder draws of a world beyond the observations: the moving entities'
    bodies and shapes, and the static scenery's shapes (in the world frame)."""

    entities: tuple[SceneEntity, ...]
    static_geoms: tuple[SceneGeom, ...]


class World(Protocol):
    """A simulated world (2D kinematic or MuJoCo physics).

    ``scene`` (after ``reset``) and ``body_poses`` let a recorder draw the world's own
    shapes (None / unused where the world has none: the recorder then draws cylinders
    from the observations); ``contact_force_n`` is the wheelchair's contact force of the
    last step (N), None where the world does not measure one.
    """

    name: str

    def reset(self, layout: Layout) -> Observation: ...

    def step(self, command: Command) -> Observation: ...

    def failure_reason(self) -> str | None:
        """Why the episode must end early (diverged physics...), or None."""
        ...

    def episode_extras(self) -> dict[str, float]:
        """Per-episode extra columns only this world can measure (may be empty)."""
        ...

    def scene(self) -> WorldScene | None: ...

    def body_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions (n, 3) and quaternions (n, 4, w first) of the scene's bodies now."""
        ...

    def contact_force_n(self) -> float | None: ...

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


# ------------------------------------------------------------------- decision traces
@dataclass(frozen=True)
class BubbleTrace:
    """A social bubble a planner steered around (Eq. 9): centre (m), radius (m), members."""

    centre: tuple[float, float]
    radius_m: float
    members: tuple[int, ...]

    def to_dict(self) -> dict[str, Any]:
        return {"centre": list(self.centre), "radius": self.radius_m, "members": list(self.members)}


@dataclass(frozen=True)
class PlanTrace:
    """What a method planned at one step, beyond its waypoint (subclasses per kind).

    ``to_dict`` gives the ``plan`` object of the decisions ``.jsonl`` files.
    """

    def to_dict(self) -> dict[str, Any]:
        return {}


@dataclass(frozen=True, eq=False)
class PathTrace(PlanTrace):
    """A planned path (n, 2) in m, subsampled (A*)."""

    path: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        return {"path": self.path.tolist()}


@dataclass(frozen=True, eq=False)
class ForceTrace(PlanTrace):
    """A net force (2,) on the wheelchair and its named parts, in the SFM's units (SFM)."""

    force: np.ndarray
    parts: tuple[tuple[str, np.ndarray], ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {
            "force": self.force.tolist(),
            **{f"force_{name}": value.tolist() for name, value in self.parts},
        }


@dataclass(frozen=True)
class HypothesisPlanTrace(PlanTrace):
    """SAATT's step: the hypothesis that drives the rule planner and what it planned.

    ``detour``: the detour waypoint (m) around ``bubbles`` or None; ``scores``: every
    scored hypothesis's S_total (rounded to 3 decimals); ``intent``: the planner's intent
    for the nearest pedestrian ahead; ``lateral``: lateral steering (rush) was applied.
    """

    detour: tuple[float, float] | None
    bubbles: tuple[BubbleTrace, ...]
    chosen: Hypothesis
    scores: tuple[float, ...]
    intent: str
    lateral: bool
    # The room-aware detour (issue 13, nav/detour.py: DetourPlan): "" when none, else
    # around / turn_in / stop_short / blocked; orbit +1 counter-clockwise, -1 clockwise;
    # the circle kept from the bubble centre (m).
    detour_mode: str = ""
    detour_orbit: int = 0
    detour_radius_m: float | None = None
    # the id of the lone still person the detour passes (planner.pass_still_people), or
    # None (no detour, or one round a group's bubble)
    detour_person: int | None = None

    def to_dict(self) -> dict[str, Any]:
        out = {
            "detour": list(self.detour) if self.detour is not None else None,
            "bubbles": [b.to_dict() for b in self.bubbles],
            "chosen_intents": {str(k): v for k, v in self.chosen.intents},
            "chosen_groups": [list(g) for g in self.chosen.groups],
            "chosen_rationale": self.chosen.rationale,
            "scores": list(self.scores),
            "intent": self.intent,
            "lateral": self.lateral,
        }
        if self.detour_mode:
            out["detour_mode"] = self.detour_mode
            out["detour_orbit"] = self.detour_orbit
            out["detour_radius"] = self.detour_radius_m
        if self.detour_person is not None:
            out["detour_person"] = self.detour_person
        return out


@dataclass(frozen=True)
class RecoveryTrace(PlanTrace):
    """A stuck chair backing off (issue 13, nav/progress.py): the back-off target (m)."""

    target: tuple[float, float]

    def to_dict(self) -> dict[str, Any]:
        return {"recovery": list(self.target)}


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
    plan: PlanTrace | None = None

    @property
    def chosen_hypothesis(self) -> Hypothesis | None:
        """The hypothesis this step's plan follows: the chosen scored one at a source
        call, else the one the plan trace carries (None for methods without hypotheses)."""
        if self.chosen is not None and self.scored:
            return self.scored[self.chosen].hypothesis
        if isinstance(self.plan, HypothesisPlanTrace):
            return self.plan.chosen
        return None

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
            "plan": _jsonable(self.plan.to_dict()) if self.plan is not None else {},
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

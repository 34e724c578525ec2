"""Load, validate and sample scenario specs.

A spec (TOML) declares the room, the start and goal distributions and the pedestrians.
Every number may be a scalar or a ``[low, high]`` uniform range. Pedestrians are placed
either absolutely (``x``, ``y``) or relative to the start-goal segment (``along``: fraction
of the way from start to goal, ``offset_m``: signed lateral offset, left positive).

Pedestrian kinds:
  * ``standing``        one still person.
  * ``conversing_pair`` two still people face to face, a true social group, their axis
                        across the wheelchair's path so the path runs through their gap
                        (``spacing_m`` is the centre distance).
  * ``back_to_back_pair`` the same placement, facing away from each other: not a group.
  * ``conversing_group`` ``size`` (2-5) still people on a circle of ``circle_radius_m``
                        around a centre (``x``/``y``, or ``along``/``offset_m``), facing
                        it: a true social group (an F-formation). ``rotation_deg`` turns
                        the circle: 0 puts the first member on the path's left normal, so
                        a pair's axis lies across the path as for ``conversing_pair``.
  * ``walking_group``   ``size`` (2-5) people walking side by side, ``spacing_m`` apart
                        across their direction, along the absolute ``waypoints`` of the
                        group centre at ``speed_mps``: a true (moving) group.
  * ``crossing``        walks horizontally (along x) across the path at ``speed_mps``,
                        timed to reach the path point when the wheelchair would.
  * ``path``            walks absolute ``waypoints`` at ``speed_mps``.
  * ``walkers``         ``count`` people walking back and forth between two random
                        points of the room (at least ``min_walk_m`` apart) at ``speed_mps``
                        for the whole episode. Each starts clear of the chair's start,
                        the goal and every other body, also of pedestrians declared
                        after it (a walker one of them overlaps is placed again).

``behaviour`` (crossing, path, walkers) is the true intent: ``constant_velocity``,
``yield`` or ``rush`` (see :mod:`saatt_mj.scenarios.motion`), or a list of them to draw
one per seed.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from saatt_mj.errors import ConfigError, ScenarioError
from saatt_mj.limits import (
    ANGLE_MAX_DEG,
    DEFAULT_GOAL_TOLERANCE_M,
    MAX_PEDESTRIANS,
    MAX_WAYPOINTS,
    ROOM_MAX_M,
    ROOM_MIN_M,
    WHEELCHAIR_RADIUS_M,
    number,
    read_toml,
)
from saatt_mj.names import check_name, is_name
from saatt_mj.paths import tasks_dir
from saatt_mj.scenarios.reach import goal_reachable as goal_reachable

# the key tables and field checks; schema.py and the tests read the tables from here
from saatt_mj.scenarios.spec_fields import (
    _BEHAVIOURS,
    _GOAL_KEYS,
    _PED_KEYS,
    _ROOM_KEYS,
    _SIDES,
    _START_KEYS,
    _TOP_KEYS,
    Range,
    _group_size,
    _most_pedestrians,
    _pt,
    _room_range,
    _shown,
    _table,
    _waypoints,
    ped_field_limits,
)
from saatt_mj.scenarios.spec_fields import _GROUP_SIZE as _GROUP_SIZE  # re-export for schema.py
from saatt_mj.seeding import stream_rng
from saatt_mj.types import Layout, PedestrianScript

_GROUP_KINDS = ("conversing_pair", "conversing_group", "walking_group")  # true social groups
_WALL_MARGIN_M = 0.05
_WHEELCHAIR_RADIUS_M = WHEELCHAIR_RADIUS_M
_WALKER_LEGS = 40  # back-and-forth legs: enough to keep walking for the 100 s episode


def _vertex_normals(path: tuple[tuple[float, float], ...]) -> list[np.ndarray]:
    """Unit left normals at each vertex (mean of the adjacent segments' directions)."""
    pts = np.asarray(path, float)
    if len(pts) < 2:
        return [np.array([0.0, 1.0])] * len(pts)
    segs = np.diff(pts, axis=0)
    norms = np.linalg.norm(segs, axis=1, keepdims=True)
    dirs = segs / np.maximum(norms, 1e-12)
    out = []
    for k in range(len(pts)):
        d = dirs[min(k, len(dirs) - 1)] + dirs[max(k - 1, 0)]
        d = d / max(float(np.linalg.norm(d)), 1e-12)
        out.append(np.array([-d[1], d[0]]))
    return out


@dataclass(frozen=True)
class ScenarioSpec:
    """A validated scenario; :meth:`sample` turns a seed into a :class:`Layout`."""

    name: str
    description: str
    width_m: float
    height_m: float
    raw: dict[str, Any]
    source: str
    # smallest start-goal distance of the layouts sampled at load time (m)
    closest_start_goal_m: float = math.inf

    # ------------------------------------------------------------------ sampling
    def rng_for(self, seed: int) -> np.random.Generator:
        """The layout generator: a function of the scenario name and the seed only."""
        return stream_rng(seed, self.name)

    def sample(self, seed: int) -> Layout:
        """Sample the layout of episode ``seed`` (same for every method and world)."""
        rng = self.rng_for(seed)
        raw = self.raw
        min_dist = float(raw.get("min_start_goal_m", 0.0))
        for _ in range(100):
            sx = Range(raw["start"]["x"], "start.x").sample(rng)
            sy = Range(raw["start"]["y"], "start.y").sample(rng)
            gx = Range(raw["goal"]["x"], "goal.x").sample(rng)
            gy = Range(raw["goal"]["y"], "goal.y").sample(rng)
            if math.hypot(gx - sx, gy - sy) >= max(min_dist, DEFAULT_GOAL_TOLERANCE_M):
                break
        else:
            raise ScenarioError(
                f"min_start_goal_m: start and goal must lie at least "
                f"{max(min_dist, DEFAULT_GOAL_TOLERANCE_M)} m apart (min_start_goal_m, and more "
                f"than the {DEFAULT_GOAL_TOLERANCE_M} m goal tolerance); the start/goal ranges "
                "cannot meet it"
            )
        theta_spec = raw["start"].get("theta", "toward_goal")
        heading = math.atan2(gy - sy, gx - sx)
        if theta_spec == "toward_goal":
            theta = heading
        else:
            theta = math.radians(Range(theta_spec, "start.theta").sample(rng))
        peds: list[PedestrianScript] = []
        groups: list[tuple[int, ...]] = []
        walkers: list[tuple[int, int]] = []  # (pedestrians index, id) of each walker
        for i, ped in enumerate(raw.get("pedestrians", [])):
            new = self._sample_pedestrian(ped, i, peds, rng, (sx, sy), (gx, gy))
            if ped["kind"] in _GROUP_KINDS:
                groups.append(tuple(p.id for p in new))
            if ped["kind"] == "walkers":
                walkers.extend((i, p.id) for p in new)
            peds.extend(new)
        if walkers:
            self._clear_walkers(peds, walkers, seed, (sx, sy), (gx, gy))
        layout = Layout(
            scenario=self.name,
            seed=int(seed),
            room_width_m=self.width_m,
            room_height_m=self.height_m,
            start=(float(sx), float(sy), float(theta)),
            goal=(gx, gy),
            pedestrians=tuple(peds),
            groups=tuple(groups),
            description=self.description,
        )
        self._check_layout(layout)
        return layout

    def _sample_pedestrian(
        self,
        ped: dict[str, Any],
        index: int,
        existing: list[PedestrianScript],
        rng: np.random.Generator,
        start: tuple[float, float],
        goal: tuple[float, float],
    ) -> list[PedestrianScript]:
        field = f"pedestrians[{index}]"
        next_id = len(existing)
        kind = ped["kind"]
        radius = Range(ped.get("radius_m", 0.3), f"{field}.radius_m", 0.05).sample(rng)
        behaviour = ped.get("behaviour", "constant_velocity")
        if isinstance(behaviour, list):
            behaviour = str(behaviour[int(rng.integers(len(behaviour)))])
        s, g = np.asarray(start), np.asarray(goal)
        seg = g - s
        length = float(np.linalg.norm(seg))
        u = seg / length
        left = np.array([-u[1], u[0]])

        def relative_point() -> np.ndarray:
            along = Range(ped.get("along", 0.5), f"{field}.along", 0.0).sample(rng)
            offset = Range(ped.get("offset_m", 0.0), f"{field}.offset_m").sample(rng)
            return s + along * seg + offset * left

        if kind == "standing":
            if "x" in ped or "y" in ped:
                p = np.array(
                    [
                        Range(ped.get("x", 0.0), f"{field}.x").sample(rng),
                        Range(ped.get("y", 0.0), f"{field}.y").sample(rng),
                    ]
                )
            else:
                p = relative_point()
            facing = ped.get("facing_deg")
            facing_rad = (
                math.radians(Range(facing, f"{field}.facing_deg").sample(rng))
                if facing is not None
                else None
            )
            return [PedestrianScript(next_id, (_pt(p),), 0.0, 0.0, radius, facing_rad, behaviour)]
        if kind in ("conversing_pair", "back_to_back_pair"):
            centre = relative_point()
            spacing = Range(ped["spacing_m"], f"{field}.spacing_m", 2 * radius).sample(rng)
            p1, p2 = centre + left * spacing / 2, centre - left * spacing / 2
            yaw1 = math.atan2(*(p2 - p1)[::-1])
            yaw2 = math.atan2(*(p1 - p2)[::-1])
            if kind == "back_to_back_pair":
                yaw1, yaw2 = yaw2, yaw1
            return [
                PedestrianScript(next_id, (_pt(p1),), 0.0, 0.0, radius, yaw1),
                PedestrianScript(next_id + 1, (_pt(p2),), 0.0, 0.0, radius, yaw2),
            ]
        if kind == "conversing_group":
            size = _group_size(ped.get("size", 3), f"{field}.size", rng)
            if "x" in ped or "y" in ped:
                centre = np.array(
                    [
                        Range(ped.get("x", 0.0), f"{field}.x").sample(rng),
                        Range(ped.get("y", 0.0), f"{field}.y").sample(rng),
                    ]
                )
            else:
                centre = relative_point()
            circle = Range(ped["circle_radius_m"], f"{field}.circle_radius_m", radius).sample(rng)
            rotation = math.radians(
                Range(ped.get("rotation_deg", 0.0), f"{field}.rotation_deg").sample(rng)
            )
            base = math.atan2(left[1], left[0]) + rotation
            out = []
            for k in range(size):
                a = base + 2.0 * math.pi * k / size
                q = centre + circle * np.array([math.cos(a), math.sin(a)])
                yaw = math.atan2(centre[1] - q[1], centre[0] - q[0])  # facing the centre
                out.append(PedestrianScript(next_id + k, (_pt(q),), 0.0, 0.0, radius, yaw))
            return out
        if kind == "walking_group":
            size = _group_size(ped.get("size", 2), f"{field}.size", rng)
            spacing = Range(ped["spacing_m"], f"{field}.spacing_m", 2 * radius).sample(rng)
            centre_path = _waypoints(ped.get("waypoints"), f"{field}.waypoints")
            speed = Range(ped.get("speed_mps", 1.0), f"{field}.speed_mps", 0.0).sample(rng)
            delay = Range(ped.get("start_delay_s", 0.0), f"{field}.start_delay_s", 0.0).sample(rng)
            normals = _vertex_normals(centre_path)
            out = []
            for k in range(size):
                off = (k - (size - 1) / 2.0) * spacing
                wps = tuple(
                    _pt(np.asarray(w) + off * n) for w, n in zip(centre_path, normals, strict=True)
                )
                out.append(
                    PedestrianScript(next_id + k, wps, speed, delay, radius, None, behaviour)
                )
            return out
        if kind == "crossing":
            meet = relative_point()
            speed = Range(ped["speed_mps"], f"{field}.speed_mps", 0.01).sample(rng)
            meet_speed = Range(
                ped.get("meet_speed_mps", 1.5), f"{field}.meet_speed_mps", 0.01
            ).sample(rng)
            lag = Range(ped.get("meet_lag_s", 0.75), f"{field}.meet_lag_s", 0.0).sample(rng)
            side = ped.get("side", "random")
            if side not in ("left", "right", "random"):
                raise ScenarioError(f"{field}.side: expected left, right or random, got {side!r}")
            if side == "random":
                side = "left" if rng.random() < 0.5 else "right"
            # Time the wheelchair needs to reach the meeting point at nominal speed.
            t_meet = float(np.linalg.norm(meet - s)) / meet_speed + lag
            direction = 1.0 if side == "left" else -1.0  # left: starts at small x, walks +x
            x_edge = radius + _WALL_MARGIN_M + 0.1
            x_start_limit = x_edge if direction > 0 else self.width_m - x_edge
            x_end = self.width_m - x_edge if direction > 0 else x_edge
            available = abs(meet[0] - x_start_limit)
            walk = min(speed * t_meet, available)
            x0 = meet[0] - direction * walk
            delay = max(0.0, t_meet - walk / speed)
            return [
                PedestrianScript(
                    next_id,
                    (_pt((x0, meet[1])), _pt((x_end, meet[1]))),
                    speed,
                    delay,
                    radius,
                    None,
                    behaviour,
                )
            ]
        if kind == "walkers":
            count = int(round(Range(ped.get("count", 6), f"{field}.count", 0).sample(rng)))
            min_walk = Range(ped.get("min_walk_m", 4.0), f"{field}.min_walk_m", 0.0).sample(rng)
            out: list[PedestrianScript] = []
            taken = self._walker_taken(start, goal, existing)
            for _ in range(count):
                a, b = self._walker_ends(rng, taken, radius, min_walk, field, count)
                taken.append((a, radius))
                speed = Range(ped.get("speed_mps", 1.0), f"{field}.speed_mps", 0.0).sample(rng)
                pick = ped.get("behaviour", "constant_velocity")
                if isinstance(pick, list):
                    pick = str(pick[int(rng.integers(len(pick)))])
                legs = tuple(_pt(a) if k % 2 == 0 else _pt(b) for k in range(_WALKER_LEGS + 1))
                out.append(
                    PedestrianScript(next_id + len(out), legs, speed, 0.0, radius, None, pick)
                )
            return out
        if kind == "path":
            wps = ped["waypoints"]
            if (
                not isinstance(wps, list)
                or not wps
                or not all(isinstance(w, list) and len(w) == 2 for w in wps)
            ):
                raise ScenarioError(f"{field}.waypoints: expected a list of [x, y] pairs")
            speed = Range(ped.get("speed_mps", 0.0), f"{field}.speed_mps", 0.0).sample(rng)
            delay = Range(ped.get("start_delay_s", 0.0), f"{field}.start_delay_s", 0.0).sample(rng)
            waypoints = tuple((float(w[0]), float(w[1])) for w in wps)
            return [PedestrianScript(next_id, waypoints, speed, delay, radius, None, behaviour)]
        raise AssertionError(kind)

    @staticmethod
    def _walker_taken(
        start: tuple[float, float], goal: tuple[float, float], bodies: list[PedestrianScript]
    ) -> list[tuple[np.ndarray, float]]:
        """(centre, radius) a walker's start keeps clear of: the chair's start and the goal
        with room to spare, and ``bodies`` at their first waypoint (where each stands at
        t = 0)."""
        taken = [(np.asarray(start, float), _WHEELCHAIR_RADIUS_M + 0.5)]
        taken.append((np.asarray(goal, float), 0.8))
        taken += [(np.asarray(e.waypoints[0], float), e.radius_m) for e in bodies]
        return taken

    def _walker_ends(
        self,
        rng: np.random.Generator,
        taken: list[tuple[np.ndarray, float]],
        radius: float,
        min_walk: float,
        field: str,
        count: int,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The two ends (m) a walker shuttles between: its start 0.1 m clear of ``taken``,
        at least ``min_walk`` apart, both inside the room."""
        margin = radius + _WALL_MARGIN_M + 0.1
        lo, hi = [margin, margin], [self.width_m - margin, self.height_m - margin]
        for _attempt in range(200):
            a = rng.uniform(lo, hi)
            b = rng.uniform(lo, hi)
            free = all(np.linalg.norm(a - q) >= r + radius + 0.1 for q, r in taken)
            if free and np.linalg.norm(b - a) >= min_walk:
                return a, b
        raise ScenarioError(f"{field}.count: cannot place {count} walkers without overlap")

    def _clear_walkers(
        self,
        peds: list[PedestrianScript],
        walkers: list[tuple[int, int]],
        seed: int,
        start: tuple[float, float],
        goal: tuple[float, float],
    ) -> None:
        """Draw again (in place) each walker whose start a pedestrian declared after it
        overlaps: a walker keeps clear of the bodies placed before it, and is moved here
        for the others, so walkers may come first in a file. The new ends come from a
        stream of their own (the scenario name, the seed, "walkers"), so every layout
        without such an overlap is the one the file always gave; a moved walker walks at
        least the lower bound of its ``min_walk_m``."""
        rng = None
        walker_ids = {j for _, j in walkers}
        for index, wid in walkers:
            w = peds[wid]
            here = np.asarray(w.waypoints[0], float)
            later = [p for p in peds[wid + 1 :] if p.id not in walker_ids]
            if all(
                float(np.linalg.norm(here - np.asarray(p.state_at(0.0)[0], float)))
                >= w.radius_m + p.radius_m
                for p in later
            ):
                continue
            if rng is None:
                rng = stream_rng(seed, f"{self.name}/walkers")
            field = f"pedestrians[{index}]"
            raw = self.raw["pedestrians"][index]
            min_walk = Range(raw.get("min_walk_m", 4.0), f"{field}.min_walk_m", 0.0).lo
            others = [p for p in peds if p.id != wid]
            taken = self._walker_taken(start, goal, others)
            count = sum(1 for i, _ in walkers if i == index)
            a, b = self._walker_ends(rng, taken, w.radius_m, min_walk, field, count)
            legs = tuple(_pt(a) if k % 2 == 0 else _pt(b) for k in range(len(w.waypoints)))
            peds[wid] = dataclasses.replace(w, waypoints=legs)

    def _check_layout(self, layout: Layout) -> None:
        """Positions inside the room, no overlapping bodies at t = 0."""
        w, h = self.width_m, self.height_m

        def inside(p: tuple[float, float], r: float, what: str) -> None:
            if not (r <= p[0] <= w - r and r <= p[1] <= h - r):
                raise ScenarioError(
                    f"{what}: position ({p[0]:.2f}, {p[1]:.2f}) with radius {r} m lies outside "
                    f"the {w} m x {h} m room (seed {layout.seed})"
                )

        inside(layout.start[:2], _WHEELCHAIR_RADIUS_M, "start")
        inside(layout.goal, 0.0, "goal")
        bodies = [("start", np.asarray(layout.start[:2]), _WHEELCHAIR_RADIUS_M)]
        for ped in layout.pedestrians:
            for k, wp in enumerate(ped.waypoints):
                inside(wp, ped.radius_m, f"pedestrians (id {ped.id}) waypoint {k}")
            bodies.append((f"pedestrian id {ped.id}", ped.state_at(0.0)[0], ped.radius_m))
        for i in range(len(bodies)):
            for j in range(i + 1, len(bodies)):
                (na, pa, ra), (nb, pb, rb) = bodies[i], bodies[j]
                if float(np.linalg.norm(pa - pb)) < ra + rb:
                    raise ScenarioError(
                        f"pedestrians: bodies overlap at t = 0: {na} and {nb} "
                        f"(centre distance {np.linalg.norm(pa - pb):.2f} m < {ra + rb:.2f} m, "
                        f"seed {layout.seed})"
                    )
        for ped in layout.pedestrians:
            if (
                float(np.linalg.norm(ped.state_at(0.0)[0] - np.asarray(layout.goal)))
                < ped.radius_m + 0.5
            ):
                raise ScenarioError(
                    f"pedestrians: id {ped.id} stands on the goal (seed {layout.seed})"
                )
        if len(layout.pedestrians) > MAX_PEDESTRIANS:
            raise ScenarioError(
                f"pedestrians: {len(layout.pedestrians)} people, more than the limit of "
                f"{MAX_PEDESTRIANS} per scenario (seed {layout.seed})"
            )
        if not goal_reachable(layout):
            raise ScenarioError(
                f"goal: ({layout.goal[0]:.2f}, {layout.goal[1]:.2f}) cannot be reached from the "
                f"start by the wheelchair's footprint (radius {_WHEELCHAIR_RADIUS_M} m, within "
                f"{DEFAULT_GOAL_TOLERANCE_M} m of the goal): walls or standing people block every "
                f"way (seed {layout.seed})"
            )


def _validate(raw: dict[str, Any], source: str) -> ScenarioSpec:
    """Check every field's type and physical range (limits in docs/limits.md), then
    sample 10 seeds so placement problems show up at load time."""
    _table(raw, "scenario", _TOP_KEYS)
    for key in ("name", "room", "start", "goal"):
        if key not in raw:
            raise ScenarioError(f"{key}: missing (required keys: name, room, start, goal)")
    check_name(raw["name"], "name")  # it becomes part of every episode's file names
    if not isinstance(raw.get("description", ""), str):
        raise ScenarioError(f"description: expected a string, got {_shown(raw['description'])}")
    room = _table(raw["room"], "room", _ROOM_KEYS)
    width = Range(room.get("width_m", 10.0), "room.width_m", ROOM_MIN_M, ROOM_MAX_M)
    height = Range(room.get("height_m", 10.0), "room.height_m", ROOM_MIN_M, ROOM_MAX_M)
    if width.lo != width.hi or height.lo != height.hi:
        raise ScenarioError("room: width_m and height_m must be single numbers")
    w, h = width.lo, height.lo
    diagonal = math.hypot(w, h)
    start = _table(raw["start"], "start", _START_KEYS)
    goal = _table(raw["goal"], "goal", _GOAL_KEYS)
    for table, name in ((start, "start"), (goal, "goal")):
        for key in ("x", "y"):
            if key not in table:
                raise ScenarioError(f"{name}.{key}: missing")
            # the chair's footprint must fit at the start; the goal is a point
            margin = _WHEELCHAIR_RADIUS_M if name == "start" else 0.0
            _room_range(table[key], f"{name}.{key}", w if key == "x" else h, margin)
    if "min_start_goal_m" in raw:
        Range(raw["min_start_goal_m"], "min_start_goal_m", 0.0, diagonal)
    theta = start.get("theta", "toward_goal")
    if theta != "toward_goal":
        if isinstance(theta, str):
            raise ScenarioError(
                f'start.theta: expected "toward_goal" or degrees, got {_shown(theta)}'
            )
        Range(theta, "start.theta", -ANGLE_MAX_DEG, ANGLE_MAX_DEG)
    peds = raw.get("pedestrians", [])
    if not isinstance(peds, list):
        raise ScenarioError("pedestrians: expected an array of tables ([[pedestrians]])")
    total = 0
    for i, ped in enumerate(peds):
        field = f"pedestrians[{i}]"
        if not isinstance(ped, dict) or "kind" not in ped:
            raise ScenarioError(f"{field}.kind: missing; valid kinds: {sorted(_PED_KEYS)}")
        if not isinstance(ped["kind"], str) or ped["kind"] not in _PED_KEYS:
            raise ScenarioError(
                f"{field}.kind: unknown kind {_shown(ped['kind'])}; valid: {sorted(_PED_KEYS)}"
            )
        _table(ped, field, _PED_KEYS[ped["kind"]])
        behaviours = ped.get("behaviour", "constant_velocity")
        behaviours = behaviours if isinstance(behaviours, list) else [behaviours]
        if not behaviours or any(
            not isinstance(b, str) or b not in _BEHAVIOURS for b in behaviours
        ):
            raise ScenarioError(
                f"{field}.behaviour: unknown {_shown(ped['behaviour'])}; valid: "
                f"{sorted(_BEHAVIOURS)} or a non-empty list of them"
            )
        for key in ("x", "y"):
            if key in ped:
                _room_range(ped[key], f"{field}.{key}", w if key == "x" else h)
        for key, (lo, hi) in ped_field_limits(diagonal).items():
            if key in ped:
                Range(ped[key], f"{field}.{key}", lo, hi)
        if "count" in ped:
            Range(ped["count"], f"{field}.count", 0, MAX_PEDESTRIANS, integer=True)
        if ped["kind"] == "crossing" and "speed_mps" not in ped:
            raise ScenarioError(f"{field}.speed_mps: missing (crossing pedestrians need a speed)")
        if ped["kind"] == "crossing" and Range(ped["speed_mps"], "speed_mps").lo < 0.01:
            raise ScenarioError(f"{field}.speed_mps: a crossing pedestrian walks at >= 0.01 m/s")
        if "side" in ped and (not isinstance(ped["side"], str) or ped["side"] not in _SIDES):
            raise ScenarioError(
                f"{field}.side: expected left, right or random, got {_shown(ped['side'])}"
            )
        if ped["kind"] in ("conversing_pair", "back_to_back_pair") and "spacing_m" not in ped:
            raise ScenarioError(f"{field}.spacing_m: missing (the pair's centre distance)")
        if ped["kind"] == "conversing_group" and "circle_radius_m" not in ped:
            raise ScenarioError(
                f"{field}.circle_radius_m: missing (each member's distance from the centre)"
            )
        if ped["kind"] == "walking_group":
            for key in ("spacing_m", "waypoints"):
                if key not in ped:
                    raise ScenarioError(f"{field}.{key}: missing (walking groups need it)")
        if ped["kind"] in ("conversing_group", "walking_group"):
            _group_size(ped.get("size", 2), f"{field}.size", np.random.default_rng(0))
        if ped["kind"] in ("path", "walking_group"):
            if "waypoints" not in ped:
                raise ScenarioError(f"{field}.waypoints: missing")
            wps = ped["waypoints"]
            if not isinstance(wps, list) or not 1 <= len(wps) <= MAX_WAYPOINTS:
                raise ScenarioError(
                    f"{field}.waypoints: expected a list of 1-{MAX_WAYPOINTS} [x, y] pairs"
                )
            for k, wp in enumerate(wps):
                if not isinstance(wp, list) or len(wp) != 2:
                    raise ScenarioError(
                        f"{field}.waypoints[{k}]: expected an [x, y] pair, got {_shown(wp)}"
                    )
                number(wp[0], f"{field}.waypoints[{k}].x", 0.0, w)
                number(wp[1], f"{field}.waypoints[{k}].y", 0.0, h)
        total += _most_pedestrians(ped)
    if total > MAX_PEDESTRIANS:
        raise ScenarioError(
            f"pedestrians: up to {total} people, more than the limit of {MAX_PEDESTRIANS} "
            "per scenario"
        )
    spec = ScenarioSpec(
        name=raw["name"],
        description=str(raw.get("description", "")),
        width_m=w,
        height_m=h,
        raw=raw,
        source=source,
    )
    closest = math.inf
    for seed in range(10):  # placement errors (overlaps, outside the room) show up at load time
        layout = spec.sample(seed)
        closest = min(closest, math.dist(layout.start[:2], layout.goal))
    return dataclasses.replace(spec, closest_start_goal_m=closest)


def available() -> list[str]:
    """Names of the scenarios shipped in tasks/."""
    return sorted(p.stem for p in tasks_dir().glob("*.toml"))


def load(name_or_path: str | Path) -> ScenarioSpec:
    """Load and validate a scenario by name (``"B"``) or by path to a TOML file."""
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = tasks_dir() / f"{name_or_path}.toml"
        if not is_name(str(name_or_path)) or not path.is_file():
            raise ScenarioError(f"unknown scenario {str(name_or_path)!r}; available: {available()}")
    if not path.is_file():
        raise ScenarioError(f"scenario file {str(path)!r} not found")
    try:
        raw = read_toml(path)
    except ConfigError as exc:
        raise ScenarioError(str(exc)) from exc
    try:
        return _validate(raw, str(path))
    except ConfigError as exc:
        raise ScenarioError(f"{path}: {exc}") from exc

"""Procedural training layouts: a room, the wheelchair's start and goal, 0-12 pedestrians.

Nothing here reads ``tasks/``: the layouts are drawn from their own distributions, wider
than the evaluation scenarios'. The wheelchair drives from near one wall to near the
opposite one (the room turned by a multiple of 90 degrees, so every heading occurs).
Pedestrians come as *elements* (:data:`ELEMENT_WEIGHTS`):

* ``crosser``: crosses the chair's path at any angle within 40 degrees of square, from
  either side, at 0.4-1.6 m/s, timed to meet the chair within a few seconds;
* ``walker``: walks 2-4 random waypoints of the room (then stands), possibly after a delay;
* ``standing``: one still person facing any way;
* ``conversing``: a group of 2-4 still people around a centre (they face it: a true group);
* ``walking_pair``: two people walking side by side (a true group);
* ``back_to_back``: two still people facing away from each other (not a group);
* ``side_by_side``: two still people facing the same way (not a group);
* ``opposite_crossers``: two crossers from opposite sides meeting near the path (not a group).

Crossers and walkers draw their behaviour (the true intent) from ``yield``, ``rush`` and
``constant_velocity`` with equal probability.

Version ``"v8"`` (label rules v8) widens two elements to every size the scenario schema
allows: ``walking_pair`` becomes a walking group of 2-5 abreast, 0.6-1.1 m apart, crossing,
wandering, or on the chair's path (head-on, or ahead of it walking its way); ``conversing``
holds 2-5 people. ``"v9"`` draws walking groups more often (weight 2.4) and larger (sizes 2,
3, 3, 4, 4, 5, 5). ``"v7"`` draws exactly the scenes adapters v6 and v7 were trained on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from saatt_mj.training import GENERATOR_VERSIONS
from saatt_mj.types import Layout, PedestrianScript

MAX_PEDESTRIANS = 12
ELEMENT_WEIGHTS: dict[str, float] = {
    "crosser": 3.0,
    "walker": 2.0,
    "standing": 1.2,
    "conversing": 1.6,
    "walking_pair": 1.0,
    "back_to_back": 1.2,
    "side_by_side": 1.0,
    "opposite_crossers": 1.0,
}
ELEMENT_SIZE = {
    "crosser": 1,
    "walker": 1,
    "standing": 1,
    "walking_pair": 2,
    "back_to_back": 2,
    "side_by_side": 2,
    "opposite_crossers": 2,
}
BEHAVIOURS = ("constant_velocity", "yield", "rush")
SPEED_RANGE_MPS = (0.4, 1.6)  # human walking speeds
MEET_SPEED_MPS = 1.5
MEET_LAG_S = 0.75
WALL_MARGIN_M = 0.4
MIN_SEPARATION_M = 0.7  # between pedestrians' starting centres
CLEAR_OF_CHAIR_M = 1.3  # pedestrians start this far from the chair's start and goal
# pedestrian-count distribution: 0..12
_COUNT_WEIGHTS = np.array([0.4, 2.0, 2.4, 1.6, 1.3, 1.0, 0.8, 0.6, 0.5, 0.4, 0.35, 0.3, 0.3])


@dataclass(frozen=True)
class SceneVersion:
    """What a scene generator version draws: element weights, conversing group sizes, and
    walking group sizes (None: v7's walking pair element); each size list drawn uniformly."""

    weights: dict[str, float]
    conversing_sizes: tuple[int, ...]
    walking_group_sizes: tuple[int, ...] | None


SCENE_VERSIONS = {
    "v7": SceneVersion(ELEMENT_WEIGHTS, (2, 2, 3, 4), None),
    # walking groups of 2-5 (pairs stay the commonest) and conversing groups of 5
    "v8": SceneVersion(
        {**ELEMENT_WEIGHTS, "walking_pair": 1.6}, (2, 2, 3, 4, 5), (2, 2, 3, 3, 4, 5)
    ),
    # the large walking groups, rare in v8's drawn samples, more often
    "v9": SceneVersion(
        {**ELEMENT_WEIGHTS, "walking_pair": 2.4}, (2, 2, 3, 4, 5), (2, 3, 3, 4, 4, 5, 5)
    ),
}


class _Builder:
    def __init__(
        self,
        rng: np.random.Generator,
        w: float,
        h: float,
        start,
        goal,
        version: SceneVersion = SCENE_VERSIONS["v7"],
    ) -> None:
        self.rng = rng
        self.version = version
        self.w, self.h = w, h
        self.start = np.asarray(start, float)
        self.goal = np.asarray(goal, float)
        d = self.goal - self.start
        self.length = float(np.hypot(*d))
        self.u = d / self.length
        self.n = np.array([-self.u[1], self.u[0]])  # left of the path
        self.peds: list[PedestrianScript] = []
        self.groups: list[tuple[int, ...]] = []

    # ------------------------------------------------------------ helpers
    def on_path(self, along: float, offset: float) -> np.ndarray:
        return self.start + self.u * along * self.length + self.n * offset

    def inside(self, p: np.ndarray, margin: float = WALL_MARGIN_M) -> bool:
        return margin <= p[0] <= self.w - margin and margin <= p[1] <= self.h - margin

    def free(self, pts: list[np.ndarray]) -> bool:
        for p in pts:
            if not self.inside(p):
                return False
            if min(np.hypot(*(p - self.start)), np.hypot(*(p - self.goal))) < CLEAR_OF_CHAIR_M:
                return False
            for q in self.peds:
                if np.hypot(*(p - np.asarray(q.waypoints[0]))) < MIN_SEPARATION_M:
                    return False
        return True

    def exit_point(self, p: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Where a ray from ``p`` along unit ``d`` leaves the room (inside the margin)."""
        ts = []
        for k, hi in ((0, self.w), (1, self.h)):
            if d[k] > 1e-9:
                ts.append((hi - WALL_MARGIN_M - p[k]) / d[k])
            elif d[k] < -1e-9:
                ts.append((WALL_MARGIN_M - p[k]) / d[k])
        return p + d * max(0.0, min(ts))

    def next_id(self) -> int:
        return len(self.peds)

    def speed(self) -> float:
        return float(self.rng.uniform(*SPEED_RANGE_MPS))

    def behaviour(self) -> str:
        return str(self.rng.choice(BEHAVIOURS))

    def radius(self) -> float:
        return float(self.rng.uniform(0.25, 0.3))

    def add(self, scripts: list[PedestrianScript], group: bool = False) -> bool:
        pts = [np.asarray(s.waypoints[0], float) for s in scripts]
        if not self.free(pts):
            return False
        for a in range(len(pts)):
            for b in range(a + 1, len(pts)):
                if np.hypot(*(pts[a] - pts[b])) < 0.55:
                    return False
        self.peds.extend(scripts)
        if group:
            self.groups.append(tuple(s.id for s in scripts))
        return True

    # ------------------------------------------------------------ elements
    def crossing_script(
        self, pid: int, side: float, along: float, speed: float, behaviour: str, jitter_s: float
    ) -> PedestrianScript | None:
        rng = self.rng
        tilt = math.radians(rng.uniform(-40.0, 40.0))
        # walking direction: across the path, from the ``side`` (+1 left, -1 right)
        base = -side * self.n
        c, s = math.cos(tilt), math.sin(tilt)
        d = np.array([c * base[0] - s * base[1], s * base[0] + c * base[1]])
        cross = self.on_path(along, 0.0)
        t_meet = along * self.length / MEET_SPEED_MPS + MEET_LAG_S + jitter_s
        back = self.exit_point(cross, -d)
        room_back = float(np.hypot(*(back - cross)))
        need = speed * max(t_meet, 0.0)
        if need <= room_back:
            begin, delay = cross - d * need, 0.0
        else:
            begin, delay = back, (need - room_back) / speed
        end = self.exit_point(cross, d)
        if np.hypot(*(end - begin)) < 1.0:
            return None
        return PedestrianScript(
            id=pid,
            waypoints=(tuple(begin), tuple(end)),
            speed_mps=speed,
            start_delay_s=float(min(delay, 6.0)),
            radius_m=self.radius(),
            behaviour=behaviour,
        )

    def element(self, kind: str) -> bool:
        rng = self.rng
        pid = self.next_id()
        if kind == "crosser":
            s = self.crossing_script(
                pid,
                float(rng.choice([-1.0, 1.0])),
                float(rng.uniform(0.25, 0.8)),
                self.speed(),
                self.behaviour(),
                float(rng.uniform(-2.5, 2.5)),
            )
            return s is not None and self.add([s])
        if kind == "opposite_crossers":
            along = float(rng.uniform(0.3, 0.75))
            jit = float(rng.uniform(-2.0, 2.0))
            a = self.crossing_script(pid, 1.0, along, self.speed(), self.behaviour(), jit)
            b = self.crossing_script(
                pid + 1,
                -1.0,
                along + float(rng.uniform(-0.05, 0.05)),
                self.speed(),
                self.behaviour(),
                jit + float(rng.uniform(-0.5, 0.5)),
            )
            return a is not None and b is not None and self.add([a, b])
        if kind == "walker":
            n_wp = int(rng.integers(2, 5))
            wps = [
                (
                    float(rng.uniform(WALL_MARGIN_M, self.w - WALL_MARGIN_M)),
                    float(rng.uniform(WALL_MARGIN_M, self.h - WALL_MARGIN_M)),
                )
                for _ in range(n_wp)
            ]
            delay = float(rng.uniform(0.0, 4.0)) if rng.random() < 0.3 else 0.0
            s = PedestrianScript(
                pid, tuple(wps), self.speed(), delay, self.radius(), None, self.behaviour()
            )
            return self.add([s])
        if kind == "standing":
            p = self.on_path(float(rng.uniform(0.15, 0.9)), float(rng.uniform(-3.0, 3.0)))
            s = PedestrianScript(
                pid, (tuple(p),), 0.0, 0.0, self.radius(), float(rng.uniform(-math.pi, math.pi))
            )
            return self.add([s])
        if kind == "conversing":
            n = int(rng.choice(self.version.conversing_sizes))
            centre = self.on_path(float(rng.uniform(0.3, 0.75)), float(rng.uniform(-2.5, 2.5)))
            if n == 2:  # 1.0-4.2 m apart: close pairs and wide ones
                r = float(rng.uniform(0.5, 2.1))
            else:
                r = float(rng.uniform(0.6, 1.4))
            rot = float(rng.uniform(0, 2 * math.pi))
            scripts = []
            for j in range(n):
                ang = rot + 2 * math.pi * j / n + float(rng.uniform(-0.25, 0.25)) / n
                p = centre + r * np.array([math.cos(ang), math.sin(ang)])
                scripts.append(
                    PedestrianScript(pid + j, (tuple(p),), 0.0, 0.0, self.radius(), ang + math.pi)
                )
            return self.add(scripts, group=True)
        if kind in ("back_to_back", "side_by_side"):
            centre = self.on_path(float(rng.uniform(0.3, 0.75)), float(rng.uniform(-2.5, 2.5)))
            axis = float(rng.uniform(0, 2 * math.pi))
            e = np.array([math.cos(axis), math.sin(axis)])
            if kind == "back_to_back":
                half = float(rng.uniform(0.4, 1.6))
                fa = axis + math.pi + float(rng.uniform(-0.3, 0.3))
                fb = axis + float(rng.uniform(-0.3, 0.3))
            else:
                half = float(rng.uniform(0.3, 0.8))
                face = axis + math.pi / 2 * float(rng.choice([-1.0, 1.0]))
                fa = face + float(rng.uniform(-0.3, 0.3))
                fb = face + float(rng.uniform(-0.3, 0.3))
            a = PedestrianScript(pid, (tuple(centre - e * half),), 0.0, 0.0, self.radius(), fa)
            b = PedestrianScript(pid + 1, (tuple(centre + e * half),), 0.0, 0.0, self.radius(), fb)
            return self.add([a, b])
        if kind == "walking_pair" and self.version.walking_group_sizes is not None:
            return self.walking_group(pid, self.version.walking_group_sizes)
        if kind == "walking_pair":
            if rng.random() < 0.5:
                lead = self.crossing_script(
                    pid,
                    float(rng.choice([-1.0, 1.0])),
                    float(rng.uniform(0.3, 0.8)),
                    float(rng.uniform(0.5, 1.4)),
                    "constant_velocity",
                    float(rng.uniform(-2.5, 2.5)),
                )
                if lead is None:
                    return False
            else:
                p0 = np.array([rng.uniform(1, self.w - 1), rng.uniform(1, self.h - 1)])
                ang = float(rng.uniform(0, 2 * math.pi))
                d = np.array([math.cos(ang), math.sin(ang)])
                end = self.exit_point(p0, d)
                if np.hypot(*(end - p0)) < 2.0:
                    return False
                lead = PedestrianScript(
                    pid, (tuple(p0), tuple(end)), float(rng.uniform(0.5, 1.4)), 0.0, 0.28
                )
            wp = np.asarray(lead.waypoints, float)
            d = (wp[1] - wp[0]) / np.hypot(*(wp[1] - wp[0]))
            off = np.array([-d[1], d[0]]) * float(rng.uniform(0.6, 1.1))
            mate = PedestrianScript(
                pid + 1,
                tuple(tuple(p + off) for p in wp),
                lead.speed_mps,
                lead.start_delay_s,
                self.radius(),
            )
            if not all(self.inside(np.asarray(p)) for p in mate.waypoints):
                return False
            return self.add([lead, mate], group=True)
        raise ValueError(f"unknown element {kind!r}")

    def walking_group(self, pid: int, sizes: tuple[int, ...]) -> bool:
        """v8 and v9: 2-5 people walking abreast, 0.6-1.1 m apart, centred on one line: a crossing
        timed to meet the chair (40 %), a straight walk from a random point (30 %), or the
        chair's own path, head-on or ahead of it walking its way (30 %)."""
        rng = self.rng
        n = int(rng.choice(sizes))
        spacing = float(rng.uniform(0.6, 1.1))
        speed = float(rng.uniform(0.5, 1.4))
        delay = 0.0
        r = rng.random()
        if r < 0.4:
            lead = self.crossing_script(
                pid,
                float(rng.choice([-1.0, 1.0])),
                float(rng.uniform(0.3, 0.8)),
                speed,
                "constant_velocity",
                float(rng.uniform(-2.5, 2.5)),
            )
            if lead is None:
                return False
            a, b = (np.asarray(p, float) for p in lead.waypoints)
            delay = lead.start_delay_s
        elif r < 0.7:
            a = np.array([rng.uniform(1, self.w - 1), rng.uniform(1, self.h - 1)])
            ang = float(rng.uniform(0, 2 * math.pi))
            b = self.exit_point(a, np.array([math.cos(ang), math.sin(ang)]))
        else:
            offset = float(rng.uniform(-1.5, 1.5))
            if rng.random() < 0.5:  # head-on: from beyond the goal towards the start
                a = self.on_path(float(rng.uniform(0.75, 1.0)), offset)
                b = self.exit_point(a, -self.u)
            else:  # ahead of the chair, walking its way
                a = self.on_path(float(rng.uniform(0.2, 0.45)), offset)
                b = self.exit_point(a, self.u)
        length = float(np.hypot(*(b - a)))
        if length < 2.0:
            return False
        d = (b - a) / length
        side = np.array([-d[1], d[0]])
        offsets = [side * (k - (n - 1) / 2.0) * spacing for k in range(n)]
        # the stretch of the line every member can walk inside the room, abreast
        t0, t1 = 0.0, length
        for off in offsets:
            lo, hi = self.line_span(a + off, d)
            t0, t1 = max(t0, lo), min(t1, hi)
        if t1 - t0 < 2.0:
            return False
        scripts = [
            PedestrianScript(
                pid + k,
                (tuple(a + off + t0 * d), tuple(a + off + t1 * d)),
                speed,
                delay,
                self.radius(),
            )
            for k, off in enumerate(offsets)
        ]
        return self.add(scripts, group=True)

    def line_span(self, p: np.ndarray, d: np.ndarray) -> tuple[float, float]:
        """The range of t (m) with ``p + t d`` inside the room's margin (empty: lo > hi)."""
        lo, hi = -math.inf, math.inf
        for k, top in ((0, self.w), (1, self.h)):
            a, b = WALL_MARGIN_M + 1e-9, top - WALL_MARGIN_M - 1e-9
            if abs(d[k]) < 1e-12:
                if not a <= p[k] <= b:
                    return (1.0, 0.0)
                continue
            ta, tb = (a - p[k]) / d[k], (b - p[k]) / d[k]
            lo, hi = max(lo, min(ta, tb)), min(hi, max(ta, tb))
        return (lo, hi)


def sample_layout(seed: int, version: str = "v7") -> Layout:
    """The training layout of ``seed`` (deterministic) by the scene generator ``version``
    (:data:`SCENE_VERSIONS`)."""
    if version not in SCENE_VERSIONS:
        raise ValueError(f"unknown scene version {version!r}; valid: {list(SCENE_VERSIONS)}")
    rng = np.random.default_rng([0x5A477, int(seed)])
    w = float(rng.uniform(8.0, 14.0))
    h = float(rng.uniform(8.0, 14.0))
    # local frame: start near y = 0, goal near y = h
    start = (float(rng.uniform(1.5, w - 1.5)), float(rng.uniform(0.8, 1.6)))
    goal = (float(rng.uniform(1.5, w - 1.5)), float(rng.uniform(h - 1.6, h - 0.8)))
    b = _Builder(rng, w, h, start, goal, SCENE_VERSIONS[version])
    target = int(rng.choice(len(_COUNT_WEIGHTS), p=_COUNT_WEIGHTS / _COUNT_WEIGHTS.sum()))
    weights = b.version.weights
    kinds = list(weights)
    probs = np.array([weights[k] for k in kinds])
    probs = probs / probs.sum()
    tries = 0
    while len(b.peds) < target and tries < 60:
        tries += 1
        kind = str(rng.choice(kinds, p=probs))
        size = ELEMENT_SIZE.get(kind, 2)
        if kind == "conversing":
            size = 2
        if len(b.peds) + size > min(target + 1, MAX_PEDESTRIANS):
            continue
        before = len(b.peds)
        if not b.element(kind):
            del b.peds[before:]
        if len(b.peds) > MAX_PEDESTRIANS:
            del b.peds[before:]
            b.groups = [g for g in b.groups if max(g) < before]
    theta = math.atan2(goal[1] - start[1], goal[0] - start[0]) + float(rng.uniform(-0.4, 0.4))
    layout = Layout(
        scenario="train",
        seed=int(seed),
        room_width_m=w,
        room_height_m=h,
        start=(start[0], start[1], theta),
        goal=goal,
        pedestrians=tuple(b.peds),
        groups=tuple(b.groups),
        description=GENERATOR_VERSIONS[version],
    )
    return rotate_layout(layout, int(rng.integers(0, 4)))


def _rot(p, k: int, w: float, h: float) -> tuple[float, float]:
    x, y = float(p[0]), float(p[1])
    for _ in range(k):  # 90 degrees counter-clockwise, room (w, h) -> (h, w)
        x, y = h - y, x
        w, h = h, w
    return (x, y)


def rotate_layout(layout: Layout, k: int) -> Layout:
    """``layout`` turned by ``k`` quarter turns (the room's width and height swap)."""
    if k % 4 == 0:
        return layout
    w, h = layout.room_width_m, layout.room_height_m
    peds = tuple(
        PedestrianScript(
            s.id,
            tuple(_rot(p, k, w, h) for p in s.waypoints),
            s.speed_mps,
            s.start_delay_s,
            s.radius_m,
            None if s.facing_rad is None else s.facing_rad + k * math.pi / 2,
            s.behaviour,
        )
        for s in layout.pedestrians
    )
    sx, sy = _rot(layout.start[:2], k, w, h)
    W, H = (h, w) if k % 2 else (w, h)
    return Layout(
        scenario=layout.scenario,
        seed=layout.seed,
        room_width_m=W,
        room_height_m=H,
        start=(sx, sy, layout.start[2] + k * math.pi / 2),
        goal=_rot(layout.goal, k, w, h),
        pedestrians=peds,
        groups=layout.groups,
        description=layout.description,
    )

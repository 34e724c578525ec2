"""A rule-based hypothesis source: intents from speed trends, groups from stillness and facing.

The first hypothesis is the rule reading of the scene: a pedestrian whose speed fell
by more than ``TREND_MPS`` over the history is yielding, one whose speed rose by more
is rushing, the rest keep constant velocity. Groups (:func:`facing_groups`) are F-formations
of still pedestrians (speed below ``still_speed_mps``): people who face each other, each
within ``group_facing_deg`` of the direction to the other, are linked (up to
``group_pair_distance_m`` apart); a linked set is a group when every member also faces
the group centre within that angle and stands at most ``group_pair_distance_m / 2 +
group_size_growth_m * (n - 2)`` from it (a larger circle of people stands wider), else
its worst member is dropped and the rest tried again. The other k - 1 hypotheses perturb
the reading: each intent is replaced by one of the other two with probability
``0.5 * temperature`` and each group dropped with probability ``0.2 * temperature``.
"""

from __future__ import annotations

import math

import numpy as np

from saatt_mj.hypotheses.base import GenerationResult, Scene
from saatt_mj.hypotheses.cues import connected_groups
from saatt_mj.params import Params, PlannerParams
from saatt_mj.types import INTENTS, Hypothesis, Observation

TREND_MPS = 0.1


def speed_trend(scene: Scene, ped_id: int) -> float:
    """Speed now minus speed at the start of the history (m/s); 0 if unseen."""
    first = None
    for o in scene.history:
        for p in o.pedestrians:
            if p.id == ped_id:
                first = p
                break
        if first is not None:
            break
    now = next((p for p in scene.obs.pedestrians if p.id == ped_id), None)
    if first is None or now is None:
        return 0.0
    return now.speed - first.speed


def still_groups(
    obs: Observation, still_speed_mps: float, group_distance_m: float
) -> list[list[int]]:
    """Connected groups (>= 2) of still pedestrians closer than ``group_distance_m``
    (the fixed-distance reading used before issue 13; kept for comparison)."""
    still = [p for p in obs.pedestrians if p.speed < still_speed_mps]
    links = [
        (pa.id, pb.id)
        for a, pa in enumerate(still)
        for pb in still[a + 1 :]
        if math.hypot(pa.x - pb.x, pa.y - pb.y) < group_distance_m
    ]
    return [list(c) for c in connected_groups([p.id for p in still], links)]


def _faces(yaw: float, frm: tuple[float, float], to: tuple[float, float], cos_limit: float) -> bool:
    """Whether a person at ``frm`` with body yaw ``yaw`` faces ``to`` within the angle."""
    dx, dy = to[0] - frm[0], to[1] - frm[1]
    d = math.hypot(dx, dy)
    if d < 1e-6:
        return True
    return (math.cos(yaw) * dx + math.sin(yaw) * dy) / d >= cos_limit


def facing_groups(obs: Observation, planner: PlannerParams) -> list[list[int]]:
    """Groups (>= 2 ids, sorted) of still pedestrians facing each other (module docstring)."""
    still = [p for p in obs.pedestrians if p.speed < planner.still_speed_mps]
    cos_limit = math.cos(math.radians(planner.group_facing_deg))
    where = {p.id: (p.x, p.y) for p in still}
    yaw = {p.id: p.yaw for p in still}
    links = []
    for a in range(len(still)):
        for b in range(a + 1, len(still)):
            i, j = still[a].id, still[b].id
            if math.dist(where[i], where[j]) > planner.group_pair_distance_m:
                continue
            if _faces(yaw[i], where[i], where[j], cos_limit) and _faces(
                yaw[j], where[j], where[i], cos_limit
            ):
                links.append((i, j))
    out = []
    for component in connected_groups([p.id for p in still], links):
        members = list(component)
        while len(members) >= 2:
            cx = sum(where[i][0] for i in members) / len(members)
            cy = sum(where[i][1] for i in members) / len(members)
            bound = 0.5 * planner.group_pair_distance_m + planner.group_size_growth_m * (
                len(members) - 2
            )
            worst, worst_score = None, 0.0
            for i in members:
                d = math.dist(where[i], (cx, cy))
                score = max(0.0, d - bound) + (
                    0.0 if _faces(yaw[i], where[i], (cx, cy), cos_limit) else 1.0
                )
                if score > worst_score:
                    worst, worst_score = i, score
            if worst is None:
                out.append(members)
                break
            members = [i for i in members if i != worst]
    return sorted(out)


def _rationale(intents: dict[int, str], groups: list[list[int]]) -> str:
    parts = [
        f"pedestrian {i} will {'keep its pace' if v == 'constant_velocity' else v}"
        for i, v in sorted(intents.items())
    ]
    if groups:
        parts.append(
            "pedestrians "
            + " and ".join("+".join(map(str, g)) for g in groups)
            + " are conversing, so I keep out of their space"
        )
    return ("; ".join(parts) + ".").capitalize() if parts else "Nobody is around."


class HeuristicSource:
    """Rule-based hypotheses (no model): deterministic base reading plus seeded variants."""

    name = "heuristic"
    model_id = "heuristic"

    def __init__(self, planner: PlannerParams | None = None) -> None:
        self.planner = planner or PlannerParams()

    def use_params(self, params: Params) -> None:
        """Read the run's planner parameters (still speed, grouping) instead of Table II's."""
        self.planner = params.planner

    def base_hypothesis(self, scene: Scene) -> Hypothesis:
        intents = {}
        for p in scene.obs.pedestrians:
            trend = speed_trend(scene, p.id)
            intents[p.id] = (
                "yield"
                if trend < -TREND_MPS
                else "rush"
                if trend > TREND_MPS
                else "constant_velocity"
            )
        groups = facing_groups(scene.obs, self.planner)
        return Hypothesis.make(intents, groups, _rationale(intents, groups))

    def generate(
        self, scene: Scene, k: int, temperature: float, rng: np.random.Generator
    ) -> GenerationResult:
        base = self.base_hypothesis(scene)
        out = [base]
        p_intent = min(1.0, 0.5 * temperature)
        p_group = min(1.0, 0.2 * temperature)
        for _ in range(max(0, k - 1)):
            intents = {}
            for pid, intent in base.intents:
                others = [i for i in INTENTS if i != intent]
                change = rng.random() < p_intent
                pick = str(others[int(rng.integers(len(others)))])
                intents[pid] = pick if change else intent
            groups = [list(g) for g in base.groups if rng.random() >= p_group]
            out.append(Hypothesis.make(intents, groups, _rationale(intents, groups)))
        distinct: dict[Hypothesis, int] = {}
        for h in out:
            distinct[h] = distinct.get(h, 0) + 1
        return GenerationResult(
            hypotheses=out,
            record={
                "source": self.name,
                "k": k,
                "temperature": temperature,
                "hypotheses": [{**h.to_dict(), "count": n} for h, n in distinct.items()],
            },
        )

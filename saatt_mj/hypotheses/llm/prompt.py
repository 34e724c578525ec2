"""The prompt: a fixed system prompt with few-shot examples, and a scene description.

The fixed part (system prompt and the few-shot turns) is identical for every call, so
its KV cache is computed once per process and reused (see :mod:`.engine`). The scene
part lists the wheelchair and, per visible pedestrian, what a person watching the scene
would judge intent from: position, velocity, speed trend over the history, whether it
stands still, which way it faces, how close it comes to the wheelchair's straight path
to the goal and when, and the distances between pedestrians.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from saatt_mj.hypotheses import cues as cues_mod
from saatt_mj.hypotheses.base import Scene
from saatt_mj.hypotheses.llm.grounding import Clause, rationale_clauses

PROMPT_VERSION = "saatt-llm-prompt-v4"
STILL_MPS = 0.1
TREND_WINDOW_S = 2.0


FACING_TOL_DEG = 45.0

SYSTEM = """You predict what pedestrians near a robotic wheelchair will do next, for its planner.
For every pedestrian P<i> choose one intent:
- "yield": the person slows down or stops to let the wheelchair pass first.
- "rush": the person speeds up to cross in front of the wheelchair before it arrives.
- "constant_velocity": the person keeps the current speed and direction (a person standing still stays still).
A social group is two or more people interacting, for example standing close and facing each other while they talk, or walking side by side. The wheelchair must not drive between members of a group. In "with" name the other member of the person's group, or "none".
Answer with JSON only, then one short sentence in "rationale"."""

# Few-shot examples: (scene text, answer). Written in the same format build_user_text uses.
FEW_SHOT: tuple[tuple[str, str], ...] = (
    (
        "Wheelchair W: at (5.0, 1.5), heading 90 deg, speed 1.2 m/s; goal (5.0, 8.5), 7.0 m ahead.\n"
        "P0: at (8.5, 5.0), walking 0.5 m/s toward -x, slowing down (0.9 to 0.5 m/s), "
        "facing W; 4.9 m from W, 3.5 m right of W's path; closest approach 1.3 m in 2.9 s.\n"
        "P1: at (1.0, 7.5), walking 1.1 m/s toward +x, speeding up (0.7 to 1.1 m/s), "
        "facing 0 deg, away from W; 7.2 m from W, 4.0 m left of W's path; closest approach 0.4 m in 4.0 s.\n"
        "Between pedestrians: P0-P1 7.9 m.",
        '{"P0":{"motion":"slowing down","intent":"yield","facing":"W","with":"none"},'
        '"P1":{"motion":"speeding up","intent":"rush","facing":"away","with":"none"},'
        '"rationale":"P0 slows down for W, and P1 hurries to cross first."}',
    ),
    (
        "Wheelchair W: at (3.0, 2.0), heading 60 deg, speed 1.5 m/s; goal (7.0, 9.0), 8.1 m ahead.\n"
        "P0: at (6.5, 6.0), walking 0.8 m/s toward -x, steady, facing 180 deg, away from W; "
        "5.3 m from W, 1.1 m right of W's path; closest approach 0.9 m in 3.1 s.",
        '{"P0":{"motion":"walking steady","intent":"constant_velocity","facing":"away","with":"none"},'
        '"rationale":"P0 walks on at a steady pace."}',
    ),
    (
        "Wheelchair W: at (2.0, 1.0), heading 80 deg, speed 0.8 m/s; goal (3.0, 9.0), 8.1 m ahead.\n"
        "P0: at (1.2, 4.6), standing still, facing P1 and W; 3.7 m from W, 1.2 m left of W's path; "
        "closest approach 1.2 m in 2.4 s.\n"
        "P1: at (3.6, 4.8), standing still, facing P0 and W; 4.1 m from W, 1.2 m right of W's path; "
        "closest approach 1.2 m in 2.6 s.\n"
        "Between pedestrians: P0-P1 2.4 m, facing each other.",
        '{"P0":{"motion":"still","intent":"constant_velocity","facing":"P1","with":"P1"},'
        '"P1":{"motion":"still","intent":"constant_velocity","facing":"P0","with":"P0"},'
        '"rationale":"P0 and P1 talk face to face, so W passes around them."}',
    ),
    (
        "Wheelchair W: at (4.0, 1.0), heading 95 deg, speed 0.9 m/s; goal (3.5, 9.0), 8.0 m ahead.\n"
        "P0: at (2.9, 5.2), standing still, facing 180 deg, away from W; 4.3 m from W, "
        "1.4 m left of W's path; closest approach 1.4 m in 2.8 s.\n"
        "P1: at (5.7, 5.0), standing still, facing 0 deg, away from W; 4.3 m from W, "
        "1.4 m right of W's path; closest approach 1.4 m in 2.7 s.\n"
        "Between pedestrians: P0-P1 2.8 m, back to back.",
        '{"P0":{"motion":"still","intent":"constant_velocity","facing":"away","with":"none"},'
        '"P1":{"motion":"still","intent":"constant_velocity","facing":"away","with":"none"},'
        '"rationale":"P0 and P1 stand back to back, so they are not a group."}',
    ),
)


@dataclass(frozen=True)
class Prompt:
    """The chat messages of one call; ``prefix_id`` names the fixed part (system + few-shot)."""

    system: str
    few_shot: tuple[tuple[str, str], ...]
    user: str
    cues: tuple[tuple[int, tuple[str, str]], ...] = ()
    version: str = PROMPT_VERSION
    listed: tuple[int, ...] | None = None  # ids the answer covers (None: every visible one)
    # per answered id, whom its "with" may name (None: any other answered id)
    partners: tuple[tuple[int, tuple[int, ...]], ...] | None = None
    # the grounded clauses the rationale may use (None: free text; see .grounding)
    clauses: tuple[Clause, ...] | None = None

    @property
    def prefix_id(self) -> str:
        h = hashlib.sha256()
        h.update(self.version.encode())
        h.update(self.system.encode())
        for q, a in self.few_shot:
            h.update(q.encode())
            h.update(a.encode())
        return h.hexdigest()[:16]

    def prefix_messages(self) -> list[dict[str, str]]:
        msgs = [{"role": "system", "content": self.system}]
        for q, a in self.few_shot:
            msgs.append({"role": "user", "content": q})
            msgs.append({"role": "assistant", "content": a})
        return msgs

    def messages(self) -> list[dict[str, str]]:
        return [*self.prefix_messages(), {"role": "user", "content": self.user}]

    def to_dict(self) -> dict[str, object]:
        d: dict[str, object] = {
            "version": self.version,
            "system": self.system,
            "few_shot": [list(x) for x in self.few_shot],
            "user": self.user,
            "cues": [[i, list(c)] for i, c in self.cues],
        }
        if self.listed is not None:
            d["listed"] = list(self.listed)
        if self.partners is not None:
            d["partners"] = [[i, list(j)] for i, j in self.partners]
        if self.clauses is not None:
            d["clauses"] = [c.to_list() for c in self.clauses]
        return d


def build_prompt(scene: Scene) -> Prompt:
    """The prompt for ``scene`` (deterministic: the same scene gives the same text)."""
    text, cues = scene_text_and_cues(scene)
    return Prompt(SYSTEM, FEW_SHOT, text, tuple(sorted(cues.items())))


# ------------------------------------------------------------------------ features
def _deg(angle_rad: float) -> int:
    return int(round(math.degrees(angle_rad))) % 360


def _fmt(x: float) -> str:
    v = round(float(x), 1)
    return f"{0.0 if v == 0 else v:.1f}"


def _direction_word(vx: float, vy: float) -> str:
    ang = math.degrees(math.atan2(vy, vx)) % 360.0
    names = ["+x", "+x+y", "+y", "-x+y", "-x", "-x-y", "-y", "+x-y"]
    return names[int(((ang + 22.5) % 360.0) // 45.0)]


def _faces(yaw: float, src: np.ndarray, dst: np.ndarray) -> bool:
    d = dst - src
    if float(np.hypot(*d)) < 1e-6:
        return False
    diff = math.atan2(d[1], d[0]) - yaw
    diff = (diff + math.pi) % (2 * math.pi) - math.pi
    return abs(math.degrees(diff)) <= FACING_TOL_DEG


# One geometry for the prompt and the cues (the trained prompt, the training labels and the
# rationale checker read the same numbers).
_speed_history = cues_mod.speed_history
closest_approach = cues_mod.closest_approach


def build_user_text(scene: Scene) -> str:
    """The scene part of the prompt (one line for W, one per pedestrian, one for pairs)."""
    return scene_text_and_cues(scene)[0]


def scene_text_and_cues(scene: Scene) -> tuple[str, dict[int, tuple[str, str]]]:
    """The scene text and, per pedestrian, its cues (motion, facing whom).

    The cues are forced into the answer, the motion just before the pedestrian's intent
    and the facing just before its group link (see
    :func:`saatt_mj.hypotheses.llm.schema.answer_schema`): a small model attends most to
    what it just read.
    """
    cues: dict[int, tuple[str, str]] = {}
    obs = scene.obs
    wc = obs.wheelchair
    goal = obs.goal_xy
    lines = [
        f"Wheelchair W: at ({_fmt(wc.x)}, {_fmt(wc.y)}), heading {_deg(wc.theta)} deg, "
        f"speed {_fmt(wc.v)} m/s; goal ({_fmt(goal[0])}, {_fmt(goal[1])}), "
        f"{_fmt(float(np.hypot(*(goal - wc.xy))))} m ahead."
    ]
    peds = sorted(obs.pedestrians, key=lambda p: p.id)
    if not peds:
        lines.append("No pedestrians are visible.")
    for p in peds:
        hist = _speed_history(scene, p.id)
        t_now = obs.t_s
        past = [s for t, s in hist if t >= t_now - TREND_WINDOW_S - 1e-9]
        s_then = past[0] if past else p.speed
        still = p.speed < STILL_MPS and all(
            s < STILL_MPS for _, s in hist[-int(TREND_WINDOW_S / scene.dt_s) - 1 :]
        )
        parts = [f"P{p.id}: at ({_fmt(p.x)}, {_fmt(p.y)})"]
        if still:
            parts.append("standing still")
            motion_cue = "still"
        elif p.speed < STILL_MPS:
            parts.append(f"stopping (was {_fmt(s_then)} m/s)")
            motion_cue = "stopping"
        else:
            motion = f"walking {_fmt(p.speed)} m/s toward {_direction_word(p.vx, p.vy)}"
            if p.speed - s_then > 0.1:
                motion += f", speeding up ({_fmt(s_then)} to {_fmt(p.speed)} m/s)"
                motion_cue = "speeding up"
            elif s_then - p.speed > 0.1:
                motion += f", slowing down ({_fmt(s_then)} to {_fmt(p.speed)} m/s)"
                motion_cue = "slowing down"
            else:
                motion += ", steady"
                motion_cue = "walking steady"
            parts.append(motion)
        facing_whom = [f"P{q.id}" for q in peds if q.id != p.id and _faces(p.yaw, p.xy, q.xy)]
        facing_cue = facing_whom[0] if facing_whom else ""
        if _faces(p.yaw, p.xy, wc.xy):
            facing_whom.append("W")
        facing_cue = facing_cue or ("W" if facing_whom else "away")
        cues[p.id] = (motion_cue, facing_cue)
        if facing_whom:
            face = "facing " + " and ".join(facing_whom)
        else:
            face = f"facing {_deg(p.yaw)} deg, away from W"
        parts.append(face)
        d_star, t_star, lateral, along = closest_approach(obs, p.xy, p.velocity)
        dist = float(np.hypot(*(p.xy - wc.xy)))
        side = "left of" if lateral > 0 else "right of"
        where = f"{_fmt(abs(lateral))} m {side} W's path" if along > 0 else "behind W"
        lines.append(
            ", ".join(parts)
            + f"; {_fmt(dist)} m from W, {where}; closest approach {_fmt(d_star)} m in {_fmt(t_star)} s."
        )
    if len(peds) > 1:
        pairs = []
        for i, a in enumerate(peds):
            for b in peds[i + 1 :]:
                d = float(np.hypot(*(a.xy - b.xy)))
                note = ""
                if _faces(a.yaw, a.xy, b.xy) and _faces(b.yaw, b.xy, a.xy):
                    note = ", facing each other"
                elif _faces(a.yaw + math.pi, a.xy, b.xy) and _faces(b.yaw + math.pi, b.xy, a.xy):
                    note = ", back to back"
                elif (
                    a.speed > STILL_MPS
                    and b.speed > STILL_MPS
                    and d < 2.0
                    and float(np.hypot(*(a.velocity - b.velocity))) < 0.3
                ):
                    note = ", walking side by side"
                pairs.append(f"P{a.id}-P{b.id} {_fmt(d)} m{note}")
        lines.append("Between pedestrians: " + "; ".join(pairs) + ".")
    return "\n".join(lines), cues


# ------------------------------------------------------------ the trained model's prompt
# v2: the reaction cue; pairs to 4.5 m. v3: the reaction's first event, on a course to meet
# W, within 20 s; "with" names only a partner of a listed pair. v4: group partners listed
# first. v5: groups listed whole, as units, even beyond the four nearest
TRAINED_PROMPT_VERSION = "saatt-llm-trained-prompt-v5"
MAX_LISTED = 4  # the nearest pedestrians described (plus their close neighbours)
MAX_LISTED_WITH_NEIGHBOURS = 6
MAX_FACED = 2  # faced pedestrians named per pedestrian


@dataclass(frozen=True)
class SceneBudget:
    """The longest scene text a trained adapter reads: ``max_tokens`` tokens as
    ``count(text)`` counts them (its manifest's ``max_scene_tokens``: the training
    scenes were at most that long; docs/training.md)."""

    max_tokens: int
    count: Callable[[str], int]


TRAINED_SYSTEM = (
    "Read the pedestrians near wheelchair W: intent and group of each, then one sentence."
)


def fresh_reaction(p: cues_mod.PedCue) -> bool:
    """Did ``p``'s reaction to W first show within ``cues.NEW_REACTION_S``? (SAATT's
    trigger calls the source for it: ``trigger.on_reaction_cue``, nav/saatt.py.)"""
    return bool(p.reaction) and p.reaction_age_s <= cues_mod.NEW_REACTION_S + 1e-9


def reacted_ahead(p: cues_mod.PedCue) -> bool:
    """Has ``p``'s reaction to W shown (``PedCue.reaction``, within the cue's memory)
    while it is still in front of W, or just now? Such a person's line tells the reader
    its intent; a steady walker's tells what leaving it out says too (constant
    velocity)."""
    return bool(p.reaction) and (p.ahead_of_w or fresh_reaction(p))


def listed_pedestrians(
    scene: Scene, cues: cues_mod.SceneCues | None = None, reactions_first: bool = True
) -> list[int]:
    """Ids the trained prompt describes, ascending, at most MAX_LISTED_WITH_NEIGHBOURS.

    Pedestrians come in *units*: a cluster of pedestrians linked by a group's relation
    (``cues.SceneCues.clusters``: face to face, walking together) is one unit, listed
    whole or not at all; anyone else is a unit of one. Units are taken nearest to W first
    (by their nearest member) while they fit, units of one only if they are among the
    MAX_LISTED singles chosen: with ``reactions_first``, those whose reaction to W shows
    while they are ahead of it (:func:`reacted_ahead`) nearest first, then the nearest of
    the others; without it (prompt v5, the training scenes' choice), the nearest. Then
    partners of listed pedestrians in other described pairs (back to back, side by side,
    walking toward each other) fill the places left, nearest pair first. So a conversing
    pair beyond the four nearest walkers of a crowd is still described, a pair is never
    described by halves, and the person whose reaction made SAATT call is described
    though four others are nearer (docs/reading.md).
    """
    c = cues or cues_mod.scene_cues(scene)
    dist = {i: p.dist_w_m for i, p in c.peds.items()}
    # a cluster too large for the prompt (a chain of linked walkers in a crowd) is no unit
    whole = [tuple(g) for g in c.clusters if len(g) <= MAX_LISTED_WITH_NEIGHBOURS]
    in_cluster = {i for g in whole for i in g}
    units = whole + [(i,) for i in c.peds if i not in in_cluster]
    units.sort(key=lambda u: (min(dist[i] for i in u), min(u)))
    singles = [u[0] for u in units if len(u) == 1]
    if reactions_first:
        singles.sort(key=lambda i: (not reacted_ahead(c.peds[i]), dist[i], i))
    chosen_singles = set(singles[:MAX_LISTED])
    chosen: list[int] = []
    for u in units:
        if len(chosen) + len(u) > MAX_LISTED_WITH_NEIGHBOURS:
            continue
        if len(u) == 1 and u[0] not in chosen_singles:
            continue
        chosen.extend(u)
    for pc in sorted(c.pairs, key=lambda q: (q.distance_m, q.a, q.b)):
        if len(chosen) >= MAX_LISTED_WITH_NEIGHBOURS:
            break
        if not pc.relation:
            continue
        if pc.a in chosen and pc.b not in chosen:
            chosen.append(pc.b)
        elif pc.b in chosen and pc.a not in chosen:
            chosen.append(pc.a)
    return sorted(chosen)


def listed_partners(c: cues_mod.SceneCues, listed: list[int]) -> dict[int, tuple[int, ...]]:
    """Per listed id, the listed ids it forms a listed pair with that shows a group's
    relation (the prompt's "Pairs:" line, ``cues.GROUP_RELATIONS``: face to face, walking
    together); ascending. The answer may link a pedestrian into a group only with these:
    a pair seen back to back, side by side or walking toward each other is not linked
    (no true group of the training scenes shows those, and the evaluation's false links
    were mostly such pairs; docs/training.md)."""
    lset = set(listed)
    out: dict[int, set[int]] = {i: set() for i in listed}
    for pc in c.pairs:
        if pc.relation in cues_mod.GROUP_RELATIONS and pc.a in lset and pc.b in lset:
            out[pc.a].add(pc.b)
            out[pc.b].add(pc.a)
    return {i: tuple(sorted(js)) for i, js in out.items()}


def _trained_faces(p: cues_mod.PedCue, listed: set[int]) -> list[str]:
    """Whom ``p`` faces, for the trained prompt: up to MAX_FACED listed pedestrians,
    nearest first, then W."""
    return [f for f in p.faces if f != "W" and int(f[1:]) in listed][:MAX_FACED] + (
        ["W"] if p.faces_w else []
    )


def _trained_ped_line(p: cues_mod.PedCue, listed: set[int]) -> str:
    """One pedestrian, compactly: motion, its reaction to W (``cues.REACTIONS``: "gave way
    to W", "sped up ahead of W"), facing, W-relative place, closest approach."""
    if p.motion == "still":
        parts = [f"P{p.id}: still"]
    elif p.motion == "stopping":
        parts = [f"P{p.id}: stopping (was {_fmt(p.speed_then_mps)} m/s)"]
        parts.append("W ahead" if p.w_ahead else "W behind")
    else:
        motion = f"P{p.id}: walking {_fmt(p.speed_mps)} m/s"
        if p.motion == "walking steady":
            motion += ", steady"
        else:
            motion += f", {p.motion} ({_fmt(p.speed_then_mps)} to {_fmt(p.speed_mps)})"
        parts = [motion, "W ahead" if p.w_ahead else "W behind"]
    if p.reaction:
        parts.append(cues_mod.REACTION_PHRASES[p.reaction])
    whom = _trained_faces(p, listed)
    if whom and not p.walking:
        parts.append("facing " + " and ".join(whom))
    side = "left" if p.lateral_m > 0 else "right"
    where = f"{_fmt(abs(p.lateral_m))} m {side}" if p.ahead_of_w else "behind W"
    line = ", ".join(parts) + f"; {_fmt(p.dist_w_m)} m away, {where}"
    if p.walking:
        line += f"; closest {_fmt(p.approach_m)} m in {_fmt(p.approach_s)} s"
        if p.heads_for_path:
            line += ", heads for W's path"
    return line + "."


def trained_scene_text(
    scene: Scene,
    c: cues_mod.SceneCues | None = None,
    budget: SceneBudget | None = None,
    reactions_first: bool = True,
) -> tuple[str, dict[int, tuple[str, str | None]], list[int], dict[int, tuple[int, ...]]]:
    """(scene text, cues of the listed pedestrians, listed ids, their pair partners
    (:func:`listed_partners`)) for the trained prompt.

    The text grows with the pedestrians that matter (the nearest, those whose reaction
    shows, their neighbours; :func:`listed_pedestrians` with ``reactions_first``) and the
    pairs among them closer than ``cues.GROUP_DISTANCE_M``, not with all pairs. With a
    ``budget``, people are left out until the text fits it (:func:`_trimmed`), down to
    one unit.
    """
    c = c if c is not None else cues_mod.scene_cues(scene)
    listed = listed_pedestrians(scene, c, reactions_first)
    out = _trained_text(scene, c, listed)
    while budget is not None and budget.count(out[0]) > budget.max_tokens:
        fewer = _trimmed(c, listed)
        if not fewer:  # one unit is left: it is described, whatever its length
            break
        listed = fewer
        out = _trained_text(scene, c, listed)
    return out


def _trimmed(c: cues_mod.SceneCues, listed: list[int]) -> list[int]:
    """``listed`` less one unit: of the people not in a group's cluster listed whole, the
    farthest one without a reaction cue, then the farthest whose reaction is older than
    ``cues.NEW_REACTION_S``, then the farthest whose reaction is new (:func:`fresh_reaction`:
    SAATT called for it); else the farthest such cluster. A group's members stay
    described together (their bubble is the planner's to keep); someone whose reaction
    to W shows stays before someone whose does not, a new reaction before an old one;
    the nearest stay longest."""
    lset = set(listed)
    groups = [tuple(g) for g in c.clusters if len(g) > 1 and set(g) <= lset]
    in_group = {i for g in groups for i in g}
    dist = {i: c.peds[i].dist_w_m for i in listed}
    singles = [i for i in listed if i not in in_group]

    def keep_rank(i: int) -> int:  # the higher, the sooner left out
        p = c.peds[i]
        return 0 if fresh_reaction(p) else 1 if p.reaction else 2

    if singles:
        drop: tuple[int, ...] = (max(singles, key=lambda i: (keep_rank(i), dist[i], i)),)
    else:
        drop = max(groups, key=lambda g: (min(dist[i] for i in g), g))
    return [i for i in listed if i not in drop]


def _trained_text(
    scene: Scene, c: cues_mod.SceneCues, listed: list[int]
) -> tuple[str, dict[int, tuple[str, str | None]], list[int], dict[int, tuple[int, ...]]]:
    """:func:`trained_scene_text` for the pedestrians ``listed``."""
    obs = scene.obs
    wc = obs.wheelchair
    goal = obs.goal_xy
    lines = [f"W: {_fmt(wc.v)} m/s, goal {_fmt(float(np.hypot(*(goal - wc.xy))))} m ahead."]
    lset = set(listed)
    if not listed:
        lines.append("No pedestrians are visible.")
    out_cues: dict[int, tuple[str, str | None]] = {}
    for i in listed:
        p = c.peds[i]
        lines.append(_trained_ped_line(p, lset))
        out_cues[i] = (p.motion, None)  # the motion is forced before the intent
    pairs = [pc for pc in c.pairs if pc.a in lset and pc.b in lset and pc.relation]
    if pairs:
        lines.append(
            "Pairs: "
            + "; ".join(
                f"P{pc.a}-P{pc.b} {_fmt(pc.distance_m)} m"
                + (f" {pc.relation}" if pc.relation else "")
                for pc in pairs
            )
            + "."
        )
    rest = [p for i, p in c.peds.items() if i not in lset]
    if rest:
        nearest = min(p.dist_w_m for p in rest)
        lines.append(f"{len(rest)} more, {_fmt(nearest)} m or farther.")
    return "\n".join(lines), out_cues, listed, listed_partners(c, listed)


def build_trained_prompt(scene: Scene, budget: SceneBudget | None = None) -> Prompt:
    """The trained model's prompt: its system prompt, no few-shot turns, the scene
    (within ``budget``, see :func:`trained_scene_text`)."""
    scene_cues = cues_mod.scene_cues(scene)
    text, cues, listed, partners = trained_scene_text(scene, scene_cues, budget)
    clauses = rationale_clauses(scene_cues, listed, scene)
    return Prompt(
        TRAINED_SYSTEM,
        (),
        text,
        tuple(sorted(cues.items())),
        version=TRAINED_PROMPT_VERSION,
        listed=tuple(listed),
        partners=tuple(sorted(partners.items())),
        clauses=clauses,
    )

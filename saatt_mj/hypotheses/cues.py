"""Observable cues of a scene: what a person watching it can see, per pedestrian and pair.

One module, used by the trained model's prompt (:mod:`saatt_mj.hypotheses.llm.prompt`),
by the training-scene generator's rationales (:mod:`saatt_mj.training`) and by the
rationale checker (``saatt_mj.metrics``), so a rationale is composed from, and checked
against, the same facts. Everything here is computed from the observation and its
history only (never from the layout's true intents or groups).

Per pedestrian (:class:`PedCue`): the motion (``MOTIONS``), whom it faces, its distance
from the wheelchair W, which side of W's straight path to the goal it is on, whether W
is ahead of it (in its walking direction), and the closest approach if W drives that
path at max(v, 1.5 m/s) and the pedestrian keeps its velocity. A person W touched while
walking, within ``TOUCH_HOLD_S``, shows its motion and speed from just before the touch
(:func:`own_gait`): the chair's push is W's doing, not the person's gait.

Per pedestrian, from the longer ``Scene.memory`` (the last ``MEMORY_S``), its reaction to
W (``REACTIONS``): ``gave way`` when, walking with W ahead of it, near W once it changed
speed (``REACT_NEAR_M``) and on a course to meet W (``COURSE_M``, ``COURSE_S``), it slowed to
at most half its speed within ``REACTION_LAG_S``; ``sped up`` when, so placed, it sped up
by a quarter or more within that time after walking steadily (within 10 %) for as long
before (starting from a standstill, or picking up again after a stop or a slow-down, is
neither; in the first lags seen, the oldest frame stands for "before"). The first such
event counts. A reader who saw it knows what the person did
even after it walks on.

Per pair (:class:`PairCue`): the centre distance and the relation (``RELATIONS``):

* ``face to face``: both still, each facing the other (within ``GROUP_FACING_TOL_DEG``),
  and neither walked within the memory (two walkers who stopped, say to let W pass, and
  happen to face each other are not standing in conversation), or the two walked
  together within it (:func:`walked_together`: a group that arrived and turned to talk;
  v6.3);
* ``walking together``: both walking abreast (centres closer than ``WALK_ABREAST_M``, at
  most ``ABREAST_ALONG_M`` apart along their mean walking direction), similar velocity; two
  walkers one behind the other, or diagonally apart, who merely share a heading are not
  (v6.2: crowds hold many such pairs, and they are rarely groups); nor, in
  :func:`scene_cues`, two seen walking apart within ``WALK_TOGETHER_S`` (strangers whose
  ways cross walk abreast for a moment; stop 35, not in the training scenes);
* ``walking toward each other``: both walking, each facing the other;
* ``back to back``: each facing away from the other;
* ``side by side``: both still, close, facing the same way;
* ``""``: none of these.

Rationale vocabulary (:data:`MOTION_PHRASES`, :data:`RELATION_PHRASES`): the phrases a
trained rationale uses for each cue. A checker maps a phrase found next to a pedestrian
name back to the cue and compares it with :func:`scene_cues` of the same scene.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from saatt_mj.types import Observation, PedestrianState

if TYPE_CHECKING:
    from saatt_mj.hypotheses.base import Scene

STILL_MPS = 0.1  # below this a pedestrian is not walking (m/s)
TREND_WINDOW_S = 2.0  # speed trend: now against this long ago (s)
TREND_MPS = 0.1  # a speed change above this is a trend (m/s)
PLAN_SPEED_MPS = 1.5  # v_nom (Table II): the speed W is taken to drive its path at
HORIZON_S = 10.0  # closest approach is looked for within this time (s)
FACING_TOL_DEG = 45.0  # "faces X": X within this angle of the body yaw
GROUP_FACING_TOL_DEG = 60.0  # members of a circle of 3-4 face the centre, not each other
GROUP_DISTANCE_M = 4.5  # pairs farther apart than this are not described
SIDE_BY_SIDE_M = 2.0  # side by side (both still): closer than this (m)
SAME_VELOCITY_MPS = 0.3  # walking together: velocity difference below this (m/s)
WALK_ABREAST_M = 1.5  # walking together: centres closer than this (m) ...
ABREAST_ALONG_M = 0.6  # ... and at most this far apart along the walking direction (m)
WALK_TOGETHER_S = 3.0  # ... and not seen walking apart within this long (s; scene_cues)
COURSE_M = 1.5  # "heads for W's path": closest approach below this (m) ...
COURSE_S = 6.0  # ... within this time (s)
MEMORY_S = 20.0  # the reaction cue looks back this far (s)
REACTION_LAG_S = 1.0  # a reaction: the speed now against this long before (s)
NEW_REACTION_S = 2.0 * REACTION_LAG_S  # a first reaction seen this recently is new (s)
REACT_NEAR_M = 4.0  # ... with W ahead, and closer than this after the change (centres, m)
REACT_FROM_MPS = 0.3  # ... and the pedestrian walking at least this fast before
GAVE_WAY_SHARE = 0.5  # gave way: the speed fell to at most this share
SPED_UP_SHARE = 1.25  # sped up: the speed rose to at least this share ...
STEADY_SHARE = 0.1  # ... after a lag in which the speed changed by at most this share
W_RADIUS_M = 0.4  # the chair's footprint radius (``EnvironmentParams.r_wc_m``'s default, m)
TOUCH_MARGIN_M = 0.1  # a person this close to W's footprint is touching it (clearance, m)
TOUCH_HOLD_S = 3.0  # a walker W touched this recently is read by its gait before the touch (s)

MOTIONS: tuple[str, ...] = ("still", "stopping", "slowing down", "speeding up", "walking steady")
RELATIONS: tuple[str, ...] = (
    "face to face",
    "walking together",
    "walking toward each other",
    "back to back",
    "side by side",
)
# motion cue -> the phrase a rationale uses ("P3 slows down ...")
MOTION_PHRASES: dict[str, str] = {
    "still": "stands still",
    "stopping": "stops",
    "slowing down": "slows down",
    "speeding up": "speeds up",
    "walking steady": "walks on steadily",
}
# pair relation -> the phrase a rationale uses ("P0 and P1 stand face to face ...")
RELATION_PHRASES: dict[str, str] = {
    "face to face": "stand face to face",
    "walking together": "walk together",
    "walking toward each other": "walk toward each other",
    "back to back": "stand back to back",
    "side by side": "stand side by side",
}
GROUP_RELATIONS = ("face to face", "walking together")  # relations a social group shows
REACTIONS: tuple[str, ...] = ("gave way", "sped up")
# reaction cue -> the phrase a rationale uses ("P0 gave way to W ...")
REACTION_PHRASES: dict[str, str] = {"gave way": "gave way to W", "sped up": "sped up ahead of W"}


@dataclass(frozen=True)
class PedCue:
    """What can be seen of one pedestrian (metres, seconds, m/s)."""

    id: int
    xy: tuple[float, float]
    speed_mps: float
    speed_then_mps: float  # TREND_WINDOW_S ago (or the oldest seen)
    motion: str  # one of MOTIONS
    direction: str  # walking direction word (+x, -x+y, ...) or "" when still
    faces: tuple[str, ...]  # "P<i>" of pedestrians it faces (nearest first), then "W"
    facing_deg: int  # body yaw, degrees in [0, 360)
    dist_w_m: float
    lateral_m: float  # left of W's path > 0
    ahead_of_w: bool  # in front of W along its path
    w_ahead: bool  # W is in front of the pedestrian (in its walking direction)
    approach_m: float  # closest approach to W driving its path
    approach_s: float
    reaction: str = ""  # one of REACTIONS (seen within MEMORY_S), or ""
    reaction_age_s: float = math.inf  # how long ago ``reaction`` first showed (s)
    settled: bool = True  # did not walk (REACT_FROM_MPS or faster) within MEMORY_S
    touched: bool = False  # motion and speed are its gait before W's touch (own_gait)

    @property
    def walking(self) -> bool:
        return self.motion not in ("still", "stopping")

    @property
    def faces_w(self) -> bool:
        return "W" in self.faces

    @property
    def heads_for_path(self) -> bool:
        """Walking and coming within COURSE_M of W within COURSE_S."""
        return self.walking and self.approach_m < COURSE_M and self.approach_s < COURSE_S

    @property
    def facing_cue(self) -> str:
        """The first pedestrian it faces, else "W", else "away" (the schema's cue)."""
        return self.faces[0] if self.faces else "away"


@dataclass(frozen=True)
class PairCue:
    """Two pedestrians (ids a < b): centre distance (m) and relation (RELATIONS or "")."""

    a: int
    b: int
    distance_m: float
    relation: str


@dataclass(frozen=True)
class SceneCues:
    """All cues of one scene, pedestrians by id."""

    peds: dict[int, PedCue]
    pairs: tuple[PairCue, ...]
    clusters: tuple[tuple[int, ...], ...] = field(default=())  # linked by GROUP_RELATIONS

    def pair(self, a: int, b: int) -> PairCue | None:
        lo, hi = min(a, b), max(a, b)
        return next((p for p in self.pairs if p.a == lo and p.b == hi), None)


# ------------------------------------------------------------------------ geometry
def faces(yaw: float, src: np.ndarray, dst: np.ndarray, tol_deg: float = FACING_TOL_DEG) -> bool:
    """Whether a body at ``src`` with yaw ``yaw`` (rad) faces ``dst`` within ``tol_deg``."""
    d = dst - src
    if float(np.hypot(*d)) < 1e-6:
        return False
    diff = math.atan2(d[1], d[0]) - yaw
    diff = (diff + math.pi) % (2 * math.pi) - math.pi
    return abs(math.degrees(diff)) <= tol_deg


def direction_word(vx: float, vy: float) -> str:
    """Compass-like word of a direction: +x, +x+y, +y, -x+y, -x, -x-y, -y, +x-y."""
    ang = math.degrees(math.atan2(vy, vx)) % 360.0
    names = ["+x", "+x+y", "+y", "-x+y", "-x", "-x-y", "-y", "+x-y"]
    return names[int(((ang + 22.5) % 360.0) // 45.0)]


def speed_history(scene: Scene, ped_id: int) -> list[tuple[float, float]]:
    """(t_s, speed) of ``ped_id`` over the history window, oldest first."""
    out = []
    for obs in scene.history or (scene.obs,):
        for p in obs.pedestrians:
            if p.id == ped_id:
                out.append((obs.t_s, p.speed))
    return out


def closest_approach(
    obs: Observation, ped_xy: np.ndarray, ped_vel: np.ndarray
) -> tuple[float, float, float, float]:
    """(distance m, time s, lateral offset m (left > 0), along-path m) of a pedestrian.

    The wheelchair is taken to drive straight to its goal at ``max(v, v_nom)``; the
    pedestrian keeps its velocity. The time is limited to ``[0, HORIZON_S]``.
    """
    wc = obs.wheelchair
    p0 = wc.xy
    to_goal = obs.goal_xy - p0
    dist_goal = float(np.hypot(*to_goal))
    u = (
        to_goal / dist_goal
        if dist_goal > 1e-6
        else np.array([math.cos(wc.theta), math.sin(wc.theta)])
    )
    v_plan = max(wc.v, PLAN_SPEED_MPS)
    rel_p = ped_xy - p0
    rel_v = ped_vel - u * v_plan
    vv = float(rel_v @ rel_v)
    t_star = 0.0 if vv < 1e-9 else float(np.clip(-(rel_p @ rel_v) / vv, 0.0, HORIZON_S))
    # the wheelchair stops at its goal
    t_goal = dist_goal / v_plan if v_plan > 0 else 0.0
    if t_star > t_goal:
        ts = np.linspace(0.0, HORIZON_S, 101)
        wc_path = p0[None, :] + u[None, :] * np.minimum(ts, t_goal)[:, None] * v_plan
        ped_path = ped_xy[None, :] + ped_vel[None, :] * ts[:, None]
        d = np.hypot(*(ped_path - wc_path).T)
        i = int(np.argmin(d))
        d_star, t_star = float(d[i]), float(ts[i])
    else:
        d_star = float(np.hypot(*(rel_p + rel_v * t_star)))
    lateral = float(u[0] * rel_p[1] - u[1] * rel_p[0])
    along = float(rel_p @ u)
    return d_star, t_star, lateral, along


def touches_w(obs: Observation, p: PedestrianState) -> bool:
    """Whether ``p`` is within ``TOUCH_MARGIN_M`` of W's footprint in ``obs``."""
    w = obs.wheelchair
    return math.hypot(p.x - w.x, p.y - w.y) < W_RADIUS_M + p.radius_m + TOUCH_MARGIN_M


def own_gait(scene: Scene, p: PedestrianState) -> tuple[str, float, float, bool]:
    """(motion cue, speed ``TREND_WINDOW_S`` before, speed, touched) of ``p``'s own gait.

    A person W touched within the last ``TOUCH_HOLD_S`` while walking is read as it walked
    just before that touch began (``touched`` True): in MuJoCo the chair shoves the body
    and it then drifts back to its path (docs/physics.md), so its speed says what W did,
    not what the person does. A person that was still or stopping before the touch (a
    yielder W drove into), touching W since the first frame seen, or never touched, is
    read as it is now.
    """
    frames = scene.memory or scene.history or (scene.obs,)
    hold = int(round(TOUCH_HOLD_S / scene.dt_s))

    def state(k: int) -> PedestrianState | None:
        return next((x for x in frames[k].pedestrians if x.id == p.id), None)

    def touched(k: int) -> bool:
        q = state(k)
        return q is not None and touches_w(frames[k], q)

    recent = range(len(frames) - 1, max(-1, len(frames) - 2 - hold), -1)
    first = next((k for k in recent if touched(k)), None)
    if first is not None:
        while first > 0 and touched(first - 1):
            first -= 1
        q = state(first - 1) if first > 0 else None
        if q is not None:
            n_hist = max(1, len(scene.history))
            before = replace(
                scene,
                obs=frames[first - 1],
                history=tuple(frames[max(0, first - n_hist) : first]),
                memory=tuple(frames[:first]),
            )
            motion, s_then = motion_cue(before, q)
            if motion not in ("still", "stopping"):  # a stopped person has no walk to hide
                return motion, s_then, float(q.speed), True
    motion, s_then = motion_cue(scene, p)
    return motion, s_then, float(p.speed), False


def reaction_cues(scene: Scene) -> dict[int, str]:
    """The first reaction (``REACTIONS``) of each pedestrian seen in ``scene.memory``
    (else ``scene.history``), by id; pedestrians without one are left out
    (:func:`timed_reactions` without the times)."""
    return {pid: kind for pid, (kind, _) in timed_reactions(scene).items()}


def timed_reactions(scene: Scene) -> dict[int, tuple[str, float]]:
    """Per pedestrian with a reaction cue: (the first reaction, ``REACTIONS``; how long
    ago it showed, s: the age of the frame it was first seen in).

    A reaction is a change of speed while the person was on a course to meet W (within
    ``COURSE_M`` and ``COURSE_S``, W driving its path) with W near and ahead of it; a
    person who only stops at the end of its own way is not reacting. The first reaction
    counts: a yielder picking up again after giving way, or a rusher slowing once past,
    is walking on, not reacting anew. Nor is a person W touched (within
    ``TOUCH_MARGIN_M`` of its footprint) in the two lags before: a push changes the
    speed (in MuJoCo the chair shoves the body), and that is W's doing, not a reaction.
    """
    frames = scene.memory or scene.history or (scene.obs,)
    lag = max(1, int(round(REACTION_LAG_S / scene.dt_s)))
    states = [{p.id: p for p in o.pedestrians} for o in frames]
    last_touch: dict[int, int] = {}  # per id, the latest frame (<= j) it touched W

    def note_touches(k: int) -> None:
        for p in frames[k].pedestrians:
            if touches_w(frames[k], p):
                last_touch[p.id] = k

    for k in range(min(lag, len(frames))):
        note_touches(k)
    out: dict[int, tuple[str, float]] = {}
    for j in range(lag, len(states)):
        note_touches(j)
        now, then = states[j], states[j - lag]
        # the oldest frame stands in for "before" in the first lags seen: a person already
        # walking then shows no stop or slow-down that a speed-up could be picking up from
        before = states[max(0, j - 2 * lag)]
        obs_then = frames[j - lag]
        w_then = obs_then.wheelchair.xy
        for pid, p in now.items():
            q = then.get(pid)
            if pid in out or q is None or q.speed < REACT_FROM_MPS:
                continue
            if pid in last_touch and last_touch[pid] >= j - 2 * lag:
                continue
            # W ahead of the person before the change, and near it once changed (a rusher
            # reacts to W 3.7 m off and closes ~2 m in the lag: "near" 1 s before missed it)
            rel = w_then - q.xy
            near = math.hypot(p.x - frames[j].wheelchair.x, p.y - frames[j].wheelchair.y)
            if near > REACT_NEAR_M or float(rel @ q.velocity) <= 0.0:
                continue
            if p.speed <= GAVE_WAY_SHARE * q.speed:
                kind = "gave way"
            elif p.speed >= SPED_UP_SHARE * q.speed:
                # walking steadily before (not picking up again after a stop or a slow-down)
                b = before.get(pid)
                if (
                    b is None
                    or b.speed < REACT_FROM_MPS
                    or abs(q.speed - b.speed) > STEADY_SHARE * b.speed
                ):
                    continue
                kind = "sped up"
            else:
                continue
            d_m, t_s, _, _ = closest_approach(obs_then, q.xy, q.velocity)
            if d_m < COURSE_M and t_s < COURSE_S:
                out[pid] = (kind, (len(frames) - 1 - j) * scene.dt_s)
    return out


# ---------------------------------------------------------------------------- cues
def motion_cue(scene: Scene, p: PedestrianState) -> tuple[str, float]:
    """(motion cue, speed TREND_WINDOW_S ago) of pedestrian ``p`` in ``scene``."""
    hist = speed_history(scene, p.id)
    t_now = scene.obs.t_s
    past = [s for t, s in hist if t >= t_now - TREND_WINDOW_S - 1e-9]
    s_then = past[0] if past else p.speed
    still = p.speed < STILL_MPS and all(
        s < STILL_MPS for _, s in hist[-int(TREND_WINDOW_S / scene.dt_s) - 1 :]
    )
    if still:
        return "still", s_then
    if p.speed < STILL_MPS:
        return "stopping", s_then
    if p.speed - s_then > TREND_MPS:
        return "speeding up", s_then
    if s_then - p.speed > TREND_MPS:
        return "slowing down", s_then
    return "walking steady", s_then


def walking_abreast(a: PedestrianState, b: PedestrianState) -> bool:
    """Side by side while walking: centres closer than ``WALK_ABREAST_M`` and at most
    ``ABREAST_ALONG_M`` apart along the pair's mean velocity (walking groups go abreast;
    one walker behind another is a file of strangers as often as a pair)."""
    rel = b.xy - a.xy
    if float(np.hypot(*rel)) >= WALK_ABREAST_M:
        return False
    mean_v = (a.velocity + b.velocity) / 2.0
    speed = float(np.hypot(*mean_v))
    if speed < 1e-9:
        return False
    return abs(float(rel @ mean_v)) / speed <= ABREAST_ALONG_M


def pair_relation(
    a: PedestrianState, b: PedestrianState, motion_a: str, motion_b: str, settled: bool = True
) -> str:
    """The relation of two pedestrians (one of RELATIONS, or ""); ``settled``: neither
    walked within the memory (``PedCue.settled``)."""
    d = float(np.hypot(*(a.xy - b.xy)))
    walk_a = motion_a not in ("still", "stopping")
    walk_b = motion_b not in ("still", "stopping")
    if walk_a and walk_b:
        if _abreast_alike(a, b):
            return "walking together"
        if faces(a.yaw, a.xy, b.xy) and faces(b.yaw, b.xy, a.xy):
            return "walking toward each other"
        return ""
    if walk_a or walk_b:
        return ""
    tol = GROUP_FACING_TOL_DEG
    if faces(a.yaw, a.xy, b.xy, tol) and faces(b.yaw, b.xy, a.xy, tol):
        return "face to face" if settled else ""
    if faces(a.yaw + math.pi, a.xy, b.xy) and faces(b.yaw + math.pi, b.xy, a.xy):
        return "back to back"
    same_way = abs(((a.yaw - b.yaw) + math.pi) % (2 * math.pi) - math.pi) < math.radians(45.0)
    if d < SIDE_BY_SIDE_M and same_way:
        return "side by side"
    return ""


def _walking_pair(o: Observation, a: int, b: int) -> tuple[PedestrianState, PedestrianState] | None:
    """``a`` and ``b`` in observation ``o`` if both are seen there walking, else None."""
    pa = pb = None
    for p in o.pedestrians:
        if p.id == a:
            pa = p
        elif p.id == b:
            pb = p
    if pa is None or pb is None or pa.speed < STILL_MPS or pb.speed < STILL_MPS:
        return None
    return pa, pb


def _abreast_alike(pa: PedestrianState, pb: PedestrianState) -> bool:
    """Walking together at one moment: abreast, velocities within SAME_VELOCITY_MPS."""
    return (
        walking_abreast(pa, pb)
        and float(np.hypot(*(pa.velocity - pb.velocity))) < SAME_VELOCITY_MPS
    )


def walked_together(scene: Scene, a: int, b: int) -> bool:
    """Whether pedestrians ``a`` and ``b`` were seen walking together (abreast, at a
    similar velocity, both walking) at some moment of the memory (or the history)."""
    for o in scene.memory or scene.history or ():
        pair = _walking_pair(o, a, b)
        if pair is not None and _abreast_alike(*pair):
            return True
    return False


def walked_apart(scene: Scene, a: int, b: int, within_s: float = WALK_TOGETHER_S) -> bool:
    """Whether ``a`` and ``b`` were seen both walking but not together within the last
    ``within_s`` of the memory (or the history): two strangers whose ways cross walk
    abreast for a moment; a walking group walks so all along (in the training scenes
    every pair seen walking together that long is a true group)."""
    frames = scene.memory or scene.history or ()
    n = int(round(within_s / scene.dt_s))
    for o in frames[-n - 1 :]:
        pair = _walking_pair(o, a, b)
        if pair is not None and not _abreast_alike(*pair):
            return True
    return False


def connected_groups(ids: list[int], links: list[tuple[int, int]]) -> tuple[tuple[int, ...], ...]:
    """The connected components (>= 2 ids, each sorted, sorted) of ``ids`` under ``links``."""
    parent = {i: i for i in ids}

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for a, b in links:
        parent[find(a)] = find(b)
    comps: dict[int, list[int]] = {}
    for i in ids:
        comps.setdefault(find(i), []).append(i)
    return tuple(sorted(tuple(sorted(c)) for c in comps.values() if len(c) >= 2))


def scene_cues(scene: Scene, apart_s: float = WALK_TOGETHER_S) -> SceneCues:
    """Every visible pedestrian's cues and the cues of pairs closer than GROUP_DISTANCE_M.

    A pair walking together now is shown so only if not seen walking apart within
    ``apart_s`` (:func:`walked_apart`); 0 shows every pair abreast now (the committed
    adapters' training scenes, ``training.dataset.label_scene``)."""
    obs = scene.obs
    wc = obs.wheelchair
    peds = sorted(obs.pedestrians, key=lambda p: p.id)
    reactions = timed_reactions(scene)
    walked = {
        p.id
        for o in (scene.memory or scene.history or ())
        for p in o.pedestrians
        if p.speed >= REACT_FROM_MPS
    }
    out: dict[int, PedCue] = {}
    for p in peds:
        motion, s_then, speed, touched = own_gait(scene, p)
        faced = [q for q in peds if q.id != p.id and faces(p.yaw, p.xy, q.xy)]
        faced.sort(key=lambda q: (float(np.hypot(*(q.xy - p.xy))), q.id))
        whom = [f"P{q.id}" for q in faced]
        if faces(p.yaw, p.xy, wc.xy):
            whom.append("W")
        d_star, t_star, lateral, along = closest_approach(obs, p.xy, p.velocity)
        rel = wc.xy - p.xy
        walking = motion not in ("still", "stopping")
        heading = p.velocity if p.speed > 1e-6 else np.array([math.cos(p.yaw), math.sin(p.yaw)])
        out[p.id] = PedCue(
            id=p.id,
            xy=(float(p.x), float(p.y)),
            speed_mps=speed,
            speed_then_mps=float(s_then),
            motion=motion,
            direction=direction_word(p.vx, p.vy) if walking else "",
            faces=tuple(whom),
            facing_deg=int(round(math.degrees(p.yaw))) % 360,
            dist_w_m=float(np.hypot(*rel)),
            lateral_m=lateral,
            ahead_of_w=along > 0,
            w_ahead=float(rel @ heading) > 0.0,
            approach_m=d_star,
            approach_s=t_star,
            reaction=reactions[p.id][0] if p.id in reactions else "",
            reaction_age_s=reactions[p.id][1] if p.id in reactions else math.inf,
            settled=p.id not in walked and p.speed < REACT_FROM_MPS,
            touched=touched,
        )
    pairs = []
    for i, a in enumerate(peds):
        for b in peds[i + 1 :]:
            d = float(np.hypot(*(a.xy - b.xy)))
            if d > GROUP_DISTANCE_M:
                continue
            settled = out[a.id].settled and out[b.id].settled
            rel = pair_relation(a, b, out[a.id].motion, out[b.id].motion, settled)
            if (
                rel == "walking together"
                and apart_s > 0
                and walked_apart(scene, a.id, b.id, apart_s)
            ):
                rel = ""  # strangers whose ways cross, abreast for a moment
            still = {out[a.id].motion, out[b.id].motion} <= {"still", "stopping"}
            if not rel and not settled and still and walked_together(scene, a.id, b.id):
                rel = pair_relation(a, b, out[a.id].motion, out[b.id].motion, True)
            pairs.append(PairCue(a.id, b.id, d, rel))
    links = [(p.a, p.b) for p in pairs if p.relation in GROUP_RELATIONS]
    clusters = connected_groups([p.id for p in peds], links)
    return SceneCues(out, tuple(pairs), clusters)

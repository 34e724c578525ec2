"""SAATT Nav (Algorithm 1) and its Ablation.

SAATT: the trigger policy (Eqs. 1-3; beyond the paper, also a pedestrian's first reaction
cue for a source that reads the cues, ``trigger.on_reaction_cue``) asks the hypothesis
source for k hypotheses; every step each distinct hypothesis is rolled out and scored
(Eqs. 4-7); the best one drives
the rule planner (Eq. 8 thresholds per intent, lateral steering under rush, bubble
detour around its groups, Eq. 9); pure pursuit turns the waypoint into a command.
Ablation: the same planner with every pedestrian constant velocity, no hypotheses, no
lateral steering, no detour; the safety stop at d_stop stays.
Both notice when the chair is stuck and back off before planning again
(:mod:`saatt_mj.nav.progress`; beyond the paper, ``params.recovery``).
"""

from __future__ import annotations

import math
from collections import deque
from itertools import islice

import numpy as np

from saatt_mj.hypotheses.base import HypothesisSource, Scene, check_result
from saatt_mj.hypotheses.cues import (
    MEMORY_S,
    NEW_REACTION_S,
    REACTION_LAG_S,
    reaction_cues,
    timed_reactions,
)
from saatt_mj.nav.planner import Bubble, make_bubble, rule_plan
from saatt_mj.nav.progress import BackOff, recovery_decision
from saatt_mj.nav.pure_pursuit import pure_pursuit
from saatt_mj.nav.scorer import choose_hypothesis, rollout_hypothesis
from saatt_mj.params import Params, TriggerParams
from saatt_mj.types import (
    BubbleTrace,
    Command,
    Decision,
    Hypothesis,
    HypothesisPlanTrace,
    Layout,
    Observation,
    ScoredHypothesis,
)

HISTORY_STEPS = 30  # observations kept for the hypothesis source (3 s at dt = 0.1 s)


def should_call(
    step: int, t_last: float, min_ped_distance_m: float, trigger: TriggerParams
) -> bool:
    """Algorithm 1's trigger (Eqs. 1-3): periodic or risk, at least dt_min steps apart."""
    due = step >= t_last + trigger.t_period_steps or min_ped_distance_m < trigger.d_risk_m
    return due and step - t_last >= trigger.dt_min_steps


def bubbles_of(
    groups: tuple[tuple[int, ...], ...], obs: Observation, params: Params
) -> list[Bubble]:
    """Bubbles (Eq. 9) of the named groups of at least two visible pedestrians."""
    where = {p.id: (p.x, p.y) for p in obs.pedestrians}
    out = []
    for g in groups:
        members = [(i, where[i]) for i in g if i in where]
        if len(members) >= 2:
            out.append(make_bubble(members, params))
    return out


class AblationMethod:
    """The rule planner with no hypotheses (all constant velocity)."""

    name = "ablation"

    def __init__(self, params: Params) -> None:
        self.params = params
        self.recovery = BackOff(params, params.recovery.ablation)

    def reset(self, layout: Layout, rng: np.random.Generator) -> None:
        del layout, rng
        self.recovery.reset()

    def act(self, obs: Observation) -> tuple[Command, Decision]:
        backing = self.recovery.step(obs)
        if backing is not None:
            return recovery_decision(self.name, obs, backing)
        wc = obs.wheelchair
        peds = [(p.id, p.x, p.y, p.radius_m, p.vx, p.vy) for p in obs.pedestrians]
        room = (obs.room_width_m, obs.room_height_m)  # for the walls only: no detours here
        plan = rule_plan(wc.x, wc.y, wc.theta, obs.goal, peds, None, [], False, self.params, room)
        cmd = pure_pursuit(
            wc.x, wc.y, wc.theta, wc.v, plan.waypoint, plan.v_ref, self.params.pursuit, plan.brake
        )
        return cmd, Decision(
            step=obs.step,
            method=self.name,
            command=cmd,
            waypoint=plan.waypoint,
            v_ref=plan.v_ref,
            rationale=f"Ablation: {plan.reason}",
        )


class SAATTMethod:
    """SAATT Nav with a pluggable hypothesis source (LLM or heuristic)."""

    name = "saatt"

    def __init__(self, params: Params, source: HypothesisSource) -> None:
        self.params = params
        self.source = source
        use_params = getattr(source, "use_params", None)
        if use_params is not None:  # e.g. the heuristic's grouping parameters
            use_params(params)
        self._rng = np.random.default_rng(0)
        self._seed = 0
        # a source whose reading follows the reaction cues is called when one shows
        # (trigger.on_reaction_cue): the LLM; not the heuristic, whose every call re-draws
        # its random perturbations, nor the oracle, whose truth never changes
        self._cue_calls = bool(getattr(source, "reads_reaction_cues", False))
        # the memory a first reaction cue is looked for in: two reaction lags (frames)
        self._cue_frames = 2 * max(1, int(round(REACTION_LAG_S / params.env.dt_s))) + 1
        self.recovery = BackOff(params, params.recovery.saatt)
        self._reset_state()

    def _reset_state(self) -> None:
        self._t_last = -math.inf
        self._hypotheses: list[Hypothesis] = []
        # samples per distinct (intents, groups) of the current set: near-ties go to the
        # best supported (rollout.tie_margin)
        self._support: dict[tuple, int] = {}
        # the source's history (HISTORY_STEPS) is the tail of this longer memory
        memory_steps = max(HISTORY_STEPS, int(round(MEMORY_S / self.params.env.dt_s)))
        self._memory: deque[Observation] = deque(maxlen=memory_steps + 1)
        self._calls = 0
        self._cued: set[int] = set()  # pedestrians whose reaction cue has called the source
        self.llm_fallbacks = 0
        self.detour_steps = 0
        self.hold_note = ""  # why the planner holds on purpose (blocked, goal in a bubble)
        self.recovery.reset()

    def reset(self, layout: Layout, rng: np.random.Generator) -> None:
        self._rng = rng
        self._seed = layout.seed
        self._reset_state()
        read_truth = getattr(self.source, "reset", None)
        if callable(read_truth):  # a layout-aware source (the oracle) reads the truth here
            read_truth(layout)

    def _scene(self, obs: Observation) -> Scene:
        """What the source reads at ``obs``: the last HISTORY_STEPS of the memory as its
        history, and the whole memory (the reaction cues' 20 s)."""
        memory = tuple(self._memory)
        return Scene(
            obs=obs,
            history=memory[-(HISTORY_STEPS + 1) :],
            seed=self._seed,
            call_index=self._calls,
            dt_s=self.params.env.dt_s,
            memory=memory,
        )

    def _new_cues(self, obs: Observation) -> list[int]:
        """Visible pedestrians whose first reaction cue showed within the last
        ``NEW_REACTION_S`` (two reaction lags) and has not called the source yet. The cue
        is read over the whole memory (:func:`saatt_mj.hypotheses.cues.timed_reactions`),
        as the trained prompt reads it, so the person the source is called for shows that
        cue in the prompt.
        The last two lags alone are read first, cheaply: a reaction first seen in the
        newest frame is read there exactly as over the whole memory (the same frames
        before it), and the whole memory (~18 ms in a crowd of 12) is read only for the
        people that window names."""
        visible = {p.id for p in obs.pedestrians}
        if visible <= self._cued:
            return []  # everyone in view has called already
        dt = self.params.env.dt_s
        n = min(self._cue_frames, len(self._memory))
        window = tuple(islice(reversed(self._memory), n))[::-1]
        short = Scene(
            obs=obs, history=window, seed=self._seed, call_index=self._calls, dt_s=dt, memory=window
        )
        candidates = (set(reaction_cues(short)) & visible) - self._cued
        if not candidates:
            return []
        new = sorted(
            pid
            for pid, (_, age_s) in timed_reactions(self._scene(obs)).items()
            if pid in candidates and age_s <= NEW_REACTION_S + 1e-9
        )
        self._cued.update(new)
        return new

    def _refresh(self, obs: Observation) -> dict | None:
        """Ask the source for k hypotheses; returns the call's record."""
        tr = self.params.trigger
        if not obs.pedestrians:
            self._hypotheses = [
                Hypothesis.make({}, [], "No pedestrians are visible; heading to the goal.")
            ]
            self._support = {(h.intents, h.groups): 1 for h in self._hypotheses}
            return {"source": "none", "note": "no pedestrians visible, source not called"}
        scene = self._scene(obs)
        result = check_result(  # unknown intents, absent ids, bad fallback counts refused
            self.source.generate(scene, tr.k, tr.temperature, self._rng),
            [p.id for p in obs.pedestrians],
            tr.k,
        )
        self._calls += 1
        self.llm_fallbacks += result.fallbacks
        # check_result gives at least one hypothesis (the recorded fallback) and its counts
        self._hypotheses = list(result.hypotheses)
        self._support = {}
        counts = result.counts or [1] * len(self._hypotheses)
        for h, n in zip(self._hypotheses, counts, strict=True):
            key = (h.intents, h.groups)
            self._support[key] = self._support.get(key, 0) + n
        return {"source": self.source.name, **result.record}

    def act(self, obs: Observation) -> tuple[Command, Decision]:
        params = self.params
        self._memory.append(obs)
        wc = obs.wheelchair
        known = [
            (b.centre[0], b.centre[1], b.radius_m)
            for h in self._hypotheses[:1]
            for b in bubbles_of(h.groups, obs, params)
        ]
        backing = self.recovery.step(obs, known)
        if backing is not None:
            self._t_last = -math.inf  # plan again from scratch once clear
            return recovery_decision(self.name, obs, backing)
        min_dist = min(
            (math.dist((p.x, p.y), (wc.x, wc.y)) for p in obs.pedestrians), default=math.inf
        )
        record = None
        called = should_call(obs.step, self._t_last, min_dist, params.trigger)
        cue_calls = params.trigger.on_reaction_cue and self._cue_calls and obs.pedestrians
        cued = self._new_cues(obs) if cue_calls else []
        called = called or bool(cued)
        if called:
            record = self._refresh(obs)
            self._t_last = obs.step
            if cued and record is not None:
                record["trigger"] = f"reaction cue of pedestrian {', '.join(map(str, cued))}"

        detected: list[Bubble] = []
        seen_groups = set()
        for h in self._hypotheses:
            for g in h.groups:
                if g not in seen_groups:
                    seen_groups.add(g)
                    detected.extend(bubbles_of((g,), obs, params))
        scored: list[ScoredHypothesis] = []
        cache: dict[tuple, ScoredHypothesis] = {}
        for h in self._hypotheses:
            key = (h.intents, h.groups)
            if key not in cache:
                cache[key] = rollout_hypothesis(
                    obs, h, bubbles_of(h.groups, obs, params), detected, params
                )
            s = cache[key]
            scored.append(
                ScoredHypothesis(
                    h, s.s_safety, s.s_progress, s.n_coll, s.bubble_violation, s.s_total
                )
            )
        chosen = choose_hypothesis(
            scored,
            [self._support[(s.hypothesis.intents, s.hypothesis.groups)] for s in scored],
            params.rollout,
        )
        best = scored[chosen].hypothesis
        own = bubbles_of(best.groups, obs, params)
        peds = [(p.id, p.x, p.y, p.radius_m, p.vx, p.vy) for p in obs.pedestrians]
        room = (obs.room_width_m, obs.room_height_m)
        plan = rule_plan(
            wc.x,
            wc.y,
            wc.theta,
            obs.goal,
            peds,
            dict(best.intents),
            own,
            True,
            params,
            room,
            pass_still=True,
            v=wc.v,
        )
        cmd = pure_pursuit(
            wc.x, wc.y, wc.theta, wc.v, plan.waypoint, plan.v_ref, params.pursuit, plan.brake
        )
        self.detour_steps += plan.detour is not None
        dplan = plan.detour_plan
        if dplan is not None and dplan.hold:
            self.recovery.hold()  # waiting on purpose is not being stuck
            self.hold_note = dplan.note
        else:
            self.hold_note = ""
        return cmd, Decision(
            step=obs.step,
            method=self.name,
            command=cmd,
            waypoint=plan.waypoint,
            v_ref=plan.v_ref,
            rationale=f"{best.rationale} -> {plan.reason}",
            scored=scored if called else [],
            chosen=chosen,
            llm_called=called,
            llm_record=record,
            plan=HypothesisPlanTrace(
                detour=plan.detour,
                bubbles=tuple(BubbleTrace(b.centre, b.radius_m, b.members) for b in own),
                chosen=best,
                scores=tuple(round(s.s_total, 3) for s in scored),
                intent=plan.intent,
                lateral=plan.lateral,
                detour_mode="" if dplan is None else dplan.mode,
                detour_orbit=0 if dplan is None else dplan.orbit,
                detour_radius_m=None if dplan is None else round(dplan.radius_m, 3),
                detour_person=(
                    dplan.bubble.members[0]
                    if dplan is not None and len(dplan.bubble.members) == 1
                    else None
                ),
            ),
        )

    def episode_extras(self) -> dict[str, float]:
        """Per-episode columns: LLM fallbacks, calls, steps spent detouring."""
        return {
            "llm_fallbacks": float(self.llm_fallbacks),
            "source_calls": float(self._calls),
            "detour_steps": float(self.detour_steps),
        }

    def failure_note(self) -> str:
        """Why the chair ended holding on purpose (empty if it did not)."""
        return self.hold_note

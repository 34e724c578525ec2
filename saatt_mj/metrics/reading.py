"""Reading people right: SAATT's chosen hypotheses against the pedestrians' true intents
and the scenario's true groups (issue 8). Works on Decision.to_dict() rows, so hand-made
decision logs can be scored too.

* ``intent_accuracy``: share of decisions whose chosen hypothesis gives every visible
  pedestrian its true intent.
* ``group_precision``: named groups that are true groups / named groups (over decisions).
* ``group_recall``: true groups named / true groups (over decisions).
* ``needless_detours``: detours started around people who are not a true group (a
  detour round a lone still person, ``detour_person``, is none).
* ``intent_accuracy_reacting`` (:func:`reacting_accuracy`): intent accuracy over the
  decisions taken once a reactive pedestrian (yield or rush) has started reacting.
* ``intent_accuracy_reacting_calls``: the same over the decisions whose hypotheses come
  from a call made at or after that moment (``by_call=True``): a reading that could have
  seen the reaction. The decisions in between (at most the trigger's ``dt_min`` steps per
  reaction) still act on a call made before it, when no reader could know.
* ``hypothesis_coverage``, ``distinct_hypotheses`` (per source call) and
  ``rationale_faithful`` (share of calls whose chosen rationale is faithful to the
  scene, :mod:`saatt_mj.metrics.faithful`): see :func:`episode_reading`.
* ``intent_accuracy_knowable``, ``hypothesis_coverage_knowable``: the reading against
  what a reader can know at each call, on the pedestrians the source answered for
  (:func:`knowable_figures`; the rule the training labels follow).
NaN where undefined (no decisions, no named groups, no true groups, no reaction, no calls).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from saatt_mj.types import Layout, Observation

if TYPE_CHECKING:
    from saatt_mj.hypotheses.base import Scene

HISTORY_STEPS = 30  # observations before a call the checker's scene holds (SAATT's 3 s)


def reading_scores(
    decisions: Iterable[dict[str, Any]],
    true_intents: dict[int, str],
    true_groups: Sequence[Sequence[int]],
) -> dict[str, float]:
    """Score the chosen hypotheses of one episode's decision rows."""
    truth_groups = {tuple(sorted(g)) for g in true_groups}
    seen = n_dec = correct = 0
    named_total = named_true = 0
    true_total = true_named = 0
    needless = 0
    detouring_around: tuple | None = None
    for d in decisions:
        plan = d.get("plan") or {}
        if "chosen_intents" not in plan:
            continue
        seen += 1
        intents = {int(k): v for k, v in plan["chosen_intents"].items()}
        groups = {tuple(sorted(int(i) for i in g)) for g in plan.get("chosen_groups", [])}
        if true_intents:
            n_dec += 1
            correct += all(
                intents.get(pid, "constant_velocity") == t for pid, t in true_intents.items()
            )
        named_total += len(groups)
        named_true += len(groups & truth_groups)
        true_total += len(truth_groups)
        true_named += len(truth_groups & groups)
        if plan.get("detour") is not None and plan.get("detour_person") is None:
            around = tuple(sorted(tuple(b.get("members", [])) for b in plan.get("bubbles", [])))
            if around != detouring_around and any(
                tuple(sorted(m)) not in truth_groups for m in around
            ):
                needless += 1
            detouring_around = around
        else:
            detouring_around = None
    return {
        "intent_accuracy": correct / n_dec if n_dec else math.nan,
        "group_precision": named_true / named_total if named_total else math.nan,
        "group_recall": true_named / true_total if true_total else math.nan,
        "needless_detours": float(needless) if seen else math.nan,
    }


def reacting_now(world: Any) -> frozenset[int] | None:
    """Ids of the world's pedestrians reacting to the chair now (ground truth, from
    ``PedestrianMotion.reacting``), or None if the world does not say."""
    fn = getattr(world, "pedestrians_reacting", None)
    return frozenset(fn()) if callable(fn) else None


def reaction_onsets(reacting: Sequence[Iterable[int] | None]) -> dict[int, int] | None:
    """First step (index into ``reacting``, one entry per observation) at which each
    pedestrian reacted; None when the world gave no reaction data."""
    if not reacting or any(r is None for r in reacting):
        return None
    onset: dict[int, int] = {}
    for step, ids in enumerate(reacting):
        for i in ids or ():
            onset.setdefault(int(i), step)
    return onset


def seen_truth(
    true_intents: Mapping[int, str], onsets: Mapping[int, int], step: int
) -> dict[int, str]:
    """The true intents a reader can know at control ``step``: every constant-velocity
    pedestrian's, and a yielder's or rusher's once its reaction has started (``onsets``)."""
    return {
        pid: truth
        for pid, truth in true_intents.items()
        if truth == "constant_velocity" or onsets.get(pid, math.inf) <= step
    }


def reacting_accuracy(
    decisions: Iterable[Mapping[str, Any]],
    true_intents: Mapping[int, str],
    onsets: Mapping[int, int] | None,
    by_call: bool = False,
) -> float:
    """``intent_accuracy_reacting``: over the decisions at or after the first step at
    which a reactive pedestrian reacted, the share whose chosen hypothesis gives every
    pedestrian whose intent can be seen by then its true intent: the constant-velocity
    ones and the reactive ones that have started reacting (a yielder that has not yet
    reacted looks like a steady walker, so it is left out until it does). NaN when no
    pedestrian reacted or ``onsets`` is None. With ``by_call``, a decision counts from the
    step of the source call its hypotheses come from (the latest call at or before it),
    so only readings made after a reaction started are scored."""
    if not onsets:
        return math.nan
    first = min(onsets.values())
    n = correct = 0
    call_step = -1
    for d in decisions:
        if d.get("llm_called"):
            call_step = int(d.get("step", -1))
        plan = d.get("plan") or {}
        step = call_step if by_call else int(d.get("step", -1))
        if "chosen_intents" not in plan or step < first:
            continue
        intents = {int(k): v for k, v in plan["chosen_intents"].items()}
        n += 1
        correct += all(
            intents.get(pid, "constant_velocity") == truth
            for pid, truth in seen_truth(true_intents, onsets, step).items()
        )
    return correct / n if n else math.nan


def _calls(decisions: Iterable[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """The decisions at which the hypothesis source was called (not: nobody visible)."""
    out = []
    for d in decisions:
        rec = d.get("llm")
        if not d.get("llm_called") or not isinstance(rec, Mapping):
            continue
        if rec.get("source") == "none":
            continue
        out.append(d)
    return out


def _call_hypotheses(d: Mapping[str, Any]) -> list[Mapping[str, Any]]:
    """A call's hypotheses: the scored list, else the source record's distinct list."""
    hyps = d.get("hypotheses")
    if not hyps:
        hyps = (d.get("llm") or {}).get("hypotheses") or []
    return [h for h in hyps if isinstance(h, Mapping)]


def call_figures(
    decisions: Iterable[Mapping[str, Any]], true_intents: Mapping[int, str]
) -> dict[str, float]:
    """``hypothesis_coverage``: share of source calls with at least one hypothesis giving
    every pedestrian it names its true intent; ``distinct_hypotheses``: mean number of
    distinct (intents, groups) among a call's hypotheses. NaN without calls."""
    n = covered = distinct = 0
    for d in _calls(decisions):
        hyps = _call_hypotheses(d)
        if not hyps:
            continue
        n += 1
        keys = set()
        hit = False
        for h in hyps:
            intents = _intents(h)
            groups = tuple(sorted(tuple(sorted(int(i) for i in g)) for g in h.get("groups") or []))
            keys.add((tuple(sorted(intents.items())), groups))
            hit = hit or all(
                v == true_intents.get(pid, "constant_velocity") for pid, v in intents.items()
            )
        covered += hit
        distinct += len(keys)
    return {
        "hypothesis_coverage": covered / n if n else math.nan,
        "distinct_hypotheses": distinct / n if n else math.nan,
    }


def _intents(h: Mapping[str, Any]) -> dict[int, str]:
    return {int(k): str(v) for k, v in (h.get("intents") or {}).items()}


def _top_intents(d: Mapping[str, Any]) -> dict[int, str]:
    """The intents of a call's most frequent hypothesis (the source record's counts; the
    first of the most frequent), else of the chosen one."""
    recorded = [h for h in (d.get("llm") or {}).get("hypotheses") or [] if isinstance(h, Mapping)]
    if recorded:
        return _intents(max(recorded, key=lambda h: int(h.get("count", 1))))
    return _intents({"intents": (d.get("plan") or {}).get("chosen_intents")})


def _chosen_rationale(d: Mapping[str, Any]) -> str:
    plan = d.get("plan") or {}
    if isinstance(plan.get("chosen_rationale"), str):
        return plan["chosen_rationale"]
    return str(d.get("rationale", "")).split(" -> ")[0]


def _call_scenes(
    decisions: Iterable[Mapping[str, Any]], observations: Sequence[Observation], dt_s: float
) -> Iterator[tuple[Mapping[str, Any], int, Scene]]:
    """Each source call with the index of its observation and its scene: the observation,
    the 3 s before it and, for the reaction cue, the ``cues.MEMORY_S`` before it."""
    from saatt_mj.hypotheses.base import Scene
    from saatt_mj.hypotheses.cues import MEMORY_S

    at = {o.step: k for k, o in enumerate(observations)}
    for d in _calls(decisions):
        k = at.get(int(d.get("step", -1)))
        if k is None:
            continue
        history = tuple(observations[max(0, k - HISTORY_STEPS) : k + 1])
        memory = tuple(observations[max(0, k - int(round(MEMORY_S / dt_s))) : k + 1])
        yield d, k, Scene(obs=observations[k], history=history, dt_s=dt_s, memory=memory)


def faithful_share(
    decisions: Iterable[Mapping[str, Any]],
    observations: Sequence[Observation],
    dt_s: float = 0.1,
) -> float:
    """``rationale_faithful``: share of source calls whose chosen hypothesis' rationale is
    faithful to the scene of the call (:func:`_call_scenes`). NaN without calls or
    observations."""
    from saatt_mj.metrics.faithful import is_faithful

    n = ok = 0
    for d, _, scene in _call_scenes(decisions, observations, dt_s):
        n += 1
        ok += is_faithful(_chosen_rationale(d), scene)
    return ok / n if n else math.nan


def knowable_figures(
    decisions: Iterable[Mapping[str, Any]],
    true_intents: Mapping[int, str],
    observations: Sequence[Observation],
    reacting: Sequence[Iterable[int] | None] | None,
    dt_s: float = 0.1,
) -> dict[str, float]:
    """The reading against what a reader can know at each call
    (:func:`saatt_mj.metrics.knowable.knowable_intent`, the training labels' rule: a
    yielder's or rusher's intent while it reacts, for 1 s after, and while the scene shows
    its reaction cue; ``constant_velocity`` otherwise), over the pedestrians the source
    answered for (the trained prompt's listed ones, ``llm.answered``; else every visible
    one):

    * ``intent_accuracy_knowable``: share of (call, answered pedestrian) pairs whose
      most frequent hypothesis (the source's own reading; Eq. 7 may choose another) gives
      that intent, per pedestrian, as the held-out figures of
      :mod:`saatt_mj.training.heldout` count;
    * ``hypothesis_coverage_knowable``: share of calls with a hypothesis giving every
      answered pedestrian that intent.

    NaN without calls or without the world's reaction data (``reacting`` None)."""
    from saatt_mj.hypotheses.cues import reaction_cues
    from saatt_mj.metrics.knowable import knowable_intent

    nan = {"intent_accuracy_knowable": math.nan, "hypothesis_coverage_knowable": math.nan}
    if not reacting or any(r is None for r in reacting):
        return nan
    flags = {pid: [pid in (r or ()) for r in reacting] for pid in true_intents}
    n_ped = ok_ped = n_calls = covered = 0
    for d, k, scene in _call_scenes(decisions, observations, dt_s):
        hyps = _call_hypotheses(d)
        plan = d.get("plan") or {}
        if not hyps or "chosen_intents" not in plan:
            continue
        answered = (d.get("llm") or {}).get("answered")
        if isinstance(answered, list):
            ids = [int(i) for i in answered]
        else:
            ids = sorted(int(p.id) for p in scene.obs.pedestrians)
        ids = [i for i in ids if i in true_intents]
        cue = reaction_cues(scene)
        know = {i: knowable_intent(true_intents[i], flags[i], k, dt_s, cue.get(i, "")) for i in ids}
        top = _top_intents(d)
        n_calls += 1
        n_ped += len(ids)
        ok_ped += sum(top.get(i, "constant_velocity") == know[i] for i in ids)
        covered += any(
            all(_intents(h).get(i, "constant_velocity") == know[i] for i in ids) for h in hyps
        )
    return {
        "intent_accuracy_knowable": ok_ped / n_ped if n_ped else math.nan,
        "hypothesis_coverage_knowable": covered / n_calls if n_calls else math.nan,
    }


def episode_reading(
    decisions: Sequence[Mapping[str, Any]],
    layout: Layout,
    observations: Sequence[Observation],
    reacting: Sequence[Iterable[int] | None] | None = None,
    dt_s: float = 0.1,
) -> dict[str, float]:
    """Every reading column of one episode of a method with a hypothesis source.

    ``decisions``: ``Decision.to_dict()`` rows (with scores); ``observations``: one per
    step, index 0 at reset; ``reacting``: per observation, the ids reacting then
    (:func:`reacting_now`), or None when the world does not say.
    """
    truth = {p.id: p.behaviour for p in layout.pedestrians}
    out = reading_scores(decisions, truth, layout.groups)
    onsets = reaction_onsets(reacting) if reacting is not None else None
    out["intent_accuracy_reacting"] = reacting_accuracy(decisions, truth, onsets)
    out["intent_accuracy_reacting_calls"] = reacting_accuracy(
        decisions, truth, onsets, by_call=True
    )
    out.update(call_figures(decisions, truth))
    out.update(knowable_figures(decisions, truth, observations, reacting, dt_s))
    out["rationale_faithful"] = faithful_share(decisions, observations, dt_s)
    return out

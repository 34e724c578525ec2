"""Labels of one LLM call: what a reader can know, the target answer and its rationale.

Intent labels (per listed pedestrian, from the script's true behaviour and the
pedestrian's reaction over the episode, ``reacting[t]`` of
:class:`~saatt_mj.scenarios.motion.PedestrianMotion`; the rule,
:func:`saatt_mj.metrics.knowable.knowable_intent`, also scores the evaluation's
``*_knowable`` figures):

* a ``constant_velocity`` person, or a still one: ``constant_velocity``;
* a yielder or rusher that has reacted to the chair within the last ``knowable.PAST_S``
  (``[t - PAST_S, t]``, 1 s): its true intent. While it reacts, the speed trend and W's place
  ahead of it reveal which one it is. Before its reaction starts it looks like any walker
  heading for W's path and is labelled ``constant_velocity`` (v4 labelled the 2 s before
  a reaction with the true intent, to teach a spread of k samples; with Eq. 7's max-score
  choice that spread made SAATT take ``rush`` for steady crossers, see docs/training.md);
* a yielder or rusher whose reaction cue (``cues.REACTIONS``: "gave way" for a yielder,
  "sped up" for a rusher) the scene shows: its true intent (a reader who saw it stop for
  W knows it yields, even after it walks on). Label rules v6 (the committed adapter's)
  also require the simulator's reaction within ``cues.MEMORY_S``; v7 label it wherever
  the cue is shown (2 yielders in 300 episodes show the cue outside that window);
* a yielder or rusher otherwise: ``constant_velocity`` (until the encounter it walks at
  a constant velocity, and nobody can know more).

A label can still contradict the cue shown: a steady walker whose own way ends next to
W's path "gave way" as a yielder does, and a rusher may show "gave way" too.
:func:`contradicts_cue` finds them; label rules v7 leave such samples out of training and
of the held-out figures (no reader can tell them from the reaction they show, and
training on them taught adapter v6 to doubt every still yielder, docs/training.md).
:data:`LABEL_RULES` names the rule sets (``python -m saatt_mj.train --labels``).

Group labels: the layout's true groups, restricted to listed pedestrians. ``with`` names
the lowest other member of the pedestrian's group among its pair partners (the prompt's
``Pairs:`` line; the answer may only link described pairs), else ``none``; the groups
are what those links connect.

The rationale (one sentence, at most ``MAX_RATIONALE_WORDS`` words) is composed from the
cues of :mod:`saatt_mj.hypotheses.cues` of the listed pedestrians and uses only its
phrases (``MOTION_PHRASES``, ``RELATION_PHRASES``).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from saatt_mj.hypotheses.cues import (
    MEMORY_S,
    MOTION_PHRASES,
    REACTION_PHRASES,
    RELATION_PHRASES,
    SceneCues,
    connected_groups,
)
from saatt_mj.metrics.knowable import REACTION_OF, knowable_intent
from saatt_mj.training import DEFAULT_LABELS, GENERATOR_VERSIONS
from saatt_mj.types import Layout

MAX_RATIONALE_WORDS = 16

# a label is what a reader can know (shared with the evaluation's *_knowable figures)
intent_label = knowable_intent


@dataclass(frozen=True)
class LabelRules:
    """How samples are made, labelled and kept. v6 and v7 differ in labels only (the same
    scenes); v8 labels as v7 does, on scenes that also hold walking groups of 3-5 and
    conversing groups of 5 (``scenes``), and draws those with groups of 3 or more as a kind
    of their own (``big_groups``); v9 labels v9's scenes (larger walking groups drawn more
    often) with their texts trimmed to the evaluation's budget (``budget_tokens``) instead
    of leaving the long ones out."""

    name: str  # "v6" ... "v9" (``--labels``)
    cue_memory_s: float | None  # the cue labels a reaction only within this past (s); None: any
    drop_contradicting: bool  # leave out samples whose label contradicts a cue shown
    scenes: str = "v7"  # the scene generator's version (``scenes.sample_layout``)
    big_groups: bool = False  # samples naming a group of 3+ are a sampling kind of their own
    # scene texts trimmed to this many tokens as the evaluation trims them (prompt
    # ``SceneBudget``), instead of leaving out the longer scenes (train.MAX_SCENE_TOKENS)
    budget_tokens: int | None = None

    @property
    def generator_version(self) -> str:
        return GENERATOR_VERSIONS[self.name]


LABEL_RULES = {
    "v6": LabelRules("v6", MEMORY_S, False),
    "v7": LabelRules("v7", None, True),
    "v8": LabelRules("v8", None, True, scenes="v8", big_groups=True),
    "v9": LabelRules("v9", None, True, scenes="v9", big_groups=True, budget_tokens=240),
}


def label_rules(name: str | None = None) -> LabelRules:
    """The rules called ``name`` (default: the committed adapter's, ``DEFAULT_LABELS``);
    ``ValueError`` naming the valid ones otherwise."""
    name = DEFAULT_LABELS if name is None else name
    if name not in LABEL_RULES:
        raise ValueError(f"unknown label rules {name!r}; valid: {sorted(LABEL_RULES)}")
    return LABEL_RULES[name]


def contradicts_cue(intent: str, reaction: str) -> bool:
    """Does the label ``intent`` contradict the reaction cue ``reaction`` shown (a
    ``cues.REACTIONS`` cue that is not the reaction of that intent)?"""
    return bool(reaction) and REACTION_OF.get(intent) != reaction


def group_links(
    layout: Layout, listed: Sequence[int], partners: Mapping[int, Sequence[int]]
) -> tuple[dict[int, str], list[list[int]]]:
    """(``with`` per listed id, groups of listed ids) from the layout's true groups, linked
    only along the prompt's pairs (``partners``)."""
    lset = set(listed)
    links = {i: "none" for i in listed}
    edges: list[tuple[int, int]] = []
    for g in layout.groups:
        members = sorted(i for i in g if i in lset)
        for i in members:
            mates = set(partners.get(i, ()))
            mate = next((j for j in members if j != i and j in mates), None)
            if mate is not None:
                links[i] = f"P{mate}"
                edges.append((i, mate))
    groups = [list(c) for c in connected_groups(sorted(lset), edges) if len(c) >= 2]
    return links, groups


def _names(ids: Sequence[int]) -> str:
    names = [f"P{i}" for i in ids]
    if len(names) <= 2:
        return " and ".join(names)
    return ", ".join(names[:-1]) + " and " + names[-1]


def compose_rationale(
    cues: SceneCues,
    listed: Sequence[int],
    intents: dict[int, str],
    groups: Sequence[Sequence[int]],
) -> str:
    """One sentence from the cues that are present, naming only listed pedestrians.

    Priority: a reacting yielder/rusher, a group on or near W's path, a close pair that is
    not a group, a walker heading for W's path, the nearest pedestrian. At most two
    clauses.
    """
    lset = set(listed)
    clauses: list[str] = []
    used: set[int] = set()
    near = sorted(listed, key=lambda i: cues.peds[i].dist_w_m)
    for i in near:
        c = cues.peds[i]
        it = intents.get(i, "constant_velocity")
        if it == "yield" and c.motion in ("slowing down", "stopping") and c.w_ahead:
            clauses.append(f"P{i} {MOTION_PHRASES[c.motion]} with W ahead, so it yields")
            used.add(i)
        elif it == "yield" and c.reaction == "gave way":
            clauses.append(f"P{i} {REACTION_PHRASES[c.reaction]}, so it yields")
            used.add(i)
        elif it == "rush" and c.motion == "speeding up" and c.w_ahead:
            clauses.append(f"P{i} {MOTION_PHRASES[c.motion]} to cross before W")
            used.add(i)
        elif it == "rush" and c.reaction == "sped up":
            clauses.append(f"P{i} {REACTION_PHRASES[c.reaction]}, so it rushes")
            used.add(i)
        if len(clauses) >= 2:
            break
    for g in sorted(groups, key=lambda g: min(cues.peds[i].dist_w_m for i in g)):
        if len(clauses) >= 2:
            break
        rels = [cues.pair(a, b) for k, a in enumerate(g) for b in g[k + 1 :]]
        rel = next((r.relation for r in rels if r is not None and r.relation), "")
        if rel not in ("face to face", "walking together"):
            continue
        clauses.append(f"{_names(g)} {RELATION_PHRASES[rel]}, a group")
        used.update(g)
    in_group = {i for g in groups for i in g}
    for pc in sorted(cues.pairs, key=lambda p: p.distance_m):
        if len(clauses) >= 2:
            break
        if pc.a not in lset or pc.b not in lset or pc.a in used or pc.b in used:
            continue
        if pc.a in in_group or pc.b in in_group:
            continue
        if pc.relation in (
            "back to back",
            "side by side",
            "walking toward each other",
            "face to face",
        ):
            clauses.append(f"P{pc.a} and P{pc.b} {RELATION_PHRASES[pc.relation]}, not a group")
            used.update((pc.a, pc.b))
    for i in near:
        if len(clauses) >= 2:
            break
        c = cues.peds[i]
        if i in used or not c.heads_for_path:
            continue
        it = intents.get(i, "constant_velocity")
        if it == "constant_velocity":
            clauses.append(f"P{i} heads for W's path")
        else:
            clauses.append(
                f"P{i} heads for W's path and may {'yield' if it == 'yield' else 'rush'}"
            )
        used.add(i)
    if not clauses:
        if not listed:
            return "No one is near W."
        i = near[0]
        c = cues.peds[i]
        clauses.append(f"P{i} {MOTION_PHRASES[c.motion]}")
    text = ", and ".join(clauses) if len(clauses) == 2 else clauses[0]
    words = text.split()
    if len(words) > MAX_RATIONALE_WORDS:
        text = clauses[0]
    return text[0].upper() + text[1:] + "."


def answer_text(
    listed: Sequence[int],
    cue_values: dict[int, tuple[str, str]],
    intents: dict[int, str],
    links: dict[int, str],
    rationale: str,
) -> str:
    """The target answer, exactly as the constrained decoder writes it."""
    parts = []
    for i in sorted(listed):
        motion, facing = cue_values[i]
        obj = {"motion": motion, "intent": intents[i]}
        if facing is not None:
            obj["facing"] = facing
        obj["with"] = links[i]
        parts.append(f'"P{i}":' + json.dumps(obj, separators=(",", ":")))
    parts.append('"rationale":' + json.dumps(rationale))
    return "{" + ",".join(parts) + "}"

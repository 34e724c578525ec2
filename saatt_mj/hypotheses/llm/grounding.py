"""Grounded rationales: the trained model may only write clauses that the scene's cues bear out.

The trained model's rationale is one sentence of one or two clauses about the listed
pedestrians (the training targets of :func:`saatt_mj.training.labels.compose_rationale`).
Left free, a small model sometimes pins a cue on the wrong one of several people ("P4
gave way" when P2 did). Here the clauses are built from the same cues
(:mod:`saatt_mj.hypotheses.cues`) before decoding, and the decoder may only combine them
(:class:`~saatt_mj.hypotheses.llm.language.ClauseLanguage`): the model still chooses
which facts explain its hypothesis, but every fact it states is one the observation
shows. Clauses that explain an intent or a group ("..., so it yields", "..., a group")
are offered only to a row whose answer says that intent or that group, so a rationale
also agrees with its own hypothesis. Which clauses exist:

* per listed pedestrian: its motion ("P3 stands still"); slowing down or stopping with W
  ahead ("..., so it yields": yield rows); speeding up with W ahead ("... to cross
  before W": rush rows); its reaction cue ("P3 gave way to W, so it yields", "P3 sped up
  ahead of W, so it rushes"); heading for W's path ("P3 heads for W's path", with
  "and may yield" / "and may rush" for rows that say so, the plain form for the others);
* per group of the row, within one observed cluster, whose members show a group
  relation as a whole (two facing each other, three or more facing their centre, or all
  walking together): "P0 and P1 stand face to face, a group";
* per described pair that shows a relation which is not a group's (back to back, side by
  side, walking toward each other), whose members the row puts in no group: "P0 and P1
  stand back to back, not a group" (a face-to-face pair is never called "not a group":
  what is seen of it is a group's).

``metrics.faithful`` checks rationales with its own reading of the scene; the tests
check that every clause built here passes it, and that the training targets are
sentences of these languages.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from saatt_mj.hypotheses.base import Scene
from saatt_mj.hypotheses.cues import (
    GROUP_FACING_TOL_DEG,
    GROUP_RELATIONS,
    MOTION_PHRASES,
    REACTION_PHRASES,
    RELATION_PHRASES,
    PairCue,
    SceneCues,
    faces,
)
from saatt_mj.hypotheses.llm.language import ClauseLanguage
from saatt_mj.hypotheses.llm.rationale import RATIONALE_KEY, RationaleRule
from saatt_mj.hypotheses.llm.schema import RATIONALE_MAX_CHARS, parse_answer

SEPARATOR = ", and "
MAX_CLAUSES = 2
# two clauses, the separator and the full stop stay within the schema's rationale length
MAX_CLAUSE_CHARS = (RATIONALE_MAX_CHARS - len(SEPARATOR) - 1) // MAX_CLAUSES
NOBODY = "No one is near W"
NOT_GROUP_RELATIONS = ("back to back", "side by side", "walking toward each other")
GROUP_CLAUSE_RELATIONS = ("face to face", "walking together")


@dataclass(frozen=True)
class Clause:
    """One grounded clause and the rows it may explain.

    ``needs``: ``()`` any row; ``("intent", i, intent)`` rows giving pedestrian i that
    intent; ``("group", members)`` rows with exactly that group; ``("apart", a, b)`` rows
    that put neither a nor b in any group.
    """

    text: str
    needs: tuple = ()

    def to_list(self) -> list:
        return [self.text, list(self.needs)]


def names_phrase(ids: Sequence[int]) -> str:
    """ "P0", "P0 and P1", "P0, P1 and P2"."""
    names = [f"P{i}" for i in ids]
    if len(names) <= 2:
        return " and ".join(names)
    return ", ".join(names[:-1]) + " and " + names[-1]


def _connected_subsets(ids: Sequence[int], links: set[frozenset]) -> list[tuple[int, ...]]:
    """Every subset of ``ids`` of two or more that ``links`` connect (small clusters)."""
    ids = sorted(ids)
    out = []
    for mask in range(1, 1 << len(ids)):
        members = [ids[k] for k in range(len(ids)) if mask >> k & 1]
        if len(members) < 2:
            continue
        seen, todo = {members[0]}, [members[0]]
        while todo:
            a = todo.pop()
            for b in members:
                if b not in seen and frozenset((a, b)) in links:
                    seen.add(b)
                    todo.append(b)
        if len(seen) == len(members):
            out.append(tuple(members))
    return out


def _shows(
    relation: str,
    members: tuple[int, ...],
    pairs: list[PairCue | None],
    bodies: Mapping[int, tuple[float, np.ndarray]],
) -> bool:
    """Whether a group of ``members`` shows ``relation`` as a whole: walking together,
    every pair walks together; face to face, two face each other (their pair cue) and
    three or more each face the centre of the others (``cues.GROUP_FACING_TOL_DEG``)."""
    if relation == "walking together":
        return all(p is not None and p.relation == "walking together" for p in pairs)
    if len(members) == 2:
        return True
    for i in members:
        yaw, xy = bodies[i]
        centre = np.mean([bodies[j][1] for j in members if j != i], axis=0)
        if not faces(yaw, xy, centre, GROUP_FACING_TOL_DEG):
            return False
    return True


def rationale_clauses(cues: SceneCues, listed: Sequence[int], scene: Scene) -> tuple[Clause, ...]:
    """The grounded clauses about the ``listed`` pedestrians of ``scene`` (whose cues
    are ``cues``; see the module docstring)."""
    bodies = {int(p.id): (float(p.yaw), p.xy) for p in scene.obs.pedestrians}
    lset = sorted(int(i) for i in listed)
    if not lset:
        return (Clause(NOBODY),)
    out: list[Clause] = []
    for i in lset:
        c = cues.peds[i]
        name = f"P{i}"
        out.append(Clause(f"{name} {MOTION_PHRASES[c.motion]}"))
        if c.motion in ("slowing down", "stopping") and c.w_ahead:
            out.append(
                Clause(
                    f"{name} {MOTION_PHRASES[c.motion]} with W ahead, so it yields",
                    ("intent", i, "yield"),
                )
            )
        if c.motion == "speeding up" and c.w_ahead:
            out.append(
                Clause(
                    f"{name} {MOTION_PHRASES[c.motion]} to cross before W", ("intent", i, "rush")
                )
            )
        if c.reaction == "gave way":
            out.append(
                Clause(
                    f"{name} {REACTION_PHRASES[c.reaction]}, so it yields", ("intent", i, "yield")
                )
            )
        if c.reaction == "sped up":
            out.append(
                Clause(
                    f"{name} {REACTION_PHRASES[c.reaction]}, so it rushes", ("intent", i, "rush")
                )
            )
        if c.heads_for_path:
            out.append(Clause(f"{name} heads for W's path", ("intent", i, "constant_velocity")))
            for intent in ("yield", "rush"):
                out.append(
                    Clause(f"{name} heads for W's path and may {intent}", ("intent", i, intent))
                )
    # groups: the sets a row may name, linked as the schema's partners are (listed pairs
    # that show a group's relation; prompt.listed_partners)
    inside = set(lset)
    linked = {
        frozenset((p.a, p.b))
        for p in cues.pairs
        if p.relation in GROUP_RELATIONS and p.a in inside and p.b in inside
    }
    clustered = [tuple(sorted(set(k) & inside)) for k in cues.clusters]
    for cluster in clustered:
        if len(cluster) < 2 or len(cluster) > 6:
            continue
        for g in _connected_subsets(cluster, linked):
            rels = [cues.pair(a, b) for k, a in enumerate(g) for b in g[k + 1 :]]
            rel = next((r.relation for r in rels if r is not None and r.relation), "")
            if rel in GROUP_CLAUSE_RELATIONS and _shows(rel, g, rels, bodies):
                out.append(
                    Clause(f"{names_phrase(g)} {RELATION_PHRASES[rel]}, a group", ("group", g))
                )
    for p in sorted(cues.pairs, key=lambda q: (q.a, q.b)):
        # a relation no group shows: the pair itself is not linked as a group
        if p.a not in inside or p.b not in inside or p.relation not in NOT_GROUP_RELATIONS:
            continue
        out.append(
            Clause(
                f"P{p.a} and P{p.b} {RELATION_PHRASES[p.relation]}, not a group",
                ("apart", p.a, p.b),
            )
        )
    return tuple(c for c in out if len(c.text) <= MAX_CLAUSE_CHARS)


def clauses_for_row(
    clauses: Sequence[Clause], intents: Mapping[int, str], groups: Sequence[Sequence[int]]
) -> list[str]:
    """The clause texts a row with these intents and groups may use."""
    group_set = {tuple(sorted(g)) for g in groups}
    grouped = {i for g in groups for i in g}
    texts = []
    for c in clauses:
        kind = c.needs[0] if c.needs else ""
        if kind == "intent" and intents.get(c.needs[1], "constant_velocity") != c.needs[2]:
            continue
        if kind == "group" and tuple(c.needs[1]) not in group_set:
            continue
        if kind == "apart" and (c.needs[1] in grouped or c.needs[2] in grouped):
            continue
        texts.append(c.text)
    return texts


def row_reading(answer_prefix: str, ids: Sequence[int]) -> tuple[dict[int, str], list[list[int]]]:
    """(intents, groups) of a row from its answer text up to the rationale's opening
    quote, read by the answer parser (the rationale closed empty)."""
    h = parse_answer(answer_prefix + '"}', list(ids))
    return dict(h.intents), [list(g) for g in h.groups]


class GroundedRationale(RationaleRule):
    """SAATT's rationale rule with a per-row :class:`ClauseLanguage` of grounded clauses."""

    def __init__(self, clauses: Sequence[Clause], ids: Sequence[int]) -> None:
        self.clauses = tuple(clauses)
        self.ids = tuple(sorted(int(i) for i in ids))
        self._languages: dict[tuple, ClauseLanguage] = {}

    def language(self, answer_prefix: str) -> ClauseLanguage | None:
        """The language of the row whose answer so far is ``answer_prefix`` (ends with
        the rationale's opener); None (free text) if no clause applies."""
        if not answer_prefix.endswith(RATIONALE_KEY):
            return None
        try:
            intents, groups = row_reading(answer_prefix, self.ids)
        except ValueError:
            return None
        texts = clauses_for_row(self.clauses, intents, groups)
        if not texts:
            return None
        key = tuple(texts)
        lang = self._languages.get(key)
        if lang is None:
            lang = self._languages[key] = ClauseLanguage(texts, MAX_CLAUSES, SEPARATOR, ".")
        return lang

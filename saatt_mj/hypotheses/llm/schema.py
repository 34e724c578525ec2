"""The answer format (a JSON schema per set of visible pedestrians) and its parser.

An answer names every visible pedestrian once, in id order::

    {"P0":{"motion":"still","intent":"constant_velocity","facing":"P1","with":"P1"},
     "P1":{"motion":"still","intent":"constant_velocity","facing":"P0","with":"P0"},
     "rationale":"P0 and P1 talk face to face."}

``motion`` and ``facing`` repeat the scene's key facts (forced, not sampled);
``with`` names another member of the pedestrian's social group (or ``"none"``); the
groups of a hypothesis are the connected components of these links. The schema is what
lm-format-enforcer enforces while decoding; :func:`parse_answer` turns a raw answer into
a :class:`Hypothesis` or says why it cannot be used.
"""

from __future__ import annotations

import json
import re
from typing import Any

from saatt_mj.types import INTENTS, Hypothesis

RATIONALE_MAX_CHARS = 160
NONE = "none"


def ped_key(ped_id: int) -> str:
    return f"P{int(ped_id)}"


def answer_schema(
    ped_ids: list[int],
    cues: dict[int, tuple[str, str | None]] | None = None,
    partners: dict[int, tuple[int, ...]] | None = None,
) -> dict[str, Any]:
    """JSON schema of an answer for ``ped_ids`` (fixed key order: ids ascending, rationale).

    With ``cues`` (motion, facing whom) per pedestrian, its object carries ``"motion"``
    before the intent and ``"facing"`` before the group link, each fixed to its value (a
    one-value enum, so the decoder writes it without sampling). With ``partners``, a
    pedestrian's ``"with"`` may name only its partners (none: ``"none"`` is forced).
    """
    ids = sorted(int(i) for i in ped_ids)
    props: dict[str, Any] = {}
    for i in ids:
        if partners is None:
            others = [ped_key(j) for j in ids if j != i]
        else:
            others = [ped_key(j) for j in partners.get(i, ()) if j != i and j in ids]
        fields: dict[str, Any] = {}
        cue = (cues or {}).get(i)
        if cue is not None:
            fields["motion"] = {"type": "string", "enum": [cue[0]]}
        fields["intent"] = {"type": "string", "enum": list(INTENTS)}
        if cue is not None and cue[1] is not None:  # the trained prompt forces no facing
            fields["facing"] = {"type": "string", "enum": [cue[1]]}
        fields["with"] = {"type": "string", "enum": [NONE, *others]}
        props[ped_key(i)] = {
            "type": "object",
            "properties": fields,
            "required": list(fields),
            "additionalProperties": False,
        }
    props["rationale"] = {"type": "string", "maxLength": RATIONALE_MAX_CHARS}
    return {
        "type": "object",
        "properties": props,
        "required": [*[ped_key(i) for i in ids], "rationale"],
        "additionalProperties": False,
    }


def _groups_from_links(links: dict[int, int | None]) -> list[list[int]]:
    parent = {i: i for i in links}

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, j in links.items():
        if j is not None and j in parent and j != i:
            parent[find(i)] = find(j)
    comps: dict[int, list[int]] = {}
    for i in links:
        comps.setdefault(find(i), []).append(i)
    return sorted(sorted(c) for c in comps.values() if len(c) >= 2)


def _first_json_object(text: str) -> Any:
    """The first JSON object in ``text`` (models may wrap it in prose or code fences)."""
    start = text.find("{")
    dec = json.JSONDecoder()
    while start != -1:
        try:
            obj, _ = dec.raw_decode(text[start:])
            return obj
        except json.JSONDecodeError:
            start = text.find("{", start + 1)
    raise ValueError("no JSON object in the output")


def _pid(value: Any, ped_ids: set[int]) -> int | None:
    if value is None:
        return None
    m = re.fullmatch(r"\s*[Pp]?(\d+)\s*", str(value))
    if m and int(m.group(1)) in ped_ids:
        return int(m.group(1))
    return None


def parse_answer(text: str, ped_ids: list[int]) -> Hypothesis:
    """The hypothesis in a raw answer; raises ValueError saying why it cannot be used.

    Accepts the enforced format above and, for unconstrained decoding, the looser
    ``{"intents": {"0": ...}, "groups": [[0, 1]], "rationale": ...}``. Every visible
    pedestrian must get a valid intent.
    """
    obj = _first_json_object(text)
    if not isinstance(obj, dict):
        raise ValueError("the output is not a JSON object")
    ids = sorted(int(i) for i in ped_ids)
    idset = set(ids)
    intents: dict[int, str] = {}
    links: dict[int, int | None] = {i: None for i in ids}
    extra_groups: list[list[int]] = []
    if isinstance(obj.get("intents"), dict):
        for k, v in obj["intents"].items():
            pid = _pid(k, idset)
            if pid is not None and v in INTENTS:
                intents[pid] = v
        for g in obj.get("groups") or []:
            if isinstance(g, list):
                members = sorted({p for p in (_pid(x, idset) for x in g) if p is not None})
                if len(members) >= 2:
                    extra_groups.append(members)
    else:
        for i in ids:
            entry = obj.get(ped_key(i))
            if not isinstance(entry, dict):
                continue
            if entry.get("intent") in INTENTS:
                intents[i] = entry["intent"]
            links[i] = _pid(entry.get("with"), idset)
    missing = [i for i in ids if i not in intents]
    if missing:
        raise ValueError(f"no valid intent for pedestrian(s) {missing}")
    groups = _groups_from_links(links)
    for g in extra_groups:  # merge overlapping groups of the loose format
        merged = set(g)
        keep = []
        for h in groups:
            if merged & set(h):
                merged |= set(h)
            else:
                keep.append(h)
        groups = sorted([*keep, sorted(merged)])
    rationale = obj.get("rationale", "")
    if not isinstance(rationale, str):
        rationale = str(rationale)
    rationale = " ".join(rationale.split())[:RATIONALE_MAX_CHARS]
    if not rationale:
        rationale = "(no rationale given)"
    return Hypothesis.make(intents, groups, rationale)

"""Is a rationale faithful to the scene it explains? (issue 12, ``rationale_faithful``)

A rationale is *faithful* when it names only visible pedestrians and each of its
statements about motion, facing and groups agrees with what the observation shows, as
:mod:`saatt_mj.hypotheses.cues` reads it (the same cues the trained model's prompt and
the training targets use). Intents ("P0 will yield", "P1 rushes to cross") are
predictions, not observations: they are scored by intent accuracy, not here. A rationale
with no checkable statement (the oracle's ``"oracle"``, a fallback's reason) is
faithful: it says nothing false.

How the checker reads a rationale (rules, no model):

1. **Names.** ``P3``, ``p3``, ``P0+P1``, ``pedestrian 2``, ``pedestrians 0+1 and 2+3``
   name pedestrians; ``W``, ``the wheelchair``, ``the chair``, ``I``, ``we`` name the
   chair. Every named pedestrian must be visible.
2. **Clauses.** The text is cut at ``. ; : ! ?``, at commas (a comma between two names
   joins them), at ``so thus hence therefore because since while whereas but then
   although though yet``, and at ``and`` when a new name follows a finished statement
   (``P0 slows down and P1 speeds up``; ``P0 and P1 stand`` keeps one subject). A
   clause's subject is its leading run of names; a clause led by ``they``, ``both``,
   ``he``, ``she``, ``it``... takes the previous clause's subject. Clauses about the
   chair (``so W passes around them``) are plans: only their names are checked.
   With ``+`` in a run (``pedestrians 0+1 and 2+3``) each ``+`` unit is its own set.
3. **Statements** of a clause about its subject, each with an optional negation
   (``not``, ``n't``, ``never``, ``no``, ``no longer`` within the three words before):

   * motion (skipped after ``will``, ``would``, ``may``, ``might``, ``could``, ``can``,
     ``to``... : a prediction): *stands / still / waits* -> motion ``still`` or
     ``stopping``; *walks / moves / crosses / heads / approaches* -> walking
     (``walking steady``, ``slowing down``, ``speeding up``); *speeds up / hurries /
     accelerates / faster* -> ``speeding up``; *slows (down) / decelerates* ->
     ``slowing down`` or ``stopping``; *stops / halts* -> ``stopping``, ``slowing down``
     or ``still``; *steady / steadily / constant pace / keeps its pace / walks on* ->
     ``walking steady`` or ``still``;
   * facing: *face to face / facing each other / look at each other / toward each
     other* -> every member faces the others' centre (within
     ``cues.GROUP_FACING_TOL_DEG``); *back to back / facing away from each other* ->
     each faces away from each other (within ``cues.FACING_TOL_DEG``); *side by side /
     walk together / shoulder to shoulder* -> pair relation ``side by side`` or
     ``walking together``; *faces / looks at / turned to X* (X a name or W) -> X is in
     the pedestrian's ``faces``; *faces / looks / turned away (from X)* -> X (default W)
     is not;
   * groups: *group / together / talk / converse / chat / interact / with each other /
     couple / friends* -> the subject (plus the names after ``with``) lies within one
     observed cluster (``SceneCues.clusters``: pairs linked face to face or walking
     together); one person: is in some cluster. Negated (``not a group``), or *alone /
     strangers / separately / independently / on its own* -> the opposite;
   * reaction (past, from ``Scene.memory``): *gave way (to W) / made way / let W pass*
     -> reaction cue ``gave way``; *sped up / hurried ahead of W / rushed ahead* ->
     reaction cue ``sped up``;
   * *nobody / no one / no pedestrians* (no subject) -> no pedestrian is visible.

   A statement needing two people (face to face, back to back, side by side) made of
   one person is false.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from saatt_mj.hypotheses import cues as C
from saatt_mj.hypotheses.base import Scene

# --------------------------------------------------------------------------- lexicon
_TOKEN = re.compile(
    r"(?P<peds>\b(?:[Pp]ed(?:estrian)?s?|[Pp]ersons?)\s+\d+(?:\s*(?:\+|,|&|and)\s*\d+)*)"
    r"|(?P<ped>\b[Pp]\d+(?:\s*\+\s*[Pp]?\d+)*\b)"
    r"|(?P<chair>\bW\b|\bthe wheelchair\b|\bwheelchair\b|\bthe chair\b|\bI\b|\bi\b|\bwe\b)"
    r"|(?P<punct>[.;:!?,()])"
    r"|(?P<word>[A-Za-z][A-Za-z_']*)"
)
CONNECTORS = frozenset(
    "so thus hence therefore because since while whereas but then although though yet".split()
)
PRONOUNS = frozenset("they them both he she it each neither either these those".split())
# a clause led by these (", a group", ", not a group") is said of the previous subject
APPOSITIVES = frozenset("a an not no".split())
# "the ..." leads a clause about the previous subject only with one of these next
THE_PLURALS = frozenset("two three four pair group people pedestrians couple".split())
LEADING_FILLER = frozenset("and also both only here now just".split())
NEGATIONS = frozenset("not never no nor neither isn't aren't doesn't don't won't".split())
MODALS = frozenset(
    "will would may might could can should shall to 'll likely probably about expected".split()
)
JOINERS = frozenset(["and", "&", "or"])

WALKING_MOTIONS = frozenset({"walking steady", "slowing down", "speeding up"})
# motion statement -> the motion cues it agrees with
MOTION_CLAIMS: tuple[tuple[str, re.Pattern[str], frozenset[str]], ...] = tuple(
    (name, re.compile(rx), frozenset(ok))
    for name, rx, ok in (
        (
            "still",
            r"\bstand(?:s|ing)?\b|\bstood\b|\bstationary\b|\bmotionless\b|\bidle\b"
            r"|\bwait(?:s|ing)?\b|\bstays? (?:still|put|in place)\b"
            r"|\bstill\b(?! (?:walk|mov|cross|head|approach|go|com))",
            {"still", "stopping"},
        ),
        (
            "walking",
            r"\bwalk(?:s|ing|ed)?\b|\bmov(?:es|ing)\b|\bcross(?:es|ing)?\b|\bhead(?:s|ing)\b"
            r"|\bapproach(?:es|ing)\b|\bcom(?:es|ing) (?:toward|towards|closer|near)",
            WALKING_MOTIONS,
        ),
        (
            "speeding up",
            r"\bspeed(?:s|ing)? up\b|\bhurr(?:y|ies|ying|ied)\b|\baccelerat\w*|\bfaster\b"
            r"|\bquicken\w*|\bpicks? up (?:the |its |his |her )?(?:pace|speed)\b",
            {"speeding up"},
        ),
        (
            "slowing down",
            r"\bslow(?:s|ing|ed)?\b|\bslower\b|\bdecelerat\w*|\bbrak(?:es|ing)\b",
            {"slowing down", "stopping"},
        ),
        (
            "stopping",
            r"\bstop(?:s|ping|ped)?\b|\bhalt(?:s|ing|ed)?\b",
            {"stopping", "slowing down", "still"},
        ),
        (
            "steady",
            r"\bstead(?:y|ily)\b|\bconstant (?:speed|pace)\b|\bsame (?:speed|pace)\b"
            r"|\bkeeps? (?:its|his|her|their|a|the) (?:pace|speed)\b|\bwalks? on\b"
            r"|\bcarr(?:y|ies) on\b|\bcontinu(?:es|ing)\b|\beven pace\b",
            {"walking steady", "still"},
        ),
    )
)
MUTUAL_FACING = re.compile(
    r"\bface to face\b|\bfac(?:e|es|ing) (?:each other|one another|the other)\b"
    r"|\blook(?:s|ing)? at (?:each other|one another)\b|\btowards? each other\b"
    r"|\bin front of each other\b"
)
BACK_TO_BACK = re.compile(
    r"\bback to back\b|\bbacks? to each other\b"
    r"|\b(?:fac(?:e|es|ing)|turn(?:s|ed)?|look(?:s|ing)?) away from each other\b"
    r"|\bfac(?:e|es|ing) (?:apart|opposite (?:ways|directions))\b"
)
SIDE_BY_SIDE = re.compile(r"\bside by side\b|\bwalk(?:s|ing)? together\b|\bshoulder to shoulder\b")
FACES_NAMED = re.compile(
    r"\b(?:fac(?:e|es|ing)|look(?:s|ing)? at|turn(?:s|ed)? to(?:wards?)?)"
    r"((?: (?:the |and )?(?:P\d+|W))+)\b"
)
FACES_AWAY = re.compile(
    r"\b(?:fac(?:e|es|ing)|look(?:s|ing)?|turn(?:s|ed)?) away\b(?! from each other)"
    r"(?: from((?: (?:the |and )?(?:P\d+|W))+))?"
)
GROUP_WORDS = re.compile(
    r"\bgroups?\b|\btogether\b|\bconvers\w*|\btalk(?:s|ing)?\b|\bchat\w*|\binteract\w*"
    r"|\bwith each other\b|\bcouple\b|\bfriends\b|\bcompanions?\b|\bhuddle\b"
)
NOT_GROUP_WORDS = re.compile(
    r"\balone\b|\bstrangers\b|\bseparately\b|\bindependently\b|\bunrelated\b"
    r"|\bon (?:its|his|her|their) own\b|\bby (?:himself|herself|itself|themselves)\b"
)
# "nobody is around / visible": nobody visible ("no one is near W" is not checked)
# "heads for W's path": cues' heads_for_path (closest approach < 1.5 m within 6 s)
HEADS_FOR_PATH = re.compile(
    r"\b(?:head(?:s|ing)? (?:for|toward|towards|into|to)|cross(?:es|ing)?) W(?: s)? path\b"
)
# reaction statements (what it did earlier, ``cues.REACTIONS``) -> the reaction cue
REACTION_CLAIMS: tuple[tuple[re.Pattern[str], str], ...] = (
    (re.compile(r"\b(?:gave|made|gives|makes) way\b|\blet W pass\b"), "gave way"),
    (re.compile(r"\bsped up\b|\b(?:hurried|rushed|sped) ahead\b"), "sped up"),
)
NOBODY = re.compile(
    r"\b(?:no one|nobody|no-one|no pedestrians?|no people)\b(?!.*\b(?:near|close|nearby)\b)"
)
WITH_NAMES = re.compile(r"\bwith((?: (?:and )?P\d+)+)")
NAME = re.compile(r"P(\d+)|W")


# ---------------------------------------------------------------------------- parsing
@dataclass
class _Token:
    kind: str  # "ped", "chair", "punct", "word"
    text: str
    units: tuple[tuple[int, ...], ...] = ()  # ped: the + units
    plus: bool = False


def _ped_units(text: str, word_form: bool) -> tuple[tuple[tuple[int, ...], ...], bool]:
    if word_form:  # "pedestrians 0+1 and 2" -> "0+1 and 2"
        text = text[re.search(r"\d", text).start() :]
    plus = "+" in text
    if plus:
        units = [
            tuple(int(n) for n in re.findall(r"\d+", u))
            for u in re.split(r"\s*(?:,|&|and)\s*", text)
        ]
    else:
        units = [tuple(int(n) for n in re.findall(r"\d+", text))]
    return tuple(u for u in units if u), plus


def tokenize(text: str) -> list[_Token]:
    """Names, the chair, punctuation and lower-case words; hyphens read as spaces
    ("face-to-face", "P0-P1", "and-P1")."""
    out = []
    for m in _TOKEN.finditer(text.replace("-", " ")):
        kind = m.lastgroup or "word"
        s = m.group(0)
        if kind == "peds":
            units, plus = _ped_units(s, True)
            out.append(_Token("ped", s, units, plus))
        elif kind == "ped":
            units, plus = _ped_units(s, False)
            out.append(_Token("ped", s, units, plus))
        elif kind == "word":
            out.append(_Token("word", s.lower()))
        else:
            out.append(_Token(kind, s))
    return out


@dataclass
class Clause:
    """A clause: who it is about (sets of ids, or the chair) and its predicate text."""

    subject: tuple[tuple[int, ...], ...]  # sets of pedestrian ids (empty: none)
    about_chair: bool
    predicate: str  # lower-case words, names as P<i> / W
    inherited: bool = False


def _render(t: _Token) -> str:
    if t.kind == "ped":
        return " and ".join("+".join(f"P{i}" for i in u) for u in t.units)
    if t.kind == "chair":
        return "W"
    return t.text


def split_clauses(text: str) -> list[Clause]:
    """Cut a rationale into clauses with their subjects (see the module docstring)."""
    toks = tokenize(text)
    # a comma between two names joins them ("P0, P1 and P2 stand")
    for i in range(1, len(toks) - 1):
        if toks[i].text == "," and toks[i - 1].kind == "ped" and toks[i + 1].kind == "ped":
            toks[i] = _Token("word", "and")
    raw: list[list[_Token]] = [[]]
    for i, t in enumerate(toks):
        if t.kind == "punct" or (t.kind == "word" and t.text in CONNECTORS):
            raw.append([])
            continue
        if (
            t.kind == "word"
            and t.text == "and"
            and i + 1 < len(toks)
            and toks[i + 1].kind in ("ped", "chair")
            and raw[-1]
            and raw[-1][-1].kind == "word"
            and raw[-1][-1].text not in JOINERS
            and any(x.kind == "word" for x in raw[-1])
        ):
            raw.append([])
            continue
        raw[-1].append(t)
    clauses: list[Clause] = []
    last_subject: tuple[tuple[int, ...], ...] = ()
    for toks_c in raw:
        j = 0
        while j < len(toks_c) and toks_c[j].kind == "word" and toks_c[j].text in LEADING_FILLER:
            j += 1
        if j >= len(toks_c):
            continue
        first = toks_c[j]
        units: list[tuple[int, ...]] = []
        plus = False
        about_chair = inherited = False
        if first.kind == "ped":
            k = j
            while k < len(toks_c):
                t = toks_c[k]
                if t.kind == "ped":
                    units.extend(t.units)
                    plus = plus or t.plus
                elif not (t.kind == "word" and t.text in JOINERS):
                    break
                k += 1
            rest = toks_c[k:]
            subject = tuple(units) if plus else (tuple(sorted({i for u in units for i in u})),)
            last_subject = subject
        elif first.kind == "chair":
            subject, rest, about_chair = (), toks_c[j + 1 :], True
        elif (
            last_subject
            and first.kind == "word"
            and (
                first.text in PRONOUNS
                or (
                    first.text == "the"
                    and j + 1 < len(toks_c)
                    and toks_c[j + 1].text in THE_PLURALS
                )
            )
        ):
            skip = 2 if first.text == "the" else 1
            subject, rest, inherited = last_subject, toks_c[j + skip :], True
        elif (
            last_subject
            and first.kind == "word"
            and first.text in APPOSITIVES
            and GROUP_WORDS.search(" ".join(_render(t) for t in toks_c[j:]))
        ):  # "P0 and P1 stand face to face, a group" / ", not a group"
            subject, rest, inherited = last_subject, toks_c[j:], True
        else:
            subject, rest = (), toks_c[j:]
        predicate = " ".join(_render(t) for t in rest)
        clauses.append(Clause(subject, about_chair, predicate, inherited))
    return clauses


# --------------------------------------------------------------------------- checking
@dataclass(frozen=True)
class Verdict:
    """The checker's answer: faithful or not, why not, and how many statements it checked."""

    faithful: bool
    problems: tuple[str, ...] = ()
    statements: int = 0
    named: tuple[int, ...] = field(default=())


def _negated(pred: str, start: int, window: int = 3) -> bool:
    before = pred[:start].split()[-window:]
    return any(w in NEGATIONS or w.endswith("n't") for w in before)


def _modal(pred: str, start: int) -> bool:
    before = pred[:start].split()[-2:]
    return any(w in MODALS for w in before)


def _names_in(text: str) -> list[str]:
    return [m.group(0) for m in NAME.finditer(text or "")]


def _pstr(ids: tuple[int, ...]) -> str:
    return "+".join(f"P{i}" for i in ids)


def _faces_centre(scene: Scene, members: tuple[int, ...]) -> bool:
    by_id = {p.id: p for p in scene.obs.pedestrians}
    for i in members:
        others = [by_id[j].xy for j in members if j != i]
        if not C.faces(by_id[i].yaw, by_id[i].xy, np.mean(others, axis=0), C.GROUP_FACING_TOL_DEG):
            return False
    return True


def _back_to_back(scene: Scene, a: int, b: int) -> bool:
    by_id = {p.id: p for p in scene.obs.pedestrians}
    pa, pb = by_id[a], by_id[b]
    return C.faces(pa.yaw + math.pi, pa.xy, pb.xy) and C.faces(pb.yaw + math.pi, pb.xy, pa.xy)


def _side_by_side(scene: Scene, cues: C.SceneCues, a: int, b: int) -> bool:
    pc = cues.pair(a, b)  # pairs farther than GROUP_DISTANCE_M are neither
    return pc is not None and pc.relation in ("side by side", "walking together")


def _pairs(ids: tuple[int, ...]) -> list[tuple[int, int]]:
    return [(a, b) for n, a in enumerate(ids) for b in ids[n + 1 :]]


def _linked(scene: Scene, cues: C.SceneCues, ids: tuple[int, ...]) -> bool:
    """Every pair of ``ids`` shows a group relation itself (one person: is in a cluster)."""
    if len(ids) == 1:
        return any(ids[0] in c for c in cues.clusters)
    for a, b in _pairs(ids):
        pc = cues.pair(a, b)  # None: farther apart than GROUP_DISTANCE_M
        if pc is None or pc.relation not in C.GROUP_RELATIONS:
            return False
    return True


def _in_one_cluster(cues: C.SceneCues, ids: tuple[int, ...]) -> bool:
    if len(ids) == 1:
        return any(ids[0] in c for c in cues.clusters)
    return any(set(ids) <= set(c) for c in cues.clusters)


def check_rationale(rationale: str, scene: Scene) -> Verdict:
    """Whether ``rationale`` is faithful to ``scene`` (see the module docstring)."""
    text = (rationale or "").strip()
    if not text or text.lower().startswith("fallback:"):
        return Verdict(True)
    visible = {p.id for p in scene.obs.pedestrians}
    clauses = split_clauses(text)
    problems: list[str] = []
    named = sorted({i for t in tokenize(text) if t.kind == "ped" for u in t.units for i in u})
    for i in named:
        if i not in visible:
            problems.append(f"names P{i}, who is not visible")
    cues = C.scene_cues(scene) if visible else None
    n = 0

    def claim(ok: bool, negated: bool, who: str, said: str, fact: str) -> None:
        """One statement: ``ok`` whether the plain statement holds in the scene."""
        nonlocal n
        n += 1
        if ok == negated:
            problems.append(f"{who}: says {'not ' if negated else ''}'{said}', but {fact}")

    for cl in clauses:
        pred = cl.predicate
        if not cl.subject:
            if not cl.about_chair:
                for m in NOBODY.finditer(pred):
                    claim(not visible, False, "scene", m.group(0), f"{len(visible)} are visible")
            continue
        for unit in cl.subject:
            if any(i not in visible for i in unit) or cues is None:
                continue  # already reported
            label = _pstr(unit)
            for _kind, rx, ok in MOTION_CLAIMS:
                for m in rx.finditer(pred):
                    if _modal(pred, m.start()):
                        continue
                    for i in unit:
                        motion = cues.peds[i].motion
                        claim(
                            motion in ok,
                            _negated(pred, m.start()),
                            f"P{i}",
                            m.group(0),
                            f"its motion is {motion}",
                        )
                    break  # one statement per kind and clause
            m = HEADS_FOR_PATH.search(pred)
            if m is not None:
                for i in unit:
                    c = cues.peds[i]
                    claim(
                        c.heads_for_path,
                        _negated(pred, m.start()),
                        f"P{i}",
                        m.group(0).replace("W s", "W's"),
                        f"its closest approach to W's path is {c.approach_m:.1f} m in "
                        f"{c.approach_s:.1f} s",
                    )
            for rx, reaction in REACTION_CLAIMS:
                m = rx.search(pred)
                if m is None:
                    continue
                for i in unit:
                    seen = cues.peds[i].reaction
                    claim(
                        seen == reaction,
                        _negated(pred, m.start()),
                        f"P{i}",
                        m.group(0),
                        f"its reaction cue is {seen or 'none'}",
                    )
            objects = tuple(
                int(x[1:])
                for x in _names_in(pred)
                if x != "W" and int(x[1:]) in visible and int(x[1:]) not in unit
            )
            for rx, what in (
                (MUTUAL_FACING, "facing each other"),
                (BACK_TO_BACK, "back to back"),
                (SIDE_BY_SIDE, "side by side"),
            ):
                m = rx.search(pred)
                if m is None:
                    continue
                members = tuple(sorted(set(unit) | set(objects)))
                neg = _negated(pred, m.start())
                if len(members) < 2:
                    claim(False, neg, label, m.group(0), "that needs two visible people")
                    continue
                if what == "facing each other":
                    ok = _faces_centre(scene, members)
                elif what == "back to back":
                    ok = all(_back_to_back(scene, a, b) for a, b in _pairs(members))
                else:
                    ok = all(_side_by_side(scene, cues, a, b) for a, b in _pairs(members))
                claim(ok, neg, _pstr(members), m.group(0), f"they are {'' if ok else 'not '}{what}")
            for m in FACES_NAMED.finditer(pred):
                neg = _negated(pred, m.start())
                for target in _names_in(m.group(1)):
                    if target != "W" and int(target[1:]) not in visible:
                        continue
                    for i in unit:
                        if target == f"P{i}":
                            continue
                        claim(
                            target in cues.peds[i].faces,
                            neg,
                            f"P{i}",
                            m.group(0),
                            f"it faces {', '.join(cues.peds[i].faces) or 'nobody'}",
                        )
            for m in FACES_AWAY.finditer(pred):
                targets = _names_in(m.group(1)) or ["W"]
                for target in targets:
                    for i in unit:
                        claim(
                            target not in cues.peds[i].faces,
                            _negated(pred, m.start()),
                            f"P{i}",
                            m.group(0),
                            f"it faces {', '.join(cues.peds[i].faces) or 'nobody'}",
                        )
            with_ids = tuple(
                int(x[1:])
                for mm in WITH_NAMES.finditer(pred)
                for x in _names_in(mm.group(1))
                if int(x[1:]) in visible
            )
            members = tuple(sorted(set(unit) | set(with_ids)))
            m = GROUP_WORDS.search(pred)
            if m is not None:
                neg = _negated(pred, m.start())
                # "a group": linked in one cluster; "not a group": refuted only by links
                # between these very people (not by a chain through others)
                grouped = _linked(scene, cues, members) if neg else _in_one_cluster(cues, members)
                claim(
                    grouped,
                    neg,
                    _pstr(members),
                    m.group(0),
                    f"the observation shows {'a' if grouped else 'no'} group",
                )
            m = NOT_GROUP_WORDS.search(pred)
            if m is not None:
                neg = _negated(pred, m.start())
                grouped = _in_one_cluster(cues, members) if neg else _linked(scene, cues, members)
                claim(
                    not grouped,
                    neg,
                    _pstr(members),
                    m.group(0),
                    f"the observation shows {'a' if grouped else 'no'} group",
                )
    return Verdict(not problems, tuple(problems), n, tuple(named))


def is_faithful(rationale: str, scene: Scene) -> bool:
    """``check_rationale(rationale, scene).faithful``."""
    return check_rationale(rationale, scene).faithful

"""The decisions as text (``decisions/...``): rationales, the chosen hypothesis per step,
the scored hypotheses and a markdown table with the source's record per call."""

from __future__ import annotations

import functools
import json
from typing import TYPE_CHECKING

import rerun as rr

from saatt_mj.recording.entities import CHOSEN, HYPOTHESES, HYPOTHESIS_TABLE, RATIONALE
from saatt_mj.types import Decision, Hypothesis, HypothesisPlanTrace

if TYPE_CHECKING:
    from saatt_mj.recording.writer import Writer


def chosen_intents(d: Decision) -> dict[int, str] | None:
    """The intents per pedestrian id of the hypothesis the decision follows, if any."""
    h = d.chosen_hypothesis
    return _intents(h) if h is not None else None


@functools.lru_cache(maxsize=4096)
def _intents(h: Hypothesis) -> dict[int, str]:
    return dict(h.intents)


def decision_text(w: Writer) -> None:
    """Rationale per decision, the chosen hypothesis per step, every scored hypothesis and
    a markdown table per source call."""
    ds = w.decisions
    if not ds:
        return
    st, tt = w.d_steps, w.d_times
    keep = [i for i, d in enumerate(ds) if d.rationale]
    if keep:
        w.send(
            RATIONALE,
            rr.TextLog.columns(text=[ds[i].rationale for i in keep], level=["INFO"] * len(keep)),
            *w.at(keep),
        )
    chosen_rows, chosen_idx = [], []
    for i, d in enumerate(ds):
        h = d.chosen_hypothesis
        if h is None:
            continue
        score = ""
        if d.scored and d.chosen is not None:
            score = f" S_total={d.scored[d.chosen].s_total:.2f}"
        elif (
            isinstance(d.plan, HypothesisPlanTrace)
            and d.chosen is not None
            and d.chosen < len(d.plan.scores)
        ):
            score = f" S_total={float(d.plan.scores[d.chosen]):.2f}"
        chosen_rows.append(f"chosen #{d.chosen}{score}: {describe(h)}")
        chosen_idx.append(i)
    if chosen_idx:
        w.send(
            CHOSEN,
            rr.TextLog.columns(text=chosen_rows, level=["INFO"] * len(chosen_rows)),
            *w.at(chosen_idx),
        )
    hyp_rows, hyp_levels, hyp_idx = [], [], []
    doc_rows: list[str] = []
    doc_idx: list[int] = []
    for i, d in enumerate(ds):
        if d.llm_called and d.scored:
            for j, sh in enumerate(d.scored):
                star = "*" if j == d.chosen else " "
                hyp_rows.append(
                    f"H{j}{star} S_total={sh.s_total:.2f} S_safety={sh.s_safety:.2f} "
                    f"S_progress={sh.s_progress:.2f} n_coll={sh.n_coll} "
                    f"bubble_violation={sh.bubble_violation}: {describe(sh.hypothesis)}"
                )
                hyp_levels.append("WARN" if sh.hypothesis.fallback else "DEBUG")
                hyp_idx.append(i)
        if d.llm_called and (d.scored or d.llm_record is not None):
            doc = hypothesis_table(d) if d.scored else f"### LLM call at step {d.step}"
            if d.llm_record is not None:
                doc += (
                    "\n\n#### LLM record\n\n```json\n"
                    + json.dumps(d.llm_record, indent=2, default=str)
                    + "\n```"
                )
            doc_rows.append(doc)
            doc_idx.append(i)
    if hyp_idx:
        w.send(
            HYPOTHESES,
            rr.TextLog.columns(text=hyp_rows, level=hyp_levels),
            st[hyp_idx],
            tt[hyp_idx],
        )
    if doc_idx:
        w.send(HYPOTHESIS_TABLE, rr.TextDocument.columns(text=doc_rows), st[doc_idx], tt[doc_idx])
        w.static_cached(
            ("md",),
            HYPOTHESIS_TABLE,
            lambda: [rr.TextDocument.from_fields(media_type="text/markdown")],
        )


@functools.lru_cache(maxsize=4096)
def describe(h: Hypothesis) -> str:
    intents = ", ".join(f"p{pid}={intent}" for pid, intent in h.intents) or "no pedestrians"
    groups = "; groups " + " ".join(str(list(g)) for g in h.groups) if h.groups else ""
    fb = " [fallback]" if h.fallback else ""
    return f"{intents}{groups}{fb} — {h.rationale}"


def hypothesis_table(d: Decision) -> str:
    lines = [
        f"### LLM call at step {d.step} ({len(d.scored)} hypotheses, chosen #{d.chosen})",
        "",
        "| # | intents | groups | S_safety | S_progress | n_coll | bubble | S_total | rationale |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for j, sh in enumerate(d.scored):
        h = sh.hypothesis
        intents = ", ".join(f"p{pid}={i}" for pid, i in h.intents)
        groups = " ".join(str(list(g)) for g in h.groups)
        mark = f"**{j}**" if j == d.chosen else str(j)
        rationale = h.rationale.replace("|", "\\|").replace("\n", " ")
        bubble = "yes" if sh.bubble_violation else "no"
        fallback = " (fallback)" if h.fallback else ""
        lines.append(
            f"| {mark} | {intents} | {groups} | {sh.s_safety:.2f} | {sh.s_progress:.2f} | "
            f"{sh.n_coll} | {bubble} | {sh.s_total:.2f} | {rationale}{fallback} |"
        )
    return "\n".join(lines)

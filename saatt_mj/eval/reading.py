"""The report's section on SAATT's reading of people (issues 4, 8 and 12).

Per scenario, over the SAATT episodes of a run: the episode columns ``intent_accuracy``,
``intent_accuracy_reacting``, ``intent_accuracy_reacting_calls``, ``group_precision``,
``group_recall``, ``needless_detours``, ``detour_steps``, ``llm_fallbacks``,
``source_calls``, ``hypothesis_coverage``, ``intent_accuracy_knowable``,
``hypothesis_coverage_knowable``, ``distinct_hypotheses`` and ``rationale_faithful``
(means over the episodes where they are defined; see :mod:`saatt_mj.metrics.reading`),
and the hypothesis-quality figures of :mod:`saatt_mj.metrics.hypothesis_quality` from
the decision logs (how often a call names the scenario's pair as a group, how often the
chosen hypothesis has a group, the intent distribution).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from saatt_mj import registry
from saatt_mj.errors import SaattError
from saatt_mj.eval.store import RunStore, as_float, episode_name
from saatt_mj.metrics.hypothesis_quality import quality_figures
from saatt_mj.scenarios import load

COLUMNS = (
    "intent_accuracy",
    "intent_accuracy_reacting",
    "intent_accuracy_reacting_calls",
    "group_precision",
    "group_recall",
    "needless_detours",
    "detour_steps",
    "llm_fallbacks",
    "source_calls",
    "hypothesis_coverage",
    "intent_accuracy_knowable",
    "hypothesis_coverage_knowable",
    "distinct_hypotheses",
    "rationale_faithful",
)


def _mean(values: list[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return sum(finite) / len(finite) if finite else math.nan


def _pair_of(scenario_source: str, seed: int) -> tuple[int, ...]:
    """The scenario's true group, else its first two pedestrians (e.g. B_back's pair)."""
    try:
        layout = load(scenario_source).sample(seed)
    except SaattError:
        return (0, 1)
    return tuple(layout.groups[0]) if layout.groups else (0, 1)


def reading_summary(
    run_dir: Path, rows: list[dict[str, Any]], scenario_sources: dict[str, str]
) -> dict[str, Any]:
    """Per scenario: the SAATT episodes' reading columns and hypothesis-quality figures."""
    store = RunStore(Path(run_dir))
    out: dict[str, Any] = {}
    reader = registry.proposed_method() or "saatt"
    for scenario in dict.fromkeys(r["scenario"] for r in rows):
        saatt = [r for r in rows if r["scenario"] == scenario and r["method"] == reader]
        if not saatt:
            continue
        entry: dict[str, Any] = {"episodes": len(saatt)}
        for col in COLUMNS:
            entry[col] = _mean([as_float(r.get(col, "")) for r in saatt])
        decisions: list[dict[str, Any]] = []
        pair: tuple[int, ...] = (0, 1)
        for r in saatt:
            path = store.dec_dir / f"{episode_name(scenario, reader, r['seed'])}.jsonl"
            if not path.is_file():
                continue
            decisions += [
                json.loads(line) for line in path.read_text().splitlines() if line.strip()
            ]
            pair = _pair_of(scenario_sources.get(scenario, scenario), int(r["seed"]))
        entry["quality"] = quality_figures(decisions, pair)
        out[scenario] = entry
    return out


def _fmt(v: Any) -> str:
    return "–" if not isinstance(v, (int, float)) or not math.isfinite(v) else f"{v:.2f}"


def heldout_figures_of(model_id: str | None) -> dict[str, Any] | None:
    """The held-out figures (``python -m saatt_mj.training.heldout --write-manifest``) of
    the committed adapter when ``model_id`` names it (``lora:<dir>:<sha256[:16]>@...``),
    else None (another adapter, the base model, no manifest figures)."""
    from saatt_mj.hypotheses.llm.loader import trained_adapter_dir
    from saatt_mj.training.lora import MANIFEST_FILE

    parts = str(model_id or "").split(":", 2)
    if len(parts) < 3 or parts[0] != "lora":
        return None
    ad = trained_adapter_dir()
    try:
        man = json.loads((ad / MANIFEST_FILE).read_text())
    except (OSError, ValueError):
        return None
    sha = parts[2].split("@")[0].split("|")[0]
    if parts[1] != ad.name or not str(man.get("adapter_sha256", "")).startswith(sha):
        return None
    models = (man.get("heldout_figures") or {}).get("models") or []
    return next((m for m in models if m.get("llm") == "trained"), None)


def reading_md(
    summary: dict[str, Any], source: str, heldout: dict[str, Any] | None = None
) -> list[str]:
    """Markdown tables of :func:`reading_summary`: reading people, then the source's calls;
    ``heldout``: the adapter's figures on the generator's held-out seeds, shown beside
    them (:func:`heldout_figures_of`)."""
    if not summary:
        return []
    lines = [
        f"## SAATT's reading of people (hypothesis source: {source})",
        "",
        "Means over SAATT's episodes (– where undefined). intent accuracy: share of decisions "
        "whose chosen hypothesis gives every pedestrian its true intent; after reaction: the "
        "same over the decisions once a yielder or rusher has started reacting (pedestrians "
        "not yet reacting left out); read after reaction: the same over the decisions acting "
        "on a call made after the reaction started (the trigger's latency left out); "
        "group precision / recall: named groups against the "
        "scenario's true groups; needless detours: detours started around people who are not "
        "a group.",
        "",
        "| scenario | episodes | intent accuracy | after reaction | read after reaction "
        "| group precision | group recall | needless detours | detour steps "
        "| chosen intents (yield / rush / const.) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for scenario, e in summary.items():
        ci = e["quality"].get("chosen_intent_distribution", {})
        intents = " / ".join(
            _fmt(ci.get(k, math.nan)) for k in ("yield", "rush", "constant_velocity")
        )
        lines.append(
            f"| {scenario} | {e['episodes']} | {_fmt(e['intent_accuracy'])} "
            f"| {_fmt(e['intent_accuracy_reacting'])} "
            f"| {_fmt(e['intent_accuracy_reacting_calls'])} | {_fmt(e['group_precision'])} "
            f"| {_fmt(e['group_recall'])} | {_fmt(e['needless_detours'])} "
            f"| {_fmt(e['detour_steps'])} | {intents} |"
        )
    lines += [
        "",
        "Per hypothesis-source call. calls: per episode; coverage: share of calls with the "
        "true intents among the k hypotheses; knowable: the reading against what a reader "
        "can know at the call (a yielder's or rusher's intent while it reacts, 1 s after, "
        "and while its reaction cue shows; the training labels' rule) on the pedestrians "
        "the source answered for: accuracy per pedestrian of the most frequent hypothesis, "
        "and coverage; distinct: distinct "
        "hypotheses per call; faithful: share of calls whose chosen rationale names only "
        "visible pedestrians and states only what the observation shows (docs/reading.md); "
        "fallbacks: unusable samples per episode; naming the pair: share of calls grouping "
        "the scenario's pair; chosen has a group: share of decisions.",
        "",
        "| scenario | calls | coverage | knowable accuracy | knowable coverage | distinct "
        "| faithful | fallbacks | calls naming the pair | chosen has a group |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for scenario, e in summary.items():
        q = e["quality"]
        lines.append(
            f"| {scenario} | {_fmt(e['source_calls'])} | {_fmt(e['hypothesis_coverage'])} "
            f"| {_fmt(e['intent_accuracy_knowable'])} "
            f"| {_fmt(e['hypothesis_coverage_knowable'])} | {_fmt(e['distinct_hypotheses'])} "
            f"| {_fmt(e['rationale_faithful'])} "
            f"| {_fmt(e['llm_fallbacks'])} | {_fmt(q.get('pair_named_call_rate'))} "
            f"| {_fmt(q.get('chosen_group_rate'))} |"
        )
    if heldout:
        lines += [
            "",
            f"The same adapter on the training generator's held-out seeds "
            f"({heldout.get('calls', '?')} calls, its manifest): intent accuracy "
            f"{_fmt(heldout.get('intent_accuracy'))} per listed pedestrian (compare "
            f"knowable accuracy), hypothesis coverage {_fmt(heldout.get('hypothesis_coverage'))} "
            f"(intents and groups), group precision / recall "
            f"{_fmt(heldout.get('group_precision'))} / {_fmt(heldout.get('group_recall'))}, "
            f"faithful {_fmt(heldout.get('rationale_faithful'))}. Figures well below these "
            "on a scenario show what generated scenes did not teach.",
        ]
    return lines + [""]


# ------------------------------------------------------------ runs side by side
COMPARE_COLUMNS: tuple[tuple[str, str], ...] = (
    ("intent_accuracy", "intent acc."),
    ("intent_accuracy_reacting", "after reaction"),
    ("intent_accuracy_reacting_calls", "read after reaction"),
    ("group_precision", "group prec."),
    ("group_recall", "group rec."),
    ("needless_detours", "needless detours"),
    ("hypothesis_coverage", "coverage"),
    ("intent_accuracy_knowable", "knowable acc."),
    ("hypothesis_coverage_knowable", "knowable coverage"),
    ("distinct_hypotheses", "distinct"),
    ("rationale_faithful", "faithful"),
    ("llm_fallbacks", "fallbacks"),
)


def _run_label(run_dir: Path) -> str:
    """A run's source for the comparison: ``hypotheses`` (and the model id for an LLM)."""
    try:
        rj = json.loads((run_dir / "run.json").read_text())
    except (OSError, ValueError):
        return run_dir.name
    source = str((rj.get("config") or {}).get("hypotheses") or "?")
    model = rj.get("model_id")
    if model and model != source:
        return f"{source} ({Path(str(model)).name})"
    return source


def compare_md(run_dirs: list[Path]) -> list[str]:
    """One markdown table per scenario: the reading figures of several runs (sources) side
    by side, from each run's ``hypotheses.json`` (written by the report).

    Raises:
        SaattError: a run has no readable hypotheses.json.
    """
    summaries = []
    for d in run_dirs:
        path = Path(d) / "hypotheses.json"
        try:
            summaries.append((_run_label(Path(d)), json.loads(path.read_text())))
        except (OSError, ValueError) as exc:
            raise SaattError(f"{path}: cannot read the reading summary ({exc})") from None
    scenarios = list(dict.fromkeys(s for _, summary in summaries for s in summary))
    head = "| scenario | source | episodes | " + " | ".join(t for _, t in COMPARE_COLUMNS) + " |"
    lines = [head, "|" + "---|" * (3 + len(COMPARE_COLUMNS))]
    for scenario in scenarios:
        for label, summary in summaries:
            e = summary.get(scenario)
            if e is None:
                continue
            cells = [
                _fmt(e.get(c) if e.get(c) is not None else math.nan) for c, _ in COMPARE_COLUMNS
            ]
            lines.append(
                f"| {scenario} | {label} | {e.get('episodes', '–')} | " + " | ".join(cells) + " |"
            )
    return lines


def main(argv: list[str] | None = None) -> int:
    """``python -m saatt_mj.eval.reading RUN_DIR...``: the runs' reading figures side by side."""
    import argparse
    import sys

    p = argparse.ArgumentParser(
        prog="python -m saatt_mj.eval.reading",
        description="SAATT's reading figures of several runs (e.g. one per hypothesis "
        "source) side by side, per scenario, as a markdown table.",
    )
    p.add_argument("runs", nargs="+", type=Path, help="run directories with hypotheses.json")
    args = p.parse_args(argv)
    try:
        print("\n".join(compare_md(args.runs)))
    except SaattError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Reading figures of an LLM on the generator's held-out seeds (so overfitting shows).

``python -m saatt_mj.training.heldout [--llm trained,base] [--calls N] [--write-manifest]``
regenerates the held-out episodes (seeds from ``HELDOUT_SEED_BASE``), asks each model
for k = 8 hypotheses at T = 0.7 on a balanced subset of their calls, and compares the
answers with the labels of :mod:`.labels` on the pedestrians the trained prompt lists:

* ``intent_accuracy``: the most frequent hypothesis's intents equal to the labels;
* ``intent_accuracy_reacting``: the same over yielders/rushers whose motion already
  shows the reaction (slowing down / stopping / still, speeding up);
* ``group_precision`` / ``group_recall``: pairs in a named group against true pairs
  (summed over calls);
* ``hypothesis_coverage``: the labelled assignment (intents and groups) among the k;
* ``distinct_hypotheses``: per call, and ``distinct_hypotheses_early`` on calls with a
  not-yet-reacting walker heading for W's path (where the labels are a mixture);
* ``rationale_sentence``: rationales ending as a sentence; ``rationale_faithful``: the
  most frequent hypothesis's rationale passes :func:`saatt_mj.metrics.faithful.check_rationale`;
  ``fallbacks``; latency.
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from saatt_mj.hypotheses.cues import scene_cues
from saatt_mj.metrics.faithful import check_rationale
from saatt_mj.training import DEFAULT_LABELS, HELDOUT_SEED_BASE
from saatt_mj.training.labels import LABEL_RULES

REVEALED = {"yield": ("slowing down", "stopping", "still"), "rush": ("speeding up",)}


def _pairs(groups: list[list[int]] | tuple, keep: set[int]) -> set[tuple[int, int]]:
    out = set()
    for g in groups:
        m = sorted(i for i in g if i in keep)
        for a in range(len(m)):
            for b in range(a + 1, len(m)):
                out.add((m[a], m[b]))
    return out


def heldout_calls(
    n_episodes: int, n_calls: int, seed: int = 0, labels: str | None = None
) -> list[tuple[Any, Any]]:
    """(scene, sample) of ``n_calls`` held-out calls, drawn round-robin over sample kinds,
    labelled by the rules ``labels`` (default: the committed adapter's)."""
    from saatt_mj.train import sample_kind
    from saatt_mj.training.dataset import episode_scenes
    from saatt_mj.training.labels import label_rules

    big_groups = label_rules(labels).big_groups

    pairs = []
    for s in range(HELDOUT_SEED_BASE, HELDOUT_SEED_BASE + n_episodes):
        pairs.extend(episode_scenes(s, labels=labels))
    rng = random.Random(seed)
    by_kind: dict[str, list] = {}
    for p in pairs:
        by_kind.setdefault(sample_kind(p[1], big_groups), []).append(p)
    for v in by_kind.values():
        rng.shuffle(v)
    out: list = []
    while len(out) < n_calls and any(by_kind.values()):
        for k in sorted(by_kind):
            if by_kind[k] and len(out) < n_calls:
                out.append(by_kind[k].pop())
    return out


def figures(llm: str, calls: list[tuple[Any, Any]], seed: int = 0) -> dict[str, Any]:
    """The reading figures of ``llm`` ("trained", "base" or a path) on ``calls``."""
    from saatt_mj.hypotheses.llm import LLMSource

    src = LLMSource(llm_path=llm)
    rng = np.random.default_rng(seed)
    n_int = n_ok = n_react = n_react_ok = 0
    tp = fp = fn = 0
    covered = 0
    distinct: list[int] = []
    early: list[int] = []
    sentences = 0
    faithful = 0
    fallbacks = 0
    latencies: list[float] = []
    for scene, sample in calls:
        t0 = time.perf_counter()
        res = src.generate(scene, 8, 0.7, rng, use_cache=False)
        latencies.append(time.perf_counter() - t0)
        fallbacks += res.fallbacks
        hyps = [h for h in res.hypotheses if not h.fallback]
        distinct.append(len(hyps))
        listed = set(sample.listed)
        cues = scene_cues(scene)
        if any(
            cues.peds[i].heads_for_path and cues.peds[i].motion == "walking steady" for i in listed
        ):
            early.append(len(hyps))
        top = res.hypotheses[0]
        for i in sample.listed:
            lab = sample.intents[i]
            ok = top.intent_of(i) == lab
            n_int += 1
            n_ok += ok
            if lab in REVEALED and cues.peds[i].motion in REVEALED[lab]:
                n_react += 1
                n_react_ok += ok
        true_p = _pairs(sample.groups, listed)
        pred_p = _pairs(top.groups, listed)
        tp += len(true_p & pred_p)
        fp += len(pred_p - true_p)
        fn += len(true_p - pred_p)
        truth = (tuple(sorted(sample.intents.items())), true_p)
        for h in hyps:
            if (tuple((i, h.intent_of(i)) for i in sorted(listed)), _pairs(h.groups, listed)) == (
                truth
            ):
                covered += 1
                break
        sentences += top.rationale.rstrip().endswith((".", "!", "?"))
        faithful += check_rationale(top.rationale, scene).faithful
    n = len(calls)
    lat = np.asarray(latencies) if latencies else np.zeros(1)
    return {
        "llm": llm,
        "model_id": src.model_id,
        "calls": n,
        "intent_accuracy": round(n_ok / max(n_int, 1), 3),
        "intent_accuracy_reacting": round(n_react_ok / n_react, 3) if n_react else None,
        "reacting_pedestrians": n_react,
        "group_precision": round(tp / (tp + fp), 3) if tp + fp else None,
        "group_recall": round(tp / (tp + fn), 3) if tp + fn else None,
        "hypothesis_coverage": round(covered / max(n, 1), 3),
        "distinct_hypotheses": round(float(np.mean(distinct)), 3) if distinct else None,
        "distinct_hypotheses_early": round(float(np.mean(early)), 3) if early else None,
        "early_calls": len(early),
        "rationale_sentence": round(sentences / max(n, 1), 3),
        "rationale_faithful": round(faithful / max(n, 1), 3),
        "fallbacks": int(fallbacks),
        "call_p50_s": round(float(np.percentile(lat, 50)), 3),
        "call_p95_s": round(float(np.percentile(lat, 95)), 3),
    }


def adapter_dir_of(models: str) -> Path | None:
    """The adapter directory of the first model in a ``--llm`` comma list that is one
    (``trained``: the committed adapter; a directory holding a manifest), else None."""
    from saatt_mj.hypotheses.llm import loader
    from saatt_mj.training.lora import MANIFEST_FILE

    for name in models.split(","):
        d = loader.trained_adapter_dir() if name == "trained" else Path(name)
        if (d / MANIFEST_FILE).is_file():
            return d
    return None


def adapter_label_rules(adapter: Path | None) -> str:
    """The label rules an adapter's manifest names; manifests before the choice existed
    (generator v6 and older), or no adapter, mean the default."""
    from saatt_mj.training.lora import MANIFEST_FILE

    if adapter is None:
        return DEFAULT_LABELS
    try:
        man = json.loads((adapter / MANIFEST_FILE).read_text())
    except (OSError, ValueError):
        return DEFAULT_LABELS
    name = man.get("label_rules", DEFAULT_LABELS)
    return name if name in LABEL_RULES else DEFAULT_LABELS


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m saatt_mj.training.heldout", description=__doc__)
    p.add_argument("--llm", default="trained,base", help="comma list of models")
    p.add_argument("--episodes", type=int, default=30, help="held-out episodes")
    p.add_argument("--calls", type=int, default=36, help="calls per model")
    p.add_argument("--out", help="write the figures as JSON here")
    p.add_argument(
        "--write-manifest",
        action="store_true",
        help="add them to the manifest of the first --llm that is an adapter directory "
        "(trained: the committed adapter's)",
    )
    p.add_argument(
        "--labels",
        choices=sorted(LABEL_RULES),
        help="label rules of the held-out samples (default: those the manifest of the first "
        "--llm adapter names, else the default of python -m saatt_mj.train)",
    )
    a = p.parse_args(argv)
    if a.episodes < 1 or a.calls < 1:
        print("error: --episodes and --calls must be >= 1", file=sys.stderr)
        return 2
    adapter = adapter_dir_of(a.llm)
    if a.write_manifest and adapter is None:
        print("error: --write-manifest needs an adapter directory in --llm", file=sys.stderr)
        return 2
    labels = a.labels or adapter_label_rules(adapter)
    calls = heldout_calls(a.episodes, a.calls, labels=labels)
    res = {
        "heldout_episodes": a.episodes,
        "label_rules": labels,
        "models": [figures(m, calls) for m in a.llm.split(",")],
    }
    text = json.dumps(res, indent=2)
    print(text)
    if a.out:
        Path(a.out).write_text(text + "\n")
    if a.write_manifest:
        from saatt_mj.training.lora import MANIFEST_FILE

        assert adapter is not None
        mpath = adapter / MANIFEST_FILE
        man = json.loads(mpath.read_text())
        man["heldout_figures"] = res
        mpath.write_text(json.dumps(man, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

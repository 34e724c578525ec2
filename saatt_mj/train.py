"""``python -m saatt_mj.train``: generate training scenes, fine-tune, write the adapter.

Steps (see docs/training.md): episodes of the training seeds are generated and
labelled (:mod:`saatt_mj.training.dataset`), a balanced subset is drawn
(:func:`select_balanced`), SmolLM2-135M-Instruct gets a LoRA adapter trained on it
(:mod:`saatt_mj.training.lora`), and the adapter (safetensors), the loss curve and a
manifest are written to ``--out`` (default: the committed adapter's directory). Exit
status 2 with one line on bad arguments.
"""

from __future__ import annotations

import argparse
import collections
import hashlib
import json
import os
import random
import sys
import time
from pathlib import Path
from typing import Any

import saatt_mj

if saatt_mj.OMP_WAIT_POLICY_DEFAULTED and "torch" not in sys.modules:
    # Training owns the machine (docs/training.md): libgomp's own default (spin, then
    # sleep) as every committed adapter was trained, not the suites' passive waiting.
    os.environ.pop("OMP_WAIT_POLICY", None)

from saatt_mj.training import (  # noqa: E402
    DEFAULT_LABELS,
    HELDOUT_SEED_BASE,
    TRAIN_SEED_BASE,
)

DEFAULT_TRAIN_EPISODES = 1200
DEFAULT_HELDOUT_EPISODES = 30
DEFAULT_SAMPLES = 3600
HELDOUT_LOSS_SAMPLES = 32
MAX_SCENE_TOKENS = 240  # training scenes longer than this are left out (CPU time)
# label rules with a scene budget (v9) trim every text to MAX_SCENE_TOKENS as the evaluation
# does; one that stays longer is a single group the budget cannot split (a walking group of
# five: 300-370 tokens), shown so in the evaluation too, and kept up to this length
MAX_UNIT_SCENE_TOKENS = 400


def sample_kind(s: Any, big_groups: bool = False) -> str:
    """What a sample teaches most (for balancing): the rarest label it carries;
    ``big_groups`` (label rules v8): a group of three or more is a kind of its own."""
    if big_groups and any(len(g) >= 3 for g in s.groups):
        return "big_group"
    intents = set(s.intents.values())
    if "yield" in intents:
        return "yield"
    if "rush" in intents:
        return "rush"
    if s.groups:
        return "group"
    if "not a group" in s.answer:
        return "non_group_pair"
    if any(v != "constant_velocity" for v in s.behaviours.values()):
        return "reactive_not_reacting"
    return "plain"


def select_balanced(samples: list[Any], n: int, seed: int, big_groups: bool = False) -> list[Any]:
    """``n`` samples, drawn round-robin over :func:`sample_kind` (shuffled, seeded)."""
    rng = random.Random(seed)
    by_kind: dict[str, list[Any]] = collections.defaultdict(list)
    for s in samples:
        by_kind[sample_kind(s, big_groups)].append(s)
    for v in by_kind.values():
        rng.shuffle(v)
    kinds = sorted(by_kind)
    out: list[Any] = []
    while len(out) < n and any(by_kind.values()):
        for k in kinds:
            if by_kind[k] and len(out) < n:
                out.append(by_kind[k].pop())
    rng.shuffle(out)
    return out


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def main(argv: list[str] | None = None) -> int:
    from saatt_mj.hypotheses.llm import loader
    from saatt_mj.training import lora
    from saatt_mj.training.labels import LABEL_RULES, label_rules

    p = argparse.ArgumentParser(prog="python -m saatt_mj.train", description=__doc__)
    p.add_argument("--out", default=str(loader.trained_adapter_dir()), help="adapter directory")
    p.add_argument("--train-episodes", type=int, default=DEFAULT_TRAIN_EPISODES)
    p.add_argument("--heldout-episodes", type=int, default=DEFAULT_HELDOUT_EPISODES)
    p.add_argument("--samples", type=int, default=DEFAULT_SAMPLES, help="training samples drawn")
    cfg0 = lora.TrainConfig()
    p.add_argument("--steps", type=int, default=cfg0.steps)
    p.add_argument("--batch-size", type=int, default=cfg0.batch_size)
    p.add_argument("--lr", type=float, default=cfg0.lr)
    p.add_argument("--rank", type=int, default=cfg0.rank)
    p.add_argument("--top-layers", type=int, default=cfg0.top_layers)
    p.add_argument("--seed", type=int, default=cfg0.seed)
    p.add_argument("--threads", type=int, default=cfg0.threads)
    p.add_argument(
        "--dtype",
        choices=loader.DTYPE_CHOICES,
        default="auto",
        help="base weights' dtype (auto: bfloat16 where the CPU has native bf16 products, "
        "amx_bf16 / avx512_bf16, else float32, ~8x faster there; the manifest's "
        "train_dtype says which the committed adapter used)",
    )
    p.add_argument("--checkpoint-every", type=int, default=cfg0.checkpoint_every)
    p.add_argument(
        "--state-every",
        type=int,
        default=cfg0.state_every,
        help="steps between resumable training states in <out>/checkpoint (default "
        f"{cfg0.state_every})",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue a stopped run from <out>/checkpoint/train_state.pt (same settings "
        "and samples, checked; the adapter comes out as an uninterrupted run's); without "
        "a saved state the run starts from step 0",
    )
    p.add_argument(
        "--labels",
        choices=sorted(LABEL_RULES),
        default=DEFAULT_LABELS,
        help=f"label rules (default {DEFAULT_LABELS}: the committed adapter's; v7 labels a "
        "reactive person by its reaction cue wherever shown and leaves out samples whose "
        "label contradicts a cue shown, v6 does not; v8 labels as v7 on scenes that also "
        "hold walking groups of 3-5 and conversing groups of 5; v9 draws large walking groups "
        "more often and trims every scene text to the evaluation's budget; docs/training.md)",
    )
    p.add_argument(
        "--gen-workers",
        type=int,
        default=os.cpu_count() or 1,
        help="processes generating the training episodes (default: the core count; the "
        "samples do not depend on it)",
    )
    a = p.parse_args(argv)
    for name in (
        "train_episodes",
        "heldout_episodes",
        "samples",
        "steps",
        "batch_size",
        "rank",
        "gen_workers",
        "checkpoint_every",
        "state_every",
    ):
        if getattr(a, name) < 1:
            print(f"error: --{name.replace('_', '-')} must be >= 1", file=sys.stderr)
            return 2
    if not 1 <= a.top_layers <= lora.N_LAYERS:
        print(f"error: --top-layers must be in 1..{lora.N_LAYERS}", file=sys.stderr)
        return 2
    if not a.lr > 0:
        print("error: --lr must be > 0", file=sys.stderr)
        return 2
    cfg = lora.TrainConfig(
        rank=a.rank,
        alpha=2 * a.rank,
        lr=a.lr,
        batch_size=a.batch_size,
        steps=a.steps,
        warmup_steps=max(1, min(cfg0.warmup_steps, a.steps // 5)),
        seed=a.seed,
        threads=a.threads,
        checkpoint_every=a.checkpoint_every,
        state_every=a.state_every,
        top_layers=a.top_layers,
    )
    out = Path(a.out)
    a.dtype = cfg.dtype = loader.resolve_dtype(a.dtype)
    rules = label_rules(a.labels)
    cfg.data = (
        f"{rules.generator_version} labels {rules.name}, {a.train_episodes} episodes, "
        f"{a.samples} samples drawn, {a.heldout_episodes} held-out episodes"
    )
    saved = None
    if a.resume:
        # refuse other settings before the episodes are generated (minutes); the samples
        # are checked once drawn
        try:
            saved = lora.load_state(out)
            if saved is not None:
                lora.check_resumable(saved, cfg)
        except ValueError as exc:
            print(f"error: {exc}; to start again, delete {out / 'checkpoint'}", file=sys.stderr)
            return 2
        if saved is None:
            print(f"no saved training state in {out / 'checkpoint'}: starting at step 0")
    train_seeds = range(TRAIN_SEED_BASE, TRAIN_SEED_BASE + a.train_episodes)
    held_seeds = range(HELDOUT_SEED_BASE, HELDOUT_SEED_BASE + a.heldout_episodes)
    data_dir = out / "data"
    reused = _reuse_samples(data_dir, cfg.data, a.seed) if saved is not None else None
    if reused is not None:
        chosen, heldout, counts = reused
        print(
            f"resuming with the samples in {data_dir} ({len(chosen)} drawn, {len(heldout)} "
            "held-out; checked against the saved state's fingerprint)",
            flush=True,
        )
    else:
        chosen, heldout, counts = _generate_samples(a, rules, train_seeds, held_seeds)
        _write_samples(data_dir, chosen, heldout, counts, cfg.data, a.seed)

    if a.dtype == "bfloat16" and not loader.native_bf16():
        print(
            "warning: this CPU has no native bf16 products (no amx_bf16 / avx512_bf16 flag): "
            "bf16 training is emulated and about 8x slower than --dtype float32 here",
            file=sys.stderr,
            flush=True,
        )
    model, tok, base_dir = lora.load_base(a.dtype)
    pad = tok.pad_token_id if tok.pad_token_id is not None else 0
    enc_train = [
        lora.encode_sample(tok, s.messages(), s.answer, s.listed, s.partners) for s in chosen
    ]
    # the held-out loss (before, at checkpoints, after) on a fixed, seeded subset
    held_loss_set = random.Random(a.seed).sample(heldout, min(HELDOUT_LOSS_SAMPLES, len(heldout)))
    enc_held = [
        lora.encode_sample(tok, s.messages(), s.answer, s.listed, s.partners) for s in held_loss_set
    ]
    model = lora.lora_model(model, cfg)
    base_loss = lora.evaluate_loss(model, enc_held, pad)
    print(f"held-out free-token loss before training: {base_loss:.4f}", flush=True)
    try:
        figures = lora.train(model, enc_train, enc_held, cfg, out, pad, resume=a.resume)
    except ValueError as exc:
        print(f"error: {exc}; to start again, delete {out / 'checkpoint'}", file=sys.stderr)
        return 2
    model.save_pretrained(str(out), safe_serialization=True)
    # the adapter names the public base model, not this machine's cache path
    conf_path = out / loader.ADAPTER_CONFIG
    conf = json.loads(conf_path.read_text())
    conf["base_model_name_or_path"] = lora.BASE_MODEL_ID
    conf_path.write_text(json.dumps(conf, indent=2, sort_keys=True) + "\n")
    lora.plot_curve(out / "loss.csv", out / "loss.png")
    kinds = collections.Counter(sample_kind(s, rules.big_groups) for s in chosen)
    gguf = loader.default_gguf_path()
    manifest = {
        "adapter": loader.ADAPTER_WEIGHTS,
        "adapter_sha256": _sha256(out / loader.ADAPTER_WEIGHTS),
        "base_model": lora.BASE_MODEL_ID,
        "base_weights": f"{gguf.name} from {loader.DEFAULT_WHEEL}=={loader.DEFAULT_WHEEL_VERSION}",
        "base_weights_sha256": _sha256(gguf),
        "prompt_version": _prompt_version(),
        "generator_version": rules.generator_version,
        "label_rules": rules.name,
        "train_seeds": [train_seeds.start, train_seeds.stop - 1],
        "heldout_seeds": [held_seeds.start, held_seeds.stop - 1],
        "evaluation_seeds_note": "tasks/*.toml evaluation uses seeds 0-29 and up (< 1e6)",
        **counts,
        "max_scene_tokens": MAX_SCENE_TOKENS,
        "samples_trained": len(chosen),
        "sample_kinds": dict(sorted(kinds.items())),
        "heldout_samples": len(heldout),
        "heldout_loss_samples": len(held_loss_set),
        "train_config": cfg.to_dict(),
        "train_dtype": a.dtype,
        "heldout_loss_before": round(base_loss, 4),
        "final_train_loss_ema": round(figures["final_train_loss_ema"], 4),
        "final_heldout_loss": figures["final_heldout_loss"],
        "train_tokens": figures["train_tokens"],
        "train_s": round(figures["train_s"], 1),
        "tokens_per_s": round(figures["tokens_per_s"], 1),
        "resumed_at_step": figures["resumed_at_step"],
        "command": "python -m saatt_mj.train "
        + " ".join(argv if argv is not None else sys.argv[1:]),
    }
    (out / lora.MANIFEST_FILE).write_text(json.dumps(manifest, indent=2) + "\n")
    write_model_card(out)
    print(json.dumps(manifest, indent=2), flush=True)
    return 0


COUNTS_FILE = "counts.json"  # in <out>/data: what generation found, for a resumed run's manifest


def _generate_samples(
    a: argparse.Namespace, rules: Any, train_seeds: range, held_seeds: range
) -> tuple[list[Any], list[Any], dict[str, Any]]:
    """Generate the training episodes' samples, draw the balanced training set and the
    held-out samples; the counts go into the manifest."""
    from saatt_mj.hypotheses.llm.loader import load_tokenizer
    from saatt_mj.training.dataset import generate

    t0 = time.perf_counter()
    generated = list(
        generate(train_seeds, keep_contradicting=True, workers=a.gen_workers, labels=a.labels)
    )
    contradicting = sum(1 for s in generated if s.cue_contradictions)
    pool = [s for s in generated if not (rules.drop_contradicting and s.cue_contradictions)]
    tok0 = load_tokenizer(None)
    limit = MAX_SCENE_TOKENS if rules.budget_tokens is None else MAX_UNIT_SCENE_TOKENS
    short = [s for s in pool if len(tok0.encode(s.user)) <= limit]
    chosen = select_balanced(short, a.samples, a.seed, rules.big_groups)
    heldout = list(generate(held_seeds, workers=a.gen_workers, labels=a.labels))
    print(
        f"generated {len(generated)} samples from {a.train_episodes} episodes "
        f"({contradicting} with a label that contradicts a reaction cue shown, "
        f"{len(generated) - len(pool)} left out; label rules {rules.name}), "
        f"drew {len(chosen)}; "
        f"{len(heldout)} held-out samples ({time.perf_counter() - t0:.1f} s)",
        flush=True,
    )
    counts = {
        "samples_generated": len(generated),
        "samples_contradicting_cue": contradicting,
        "samples_left_out_contradicting_cue": len(generated) - len(pool),
        "samples_short_enough": len(short),
    }
    return chosen, heldout, counts


def _write_samples(
    data_dir: Path,
    chosen: list[Any],
    heldout: list[Any],
    counts: dict[str, Any],
    data: str,
    seed: int,
) -> None:
    """The drawn and held-out samples as JSON lines, and the counts with the settings
    they came from (so that ``--resume`` can take them instead of generating again)."""
    from saatt_mj.training.dataset import write_jsonl

    write_jsonl(chosen, data_dir / "train.jsonl")
    write_jsonl(heldout, data_dir / "heldout.jsonl")
    meta = {"data": data, "seed": seed, "counts": counts}
    (data_dir / COUNTS_FILE).write_text(json.dumps(meta, indent=2) + "\n")


def _reuse_samples(
    data_dir: Path, data: str, seed: int
) -> tuple[list[Any], list[Any], dict[str, Any]] | None:
    """The samples a stopped run wrote, when they came from the same settings (``data``
    describes generator, label rules and counts; ``seed`` draws the subset); None when
    they are absent or came from others. Generation is deterministic in these settings,
    and the saved state's fingerprint of the encoded samples is checked before a step is
    taken, so a reused file that differs is refused, never trained on."""
    from saatt_mj.training.dataset import read_jsonl

    try:
        meta = json.loads((data_dir / COUNTS_FILE).read_text())
        if meta.get("data") != data or meta.get("seed") != seed:
            return None
        counts = dict(meta["counts"])
        chosen = read_jsonl(data_dir / "train.jsonl")
        heldout = read_jsonl(data_dir / "heldout.jsonl")
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None  # absent or garbled: generate again
    return chosen, heldout, counts


def write_model_card(out: Path) -> None:
    """README.md of the adapter directory (replaces peft's empty model-card template)."""
    (out / "README.md").write_text(
        "# smollm2-135m-saatt-lora\n\n"
        "A LoRA adapter of HuggingFaceTB/SmolLM2-135M-Instruct that reads pedestrians for "
        "SAATT Nav (`--llm trained`), trained in the simulator on generated scenes by "
        "`python -m saatt_mj.train` (`make train`). `manifest.json` says how (base model "
        "and hash, generator version and seeds, samples, steps, losses, held-out figures); "
        "`loss.csv`/`loss.png` are its loss curve; `data/` holds the samples it was trained "
        "and measured on. See docs/training.md.\n"
    )


def _prompt_version() -> str:
    from saatt_mj.hypotheses.llm.prompt import TRAINED_PROMPT_VERSION

    return TRAINED_PROMPT_VERSION


if __name__ == "__main__":
    sys.exit(main())

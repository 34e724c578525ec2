"""LoRA fine-tuning of SmolLM2-135M-Instruct on the CPU (``peft``), and the adapter files.

A sample is tokenised the way the constrained decoder of
:mod:`saatt_mj.hypotheses.llm.engine` feeds it: the chat prompt, then the answer as
forced chunks (each tokenised on its own, as the engine does) and free tokens (the first
tokens of every ``intent`` and ``with`` value until the schema forces the rest, and the
rationale). The loss is taken on the free tokens only: they are the model's decisions;
the forced skeleton is never sampled.

Training is seeded (torch, the data order), uses bf16 base weights (float32 on a CPU
without native bf16: ``train --dtype auto``) with float32 LoRA parameters, AdamW with a
linear warm-up and decay, a tqdm progress bar, a loss log (``loss.csv``) and a checkpoint
of the adapter every ``checkpoint_every`` steps.

A run can be stopped and resumed (``train --resume``): every ``state_every`` steps the
whole training state (LoRA weights, AdamW moments, the schedule, the data order and its
random state, the token count and loss average) goes to ``checkpoint/train_state.pt``, and
a resumed run continues from it to the same adapter as an uninterrupted one. A machine
that trains in 3 hours can so train over several sessions.
"""

from __future__ import annotations

import json
import random
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from saatt_mj.hypotheses.llm.schema import answer_schema

ADAPTER_FILE = "adapter_model.safetensors"
MANIFEST_FILE = "manifest.json"
STATE_FILE = "train_state.pt"  # in <out>/checkpoint/: what --resume continues from
# TrainConfig fields that may differ between a run and its resumption (they change when
# things are logged or saved, not the adapter; the thread count can change float sums,
# so it must match)
RESUMABLE_CHANGES = ("checkpoint_every", "state_every")
BASE_MODEL_ID = "HuggingFaceTB/SmolLM2-135M-Instruct"
N_LAYERS = 30  # SmolLM2-135M's decoder layers


@dataclass
class Encoded:
    """Token ids of one sample and the positions whose next token is a free decision."""

    ids: list[int]
    loss_mask: list[int]  # 1 where ids[j] is a free token (predicted from ids[:j])


def _segments(
    answer: str, listed: Sequence[int], partners: Mapping[int, Sequence[int]] | None = None
) -> list[tuple[str, bool, list[str]]]:
    """The answer as (text, free, options) pieces: free pieces are field values, their
    options the enums of the decoder's schema (``partners``: as in
    :func:`~saatt_mj.hypotheses.llm.schema.answer_schema`)."""
    obj = json.loads(answer)
    out: list[tuple[str, bool, list[str]]] = []
    forced = "{"
    ids = sorted(int(i) for i in listed)
    schema = answer_schema(ids, None, partners)["properties"]
    for n, i in enumerate(ids):
        fields = schema[f"P{i}"]["properties"]
        entry = obj[f"P{i}"]
        forced += ("," if n else "") + f'"P{i}":{{"motion":{json.dumps(entry["motion"])},"intent":"'
        out.append((forced, False, []))
        out.append((entry["intent"], True, fields["intent"]["enum"]))
        forced = '",' + (f'"facing":{json.dumps(entry["facing"])},' if "facing" in entry else "")
        forced += '"with":"'
        out.append((forced, False, []))
        out.append((entry["with"], True, fields["with"]["enum"]))
        forced = '"}'
    forced += ',"rationale":"'
    out.append((forced, False, []))
    out.append((obj["rationale"], True, []))
    return out


def encode_sample(
    tokenizer: Any,
    messages: list[dict[str, str]],
    answer: str,
    listed,
    partners: Mapping[int, Sequence[int]] | None = None,
) -> Encoded:
    """Tokens of the prompt and the answer as the engine feeds them (see module docstring)."""
    prompt = tokenizer.apply_chat_template(messages, tokenize=False, add_generation_prompt=True)
    ids = tokenizer.encode(prompt, add_special_tokens=False)
    mask = [0] * len(ids)
    pending = ""

    def flush() -> None:
        nonlocal pending
        if pending:
            t = tokenizer.encode(pending, add_special_tokens=False)
            ids.extend(t)
            mask.extend([0] * len(t))
            pending = ""

    for text, free, options in _segments(answer, listed, partners):
        if not free:
            pending += text
            continue
        if not options:  # the rationale: free text, every token sampled
            flush()
            t = tokenizer.encode(text, add_special_tokens=False)
            ids.extend(t)
            mask.extend([1] * len(t))
            continue
        consumed = ""
        while True:
            cands = [o for o in options if o.startswith(consumed)]
            if len(cands) == 1 or consumed == text:  # one option left: the schema forces it
                pending += text[len(consumed) :]  # the schema forces the rest
                break
            flush()
            t = tokenizer.encode(text[len(consumed) :], add_special_tokens=False)[0]
            ids.append(t)
            mask.append(1)
            consumed += tokenizer.decode([t])
    flush()
    return Encoded(ids, mask)


@dataclass
class TrainConfig:
    """LoRA and optimiser settings (defaults: the committed adapter's)."""

    rank: int = 16
    top_layers: int = 16  # LoRA on every linear layer of the top N decoder layers
    alpha: int = 32
    lr: float = 1e-3
    batch_size: int = 8
    steps: int = 450
    warmup_steps: int = 20
    seed: int = 0
    threads: int = 2
    checkpoint_every: int = 75
    weight_decay: float = 0.0
    state_every: int = 5  # steps between resumable states (checkpoint/train_state.pt)
    dtype: str = "bfloat16"  # the base weights' (train --dtype; float32 without native bf16)
    data: str = ""  # what the samples come from (train.py: rules, episodes, samples drawn)

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def load_base(dtype: str = "bfloat16") -> tuple[Any, Any, Path]:
    """(model, tokenizer, directory) of the base model (the converted default GGUF)."""
    import torch
    from transformers import AutoModelForCausalLM, AutoTokenizer

    from saatt_mj.hypotheses.llm import loader

    d = loader.model_dir_for(None)
    tok = AutoTokenizer.from_pretrained(str(d))
    model = AutoModelForCausalLM.from_pretrained(
        str(d), dtype=getattr(torch, dtype), use_safetensors=True
    )
    return model, tok, d


def lora_model(model: Any, cfg: TrainConfig) -> Any:
    from peft import LoraConfig, get_peft_model

    conf = LoraConfig(
        r=cfg.rank,
        lora_alpha=cfg.alpha,
        lora_dropout=0.0,
        target_modules=[
            "q_proj",
            "k_proj",
            "v_proj",
            "o_proj",
            "gate_proj",
            "up_proj",
            "down_proj",
        ],
        layers_to_transform=list(range(N_LAYERS - cfg.top_layers, N_LAYERS)),
        layers_pattern="layers",
        task_type="CAUSAL_LM",
        bias="none",
    )
    return get_peft_model(model, conf)


def _batch(encoded: list[Encoded], pad_id: int) -> tuple[Any, Any, Any]:
    import torch

    width = max(len(e.ids) for e in encoded)
    ids = torch.full((len(encoded), width), pad_id, dtype=torch.long)
    attn = torch.zeros((len(encoded), width), dtype=torch.long)
    labels = torch.full((len(encoded), width), -100, dtype=torch.long)
    for r, e in enumerate(encoded):
        n = len(e.ids)
        ids[r, :n] = torch.tensor(e.ids)
        attn[r, :n] = 1
        lab = torch.tensor(e.ids)
        lab[torch.tensor(e.loss_mask) == 0] = -100
        labels[r, :n] = lab
    return ids, attn, labels


def batch_loss(model: Any, encoded: list[Encoded], pad_id: int) -> tuple[Any, int]:
    """Mean cross-entropy over the free tokens of a batch, and their count.

    The output head runs only at the positions that predict a free token (the vocabulary
    is 49k: logits for every position would cost more than the decoder itself).
    """
    import torch

    ids, attn, labels = _batch(encoded, pad_id)
    causal = model.get_base_model() if hasattr(model, "get_base_model") else model
    hidden = causal.model(input_ids=ids, attention_mask=attn).last_hidden_state
    target = labels[:, 1:]
    rows, cols = torch.nonzero(target != -100, as_tuple=True)
    logits = causal.lm_head(hidden[rows, cols]).float()
    loss = torch.nn.functional.cross_entropy(logits, target[rows, cols])
    return loss, int(rows.numel())


def evaluate_loss(model: Any, encoded: list[Encoded], pad_id: int, batch_size: int = 8) -> float:
    """Mean free-token cross-entropy of ``encoded`` (no gradient)."""
    import torch

    total, count = 0.0, 0
    with torch.no_grad():
        for k in range(0, len(encoded), batch_size):
            loss, n = batch_loss(model, encoded[k : k + batch_size], pad_id)
            total += float(loss) * n
            count += n
    return total / max(count, 1)


def data_fingerprint(encoded: Sequence[Encoded]) -> str:
    """SHA-256 of the token ids and loss masks of a training set, in order."""
    import hashlib

    h = hashlib.sha256()
    for e in encoded:
        h.update(json.dumps([e.ids, e.loss_mask], separators=(",", ":")).encode())
    return h.hexdigest()


def check_resumable(
    state: Mapping[str, Any], cfg: TrainConfig, fingerprint: str | None = None
) -> None:
    """Refuse a state that another configuration or (given its ``fingerprint``) another
    training set wrote (ValueError). A setting newer than the state (absent from it) is
    not compared; the fingerprint still guards the samples."""
    saved = dict(state["config"])
    now = cfg.to_dict()
    keys = set(saved) - set(RESUMABLE_CHANGES)
    changed = sorted(k for k in keys if saved.get(k) != now.get(k))
    if changed:
        detail = ", ".join(f"{k} {saved.get(k)!r} -> {now.get(k)!r}" for k in changed)
        raise ValueError(f"cannot resume: the saved run was trained with other settings ({detail})")
    if fingerprint is not None and state["data_sha256"] != fingerprint:
        raise ValueError(
            "cannot resume: the training samples differ from the saved run's (another "
            "generator, label rules, seeds or sample count)"
        )


_STATE_KEYS = frozenset(
    {"step", "config", "data_sha256", "weights", "optimizer", "scheduler", "rng", "torch_rng"}
    | {"order", "tokens", "ema", "elapsed_s", "held"}
)


def load_state(out_dir: Path) -> dict[str, Any] | None:
    """The resumable state under ``out_dir/checkpoint`` (None if there is none).

    Read with ``weights_only`` (tensors and plain data, never code); a file that is not
    a whole state of this format is refused with ValueError."""
    import pickle

    import torch

    path = out_dir / "checkpoint" / STATE_FILE
    if not path.is_file():
        return None
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except (OSError, RuntimeError, EOFError, pickle.UnpicklingError) as exc:
        raise ValueError(
            f"cannot resume: {path} is not a readable training state ({type(exc).__name__})"
        ) from exc
    if not isinstance(state, dict) or not _STATE_KEYS <= set(state):
        raise ValueError(f"cannot resume: {path} is not a training state of this version")
    return state


def _save_state(out_dir: Path, state: dict[str, Any]) -> None:
    import os

    import torch

    path = out_dir / "checkpoint" / STATE_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)  # a kill while saving leaves the previous state whole


def _next_order(rng: random.Random, train_set: Sequence[Encoded], batch_size: int) -> list[int]:
    """One epoch's sample order: a length-bucketed shuffle (batches of similar length pad
    less)."""
    idx = list(range(len(train_set)))
    rng.shuffle(idx)
    chunks = [idx[k : k + batch_size * 8] for k in range(0, len(idx), batch_size * 8)]
    order: list[int] = []
    for c in chunks:
        c.sort(key=lambda i: len(train_set[i].ids))
        bl = [c[k : k + batch_size] for k in range(0, len(c), batch_size)]
        rng.shuffle(bl)
        for b in bl:
            order.extend(b)
    return order


def train(
    model: Any,
    train_set: list[Encoded],
    heldout: list[Encoded],
    cfg: TrainConfig,
    out_dir: Path,
    pad_id: int,
    log: Any = print,
    resume: bool = False,
) -> dict[str, Any]:
    """Run ``cfg.steps`` steps of AdamW on the LoRA parameters; returns loss figures.

    ``resume``: continue from ``out_dir/checkpoint/train_state.pt`` when there is one (a
    state of other settings or samples is refused with ValueError); the adapter comes out
    as an uninterrupted run's.
    """
    import torch
    from tqdm import tqdm

    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    rng = random.Random(cfg.seed)
    named = [(n, p) for n, p in model.named_parameters() if p.requires_grad]
    params = [p for _, p in named]
    opt = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay)

    def lr_at(step: int) -> float:
        if step < cfg.warmup_steps:
            return (step + 1) / cfg.warmup_steps
        frac = (step - cfg.warmup_steps) / max(1, cfg.steps - cfg.warmup_steps)
        return max(0.05, 1.0 - frac)

    sched = torch.optim.lr_scheduler.LambdaLR(opt, lr_at)
    fingerprint = data_fingerprint(train_set)
    order: list[int] = []
    first, tokens, ema, done_s, held = 0, 0, None, 0.0, ""
    state = load_state(out_dir) if resume else None
    if state is not None:
        check_resumable(state, cfg, fingerprint)
        with torch.no_grad():
            for n, p in named:
                p.copy_(state["weights"][n])
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        version, internal, gauss = state["rng"]
        rng.setstate((version, tuple(internal), gauss))
        torch.set_rng_state(state["torch_rng"])
        order = list(state["order"])
        first, tokens, ema = int(state["step"]), int(state["tokens"]), state["ema"]
        done_s, held = float(state["elapsed_s"]), str(state["held"])
        log(f"resuming at step {first} of {cfg.steps} ({done_s / 60:.1f} min trained)")
    out_dir.mkdir(parents=True, exist_ok=True)
    curve_path = out_dir / "loss.csv"
    header = "step,train_loss,heldout_loss,lr,tokens,elapsed_s\n"
    kept = []
    if state is not None and curve_path.is_file():
        rows = curve_path.read_text().splitlines()[1:]
        kept = [ln for ln in rows if int(ln.split(",")[0]) <= first]
    curve = open(curve_path, "w")
    curve.write(header + "".join(ln + "\n" for ln in kept))
    model.train()
    t0 = time.perf_counter() - done_s
    bar = tqdm(
        range(first, cfg.steps),
        desc="LoRA",
        unit="step",
        dynamic_ncols=True,
        mininterval=2.0,
        initial=first,
        total=cfg.steps,
    )
    for step in bar:
        batch = []
        while len(batch) < cfg.batch_size:
            if not order:
                order = _next_order(rng, train_set, cfg.batch_size)
            batch.append(train_set[order.pop(0)])
        loss, _ = batch_loss(model, batch, pad_id)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 1.0)
        opt.step()
        sched.step()
        tokens += sum(len(e.ids) for e in batch)
        lv = float(loss.detach())
        ema = lv if ema is None else 0.9 * ema + 0.1 * lv
        elapsed = time.perf_counter() - t0
        bar.set_postfix(loss=f"{ema:.3f}", tok_s=f"{tokens / elapsed:.0f}")
        held_now = ""
        last = step + 1 == cfg.steps
        if (step + 1) % cfg.checkpoint_every == 0 or last:
            model.eval()
            held_loss = evaluate_loss(model, heldout, pad_id)
            model.train()
            held = held_now = f"{held_loss:.4f}"
            model.save_pretrained(str(out_dir / "checkpoint"), safe_serialization=True)
            log(f"step {step + 1}: train loss (ema) {ema:.4f}, held-out loss {held}")
        curve.write(
            f"{step + 1},{lv:.4f},{held_now},{sched.get_last_lr()[0]:.6f},{tokens},{elapsed:.1f}\n"
        )
        curve.flush()
        if (step + 1) % max(1, cfg.state_every) == 0 or last or held_now:
            _save_state(
                out_dir,
                {
                    "step": step + 1,
                    "config": cfg.to_dict(),
                    "data_sha256": fingerprint,
                    "weights": {n: p.detach().clone() for n, p in named},
                    "optimizer": opt.state_dict(),
                    "scheduler": sched.state_dict(),
                    "rng": rng.getstate(),
                    "torch_rng": torch.get_rng_state(),
                    "order": list(order),
                    "tokens": tokens,
                    "ema": ema,
                    "elapsed_s": elapsed,
                    "held": held,
                },
            )
    curve.close()
    model.eval()
    train_s = time.perf_counter() - t0
    return {
        "final_train_loss_ema": ema,
        "final_heldout_loss": float(held) if held else None,
        "train_tokens": tokens,
        "train_s": train_s,
        "tokens_per_s": tokens / max(train_s, 1e-9),
        "resumed_at_step": first if state is not None else None,
    }


def plot_curve(csv_path: Path, png_path: Path) -> None:
    """The loss curve (train per step, smoothed, and held-out) as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps, train_l, held_s, held_l = [], [], [], []
    for line in csv_path.read_text().splitlines()[1:]:
        f = line.split(",")
        steps.append(int(f[0]))
        train_l.append(float(f[1]))
        if f[2]:
            held_s.append(int(f[0]))
            held_l.append(float(f[2]))
    smooth, acc = [], None
    for v in train_l:
        acc = v if acc is None else 0.9 * acc + 0.1 * v
        smooth.append(acc)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(steps, train_l, alpha=0.3, label="train (per step)")
    ax.plot(steps, smooth, label="train (EMA 0.9)")
    ax.plot(held_s, held_l, "o-", label="held-out seeds")
    ax.set_xlabel("step")
    ax.set_ylabel("free-token cross-entropy")
    ax.set_yscale("log")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(png_path, dpi=110)
    plt.close(fig)

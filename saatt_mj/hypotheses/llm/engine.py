"""Constrained sampling of k answers in one batched decode, on a causal LM.

How one call runs (each point is a latency lever, see docs/llm.md):

* The fixed prompt prefix (system prompt + few-shot turns) is prefilled once per
  process; every call starts from a copy of that KV cache and prefills only the scene.
* The structure comes from lm-format-enforcer: a ``JsonSchemaParser`` for the answer
  schema (no whitespace, fixed key order) drives a ``TokenEnforcer`` that gives the
  allowed tokens at every position. Wherever the parser allows exactly one character
  the text is forced: forced characters are tokenised and fed to the model in the same
  forward pass as the next sampled token, so the JSON skeleton costs no decode steps.
  Only the free parts are decoded: the intent and ``with`` values and the rationale.
* The k samples share one batch, and samples that agree share one row: a row stands
  for ``count`` samples; at a free token it draws ``count`` tokens (ancestral sampling)
  and splits into one row per distinct token. Once every intent and group of a row is
  decided, its samples are the same hypothesis, so the row writes one rationale for
  all of them (deduplication), which it ends after the first sentence.
* Sampling uses a ``torch.Generator`` seeded by the caller: the same seed gives the
  same answers.

Rows in a batch may be at different lengths; a forward pass right-pads each row's chunk
and masks the padding out with the 2D attention mask, and positions are per row.
"""

from __future__ import annotations

import copy
import inspect
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import torch

from saatt_mj.hypotheses.llm.loader import Backend

WHITESPACE = " \t\n\r"
SENTENCE_END = (".", "!", "?")
RATIONALE_KEY = '"rationale":"'


@dataclass
class Sample:
    """One distinct decoded answer and the number of the k samples that gave it."""

    text: str
    count: int
    tokens: int
    complete: bool


@dataclass
class EngineStats:
    prompt_tokens: int = 0
    prefix_tokens: int = 0
    generated_tokens: int = 0
    forward_calls: int = 0
    max_batch: int = 0
    prefill_s: float = 0.0
    decode_s: float = 0.0
    prefix_cache_hit: bool = False
    draft_tokens: int = 0
    draft_accepted: int = 0

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass
class _Row:
    tokens: list[int]  # generated tokens (after the prompt), forced and sampled
    pending: list[int]  # tokens not yet fed to the model
    count: int
    next_pos: int
    text: str = ""
    rationale_start: int | None = None  # len(text) where the rationale began
    rationale_tokens: int = 0
    done: bool = False
    complete: bool = False
    parser: Any = None
    draft: list[int] = field(default_factory=list)  # fed speculatively in the last forward
    draft_col: int = 0  # mask column of the first draft token


# ------------------------------------------------------------------ tokenizer data
_TOKDATA: dict[int, Any] = {}
_TOKDATA_LOCK = threading.Lock()


class _TokenInfo:
    """lm-format-enforcer tokenizer data plus per-token facts the engine needs."""

    def __init__(self, tokenizer: Any, vocab_size: int) -> None:
        from lmformatenforcer import TokenEnforcerTokenizerData

        special = set(tokenizer.all_special_ids)
        added = {int(i) for i in getattr(tokenizer, "added_tokens_decoder", {})}
        n = min(vocab_size, len(tokenizer))
        strs = tokenizer.batch_decode([[i] for i in range(n)], clean_up_tokenization_spaces=False)
        regular = []
        quote_start = torch.zeros(vocab_size, dtype=torch.bool)
        for i, s in enumerate(strs):
            if i in special or i in added or s == "":
                continue
            # byte-level BPE tokens decode on their own, except parts of a multi-byte char
            regular.append((i, s, "\ufffd" not in s))
            if s.startswith('"'):
                quote_start[i] = True
        self.strs = strs
        self.quote_start = quote_start
        self.regular_ids = torch.tensor([t[0] for t in regular], dtype=torch.long)
        self.eos_ids = sorted(
            {
                i
                for i in [tokenizer.eos_token_id, tokenizer.convert_tokens_to_ids("<|im_end|>")]
                if isinstance(i, int) and i >= 0 and i != tokenizer.unk_token_id
            }
        )
        self.vocab_size = vocab_size
        self.is_eos = torch.zeros(vocab_size, dtype=torch.bool)
        self.is_eos[self.eos_ids] = True
        self.max_token_len = max(len(t[1]) for t in regular)
        self.free_ids = torch.cat([self.regular_ids, torch.tensor(self.eos_ids, dtype=torch.long)])
        self.data = TokenEnforcerTokenizerData(
            regular,
            lambda ids: tokenizer.decode(ids, clean_up_tokenization_spaces=False),
            self.eos_ids[0] if self.eos_ids else 0,
            False,
            vocab_size,
        )


def token_info(tokenizer: Any, vocab_size: int) -> _TokenInfo:
    key = (id(tokenizer), vocab_size)
    with _TOKDATA_LOCK:
        if key not in _TOKDATA:
            _TOKDATA[key] = _TokenInfo(tokenizer, vocab_size)
        return _TOKDATA[key]


# --------------------------------------------------------------------- the model
def _forward_kwarg_name(model: Any) -> str:
    params = inspect.signature(model.forward).parameters
    return "cache" if "cache" in params else "past_key_values"


class _Runner:
    """Batched forward passes of a decoder with a DynamicCache and per-row positions."""

    def __init__(self, backend: Backend) -> None:
        self.backend = backend
        self.model = backend.model
        self.decoder = self.model.get_decoder()
        self.head = self.model.get_output_embeddings()
        self.kw = _forward_kwarg_name(self.decoder)
        cfg = self.model.config.get_text_config(decoder=True)
        vocab = getattr(cfg, "vocab_size", None)
        self.vocab_size = int(vocab) if vocab else len(backend.tokenizer)
        self.pad_id = 0

    def new_cache(self) -> Any:
        from transformers import DynamicCache

        return DynamicCache(config=self.model.config)

    def forward(
        self,
        chunks: list[list[int]],
        start_pos: list[int],
        attn: torch.Tensor | None,
        cache: Any,
        n_out: list[int] | None = None,
    ) -> tuple[list[torch.Tensor], torch.Tensor]:
        """Feed each row its chunk; returns (per row: logits at its last ``n_out`` tokens, mask)."""
        b = len(chunks)
        width = max(len(c) for c in chunks)
        ids = torch.full((b, width), self.pad_id, dtype=torch.long)
        new_mask = torch.zeros((b, width), dtype=torch.long)
        pos = torch.zeros((b, width), dtype=torch.long)
        for r, chunk in enumerate(chunks):
            ids[r, : len(chunk)] = torch.tensor(chunk, dtype=torch.long)
            new_mask[r, : len(chunk)] = 1
            pos[r] = start_pos[r] + torch.arange(width)
        mask = new_mask if attn is None else torch.cat([attn, new_mask], dim=1)
        out = self.decoder(
            input_ids=ids, attention_mask=mask, position_ids=pos, use_cache=True, **{self.kw: cache}
        )
        hidden = out.last_hidden_state
        n_out = n_out or [1] * b
        rows_idx, cols_idx = [], []
        for r, chunk in enumerate(chunks):
            for j in range(len(chunk) - n_out[r], len(chunk)):
                rows_idx.append(r)
                cols_idx.append(j)
        logits = self.head(hidden[torch.tensor(rows_idx), torch.tensor(cols_idx)]).float()
        return list(torch.split(logits, n_out)), mask


@dataclass
class _PrefixEntry:
    ids: list[int]
    cache: Any
    last_logits: torch.Tensor


@dataclass
class EngineState:
    """Per-backend state kept between calls: the runner and the prefix KV cache."""

    runner: _Runner
    prefixes: dict[tuple[int, ...], _PrefixEntry] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)


def engine_state(backend: Backend) -> EngineState:
    st = backend.extra.get("engine")
    if st is None:
        st = EngineState(_Runner(backend))
        backend.extra["engine"] = st
    return st


# ------------------------------------------------------------------- sampling
def _draw(
    logits: torch.Tensor,
    allowed: torch.Tensor | None,
    n: int,
    temperature: float,
    gen: torch.Generator,
) -> list[tuple[int, int]]:
    """``n`` draws of a next token; returns [(token, how many draws)], token ascending.

    Inverse-CDF sampling over the allowed tokens with uniforms from ``gen``.
    """
    sub = logits if allowed is None else logits[allowed]
    if temperature <= 0.0:
        j = int(torch.argmax(sub))
        return [(int(allowed[j]) if allowed is not None else j, n)]
    probs = torch.softmax(sub.double() / temperature, dim=-1)
    cdf = torch.cumsum(probs, dim=0)
    u = torch.rand(n, generator=gen, dtype=torch.float64) * cdf[-1]
    j = torch.searchsorted(cdf, u).clamp_(max=sub.numel() - 1)
    picks = allowed[j] if allowed is not None else j
    toks, counts = torch.unique(picks, return_counts=True)
    return [(int(t), int(c)) for t, c in zip(toks.tolist(), counts.tolist(), strict=True)]


def _forced_walk(parser: Any) -> tuple[str, Any, bool]:
    """Characters the parser forces from here; returns (text, parser, finished)."""
    text = ""
    while True:
        chars = parser.get_allowed_characters()
        allowed = [c for c in chars if c not in WHITESPACE]
        if not allowed:
            # only whitespace: inside a fixed string it is part of the text, else the end
            if chars and not parser.can_end():
                allowed = [chars[0]]
            else:
                return text, parser, bool(parser.can_end())
        if len(allowed) != 1 or parser.can_end():
            return text, parser, False
        text += allowed[0]
        parser = parser.add_character(allowed[0])


def _allowed_ids(
    enforcer: Any, tokens: list[int], info: _TokenInfo, memo: dict[Any, torch.Tensor]
) -> torch.Tensor:
    """Allowed next-token ids after ``tokens`` as a tensor (end-of-text removed), memoised."""
    token_list = enforcer.get_allowed_tokens(tokens)
    parser = enforcer.prefix_states[tuple(tokens)].parser
    sk = parser.shortcut_key()
    if isinstance(sk, tuple) and len(sk) == 4 and sk[0] == "json_freetext":
        # the free-text list depends only on how many characters may still follow
        _, cur, lo, hi = sk
        key: Any = (
            "freetext",
            min(info.max_token_len, max(0, lo - cur)),
            min(info.max_token_len, hi - cur),
        )
    else:
        key = ("list", id(token_list))
    hit = memo.get(key)
    if hit is None:
        ids = torch.tensor(token_list.allowed_tokens, dtype=torch.long)
        hit = memo[key] = ids[~info.is_eos[ids]]
    return hit


class _NgramIndex:
    """Prompt-lookup drafts: what followed the latest earlier occurrence of the last n-gram.

    The small model often copies phrases of the few-shot rationales and of the scene
    text; a draft of those continuations is verified in one forward pass.
    """

    def __init__(
        self, corpus: list[int], info: _TokenInfo, orders: tuple[int, ...] = (3, 2)
    ) -> None:
        self.corpus = corpus
        self.orders = orders
        self.index: dict[tuple[int, ...], int] = {}
        for n in orders:
            for i in range(len(corpus) - n):
                self.index[tuple(corpus[i : i + n])] = i + n  # latest occurrence wins
        bad = torch.zeros(info.vocab_size, dtype=torch.bool)
        for i, st in enumerate(info.strs):
            if '"' in st or "\\" in st or "\n" in st or "\ufffd" in st:
                bad[i] = True
        bad[info.eos_ids] = True
        self.bad = bad

    def propose(self, tokens: list[int], length: int) -> list[int]:
        for n in self.orders:
            if len(tokens) < n:
                continue
            end = self.index.get(tuple(tokens[-n:]))
            if end is None:
                continue
            draft = []
            for t in self.corpus[end : end + length]:
                if t >= self.bad.numel() or self.bad[t]:
                    break
                draft.append(t)
            return draft
        return []


def _target_probs(logits: torch.Tensor, allowed: torch.Tensor, temperature: float) -> torch.Tensor:
    full = torch.zeros(logits.numel(), dtype=torch.float64)
    sub = logits[allowed].double()
    if temperature <= 0.0:
        full[allowed[int(torch.argmax(sub))]] = 1.0
    else:
        full[allowed] = torch.softmax(sub / temperature, dim=-1)
    return full


def _sample_full(probs: torch.Tensor, gen: torch.Generator) -> int:
    cdf = torch.cumsum(probs, dim=0)
    u = torch.rand(1, generator=gen, dtype=torch.float64) * cdf[-1]
    return int(torch.searchsorted(cdf, u).clamp_(max=probs.numel() - 1))


def _rationale_step(
    row: _Row,
    logits: torch.Tensor,
    enforcer: Any,
    info: _TokenInfo,
    tokenizer: Any,
    settings: SampleSettings,
    gen: torch.Generator,
    memo: dict[Any, torch.Tensor],
) -> tuple[_Row, int]:
    """One rationale step: verify the row's draft, draw one more token.

    Speculative sampling with a point-mass draft is exact: draft token d is kept with
    probability p(d); at the first rejection the token is drawn from p without d, and
    after a fully kept draft one more token is drawn. Returns (child, draft tokens used).
    """
    child = _Row(
        tokens=list(row.tokens),
        pending=[],
        count=row.count,
        next_pos=row.next_pos,
        text=row.text,
        rationale_start=row.rationale_start,
        rationale_tokens=row.rationale_tokens,
    )
    out: list[int] = []
    final: int | None = None
    for j in range(len(row.draft) + 1):
        prefix = row.tokens + out
        allowed = _allowed_ids(enforcer, prefix, info, memo)
        if row.rationale_start is not None and j == 0 and len(row.text) == row.rationale_start:
            allowed = allowed[~info.quote_start[allowed]]  # no empty rationale
        if allowed.numel() == 0:
            break
        probs = _target_probs(logits[j], allowed, settings.temperature)
        if j < len(row.draft):
            d = row.draft[j]
            u = float(torch.rand(1, generator=gen, dtype=torch.float64))
            if u < float(probs[d]):
                out.append(d)
                continue
            probs[d] = 0.0
            if float(probs.sum()) <= 0.0:
                break
        final = _sample_full(probs, gen)
        break
    used = 0
    for d in out:
        _advance(child, d, enforcer, info, tokenizer, settings, fed=True)
        used += 1
        if child.done or child.pending:
            # the answer ended (or forced text follows) inside the draft: drop the rest
            return child, used
    if final is not None:
        _advance(child, final, enforcer, info, tokenizer, settings)
    elif not child.done and not child.pending:
        child.done = True  # no allowed continuation: the answer stays incomplete
    return child, used


class SampleSettings:
    """What a call decodes; part of the replay-cache key (see :meth:`key`)."""

    def __init__(
        self,
        k: int,
        temperature: float,
        max_rationale_tokens: int = 24,
        max_new_tokens: int = 160,
        constrained: bool = True,
        one_sentence: bool = True,
        speculative: int = 5,
    ) -> None:
        self.k = int(k)
        self.temperature = float(temperature)
        self.max_rationale_tokens = int(max_rationale_tokens)
        self.max_new_tokens = int(max_new_tokens)
        self.constrained = bool(constrained)
        self.one_sentence = bool(one_sentence)
        self.speculative = int(speculative)  # draft length of prompt-lookup decoding (0: off)

    def key(self) -> dict[str, Any]:
        return dict(self.__dict__)


def generate_answers(
    backend: Backend,
    prefix_messages: list[dict[str, str]],
    user_text: str,
    schema: dict[str, Any] | None,
    settings: SampleSettings,
    seed: int,
) -> tuple[list[Sample], EngineStats, str]:
    """Sample ``settings.k`` answers; returns (distinct samples, stats, prompt text)."""
    st = engine_state(backend)
    with st.lock, torch.inference_mode():
        return _generate(st, backend, prefix_messages, user_text, schema, settings, seed)


def _chat_ids(
    tokenizer: Any, messages: list[dict[str, str]], add_generation_prompt: bool
) -> tuple[str, list[int]]:
    text = tokenizer.apply_chat_template(
        messages, tokenize=False, add_generation_prompt=add_generation_prompt
    )
    return text, tokenizer.encode(text, add_special_tokens=False)


def _generate(
    st: EngineState,
    backend: Backend,
    prefix_messages: list[dict[str, str]],
    user_text: str,
    schema: dict[str, Any] | None,
    settings: SampleSettings,
    seed: int,
) -> tuple[list[Sample], EngineStats, str]:
    tok = backend.tokenizer
    runner = st.runner
    stats = EngineStats()
    gen = torch.Generator().manual_seed(int(seed) & 0x7FFF_FFFF_FFFF_FFFF)

    # Prompt = fixed prefix (cached) + scene suffix. The full chat text is tokenised once
    # and split where the prefix ends (token boundaries agree: the prefix ends in "\n").
    prefix_text, prefix_ids = _chat_ids(tok, prefix_messages, add_generation_prompt=False)
    full_text, full_ids = _chat_ids(
        tok, [*prefix_messages, {"role": "user", "content": user_text}], add_generation_prompt=True
    )
    if full_ids[: len(prefix_ids)] != prefix_ids:
        prefix_ids = []
    suffix_ids = full_ids[len(prefix_ids) :]

    info = token_info(tok, runner.vocab_size)
    enforcer = None
    start_text = ""
    parser0 = None
    if schema is not None and settings.constrained:
        from lmformatenforcer import CharacterLevelParserConfig, JsonSchemaParser, TokenEnforcer

        enforcer = TokenEnforcer(info.data, JsonSchemaParser(schema))
        # After TokenEnforcer set its default config: no whitespace, keys in schema order.
        enforcer.root_parser.config = CharacterLevelParserConfig(
            alphabet=info.data.tokenizer_alphabet,
            max_consecutive_whitespaces=1,  # structural whitespace is dropped by _forced_walk
            force_json_field_order=True,
        )
        enforcer.get_allowed_tokens([])
        start_text, parser0, _ = _forced_walk(enforcer.root_parser)
    start_ids = tok.encode(start_text, add_special_tokens=False) if start_text else []
    stats.prompt_tokens = len(full_ids) + len(start_ids)
    stats.prefix_tokens = len(prefix_ids)

    t0 = time.perf_counter()
    key = tuple(prefix_ids)
    entry = st.prefixes.get(key) if prefix_ids else None
    if prefix_ids and entry is None:
        cache = runner.new_cache()
        logits, _ = runner.forward([prefix_ids], [0], None, cache)
        stats.forward_calls += 1
        entry = _PrefixEntry(prefix_ids, cache, logits[0])
        st.prefixes.clear()
        st.prefixes[key] = entry
    else:
        stats.prefix_cache_hit = entry is not None
    if entry is not None:
        cache = copy.deepcopy(entry.cache)
        attn = torch.ones((1, len(prefix_ids)), dtype=torch.long)
    else:
        cache = runner.new_cache()
        attn = None
    first_chunk = suffix_ids + start_ids
    logits, attn = runner.forward([first_chunk], [len(prefix_ids)], attn, cache)
    stats.forward_calls += 1
    stats.prefill_s = time.perf_counter() - t0

    # Register the forced start with the enforcer, token by token.
    tokens0: list[int] = []
    if enforcer is not None:
        for t in start_ids:
            tokens0.append(t)
            enforcer.get_allowed_tokens(tokens0)
        parser0 = enforcer.prefix_states[tuple(tokens0)].parser
    root = _Row(
        tokens=tokens0,
        pending=[],
        count=settings.k,
        next_pos=len(prefix_ids) + len(first_chunk),
        text=start_text,
        parser=parser0,
    )
    rows = [root]
    finished: list[_Row] = []
    row_logits = logits
    allowed_cache: dict[Any, torch.Tensor] = {}
    lookup = _NgramIndex(full_ids + start_ids, info) if settings.speculative > 0 else None
    t1 = time.perf_counter()
    while rows:
        children: list[_Row] = []
        parents: list[int] = []
        for r_idx, row in enumerate(rows):
            lg = row_logits[r_idx]
            in_rationale = row.rationale_start is not None
            if in_rationale and enforcer is not None:
                # one draw per row (its samples share the hypothesis), drafts verified
                child, used = _rationale_step(
                    row, lg, enforcer, info, tok, settings, gen, allowed_cache
                )
                stats.draft_tokens += len(row.draft)
                stats.draft_accepted += used
                if used < len(row.draft):  # forget the rejected draft tokens
                    attn[r_idx, row.draft_col + used : row.draft_col + len(row.draft)] = 0
                if child.done:
                    finished.append(child)
                else:
                    children.append(child)
                    parents.append(r_idx)
                continue
            if enforcer is not None:
                allowed = _allowed_ids(enforcer, row.tokens, info, allowed_cache)
                if allowed.numel() == 0:
                    row.done = True
                    finished.append(row)
                    continue
            else:
                allowed = info.free_ids
            for tok_id, cnt in _draw(lg[-1], allowed, row.count, settings.temperature, gen):
                child = _Row(
                    tokens=list(row.tokens),
                    pending=[],
                    count=cnt,
                    next_pos=row.next_pos,
                    text=row.text,
                    rationale_start=row.rationale_start,
                    rationale_tokens=row.rationale_tokens,
                )
                _advance(child, tok_id, enforcer, info, tok, settings)
                if child.done:
                    finished.append(child)
                else:
                    children.append(child)
                    parents.append(r_idx)
        if not children:
            break
        sel = torch.tensor(parents, dtype=torch.long)
        if len(parents) != len(rows) or parents != list(range(len(rows))):
            cache.batch_select_indices(sel)
            attn = attn[sel]
        width0 = attn.shape[1]
        for c in children:
            c.draft = []
            if lookup is not None and c.rationale_start is not None and c.rationale_start >= 0:
                c.draft = lookup.propose(c.tokens, settings.speculative)
            c.draft_col = width0 + len(c.pending)
        stats.max_batch = max(stats.max_batch, len(children))
        row_logits, attn = runner.forward(
            [c.pending + c.draft for c in children],
            [c.next_pos for c in children],
            attn,
            cache,
            [1 + len(c.draft) for c in children],
        )
        stats.forward_calls += 1
        for c in children:
            c.next_pos += len(c.pending)
            c.pending = []
        rows = children
    stats.decode_s = time.perf_counter() - t1

    merged: dict[str, Sample] = {}
    for row in finished:
        text = (
            row.text if enforcer is not None else tok.decode(row.tokens, skip_special_tokens=True)
        )
        if enforcer is not None and row.complete and not text.rstrip().endswith("}"):
            text = text + "}"  # lm-format-enforcer ends the object at its last value
        stats.generated_tokens += len(row.tokens)
        if text in merged:
            merged[text].count += row.count
        else:
            merged[text] = Sample(text, row.count, len(row.tokens), row.complete)
    return list(merged.values()), stats, full_text


def _advance(
    row: _Row,
    tok_id: int,
    enforcer: Any,
    info: _TokenInfo,
    tokenizer: Any,
    settings: SampleSettings,
    fed: bool = False,
) -> None:
    """Append a token to ``row``: forced text after it, end of answer, limits.

    ``fed``: the token is already in the KV cache (an accepted draft token).
    """
    row.tokens.append(tok_id)
    if not fed:
        row.pending.append(tok_id)
    if row.rationale_start is not None:
        row.rationale_tokens += 1
    if enforcer is None:
        if tok_id in info.eos_ids:
            row.done = True
            row.complete = True
        else:
            row.text += info.strs[tok_id]
            if len(row.tokens) >= settings.max_new_tokens:
                row.done = True
        return
    enforcer.get_allowed_tokens(row.tokens)
    parser = enforcer.prefix_states[tuple(row.tokens)].parser
    row.text += info.strs[tok_id]
    while True:
        forced, parser, finished = _forced_walk(parser)
        if forced:
            for t in tokenizer.encode(forced, add_special_tokens=False):
                row.tokens.append(t)
                row.pending.append(t)
                enforcer.get_allowed_tokens(row.tokens)
            row.text += forced
            parser = enforcer.prefix_states[tuple(row.tokens)].parser
        if finished:
            row.done = True
            row.complete = True
            return
        if row.rationale_start is None and row.text.endswith(RATIONALE_KEY):
            row.rationale_start = len(row.text)
        if row.rationale_start is not None and row.rationale_start >= 0:
            body = row.text[row.rationale_start :]
            too_long = row.rationale_tokens >= settings.max_rationale_tokens
            sentence_done = (
                settings.one_sentence and len(body) >= 8 and body.rstrip().endswith(SENTENCE_END)
            )
            if (too_long or sentence_done) and '"' in parser.get_allowed_characters():
                # close the rationale: force the quote, then whatever follows it
                q = tokenizer.encode('"', add_special_tokens=False)
                for t in q:
                    row.tokens.append(t)
                    row.pending.append(t)
                    enforcer.get_allowed_tokens(row.tokens)
                row.text += '"'
                parser = enforcer.prefix_states[tuple(row.tokens)].parser
                row.rationale_start = -1  # closed; no more rationale rules
                continue
        if row.rationale_start == -1:
            row.rationale_start = None
        if len(row.tokens) >= settings.max_new_tokens:
            row.done = True
        return

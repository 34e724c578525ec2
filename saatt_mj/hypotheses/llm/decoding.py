"""A generic constrained, batched, deduplicated sampler of k answers under a JSON schema.

Nothing here knows about SAATT: the schema comes from the caller, and so does the one
rule for free text (:class:`SharedText`, e.g. SAATT's rationale, :mod:`.rationale`).

* The fixed prompt prefix is prefilled once per :class:`Decoder`; every call starts
  from a copy of that KV cache and prefills only the rest of the prompt.
* lm-format-enforcer's ``JsonSchemaParser`` (no whitespace, fixed key order) drives a
  ``TokenEnforcer`` that gives the allowed tokens at every position. Wherever the
  parser allows exactly one character the text is forced and fed to the model in the
  same forward pass as the next sampled token: the JSON skeleton costs no decode steps.
* The k samples share one batch and samples that agree share one row: a row stands for
  ``count`` samples; at a free token it draws ``count`` tokens (ancestral sampling) and
  splits into one row per distinct token. Inside the shared-text field a row draws once
  for all its samples (they are one hypothesis by then), with prompt-lookup drafts
  verified in the forward pass of the next token (exact speculative sampling).
* A ``torch.Generator`` seeded by the caller: the same seed gives the same answers.

The per-token pieces (tokenizer data, draws, forced text, prompt-lookup drafts) are in
:mod:`.sampling`; this module holds one call's state and the :class:`Decoder`.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import torch

from saatt_mj.hypotheses.llm.sampling import (
    TokenInfo,
    _draw,
    _forced_walk,
    _NgramIndex,
    _sample_full,
    _target_probs,
)
from saatt_mj.hypotheses.llm.threads import INVARIANT_ROWS, FreeCores, decode_threads


@dataclass
class Sample:
    """One distinct decoded answer and the number of the k samples that gave it."""

    text: str
    count: int
    tokens: int
    complete: bool


@dataclass
class EngineStats:
    """Work and time of one call (seconds, tokens, forward passes)."""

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
    runner: str = ""
    prefill_threads: int = 0
    decode_threads: int = 0

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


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
        self.max_rationale_tokens = int(max_rationale_tokens)  # cap of the shared text
        self.max_new_tokens = int(max_new_tokens)
        self.constrained = bool(constrained)
        self.one_sentence = bool(one_sentence)  # the shared text ends at its first sentence
        self.speculative = int(speculative)  # draft length of prompt-lookup decoding (0: off)

    def key(self) -> dict[str, Any]:
        return dict(self.__dict__)


class SharedText(Protocol):
    """The free-text field whose samples a row shares (e.g. SAATT's rationale)."""

    opener: str  # the answer text right before the field's first character

    def may_start(self, token_text: str) -> bool:
        """Whether the field may start with this token (e.g. not empty)."""
        ...

    def should_close(self, body: str, n_tokens: int, settings: SampleSettings) -> bool:
        """Whether to close the field after ``body`` (``n_tokens`` tokens so far)."""
        ...


@dataclass
class _Row:
    tokens: list[int]  # generated tokens (after the prompt), forced and sampled
    pending: list[int]  # tokens not yet fed to the model
    count: int
    next_pos: int
    text: str = ""
    shared_start: int | None = None  # len(text) where the shared text began (-1: closed)
    shared_tokens: int = 0
    done: bool = False
    complete: bool = False
    draft: list[int] = field(default_factory=list)  # fed speculatively in the last forward
    draft_col: int = 0  # mask column of the first draft token

    def child(self, count: int) -> _Row:
        return _Row(
            tokens=list(self.tokens),
            pending=[],
            count=count,
            next_pos=self.next_pos,
            text=self.text,
            shared_start=self.shared_start,
            shared_tokens=self.shared_tokens,
        )


# --------------------------------------------------------------------- one call
@dataclass
class _Prefix:
    ids: list[int]
    cache: Any


class _Call:
    """The state of one call: enforcer, rows, random generator, statistics."""

    def __init__(
        self,
        runner: Any,
        tokenizer: Any,
        info: TokenInfo,
        schema: dict[str, Any] | None,
        settings: SampleSettings,
        shared: SharedText | None,
        seed: int,
    ) -> None:
        self.runner = runner
        self.tok = tokenizer
        self.info = info
        self.settings = settings
        self.shared = shared
        self.gen = torch.Generator().manual_seed(int(seed) & 0x7FFF_FFFF_FFFF_FFFF)
        self.stats = EngineStats()
        self.memo: dict[Any, torch.Tensor] = {}
        self.enforcer = None
        self.start_text = ""
        if schema is not None and settings.constrained:
            from lmformatenforcer import (
                CharacterLevelParserConfig,
                JsonSchemaParser,
                TokenEnforcer,
            )

            parser: Any = JsonSchemaParser(schema)
            select = getattr(shared, "language", None)
            if shared is not None and select is not None:
                # the shared field follows a per-row finite language (see .language)
                from saatt_mj.hypotheses.llm.language import FieldLanguageParser

                parser = FieldLanguageParser(parser, shared.opener, select)
            enforcer = TokenEnforcer(info.data, parser)
            # After TokenEnforcer set its default config: no whitespace, keys in order.
            enforcer.root_parser.config = CharacterLevelParserConfig(
                alphabet=info.data.tokenizer_alphabet,
                max_consecutive_whitespaces=1,  # structural whitespace is dropped by the walk
                force_json_field_order=True,
            )
            enforcer.get_allowed_tokens([])
            self.start_text, _, _ = _forced_walk(enforcer.root_parser)
            self.enforcer = enforcer
        self.start_ids = (
            tokenizer.encode(self.start_text, add_special_tokens=False) if self.start_text else []
        )
        if shared is not None:
            name = f"no_start:{type(shared).__qualname__}:{shared.opener}"
            self.no_start = info.token_mask(name, lambda s: not shared.may_start(s))

    # ------------------------------------------------------------ enforcer access
    def _parser(self, tokens: list[int]) -> Any:
        return self.enforcer.prefix_states[tuple(tokens)].parser

    def allowed_ids(self, tokens: list[int]) -> torch.Tensor:
        """Allowed next-token ids after ``tokens`` as a tensor (end-of-text removed), memoised."""
        token_list = self.enforcer.get_allowed_tokens(tokens)
        sk = self._parser(tokens).shortcut_key()
        if isinstance(sk, tuple) and len(sk) == 4 and sk[0] == "json_freetext":
            # the free-text list depends only on how many characters may still follow
            _, cur, lo, hi = sk
            n = self.info.max_token_len
            key: Any = ("freetext", min(n, max(0, lo - cur)), min(n, hi - cur))
        else:
            key = ("list", id(token_list))
        hit = self.memo.get(key)
        if hit is None:
            # ascending: the enforcer walks sets of characters, so its list order follows
            # the process's string-hash seed, and inverse-CDF draws follow the order
            ids = torch.tensor(sorted(token_list.allowed_tokens), dtype=torch.long)
            hit = self.memo[key] = ids[~self.info.is_eos[ids]]
        return hit

    def needed_ids(self, row: _Row) -> list[torch.Tensor]:
        """The token ids whose logits the next step of ``row`` can read: at its last token
        and after each draft token (the enforcer's allowed ids there, which
        :meth:`branch` and :meth:`shared_step` draw from); none after a draft token that
        is not allowed (the draft is rejected there)."""
        tokens = list(row.tokens)
        out: list[torch.Tensor] = []
        for j in range(len(row.draft) + 1):
            allowed = self.allowed_ids(tokens)
            out.append(allowed)
            if j == len(row.draft):
                break
            if not bool((allowed == row.draft[j]).any()):
                out.extend(allowed[:0] for _ in range(len(row.draft) - j))
                break
            tokens.append(row.draft[j])
        return out

    def _feed_forced(self, row: _Row, text: str) -> None:
        for t in self.tok.encode(text, add_special_tokens=False):
            row.tokens.append(t)
            row.pending.append(t)
            self.enforcer.get_allowed_tokens(row.tokens)
        row.text += text

    # ----------------------------------------------------------------- advance
    def advance(self, row: _Row, tok_id: int, fed: bool = False) -> None:
        """Append a token to ``row``: forced text after it, end of answer, limits.

        ``fed``: the token is already in the KV cache (an accepted draft token).
        """
        settings, info = self.settings, self.info
        row.tokens.append(tok_id)
        if not fed:
            row.pending.append(tok_id)
        if row.shared_start is not None:
            row.shared_tokens += 1
        if self.enforcer is None:
            if tok_id in info.eos_ids:
                row.done = True
                row.complete = True
            else:
                row.text += info.strs[tok_id]
                if len(row.tokens) >= settings.max_new_tokens:
                    row.done = True
            return
        self.enforcer.get_allowed_tokens(row.tokens)
        parser = self._parser(row.tokens)
        row.text += info.strs[tok_id]
        while True:
            forced, parser, finished = _forced_walk(parser)
            if forced:
                self._feed_forced(row, forced)
                parser = self._parser(row.tokens)
            if finished:
                row.done = True
                row.complete = True
                return
            shared = self.shared
            if shared is not None:
                if row.shared_start is None and row.text.endswith(shared.opener):
                    row.shared_start = len(row.text)
                if row.shared_start is not None and row.shared_start >= 0:
                    body = row.text[row.shared_start :]
                    if (
                        shared.should_close(body, row.shared_tokens, settings)
                        and '"' in parser.get_allowed_characters()
                    ):
                        # close the field: force the quote, then whatever follows it
                        self._feed_forced(row, '"')
                        parser = self._parser(row.tokens)
                        row.shared_start = -1  # closed; no more shared-text rules
                        continue
            if row.shared_start == -1:
                row.shared_start = None
            if len(row.tokens) >= settings.max_new_tokens:
                row.done = True
            return

    def shared_step(self, row: _Row, logits: torch.Tensor) -> tuple[_Row, int]:
        """One shared-text step: verify the row's draft, draw one more token.

        Speculative sampling with a point-mass draft is exact: draft token d is kept
        with probability p(d); at the first rejection the token is drawn from p
        without d, and after a fully kept draft one more token is drawn. Returns
        (child, draft tokens used).
        """
        gen, temperature = self.gen, self.settings.temperature
        child = row.child(row.count)
        out: list[int] = []
        final: int | None = None
        for j in range(len(row.draft) + 1):
            allowed = self.allowed_ids(row.tokens + out)
            if row.shared_start is not None and j == 0 and len(row.text) == row.shared_start:
                allowed = allowed[~self.no_start[allowed]]  # e.g. no empty rationale
            if allowed.numel() == 0:
                break
            probs = _target_probs(logits[j], allowed, temperature)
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
            self.advance(child, d, fed=True)
            used += 1
            if child.done or child.pending:
                # the answer ended (or forced text follows) inside the draft: drop the rest
                return child, used
        if final is not None:
            self.advance(child, final)
        elif not child.done and not child.pending:
            child.done = True  # no allowed continuation: the answer stays incomplete
        return child, used

    def branch(self, row: _Row, logits: torch.Tensor) -> list[_Row]:
        """Draw ``row.count`` next tokens at a free position: one child per distinct token."""
        if self.enforcer is not None:
            allowed = self.allowed_ids(row.tokens)
            if allowed.numel() == 0:
                row.done = True
                return [row]
        else:
            allowed = self.info.free_ids
        children = []
        for tok_id, cnt in _draw(
            logits[-1], allowed, row.count, self.settings.temperature, self.gen
        ):
            child = row.child(cnt)
            self.advance(child, tok_id)
            children.append(child)
        return children


class Decoder:
    """Constrained batched sampling on one runner, with its prompt-prefix KV cache.

    Args:
        runner: an object with ``new_cache(capacity)`` and ``forward(chunks, start_pos,
            attn, cache, n_out, out_ids)`` (see :mod:`.runner`; ``out_ids``: the ids whose
            logits a step needs, None: all).
        tokenizer: the model's tokenizer.
    """

    def __init__(self, runner: Any, tokenizer: Any) -> None:
        self.runner = runner
        self.tokenizer = tokenizer
        self.info = TokenInfo(tokenizer, runner.vocab_size)
        self.lock = threading.Lock()
        self._prefix: _Prefix | None = None
        self.threads = torch.get_num_threads()  # the configured count (prefills use it)
        self.free_cores = FreeCores() if self.threads > 1 else None
        self._decode_threads = self.threads

    def _forward(
        self,
        chunks: list[list[int]],
        start_pos: list[int],
        attn: torch.Tensor | None,
        cache: Any,
        n_out: list[int] | None = None,
        out_ids: list[list[torch.Tensor]] | None = None,
    ) -> tuple[list[torch.Tensor], torch.Tensor]:
        """``runner.forward`` on the configured threads, or fewer for a small step."""
        size = len(chunks) * max(len(c) for c in chunks)
        n = self._decode_threads if size <= INVARIANT_ROWS else self.threads
        if torch.get_num_threads() != n:
            torch.set_num_threads(n)
        return self.runner.forward(chunks, start_pos, attn, cache, n_out, out_ids)

    def decode(
        self,
        prefix_ids: list[int],
        suffix_ids: list[int],
        schema: dict[str, Any] | None,
        settings: SampleSettings,
        seed: int,
        shared: SharedText | None = None,
        adaptive_threads: bool = False,
    ) -> tuple[list[Sample], EngineStats]:
        """Sample ``settings.k`` answers after the prompt ``prefix_ids + suffix_ids``.

        ``prefix_ids`` is the part cached between calls (empty: nothing cached).
        ``adaptive_threads``: run small decode steps on the cores other processes leave
        free (:mod:`.threads`); faster under contention, but not shown to keep every
        bit of the output (a sampled split differed once in a check), so off by default.
        """
        with self.lock, torch.inference_mode():
            self._decode_threads = self.threads
            if adaptive_threads and self.free_cores is not None:
                self._decode_threads = decode_threads(self.threads, self.free_cores.free())
            try:
                samples, stats = self._decode(
                    prefix_ids, suffix_ids, schema, settings, seed, shared
                )
            finally:
                if torch.get_num_threads() != self.threads:
                    torch.set_num_threads(self.threads)
            stats.runner = getattr(self.runner, "name", type(self.runner).__name__)
            stats.prefill_threads = self.threads
            stats.decode_threads = self._decode_threads
            return samples, stats

    def _start(
        self,
        call: _Call,
        prefix_ids: list[int],
        first_chunk: list[int],
        out_ids: list[list[torch.Tensor]] | None = None,
    ) -> tuple[Any, list[torch.Tensor], torch.Tensor]:
        """Prefill: the cached prefix (computed once) and the rest of the prompt
        (``out_ids``: the ids whose logits the first draw reads, None: all)."""
        runner, stats = self.runner, call.stats
        capacity = len(prefix_ids) + len(first_chunk) + call.settings.max_new_tokens + 64
        entry = self._prefix if prefix_ids and self._prefix is not None else None
        if entry is not None and entry.ids != prefix_ids:
            entry = None
        if prefix_ids and entry is None:
            cache = runner.new_cache(capacity)
            self._forward([prefix_ids], [0], None, cache)
            stats.forward_calls += 1
            entry = self._prefix = _Prefix(list(prefix_ids), cache)
        else:
            stats.prefix_cache_hit = entry is not None
        if entry is not None:
            cache = entry.cache.copy()
            attn = torch.ones((1, len(prefix_ids)), dtype=torch.long)
        else:
            cache = runner.new_cache(capacity)
            attn = None
        logits, attn = self._forward([first_chunk], [len(prefix_ids)], attn, cache, None, out_ids)
        stats.forward_calls += 1
        return cache, logits, attn

    def _decode(
        self,
        prefix_ids: list[int],
        suffix_ids: list[int],
        schema: dict[str, Any] | None,
        settings: SampleSettings,
        seed: int,
        shared: SharedText | None,
    ) -> tuple[list[Sample], EngineStats]:
        call = _Call(self.runner, self.tokenizer, self.info, schema, settings, shared, seed)
        stats = call.stats
        start_ids = call.start_ids
        stats.prompt_tokens = len(prefix_ids) + len(suffix_ids) + len(start_ids)
        stats.prefix_tokens = len(prefix_ids)

        t0 = time.perf_counter()
        # Register the forced start with the enforcer, token by token.
        tokens0: list[int] = []
        first_ids = None
        if call.enforcer is not None:
            for t in start_ids:
                tokens0.append(t)
                call.enforcer.get_allowed_tokens(tokens0)
            first_ids = [[call.allowed_ids(tokens0)]]
        first_chunk = suffix_ids + start_ids
        cache, row_logits, attn = self._start(call, prefix_ids, first_chunk, first_ids)
        stats.prefill_s = time.perf_counter() - t0

        rows = [
            _Row(
                tokens=tokens0,
                pending=[],
                count=settings.k,
                next_pos=len(prefix_ids) + len(first_chunk),
                text=call.start_text,
            )
        ]
        finished: list[_Row] = []
        lookup = (
            _NgramIndex(prefix_ids + first_chunk, self.info)
            if settings.speculative > 0 and shared is not None
            else None
        )
        t1 = time.perf_counter()
        while rows:
            children: list[_Row] = []
            parents: list[int] = []
            for r_idx, row in enumerate(rows):
                lg = row_logits[r_idx]
                if row.shared_start is not None and call.enforcer is not None:
                    # one draw per row (its samples share the text), drafts verified
                    child, used = call.shared_step(row, lg)
                    stats.draft_tokens += len(row.draft)
                    stats.draft_accepted += used
                    if used < len(row.draft):  # forget the rejected draft tokens
                        attn[r_idx, row.draft_col + used : row.draft_col + len(row.draft)] = 0
                    new = [child]
                else:
                    new = call.branch(row, lg)
                for child in new:
                    if child.done:
                        finished.append(child)
                    else:
                        children.append(child)
                        parents.append(r_idx)
            if not children:
                break
            if parents != list(range(len(rows))):
                sel = torch.tensor(parents, dtype=torch.long)
                cache.select(sel)
                attn = attn[sel]
            width0 = attn.shape[1]
            for c in children:
                c.draft = []
                if lookup is not None and c.shared_start is not None and c.shared_start >= 0:
                    c.draft = lookup.propose(c.tokens, settings.speculative)
                c.draft_col = width0 + len(c.pending)
            stats.max_batch = max(stats.max_batch, len(children))
            row_logits, attn = self._forward(
                [c.pending + c.draft for c in children],
                [c.next_pos for c in children],
                attn,
                cache,
                [1 + len(c.draft) for c in children],
                None if call.enforcer is None else [call.needed_ids(c) for c in children],
            )
            stats.forward_calls += 1
            for c in children:
                c.next_pos += len(c.pending)
                c.pending = []
            rows = children
        stats.decode_s = time.perf_counter() - t1
        return self._merge(call, finished), stats

    def _merge(self, call: _Call, finished: list[_Row]) -> list[Sample]:
        merged: dict[str, Sample] = {}
        for row in finished:
            if call.enforcer is not None:
                text = row.text
                if row.complete and not text.rstrip().endswith("}"):
                    text = text + "}"  # lm-format-enforcer ends the object at its last value
            else:
                text = self.tokenizer.decode(row.tokens, skip_special_tokens=True)
            call.stats.generated_tokens += len(row.tokens)
            if text in merged:
                merged[text].count += row.count
            else:
                merged[text] = Sample(text, row.count, len(row.tokens), row.complete)
        return list(merged.values())

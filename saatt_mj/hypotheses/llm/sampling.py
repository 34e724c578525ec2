"""The per-token pieces of the constrained sampler (:mod:`.decoding`).

* :class:`TokenInfo`: lm-format-enforcer's tokenizer data plus per-token facts (end
  tokens, cached masks);
* :func:`_draw`, :func:`_target_probs`, :func:`_sample_full`: inverse-CDF draws over
  the allowed tokens with uniforms from the caller's ``torch.Generator``;
* :func:`_forced_walk`: the characters the JSON parser forces from a position;
* :class:`_NgramIndex`: prompt-lookup drafts for speculative decoding.
"""

from __future__ import annotations

from typing import Any

import torch

WHITESPACE = " \t\n\r"


# ------------------------------------------------------------------ tokenizer data
class TokenInfo:
    """lm-format-enforcer tokenizer data plus per-token facts the decoder needs."""

    def __init__(self, tokenizer: Any, vocab_size: int) -> None:
        from lmformatenforcer import TokenEnforcerTokenizerData

        special = set(tokenizer.all_special_ids)
        added = {int(i) for i in getattr(tokenizer, "added_tokens_decoder", {})}
        n = min(vocab_size, len(tokenizer))
        strs = tokenizer.batch_decode([[i] for i in range(n)], clean_up_tokenization_spaces=False)
        regular = []
        for i, s in enumerate(strs):
            if i in special or i in added or s == "":
                continue
            # byte-level BPE tokens decode on their own, except parts of a multi-byte char
            regular.append((i, s, "\ufffd" not in s))
        self.strs = strs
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
        self._masks: dict[Any, torch.Tensor] = {}

    def token_mask(self, name: str, predicate: Any) -> torch.Tensor:
        """A cached (vocab,) bool mask of the tokens whose text satisfies ``predicate``."""
        mask = self._masks.get(name)
        if mask is None:
            mask = torch.zeros(self.vocab_size, dtype=torch.bool)
            for i, s in enumerate(self.strs):
                if predicate(s):
                    mask[i] = True
            self._masks[name] = mask
        return mask


# --------------------------------------------------------------------- sampling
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


def _forced_walk(parser: Any) -> tuple[str, Any, bool]:
    """Characters the parser forces from here; returns (text, parser, finished)."""
    text = ""
    while True:
        chars = parser.get_allowed_characters()
        if getattr(parser, "literal_whitespace", False):  # a space is text here
            allowed = list(chars)
            if len(allowed) != 1:
                return text, parser, False
            text += allowed[0]
            parser = parser.add_character(allowed[0])
            continue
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


class _NgramIndex:
    """Prompt-lookup drafts: what followed the latest earlier occurrence of the last n-gram.

    The small model often copies phrases of the few-shot answers and of the prompt; a
    draft of those continuations is verified in one forward pass.
    """

    def __init__(
        self, corpus: list[int], info: TokenInfo, orders: tuple[int, ...] = (3, 2)
    ) -> None:
        self.corpus = corpus
        self.orders = orders
        self.index: dict[tuple[int, ...], int] = {}
        for n in orders:
            for i in range(len(corpus) - n):
                self.index[tuple(corpus[i : i + n])] = i + n  # latest occurrence wins
        bad = info.token_mask(
            "draft_bad", lambda s: '"' in s or "\\" in s or "\n" in s or "\ufffd" in s
        ).clone()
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

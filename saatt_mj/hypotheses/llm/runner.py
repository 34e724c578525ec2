"""Batched forward passes of a causal LM with per-row positions and a KV cache.

Two runners with the same interface (``new_cache``, ``forward``):

* :class:`HFRunner` calls the model's own decoder (any Hugging Face causal LM) with a
  ``DynamicCache``.
* :class:`LlamaRunner`, for Llama-family decoders (SmolLM2 is one), runs the same
  tensor operations in the same order as ``transformers``' Llama code (so the logits
  are bit-identical, which :func:`make_runner` checks on the loaded model before using
  it) without its per-call machinery, on a preallocated KV cache: no ``torch.cat`` of
  the cache per layer and step, and about a third of the Python work per forward.

Rows in a batch may be at different lengths: a forward right-pads each row's chunk and
masks the padding out with the 2D attention mask (``attn``: 1 = attend, one column per
cache slot); positions are per row.
"""

from __future__ import annotations

import copy
import inspect
import logging
import math
from typing import Any

import torch
import torch.nn.functional as F

log = logging.getLogger(__name__)


# the lean runner's kernels; 2: one-token queries always take the packed-GQA SDPA call;
# 3: decode steps compute the output layer only for the tokens the sampler may draw
RUNNER_VERSION = 3
# above this many distinct ids a step computes the whole output layer (free text)
HEAD_SUBSET_MAX = 4096


def _forward_kwarg_name(model: Any) -> str:
    params = inspect.signature(model.forward).parameters
    return "cache" if "cache" in params else "past_key_values"


def _vocab_size(model: Any, tokenizer: Any) -> int:
    cfg = model.config.get_text_config(decoder=True)
    vocab = getattr(cfg, "vocab_size", None)
    return int(vocab) if vocab else len(tokenizer)


def _pad_batch(
    chunks: list[list[int]], start_pos: list[int]
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(ids, new mask columns, positions), each (rows, width), rows right-padded with 0."""
    b = len(chunks)
    width = max(len(c) for c in chunks)
    ids = torch.zeros((b, width), dtype=torch.long)
    new_mask = torch.zeros((b, width), dtype=torch.long)
    for r, chunk in enumerate(chunks):
        ids[r, : len(chunk)] = torch.tensor(chunk, dtype=torch.long)
        new_mask[r, : len(chunk)] = 1
    pos = torch.tensor(start_pos, dtype=torch.long)[:, None] + torch.arange(width)
    return ids, new_mask, pos


def _out_index(chunks: list[list[int]], n_out: list[int]) -> tuple[torch.Tensor, torch.Tensor]:
    rows_idx, cols_idx = [], []
    for r, chunk in enumerate(chunks):
        for j in range(len(chunk) - n_out[r], len(chunk)):
            rows_idx.append(r)
            cols_idx.append(j)
    return torch.tensor(rows_idx), torch.tensor(cols_idx)


class HFRunner:
    """Batched forward passes through the model's own decoder and a ``DynamicCache``."""

    name = "hf"

    def __init__(self, model: Any, tokenizer: Any) -> None:
        self.model = model
        self.decoder = model.get_decoder()
        self.head = model.get_output_embeddings()
        self.kw = _forward_kwarg_name(self.decoder)
        self.vocab_size = _vocab_size(model, tokenizer)

    def new_cache(self, capacity: int = 0) -> Any:
        """An empty cache (``capacity``: expected length in tokens, a hint only)."""
        del capacity
        from transformers import DynamicCache

        return _HFCache(DynamicCache(config=self.model.config))

    def forward(
        self,
        chunks: list[list[int]],
        start_pos: list[int],
        attn: torch.Tensor | None,
        cache: Any,
        n_out: list[int] | None = None,
        out_ids: list[list[torch.Tensor]] | None = None,
    ) -> tuple[list[torch.Tensor], torch.Tensor]:
        """Feed each row its chunk; returns (per row: logits at its last ``n_out`` tokens, mask).

        ``out_ids`` is accepted and ignored: a model's own output layer may be more than a
        plain product (a bias, soft-capping), so every logit is computed.
        """
        del out_ids
        ids, new_mask, pos = _pad_batch(chunks, start_pos)
        mask = new_mask if attn is None else torch.cat([attn, new_mask], dim=1)
        out = self.decoder(
            input_ids=ids,
            attention_mask=mask,
            position_ids=pos,
            use_cache=True,
            **{self.kw: cache.inner},
        )
        n_out = n_out or [1] * len(chunks)
        rows_idx, cols_idx = _out_index(chunks, n_out)
        logits = self.head(out.last_hidden_state[rows_idx, cols_idx]).float()
        return list(torch.split(logits, n_out)), mask


class _HFCache:
    def __init__(self, inner: Any) -> None:
        self.inner = inner

    def select(self, rows: torch.Tensor) -> None:
        """Keep (and repeat) the given batch rows, in that order."""
        self.inner.batch_select_indices(rows)

    def copy(self) -> _HFCache:
        return _HFCache(copy.deepcopy(self.inner))


class _StaticKV:
    """Keys and values of every layer in one preallocated buffer; ``length`` slots used."""

    def __init__(self, k: torch.Tensor, v: torch.Tensor, length: int = 0) -> None:
        self.k, self.v, self.length = k, v, length  # (layers, rows, kv heads, capacity, dim)

    @classmethod
    def empty(cls, layers: int, heads: int, dim: int, capacity: int, dtype) -> _StaticKV:
        shape = (layers, 1, heads, max(16, capacity), dim)
        return cls(torch.empty(shape, dtype=dtype), torch.empty(shape, dtype=dtype))

    @property
    def capacity(self) -> int:
        return self.k.shape[3]

    def reserve(self, extra: int) -> None:
        """Make room for ``extra`` more slots (doubling the buffer when full)."""
        need = self.length + extra
        if need <= self.capacity:
            return
        cap = max(need, 2 * self.capacity)
        shape = (*self.k.shape[:3], cap, self.k.shape[4])
        k, v = torch.empty(shape, dtype=self.k.dtype), torch.empty(shape, dtype=self.v.dtype)
        k[:, :, :, : self.length] = self.k[:, :, :, : self.length]
        v[:, :, :, : self.length] = self.v[:, :, :, : self.length]
        self.k, self.v = k, v

    def select(self, rows: torch.Tensor) -> None:
        """Keep (and repeat) the given batch rows, in that order."""
        n = self.length
        shape = (self.k.shape[0], len(rows), *self.k.shape[2:])
        k, v = torch.empty(shape, dtype=self.k.dtype), torch.empty(shape, dtype=self.v.dtype)
        k[:, :, :, :n] = self.k[:, rows, :, :n]
        v[:, :, :, :n] = self.v[:, rows, :, :n]
        self.k, self.v = k, v

    def copy(self) -> _StaticKV:
        return _StaticKV(self.k.clone(), self.v.clone(), self.length)


def _rms_norm(x: torch.Tensor, weight: torch.Tensor, eps: float) -> torch.Tensor:
    # transformers' LlamaRMSNorm, op for op
    dtype = x.dtype
    h = x.to(torch.float32)
    var = h.pow(2).mean(-1, keepdim=True)
    h = h * torch.rsqrt(var + eps)
    return weight * h.to(dtype)


def _rotate_half(x: torch.Tensor) -> torch.Tensor:
    half = x.shape[-1] // 2
    return torch.cat((-x[..., half:], x[..., :half]), dim=-1)


class LlamaRunner:
    """Lean forward passes of a Llama-family decoder on a preallocated KV cache.

    Op for op what ``transformers`` (5.x) computes for ``LlamaForCausalLM`` with SDPA
    attention, including which SDPA call it makes: no mask when nothing is masked and
    the query is the whole sequence, a packed-GQA call for one-token queries (the
    model's own forward makes it under a mask only; unmasked, it calls SDPA with
    ``enable_gqa``, whose bf16 CPU kernel is 6-9x slower for 1-8 rows: 0.29 against 0.04
    ms per layer for one row, 2.6 against 0.31 ms for eight, 400 keys, one thread; the two
    agree to the last bf16 bit in nearly every case), repeated key/value heads otherwise.
    """

    name = "llama"

    def __init__(self, model: Any, tokenizer: Any) -> None:
        cfg = model.config
        self.model = model
        self.vocab_size = _vocab_size(model, tokenizer)
        inner = model.get_decoder()
        self.embed = inner.embed_tokens.weight
        self.final_norm = inner.norm.weight
        self.eps = float(cfg.rms_norm_eps)
        self.head_w = model.get_output_embeddings().weight
        self.inv_freq = inner.rotary_emb.inv_freq.to(torch.float)
        self.rope_scale = float(inner.rotary_emb.attention_scaling)
        self.n_heads = int(cfg.num_attention_heads)
        self.n_kv = int(cfg.num_key_value_heads)
        self.groups = self.n_heads // self.n_kv
        self.head_dim = int(getattr(cfg, "head_dim", None) or cfg.hidden_size // self.n_heads)
        self.scaling = self.head_dim**-0.5
        self.dtype = self.embed.dtype
        self.layers = []
        for layer in inner.layers:
            a, m = layer.self_attn, layer.mlp
            self.layers.append(
                (
                    layer.input_layernorm.weight,
                    a.q_proj.weight,
                    a.q_proj.bias,
                    a.k_proj.weight,
                    a.k_proj.bias,
                    a.v_proj.weight,
                    a.v_proj.bias,
                    a.o_proj.weight,
                    a.o_proj.bias,
                    layer.post_attention_layernorm.weight,
                    m.gate_proj.weight,
                    m.up_proj.weight,
                    m.down_proj.weight,
                )
            )

    @staticmethod
    def supports(model: Any) -> str | None:
        """Why this runner cannot run ``model`` (None: it can)."""
        cfg = model.config
        if type(model).__name__ != "LlamaForCausalLM":
            return f"model class {type(model).__name__}"
        if getattr(cfg, "_attn_implementation", None) != "sdpa":
            return f"attention {getattr(cfg, '_attn_implementation', None)!r}"
        rope = getattr(cfg, "rope_parameters", None) or {}
        if rope.get("rope_type", "default") != "default":
            return f"rope type {rope.get('rope_type')!r}"
        if getattr(cfg, "mlp_bias", False) or getattr(cfg, "hidden_act", "silu") != "silu":
            return "MLP with bias or a non-SiLU activation"
        if getattr(cfg, "sliding_window", None) or getattr(cfg, "pretraining_tp", 1) != 1:
            return "sliding window or tensor-parallel pretraining"
        if any(
            hasattr(m, "base_layer") or type(m).__name__ != "Linear"
            for layer in model.get_decoder().layers
            for m in (layer.self_attn.q_proj, layer.mlp.down_proj)
        ):
            return "adapter-wrapped or replaced linear layers"
        return None

    def new_cache(self, capacity: int = 0) -> _StaticKV:
        """An empty one-row cache with room for ``capacity`` tokens (it grows if needed)."""
        return _StaticKV.empty(len(self.layers), self.n_kv, self.head_dim, capacity, self.dtype)

    def forward(
        self,
        chunks: list[list[int]],
        start_pos: list[int],
        attn: torch.Tensor | None,
        cache: _StaticKV,
        n_out: list[int] | None = None,
        out_ids: list[list[torch.Tensor]] | None = None,
    ) -> tuple[list[torch.Tensor], torch.Tensor]:
        """Feed each row its chunk; returns (per row: logits at its last ``n_out`` tokens, mask).

        ``out_ids`` (per row, per output position: the token ids whose logits are needed)
        lets the output layer, a fifth of the weights, be computed for the ids named
        anywhere in the step only; the other logits are -inf. None: every logit.
        """
        ids, new_mask, pos = _pad_batch(chunks, start_pos)
        b, q = ids.shape
        mask2d = new_mask if attn is None else torch.cat([attn, new_mask], dim=1)
        past = cache.length
        kv_len = past + q
        if mask2d.shape[1] != kv_len:
            raise ValueError(f"attention mask has {mask2d.shape[1]} columns, cache {kv_len}")
        if cache.k.shape[1] != b:
            raise ValueError(f"cache has {cache.k.shape[1]} rows, the batch {b}")
        cache.reserve(q)
        # transformers' mask: none when nothing is masked and the query is one token or
        # the whole sequence (then SDPA runs causal / unmasked), else bool (b, 1, q, kv).
        pad = mask2d.to(torch.bool)
        mask = None
        if not ((q == 1 or kv_len == q) and bool(pad.all())):
            kv_idx = torch.arange(kv_len)
            causal = kv_idx[None, None, None, :] <= (torch.arange(q) + past)[None, None, :, None]
            mask = (causal & pad[:, None, None, :]).expand(b, -1, q, kv_len)
        # rotary embedding
        freqs = pos[..., None].float() * self.inv_freq
        emb = torch.cat((freqs, freqs), dim=-1)
        cos = (emb.cos() * self.rope_scale).to(self.dtype).unsqueeze(1)
        sin = (emb.sin() * self.rope_scale).to(self.dtype).unsqueeze(1)
        h = F.embedding(ids, self.embed)
        hd, n_kv, g = self.head_dim, self.n_kv, self.groups
        for li, (ln1, wq, bq, wk, bk, wv, bv, wo, bo, ln2, wg, wu, wd) in enumerate(self.layers):
            x = _rms_norm(h, ln1, self.eps)
            qs = F.linear(x, wq, bq).view(b, q, -1, hd).transpose(1, 2)
            ks = F.linear(x, wk, bk).view(b, q, -1, hd).transpose(1, 2)
            vs = F.linear(x, wv, bv).view(b, q, -1, hd).transpose(1, 2)
            qs = (qs * cos) + (_rotate_half(qs) * sin)
            ks = (ks * cos) + (_rotate_half(ks) * sin)
            kbuf, vbuf = cache.k[li], cache.v[li]
            kbuf[:, :, past:kv_len] = ks
            vbuf[:, :, past:kv_len] = vs
            keys, values = kbuf[:, :, :kv_len], vbuf[:, :, :kv_len]
            if g > 1 and q == 1:
                out = F.scaled_dot_product_attention(
                    qs.reshape(b, n_kv, g, hd), keys, values, attn_mask=mask, scale=self.scaling
                )
            elif g > 1 and mask is None:
                out = F.scaled_dot_product_attention(
                    qs, keys, values, scale=self.scaling, is_causal=True, enable_gqa=True
                )
            else:
                if g > 1:
                    keys = keys[:, :, None].expand(b, n_kv, g, kv_len, hd)
                    keys = keys.reshape(b, n_kv * g, kv_len, hd)
                    values = values[:, :, None].expand(b, n_kv, g, kv_len, hd)
                    values = values.reshape(b, n_kv * g, kv_len, hd)
                out = F.scaled_dot_product_attention(
                    qs, keys, values, attn_mask=mask, scale=self.scaling, is_causal=False
                )
            out = out.reshape(out.shape[0], -1, q, hd).transpose(1, 2).contiguous()
            out = out.reshape(b, q, -1).contiguous()
            h = h + F.linear(out, wo, bo)
            x = _rms_norm(h, ln2, self.eps)
            h = h + F.linear(F.silu(F.linear(x, wg)) * F.linear(x, wu), wd)
        cache.length = kv_len
        h = _rms_norm(h, self.final_norm, self.eps)
        n_out = n_out or [1] * b
        rows_idx, cols_idx = _out_index(chunks, n_out)
        logits = self._head(h[rows_idx, cols_idx], out_ids)
        return list(torch.split(logits, n_out)), mask2d

    def _head(self, hs: torch.Tensor, out_ids: list[list[torch.Tensor]] | None) -> torch.Tensor:
        """Logits (float32) of the hidden states ``hs``: all, or those of ``out_ids`` only."""
        flat = None if out_ids is None else [i for row in out_ids for i in row]
        if flat is not None and len(flat) != hs.shape[0]:
            raise ValueError(f"out_ids name {len(flat)} positions, the step has {hs.shape[0]}")
        union = torch.unique(torch.cat(flat)) if flat else None  # sorted
        if union is None or union.numel() > HEAD_SUBSET_MAX:
            return F.linear(hs, self.head_w).float()
        out = torch.full((hs.shape[0], self.head_w.shape[0]), -math.inf)
        if union.numel():
            out[:, union] = F.linear(hs, self.head_w.index_select(0, union)).float()
        return out


def _same_logits(a: Any, b: Any, chunks: list[list[list[int]]]) -> bool:
    """Both runners give bit-identical logits on a few padded, masked, batched forwards."""
    ca, cb = a.new_cache(64), b.new_cache(64)
    attn_a = attn_b = None
    pos = [0]
    for step, rows in enumerate(chunks):
        if step == 1:
            ca.select(torch.tensor([0, 0]))
            cb.select(torch.tensor([0, 0]))
            attn_a = attn_a.repeat(2, 1)
            attn_b = attn_b.repeat(2, 1)
            pos = [pos[0], pos[0]]
        la, attn_a = a.forward(rows, pos, attn_a, ca, [len(r) for r in rows])
        lb, attn_b = b.forward(rows, pos, attn_b, cb, [len(r) for r in rows])
        if not all(torch.equal(x, y) for x, y in zip(la, lb, strict=True)):
            return False
        pos = [p + len(r) for p, r in zip(pos, rows, strict=False)]
        if step == 2:  # forget a "rejected draft" column, as the engine does
            attn_a[1, -1] = 0
            attn_b[1, -1] = 0
    return True


def make_runner(model: Any, tokenizer: Any, lean: bool = True) -> HFRunner | LlamaRunner:
    """The fastest runner that gives the model's own logits bit for bit.

    The lean :class:`LlamaRunner` is used only where the model is a plain Llama decoder
    and it reproduces :class:`HFRunner`'s logits exactly on a short check (prefill,
    batched rows of different lengths, a masked column, one-token steps); otherwise the
    model's own decoder runs.
    """
    hf = HFRunner(model, tokenizer)
    if not lean:
        return hf
    why = LlamaRunner.supports(model)
    if why is None:
        lean_runner = LlamaRunner(model, tokenizer)
        n = max(2, min(200, hf.vocab_size - 1))
        seq = [(7 * i + 3) % n + 1 for i in range(40)]
        check = [
            [seq[:12]],
            [seq[12:15], seq[15:16]],
            [seq[16:17], seq[17:21]],
            [seq[21:22], seq[22:23]],
            [seq[23:24], seq[24:25]],
        ]
        with torch.inference_mode():
            if _same_logits(hf, lean_runner, check):
                return lean_runner
        why = "its logits differ from the model's own forward"
    log.info("LLM: lean Llama runner not used (%s); using the model's own forward", why)
    return hf

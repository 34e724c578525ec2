"""SAATT's answers from a loaded model: chat prompt -> k constrained samples.

Glue between the model (:mod:`.loader`), the forward passes (:mod:`.runner`), the
generic constrained sampler (:mod:`.decoding`) and SAATT's rationale rule
(:mod:`.rationale`). One :class:`~saatt_mj.hypotheses.llm.decoding.Decoder` per loaded
model is kept for the process (keyed weakly by the model object, nothing is stored on
the backend): it holds the runner and the prompt-prefix KV cache.
"""

from __future__ import annotations

import threading
import weakref
from typing import Any

from saatt_mj.hypotheses.llm.decoding import (
    Decoder,
    EngineStats,
    Sample,
    SampleSettings,
    SharedText,
)
from saatt_mj.hypotheses.llm.loader import Backend
from saatt_mj.hypotheses.llm.rationale import RATIONALE
from saatt_mj.hypotheses.llm.runner import make_runner

__all__ = [
    "EngineStats",
    "Sample",
    "SampleSettings",
    "decoder_for",
    "generate_answers",
    "numerics_key",
    "prompt_ids",
]

_DECODERS: weakref.WeakKeyDictionary[Any, Decoder] = weakref.WeakKeyDictionary()
_LOCK = threading.Lock()


def decoder_for(backend: Backend, lean: bool = True) -> Decoder:
    """The process's decoder of ``backend``'s model (built on first use).

    ``lean``: use the lean Llama runner where it reproduces the model's logits exactly
    (:func:`saatt_mj.hypotheses.llm.runner.make_runner`).
    """
    with _LOCK:
        dec = _DECODERS.get(backend.model)
        if dec is None or (not lean and dec.runner.name != "hf"):
            dec = Decoder(
                make_runner(backend.model, backend.tokenizer, lean=lean), backend.tokenizer
            )
            _DECODERS[backend.model] = dec
        return dec


def numerics_key() -> dict[str, Any]:
    """What besides model, prompt, settings and seed changes the output bits (cache key).

    A prefill's matrix products are blocked by thread count (bf16 results differ between
    1 and 2 threads), kernels change between torch versions, and the lean runner's choice
    of attention kernels (``runner.RUNNER_VERSION``) changes the last bits.
    """
    import torch

    from saatt_mj.hypotheses.llm.runner import RUNNER_VERSION

    return {
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "runner": RUNNER_VERSION,
    }


def _chat_ids(
    tokenizer: Any, messages: list[dict[str, str]], add_generation_prompt: bool
) -> tuple[str, list[int]]:
    text = tokenizer.apply_chat_template(
        messages, tokenize=False, add_generation_prompt=add_generation_prompt
    )
    return text, tokenizer.encode(text, add_special_tokens=False)


def prompt_ids(
    tokenizer: Any, prefix_messages: list[dict[str, str]], user_text: str
) -> tuple[list[int], list[int], str]:
    """(cached prefix ids, the rest, full prompt text) of a chat prompt.

    The full chat text is tokenised once and split where the prefix ends (token
    boundaries agree when the prefix ends in a newline; if not, nothing is cached).
    """
    _, prefix = _chat_ids(tokenizer, prefix_messages, add_generation_prompt=False)
    full_text, full = _chat_ids(
        tokenizer, [*prefix_messages, {"role": "user", "content": user_text}], True
    )
    if full[: len(prefix)] != prefix:
        prefix = []
    return prefix, full[len(prefix) :], full_text


def generate_answers(
    backend: Backend,
    prefix_messages: list[dict[str, str]],
    user_text: str,
    schema: dict[str, Any] | None,
    settings: SampleSettings,
    seed: int,
    adaptive_threads: bool = False,
    rationale: SharedText = RATIONALE,
) -> tuple[list[Sample], EngineStats, str]:
    """Sample ``settings.k`` answers; returns (distinct samples, stats, prompt text).

    ``adaptive_threads``: see :meth:`saatt_mj.hypotheses.llm.decoding.Decoder.decode`.
    ``rationale``: the rule of the rationale field (free text by default; a
    :class:`~saatt_mj.hypotheses.llm.grounding.GroundedRationale` limits it to clauses).
    """
    prefix, rest, full_text = prompt_ids(backend.tokenizer, prefix_messages, user_text)
    samples, stats = decoder_for(backend).decode(
        prefix, rest, schema, settings, seed, rationale, adaptive_threads=adaptive_threads
    )
    return samples, stats, full_text

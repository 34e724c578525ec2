"""SAATT's LLM hypothesis source: a small local Hugging Face model on the CPU.

:class:`~.source.LLMSource` (``make_source("llm", ...)``) builds the prompt from the scene
(:mod:`.prompt`), samples k answers under a JSON schema enforced while decoding
(:mod:`.schema`, :mod:`.engine`, :mod:`.decoding`, :mod:`.runner`), parses them into
hypotheses and logs the call; :mod:`.loader` finds and loads the weights (base GGUF, the
trained adapter, or a user's directory), :mod:`.replay` is the record-and-replay cache.

The names below load :mod:`.source` (and torch) on first use only, so code that needs just
the answer schema (the hypothesis checks of every source) does not import torch.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["LLMSource", "model_key", "hypothesis_from_dict"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        return getattr(importlib.import_module("saatt_mj.hypotheses.llm.source"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

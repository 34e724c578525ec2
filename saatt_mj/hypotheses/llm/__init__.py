"""SAATT's LLM hypothesis source: a small local Hugging Face model on the CPU.

:class:`~.source.LLMSource` (``make_source("llm", ...)``) builds the prompt from the scene
(:mod:`.prompt`), samples k answers under a JSON schema enforced while decoding
(:mod:`.schema`, :mod:`.engine`, :mod:`.decoding`, :mod:`.runner`), parses them into
hypotheses and logs the call; :mod:`.loader` finds and loads the weights (base GGUF, the
trained adapter, or a user's directory), :mod:`.replay` is the record-and-replay cache.
"""

from saatt_mj.hypotheses.llm.source import LLMSource, hypothesis_from_dict, model_key

__all__ = ["LLMSource", "model_key", "hypothesis_from_dict"]

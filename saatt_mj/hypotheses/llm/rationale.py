"""SAATT's rule for the free-text rationale of an answer (the decoder's shared text).

After the intents and groups of a row are decided its samples are one hypothesis for
the rollout scorer, so the row writes one rationale for all of them. The rationale may
not be empty (its first token may not start with ``"``), and it is closed after its
first sentence (at least 8 characters ending in ``.``, ``!`` or ``?``) or after
``settings.max_rationale_tokens`` tokens.
"""

from __future__ import annotations

from saatt_mj.hypotheses.llm.decoding import SampleSettings

RATIONALE_KEY = '"rationale":"'
SENTENCE_END = (".", "!", "?")
MIN_SENTENCE_CHARS = 8


class RationaleRule:
    """The :class:`~saatt_mj.hypotheses.llm.decoding.SharedText` of SAATT's answers."""

    opener = RATIONALE_KEY

    def may_start(self, token_text: str) -> bool:
        return not token_text.startswith('"')

    def should_close(self, body: str, n_tokens: int, settings: SampleSettings) -> bool:
        too_long = n_tokens >= settings.max_rationale_tokens
        sentence_done = (
            settings.one_sentence
            and len(body) >= MIN_SENTENCE_CHARS
            and body.rstrip().endswith(SENTENCE_END)
        )
        return too_long or sentence_done


RATIONALE = RationaleRule()

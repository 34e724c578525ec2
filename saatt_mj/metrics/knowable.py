"""What a reader can know of a pedestrian's intent at a call: one rule for the training
labels (:mod:`saatt_mj.training.labels`) and the evaluation's ``*_knowable`` figures
(:mod:`saatt_mj.metrics.reading`), so the reader is scored on evaluation scenes by the
rule it was taught on generated ones.

A ``constant_velocity`` person's intent can always be known. A yielder or rusher shows
its intent while it reacts to the chair (``PedestrianMotion.reacting``) and for
``PAST_S`` after, and for as long as the scene shows its reaction cue
(``cues.REACTIONS``: "gave way" for a yielder, "sped up" for a rusher). Before its
reaction, or after a short one that left no cue, it walks as a steady walker does, and
the reading that can be known is ``constant_velocity``.
"""

from __future__ import annotations

from collections.abc import Sequence

PAST_S = 1.0  # a reaction shows for this long after it ends (s)
REACTION_OF = {"yield": "gave way", "rush": "sped up"}  # behaviour -> its reaction cue


def knowable_intent(
    behaviour: str,
    reacting: Sequence[bool],
    step: int,
    dt_s: float,
    reaction: str = "",
    cue_memory_s: float | None = None,
) -> str:
    """The intent a reader can know of one pedestrian at control ``step``.

    ``behaviour``: its true intent; ``reacting``: per control step from 0, whether it
    reacted to the chair then; ``reaction``: its reaction cue in the scene (or "");
    ``cue_memory_s`` (s, label rules v6): the cue counts only if the pedestrian reacted
    within that past (None: wherever the scene shows it)."""
    if behaviour == "constant_velocity":
        return "constant_velocity"
    lo = max(0, step - int(round(PAST_S / dt_s)))
    if any(reacting[lo : step + 1]):
        return behaviour
    if reaction and reaction == REACTION_OF.get(behaviour):
        if cue_memory_s is None:
            return behaviour
        if any(reacting[max(0, step - int(round(cue_memory_s / dt_s))) : step + 1]):
            return behaviour
    return "constant_velocity"

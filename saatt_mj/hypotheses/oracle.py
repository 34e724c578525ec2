"""The oracle hypothesis source: the layout's true intents and groups (SAATT's upper bound).

It reads what no real reader can: each pedestrian's scripted behaviour
(``PedestrianScript.behaviour``, the true intent) and the layout's true social groups
(``Layout.groups``). SAATT hands it the layout through :meth:`OracleSource.reset` at the
start of every episode; :meth:`generate` then answers one hypothesis for the visible
pedestrians: their true intents, and every true group with at least two visible
members. Its rationale is ``"oracle"``. Running SAATT with it shows how well the rest of
the pipeline (rollout scorer, rule planner, pure pursuit) does when reading people is
perfect, i.e. how much of the gap to the paper's outcomes is the reader's.

No randomness: the same layout and scene give the same hypothesis, and the episode's
random stream is not touched.
"""

from __future__ import annotations

import numpy as np

from saatt_mj.errors import ConfigError
from saatt_mj.hypotheses.base import GenerationResult, Scene
from saatt_mj.types import INTENTS, Hypothesis, Layout

ORACLE_RATIONALE = "oracle"


class OracleSource:
    """Hypotheses from the ground truth of the layout (true intents and groups)."""

    name = "oracle"
    model_id = "oracle"

    def __init__(self) -> None:
        self._intents: dict[int, str] | None = None
        self._groups: tuple[tuple[int, ...], ...] = ()
        self._layout_name = ""

    def reset(self, layout: Layout) -> None:
        """Read the truth of a new episode's layout.

        Raises:
            ConfigError: a pedestrian's behaviour is not one of the intents.
        """
        intents = {}
        for p in layout.pedestrians:
            if p.behaviour not in INTENTS:
                raise ConfigError(
                    f"oracle: layout {layout.scenario!r} seed {layout.seed}: pedestrian "
                    f"{p.id} has behaviour {p.behaviour!r}; valid: {list(INTENTS)}"
                )
            intents[int(p.id)] = str(p.behaviour)
        self._intents = intents
        self._groups = tuple(tuple(sorted(int(i) for i in g)) for g in layout.groups)
        self._layout_name = f"{layout.scenario} seed {layout.seed}"

    def truth_for(self, visible_ids: list[int]) -> Hypothesis:
        """The true hypothesis for the visible pedestrians ``visible_ids``.

        Raises:
            ConfigError: ``reset(layout)`` was not called, or a visible pedestrian is not
                in the layout.
        """
        if self._intents is None:
            raise ConfigError("oracle: no layout; SAATT calls reset(layout) before generate()")
        unknown = [i for i in visible_ids if i not in self._intents]
        if unknown:
            raise ConfigError(
                f"oracle: pedestrians {unknown} are not in the layout ({self._layout_name})"
            )
        visible = set(visible_ids)
        groups = []
        for g in self._groups:
            members = [i for i in g if i in visible]
            if len(members) >= 2:
                groups.append(members)
        return Hypothesis.make({i: self._intents[i] for i in visible_ids}, groups, ORACLE_RATIONALE)

    def generate(
        self, scene: Scene, k: int, temperature: float, rng: np.random.Generator
    ) -> GenerationResult:
        """One hypothesis (the truth), standing for all k samples."""
        del temperature, rng
        h = self.truth_for(sorted(p.id for p in scene.obs.pedestrians))
        return GenerationResult(
            hypotheses=[h],
            record={
                "source": self.name,
                "k": k,
                "hypotheses": [{**h.to_dict(), "count": k}],
            },
        )

"""Training samples: episodes of generated layouts, sampled when SAATT's trigger fires.

Each episode steps a :func:`~saatt_mj.training.scenes.sample_layout` layout in the 2D
world (the same :class:`~saatt_mj.scenarios.motion.PedestrianMotion` and observation
builder the evaluation worlds use), with SAATT driving, so the chair moves as SAATT
would: on the layout's true reading (the oracle source) in even seeds, on the heuristic
source's reading in odd ones (``DRIVERS``), which misreads people as a model may, so
the chair also waits in front of yielders and stalls beside groups. Whenever SAATT's
trigger (Eqs. 1-3) calls its source, the scene (observation and history) is kept. After
the episode every kept scene is labelled (:mod:`.labels`: the reactions that follow are
known then) and becomes one sample: the trained prompt's messages and the target answer.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from saatt_mj.hypotheses.base import GenerationResult, Scene
from saatt_mj.hypotheses.cues import scene_cues
from saatt_mj.hypotheses.heuristic import HeuristicSource
from saatt_mj.hypotheses.llm.prompt import TRAINED_SYSTEM, SceneBudget, trained_scene_text
from saatt_mj.hypotheses.oracle import OracleSource
from saatt_mj.nav.saatt import SAATTMethod
from saatt_mj.params import Params
from saatt_mj.training.labels import (
    LabelRules,
    answer_text,
    compose_rationale,
    contradicts_cue,
    group_links,
    intent_label,
    label_rules,
)
from saatt_mj.training.scenes import sample_layout
from saatt_mj.world2d.world import World2D

MAX_EPISODE_S = 30.0


DRIVERS = ("oracle", "heuristic")  # the source SAATT drives on, by seed parity


class _Recording:
    """A hypothesis source that keeps every scene it is asked about (``inner`` answers)."""

    def __init__(self, inner: OracleSource | HeuristicSource) -> None:
        self.inner = inner
        self.scenes: list[Scene] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def generate(
        self, scene: Scene, k: int, temperature: float, rng: np.random.Generator
    ) -> GenerationResult:
        self.scenes.append(scene)
        return self.inner.generate(scene, k, temperature, rng)


@dataclass
class Sample:
    """One training sample: where it came from, the prompt, the target and its labels."""

    seed: int
    step: int
    system: str
    user: str
    answer: str
    listed: list[int]
    intents: dict[int, str]
    groups: list[list[int]]
    n_visible: int
    behaviours: dict[int, str]
    # per listed id, whom its "with" may name (the prompt's pairs); None: any listed id
    partners: dict[int, list[int]] | None = None
    # listed ids whose label contradicts the reaction cue shown (labels.contradicts_cue)
    cue_contradictions: list[int] | None = None

    def to_dict(self) -> dict[str, Any]:
        d = dict(self.__dict__)
        d["intents"] = {str(k): v for k, v in self.intents.items()}
        d["behaviours"] = {str(k): v for k, v in self.behaviours.items()}
        if self.partners is not None:
            d["partners"] = {str(k): v for k, v in self.partners.items()}
        return d

    @staticmethod
    def from_dict(d: dict[str, Any]) -> Sample:
        return Sample(
            **{
                **d,
                "intents": {int(k): v for k, v in d["intents"].items()},
                "behaviours": {int(k): v for k, v in d["behaviours"].items()},
                "partners": (
                    None
                    if d.get("partners") is None
                    else {int(k): list(v) for k, v in d["partners"].items()}
                ),
            }
        )

    def messages(self) -> list[dict[str, str]]:
        return [{"role": "system", "content": self.system}, {"role": "user", "content": self.user}]


@functools.lru_cache(maxsize=4)
def scene_budget(max_tokens: int) -> SceneBudget:
    """The evaluation's scene budget (``LLMSource``'s, from the manifest's
    ``max_scene_tokens``): ``max_tokens`` tokens of SmolLM2's tokenizer (loaded once per
    process)."""
    from saatt_mj.hypotheses.llm.loader import load_tokenizer

    tok = load_tokenizer(None)
    return SceneBudget(max_tokens, lambda text: len(tok.encode(text)))


def label_scene(
    scene: Scene,
    layout: Any,
    reacting: dict[int, list[bool]],
    dt_s: float,
    rules: LabelRules | None = None,
) -> Sample | None:
    """The sample of one kept scene (None when no pedestrian is visible), labelled by
    ``rules`` (default: the committed adapter's, :func:`labels.label_rules`)."""
    rules = rules or label_rules()
    obs = scene.obs
    if not obs.pedestrians:
        return None
    # the committed adapters' scenes: every pair abreast now shown walking together, the
    # nearest singles described (prompt v5's choice); docs/training.md
    cues = scene_cues(scene, apart_s=0.0)
    budget = None if rules.budget_tokens is None else scene_budget(rules.budget_tokens)
    text, cue_values, listed, partners = trained_scene_text(
        scene, cues, budget=budget, reactions_first=False
    )
    behaviours = {int(s.id): s.behaviour for s in layout.pedestrians}
    intents = {
        i: intent_label(
            behaviours[i], reacting[i], obs.step, dt_s, cues.peds[i].reaction, rules.cue_memory_s
        )
        for i in listed
    }
    contradictions = [i for i in listed if contradicts_cue(intents[i], cues.peds[i].reaction)]
    links, groups = group_links(layout, listed, partners)
    rationale = compose_rationale(cues, listed, intents, groups)
    return Sample(
        seed=int(layout.seed),
        step=int(obs.step),
        system=TRAINED_SYSTEM,
        user=text,
        answer=answer_text(listed, cue_values, intents, links, rationale),
        listed=list(listed),
        intents=intents,
        groups=groups,
        n_visible=len(obs.pedestrians),
        behaviours={i: behaviours[i] for i in listed},
        partners={i: list(js) for i, js in partners.items()},
        cue_contradictions=contradictions,
    )


def driving_params() -> Params:
    """The parameters the training episodes are driven with: the defaults without the
    SAATT rules added after adapter v7 was trained (stop 32: ``trigger.on_reaction_cue``
    and ``planner.pass_stopped_yielders``; stop 33: ``rollout.tie_margin``; stop 35:
    ``planner.step_aside_walking_groups``; stop 36: ``planner.step_aside_overtakers``; stop
    38: ``planner.overtake_slower_walkers``), so
    that ``make train`` still generates the scenes the committed adapters were trained on."""
    p = Params()
    return replace(
        p,
        planner=replace(
            p.planner,
            pass_stopped_yielders=False,
            step_aside_walking_groups=False,
            step_aside_overtakers=False,
            overtake_slower_walkers=False,
        ),
        trigger=replace(p.trigger, on_reaction_cue=False),
        rollout=replace(p.rollout, tie_margin=0.0),
    )


def episode_samples(
    seed: int,
    params: Params | None = None,
    keep_contradicting: bool = False,
    labels: str | None = None,
) -> list[Sample]:
    """Run the training episode of ``seed`` and return its labelled samples."""
    return [s for _, s in episode_scenes(seed, params, keep_contradicting, labels)]


def episode_scenes(
    seed: int,
    params: Params | None = None,
    keep_contradicting: bool = False,
    labels: str | None = None,
) -> list[tuple[Scene, Sample]]:
    """Run the training episode of ``seed``: (scene, labelled sample) of every call,
    labelled by the rules ``labels`` (:data:`labels.LABEL_RULES`; default: the committed
    adapter's). Rules that drop them (v7) leave out the samples whose labels contradict a
    reaction cue shown (``Sample.cue_contradictions``) unless ``keep_contradicting``."""
    rules = label_rules(labels)
    drop = rules.drop_contradicting and not keep_contradicting
    params = params or driving_params()
    layout = sample_layout(seed, rules.scenes)
    world = World2D(params.env)
    oracle = OracleSource()
    oracle.reset(layout)
    driver = oracle if DRIVERS[int(seed) % 2] == "oracle" else HeuristicSource(params.planner)
    source = _Recording(driver)
    method = SAATTMethod(params, source)
    method.reset(layout, np.random.default_rng([0x7A11, seed]))
    obs = world.reset(layout)
    reacting: dict[int, list[bool]] = {int(s.id): [False] for s in layout.pedestrians}
    dt = params.env.dt_s
    goal = np.asarray(layout.goal, float)
    for _ in range(int(MAX_EPISODE_S / dt)):
        cmd, _ = method.act(obs)
        obs = world.step(cmd)
        for m in world.pedestrians:
            reacting[int(m.script.id)].append(bool(m.reacting))
        if np.hypot(*(obs.wheelchair.xy - goal)) < params.env.goal_tolerance_m:
            break
    world.close()
    out = []
    for scene in source.scenes:
        s = label_scene(scene, layout, reacting, dt, rules)
        if s is not None and not (drop and s.cue_contradictions):
            out.append((scene, s))
    return out


def _episode_samples_job(args: tuple[int, bool, str | None]) -> list[Sample]:
    return episode_samples(args[0], keep_contradicting=args[1], labels=args[2])


def generate(
    seeds: range | list[int],
    keep_contradicting: bool = False,
    workers: int = 1,
    labels: str | None = None,
) -> Iterator[Sample]:
    """Samples of the episodes of ``seeds``, in seed order (see :func:`episode_scenes`);
    ``workers`` > 1 runs the episodes in that many spawned processes (the same samples,
    in the same order: each episode depends on its seed alone)."""
    label_rules(labels)  # an unknown name fails here, not in a worker
    jobs = [(int(seed), keep_contradicting, labels) for seed in seeds]
    if workers <= 1 or len(jobs) < 2:
        for job in jobs:
            yield from _episode_samples_job(job)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    ctx = multiprocessing.get_context("spawn")  # no forked torch / OpenMP state
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        for samples in pool.map(_episode_samples_job, jobs, chunksize=8):
            yield from samples


def write_jsonl(samples: list[Sample], path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as f:
        for s in samples:
            f.write(json.dumps(s.to_dict()) + "\n")


def read_jsonl(path: Path) -> list[Sample]:
    with open(path) as f:
        return [Sample.from_dict(json.loads(line)) for line in f if line.strip()]

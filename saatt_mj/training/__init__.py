"""Training the LLM hypothesis source in the simulator (issue 12).

* :mod:`.scenes`: procedural training layouts (never read from ``tasks/``);
* :mod:`.labels`: what a reader can know at one LLM call (intents, groups), the target
  answer in the schema of :mod:`saatt_mj.hypotheses.llm.schema`, and its rationale
  composed from the observable cues of :mod:`saatt_mj.hypotheses.cues`;
* :mod:`.dataset`: episodes stepped in the 2D world, sampled when SAATT's trigger fires;
* :mod:`.lora`: LoRA fine-tuning of SmolLM2-135M-Instruct on the CPU (``peft``);
* ``python -m saatt_mj.train`` (``make train``): all of it, writing the adapter.
"""

# v2: reaction cue labels, wider pairs; v2.1: steadier "sped up"; v3: the chair drives on
# the heuristic reading in odd seeds, reactions on a course to meet W, links only in pairs;
# v4: walkers are seen walking from the first observation (not standing at t = 0), links
# only in pairs that show a group's relation (face to face, walking together); v5: a
# reactive walker is labelled with its intent from its reaction's start, not 2 s before;
# the prompt describes the partners of group-looking pairs before other neighbours;
# v5.1: a speed change of a person W touches is no reaction cue (7 of 1222 scene texts
# of 150 training episodes differ from v5, on which adapter v5 was trained); v6: groups
# listed whole even beyond the four nearest, reactions seen in the first two seconds, a
# person W touched read by its gait before the touch (the cues of saatt_mj.hypotheses.cues);
# v6.1: only a person walking before the touch (3 of 1223 scene texts of 150 training
# episodes differ from v6, on which adapter v6 was trained); v6.2: "walking together"
# only for walkers abreast (22 of 1223 scene texts differ from v6.1, every one a pair of
# strangers that loses the relation; no true group does); v6.3: "face to face" also for a
# pair that walked together within the memory (cues.walked_together: a walking group that
# arrived and turned to talk; 7 of 1223 scene texts differ from v6.2), and the chair's
# back-off drives clear of a person it overlaps (nav.progress.free_length: 11 of 150
# training episodes, where the chair stood inside a person, now end sooner; 1168 samples
# instead of 1223); v7: a reactive person's label
# follows its reaction cue wherever the cue is shown, and samples whose label contradicts
# a reaction cue shown (a steady walker that "gave way") are left out (labels.contradicts_cue)
# (the committed adapter is v7 since stop 31, docs/training.md; ``--labels v6`` trains the
# earlier one, kept as saatt_mj/models/smollm2-135m-saatt-lora-v6); v8 (trained at stop 39,
# kept as saatt_mj/models/smollm2-135m-saatt-lora-v8, not the default): v7's label rules on
# scenes that also hold walking groups of 3-5 (abreast; crossing, wandering, or on the chair's
# path head-on or ahead of it) and conversing groups of 5 (``scenes.sample_layout``'s
# ``version``), with their own share of the drawn samples (``train.sample_kind``); v9 (trained
# at stop 40, kept as saatt_mj/models/smollm2-135m-saatt-lora-v9, not the default): walking
# groups of 4-5 drawn more often, the texts trimmed to the adapter's scene budget as the
# evaluation trims them (``labels.LabelRules.budget_tokens``), where v8 left the longer ones
# out
GENERATOR_VERSIONS = {
    "v6": "saatt-train-scenes-v6",
    "v7": "saatt-train-scenes-v7",
    "v8": "saatt-train-scenes-v8",
    "v9": "saatt-train-scenes-v9",
}
DEFAULT_LABELS = "v7"  # the label rules of the committed adapter (its manifest's version)
GENERATOR_VERSION = GENERATOR_VERSIONS[DEFAULT_LABELS]
# Training and held-out seeds: far from the evaluation seeds (tasks/ use 0-29 and up).
TRAIN_SEED_BASE = 1_000_000
HELDOUT_SEED_BASE = 2_000_000

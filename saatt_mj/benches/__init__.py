"""Benchmarks of every part, gathered: ``python -m saatt_mj.bench`` prints one JSON object.

One module per section, each with a ``measure``-style function returning bench fields:
:mod:`~saatt_mj.benches.world2d` (``world2d_episode_rtf``, ``saatt_step_ms``),
:mod:`~saatt_mj.benches.physics` (``mujoco_*``), :mod:`~saatt_mj.benches.llm`
(``llm_*``), :mod:`~saatt_mj.benches.recording` (``recording_*``),
:mod:`~saatt_mj.benches.pedestrian_ik` (``ped_ik_ms``) and
:mod:`~saatt_mj.benches.suite_timing` (``paper_suite_wall_s``). :mod:`~saatt_mj.benches.cli`
puts them together. Benchmarks sit above every other package (they may import any of them;
nothing imports them).
"""

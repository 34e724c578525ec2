"""Evaluation: suites (eval/*.toml) -> parallel resumable runner -> episodes.csv -> stats,
report and figures. Entry point: ``python -m saatt_mj.eval`` (:mod:`saatt_mj.eval.cli`).

Submodules are imported lazily so that worker processes start fast:
:mod:`~saatt_mj.eval.suite` (suite files, resolved configuration),
:mod:`~saatt_mj.eval.runner` (:func:`run_suite`), :mod:`~saatt_mj.eval.store` (run directory),
:mod:`~saatt_mj.eval.stats`, :mod:`~saatt_mj.eval.report`, :mod:`~saatt_mj.eval.figures`,
(benchmarks, ``paper_suite_wall_s`` included, are in :mod:`saatt_mj.benches`).
"""

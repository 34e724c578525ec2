"""Parameter-sensitivity sweeps: ``python -m saatt_mj.sweep SWEEP.toml`` (docs/scale.md).

:mod:`~saatt_mj.sweep.spec` reads a sweep file (a base suite plus a grid, a one-at-a-time
variation or a list of parameter overrides); :mod:`~saatt_mj.sweep.run` runs each point
as a normal run directory through either executor; :mod:`~saatt_mj.sweep.sensitivity`
writes ``sensitivity.md`` and its figures.
"""

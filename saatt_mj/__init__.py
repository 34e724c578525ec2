"""saatt_mj: evaluation suite for socially aware wheelchair navigation (SAATT Nav).

Boxes of the data flow (see DESIGN.md): ``scenarios`` -> ``world2d`` / ``physics`` ->
``nav`` (+ ``hypotheses``) -> ``metrics`` -> ``recording`` -> ``eval`` -> ``fidelity``.
"""

__version__ = "0.1.0"

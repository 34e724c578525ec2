"""Shared style of the paper's figures (:mod:`saatt_mj.eval.figures`,
:mod:`saatt_mj.eval.figures_scene`): pyplot and saving (:mod:`saatt_mj.plotting`), and each
method's colour (from the registry), line style and marker.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from saatt_mj import registry
from saatt_mj.plotting import pyplot, save_figure

LINESTYLES = ("-", "--", ":", "-.")
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


def _plt():
    return pyplot()


def _save(fig: Any, fig_dir: Path, stem: str) -> list[Path]:
    return save_figure(fig, fig_dir, stem)


def _color(m: str) -> str:
    return registry.color(m)


def _style(methods: list[str], m: str) -> dict[str, Any]:
    """Colour, line style and marker of method ``m`` (by its position in ``methods``)."""
    i = methods.index(m) if m in methods else 0
    return {
        "color": _color(m),
        "ls": LINESTYLES[i % len(LINESTYLES)],
        "marker": MARKERS[i % len(MARKERS)],
    }

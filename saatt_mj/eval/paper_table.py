"""Table I of the SAATT Nav paper (tab:result), encoded cell by cell, and agreement with ours.

Each cell is ``(class, ranking)``; ``class`` is gray / green / red as the paper colours
it, ``ranking`` its text ("" where the paper leaves the cell empty).
"""

from __future__ import annotations

from typing import Any

from saatt_mj.eval.stats import METRICS, parse_ranking

PAPER_TABLE_I: dict[str, dict[str, tuple[str, str]]] = {
    "collision_count": {
        "A": ("gray", ""),
        "B": ("green", "SAATT, Ablation/SFM, A*"),
        "C": ("green", "SAATT, A*, SFM/Ablation"),
    },
    "min_ped_distance": {
        "A": ("gray", ""),
        "B": ("green", "SAATT, Ablation/SFM, A*"),
        "C": ("green", "SAATT, SFM, A*/Ablation"),
    },
    "bubble_intrusion_steps": {
        "A": ("gray", ""),
        "B": ("green", "SAATT, Ablation/SFM, A*"),
        "C": ("gray", ""),
    },
    "travel_time": {
        "A": ("green", "Ablation/SAATT/SFM, A*"),
        "B": ("red", "A*, SFM/Ablation, SAATT"),
        "C": ("red", "A*, SFM/Ablation, SAATT"),
    },
    "path_length": {
        "A": ("red", "SFM, SAATT/Ablation, A*"),
        "B": ("red", "A*, SAATT, Ablation/SFM"),
        "C": ("green", "SAATT, SFM/A*/Ablation"),
    },
    "success": {
        "A": ("gray", ""),
        "B": ("gray", ""),
        "C": ("gray", ""),
    },
    "mean_angular_velocity": {
        "A": ("red", "SFM, Ablation/SAATT, A*"),
        "B": ("green", "SAATT, Ablation/A*/SFM"),
        "C": ("green", "SAATT/Ablation, SFM, A*"),
    },
    "mean_jerk": {
        "A": ("red", "A*, SFM/SAATT/Ablation"),
        "B": ("green", "A*/SAATT, Ablation, SFM"),
        "C": ("red", "A*, Ablation/SAATT/SFM"),
    },
}


def comparable_class(cls: str) -> str:
    """Our classes mapped onto the paper's: undefined cells are drawn gray in Table I."""
    return "gray" if cls == "undefined" else cls


def compare(stats: dict[str, Any]) -> dict[str, Any]:
    """Cell-by-cell comparison of our stats with Table I (scenarios A, B, C present only).

    A cell *agrees* when the classes agree (our ``undefined`` counts as gray). The
    ranking *agrees* when, in addition, a coloured cell has the same groups in the same
    order ("Ablation/SAATT" equals "SAATT/Ablation").
    """
    cells = []
    for metric in METRICS:
        for sc, (pcls, prank) in PAPER_TABLE_I.get(metric.key, {}).items():  # paper rows only
            ours = stats.get("cells", {}).get(sc, {}).get(metric.key)
            if ours is None:
                continue
            ocls = ours["class"]
            class_ok = comparable_class(ocls) == pcls
            rank_ok = class_ok and (
                pcls == "gray"
                or (
                    ours.get("ranking") is not None
                    and parse_ranking(ours["ranking"]) == parse_ranking(prank)
                )
            )
            cells.append(
                {
                    "metric": metric.key,
                    "scenario": sc,
                    "ours_class": ocls,
                    "ours_ranking": ours.get("ranking") or "",
                    "paper_class": pcls,
                    "paper_ranking": prank,
                    "class_agrees": class_ok,
                    "ranking_agrees": rank_ok,
                }
            )
    return {
        "cells": cells,
        "n_cells": len(cells),
        "class_agree": sum(c["class_agrees"] for c in cells),
        "ranking_agree": sum(c["ranking_agrees"] for c in cells),
    }

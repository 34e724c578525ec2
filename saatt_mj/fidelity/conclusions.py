"""Do the paper's conclusions survive? Table I on both worlds, cell by cell.

Both runs are analysed with :func:`saatt_mj.eval.stats.analyze` on the *paired*
episodes only (the same scenario, method, seed present and not errored in both), so a
cell differs only because the world differs. Per cell: the ranking and colour on each
world, Kendall's tau between the two worlds' mean within-seed ranks of the methods, and
whether the cell changed (its colour, or its grouped ranking), and how: ``colour`` (the
conclusion about SAATT changes), ``order`` (same colour, the methods' best-to-worst order
differs), ``grouping`` (same order, only which neighbours differ significantly).
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from saatt_mj.eval.stats import METRICS, analyze, parse_ranking
from saatt_mj.fidelity.deviation import Pair


def paired_rows(pairs: list[Pair]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    return [p.world_row for p in pairs], [p.model_row for p in pairs]


def kendall_tau(ranks_a: dict[str, float] | None, ranks_b: dict[str, float] | None) -> float:
    """Kendall's tau-b between two {method: mean rank} maps (NaN if undefined)."""
    if not ranks_a or not ranks_b:
        return math.nan
    methods = [m for m in ranks_a if m in ranks_b]
    if len(methods) < 2:
        return math.nan
    a = np.array([ranks_a[m] for m in methods], float)
    b = np.array([ranks_b[m] for m in methods], float)
    if np.ptp(a) == 0 and np.ptp(b) == 0:
        return 1.0  # all tied on both worlds: the same (empty) ordering
    if np.ptp(a) == 0 or np.ptp(b) == 0:
        return math.nan
    from scipy.stats import kendalltau

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = kendalltau(a, b)
    tau = float(res.statistic if hasattr(res, "statistic") else res[0])
    return tau if math.isfinite(tau) else math.nan


def _same_ranking(a: dict[str, Any], b: dict[str, Any]) -> bool:
    if a["class"] != b["class"]:
        return False
    if a["class"] in ("gray", "undefined"):
        return True
    ra, rb = a.get("ranking"), b.get("ranking")
    if ra is None or rb is None:
        return ra == rb
    return parse_ranking(ra) == parse_ranking(rb)


def compare_tables(pairs: list[Pair], world_name: str, model_name: str) -> dict[str, Any]:
    """Per-cell comparison of Table I between the world under test and the model world."""
    world_rows, model_rows = paired_rows(pairs)
    if not pairs:
        return {
            "world": world_name,
            "model": model_name,
            "cells": [],
            "n_changed": 0,
            "n_class_changed": 0,
            "n_cells": 0,
            "stats_world": None,
            "stats_model": None,
        }
    stats_world = analyze(world_rows)
    methods = stats_world["methods"]
    scenarios = stats_world["scenarios"]
    stats_model = analyze(model_rows, methods=methods, scenarios=scenarios)
    cells = []
    for sc in scenarios:
        for m in METRICS:
            a = stats_world["cells"][sc][m.key]
            b = stats_model["cells"][sc][m.key]
            if a["class"] == "undefined" and b["class"] == "undefined":
                defined = False
            else:
                defined = True
            same = _same_ranking(a, b)
            oa, ob = a.get("order"), b.get("order")
            order_changed = (oa != ob) if (oa and ob) else (a["class"] != b["class"])
            kind = (
                "colour"
                if a["class"] != b["class"]
                else "order"
                if order_changed
                else "grouping"
                if not same
                else ""
            )
            cells.append(
                {
                    "scenario": sc,
                    "metric": m.key,
                    "label": m.label,
                    "defined": defined,
                    "class_world": a["class"],
                    "class_model": b["class"],
                    "ranking_world": a.get("ranking"),
                    "ranking_model": b.get("ranking"),
                    "order_world": a.get("order"),
                    "order_model": b.get("order"),
                    "p_world": (a.get("test") or {}).get("p"),
                    "p_model": (b.get("test") or {}).get("p"),
                    "reason_world": a.get("reason", ""),
                    "reason_model": b.get("reason", ""),
                    "kendall_tau": kendall_tau(a.get("mean_ranks"), b.get("mean_ranks")),
                    "class_changed": a["class"] != b["class"],
                    "changed": not same,
                    "order_changed": bool(order_changed),
                    "change": kind,
                }
            )
    defined = [c for c in cells if c["defined"]]
    taus = np.array([c["kendall_tau"] for c in defined], float)
    return {
        "world": world_name,
        "model": model_name,
        "cells": cells,
        "n_cells": len(defined),
        "n_changed": sum(c["changed"] for c in defined),
        "n_class_changed": sum(c["class_changed"] for c in defined),
        "n_order_changed": sum(c["change"] == "order" for c in defined),
        "n_grouping_changed": sum(c["change"] == "grouping" for c in defined),
        "median_tau": float(np.nanmedian(taus)) if np.any(np.isfinite(taus)) else math.nan,
        "stats_world": stats_world,
        "stats_model": stats_model,
    }

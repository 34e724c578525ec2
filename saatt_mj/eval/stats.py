"""The paper's statistics (Sec. V-A) per scenario and metric -> ``stats.json``.

* Shapiro-Wilk per method (normality; reported, as in the paper).
* Friedman across the paired methods (blocks = seeds; only seeds where every method
  has a value). With two methods the Wilcoxon signed-rank test takes its place.
* If Friedman p < alpha: the Conover post-hoc test for unreplicated blocked data
  (``scikit_posthocs.posthoc_conover_friedman``) with **Holm** step-down adjustment.
* Success (binary): Cochran's Q (statsmodels); if p < alpha, exact McNemar tests
  between pairs, Holm-adjusted.

Ranking rule: methods are ordered by their mean within-seed rank (rank 1 = best in the
metric's direction: ``min_ped_distance`` and ``success`` high-to-low, every other
metric low-to-high; ties broken by median, then by the method order). Walking that
order, a method joins the current group when it is not significantly different
(adjusted p >= alpha) from every method already in it; otherwise it opens the next
group. Groups are written with "/" inside and ", " between: "SAATT, Ablation/SFM, A*".

Cell classes (Table I): ``gray`` no significant difference (omnibus p >= alpha, or the
post-hoc test separated no pair, or no method differs in any seed), ``green`` SAATT is
in the first group, ``red`` otherwise; ``undefined`` where the metric does not exist
in the scenario (no pedestrians: collision count and minimum distance; no group:
bubble intrusion), where the data are constant, or where too few paired seeds exist.
Episodes whose ``failure_reason`` starts with ``error:`` (the code raised) are left out.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from saatt_mj import registry
from saatt_mj.eval.store import ERROR_PREFIX, as_float

ALPHA = 0.05
P_ADJUST = "holm"
POSTHOC = "conover-friedman (scikit_posthocs.posthoc_conover_friedman)"

# Methods and metrics come from the registry (display names, order, direction, unit,
# when defined); these names stay for the modules that read them.
MetricInfo = registry.MetricInfo
METHOD_ORDER: tuple[str, ...] = tuple(registry.names("method", builtin_only=True))
DISPLAY: dict[str, str] = {m: registry.display(m) for m in METHOD_ORDER}
# Table I's rows, in its order.
METRICS: tuple[MetricInfo, ...] = tuple(registry.table_metrics())
METRIC_BY_KEY = {m.key: m for m in METRICS}


def display(method: str) -> str:
    return registry.display(method)


def ranking_text(groups: list[list[str]]) -> str:
    """``[["saatt"], ["ablation", "sfm"], ["astar"]]`` -> ``"SAATT, Ablation/SFM, A*"``."""
    return ", ".join("/".join(display(m) for m in g) for g in groups)


def parse_ranking(text: str) -> list[frozenset[str]]:
    """``"SAATT, Ablation/SFM, A*"`` -> list of sets of display names (for comparison)."""
    return [
        frozenset(p.strip() for p in part.split("/")) for part in text.split(",") if part.strip()
    ]


def _f(x: Any) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def summary(values: np.ndarray) -> dict[str, Any]:
    """n, median, q1, q3, mean, sd (sample), min, max of the finite values."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return {
            "n": 0,
            "median": None,
            "q1": None,
            "q3": None,
            "mean": None,
            "sd": None,
            "min": None,
            "max": None,
        }
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return {
        "n": int(len(v)),
        "median": float(med),
        "q1": float(q1),
        "q3": float(q3),
        "mean": float(v.mean()),
        "sd": float(v.std(ddof=1)) if len(v) > 1 else 0.0,
        "min": float(v.min()),
        "max": float(v.max()),
    }


def _within_block_ranks(data: np.ndarray, higher_is_better: bool) -> np.ndarray:
    from scipy.stats import rankdata

    x = -data if higher_is_better else data
    return np.vstack([rankdata(row) for row in x])


def group_methods(
    order: list[str], pmat: dict[str, dict[str, float]], alpha: float = ALPHA
) -> list[list[str]]:
    """The ranking rule: walk ``order`` (best first); join the current group if not
    significantly different from every member, else open a new group."""
    groups: list[list[str]] = []
    for m in order:
        if groups and all(pmat[m][g] >= alpha for g in groups[-1]):
            groups[-1].append(m)
        else:
            groups.append([m])
    return groups


def _classify(groups: list[list[str]]) -> str:
    if len(groups) <= 1:
        return "gray"
    return "green" if registry.proposed_method() in groups[0] else "red"


def _shapiro(values: np.ndarray) -> dict[str, Any]:
    from scipy.stats import shapiro

    v = values[np.isfinite(values)]
    if len(v) < 3:
        return {"W": None, "p": None, "note": "fewer than 3 values"}
    if np.ptp(v) == 0:
        return {"W": None, "p": None, "note": "constant"}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = shapiro(v)
    return {"W": _f(res.statistic), "p": _f(res.pvalue), "normal": bool(res.pvalue >= ALPHA)}


def analyze_cell(
    data: np.ndarray, methods: list[str], metric: MetricInfo, alpha: float = ALPHA
) -> dict[str, Any]:
    """Statistics of one (scenario, metric) cell from paired ``data`` (seeds x methods).

    Rows with any NaN are dropped (a seed counts only where every method has a value).
    """
    data = np.asarray(data, float).reshape(-1, len(methods))
    complete = np.all(np.isfinite(data), axis=1)
    x = data[complete]
    cell: dict[str, Any] = {
        "metric": metric.key,
        "direction": metric.direction,
        "n_blocks": int(len(x)),
        "n_dropped_blocks": int((~complete).sum()),
        "class": "undefined",
        "reason": "",
        "ranking": None,
        "groups": None,
        "test": None,
        "posthoc": None,
        "shapiro": {m: _shapiro(x[:, j]) for j, m in enumerate(methods)},
        "mean_ranks": None,
    }
    k = len(methods)
    if k < 2:
        cell["reason"] = "fewer than two methods"
        return cell
    if len(x) < 2:
        cell["reason"] = f"too few paired seeds ({len(x)})"
        return cell
    if np.ptp(x) == 0:
        cell["reason"] = f"constant data: every value {x.flat[0]:g}"
        return cell
    ranks = _within_block_ranks(x, metric.higher_is_better)
    mean_ranks = ranks.mean(axis=0)
    medians = np.median(x, axis=0) * (-1 if metric.higher_is_better else 1)
    order = sorted(range(k), key=lambda j: (mean_ranks[j], medians[j], j))
    ordered = [methods[j] for j in order]
    cell["mean_ranks"] = {m: float(mean_ranks[j]) for j, m in enumerate(methods)}
    cell["order"] = ordered
    if np.all(np.ptp(x, axis=1) == 0):
        cell["class"] = "gray"
        cell["reason"] = "no method differs from another in any seed"
        cell["test"] = {"name": "friedman" if k > 2 else "wilcoxon", "statistic": None, "p": 1.0}
        return cell
    if metric.binary:
        test, pmat = _cochran(x, methods)
    else:
        test, pmat = _friedman(x, methods)
    cell["test"] = test
    p = test.get("p")
    if p is None:
        cell["reason"] = "test not computable"
        return cell
    if p >= alpha:
        cell["class"] = "gray"
        cell["reason"] = f"{test['name']} p = {p:.3g} >= {alpha}"
        return cell
    if pmat is None:
        pmat = {a: {b: (1.0 if a == b else 0.0) for b in methods} for a in methods}
    cell["posthoc"] = {
        "p_adjusted": pmat,
        "p_adjust": P_ADJUST,
        "name": test.get("posthoc", POSTHOC),
    }
    groups = group_methods(ordered, pmat, alpha)
    cell["groups"] = groups
    cell["ranking"] = ranking_text(groups)
    cell["class"] = _classify(groups)
    if cell["class"] == "gray":
        cell["reason"] = f"{test['name']} p = {p:.3g} but the post-hoc test separated no pair"
    return cell


def _friedman(x: np.ndarray, methods: list[str]) -> tuple[dict[str, Any], dict | None]:
    from scipy.stats import friedmanchisquare, wilcoxon

    k = len(methods)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if k == 2:
            try:
                res = wilcoxon(x[:, 0], x[:, 1])
                p = _f(res.pvalue)
            except ValueError:
                p = None
            pm = (
                None
                if p is None
                else {
                    methods[0]: {methods[0]: 1.0, methods[1]: p},
                    methods[1]: {methods[0]: p, methods[1]: 1.0},
                }
            )
            return {
                "name": "wilcoxon",
                "statistic": _f(getattr(res, "statistic", None)) if p is not None else None,
                "p": p,
                "posthoc": "the Wilcoxon test itself",
            }, pm
        res = friedmanchisquare(*[x[:, j] for j in range(k)])
        p = _f(res.pvalue)
        test = {"name": "friedman", "statistic": _f(res.statistic), "p": p}
        if p is None or p >= ALPHA:
            return test, None
        import scikit_posthocs as sp

        with np.errstate(divide="ignore", invalid="ignore"):
            df = sp.posthoc_conover_friedman(x, p_adjust=P_ADJUST)
    arr = np.array(df, dtype=float, copy=True)
    # Zero residual rank variance (every seed ranks the methods alike) makes Conover's t
    # 0/0 for pairs with equal mean ranks: those pairs are not different (p = 1).
    mean_ranks = _within_block_ranks(x, False).mean(axis=0)
    for i in range(k):
        for j in range(k):
            if not math.isfinite(arr[i, j]):
                arr[i, j] = 1.0 if abs(mean_ranks[i] - mean_ranks[j]) < 1e-12 else 0.0
    pm = {
        a: {b: float(arr[i, j]) if i != j else 1.0 for j, b in enumerate(methods)}
        for i, a in enumerate(methods)
    }
    return test, pm


def _cochran(x: np.ndarray, methods: list[str]) -> tuple[dict[str, Any], dict | None]:
    from statsmodels.stats.contingency_tables import cochrans_q, mcnemar
    from statsmodels.stats.multitest import multipletests

    xb = (x > 0.5).astype(int)
    k = len(methods)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = cochrans_q(xb)
    p = _f(res.pvalue)
    test = {
        "name": "cochran_q",
        "statistic": _f(res.statistic),
        "p": p,
        "df": int(res.df),
        "posthoc": "exact McNemar, Holm-adjusted",
    }
    if p is None or p >= ALPHA:
        return test, None
    pairs, raw = [], []
    for i in range(k):
        for j in range(i + 1, k):
            a, b = xb[:, i], xb[:, j]
            table = [
                [int(np.sum((a == 1) & (b == 1))), int(np.sum((a == 1) & (b == 0)))],
                [int(np.sum((a == 0) & (b == 1))), int(np.sum((a == 0) & (b == 0)))],
            ]
            raw.append(float(mcnemar(table, exact=True).pvalue))
            pairs.append((i, j))
    adj = multipletests(raw, method=P_ADJUST)[1]
    pm = {a: {b: 1.0 for b in methods} for a in methods}
    for (i, j), pv in zip(pairs, adj, strict=True):
        pm[methods[i]][methods[j]] = pm[methods[j]][methods[i]] = float(pv)
    return test, pm


# ---------------------------------------------------------------------- whole run
def _order_methods(present: list[str]) -> list[str]:
    known = [m for m in registry.method_names() if m in present]
    return known + [m for m in present if m not in known]


def analyze(
    rows: list[dict[str, Any]], methods: list[str] | None = None, scenarios: list[str] | None = None
) -> dict[str, Any]:
    """Every (scenario, metric) cell of a run's rows -> the stats.json object."""
    ok_rows = [r for r in rows if not str(r.get("failure_reason", "")).startswith(ERROR_PREFIX)]
    errored = [r for r in rows if str(r.get("failure_reason", "")).startswith(ERROR_PREFIX)]
    methods = methods or _order_methods(sorted({r["method"] for r in rows}))
    scenarios = scenarios or sorted({r["scenario"] for r in rows})
    out: dict[str, Any] = {
        "alpha": ALPHA,
        "omnibus": "Friedman (blocks = seeds); Cochran's Q for success",
        "posthoc": POSTHOC,
        "p_adjust": P_ADJUST,
        "ranking_rule": (
            "order by mean within-seed rank (best first); a method joins the current "
            "group if not significantly different from every member, else opens a new one"
        ),
        "methods": methods,
        "display": {m: display(m) for m in methods},
        "scenarios": scenarios,
        "n_rows": len(rows),
        "errored_episodes": [
            {
                "scenario": r["scenario"],
                "method": r["method"],
                "seed": r["seed"],
                "failure_reason": r.get("failure_reason", ""),
            }
            for r in errored
        ],
        "cells": {},
        "summary": {},
    }
    for sc in scenarios:
        srows = [r for r in ok_rows if r["scenario"] == sc]
        seeds = sorted({int(r["seed"]) for r in srows})
        index = {(r["method"], int(r["seed"])): r for r in srows}
        holds = {c: test(srows) for c, (test, _) in registry.CONDITIONS.items()}
        out["cells"][sc] = {}
        out["summary"][sc] = {}
        for metric in registry.table_metrics():
            data = np.full((len(seeds), len(methods)), math.nan)
            for i, s in enumerate(seeds):
                for j, m in enumerate(methods):
                    r = index.get((m, s))
                    if r is not None:
                        data[i, j] = as_float(r.get(metric.key))
            out["summary"][sc][metric.key] = {m: summary(data[:, j]) for j, m in enumerate(methods)}
            if not holds[metric.defined_when]:
                cell = _undefined(metric, registry.CONDITIONS[metric.defined_when][1])
            else:
                cell = analyze_cell(data, methods, metric)
            cell["scenario"] = sc
            out["cells"][sc][metric.key] = cell
    return out


def _undefined(metric: MetricInfo, reason: str) -> dict[str, Any]:
    return {
        "metric": metric.key,
        "direction": metric.direction,
        "class": "undefined",
        "reason": reason,
        "ranking": None,
        "groups": None,
        "test": None,
        "posthoc": None,
        "shapiro": {},
        "mean_ranks": None,
        "n_blocks": 0,
        "n_dropped_blocks": 0,
    }

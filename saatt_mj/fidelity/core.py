"""The fidelity study: run (or reuse) the suite on each world, pair, measure, compare.

The first backend is the *world under test* (by default ``mujoco``); every other backend
is a *model* of it (``2d``, the paper's kinematic world; ``2d-calibrated``, the 2D world
with the fitted drive response). Differences are world minus model.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from saatt_mj import registry
from saatt_mj.errors import ConfigError
from saatt_mj.eval.store import (
    ERROR_PREFIX,
    INTEGRITY_COLUMNS,
    REQUIRED_COLUMNS,
    STANDARD_TAIL,
    as_float,
)
from saatt_mj.fidelity.calibration import fit_response
from saatt_mj.fidelity.conclusions import compare_tables
from saatt_mj.fidelity.deviation import Pair, deviations, load_trajectory, pair_rows
from saatt_mj.fidelity.runs import BackendRun, check_existing, ensure_run, make_config
from saatt_mj.fidelity.tracking import episode_tracking, pooled_xcorr

# Columns the 2D world's rows have too; anything else in a run's episodes.csv is reported
# as a world-specific column (e.g. MuJoCo tracking or saturation figures).
_KNOWN_COLUMNS = (
    set(REQUIRED_COLUMNS)
    | set(STANDARD_TAIL)
    | set(INTEGRITY_COLUMNS)
    | {
        "wall_contact_steps",
        "llm_fallbacks",
        "source_calls",
        "detour_steps",
        "intent_accuracy",
        "group_precision",
        "group_recall",
        "needless_detours",
    }
)


@dataclass
class Comparison:
    """The world under test against one model world."""

    world: str
    model: str
    pairs: list[Pair]
    rows: list[dict[str, Any]]
    table: dict[str, Any]


@dataclass
class FidelityResult:
    out: Path
    world: BackendRun
    models: dict[str, BackendRun]
    comparisons: list[Comparison]
    tracking: dict[str, list[dict[str, Any]]]  # backend -> per-episode tracking rows
    xcorr: dict[str, dict[str, dict[str, list[float]]]]  # backend -> method -> v/omega -> by lag
    extra_columns: dict[str, list[str]]
    calibration: dict[str, Any] | None
    notes: list[str] = field(default_factory=list)
    dt_s: float = 0.1
    v_max_mps: float = 1.5
    omega_max_radps: float = 1.0


def _ok(row: dict[str, Any]) -> bool:
    return not str(row.get("failure_reason", "")).startswith(ERROR_PREFIX)


def _trajectories(run: BackendRun) -> list[tuple[dict[str, Any], dict[str, np.ndarray]]]:
    out = []
    for r in run.rows:
        if not _ok(r):
            continue
        tr = load_trajectory(run.path, r["scenario"], r["method"], int(r["seed"]))
        if tr is not None and len(tr["x"]) > 1:
            out.append((r, tr))
    return out


CONTACT_COLUMNS = ("contact_steps", "wall_contact_steps")


def calibration_set(
    run: BackendRun,
) -> tuple[list[tuple[dict[str, Any], dict[str, np.ndarray]]], int]:
    """Episodes to fit the drive response on: those without contact with a pedestrian or a
    wall (a pinned chair's commanded speed runs away from its measured one, which is not the
    drive's response). Falls back to every episode when fewer than 5 are contact-free."""
    allt = _trajectories(run)

    def touched(r: dict[str, Any]) -> bool:
        return any(as_float(r.get(c)) > 0 for c in CONTACT_COLUMNS)

    free = [(r, t) for r, t in allt if not touched(r)]
    if len(free) < 5:
        return allt, 0
    return free, len(allt) - len(free)


def _tracking_rows(run: BackendRun, env: Any) -> list[dict[str, Any]]:
    rows = []
    for r, tr in _trajectories(run):
        t = episode_tracking(tr, env.dt_s, env.v_max_mps, env.omega_max_radps)
        rows.append({"scenario": r["scenario"], "method": r["method"], "seed": int(r["seed"]), **t})
    return rows


def _xcorr(run: BackendRun, env: Any) -> dict[str, dict[str, list[float]]]:
    by_method: dict[str, list[dict[str, np.ndarray]]] = {}
    for r, tr in _trajectories(run):
        by_method.setdefault(r["method"], []).append(tr)
    out = {}
    for m, trs in by_method.items():
        out[m] = {
            w: [
                float(x) for x in pooled_xcorr(trs, env.dt_s, env.v_max_mps, env.omega_max_radps, w)
            ]
            for w in ("v", "omega")
        }
    return out


def _extra_columns(run: BackendRun) -> list[str]:
    cols: list[str] = []
    for r in run.rows[:1]:
        for k in r:
            if k not in _KNOWN_COLUMNS and k not in cols:
                if any(math.isfinite(as_float(x.get(k))) for x in run.rows):
                    cols.append(k)
    return cols


def run_fidelity(
    out: Path,
    *,
    suite: str = "paper",
    backends: tuple[str, ...] = ("mujoco", "2d"),
    calibrate: bool = False,
    workers: int | None = 1,
    scenarios: Any = None,
    methods: Any = None,
    seeds: Any = None,
    hypotheses: str | None = None,
    llm: str | None = None,
    llm_dtype: str | None = None,
    params_file: str | None = None,
    reuse: dict[str, Path] | None = None,
    progress: bool = False,
    log: Any = None,
    keep_stale: bool = False,
) -> FidelityResult:
    """Everything the report needs; runs what is missing (see the module docstring)."""
    log = log or (lambda msg: print(msg, file=sys.stderr))
    out = Path(out)
    backends = tuple(backends)
    if len(backends) < 2 and not (calibrate and backends and backends[0] != "2d-calibrated"):
        raise ConfigError(f"--backends needs a world and at least one model, got {list(backends)}")
    if calibrate and backends[0] == "2d-calibrated":
        raise ConfigError(
            "--calibrate fits 2d-calibrated to the first backend; it cannot be 2d-calibrated itself"
        )
    models = list(dict.fromkeys(backends[1:]))  # a model may be the world itself (self-check)
    if calibrate and "2d-calibrated" not in models:
        models.append("2d-calibrated")
    reuse = dict(reuse or {})
    unknown = sorted(set(reuse) - {backends[0], *models})
    if unknown:
        raise ConfigError(f"--reuse names backend(s) {unknown} not in --backends {list(backends)}")
    opts = dict(
        scenarios=scenarios,
        methods=methods,
        seeds=seeds,
        hypotheses=hypotheses,
        llm=llm,
        llm_dtype=llm_dtype,
        params_file=params_file,
    )
    cfgs = {b: make_config(suite, b, **opts) for b in (backends[0], *models)}
    env = cfgs[backends[0]].params.env

    def get(b: str) -> BackendRun:
        if b in reuse:
            log(f"reusing {b} run in {reuse[b]}")
            return check_existing(reuse[b], cfgs[b])
        return ensure_run(
            cfgs[b], out / b, workers=workers, progress=progress, log=log, keep_stale=keep_stale
        )

    out.mkdir(parents=True, exist_ok=True)
    world = get(backends[0])
    runs: dict[str, BackendRun] = {}
    for b in models:
        if b == world.backend:
            runs[b] = world
        elif b != "2d-calibrated":
            runs[b] = get(b)
    calibration = None
    if calibrate:
        from saatt_mj import worlds

        chosen, n_excluded = calibration_set(world)
        trajs = [tr for _, tr in chosen]
        if not trajs:
            raise ConfigError(
                f"--calibrate: the {world.backend} run in {world.path} has no usable trajectories"
            )
        resp, fit = fit_response(
            trajs,
            env.dt_s,
            env.v_max_mps,
            env.omega_max_radps,
            source=f"saatt_mj.fidelity fit to the {world.backend} run {world.path} "
            f"({len(trajs)} contact-free episodes, config "
            f"{world.run_json.get('config_hash') if world.run_json else '?'})",
        )
        fit["n_excluded_contact"] = n_excluded
        per_method = {}
        by_m: dict[str, list[dict[str, np.ndarray]]] = {}
        for r, tr in chosen:
            by_m.setdefault(r["method"], []).append(tr)
        for m, trs in by_m.items():
            rm, fm = fit_response(trs, env.dt_s, env.v_max_mps, env.omega_max_radps)
            per_method[m] = {
                "tau_v_s": rm.tau_v_s,
                "tau_omega_s": rm.tau_omega_s,
                "delay_steps": rm.delay_steps,
                "n_steps": fm["n_steps"],
            }
        path = worlds.calibration_path()
        resp.save(path)
        log(
            f"calibration: tau_v = {resp.tau_v_s:.3f} s, tau_omega = {resp.tau_omega_s:.3f} s, "
            f"delay = {resp.delay_steps} steps -> {path}"
        )
        calibration = {"response": resp, "fit": fit, "per_method": per_method, "path": str(path)}
    if "2d-calibrated" in models:
        runs["2d-calibrated"] = get("2d-calibrated")
        if calibration is None:
            from saatt_mj import worlds
            from saatt_mj.world2d.response import FirstOrderResponse

            calibration = {
                "response": FirstOrderResponse.load(worlds.calibration_path()),
                "fit": None,
                "per_method": {},
                "path": str(worlds.calibration_path()),
            }
    comparisons = []
    for b in models:
        run = runs[b]
        pairs = pair_rows(world.rows, run.rows)
        rows = deviations(world.path, run.path, pairs)
        keys = {(r["scenario"], r["method"], r["seed"]) for r in rows}
        pairs = [p for p in pairs if (p.scenario, p.method, p.seed) in keys]
        log(f"{world.backend} vs {b}: {len(rows)} paired episodes")
        comparisons.append(
            Comparison(world.backend, b, pairs, rows, compare_tables(pairs, world.backend, b))
        )
    all_runs = {world.backend: world, **runs}
    tracking = {b: _tracking_rows(r, env) for b, r in all_runs.items()}
    xcorr = {b: _xcorr(r, env) for b, r in all_runs.items()}
    extra = {b: _extra_columns(r) for b, r in all_runs.items()}
    # tracking of the world under test joins each deviation row (the suspected cause)
    idx = {(t["scenario"], t["method"], t["seed"]): t for t in tracking[world.backend]}
    for comp in comparisons:
        for r in comp.rows:
            t = idx.get((r["scenario"], r["method"], r["seed"]), {})
            for k, v in t.items():
                if k.startswith(("track_", "share_", "cruise_", "turn_")):
                    r[f"world_{k}"] = v
    notes = []
    hyp = cfgs[backends[0]].hypotheses
    if cfgs[backends[0]].uses_hypotheses and not registry.source(hyp).uses_llm:
        notes.append(
            f"SAATT ran with the {hyp!r} hypothesis source on every world "
            "(the paper suite's LLM would add decoder noise to both sides; pass --hypotheses llm)"
        )
    return FidelityResult(
        out=out,
        world=world,
        models=runs,
        comparisons=comparisons,
        tracking=tracking,
        xcorr=xcorr,
        extra_columns=extra,
        calibration=calibration,
        notes=notes,
        dt_s=env.dt_s,
        v_max_mps=env.v_max_mps,
        omega_max_radps=env.omega_max_radps,
    )

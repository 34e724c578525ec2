"""``DIR/fidelity.csv`` (one row per paired episode and model), ``DIR/fidelity.json``
(the summaries and every Table I cell on both worlds) and ``DIR/fidelity.md``."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from saatt_mj.eval.stats import METRICS, display
from saatt_mj.eval.store import as_float, atomic_write_text, format_value, write_json
from saatt_mj.fidelity.figures import write_figures

MARK = {"green": "🟩", "red": "🟥", "gray": "⬜", "undefined": "▫️"}
DEV_KEYS = ("pos_err_mean_m", "pos_err_max_m", "frechet_m", "travel_time_diff_s")


def _num(v: Any, digits: int = 3) -> str:
    f = as_float(v)
    if not math.isfinite(f):
        return "–"
    return f"{f:.{digits}f}"


def _tau(v: Any) -> str:
    """A fitted time constant; the fit's clamp (gain 1e-6, tau ~ 1e5 s) means no response."""
    f = as_float(v)
    if math.isfinite(f) and f > 1e3:
        return "∞ (no fit)"
    return _num(f)


def _median(vals: list[Any]) -> float:
    v = np.array([as_float(x) for x in vals], float)
    v = v[np.isfinite(v)]
    return float(np.median(v)) if len(v) else math.nan


def csv_rows(res: Any) -> list[dict[str, Any]]:
    out = []
    for comp in res.comparisons:
        for r in comp.rows:
            out.append({"world": comp.world, "model": comp.model, **r})
    return out


def write_csv(rows: list[dict[str, Any]], path: Path) -> None:
    cols: list[str] = []
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([r[c] if isinstance(r.get(c), str) else format_value(r.get(c)) for c in cols])
    atomic_write_text(path, buf.getvalue())


def median_summary(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (scenario, method): median deviations, flip counts, n."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["scenario"], r["method"]), []).append(r)
    out = []
    for (sc, m), rs in groups.items():
        item = {"scenario": sc, "method": m, "n": len(rs)}
        for k in DEV_KEYS:
            item[k] = _median([r[k] for r in rs])
        item["success_lost"] = sum(r["success_flip"] == "lost" for r in rs)
        item["success_gained"] = sum(r["success_flip"] == "gained" for r in rs)
        item["cfree_lost"] = sum(r["collision_free_flip"] == "lost" for r in rs)
        item["cfree_gained"] = sum(r["collision_free_flip"] == "gained" for r in rs)
        for mt in METRICS:
            item[f"d_{mt.key}"] = _median([r[f"d_{mt.key}"] for r in rs])
        out.append(item)
    return out


def tracking_summary(rows: list[dict[str, Any]]) -> dict[str, dict[str, float]]:
    keys = [k for k in (rows[0] if rows else {}) if k not in ("scenario", "method", "seed")]
    out: dict[str, dict[str, float]] = {}
    for m in dict.fromkeys(r["method"] for r in rows):
        rs = [r for r in rows if r["method"] == m]
        out[m] = {k: _median([r[k] for r in rs]) for k in keys}
        out[m]["n"] = len(rs)
    return out


def _lag_peak(xc: list[float]) -> str:
    v = np.asarray(xc, float)
    if not np.any(np.isfinite(v)):
        return "–"
    k = int(np.nanargmax(v))
    return f"{k} ({v[k]:.2f})"


def calibration_gain(res: Any) -> dict[str, Any] | None:
    comps = {c.model: c for c in res.comparisons}
    if "2d" not in comps or "2d-calibrated" not in comps:
        return None
    out: dict[str, Any] = {"per_scenario": {}}
    scen = list(dict.fromkeys(r["scenario"] for r in comps["2d"].rows))
    for sc in [*scen, "all"]:
        item = {}
        for key in ("pos_err_mean_m", "frechet_m", "travel_time_diff_s"):
            f = (lambda r: True) if sc == "all" else (lambda r, sc=sc: r["scenario"] == sc)  # noqa: E731
            absval = key == "travel_time_diff_s"
            before = _median(
                [abs(as_float(r[key])) if absval else r[key] for r in comps["2d"].rows if f(r)]
            )
            after = _median(
                [
                    abs(as_float(r[key])) if absval else r[key]
                    for r in comps["2d-calibrated"].rows
                    if f(r)
                ]
            )
            closed = 1.0 - after / before if before > 1e-12 else math.nan
            item[key] = {"before": before, "after": after, "closed": closed}
        out["per_scenario"][sc] = item
    ta, tb = comps["2d"].table, comps["2d-calibrated"].table
    out["cells_changed_before"] = ta["n_changed"]
    out["cells_changed_after"] = tb["n_changed"]
    out["colour_changed_before"] = ta["n_class_changed"]
    out["colour_changed_after"] = tb["n_class_changed"]
    out["n_cells"] = ta["n_cells"]
    return out


def _trail(res: Any, resp: Any) -> float:
    g = resp.gain(resp.tau_v_s, res.dt_s)
    return res.v_max_mps * res.dt_s * (1.0 - g) / g + res.v_max_mps * res.dt_s * resp.delay_steps


def _cell(cls: str, ranking: str | None) -> str:
    if cls == "undefined":
        return f"{MARK[cls]} undefined"
    if cls == "gray":
        return f"{MARK[cls]} n.s."
    return f"{MARK[cls]} {ranking}"


def build_markdown(res: Any, summaries: dict[str, Any], figs: list[Path]) -> str:
    w = res.world.backend
    L: list[str] = [
        f"# Physics fidelity: {w} against {', '.join(c.model for c in res.comparisons)}",
        "",
    ]
    cfg = res.world.cfg
    L += [
        f"- suite **{cfg.suite}**, scenarios {', '.join(cfg.scenario_names)}, methods "
        f"{', '.join(display(m) for m in cfg.methods)}, seeds {len(cfg.seeds)} ({cfg.seeds[0]}–{cfg.seeds[-1]}), "
        f"SAATT hypotheses: {cfg.hypotheses if cfg.uses_hypotheses else '–'}",
        f"- world under test: **{w}** (`{res.world.path}`, {'reused' if res.world.reused else 'run now'}, "
        f"config `{cfg.config_hash()}`)",
    ]
    for b, run in res.models.items():
        L.append(
            f"- model: **{b}** (`{run.path}`, {'reused' if run.reused else 'run now'}, config `{run.cfg.config_hash()}`)"
        )
    L += [
        f"- differences are **{w} minus model**; a success or collision-free flip is *lost* where the "
        f"model has it and {w} does not",
        "",
    ]
    for n in res.notes:
        L.append(f"> note: {n}")
    if res.notes:
        L.append("")

    L += ["## Summary", ""]
    for comp in res.comparisons:
        rows = comp.rows
        t = comp.table
        L.append(
            f"- **{w} vs {comp.model}**: {len(rows)} paired episodes; median position error "
            f"{_num(_median([r['pos_err_mean_m'] for r in rows]))} m (max {_num(_median([r['pos_err_max_m'] for r in rows]))} m), "
            f"median Fréchet {_num(_median([r['frechet_m'] for r in rows]))} m, median travel-time difference "
            f"{_num(_median([r['travel_time_diff_s'] for r in rows]), 2)} s; success flips "
            f"{sum(r['success_flip'] != '' for r in rows)}, collision-free flips {sum(r['collision_free_flip'] != '' for r in rows)}; "
            f"Table I cells changed: **{t['n_changed']} of {t['n_cells']}** ({t['n_class_changed']} colour, "
            f"{t.get('n_order_changed', 0)} method order only, {t.get('n_grouping_changed', 0)} significance grouping only), "
            f"median Kendall tau {_num(t.get('median_tau'), 2)}"
        )
    cg = summaries.get("calibration")
    if cg:
        a = cg["per_scenario"]["all"]["pos_err_mean_m"]
        L.append(
            f"- **calibration** closes {_num(100 * a['closed'], 0)} % of the median position error "
            f"({_num(a['before'])} m -> {_num(a['after'])} m); Table I cells changed "
            f"{cg['cells_changed_before']} -> {cg['cells_changed_after']} of {cg['n_cells']}, colour changes "
            f"{cg['colour_changed_before']} -> {cg['colour_changed_after']}"
        )
    L.append("")

    for comp in res.comparisons:
        L += [
            f"## Deviation per scenario and method: {w} vs {comp.model}",
            "",
            "Medians over the paired seeds. Position error is time-aligned (the shorter run padded with "
            "its last pose); Fréchet is the discrete Fréchet distance of the paths resampled every 5 cm "
            "(timing-free).",
            "",
            "| Scenario | Method | n | pos. err mean (m) | pos. err max (m) | Fréchet (m) | Δ travel time (s) | "
            "success lost/gained | collision-free lost/gained |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for s in summaries["deviation"][comp.model]:
            L.append(
                f"| {s['scenario']} | {display(s['method'])} | {s['n']} | {_num(s['pos_err_mean_m'])} | "
                f"{_num(s['pos_err_max_m'])} | {_num(s['frechet_m'])} | {_num(s['travel_time_diff_s'], 2)} | "
                f"{s['success_lost']}/{s['success_gained']} | {s['cfree_lost']}/{s['cfree_gained']} |"
            )
        L += [
            "",
            f"Median difference of each Table I metric ({w} minus {comp.model}):",
            "",
            "| Scenario | Method | " + " | ".join(m.label for m in METRICS) + " |",
            "|---|---|" + "---|" * len(METRICS),
        ]
        for s in summaries["deviation"][comp.model]:
            L.append(
                f"| {s['scenario']} | {display(s['method'])} | "
                + " | ".join(_num(s[f"d_{m.key}"]) for m in METRICS)
                + " |"
            )
        L.append("")

    for comp in res.comparisons:
        flips = [r for r in comp.rows if r["success_flip"] or r["collision_free_flip"]]
        if not flips:
            continue
        wrows = {(r["scenario"], r["method"], int(r["seed"])): r for r in res.world.rows}
        mrun = res.models[comp.model]
        mrows = {(r["scenario"], r["method"], int(r["seed"])): r for r in mrun.rows}
        L += [
            f"### Episodes whose outcome flips: {w} vs {comp.model}",
            "",
            f"| Scenario | Method | Seed | success | collision-free | travel time {w} / {comp.model} (s) | "
            f"collisions {w} / {comp.model} | wall-contact steps {w} / {comp.model} | contact steps {w} | failure {w} |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in flips[:40]:
            k = (r["scenario"], r["method"], int(r["seed"]))
            a, b = wrows.get(k, {}), mrows.get(k, {})
            L.append(
                f"| {r['scenario']} | {display(r['method'])} | {r['seed']} | {r['success_flip'] or '='} | "
                f"{r['collision_free_flip'] or '='} | {_num(a.get('travel_time'), 1)} / {_num(b.get('travel_time'), 1)} | "
                f"{_num(a.get('collision_count'), 0)} / {_num(b.get('collision_count'), 0)} | "
                f"{_num(a.get('wall_contact_steps'), 0)} / {_num(b.get('wall_contact_steps'), 0)} | "
                f"{_num(a.get('contact_steps'), 0)} | {a.get('failure_reason') or '–'} |"
            )
        if len(flips) > 40:
            L.append(f"| ... | {len(flips) - 40} more in fidelity.csv | | | | | | | | |")
        L.append("")

    L += [
        "## What causes it: command tracking",
        "",
        "Commanded speed = the integral of the commanded acceleration clipped to [0, v_max] (as the "
        "kinematic model and the MuJoCo adapter do); commanded yaw rate = the clipped omega command. "
        "rmse compares the achieved state one step after each command with its target (0 on the ideal "
        "2D world). Latency = the lag of the peak cross-correlation of commanded and achieved increments "
        "(steps of 0.1 s). Cruise ratio = achieved / commanded speed where the command is above half "
        "v_max (slip, speed limits); turn ratio likewise for |omega| commands above 20 % of omega_max; "
        "'v short' = share of steps more than 0.1 m/s below the commanded speed; 'accel short' = share of "
        "steps whose achieved acceleration is under half the commanded one (acceleration or torque limit).",
        "",
    ]
    for b, tsum in summaries["tracking"].items():
        L += [
            f"### {b}",
            "",
            "| Method | n | v rmse (m/s) | v bias (m/s) | ω rmse (rad/s) | v latency | ω latency | "
            "pooled v peak lag (corr.) | pooled ω peak lag (corr.) | cruise ratio | turn ratio | v short | ω off | accel short |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for m, t in tsum.items():
            xc = res.xcorr.get(b, {}).get(m, {})
            L.append(
                f"| {display(m)} | {t['n']} | {_num(t['track_rmse_v_mps'])} | {_num(t['track_bias_v_mps'])} | "
                f"{_num(t['track_rmse_omega_radps'])} | {_num(t['track_latency_v_steps'], 1)} | "
                f"{_num(t['track_latency_omega_steps'], 1)} | {_lag_peak(xc.get('v', []))} | "
                f"{_lag_peak(xc.get('omega', []))} | {_num(t['cruise_speed_ratio'], 2)} | "
                f"{_num(t['turn_rate_ratio'], 2)} | {_num(t['share_v_short'], 2)} | "
                f"{_num(t['share_omega_off'], 2)} | {_num(t['share_accel_short'], 2)} |"
            )
        L.append("")
    for b, cols in res.extra_columns.items():
        if not cols:
            continue
        run = res.world if b == res.world.backend else res.models[b]
        L += [
            f"World-specific columns of the {b} run's episodes.csv (median per method):",
            "",
            "| Method | " + " | ".join(cols) + " |",
            "|---|" + "---|" * len(cols),
        ]
        for m in dict.fromkeys(r["method"] for r in run.rows):
            rs = [r for r in run.rows if r["method"] == m]
            L.append(
                f"| {display(m)} | "
                + " | ".join(_num(_median([r.get(c) for r in rs])) for c in cols)
                + " |"
            )
        L.append("")
    if not any(res.extra_columns.values()):
        L += [
            f"The {w} run's episodes.csv has no world-specific columns (e.g. saturation shares, caster "
            "swivel, wheel slip); the shares above are inferred from the trajectories.",
            "",
        ]

    for comp in res.comparisons:
        t = comp.table
        L += [
            f"## Do the conclusions survive? Table I on {w} and on {comp.model}",
            "",
            f"Each world's cells from `saatt_mj.eval.stats.analyze` on the {len(comp.pairs)} paired episodes. "
            "τ = Kendall's tau between the two worlds' mean within-seed method ranks. "
            f"**{t['n_changed']} of {t['n_cells']} defined cells change** (colour or grouped ranking): "
            f"{t['n_class_changed']} change colour (the conclusion about SAATT), {t.get('n_order_changed', 0)} keep "
            f"the colour but order the methods differently, {t.get('n_grouping_changed', 0)} keep the order and "
            "differ only in which neighbours are significantly apart.",
            "",
            f"| Scenario | Metric | {w} | {comp.model} | τ | change |",
            "|---|---|---|---|---|---|",
        ]
        for c in t["cells"]:
            if not c["defined"]:
                continue
            L.append(
                f"| {c['scenario']} | {c['label']} | {_cell(c['class_world'], c['ranking_world'])} | "
                f"{_cell(c['class_model'], c['ranking_model'])} | {_num(c['kendall_tau'], 2)} | "
                f"{('**' + c['change'] + '**') if c['change'] == 'colour' else c['change']} |"
            )
        changed = [c for c in t["cells"] if c["defined"] and c["changed"]]
        L += ["", "Cells that change:" if changed else "No cell changes.", ""]
        for c in changed:
            L.append(
                f"- ({c['change']}) {c['scenario']} / {c['label']}: {_cell(c['class_world'], c['ranking_world'])} "
                f"on {w} vs {_cell(c['class_model'], c['ranking_model'])} on {comp.model}"
            )
        L.append("")

    if res.calibration is not None:
        resp = res.calibration["response"]
        fit = res.calibration.get("fit")
        L += [
            "## Calibrated 2D model",
            "",
            f"`{res.calibration['path']}`: tau_v = {resp.tau_v_s:.3f} s, tau_omega = {resp.tau_omega_s:.3f} s, "
            f"dead time {resp.delay_steps} step(s) ({resp.source}).",
        ]
        if fit:
            L += [
                "",
                f"Fitted on {fit['n_episodes']} {w} episodes ({fit['n_steps']} steps; "
                f"{fit.get('n_excluded_contact', 0)} episodes with pedestrian or wall contact left out, since a "
                "pinned chair's commanded speed runs away from its measured one) with "
                "`saatt_mj.world2d.response.fit_time_constant` per candidate dead time; relative residual "
                "(rmse / sd of the measured increments) summed over v and omega:",
                "",
                "| dead time (steps) | tau_v (s) | tau_omega (s) | rmse v | rmse ω | score |",
                "|---|---|---|---|---|---|",
            ]
            for tr in fit["trials"]:
                L.append(
                    f"| {tr['delay_steps']} | {_tau(tr['tau_v_s'])} | {_tau(tr['tau_omega_s'])} | "
                    f"{_num(tr['rmse_v'], 4)} | {_num(tr['rmse_omega'], 4)} | {_num(tr['score'])} |"
                )
        pm = res.calibration.get("per_method") or {}
        if pm:
            L += [
                "",
                "The same fit per method (does the response depend on how a method drives?):",
                "",
                "| Method | tau_v (s) | tau_omega (s) | dead time | steps |",
                "|---|---|---|---|---|",
            ]
            for m, f in pm.items():
                L.append(
                    f"| {display(m)} | {_tau(f['tau_v_s'])} | {_tau(f['tau_omega_s'])} | {f['delay_steps']} | {f['n_steps']} |"
                )
        L += [
            "",
            "The response model has no limits beyond the 2D world's v_max and omega_max; the cruise "
            "and turn ratios above show whether the physics chair reaches them.",
            "",
            f"Two offsets bound what a drive-response fit can close. The fitted lag makes the chair trail "
            f"the ideal 2D chair, once both cruise at v_max, by v_max dt (1 - g) / g = "
            f"{_trail(res, resp):.3f} m (g = 1 - exp(-dt / tau_v), the per-step gain; this the calibration "
            f"models). The 2D world's semi-implicit Euler step (x += v[k+1] dt) leads a continuously "
            f"integrated chair by v_max dt / 2 = {res.v_max_mps * res.dt_s / 2:.3f} m once it has "
            "accelerated to v_max (this it does not).",
            "",
        ]
        if cg:
            L += [
                "How much of the deviation the calibration removes (medians; travel time as |Δ|):",
                "",
                "| Scenario | pos. err before (m) | after (m) | closed | Fréchet before | after | closed | "
                "abs. Δ travel time before (s) | after | closed |",
                "|---|---|---|---|---|---|---|---|---|---|",
            ]
            for sc, item in cg["per_scenario"].items():
                cells = []
                for k in ("pos_err_mean_m", "frechet_m", "travel_time_diff_s"):
                    v = item[k]
                    cells += [
                        _num(v["before"]),
                        _num(v["after"]),
                        f"{_num(100 * v['closed'], 0)} %",
                    ]
                L.append(f"| {sc} | " + " | ".join(cells) + " |")
            L.append("")

    L += ["## Figures", ""]
    for p in figs:
        L += [f"![{p.stem}](figures/{p.name})", ""]
    return "\n".join(L) + "\n"


def write_report(res: Any) -> list[Path]:
    out = Path(res.out)
    rows = csv_rows(res)
    write_csv(rows, out / "fidelity.csv")
    figs = write_figures(res, out / "figures")
    summaries: dict[str, Any] = {
        "deviation": {c.model: median_summary(c.rows) for c in res.comparisons},
        "tracking": {b: tracking_summary(rs) for b, rs in res.tracking.items()},
        "calibration": calibration_gain(res),
    }
    md = build_markdown(res, summaries, figs)
    atomic_write_text(out / "fidelity.md", md)
    tables = {}
    for c in res.comparisons:
        tables[c.model] = {k: v for k, v in c.table.items() if not k.startswith("stats_")}
    calib = None
    if res.calibration is not None:
        r = res.calibration["response"]
        calib = {
            "tau_v_s": r.tau_v_s,
            "tau_omega_s": r.tau_omega_s,
            "delay_steps": r.delay_steps,
            "source": r.source,
            "path": res.calibration["path"],
            "fit": res.calibration.get("fit"),
            "per_method": res.calibration.get("per_method"),
        }
    write_json(
        out / "fidelity.json",
        {
            "world": res.world.backend,
            "models": list(res.models),
            "n_pairs": {c.model: len(c.rows) for c in res.comparisons},
            "summaries": summaries,
            "tables": tables,
            "calibration": calib,
            "xcorr": res.xcorr,
            "extra_columns": res.extra_columns,
            "notes": res.notes,
        },
    )
    return [out / "fidelity.csv", out / "fidelity.md", out / "fidelity.json", *figs]

"""saatt_mj.fidelity: deviations, Table I comparison, calibration fit, report (2D worlds only)."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

import saatt_mj.worlds as worlds
from saatt_mj.errors import ConfigError
from saatt_mj.fidelity.calibration import fit_response, fit_series, simulate_response
from saatt_mj.fidelity.conclusions import compare_tables, kendall_tau
from saatt_mj.fidelity.deviation import (
    aligned_position_error,
    deviations,
    discrete_frechet,
    pair_rows,
    path_shape_distance,
    resample_by_arclength,
)
from saatt_mj.fidelity.runs import ensure_run, make_config
from saatt_mj.fidelity.tracking import episode_tracking
from saatt_mj.world2d.response import FirstOrderResponse

SCEN = "A,C"
SEEDS = "0-2"
SLOW = FirstOrderResponse(tau_v_s=0.8, tau_omega_s=0.3, delay_steps=2, source="test: slower chair")
QUIET = lambda msg: None  # noqa: E731


# ----------------------------------------------------------------------------- units
def test_frechet_known_values():
    line = np.column_stack([np.linspace(0, 5, 51), np.zeros(51)])
    assert discrete_frechet(line, line) == 0.0
    shifted = line + [0.0, 0.3]
    assert discrete_frechet(line, shifted) == pytest.approx(0.3)
    # the same path sampled at a different rate (a slower chair) has ~zero shape distance
    slow = np.column_stack([np.linspace(0, 5, 173), np.zeros(173)])
    assert path_shape_distance(line, slow) < 1e-9
    # a detour of 1 m in the middle
    bump = line.copy()
    bump[20:31, 1] = 1.0
    assert discrete_frechet(line, bump) == pytest.approx(1.0)
    # brute-force recursion on small random sequences
    rng = np.random.default_rng(0)
    for _ in range(5):
        p, q = rng.normal(size=(7, 2)), rng.normal(size=(5, 2))
        d = np.linalg.norm(p[:, None] - q[None], axis=2)
        c = np.zeros_like(d)
        for i in range(len(p)):
            for j in range(len(q)):
                prev = [
                    c[i - 1, j] if i else np.inf,
                    c[i, j - 1] if j else np.inf,
                    c[i - 1, j - 1] if i and j else np.inf,
                ]
                c[i, j] = d[i, j] if i == j == 0 else max(d[i, j], min(prev))
        assert discrete_frechet(p, q) == pytest.approx(c[-1, -1])


def test_aligned_error_pads_with_last_pose():
    a = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    b = np.array([[0.0, 0.0], [1.0, 0.0]])
    assert aligned_position_error(a, b).tolist() == [0.0, 0.0, 1.0]
    assert len(resample_by_arclength(np.zeros((10, 2)))) == 1


def test_kendall_tau():
    assert kendall_tau({"a": 1, "b": 2, "c": 3}, {"a": 1, "b": 2, "c": 3}) == pytest.approx(1.0)
    assert kendall_tau({"a": 1, "b": 2, "c": 3}, {"a": 3, "b": 2, "c": 1}) == pytest.approx(-1.0)
    assert math.isnan(kendall_tau(None, {"a": 1}))


def test_fit_recovers_known_response_from_synthetic_data():
    rng = np.random.default_rng(3)
    dt = 0.1
    # piecewise-constant commanded speed and yaw rate with measurement noise
    u_v = np.repeat(rng.uniform(0.0, 1.5, 40), 15)
    u_w = np.repeat(rng.uniform(-1.0, 1.0, 40), 15)
    x_v = simulate_response(u_v, 0.6, 3, dt) + rng.normal(0, 0.002, len(u_v))
    x_w = simulate_response(u_w, 0.25, 3, dt) + rng.normal(0, 0.002, len(u_w))
    fit = fit_series(u_v, x_v, u_w, x_w, dt)
    assert fit["delay_steps"] == 3
    assert fit["tau_v_s"] == pytest.approx(0.6, rel=0.05)
    assert fit["tau_omega_s"] == pytest.approx(0.25, rel=0.05)


# ------------------------------------------------------------------ runs on 2D worlds
@pytest.fixture(scope="module")
def slow_world(tmp_path_factory):
    """The ideal 2D run, a second ideal 2D run, and a run of a slower chair (2D + lag)."""
    root = tmp_path_factory.mktemp("fid")
    mp = pytest.MonkeyPatch()
    cal = root / "slow.toml"
    SLOW.save(cal)
    mp.setattr(worlds, "calibration_path", lambda: cal)
    kw = dict(scenarios=SCEN, seeds=SEEDS, hypotheses="heuristic")
    ideal = ensure_run(make_config("paper", "2d", **kw), root / "ideal", workers=0, log=QUIET)
    again = ensure_run(make_config("paper", "2d", **kw), root / "again", workers=0, log=QUIET)
    slow = ensure_run(
        make_config("paper", "2d-calibrated", **kw), root / "slow", workers=0, log=QUIET
    )
    yield {"root": root, "ideal": ideal, "again": again, "slow": slow, "cal": cal}
    mp.undo()


def test_2d_against_itself_is_zero_and_rankings_identical(slow_world):
    a, b = slow_world["ideal"], slow_world["again"]
    pairs = pair_rows(a.rows, b.rows)
    assert len(pairs) == 2 * 4 * 3
    rows = deviations(a.path, b.path, pairs)
    assert len(rows) == len(pairs)
    for r in rows:
        for k in ("pos_err_mean_m", "pos_err_max_m", "frechet_m", "travel_time_diff_s"):
            assert r[k] == 0.0, (k, r)
        assert all(r[k] == 0.0 or math.isnan(r[k]) for k in r if k.startswith("d_"))
        assert r["success_flip"] == "" and r["collision_free_flip"] == ""
    table = compare_tables(pairs, "2d", "2d")
    assert table["n_cells"] > 0 and table["n_changed"] == 0
    for c in table["cells"]:
        assert c["class_world"] == c["class_model"] and c["ranking_world"] == c["ranking_model"]
        assert math.isnan(c["kendall_tau"]) or c["kendall_tau"] == pytest.approx(1.0)


def test_slower_chair_deviates_with_expected_sign_and_size(slow_world):
    slow, ideal = slow_world["slow"], slow_world["ideal"]
    rows = deviations(slow.path, ideal.path, pair_rows(slow.rows, ideal.rows))
    assert len(rows) == 24
    assert all(r["pos_err_mean_m"] > 0.1 for r in rows)
    a = [r for r in rows if r["scenario"] == "A"]  # open corridor: the same straight path, later
    for r in a:
        # about tau_v + dead time (1.0 s) less the share of the ramp the lag overlaps
        assert 0.3 <= r["travel_time_diff_s"] <= 1.5, r
        assert r["d_travel_time"] == pytest.approx(r["travel_time_diff_s"])
        assert r["frechet_m"] < 0.3
        assert 0.4 < r["pos_err_max_m"] < 2.0
    assert np.median([r["travel_time_diff_s"] for r in rows]) > 0
    # the slow chair's tracking shows the lag; the ideal one tracks exactly
    from saatt_mj.fidelity.core import _trajectories

    env = slow.cfg.params.env
    t_slow = [
        episode_tracking(tr, env.dt_s, env.v_max_mps, env.omega_max_radps)
        for _, tr in _trajectories(slow)
    ]
    t_ideal = [
        episode_tracking(tr, env.dt_s, env.v_max_mps, env.omega_max_radps)
        for _, tr in _trajectories(ideal)
    ]
    assert all(t["track_rmse_v_mps"] < 1e-9 for t in t_ideal)
    assert np.median([t["track_rmse_v_mps"] for t in t_slow]) > 0.1
    lat = [
        t["track_latency_omega_steps"]
        for t in t_slow
        if math.isfinite(t["track_latency_omega_steps"])
    ]
    assert lat and np.median(lat) == 2


def test_calibration_recovers_the_slow_chair(slow_world):
    from saatt_mj.fidelity.core import _trajectories

    slow = slow_world["slow"]
    env = slow.cfg.params.env
    resp, fit = fit_response(
        [tr for _, tr in _trajectories(slow)], env.dt_s, env.v_max_mps, env.omega_max_radps
    )
    assert resp.delay_steps == SLOW.delay_steps
    assert resp.tau_v_s == pytest.approx(SLOW.tau_v_s, abs=1e-3)
    assert resp.tau_omega_s == pytest.approx(SLOW.tau_omega_s, abs=1e-3)
    path = slow_world["root"] / "fitted.toml"
    resp.save(path)
    assert FirstOrderResponse.load(path).tau_v_s == resp.tau_v_s


def test_cli_pipeline_writes_report_and_figures(slow_world, monkeypatch):
    import saatt_mj.fidelity.runs as runs
    from saatt_mj.fidelity import run_fidelity, write_report
    from saatt_mj.fidelity.runs import CALIB_COPY

    monkeypatch.setattr(worlds, "calibration_path", lambda: slow_world["cal"])
    # other sessions may edit sources while this runs; the reuse logic is tested on a fixed stamp
    monkeypatch.setattr(runs, "code_fingerprint", lambda: "fixed")
    out = slow_world["root"] / "study"
    kw = dict(scenarios=SCEN, seeds=SEEDS, hypotheses="heuristic", workers=0, log=QUIET)
    res = run_fidelity(out, backends=("2d-calibrated", "2d"), **kw)
    assert (out / "2d-calibrated" / CALIB_COPY).is_file()
    paths = write_report(res)
    names = {p.name for p in paths}
    assert {"fidelity.md", "fidelity.csv", "fidelity.json"} <= names
    for fig in (
        "traj_A.png",
        "traj_C.png",
        "deviation_box.png",
        "tracking_2d-calibrated.png",
        "tracking_summary.png",
    ):
        assert (out / "figures" / fig).stat().st_size > 1000, fig
    with open(out / "fidelity.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 24 and {r["model"] for r in rows} == {"2d"}
    md = (out / "fidelity.md").read_text()
    assert "Do the conclusions survive" in md and "cells change" in md
    # a second call reuses both runs; another configuration in the same folder is refused
    again = run_fidelity(out, backends=("2d-calibrated", "2d"), **kw)
    assert again.world.reused and again.models["2d"].reused
    with pytest.raises(ConfigError, match="another configuration"):
        run_fidelity(out, backends=("2d-calibrated", "2d"), **{**kw, "seeds": "0-1"})
    # changed code makes a run stale: it is redone
    monkeypatch.setattr(runs, "code_fingerprint", lambda: "changed")
    kept = run_fidelity(out, backends=("2d-calibrated", "2d"), keep_stale=True, **kw)
    assert kept.world.reused
    redone = run_fidelity(out, backends=("2d-calibrated", "2d"), **kw)
    assert not redone.world.reused and len(redone.comparisons[0].rows) == 24


def test_bad_backends_are_refused(tmp_path):
    from saatt_mj.fidelity import run_fidelity

    with pytest.raises(ConfigError):
        run_fidelity(tmp_path, backends=("2d",), log=QUIET)
    with pytest.raises(ConfigError, match="unknown backend"):
        run_fidelity(tmp_path, backends=("2d", "3d"), log=QUIET)


def test_self_check_via_cli(tmp_path):
    from saatt_mj.fidelity.cli import main

    out = tmp_path / "self"
    rc = main(
        [
            "--backends",
            "2d,2d",
            "--scenarios",
            "A",
            "--methods",
            "astar,sfm",
            "--seeds",
            "0-2",
            "--workers",
            "0",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    with open(out / "fidelity.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 6 and all(float(r["pos_err_max_m"]) == 0.0 for r in rows)
    assert main(["--backends", "2d,2d", "--out", str(out), "--reuse", "nonsense"]) == 2
    assert Path(out / "fidelity.md").is_file()

"""Rerun recordings read back: entities, one pose per step, rationale order, errors."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from saatt_mj import scenarios
from saatt_mj.episode import EpisodeResult, run_episode
from saatt_mj.errors import RecordingError
from saatt_mj.params import Params
from saatt_mj.recording import (
    APP_ID,
    LAYOUT_FILE,
    EpisodeRecorder,
    read_recording,
    recording_path,
    validate_recording,
)
from saatt_mj.view.launcher import rerun_executable
from saatt_mj.world2d import World2D

PARAMS = Params()


def _method(name: str):
    from saatt_mj.nav import make_method

    if name == "saatt":
        from saatt_mj.hypotheses import make_source

        return make_method(name, PARAMS, make_source("heuristic"))
    return make_method(name, PARAMS)


def _record(
    run_dir: Path, scenario: str, method: str, seed: int = 0, world=None, **kw
) -> tuple[EpisodeResult, Path]:
    layout = scenarios.load(scenario).sample(seed)
    world = world or World2D(PARAMS.env)
    path = recording_path(run_dir, scenario, method, seed)
    rec = EpisodeRecorder(path, world.name, PARAMS, **kw)
    result = run_episode(world, _method(method), layout, PARAMS, rec)
    assert rec.written == path
    return result, path


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("run")


@pytest.fixture(scope="module")
def saatt_b(run_dir):
    return _record(run_dir, "B", "saatt")


def _verify(path: Path) -> None:
    proc = subprocess.run(
        [*rerun_executable(), "rrd", "verify", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr


# ----------------------------------------------------------------------------- 2D world
def test_recording_has_expected_entities(saatt_b):
    result, path = saatt_b
    c = read_recording(path)
    assert c.application_id == APP_ID
    expected = {
        "/world",
        "/world/room",
        "/world/goal",
        "/world/true_bubble/g0",  # scenario B has a true conversing group
        "/world/wheelchair",
        "/world/wheelchair/body",
        "/world/trail",
        "/world/waypoint",
        "/world/plan/detour",
        "/world/plan/bubbles",
        "/decisions/rationale",
        "/decisions/chosen",
        "/decisions/hypotheses",
        "/decisions/hypothesis_table",
        "/series/v",
        "/series/v_ref",
        "/series/omega",
        "/series/jerk",
        "/series/clearance",
    }
    expected |= {f"/world/pedestrians/p{p.id}" for p in result.layout.pedestrians}
    missing = expected - set(c.entities)
    assert not missing, f"missing entities: {sorted(missing)}"


def test_one_pose_per_step_for_every_body(saatt_b):
    result, path = saatt_b
    c = read_recording(path)
    T = len(result.trajectory.t)
    bodies = ["/world/wheelchair"] + [
        f"/world/pedestrians/p{p.id}" for p in result.layout.pedestrians
    ]
    for body in bodies:
        e = c.entity(body)
        assert e.steps["Transform3D:translation"] == list(range(T)), body
        assert e.steps["Transform3D:quaternion"] == list(range(T)), body
    wc = np.array(
        [row[0] for row in c.entity("/world/wheelchair").columns["Transform3D:translation"]]
    )
    np.testing.assert_allclose(wc[:, 0], result.trajectory.x, atol=1e-5)
    np.testing.assert_allclose(wc[:, 1], result.trajectory.y, atol=1e-5)
    for j, p in enumerate(result.layout.pedestrians):
        xyz = np.array(
            [
                row[0]
                for row in c.entity(f"/world/pedestrians/p{p.id}").columns[
                    "Transform3D:translation"
                ]
            ]
        )
        np.testing.assert_allclose(xyz[:, :2], result.trajectory.ped_xy[:, j], atol=1e-5)
    assert c.entity("/world/trail").rows("LineStrips3D:strips") == T


def test_rationale_texts_in_decision_order(saatt_b):
    result, path = saatt_b
    c = read_recording(path)
    expected = [d.rationale for d in result.decisions if d.rationale]
    assert expected, "the SAATT episode produced no rationale"
    assert c.texts("decisions/rationale") == expected
    # the chosen hypothesis at every step, and all k hypotheses at every LLM call
    assert len(c.texts("decisions/chosen")) == len(result.decisions)
    calls = [d for d in result.decisions if d.llm_called and d.scored]
    assert calls
    hyps = c.texts("decisions/hypotheses")
    assert len(hyps) == sum(len(d.scored) for d in calls)
    first = calls[0]
    for j, sh in enumerate(first.scored):
        assert hyps[j].startswith(f"H{j}")
        assert sh.hypothesis.rationale in hyps[j]
        assert f"S_total={sh.s_total:.2f}" in hyps[j]
    assert c.entity("/decisions/hypothesis_table").rows("TextDocument:text") == len(calls)


def test_series_rows(saatt_b):
    result, path = saatt_b
    c = read_recording(path)
    T = len(result.trajectory.t)
    v = [row[0] for row in c.entity("/series/v").columns["Scalars:scalars"]]
    np.testing.assert_allclose(v, result.trajectory.v)
    assert c.entity("/series/omega").rows("Scalars:scalars") == T
    assert c.entity("/series/jerk").rows("Scalars:scalars") == T - 2
    assert c.entity("/series/v_ref").rows("Scalars:scalars") == len(result.decisions)
    assert "/series/contact_force" not in c.entities  # the 2D world measures no force


def test_plans_of_astar_and_sfm(run_dir):
    for method, entity, component in (
        ("astar", "/world/plan/path", "LineStrips3D:strips"),
        ("sfm", "/world/plan/force", "Arrows3D:vectors"),
    ):
        result, path = _record(run_dir, "C", method)
        c = read_recording(path)
        assert c.entity(entity).rows(component) == len(result.decisions), method
        assert c.texts("decisions/rationale") == [
            d.rationale for d in result.decisions if d.rationale
        ]


def test_rrd_verify_accepts_recording_and_layout(saatt_b, run_dir):
    _, path = saatt_b
    _verify(path)
    layout = run_dir / "recordings" / LAYOUT_FILE
    assert layout.is_file()
    _verify(layout)
    from rerun.chunk import RrdReader

    bps = RrdReader(str(layout)).blueprints()
    assert bps and bps[0].application_id == APP_ID


def test_embedded_layout(tmp_path):
    _, path = _record(tmp_path, "A", "astar", embed_layout=True)
    assert read_recording(path).blueprint_count == 1
    _, plain = _record(tmp_path, "A", "sfm")
    assert read_recording(plain).blueprint_count == 0


def test_dedicated_streams_do_not_touch_the_global_one(tmp_path):
    before = rr.get_global_data_recording()
    r1, p1 = _record(tmp_path, "A", "astar", seed=1)
    r2, p2 = _record(tmp_path, "C", "astar", seed=2)
    assert rr.get_global_data_recording() is before
    c1, c2 = read_recording(p1), read_recording(p2)
    assert c1.recording_id != c2.recording_id
    assert c1.entity("/world/wheelchair").rows("Transform3D:translation") == len(r1.trajectory.t)
    assert c2.entity("/world/wheelchair").rows("Transform3D:translation") == len(r2.trajectory.t)
    assert not list(tmp_path.rglob("*.tmp"))


# ------------------------------------------------------------------------------- errors
def test_missing_and_corrupt_recordings_raise_clear_errors(saatt_b, tmp_path):
    _, good = saatt_b
    with pytest.raises(RecordingError, match="does not exist"):
        validate_recording(tmp_path / "nope.rrd")
    with pytest.raises(RecordingError, match="not a file"):
        validate_recording(tmp_path)
    empty = tmp_path / "empty.rrd"
    empty.write_bytes(b"")
    with pytest.raises(RecordingError, match="empty"):
        validate_recording(empty)
    junk = tmp_path / "junk.rrd"
    junk.write_text("this is not a recording\n")
    with pytest.raises(RecordingError, match="corrupt"):
        read_recording(junk)
    truncated = tmp_path / "truncated.rrd"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(RecordingError, match="truncated|corrupt"):
        read_recording(truncated)
    assert validate_recording(good) == good


def test_write_without_reset_is_an_error(tmp_path):
    with pytest.raises(RecordingError, match="on_reset"):
        EpisodeRecorder(tmp_path / "x.rrd", "2d").write()


# ------------------------------------------------------------------------------ MuJoCo
def test_mujoco_recording_opens_with_mjcf_bodies(tmp_path):
    physics = pytest.importorskip("saatt_mj.physics")
    world = physics.MujocoWorld(PARAMS)
    try:
        result, path = _record(tmp_path, "B", "saatt", world=world)
    finally:
        world.close()
    _verify(path)
    c = read_recording(path)
    T = len(result.trajectory.t)
    ents = set(c.entities)
    # shapes from the MJCF geoms, posed per step
    assert any(e.startswith("/world/wheelchair/mjcf/") for e in ents)
    assert "/world/room/mjcf" in ents  # the MJCF walls
    moving = [
        e
        for e in ents
        if e.startswith("/world/wheelchair/mjcf/") and c.entities[e].rows("Transform3D:translation")
    ]
    assert moving, "the wheelchair's wheels/seat should have per-step poses"
    for body in ["/world/wheelchair"] + [
        f"/world/pedestrians/p{p.id}" for p in result.layout.pedestrians
    ]:
        assert c.entity(body).steps["Transform3D:translation"] == list(range(T)), body
        assert any(e.startswith(f"{body}/mjcf") and c.entities[e].static for e in ents), body
    assert c.entity("/series/contact_force").rows("Scalars:scalars") == T
    assert c.texts("decisions/rationale") == [d.rationale for d in result.decisions if d.rationale]
    wc = np.array(
        [row[0] for row in c.entity("/world/wheelchair").columns["Transform3D:translation"]]
    )
    np.testing.assert_allclose(
        wc[:, :2], np.c_[result.trajectory.x, result.trajectory.y], atol=0.05
    )


# ------------------------------------------------------------------ stub method, interleaving
class _StubSaatt:
    """A tiny SAATT-like method: calls its 'LLM' every 5 steps, two scored hypotheses."""

    name = "stub"

    def reset(self, layout, rng) -> None:
        self.k = 0

    def act(self, obs):
        from saatt_mj.types import (
            BubbleTrace,
            Command,
            Decision,
            Hypothesis,
            HypothesisPlanTrace,
            ScoredHypothesis,
        )

        called = self.k % 5 == 0
        self.k += 1
        ids = [p.id for p in obs.pedestrians]
        hyps = [
            ScoredHypothesis(
                Hypothesis.make({i: "yield" for i in ids}, [], f"all yield at {obs.step}"),
                0.9,
                0.5,
                0,
                False,
                10.0,
            ),
            ScoredHypothesis(
                Hypothesis.make({i: "rush" for i in ids}, [ids], f"all rush at {obs.step}"),
                0.4,
                0.5,
                1,
                True,
                -90.0,
            ),
        ]
        cmd = Command(0.5, 0.0)
        return cmd, Decision(
            step=obs.step,
            method=self.name,
            command=cmd,
            waypoint=(obs.goal[0], obs.goal[1]),
            v_ref=1.0,
            rationale=f"step {obs.step}: go",
            scored=hyps if called else [],
            chosen=0,
            llm_called=called,
            llm_record={"latency_s": 0.25 + 0.01 * obs.step} if called else None,
            plan=HypothesisPlanTrace(
                detour=None if obs.step % 2 else (1.0, 2.0),
                bubbles=(BubbleTrace((5.0, 5.0), 1.2, tuple(ids)),),
                chosen=hyps[0].hypothesis,
                scores=tuple(h.s_total for h in hyps),
                intent="yield",
                lateral=False,
            ),
        )


def test_llm_latency_hypotheses_and_plan_from_a_stub(tmp_path):
    import dataclasses

    params = dataclasses.replace(PARAMS, env=dataclasses.replace(PARAMS.env, max_steps=23))
    layout = scenarios.load("C").sample(0)
    rec = EpisodeRecorder(tmp_path / "stub.rrd", "2d", params)
    result = run_episode(World2D(params.env), _StubSaatt(), layout, params, rec)
    c = read_recording(rec.written)
    calls = [d for d in result.decisions if d.llm_called]
    assert len(calls) == 5
    lat = c.entity("/series/llm_latency")
    assert lat.steps["Scalars:scalars"] == [d.step for d in calls]
    np.testing.assert_allclose(
        [v[0] for v in lat.columns["Scalars:scalars"]], [d.llm_record["latency_s"] for d in calls]
    )
    assert len(c.texts("decisions/hypotheses")) == 2 * len(calls)
    assert c.texts("decisions/chosen")[0].startswith("chosen #0 S_total=10.00")
    det = c.entity("/world/plan/detour")
    assert [len(v) for v in det.columns["Points3D:positions"]] == [
        0 if d.step % 2 else 1 for d in result.decisions
    ]
    assert c.texts("decisions/rationale") == [d.rationale for d in result.decisions]


def test_interleaved_recorders_stay_separate(tmp_path):
    """Two episodes stepped alternately in one process write two independent files."""
    lays = [scenarios.load("A").sample(0), scenarios.load("C").sample(1)]
    worlds = [World2D(PARAMS.env), World2D(PARAMS.env)]
    recs = [EpisodeRecorder(tmp_path / f"ep{i}.rrd", "2d", PARAMS) for i in range(2)]
    methods = [_StubSaatt(), _StubSaatt()]
    obs = []
    for lay, w, r, m in zip(lays, worlds, recs, methods, strict=True):
        m.reset(lay, None)
        o = w.reset(lay)
        r.on_reset(lay, o, w)
        obs.append(o)
    steps = (7, 12)
    for k in range(max(steps)):
        for i in range(2):
            if k < steps[i]:
                _, d = methods[i].act(obs[i])
                obs[i] = worlds[i].step(d.command)
                recs[i].on_step(obs[i], d, worlds[i])
    for r in recs:
        r.on_end(None)
    for i, r in enumerate(recs):
        c = read_recording(r.written)
        assert c.entity("/world/wheelchair").steps["Transform3D:translation"] == list(
            range(steps[i] + 1)
        )
        assert c.texts("decisions/rationale") == [f"step {k}: go" for k in range(steps[i])]


def test_episode_without_steps(tmp_path):
    import dataclasses

    params = dataclasses.replace(PARAMS, env=dataclasses.replace(PARAMS.env, max_steps=0))
    layout = scenarios.load("B").sample(0)
    rec = EpisodeRecorder(tmp_path / "empty.rrd", "2d", params)
    result = run_episode(World2D(params.env), _StubSaatt(), layout, params, rec)
    assert not result.decisions
    c = read_recording(rec.written)
    assert c.entity("/world/wheelchair").steps["Transform3D:translation"] == [0]
    assert c.texts("decisions/rationale") == []


def test_clearance_series_matches_observations(saatt_b):
    result, path = saatt_b
    c = read_recording(path)
    traj = result.trajectory
    d = np.linalg.norm(traj.ped_xy - np.c_[traj.x, traj.y][:, None, :], axis=2)
    radii = np.array([p.radius_m for p in result.layout.pedestrians])
    expected = (d - PARAMS.env.r_wc_m - radii[None, :]).min(axis=1)
    got = [v[0] for v in c.entity("/series/clearance").columns["Scalars:scalars"]]
    np.testing.assert_allclose(got, expected, atol=1e-9)

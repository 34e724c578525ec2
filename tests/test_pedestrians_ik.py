"""Articulated pedestrians: IK accuracy, gait, facing, determinism (issue 8)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from saatt_mj.benches.pedestrian_ik import measure_ped_ik
from saatt_mj.errors import ConfigError
from saatt_mj.geometry import wrap_angle
from saatt_mj.pedestrians import Facing, PedestrianPoser, PedSample, facing_of, facing_targets
from saatt_mj.pedestrians import constants as C
from saatt_mj.pedestrians.gait import Gait
from saatt_mj.scenarios import load
from saatt_mj.scenarios.motion import PedestrianMotion
from saatt_mj.types import PedestrianScript, PedestrianState

DT = 0.1
FOOT_TOL_M = 0.02
HEAD_TOL_DEG = 10.0
FAR = np.array([100.0, 100.0])  # a wheelchair nowhere near


class _Check:
    """Recomputes sites from a pose's qpos on a separate MjData (no trust in the poser)."""

    def __init__(self, poser: PedestrianPoser) -> None:
        self.model = poser.model
        self.data = mujoco.MjData(self.model)

    def sites(self, qpos: np.ndarray) -> dict[str, np.ndarray]:
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        out = {}
        for name in (C.LEFT_ANKLE_SITE, C.RIGHT_ANKLE_SITE, C.LEFT_SOLE_SITE, C.RIGHT_SOLE_SITE):
            out[name] = self.data.site(name).xpos.copy()
        out["gaze"] = self.data.site(C.GAZE_SITE).xmat.reshape(3, 3)[:, 0].copy()
        out["chest"] = self.data.site(C.CHEST_SITE).xmat.reshape(3, 3)[:, 0].copy()
        return out

    def assert_on_target(self, pose) -> tuple[float, float]:
        s = self.sites(pose.qpos)
        foot = max(
            float(np.linalg.norm(s[C.LEFT_ANKLE_SITE] - pose.foot_target[0])),
            float(np.linalg.norm(s[C.RIGHT_ANKLE_SITE] - pose.foot_target[1])),
        )
        target = np.array([math.cos(pose.head_target_yaw), math.sin(pose.head_target_yaw), 0.0])
        head = math.degrees(math.acos(np.clip(s["gaze"] @ target, -1.0, 1.0)))
        assert foot <= FOOT_TOL_M, f"ped {pose.id}: ankle {foot * 100:.1f} cm from its gait target"
        assert head <= HEAD_TOL_DEG, f"ped {pose.id}: gaze {head:.1f} deg from its target"
        return foot, head


def _walk(poser: PedestrianPoser, scripts, steps: int, groups=(), wheelchair=lambda k: FAR):
    motions = [PedestrianMotion(s) for s in scripts]
    out = []
    for k in range(steps):
        for m in motions:
            m.step(k * DT, DT, wheelchair(k))
        out.append(poser.step(DT, motions, groups))
    return motions, out


def test_walking_feet_and_head_on_target() -> None:
    poser = PedestrianPoser()
    check = _Check(poser)
    script = PedestrianScript(0, ((1.0, 1.0), (9.0, 4.0), (2.0, 8.0)), speed_mps=1.3)
    _, steps = _walk(poser, [script], 120)
    worst_foot = worst_head = 0.0
    for (pose,) in steps[1:]:
        foot, head = check.assert_on_target(pose)
        worst_foot, worst_head = max(worst_foot, foot), max(worst_head, head)
        assert not pose.standing
        assert abs(wrap_angle(pose.body_yaw - pose.body_target_yaw)) < math.radians(HEAD_TOL_DEG)
    assert worst_foot < 0.01  # the solver stops at 5 mm


def test_crowd_walkers_with_rush_and_yield_stay_on_target() -> None:
    layout = load("D_crowd").sample(0)
    poser = PedestrianPoser()
    check = _Check(poser)
    start, goal = np.array(layout.start[:2]), np.array(layout.goal)

    def wheelchair(k: int) -> np.ndarray:
        return start + min(1.0, 0.08 * k / np.linalg.norm(goal - start)) * (goal - start)

    motions, steps = _walk(poser, layout.pedestrians, 60, layout.groups, wheelchair)
    assert {m.behaviour for m in motions} >= {"rush"}
    for poses in steps[1:]:
        for pose in poses:
            check.assert_on_target(pose)


def test_stride_and_cadence_match_walking_speed() -> None:
    gait = Gait()
    for v in (0.6, 1.0, 1.3):
        step, cadence = gait.step_length_m(v), gait.cadence_spm(v)
        assert step * cadence / 60.0 == pytest.approx(v)
        assert step / cadence == pytest.approx(0.0064)  # the walk ratio
    assert gait.step_length_m(1.3) == pytest.approx(0.71, abs=0.01)
    # A planted, flat foot does not slide on the floor while the body walks over it.
    poser = PedestrianPoser()
    check = _Check(poser)
    _, steps = _walk(poser, [PedestrianScript(0, ((1.0, 1.0), (9.0, 1.0)), speed_mps=1.3)], 40)
    slides = []
    prev = None
    for (pose,) in steps[5:]:
        soles = check.sites(pose.qpos)
        now = np.array([soles[C.LEFT_SOLE_SITE], soles[C.RIGHT_SOLE_SITE]])
        if prev is not None:
            for leg in range(2):
                if now[leg, 2] < 0.01 and prev[leg, 2] < 0.01:  # flat on the floor both steps
                    slides.append(float(np.linalg.norm(now[leg, :2] - prev[leg, :2])))
        prev = now
    assert len(slides) >= 5
    assert max(slides) < 0.02
    # The pelvis advances one stride per gait cycle: count left heel strikes in 10 s.
    poser = PedestrianPoser()
    _walk(poser, [PedestrianScript(0, ((0.0, 0.0), (50.0, 0.0)), speed_mps=1.3)], 1)
    state = poser._peds[0].gait  # noqa: SLF001 - white-box check of the phase
    cycles = 0.0
    for _ in range(100):
        before = state.phase
        poser.gait.advance(state, 1.3, DT)
        cycles += (state.phase - before) % 1.0
    assert cycles == pytest.approx(10.0 * gait.cadence_spm(1.3) / 120.0, rel=1e-6)


def test_gait_targets_do_not_depend_on_what_the_gait_computed_before() -> None:
    """Two walkers whose speeds differ by less than the old cache's rounding (1e-4 m of
    step length): the second one's targets are the same whether or not the first was
    computed first in the same process (the eval workers pose episode after episode)."""
    from saatt_mj.pedestrians.gait import GaitState

    def targets(gait: Gait, speed: float) -> np.ndarray:
        state = GaitState()
        out = [gait.advance(state, speed, DT).ankle for _ in range(12)]
        return np.array(out)

    fresh = targets(Gait(), 1.00003)
    used = Gait()
    targets(used, 1.00001)
    assert np.array_equal(targets(used, 1.00003), fresh)


@pytest.mark.parametrize("seed", [0, 1])
def test_conversing_pair_faces_each_other(seed: int) -> None:
    layout = load("B").sample(seed)
    assert layout.groups, "B must declare its conversing pair as a true group"
    poser = PedestrianPoser()
    check = _Check(poser)
    _, steps = _walk(poser, layout.pedestrians, 15, layout.groups)
    for poses in steps[1:]:
        for pose in poses:
            check.assert_on_target(pose)
    a, b = steps[-1]
    to_b = math.atan2(*(b.pos[0, :2] - a.pos[0, :2])[::-1])
    to_a = math.atan2(*(a.pos[0, :2] - b.pos[0, :2])[::-1])
    for pose, toward in ((a, to_b), (b, to_a)):
        assert abs(math.degrees(wrap_angle(pose.body_yaw - toward))) < 10.0
        assert abs(math.degrees(wrap_angle(pose.head_yaw - toward))) < 10.0
        assert pose.standing
        soles = check.sites(pose.qpos)
        assert abs(soles[C.LEFT_SOLE_SITE][2]) < 0.01 and abs(soles[C.RIGHT_SOLE_SITE][2]) < 0.01


@pytest.mark.parametrize("seed", [0, 1])
def test_back_to_back_pair_faces_away(seed: int) -> None:
    layout = load("B_back").sample(seed)
    assert not layout.groups
    poser = PedestrianPoser()
    _, steps = _walk(poser, layout.pedestrians, 10, layout.groups)
    a, b = steps[-1]
    to_b = math.atan2(*(b.pos[0, :2] - a.pos[0, :2])[::-1])
    to_a = math.atan2(*(a.pos[0, :2] - b.pos[0, :2])[::-1])
    for pose, toward in ((a, to_b), (b, to_a)):
        assert abs(math.degrees(wrap_angle(pose.body_yaw - toward))) > 170.0
        assert abs(math.degrees(wrap_angle(pose.head_yaw - toward))) > 170.0


def test_facing_targets_for_groups_walkers_and_states() -> None:
    # Three standing friends: body and head to the group centre, whatever the script says.
    pts = {0: (0.0, 0.0), 1: (2.0, 0.0), 2: (1.0, 2.0)}
    peds = [PedSample(i, np.array(p), np.zeros(2), 1.0) for i, p in pts.items()]
    walker = PedSample(3, np.array([5.0, 5.0]), np.array([0.0, -1.0]), 0.0)
    f = facing_targets([*peds, walker], groups=[(0, 1, 2), (3, 99)])
    centre = np.mean(list(pts.values()), axis=0)
    for i, p in pts.items():
        toward = math.atan2(centre[1] - p[1], centre[0] - p[0])
        assert f[i].body_yaw == pytest.approx(toward) == f[i].head_yaw
    assert f[0].in_group and not f[3].in_group  # 99 is not present: no group for 3
    assert f[3].body_yaw == pytest.approx(-math.pi / 2) == f[3].head_yaw
    # Observation states work too (the 2D world's path); a moving state faces its velocity.
    states = [
        PedestrianState(7, 1.0, 1.0, 0.5, 0.5, yaw=2.0),
        PedestrianState(8, 3.0, 1.0, 0.0, 0.0, yaw=2.0),
    ]
    yaws = facing_of(states)
    assert yaws[7][0] == pytest.approx(math.pi / 4) and yaws[8] == (2.0, 2.0)
    with pytest.raises(ConfigError, match="PedestrianMotion"):
        facing_targets([object()])


@pytest.mark.parametrize("spacing", [0.6, 0.8, 1.1])
def test_the_middle_of_three_in_a_row_faces_a_neighbour_and_the_ends_face_in(spacing) -> None:
    # A walking group waiting to start: three in a row along x, the scripts facing +x.
    # The centre is the middle person's own place, so it gives it no direction.
    pts = {4: (2.0, 5.0), 5: (2.0 + spacing, 5.0), 6: (2.0 + 2 * spacing, 5.0)}
    peds = [PedSample(i, np.array(p), np.zeros(2), 0.0) for i, p in pts.items()]
    f = facing_targets(peds, groups=[(4, 5, 6)])
    assert f[4].body_yaw == pytest.approx(0.0)  # the ends face the centre: inward
    assert f[6].body_yaw == pytest.approx(math.pi)
    assert f[5].body_yaw == pytest.approx(math.pi) == f[5].head_yaw  # to 4, its first tie
    # off the centre by more than the tolerance: the centre rule as before
    pts[5] = (2.0 + spacing, 5.0 + 0.45)  # 0.3 m from the centre
    peds = [PedSample(i, np.array(p), np.zeros(2), 0.0) for i, p in pts.items()]
    assert facing_targets(peds, groups=[(4, 5, 6)])[5].body_yaw == pytest.approx(-math.pi / 2)


@pytest.mark.parametrize("speed", [0.0, 1.3])
def test_head_turns_to_a_gaze_target_off_the_body_axis(speed: float) -> None:
    poser = PedestrianPoser()
    check = _Check(poser)
    body = 0.4
    worst = 0.0
    for k in range(40):
        offset = math.radians(45.0) * math.sin(0.3 * k)  # look around, within the neck range
        xy = np.array(
            [1.0 + speed * DT * k * math.cos(body), 1.0 + speed * DT * k * math.sin(body)]
        )
        vel = speed * np.array([math.cos(body), math.sin(body)])
        pose = poser.pose(DT, PedSample(0, xy, vel, body), Facing(body, body + offset))
        if k:
            _, head = check.assert_on_target(pose)
            worst = max(worst, head)
            assert abs(math.degrees(wrap_angle(pose.body_yaw - body))) < 5.0  # the torso stays
    assert worst < 3.0


def test_same_inputs_same_pose() -> None:
    layout = load("D_crowd").sample(3)
    runs = []
    for _ in range(2):
        _, steps = _walk(PedestrianPoser(), layout.pedestrians, 12, layout.groups)
        runs.append(steps)
    for poses_a, poses_b in zip(*runs, strict=True):
        for a, b in zip(poses_a, poses_b, strict=True):
            assert np.array_equal(a.qpos, b.qpos)
            assert np.array_equal(a.pos, b.pos) and np.array_equal(a.quat, b.quat)
            assert a.body_yaw == b.body_yaw and a.head_yaw == b.head_yaw


def test_stopping_person_ends_standing_and_bad_input_is_rejected() -> None:
    # Walks 1.3 m then stands: within the 0.5 s blend both feet are down and flat.
    poser = PedestrianPoser()
    check = _Check(poser)
    _, steps = _walk(poser, [PedestrianScript(0, ((1.0, 1.0), (2.3, 1.0)), speed_mps=1.3)], 25)
    (last,) = steps[-1]
    assert last.standing and last.step_m == 0.0
    soles = check.sites(last.qpos)
    assert abs(soles[C.LEFT_SOLE_SITE][2]) < 0.01 and abs(soles[C.RIGHT_SOLE_SITE][2]) < 0.01
    with pytest.raises(ConfigError, match="not installed"):
        PedestrianPoser(solver="no_such_solver")
    with pytest.raises(ConfigError, match="dt_s"):
        poser.step(0.0, [])
    with pytest.raises(ConfigError, match="valid"):
        last.segment("tail")


def test_bench_reports_ped_ik_ms() -> None:
    out = measure_ped_ik(steps=8, details=True)
    assert out["ped_ik_ms"] > 0.0
    assert out["ped_ik_max_foot_error_m"] <= FOOT_TOL_M

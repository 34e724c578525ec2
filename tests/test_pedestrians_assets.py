"""Articulated pedestrian asset and entity lint (issue 8)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from dm_control import composer, mjcf

from saatt_mj.errors import ConfigError
from saatt_mj.pedestrians import PedestrianPoser
from saatt_mj.pedestrians import constants as C
from saatt_mj.pedestrians.entity import ArticulatedPedestrian, entity_qpos, free_to_root
from saatt_mj.scenarios.motion import PedestrianMotion
from saatt_mj.types import PedestrianScript

DT = 0.1


def _warnings(data: mujoco.MjData) -> list[str]:
    counts = np.asarray(data.warning.number)
    return [n for n, c in zip(mujoco.mjtWarning.__members__, counts, strict=False) if c > 0]


def test_asset_names_sizes_and_mass() -> None:
    model = mujoco.MjModel.from_xml_path(str(C.articulated_xml()))
    for name in C.SEGMENTS:
        model.body(name)
    for name in (C.ROOT_JOINT, *C.HINGES):
        model.joint(name)
    for name in (
        C.PELVIS_SITE,
        C.CHEST_SITE,
        C.GAZE_SITE,
        C.LEFT_ANKLE_SITE,
        C.RIGHT_ANKLE_SITE,
        C.LEFT_SOLE_SITE,
        C.RIGHT_SOLE_SITE,
    ):
        model.site(name)
    for name in (C.FOOTPRINT_GEOM, *C.SEGMENT_GEOMS):
        model.geom(name)
    for name in (C.SENSOR_POSITION, C.SENSOR_BODY_AXIS, C.SENSOR_GAZE_AXIS):
        model.sensor(name)
    root = mjcf.from_path(str(C.articulated_xml()))
    for cls in C.DEFAULT_CLASSES:
        assert root.find("default", cls) is not None, cls
    assert model.body_subtreemass[model.body("pelvis").id] == pytest.approx(70.0)
    # Every hinge is limited and its range contains the neutral pose.
    for name in C.HINGES:
        j = model.joint(name)
        assert j.limited[0] and j.range[0] <= 0.0 <= j.range[1], name
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    head = model.geom("head")
    assert data.geom(head.id).xpos[2] + head.size[0] == pytest.approx(1.75, abs=1e-3)
    assert data.site(C.LEFT_SOLE_SITE).xpos[2] == pytest.approx(0.0, abs=1e-6)
    assert model.geom(C.FOOTPRINT_GEOM).size[0] == pytest.approx(0.3)


def test_scene_compiles_and_steps_one_second_without_warnings() -> None:
    model = mujoco.MjModel.from_xml_path(str(C.articulated_scene_xml()))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    # A random pose inside the joint limits, moving at random joint speeds.
    for j in range(1, model.njnt):
        lo, hi = model.jnt_range[j]
        data.qpos[model.jnt_qposadr[j]] = rng.uniform(0.8 * lo, 0.8 * hi)
    data.qvel[6:] = rng.uniform(-0.05, 0.05, model.nv - 6)
    mujoco.mj_forward(model, data)
    z0 = data.qpos[2]
    mujoco.mj_step(model, data, int(round(1.0 / model.opt.timestep)))
    assert _warnings(data) == []
    assert np.isfinite(data.qpos).all()
    assert abs(data.qpos[2] - z0) < 1e-3  # gravity compensation: the pelvis does not fall


def _pushed_scene(limb_collisions: bool = True):
    """An arena with a floor, one articulated pedestrian, and a 0.4 m bumper on a slide."""
    arena = composer.Arena()
    arena.mjcf_model.worldbody.add(
        "geom", name="floor", type="plane", size=[5, 5, 0.1], contype=0, conaffinity=1
    )
    ped = ArticulatedPedestrian(name="pedestrian_0", limb_collisions=limb_collisions)
    arena.attach(ped)
    pusher = arena.mjcf_model.worldbody.add("body", name="pusher", pos=[-1.0, 0.0, 0.0])
    pusher.add("joint", name="push", type="slide", axis=[1, 0, 0])
    pusher.add(
        "geom",
        name="bumper",
        type="capsule",
        fromto=[0, 0, 0.3, 0, 0, 0.8],
        size=[0.4],
        contype=2,
        conaffinity=0,
        mass=150.0,
    )
    arena.mjcf_model.actuator.add(
        "velocity", name="drive", joint="push", kv=5000.0, ctrlrange=[-2, 2]
    )
    return arena, ped, mjcf.Physics.from_mjcf_model(arena.mjcf_model)


def test_entity_follows_the_poser_and_is_pushed_as_a_body() -> None:
    arena, ped, physics = _pushed_scene()
    poser = PedestrianPoser()
    motion = PedestrianMotion(PedestrianScript(0, ((0.0, 0.0),), facing_rad=math.pi))
    bumper_id = physics.model.name2id("bumper", "geom")
    ped_geoms = {int(physics.bind(g).element_id) for g in (ped.footprint_geom, *ped.segment_geoms)}
    drive = physics.bind(arena.mjcf_model.find("actuator", "drive"))
    walk = physics.bind(ped.actuators)
    n_sub = int(round(DT / physics.model.opt.timestep))
    touched_at = None
    for k in range(20):  # 2 s: the bumper drives into the standing person at 1 m/s
        motion.step(k * DT, DT, np.array([-1.0, 0.0]))
        (pose,) = poser.step(DT, [motion])
        # On the path until touched (kinematic), then the physics owns x and y, as the
        # MuJoCo world does for a pedestrian pushed off their script.
        ped.apply(physics, pose, root_xy=touched_at is None)
        physics.forward()
        assert not np.any(physics.bind(ped.all_joints[3:6]).qvel)  # never spun
        if touched_at is None:  # the bodies sit exactly where the poser put them
            assert np.allclose(physics.bind(ped.segment_bodies).xpos, pose.pos, atol=1e-9)
            xquat = physics.bind(ped.segment_bodies).xquat
            sign = np.sign(np.sum(xquat * pose.quat, axis=1, keepdims=True))
            assert np.allclose(xquat * sign, pose.quat, atol=1e-9)
        drive.ctrl = 1.0
        walk.ctrl = 0.0
        for _ in range(n_sub):
            physics.step()
            for g1, g2 in physics.data.contact.geom[: physics.data.ncon]:
                if (
                    touched_at is None
                    and bumper_id in (g1, g2)
                    and ({int(g1), int(g2)} & ped_geoms)
                ):
                    touched_at = k
        # Contact never bends the posture: every joint but root_x/root_y stays on the pose.
        bent = np.abs(physics.bind(ped.all_joints[2:]).qpos - entity_qpos(pose)[2:]).max()
        assert bent < 1e-3, f"step {k}: posture moved {bent:.4f} off the pose"
    assert touched_at is not None, "the bumper never touched the pedestrian"
    # A 70 kg body whose 250 N walking drive cannot hold a 150 kg chair pushing at 1 m/s.
    x = float(physics.bind(ped.joints).qpos[0])
    assert x > 0.3, f"pushed only to x = {x:.3f} m"
    assert _warnings(physics.data) == []


def test_entity_root_mapping_and_options() -> None:
    q = np.array([1.0, 2.0, 0.9, math.cos(0.3), 0.0, 0.0, math.sin(0.3)])
    assert free_to_root(q) == pytest.approx([1.0, 2.0, 0.9, 0.6, 0.0, 0.0])
    _, ped, physics = _pushed_scene(limb_collisions=False)
    assert all(physics.bind(g).conaffinity == 0 for g in ped.segment_geoms)
    assert physics.bind(ped.footprint_geom).conaffinity == 2
    assert len(ped.all_joints) == 6 + len(C.HINGES) and len(ped.joints) == 3
    # The interface SocialNavTask uses on Pedestrian, so one can replace the other.
    assert len(ped.actuators) == 2 and ped.collision_geom is ped.footprint_geom
    ped.set_state(physics, np.array([1.0, 2.0, 0.5]), np.array([0.1, 0.0, 0.0]))
    assert np.allclose(physics.bind(ped.joints).qpos, [1.0, 2.0, 0.5])
    names = {k.split("/")[-1] for k in ped.observables.as_dict()}
    assert {"pose", "position", "body_axis", "gaze_axis"} <= names
    qadr, dadr = ped.indices(physics)
    assert len(qadr) == len(dadr) == len(ped.all_joints)
    wide = ArticulatedPedestrian(name="wide", radius_m=0.35)
    assert wide.footprint_geom.size[0] == pytest.approx(0.35)
    with pytest.raises(ConfigError, match="radius_m"):
        ArticulatedPedestrian(radius_m=0.0)

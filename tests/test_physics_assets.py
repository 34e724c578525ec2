"""Asset lint for assets/mjcf: compile, 1 s of random wheel commands, no MuJoCo warning."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from saatt_mj.physics import constants as C

MODELS = ("wheelchair", "pedestrian", "room")


SCENES = sorted({*C.mjcf_dir().glob("*/scene.xml"), *C.mjcf_dir().glob("*/*_scene.xml")}, key=str)


def test_every_model_has_a_scene() -> None:
    assert set(C.scene_xmls().values()) <= set(SCENES)


@pytest.mark.parametrize("path", SCENES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_scene_compiles_and_steps_without_warnings(path) -> None:
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    steps = int(round(1.0 / model.opt.timestep))
    for k in range(steps):
        if model.nu and k % 20 == 0:
            lo, hi = model.actuator_ctrlrange.T
            data.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(model, data)
    assert np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()
    names = list(mujoco.mjtWarning.__members__)[: len(data.warning.number)]
    warnings = dict(zip(names, (int(n) for n in data.warning.number), strict=True))
    assert not any(warnings.values()), warnings


@pytest.mark.parametrize("name", MODELS)
def test_each_model_has_readme_and_scene(name: str) -> None:
    folder = C.mjcf_dir() / name
    assert (folder / f"{name}.xml").is_file()
    assert (folder / "scene.xml").is_file()
    readme = (folder / "README.md").read_text()
    assert len(readme) > 200


def _names(model: mujoco.MjModel, objtype: mujoco.mjtObj, count: int) -> set[str]:
    return {mujoco.mj_id2name(model, objtype, i) for i in range(count)}


def test_constants_name_existing_elements() -> None:
    wc = mujoco.MjModel.from_xml_path(str(C.wheelchair_xml()))
    bodies = _names(wc, mujoco.mjtObj.mjOBJ_BODY, wc.nbody)
    joints = _names(wc, mujoco.mjtObj.mjOBJ_JOINT, wc.njnt)
    geoms = _names(wc, mujoco.mjtObj.mjOBJ_GEOM, wc.ngeom)
    sites = _names(wc, mujoco.mjtObj.mjOBJ_SITE, wc.nsite)
    sensors = _names(wc, mujoco.mjtObj.mjOBJ_SENSOR, wc.nsensor)
    actuators = _names(wc, mujoco.mjtObj.mjOBJ_ACTUATOR, wc.nu)
    assert {
        C.WC_ROOT_BODY,
        C.WC_SEAT_BODY,
        C.WC_OCCUPANT_BODY,
        C.WC_LEFT_WHEEL_BODY,
        C.WC_RIGHT_WHEEL_BODY,
    } <= bodies
    assert {
        C.WC_FREEJOINT,
        C.WC_LEFT_WHEEL_JOINT,
        C.WC_RIGHT_WHEEL_JOINT,
        *C.WC_CASTER_SWIVEL_JOINTS,
        *C.WC_CASTER_ROLL_JOINTS,
    } <= joints
    assert {C.WC_BUMPER_GEOM, C.WC_LEFT_TYRE_GEOM, C.WC_RIGHT_TYRE_GEOM} <= geoms
    assert {C.WC_REF_SITE, C.WC_IMU_SITE} <= sites
    assert {C.WC_LEFT_MOTOR, C.WC_RIGHT_MOTOR} == actuators
    assert {
        C.WC_SENSOR_LEFT_WHEEL_POS,
        C.WC_SENSOR_RIGHT_WHEEL_POS,
        C.WC_SENSOR_LEFT_WHEEL_VEL,
        C.WC_SENSOR_RIGHT_WHEEL_VEL,
        C.WC_SENSOR_SEAT_ACCEL,
        C.WC_SENSOR_SEAT_GYRO,
        C.WC_SENSOR_CHASSIS_POS,
        C.WC_SENSOR_CHASSIS_QUAT,
        C.WC_SENSOR_CHASSIS_VEL,
    } == sensors
    ped = mujoco.MjModel.from_xml_path(str(C.pedestrian_xml()))
    assert {C.PED_JOINT_X, C.PED_JOINT_Y, C.PED_JOINT_YAW} == _names(
        ped, mujoco.mjtObj.mjOBJ_JOINT, ped.njnt
    )
    assert C.PED_COLLISION_GEOM in _names(ped, mujoco.mjtObj.mjOBJ_GEOM, ped.ngeom)
    assert {C.PED_MOTOR_X, C.PED_MOTOR_Y} == _names(ped, mujoco.mjtObj.mjOBJ_ACTUATOR, ped.nu)
    room = mujoco.MjModel.from_xml_path(str(C.room_xml()))
    assert {C.ROOM_FLOOR_GEOM, *C.ROOM_WALLS} <= _names(room, mujoco.mjtObj.mjOBJ_GEOM, room.ngeom)


def test_masses_and_sizes_match_the_readme() -> None:
    wc = mujoco.MjModel.from_xml_path(str(C.wheelchair_xml()))
    total = float(wc.body_subtreemass[1])
    assert 175.0 <= total <= 205.0  # 100-130 kg chair + 75 kg adult
    occupant = mujoco.mj_name2id(wc, mujoco.mjtObj.mjOBJ_BODY, C.WC_OCCUPANT_BODY)
    assert wc.body_mass[occupant] == pytest.approx(75.0)
    bumper = mujoco.mj_name2id(wc, mujoco.mjtObj.mjOBJ_GEOM, C.WC_BUMPER_GEOM)
    assert wc.geom_size[bumper][0] == pytest.approx(0.4)  # the paper's r_wc
    ped = mujoco.MjModel.from_xml_path(str(C.pedestrian_xml()))
    body = mujoco.mj_name2id(ped, mujoco.mjtObj.mjOBJ_GEOM, C.PED_COLLISION_GEOM)
    assert ped.geom_size[body][0] == pytest.approx(0.3)
    top = ped.geom_pos[body][2] + ped.geom_size[body][1] + ped.geom_size[body][0]
    assert top == pytest.approx(1.75)
    assert float(ped.body_subtreemass[1]) == pytest.approx(70.0)


def test_seat_reading_is_the_mean_of_the_control_steps_imu_samples() -> None:
    """The seat accelerometer reading of a control step is the mean of the samples MuJoCo
    recorded at each physics step of it (read back with ``mujoco.mj_readSensor``)."""
    from saatt_mj.physics.world import make_environment
    from saatt_mj.scenarios import load

    env = make_environment(load("C").sample(0), seed=0)
    env.reset()
    for _ in range(3):
        env.step(np.array([4.0, 4.0]))
    task, physics = env.task, env.physics
    model, data = physics.model.ptr, physics.data.ptr
    sensor = task.wheelchair.sensor(C.WC_SENSOR_SEAT_ACCEL)
    sid = int(physics.bind(sensor).element_id)
    n = task.mujoco_steps_per_control_step
    dt = task.options.timestep_s
    readings = []
    for k in range(n, 0, -1):  # the sample times of the last control step's physics steps
        out = np.zeros(3)
        got = mujoco.mj_readSensor(model, data, sid, float(data.time - k * dt + 1e-9), out, 0)
        readings.append(np.array(out if got is None else got, float))  # a copy
    mean = task.seat_specific_force_mean(physics)
    assert np.allclose(mean, np.mean(readings, axis=0))
    assert np.ptp(np.array(readings), axis=0).max() > 0  # distinct samples, not one repeated
    env.close()


def test_a_pedestrians_walking_drive_is_the_documented_servo() -> None:
    """The walking drives carry the pedestrian class's servo (kv 700 N s/m, +-250 N,
    +-3 m/s): without the class attribute MuJoCo gave them kv 1 and no limit, and a body
    the chair had pushed glided on at ~0.9 m/s for seconds (stop 23)."""
    ped = mujoco.MjModel.from_xml_path(str(C.pedestrian_xml()))
    for name in (C.PED_MOTOR_X, C.PED_MOTOR_Y):
        i = mujoco.mj_name2id(ped, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        assert ped.actuator_gainprm[i][0] == pytest.approx(700.0)
        assert ped.actuator_forcelimited[i] and tuple(ped.actuator_forcerange[i]) == (-250, 250)
        assert tuple(ped.actuator_ctrlrange[i]) == (-3, 3)
    # a person pushed sideways at 1 m/s stops within half a second (250 N on 70 kg)
    data = mujoco.MjData(ped)
    y = mujoco.mj_name2id(ped, mujoco.mjtObj.mjOBJ_JOINT, "slide_y")
    data.qvel[ped.jnt_dofadr[y]] = 1.0
    for _ in range(int(0.5 / ped.opt.timestep)):
        mujoco.mj_step(ped, data)
    assert abs(data.qvel[ped.jnt_dofadr[y]]) < 0.05


def test_the_task_keeps_the_walking_drive_of_the_asset() -> None:
    from saatt_mj.params import Params
    from saatt_mj.scenarios import load
    from saatt_mj.worlds import make_world

    world = make_world("mujoco", Params())
    try:
        world.reset(load("C").sample(0))
        model = world._env.physics.model.ptr
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"pedestrian_0/{C.PED_MOTOR_Y}")
        assert model.actuator_gainprm[i][0] == pytest.approx(700.0)
        assert tuple(model.actuator_forcerange[i]) == (-250, 250)
    finally:
        world.close()

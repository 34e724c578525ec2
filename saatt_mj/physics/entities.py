"""Composer entities: the wheelchair (a Robot), a pedestrian and the room (the Arena).

Each entity loads its MJCF from ``assets/mjcf`` in ``_build`` and exposes element
handles through ``composer.cached_property``; names come from :mod:`constants`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from dm_control import composer, mjcf
from dm_control.composer.observation import observable

from saatt_mj.errors import ModelError
from saatt_mj.physics import constants as C
from saatt_mj.physics.options import PhysicsOptions


def _load(path: Path) -> mjcf.RootElement:
    if not path.is_file():
        raise ModelError(f"MJCF asset {str(path)!r} not found (expected under assets/mjcf)")
    try:
        return mjcf.from_path(str(path))
    except Exception as exc:  # lxml / mjcf schema errors
        raise ModelError(f"cannot parse MJCF asset {str(path)!r}: {exc}") from exc


def _drop_options(root: mjcf.RootElement) -> None:
    """Leave simulation options to the arena (the stand-alone scene.xml keeps its own)."""
    root.option.timestep = None
    root.option.integrator = None


def _find(root: mjcf.RootElement, kind: str, name: str) -> mjcf.Element:
    element = root.find(kind, name)
    if element is None:
        raise ModelError(
            f"{root.model}: no {kind} named {name!r} (see saatt_mj/physics/constants.py)"
        )
    return element


# ------------------------------------------------------------------------ wheelchair
STATE_SENSORS: tuple[str, ...] = (
    C.WC_SENSOR_CHASSIS_POS,
    C.WC_SENSOR_CHASSIS_QUAT,
    C.WC_SENSOR_CHASSIS_VEL,
    C.WC_SENSOR_SEAT_GYRO,
    C.WC_SENSOR_SEAT_ACCEL,
)
STATE_SLICES: dict[str, slice] = {
    "chassis_pos": slice(0, 3),
    "chassis_quat": slice(3, 7),
    "chassis_vel": slice(7, 10),
    "seat_gyro": slice(10, 13),
    "seat_accel": slice(13, 16),
}


class WheelchairObservables(composer.Observables):
    """Sensor readings of the wheelchair (all in the sensor's site frame unless noted)."""

    @composer.observable
    def chassis_pos(self):
        """World position (m) of the drive-axle midpoint."""
        return observable.MJCFFeature("sensordata", self._entity.sensor(C.WC_SENSOR_CHASSIS_POS))

    @composer.observable
    def chassis_quat(self):
        """World orientation (w, x, y, z) of the chassis."""
        return observable.MJCFFeature("sensordata", self._entity.sensor(C.WC_SENSOR_CHASSIS_QUAT))

    @composer.observable
    def chassis_vel(self):
        """Linear velocity (m/s) of the axle midpoint in the chassis frame (x forward)."""
        return observable.MJCFFeature("sensordata", self._entity.sensor(C.WC_SENSOR_CHASSIS_VEL))

    @composer.observable
    def seat_gyro(self):
        """Angular velocity (rad/s) at the seat IMU, seat frame."""
        return observable.MJCFFeature("sensordata", self._entity.sensor(C.WC_SENSOR_SEAT_GYRO))

    @composer.observable
    def seat_accel(self):
        """Specific force (m/s^2) at the seat IMU, seat frame (reads +g upright at rest)."""
        return observable.MJCFFeature("sensordata", self._entity.sensor(C.WC_SENSOR_SEAT_ACCEL))

    @composer.observable
    def state(self):
        """chassis_pos (3), chassis_quat (4), chassis_vel (3), seat_gyro (3), seat_accel (3).

        One observable for everything the navigation world needs, so composer's
        per-step bookkeeping stays small; slices are in :data:`STATE_SLICES`.
        """
        return observable.MJCFFeature("sensordata", [self._entity.sensor(n) for n in STATE_SENSORS])

    @composer.observable
    def wheel_pos(self):
        """Left and right drive-wheel angles (rad)."""
        return observable.MJCFFeature(
            "sensordata",
            [
                self._entity.sensor(C.WC_SENSOR_LEFT_WHEEL_POS),
                self._entity.sensor(C.WC_SENSOR_RIGHT_WHEEL_POS),
            ],
        )

    @composer.observable
    def wheel_vel(self):
        """Left and right drive-wheel speeds (rad/s)."""
        return observable.MJCFFeature(
            "sensordata",
            [
                self._entity.sensor(C.WC_SENSOR_LEFT_WHEEL_VEL),
                self._entity.sensor(C.WC_SENSOR_RIGHT_WHEEL_VEL),
            ],
        )


class Wheelchair(composer.Robot):
    """Mid-wheel-drive power wheelchair with a seated 75 kg occupant.

    The action is the pair (left, right) of wheel-speed targets in rad/s.
    """

    def _build(self, options: PhysicsOptions | None = None, name: str = "wheelchair") -> None:
        options = options or PhysicsOptions()
        self._mjcf_root = _load(C.wheelchair_xml())
        self._mjcf_root.model = name
        _drop_options(self._mjcf_root)
        freejoint = self._mjcf_root.find("joint", C.WC_FREEJOINT)
        if freejoint is not None:  # composer adds the free joint on the attachment frame
            freejoint.remove()
        for motor in self.actuators:
            if options.drive_kv_nms is not None:
                kv = float(options.drive_kv_nms)
                motor.gainprm = [kv]
                motor.biasprm = [0.0, 0.0, -kv]
            if options.drive_torque_limit_nm is not None:
                tau = float(options.drive_torque_limit_nm)
                motor.forcerange = [-tau, tau]
            if options.drive_filter_tau_s is not None:
                motor.dynprm = [float(options.drive_filter_tau_s)]

    def _build_observables(self) -> WheelchairObservables:
        return WheelchairObservables(self)

    @property
    def mjcf_model(self) -> mjcf.RootElement:
        return self._mjcf_root

    def sensor(self, name: str) -> mjcf.Element:
        """The wheelchair's MJCF sensor element ``name`` (see :mod:`constants`)."""
        return _find(self._mjcf_root, "sensor", name)

    @composer.cached_property
    def actuators(self) -> tuple:
        return (
            _find(self._mjcf_root, "actuator", C.WC_LEFT_MOTOR),
            _find(self._mjcf_root, "actuator", C.WC_RIGHT_MOTOR),
        )

    @composer.cached_property
    def chassis(self):
        return _find(self._mjcf_root, "body", C.WC_ROOT_BODY)

    @composer.cached_property
    def bumper(self):
        return _find(self._mjcf_root, "geom", C.WC_BUMPER_GEOM)

    @composer.cached_property
    def ref_site(self):
        return _find(self._mjcf_root, "site", C.WC_REF_SITE)

    @composer.cached_property
    def imu_site(self):
        return _find(self._mjcf_root, "site", C.WC_IMU_SITE)

    @composer.cached_property
    def wheel_joints(self) -> tuple:
        return (
            _find(self._mjcf_root, "joint", C.WC_LEFT_WHEEL_JOINT),
            _find(self._mjcf_root, "joint", C.WC_RIGHT_WHEEL_JOINT),
        )

    @composer.cached_property
    def caster_swivels(self) -> tuple:
        return tuple(_find(self._mjcf_root, "joint", n) for n in C.WC_CASTER_SWIVEL_JOINTS)

    @composer.cached_property
    def wheel_radius_m(self) -> float:
        """Drive-wheel radius (m), read from the tyre collision sphere."""
        return float(_find(self._mjcf_root, "geom", C.WC_LEFT_TYRE_GEOM).size[0])

    @composer.cached_property
    def track_m(self) -> float:
        """Distance (m) between the two drive-wheel contact points."""
        left = _find(self._mjcf_root, "body", C.WC_LEFT_WHEEL_BODY).pos
        right = _find(self._mjcf_root, "body", C.WC_RIGHT_WHEEL_BODY).pos
        return float(np.linalg.norm(np.asarray(left) - np.asarray(right)))

    def max_wheel_speed_radps(self, physics) -> float:
        """Largest wheel-speed target (rad/s) the motors accept (compiled ctrlrange)."""
        return float(np.min(physics.bind(self.actuators).ctrlrange[:, 1]))

    def apply_action(self, physics, action, random_state) -> None:
        """Set the wheel-speed targets (rad/s, left then right)."""
        physics.bind(self.actuators).ctrl = action


# ------------------------------------------------------------------------ pedestrian
class PedestrianObservables(composer.Observables):
    @composer.observable
    def pose(self):
        """World pose (x m, y m, yaw rad) from the planar joints."""
        return observable.MJCFFeature("qpos", self._entity.joints)

    @composer.observable
    def position(self):
        """World position (m) of the pedestrian's ground centre."""
        return observable.MJCFFeature(
            "sensordata", _find(self._entity.mjcf_model, "sensor", C.PED_SENSOR_POS)
        )


class Pedestrian(composer.Entity):
    """A scripted person: 0.3 m radius, 1.75 m tall, 70 kg, on planar (x, y, yaw) joints."""

    def _build(
        self,
        name: str = "pedestrian",
        radius_m: float = 0.3,
        push_force_limit_n: float | None = None,
    ) -> None:
        self._mjcf_root = _load(C.pedestrian_xml())
        self._mjcf_root.model = name
        _drop_options(self._mjcf_root)
        if radius_m != 0.3:
            self.collision_geom.size = [float(radius_m)]
        if push_force_limit_n is not None:
            for drive in self.actuators:
                drive.forcerange = [-float(push_force_limit_n), float(push_force_limit_n)]

    def _build_observables(self) -> PedestrianObservables:
        return PedestrianObservables(self)

    @property
    def mjcf_model(self) -> mjcf.RootElement:
        return self._mjcf_root

    @composer.cached_property
    def joints(self) -> tuple:
        """(slide_x, slide_y, yaw) joints; qpos is the world pose (m, m, rad)."""
        return tuple(
            _find(self._mjcf_root, "joint", n)
            for n in (C.PED_JOINT_X, C.PED_JOINT_Y, C.PED_JOINT_YAW)
        )

    @composer.cached_property
    def collision_geom(self):
        return _find(self._mjcf_root, "geom", C.PED_COLLISION_GEOM)

    @composer.cached_property
    def actuators(self) -> tuple:
        """Walking drives (velocity servos, N) along world x and y."""
        return (
            _find(self._mjcf_root, "actuator", C.PED_MOTOR_X),
            _find(self._mjcf_root, "actuator", C.PED_MOTOR_Y),
        )

    def set_state(self, physics, pose: np.ndarray, velocity: np.ndarray) -> None:
        """Place the person at ``pose`` (x, y, yaw) moving at ``velocity`` (vx, vy, yaw rate)."""
        bound = physics.bind(self.joints)
        bound.qpos = pose
        bound.qvel = velocity


# ------------------------------------------------------------------------------ room
class Room(composer.Arena):
    """The floor and four walls; the interior spans [0, width] x [0, height] (m)."""

    def _build(self, width_m: float = 10.0, height_m: float = 10.0, name: str = "room") -> None:
        self._mjcf_root = _load(C.room_xml())
        self._mjcf_root.model = name
        w, h = float(width_m), float(height_m)
        self.width_m, self.height_m = w, h
        floor = _find(self._mjcf_root, "geom", C.ROOM_FLOOR_GEOM)
        floor.pos = [w / 2, h / 2, 0.0]
        floor.size = [w / 2, h / 2, 0.05]
        south, north, west, east = (_find(self._mjcf_root, "geom", n) for n in C.ROOM_WALLS)
        t = float(south.size[1])  # half thickness
        z, hz = float(south.pos[2]), float(south.size[2])
        south.pos, south.size = [w / 2, -t, z], [w / 2 + 2 * t, t, hz]
        north.pos, north.size = [w / 2, h + t, z], [w / 2 + 2 * t, t, hz]
        west.pos, west.size = [-t, h / 2, z], [t, h / 2 + 2 * t, hz]
        east.pos, east.size = [w + t, h / 2, z], [t, h / 2 + 2 * t, hz]
        camera = self._mjcf_root.find("camera", C.ROOM_CAMERA)
        if camera is not None:
            camera.pos = [w / 2, -0.4 * h, 0.9 * max(w, h)]

    @property
    def mjcf_model(self) -> mjcf.RootElement:
        return self._mjcf_root

"""The articulated pedestrian as a composer entity, driven by the poser's output.

MuJoCo only allows mocap bodies as direct children of the world body, and composer
attaches every entity under an attachment-frame body, so the segments cannot be mocap
bodies of an attached entity (MuJoCo: "mocap body ... is not a fixed child of world").
Instead the entity keeps the articulated tree of ``articulated.xml`` and drives it
kinematically: every control step :meth:`ArticulatedPedestrian.apply` writes the
solved joint positions and the velocity towards the next pose; the hinges (and the
root's height, yaw, pitch and roll) carry a 1e5 armature and every body has gravity
compensation, so during the physics substeps the posture holds and contact cannot
bend it. The free joint of the IK model (allowed only on top-level bodies) becomes six
scalar root joints: slides along world x, y, z and hinges for the pelvis yaw, pitch and
roll, so ``arena.attach(entity)`` works as for
:class:`saatt_mj.physics.entities.Pedestrian`, and (root_x, root_y, root_yaw) are the
(x, y, yaw) that ``Pedestrian.joints`` give.

Like ``pedestrian.xml``, the horizontal root slides have no armature: in contact the
person is a 70 kg body, and the walking drives ``walk_x`` / ``walk_y`` (force-limited
velocity servos, kv 700 N s/m, +-250 N, +-3 m/s, the values of ``pedestrian.xml``) push
back towards the path. The ``footprint`` capsule (0.3 m radius, z 0.3-1.45 m standing)
has ``pedestrian.xml``'s collision settings (contype 4, conaffinity 2: the bumper and
the walls; soft ``solref 0.06 1``, priority 1) and is the metrics' footprint; each
segment also has a collision capsule that touches only the bumper (contype 0,
conaffinity 2; ``limb_collisions=False`` turns them off).
"""

from __future__ import annotations

import math

import numpy as np
from dm_control import composer, mjcf
from dm_control.composer.observation import observable

from saatt_mj.errors import ConfigError, ModelError
from saatt_mj.pedestrians import constants as C
from saatt_mj.pedestrians.poser import SegmentPoses

# Walking drives of the root slides: the values of pedestrian.xml (see its README).
WALK_KV_NS_PER_M = 700.0
WALK_FORCE_LIMIT_N = 250.0
WALK_MAX_SPEED_MPS = 3.0


def _find(root: mjcf.RootElement, kind: str, name: str):
    element = root.find(kind, name)
    if element is None:
        raise ModelError(
            f"{root.model}: no {kind} named {name!r} (see saatt_mj/pedestrians/constants.py)"
        )
    return element


def free_to_root(qpos7: np.ndarray) -> np.ndarray:
    """Free-joint (x, y, z, qw, qx, qy, qz) -> root joints (x, y, z, yaw, pitch, roll)."""
    x, y, z, w, qx, qy, qz = (float(v) for v in qpos7)
    n = math.sqrt(w * w + qx * qx + qy * qy + qz * qz) or 1.0
    w, qx, qy, qz = w / n, qx / n, qy / n, qz / n
    yaw = math.atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * qy - qz * qx))))
    roll = math.atan2(2.0 * (w * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    return np.array([x, y, z, yaw, pitch, roll])


def free_vel_to_root(qvel6: np.ndarray, pitch: float, roll: float) -> np.ndarray:
    """Free-joint velocity (world linear, body angular) -> root-joint rates (ZYX Euler)."""
    p, q, r = (float(v) for v in qvel6[3:6])
    sr, cr = math.sin(roll), math.cos(roll)
    cp = max(math.cos(pitch), 1e-6)
    yaw_rate = (q * sr + r * cr) / cp
    pitch_rate = q * cr - r * sr
    roll_rate = p + (q * sr + r * cr) * math.tan(pitch)
    return np.array([qvel6[0], qvel6[1], qvel6[2], yaw_rate, pitch_rate, roll_rate], dtype=float)


def entity_qpos(pose: SegmentPoses) -> np.ndarray:
    """Joint positions of :attr:`ArticulatedPedestrian.all_joints` for ``pose``."""
    return np.concatenate([free_to_root(pose.qpos[:7]), pose.qpos[7:]])


def entity_qvel(pose: SegmentPoses) -> np.ndarray:
    """Joint velocities of :attr:`ArticulatedPedestrian.all_joints` for ``pose``."""
    root = free_to_root(pose.qpos[:7])
    return np.concatenate([free_vel_to_root(pose.qvel[:6], root[4], root[5]), pose.qvel[6:]])


class ArticulatedPedestrianObservables(composer.Observables):
    """Sensor readings of an articulated pedestrian (world frame)."""

    @composer.observable
    def pose(self):
        """World pose (x m, y m, yaw rad) of the pelvis, like ``Pedestrian.observables.pose``."""
        return observable.MJCFFeature("qpos", self._entity.joints)

    @composer.observable
    def position(self):
        """World position (m) of the pelvis centre."""
        return observable.MJCFFeature(
            "sensordata", _find(self._entity.mjcf_model, "sensor", C.SENSOR_POSITION)
        )

    @composer.observable
    def body_axis(self):
        """World direction of the torso's facing (unit vector; yaw = atan2(y, x))."""
        return observable.MJCFFeature(
            "sensordata", _find(self._entity.mjcf_model, "sensor", C.SENSOR_BODY_AXIS)
        )

    @composer.observable
    def gaze_axis(self):
        """World gaze direction (unit vector; head yaw = atan2(y, x))."""
        return observable.MJCFFeature(
            "sensordata", _find(self._entity.mjcf_model, "sensor", C.SENSOR_GAZE_AXIS)
        )


class ArticulatedPedestrian(composer.Entity):
    """A 1.75 m, 70 kg articulated person, posed every control step by the poser.

    Args:
        name: model name (the prefix of every element once attached).
        radius_m: radius of the footprint capsule (the metrics' pedestrian radius).
        limb_collisions: whether the segment capsules collide with the wheelchair
            bumper too (the footprint always does).
        push_force_limit_n: force limit (N) of the walking drives; None: 250 N.
    """

    def _build(
        self,
        name: str = "pedestrian",
        radius_m: float = 0.3,
        limb_collisions: bool = True,
        push_force_limit_n: float | None = None,
    ) -> None:
        path = C.articulated_xml()
        if not path.is_file():
            raise ModelError(f"MJCF asset {str(path)!r} not found (expected under assets/mjcf)")
        if not (radius_m > 0.0):
            raise ConfigError(f"radius_m must be positive, got {radius_m!r}")
        try:
            self._mjcf_root = mjcf.from_path(str(path))
        except Exception as exc:  # lxml / mjcf schema errors
            raise ModelError(f"cannot parse MJCF asset {str(path)!r}: {exc}") from exc
        self._mjcf_root.model = name
        self._mjcf_root.option.timestep = None  # simulation options belong to the arena
        self._mjcf_root.option.integrator = None
        pelvis = _find(self._mjcf_root, "body", "pelvis")
        _find(self._mjcf_root, "joint", C.ROOT_JOINT).remove()
        # The root slides read world coordinates (the entity is attached at the origin):
        # x and y from a pelvis at x = y = 0, z through the slide's reference position,
        # so the default configuration stands on the floor.
        height = float(pelvis.pos[2])
        pelvis.pos = [0.0, 0.0, height]
        axes = ((1, 0, 0), (0, 1, 0), (0, 0, 1), (0, 0, 1), (0, 1, 0), (1, 0, 0))
        kinds = ("slide", "slide", "slide", "hinge", "hinge", "hinge")
        for i, (jname, kind, axis) in enumerate(
            zip(C.ENTITY_ROOT_JOINTS, kinds, axes, strict=True)
        ):
            armature = 0.0 if jname in ("root_x", "root_y") else None  # None: class default
            ref = height if jname == "root_z" else None
            pelvis.insert(
                "joint",
                i,
                name=jname,
                type=kind,
                axis=list(axis),
                limited=False,
                armature=armature,
                ref=ref,
            )
        limit = WALK_FORCE_LIMIT_N if push_force_limit_n is None else float(push_force_limit_n)
        if not (limit > 0.0):
            raise ConfigError(f"push_force_limit_n must be positive, got {push_force_limit_n!r}")
        for motor, joint in zip(C.WALK_ACTUATORS, ("root_x", "root_y"), strict=True):
            self._mjcf_root.actuator.add(
                "velocity",
                name=motor,
                joint=joint,
                kv=WALK_KV_NS_PER_M,
                ctrlrange=[-WALK_MAX_SPEED_MPS, WALK_MAX_SPEED_MPS],
                forcerange=[-limit, limit],
            )
        self.footprint_geom.size = [float(radius_m)]  # a fromto capsule: radius only
        if not limb_collisions:
            for geom in self.segment_geoms:
                geom.conaffinity = 0

    def _build_observables(self) -> ArticulatedPedestrianObservables:
        return ArticulatedPedestrianObservables(self)

    @property
    def mjcf_model(self) -> mjcf.RootElement:
        return self._mjcf_root

    @composer.cached_property
    def joints(self) -> tuple:
        """(root_x, root_y, root_yaw): qpos is the world (x, y, yaw), as ``Pedestrian.joints``."""
        return tuple(_find(self._mjcf_root, "joint", n) for n in ("root_x", "root_y", "root_yaw"))

    @composer.cached_property
    def all_joints(self) -> tuple:
        """Every joint, in the order of :func:`entity_qpos`: 6 root joints, then the hinges."""
        return tuple(_find(self._mjcf_root, "joint", n) for n in (*C.ENTITY_ROOT_JOINTS, *C.HINGES))

    @composer.cached_property
    def footprint_geom(self):
        """The 0.3 m radius capsule the metrics and the contact scan use."""
        return _find(self._mjcf_root, "geom", C.FOOTPRINT_GEOM)

    @property
    def collision_geom(self):
        """Alias of :attr:`footprint_geom` (the name ``Pedestrian`` uses)."""
        return self.footprint_geom

    @composer.cached_property
    def segment_geoms(self) -> tuple:
        """The collision capsule of every segment, in :data:`SEGMENTS` order."""
        return tuple(_find(self._mjcf_root, "geom", n) for n in C.SEGMENT_GEOMS)

    @composer.cached_property
    def segment_bodies(self) -> tuple:
        return tuple(_find(self._mjcf_root, "body", n) for n in C.SEGMENTS)

    # ------------------------------------------------------------------ driving
    @composer.cached_property
    def actuators(self) -> tuple:
        """Walking drives (velocity servos, N) along world x and y: ``walk_x``, ``walk_y``."""
        return tuple(_find(self._mjcf_root, "actuator", n) for n in C.WALK_ACTUATORS)

    @composer.cached_property
    def root_body(self):
        """The pelvis: its subtree is the whole person (for ``subtree2`` contact sensors)."""
        return _find(self._mjcf_root, "body", "pelvis")

    def apply(
        self, physics, pose: SegmentPoses, with_velocity: bool = True, root_xy: bool = True
    ) -> None:
        """Put the person in ``pose``, moving on towards the next pose if ``with_velocity``.

        Call once per control step before the physics substeps, then let MuJoCo see the
        new state (``mujoco.mj_step1`` / ``physics.forward()``), as the task does after
        ``Pedestrian.set_state``. With ``root_xy=False`` the horizontal position and
        velocity (root_x, root_y) are left to the physics (a person pushed off their
        path); everything else still follows the pose. The root's yaw, pitch and roll
        get no velocity (like ``Pedestrian``'s yaw, the person is never spun between
        control steps; a walker's 180 deg turn is one jump, not a spin). The walking
        drives are not touched: set their ``ctrl`` (m/s) as for ``Pedestrian``.
        """
        q = entity_qpos(pose)
        v = entity_qvel(pose) if with_velocity else np.zeros_like(q)
        v[3:6] = 0.0  # the root never spins: a turning footprint would drag what it touches
        joints = self.all_joints if root_xy else self.all_joints[2:]
        if not root_xy:
            q, v = q[2:], v[2:]
        bound = physics.bind(joints)
        bound.qpos = q
        bound.qvel = v

    def set_state(self, physics, pose: np.ndarray, velocity: np.ndarray) -> None:
        """Place the pelvis at ``pose`` (x, y, yaw) moving at ``velocity`` (vx, vy, yaw
        rate), as ``Pedestrian.set_state``; the posture is left as it is."""
        bound = physics.bind(self.joints)
        bound.qpos = pose
        bound.qvel = velocity

    def indices(self, physics) -> tuple[np.ndarray, np.ndarray]:
        """(qpos addresses, dof addresses) of :attr:`all_joints` in ``physics``, for writing
        ``data.qpos[qadr] = entity_qpos(pose)`` without a binding (all joints are scalar)."""
        bound = physics.bind(self.all_joints)
        return np.asarray(bound.qposadr, dtype=int).ravel(), np.asarray(
            bound.dofadr, dtype=int
        ).ravel()

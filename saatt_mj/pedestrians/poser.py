"""Pose articulated pedestrians each control step with mink (differential IK).

Per pedestrian and step: the pelvis is put on the pedestrian's (x, y, yaw) from
:class:`~saatt_mj.scenarios.motion.PedestrianMotion` at the gait's pelvis height (the
free joint is set directly, and a stiff pelvis FrameTask holds it there); the ankles
follow the :mod:`~saatt_mj.pedestrians.gait` targets (FrameTask each, position and
foot pitch); torso and head face the :mod:`~saatt_mj.pedestrians.facing` targets
(orientation-only FrameTasks on the ``chest`` and ``gaze`` sites); a PostureTask keeps
the rest near a relaxed stance and swings the arms; ConfigurationLimit keeps every hinge
inside its anatomical range. The solve warm-starts from the pedestrian's last solution
and runs at most ``max_iters`` QP iterations, stopping as soon as both ankles are within
``foot_tol_m`` and the gaze within ``head_tol_rad`` of their targets (a still person
already in place costs no iteration at all).

Typical use (the MuJoCo world, once per control step, after stepping the motions)::

    poser = PedestrianPoser()
    poses = poser.step(0.1, motions, layout.groups)   # list[SegmentPoses], input order
    for entity, pose in zip(entities, poses):
        entity.apply(physics, pose)
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import mink
import mujoco
import numpy as np
import qpsolvers

from saatt_mj.errors import ConfigError, ModelError
from saatt_mj.pedestrians import constants as C
from saatt_mj.pedestrians.facing import (
    STILL_SPEED_MPS,
    Facing,
    PedSample,
    as_sample,
    facing_targets,
)
from saatt_mj.pedestrians.gait import Gait, GaitParams, GaitState, GaitTargets, LegGeometry

# Relaxed stance the PostureTask pulls towards (rad): soft knees, arms slightly away
# from the trunk, elbows a little bent.
STANCE_RAD: dict[str, float] = {
    "left_shoulder_abd": 0.10,
    "right_shoulder_abd": 0.10,
    "left_elbow": 0.25,
    "right_elbow": 0.25,
    "left_hip_flex": 0.12,
    "right_hip_flex": 0.12,
    "left_knee": 0.25,
    "right_knee": 0.25,
    "left_ankle": 0.12,
    "right_ankle": 0.12,
}
# PostureTask cost per joint group (the frame tasks have cost 1).
POSTURE_COST: dict[str, float] = {
    "lumbar": 0.3,
    "neck": 0.05,
    "shoulder": 0.5,
    "elbow": 0.5,
    "hip": 0.02,
    "knee": 0.02,
    "ankle": 0.02,
    "subtalar": 0.02,
}


@dataclass(frozen=True)
class SegmentPoses:
    """The solved pose of one pedestrian at one control step.

    Attributes:
        id: pedestrian id (``PedestrianScript.id``).
        pos: (13, 3) world position (m) of each body of :data:`SEGMENTS`.
        quat: (13, 4) world orientation (w, x, y, z) of each body.
        body_yaw: measured torso facing (rad, x axis of the ``chest`` site).
        head_yaw: measured gaze direction (rad, x axis of the ``gaze`` site).
        qpos: IK-model configuration: free joint (x, y, z, qw, qx, qy, qz), then
            :data:`~saatt_mj.pedestrians.constants.HINGES` (rad).
        qvel: tangent velocity from the previous step's pose (m/s, rad/s); zeros on
            the first step.
        body_target_yaw, head_target_yaw: the facing targets (rad).
        foot_target: (2, 3) left and right ankle targets (m, world).
        foot_error_m: (2,) distance of each ankle from its target (m).
        head_error_rad: angle between the gaze and its (level) target direction.
        standing: True when the person stands (both feet down).
        step_m, cadence_spm: the gait's step length (m) and steps per minute.
        iterations: QP iterations this step took.
    """

    SEGMENTS: ClassVar[tuple[str, ...]] = C.SEGMENTS

    id: int
    pos: np.ndarray
    quat: np.ndarray
    body_yaw: float
    head_yaw: float
    qpos: np.ndarray
    qvel: np.ndarray
    body_target_yaw: float
    head_target_yaw: float
    foot_target: np.ndarray
    foot_error_m: np.ndarray
    head_error_rad: float
    standing: bool
    step_m: float
    cadence_spm: float
    iterations: int

    def segment(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(pos, quat) of the body ``name``; raises ConfigError listing valid names."""
        try:
            i = C.SEGMENTS.index(name)
        except ValueError:
            raise ConfigError(f"unknown segment {name!r}; valid: {list(C.SEGMENTS)}") from None
        return self.pos[i], self.quat[i]


@dataclass
class _PedIK:
    configuration: mink.Configuration
    gait: GaitState = field(default_factory=GaitState)
    q_prev: np.ndarray | None = None


def _yaw_of_axis(axis: np.ndarray) -> float:
    return math.atan2(float(axis[1]), float(axis[0]))


class PedestrianPoser:
    """Solves every pedestrian's pose with mink, warm-started from its last solution.

    Args:
        solver: a QP solver from ``qpsolvers.available_solvers`` (default ``daqp``).
        max_iters: QP iterations per pedestrian per step at most.
        first_iters: iterations for a pedestrian's first step (from the neutral pose).
        foot_tol_m: stop iterating once both ankles are this close to their targets.
        head_tol_rad: ... and the gaze this close to its target direction.
        damping: Levenberg-Marquardt damping of the IK QP.
        gait_params: gait constants (:class:`GaitParams`).
        still_speed_mps: below this speed a person stands and faces per :mod:`facing`.
    """

    def __init__(
        self,
        solver: str = "daqp",
        max_iters: int = 4,
        first_iters: int = 25,
        foot_tol_m: float = 0.005,
        head_tol_rad: float = math.radians(2.0),
        damping: float = 1e-4,
        gait_params: GaitParams | None = None,
        still_speed_mps: float = STILL_SPEED_MPS,
    ) -> None:
        if solver not in qpsolvers.available_solvers:
            raise ConfigError(
                f"QP solver {solver!r} is not installed; "
                f"valid: {sorted(qpsolvers.available_solvers)}"
            )
        if max_iters < 1 or first_iters < 1:
            raise ConfigError(
                f"max_iters and first_iters must be >= 1, got {max_iters}, {first_iters}"
            )
        path = C.articulated_xml()
        if not path.is_file():
            raise ModelError(f"MJCF asset {str(path)!r} not found (expected under assets/mjcf)")
        self.model = mujoco.MjModel.from_xml_path(str(path))
        self.solver = solver
        self.max_iters = int(max_iters)
        self.first_iters = int(first_iters)
        self.foot_tol_m = float(foot_tol_m)
        self.head_tol_rad = float(head_tol_rad)
        self.damping = float(damping)
        self.still_speed_mps = float(still_speed_mps)
        params = gait_params or GaitParams(still_speed_mps=still_speed_mps)
        self.gait = Gait(LegGeometry.from_model(self.model), params)

        m = self.model
        self._body_ids = np.array([m.body(n).id for n in C.SEGMENTS])
        self._ankle_sites = (m.site(C.LEFT_ANKLE_SITE).id, m.site(C.RIGHT_ANKLE_SITE).id)
        self._gaze_site = m.site(C.GAZE_SITE).id
        self._chest_site = m.site(C.CHEST_SITE).id
        self._hinge_qadr = {n: int(m.jnt_qposadr[m.joint(n).id]) for n in C.HINGES}

        self.pelvis_task = mink.FrameTask(
            C.PELVIS_SITE, "site", position_cost=10.0, orientation_cost=10.0
        )
        self.foot_tasks = (
            mink.FrameTask(C.LEFT_ANKLE_SITE, "site", position_cost=1.0, orientation_cost=0.3),
            mink.FrameTask(C.RIGHT_ANKLE_SITE, "site", position_cost=1.0, orientation_cost=0.3),
        )
        self.torso_task = mink.FrameTask(
            C.CHEST_SITE, "site", position_cost=0.0, orientation_cost=0.5
        )
        self.head_task = mink.FrameTask(
            C.GAZE_SITE, "site", position_cost=0.0, orientation_cost=1.0
        )
        cost = np.zeros(m.nv)
        for name in C.HINGES:
            group = next(g for g in POSTURE_COST if g in name)
            cost[m.jnt_dofadr[m.joint(name).id]] = POSTURE_COST[group]
        self.posture_task = mink.PostureTask(m, cost=cost)
        self._tasks = [
            self.pelvis_task,
            *self.foot_tasks,
            self.torso_task,
            self.head_task,
            self.posture_task,
        ]
        self._limits = [mink.ConfigurationLimit(m)]

        self._q_stance = m.qpos0.copy()
        for name, value in STANCE_RAD.items():
            self._q_stance[self._hinge_qadr[name]] = value
        self._peds: dict[int, _PedIK] = {}

    # ------------------------------------------------------------------ public API
    def reset(self) -> None:
        """Forget every pedestrian (call at the start of an episode)."""
        self._peds.clear()

    def step(
        self,
        dt_s: float,
        pedestrians: Iterable[Any],
        groups: Sequence[Sequence[int]] = (),
    ) -> list[SegmentPoses]:
        """Pose every pedestrian for this control step.

        Args:
            dt_s: control step (s) since the last call (the gait advances by it).
            pedestrians: ``PedestrianMotion`` objects (after their ``step``), or
                ``PedestrianState`` / :class:`PedSample` values.
            groups: true social groups (``Layout.groups``): tuples of pedestrian ids.

        Returns:
            One :class:`SegmentPoses` per pedestrian, in input order.
        """
        if not (dt_s > 0.0):
            raise ConfigError(f"dt_s must be positive, got {dt_s!r}")
        samples = [as_sample(p) for p in pedestrians]
        facing = facing_targets(samples, groups, self.still_speed_mps)
        return [self.pose(dt_s, s, facing[s.id]) for s in samples]

    def pose(self, dt_s: float, sample: PedSample, facing: Facing) -> SegmentPoses:
        """Pose one pedestrian given its facing targets (what :meth:`step` does per person)."""
        ped = self._peds.get(sample.id)
        first = ped is None
        if ped is None:
            ped = _PedIK(mink.Configuration(self.model, self._q_stance))
            self._peds[sample.id] = ped
        gait = self.gait.advance(ped.gait, sample.speed, dt_s)
        body_yaw = facing.body_yaw
        cfg = ped.configuration
        q = cfg.data.qpos.copy()
        q[0:3] = (sample.xy[0], sample.xy[1], gait.pelvis_z)
        q[3:7] = (math.cos(body_yaw / 2), 0.0, 0.0, math.sin(body_yaw / 2))
        cfg.update(q)
        foot_pos = self._set_targets(sample, body_yaw, facing.head_yaw, gait, q)
        iterations = 0
        budget = self.first_iters if first else self.max_iters
        foot_err, head_err = self._errors(cfg, foot_pos, facing.head_yaw)
        while iterations < budget and (
            foot_err.max() > self.foot_tol_m or head_err > self.head_tol_rad
        ):
            v = mink.solve_ik(
                cfg, self._tasks, dt_s, self.solver, damping=self.damping, limits=self._limits
            )
            cfg.integrate_inplace(v, dt_s)
            iterations += 1
            foot_err, head_err = self._errors(cfg, foot_pos, facing.head_yaw)
        data = cfg.data
        q_now = data.qpos.copy()
        qvel = np.zeros(self.model.nv)
        if ped.q_prev is not None:
            mujoco.mj_differentiatePos(self.model, qvel, dt_s, ped.q_prev, q_now)
        ped.q_prev = q_now
        return SegmentPoses(
            id=sample.id,
            pos=data.xpos[self._body_ids].copy(),
            quat=data.xquat[self._body_ids].copy(),
            body_yaw=_yaw_of_axis(data.site_xmat[self._chest_site].reshape(3, 3)[:, 0]),
            head_yaw=_yaw_of_axis(data.site_xmat[self._gaze_site].reshape(3, 3)[:, 0]),
            qpos=q_now,
            qvel=qvel,
            body_target_yaw=float(body_yaw),
            head_target_yaw=float(facing.head_yaw),
            foot_target=foot_pos,
            foot_error_m=foot_err,
            head_error_rad=float(head_err),
            standing=gait.stand >= 1.0,
            step_m=gait.step_m,
            cadence_spm=gait.cadence_spm,
            iterations=iterations,
        )

    # ------------------------------------------------------------------ internals
    def _set_targets(
        self, sample: PedSample, body_yaw: float, head_yaw: float, gait: GaitTargets, q: np.ndarray
    ) -> np.ndarray:
        heading = mink.SO3.from_z_radians(body_yaw)
        c, s = math.cos(body_yaw), math.sin(body_yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        origin = np.array([sample.xy[0], sample.xy[1], 0.0])
        foot_pos = gait.ankle @ rot.T + origin
        self.pelvis_task.set_target(mink.SE3.from_rotation_and_translation(heading, q[0:3].copy()))
        for task, pos, toe_up in zip(self.foot_tasks, foot_pos, gait.toe_up, strict=True):
            rotation = heading @ mink.SO3.from_y_radians(-float(toe_up))
            task.set_target(mink.SE3.from_rotation_and_translation(rotation, pos))
        self.torso_task.set_target(mink.SE3.from_rotation_and_translation(heading, np.zeros(3)))
        self.head_task.set_target(
            mink.SE3.from_rotation_and_translation(mink.SO3.from_z_radians(head_yaw), np.zeros(3))
        )
        posture = self._q_stance.copy()
        posture[0:7] = q[0:7]
        for side, swing in zip(("left", "right"), gait.arm, strict=True):
            posture[self._hinge_qadr[f"{side}_shoulder_flex"]] = swing
            posture[self._hinge_qadr[f"{side}_elbow"]] += 0.5 * max(swing, 0.0)
        self.posture_task.set_target(posture)
        return foot_pos

    def _errors(
        self, cfg: mink.Configuration, foot_pos: np.ndarray, head_yaw: float
    ) -> tuple[np.ndarray, float]:
        data = cfg.data
        foot = np.array(
            [
                np.linalg.norm(data.site_xpos[sid] - foot_pos[k])
                for k, sid in enumerate(self._ankle_sites)
            ]
        )
        gaze = data.site_xmat[self._gaze_site].reshape(3, 3)[:, 0]
        target = np.array([math.cos(head_yaw), math.sin(head_yaw), 0.0])
        head = math.acos(max(-1.0, min(1.0, float(gaze @ target))))
        return foot, head

"""The composer task of one layout: room, wheelchair, scripted pedestrians.

The constructor only wires entities together; the episode state (pose of the chair,
pedestrian script time, random caster angles) is set in ``initialize_episode`` from
the layout and the environment's ``random_state``.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from dm_control import composer, mjcf
from dm_env import specs

from saatt_mj.errors import ConfigError, SimulationError
from saatt_mj.geometry import yaw_quat
from saatt_mj.physics import constants as C
from saatt_mj.physics.entities import Pedestrian, Room, Wheelchair
from saatt_mj.physics.options import PhysicsOptions
from saatt_mj.scenarios.motion import PedestrianMotion
from saatt_mj.types import Layout

CONTROL_TIMESTEP_S = 0.1
ENABLED_WHEELCHAIR_OBSERVABLES: tuple[str, ...] = ("state",)
ENABLED_PEDESTRIAN_OBSERVABLES: tuple[str, ...] = ("pose",)


def layout_structure(layout: Layout) -> tuple:
    """What must match for two layouts to share one compiled model."""
    return (
        float(layout.room_width_m),
        float(layout.room_height_m),
        tuple(round(float(p.radius_m), 6) for p in layout.pedestrians),
    )


class SocialNavTask(composer.Task):
    """Drive the wheelchair from the layout's start towards its goal among scripted people.

    Action: (left, right) wheel-speed targets (rad/s). Reward: 1 inside the goal
    tolerance, else 0. The episode never ends by itself unless ``terminate_at_goal``;
    :class:`saatt_mj.physics.MujocoWorld` decides when an evaluation episode ends.
    """

    def __init__(
        self,
        layout: Layout,
        options: PhysicsOptions | None = None,
        control_timestep_s: float = CONTROL_TIMESTEP_S,
        goal_tolerance_m: float = 0.5,
        terminate_at_goal: bool = False,
        wheelchair_radius_m: float = 0.4,
    ) -> None:
        self._options = options or PhysicsOptions()
        self._structure = layout_structure(layout)
        self._layout = layout
        self._goal_tolerance_m = float(goal_tolerance_m)
        self._terminate_at_goal = bool(terminate_at_goal)

        self._arena = Room(layout.room_width_m, layout.room_height_m)
        self._arena.mjcf_model.option.integrator = self._options.integrator
        self._wheelchair = Wheelchair(self._options)
        self._arena.add_free_entity(self._wheelchair)
        self._pedestrians: list[Pedestrian] = []
        self._poser = None  # articulated pedestrians: posed with mink every control step
        entity_cls = Pedestrian
        if self._options.articulated_pedestrians:
            from functools import partial

            from saatt_mj.pedestrians import PedestrianPoser
            from saatt_mj.pedestrians.entity import ArticulatedPedestrian

            # Limbs are posed kinematically (they cannot yield to a push), so a swinging
            # arm would strike the chair with unbounded force and tip it over: contact
            # goes through the person's 0.3 m footprint body, as for the simple one.
            entity_cls = partial(ArticulatedPedestrian, limb_collisions=False)
            self._poser = PedestrianPoser()
        for i, script in enumerate(layout.pedestrians):
            ped = entity_cls(
                name=f"pedestrian_{i}",
                radius_m=script.radius_m,
                push_force_limit_n=self._options.pedestrian_push_limit_n,
            )
            self._arena.attach(ped)
            self._pedestrians.append(ped)
        try:
            self.set_timesteps(control_timestep_s, self._options.timestep_s)
        except ValueError as exc:
            raise ConfigError(
                f"timestep_s {self._options.timestep_s!r} does not divide the control step "
                f"{control_timestep_s!r} s: {exc}"
            ) from exc
        # Per-physics-step records kept by MuJoCo itself (sensor history buffers of one
        # control step), read once per control step: no Python per physics step.
        n_sub = int(round(control_timestep_s / self._options.timestep_s))
        self._wheelchair.sensor(C.WC_SENSOR_SEAT_ACCEL).nsample = n_sub
        self._contact_sensors = []
        for i, ped in enumerate(self._pedestrians):
            self._contact_sensors.append(
                self._arena.mjcf_model.sensor.add(
                    "contact",
                    name=f"{C.CONTACT_SENSOR_PREFIX}{i}",
                    geom1=self._wheelchair.bumper,
                    # an articulated person's limbs count too: the whole subtree
                    **(
                        {"subtree2": ped.root_body}
                        if self._poser is not None
                        else {"geom2": ped.collision_geom}
                    ),
                    data="found force",
                    reduce="netforce",
                    nsample=n_sub,
                )
            )
        for name in ENABLED_WHEELCHAIR_OBSERVABLES:
            self._wheelchair.observables.get_observable(name).enabled = True
        for ped in self._pedestrians:
            for name in ENABLED_PEDESTRIAN_OBSERVABLES:
                ped.observables.get_observable(name).enabled = True

        self._control_step = 0
        self._fused = bool(self._options.fused_substeps)
        self._n_sub = n_sub
        self._contact_hist: list[tuple[int, int]] = []  # (start, n) of (n, 4) samples
        self._accel_hist = (0, 0)  # (start, n) of (n, 3) samples
        self._ref_site_id = -1
        self._ped_qpos_adr = np.zeros((0, 3), dtype=int)
        self._ped_qvel_adr = np.zeros((0, 3), dtype=int)
        self._ped_radii = np.array([p.radius_m for p in layout.pedestrians], dtype=float)
        self._bumper_radius_m = 0.0
        self._free_dof_adr = 0
        self._wheelchair_radius_m = float(wheelchair_radius_m)
        self._tip_cos = math.cos(math.radians(self._options.tip_limit_deg))
        self._motions: list[PedestrianMotion] = []
        self._pose_rows: list[list[float]] = []  # the motions' [x, y, yaw] now (m, rad)
        self._wc_ctrl_idx = np.zeros(2, dtype=int)
        self._ped_ctrl_idx = np.zeros((0, 2), dtype=int)
        n_ped = len(self._pedestrians)
        self._ped_touched = [False] * n_ped  # contact during this control step
        self._on_script = [True] * n_ped  # exactly on the script (kinematic)
        self._off_script: tuple[int, ...] = ()  # the indices not on it
        self._bumper_id = -1
        self._ped_geom_ids = np.zeros(0, dtype=int)
        self._wall_geom_ids = np.zeros(0, dtype=int)
        # Per-step caches (after_compile): plain-int indices and the raw MjData, so the
        # hooks run on Python ints and MuJoCo's own arrays, not dm_control wrappers.
        self._data = None
        self._model = None
        self._wc_ctrl_at: slice | np.ndarray = self._wc_ctrl_idx  # a slice when contiguous
        self._warning_counts = np.zeros(0, dtype=int)
        self._ped_index: list[tuple[int, ...]] = []  # qpos x/y/yaw, qvel x/y/yaw, ctrl x/y
        self._found_idx = np.zeros((0, 0), dtype=int)  # contact "found" samples per sensor
        self._wall_set: frozenset[int] = frozenset()
        self.step_ped_contact = False
        self.step_wall_contact = False
        self.step_peak_force_n = 0.0
        # Called with the raw MjData once the control step's inputs are set, just before
        # its physics runs (the bench records the states there to replay them raw).
        self.physics_start_hook = None

    # ------------------------------------------------------------------ properties
    @property
    def root_entity(self) -> Room:
        return self._arena

    @property
    def wheelchair(self) -> Wheelchair:
        return self._wheelchair

    @property
    def pedestrians(self) -> tuple[Pedestrian, ...]:
        return tuple(self._pedestrians)

    @property
    def layout(self) -> Layout:
        return self._layout

    @property
    def options(self) -> PhysicsOptions:
        return self._options

    @property
    def control_step(self) -> int:
        """Control steps taken since the episode began."""
        return self._control_step

    def set_layout(self, layout: Layout) -> None:
        """Use another layout with the same structure (room size, pedestrian count/radii)."""
        if layout_structure(layout) != self._structure:
            raise ConfigError(
                f"layout {layout.scenario}/{layout.seed} has structure {layout_structure(layout)}, "
                f"the compiled task has {self._structure}; build a new task"
            )
        self._layout = layout

    # ------------------------------------------------------------------ hooks
    @property
    def physics_steps_per_control_step(self) -> int:
        """Substeps composer runs itself: 1 when fused (the task runs the rest in C)."""
        if self._fused:
            return 1
        return super().physics_steps_per_control_step

    @property
    def wheel_ctrl_indices(self) -> np.ndarray:
        """Indices in ``data.ctrl`` of the (left, right) wheel servos (after compile)."""
        return self._wc_ctrl_idx.copy()

    @property
    def mujoco_steps_per_control_step(self) -> int:
        """MuJoCo steps per control step (control_timestep / physics_timestep)."""
        return self._n_sub

    def action_spec(self, physics) -> specs.BoundedArray:
        """(left, right) wheel-speed targets in rad/s; pedestrians are driven by the task."""
        bound = physics.bind(self._wheelchair.actuators)
        names = [a.full_identifier for a in self._wheelchair.actuators]
        return specs.BoundedArray(
            shape=(len(names),),
            dtype=np.float64,
            minimum=np.array(bound.ctrlrange[:, 0], dtype=np.float64),
            maximum=np.array(bound.ctrlrange[:, 1], dtype=np.float64),
            name="\t".join(names),
        )

    def after_compile(self, physics, random_state) -> None:
        self._bumper_id = int(physics.bind(self._wheelchair.bumper).element_id)
        self._bumper_radius_m = float(physics.model.geom_size[self._bumper_id][0])
        self._ref_site_id = int(physics.bind(self._wheelchair.ref_site).element_id)
        self._ped_qpos_adr = np.array(
            [physics.bind(p.joints).qposadr for p in self._pedestrians], dtype=int
        ).reshape(-1, 3)
        self._ped_qvel_adr = np.array(
            [physics.bind(p.joints).dofadr for p in self._pedestrians], dtype=int
        ).reshape(-1, 3)
        self._wc_ctrl_idx = np.array(
            np.ravel(physics.bind(self._wheelchair.actuators).element_id), dtype=int
        )
        first, n_wc = int(self._wc_ctrl_idx[0]), self._wc_ctrl_idx.size
        contiguous = np.array_equal(self._wc_ctrl_idx, first + np.arange(n_wc))
        self._wc_ctrl_at = slice(first, first + n_wc) if contiguous else self._wc_ctrl_idx
        self._ped_ctrl_idx = np.array(
            [np.ravel(physics.bind(p.actuators).element_id) for p in self._pedestrians], dtype=int
        ).reshape(-1, 2)
        self._contact_hist = [self._history_slot(physics, el, 4) for el in self._contact_sensors]
        self._accel_hist = self._history_slot(
            physics, self._wheelchair.sensor(C.WC_SENSOR_SEAT_ACCEL), 3
        )
        freejoint = mjcf.get_frame_freejoint(self._wheelchair.mjcf_model)
        self._free_dof_adr = int(np.ravel(physics.bind(freejoint).dofadr)[0])
        self._ped_geom_ids = np.array(
            [int(physics.bind(p.collision_geom).element_id) for p in self._pedestrians], dtype=int
        )
        walls = [self._arena.mjcf_model.find("geom", n) for n in C.ROOM_WALLS]
        self._wall_geom_ids = np.array([int(physics.bind(w).element_id) for w in walls], dtype=int)
        self._wall_set = frozenset(self._wall_geom_ids.tolist())
        self._ped_index = [
            (*map(int, qa), *map(int, va), *map(int, ca))
            for qa, va, ca in zip(
                self._ped_qpos_adr, self._ped_qvel_adr, self._ped_ctrl_idx, strict=True
            )
        ]
        self._found_idx = np.array(
            [start + 4 * np.arange(n) for start, n in self._contact_hist], dtype=int
        ).reshape(len(self._contact_hist), self._n_sub)
        self._raw_data(physics)

    @staticmethod
    def _history_slot(physics, sensor, dim: int) -> tuple[int, int]:
        """Where a sensor's samples lie in ``data.history``: (start, nsample).

        MuJoCo's per-sensor history block is [user slot, cursor, nsample times,
        nsample x dim values]; tests check this against ``mujoco.mj_readSensor``.
        """
        sid = int(physics.bind(sensor).element_id)
        model = physics.model.ptr
        adr, n = int(model.sensor_historyadr[sid]), int(model.sensor_history[sid, 0])
        if adr < 0 or n <= 0 or int(model.sensor_dim[sid]) != dim:
            raise SimulationError(f"sensor {sensor.full_identifier!r} has no history buffer")
        return adr + 2 + n, n

    def _history(self, physics, slot: tuple[int, int], dim: int) -> np.ndarray:
        start, n = slot
        return physics.data.ptr.history[start : start + n * dim].reshape(n, dim)

    def _raw_data(self, physics):
        """The raw ``mujoco.MjData`` of ``physics`` (cached; refreshed if it was replaced),
        and the warning counters as a live view (dm_control's own, as its step checks)."""
        data = physics.data.ptr
        self._data = data
        self._model = physics.model.ptr
        self._warning_counts = np.asarray(physics.data.warning.number)
        return data

    def initialize_episode(self, physics, random_state) -> None:
        opts = self._options
        x, y, theta = self._layout.start
        quat = yaw_quat(float(theta))
        self._wheelchair.set_pose(physics, position=[x, y, 0.0], quaternion=quat)
        jitter = random_state.uniform(-1.0, 1.0, size=len(self._wheelchair.caster_swivels))
        physics.bind(self._wheelchair.caster_swivels).qpos = jitter * opts.caster_jitter_rad
        # The same pedestrian motion objects as the 2D world's (scripts + behaviours).
        self._motions = [
            PedestrianMotion(s, self._wheelchair_radius_m) for s in self._layout.pedestrians
        ]
        if self._poser is not None:
            self._poser.reset()
        poses = self.pedestrian_poses()
        self._pose_rows = poses.tolist()
        for ped, pose in zip(self._pedestrians, poses, strict=True):
            ped.set_state(physics, pose, np.zeros(3))
        n_settle = int(round(opts.settle_s / physics.model.opt.timestep))
        if n_settle > 0:
            # Let the tyres take the load, then put the chair back exactly on its start.
            physics.data.ctrl[:] = 0.0
            physics.forward()
            physics.step(n_settle)
            pos, settled_quat = self._wheelchair.get_pose(physics)
            # The settled chassis pitches a little; place it so the axle midpoint (the
            # reference site, not the attachment frame) sits exactly on the start.
            physics.forward()
            ref = physics.data.site_xpos[self._ref_site_id]
            offset = np.array([ref[0] - pos[0], ref[1] - pos[1]])
            self._wheelchair.set_pose(
                physics,
                position=[x - offset[0], y - offset[1], float(pos[2])],
                quaternion=np.asarray(settled_quat),
            )
            physics.data.qvel[:] = 0.0
            physics.data.act[:] = 0.0
            physics.data.qacc_warmstart[:] = 0.0
            physics.data.time = 0.0
            physics.data.ptr.history[:] = 0.0
        self._raw_data(physics)
        self._control_step = 0
        self._ped_touched = [False] * len(self._pedestrians)
        self._on_script = [True] * len(self._pedestrians)
        self._off_script = ()
        self.step_ped_contact = False
        self.step_wall_contact = False
        self.step_peak_force_n = 0.0

    def before_step(self, physics, action, random_state) -> None:
        data = self._data
        data.ctrl[self._wc_ctrl_at] = action
        self._set_pedestrians(physics)
        if self.physics_start_hook is not None:
            self.physics_start_hook(data)
        if self._fused and self._n_sub > 1:
            # Composer runs one substep; run the other n - 1 here in C. Same stepping as
            # dm_control's (legacy) Physics.step: mj_step1 has run on the current state,
            # so finish it with mj_step2, take full steps, end with mj_step1. New MuJoCo
            # warnings are caught by failure_reason() after the control step.
            model = self._model
            mujoco.mj_step2(model, data)
            if self._n_sub > 2:
                mujoco.mj_step(model, data, self._n_sub - 2)
            mujoco.mj_step1(model, data)

    def after_step(self, physics, random_state) -> None:
        self._control_step += 1
        self.step_wall_contact = False
        data = self._data
        history = data.history
        touched = [False] * len(self._pedestrians)
        peak_n = 0.0
        if self._contact_hist:
            # One gather for every sensor's "found" samples; the sensors touched are read below.
            hit = (np.maximum.reduce(history[self._found_idx], axis=1) > 0.0).tolist()
            for j, (start, n) in enumerate(self._contact_hist):
                if hit[j]:
                    samples = history[start : start + 4 * n]
                    found = samples[0::4]
                    touched[j] = True
                    block = samples.reshape(n, 4)
                    force = np.sqrt(np.einsum("ij,ij->i", block[:, 1:], block[:, 1:]))
                    peak = float(force[found > 0.0].max())
                    peak_n = max(peak_n, peak)
        self._ped_touched = touched
        self.step_ped_contact = True in touched
        self.step_peak_force_n = peak_n
        self._scan_wall_contacts(physics)
        if self._pedestrians:
            target = self._pose_rows
            qpos, snap = data.qpos, self._options.pedestrian_snap_m
            on_script = self._on_script
            for j, index in enumerate(self._ped_index):
                ix, iy = index[0], index[1]
                err = math.hypot(qpos[ix] - target[j][0], qpos[iy] - target[j][1])
                on_script[j] = (not touched[j]) and err < snap
            off = () if False not in on_script else enumerate(on_script)
            self._off_script = tuple(j for j, on in off if not on)

    def measured_pedestrian(self, physics, index: int) -> tuple[float, float, float, float]:
        """Physical (x, y, vx, vy) of pedestrian ``index`` (m, m/s)."""
        qa, va = self._ped_qpos_adr[index], self._ped_qvel_adr[index]
        q, v = self._data.qpos, self._data.qvel
        return float(q[qa[0]]), float(q[qa[1]]), float(v[va[0]]), float(v[va[1]])

    def seat_specific_force_mean(self, physics) -> np.ndarray:
        """Seat accelerometer (m/s^2, seat frame) averaged over the last control step."""
        start, n = self._accel_hist
        # What .mean(axis=0) computes (numpy's _mean: add.reduce, then divide by the
        # count), without its Python-level bookkeeping.
        return np.add.reduce(self._data.history[start : start + n * 3].reshape(n, 3), axis=0) / n

    @property
    def on_script(self) -> np.ndarray:
        """Per pedestrian: exactly on its script now (True) or pushed off it (False)."""
        return np.array(self._on_script, dtype=bool)

    @property
    def off_script(self) -> tuple[int, ...]:
        """Indices of the pedestrians pushed off their scripts now (ascending)."""
        return self._off_script

    def get_reward(self, physics) -> float:
        return 1.0 if self.distance_to_goal(physics) < self._goal_tolerance_m else 0.0

    def should_terminate_episode(self, physics) -> bool:
        return self._terminate_at_goal and self.distance_to_goal(physics) < self._goal_tolerance_m

    def get_discount(self, physics) -> float:
        """0 at a terminal goal state (dm_env's convention: nothing follows it), else 1.

        A time-limit end keeps 1 (a truncation, not a terminal state)."""
        return 0.0 if self.should_terminate_episode(physics) else 1.0

    # ------------------------------------------------------------------ helpers
    def distance_to_goal(self, physics) -> float:
        xy = self._data.site_xpos[self._ref_site_id]
        return float(math.hypot(xy[0] - self._layout.goal[0], xy[1] - self._layout.goal[1]))

    @property
    def motions(self) -> tuple[PedestrianMotion, ...]:
        """The pedestrians' scripted/behavioural motion (as in the 2D world)."""
        return tuple(self._motions)

    def pedestrian_poses(self) -> np.ndarray:
        """Where the motions put every pedestrian now: (x, y, yaw) rows, shape (N, 3)."""
        return np.array(
            [(m.position[0], m.position[1], m.yaw()) for m in self._motions], dtype=float
        ).reshape(-1, 3)

    def _set_pedestrians(self, physics) -> None:
        """Advance the pedestrian motions and drive the bodies for the step [t_k, t_k+1].

        On the script: pose at t_k and the velocity that reaches t_k+1 exactly, walking
        drive at that velocity (no force). Pushed off it: the body keeps its physical
        state; its drive walks at the motion's velocity (while in contact it does not
        push back towards the path) and, once free, drifts back to the path
        (offset / ``pedestrian_return_s``, at most ``pedestrian_return_speed_mps``).
        The yaw joint is set to the motion's facing in both cases, never spun: the
        body is symmetric about its axis, and a spinning capsule would drag whatever
        it touches through friction.
        """
        if not self._pedestrians:
            return
        dt = self.control_timestep
        rows0 = self._pose_rows
        # Exactly the 2D world's order: each motion reacts to the wheelchair where it
        # is at the start of the step.
        data = self._data
        chair_xy = data.site_xpos[self._ref_site_id, :2].copy()
        t_s = self._control_step * dt
        body_poses = (
            self._poser.step(dt, self._motions, self._layout.groups)
            if self._poser is not None
            else []
        )
        for motion in self._motions:
            motion.step(t_s, dt, chair_xy)
        # float(): the values np.array(..., dtype=float).tolist() gives (pedestrian_poses)
        rows1 = self._pose_rows = [
            [float(m.position[0]), float(m.position[1]), float(m.yaw())] for m in self._motions
        ]
        qpos, qvel, ctrl = data.qpos, data.qvel, data.ctrl
        return_s = self._options.pedestrian_return_s
        limit = self._options.pedestrian_return_speed_mps
        changed = False
        # Python floats and ints throughout (the same IEEE operations as on numpy scalars).
        on_script, touched = self._on_script, self._ped_touched
        for j, (ix, iy, iyaw, vx_i, vy_i, vyaw_i, cx, cy) in enumerate(self._ped_index):
            x0, y0, yaw0 = rows0[j]
            vx, vy = (rows1[j][0] - x0) / dt, (rows1[j][1] - y0) / dt
            if on_script[j]:
                qx, qy, qvx, qvy = x0, y0, vx, vy
                wx, wy = vx, vy
            else:
                qx, qy, qvx, qvy = qpos[ix], qpos[iy], qvel[vx_i], qvel[vy_i]
                wx, wy = vx, vy
                if not touched[j]:  # free again: drift back to the path, gently
                    bx, by = (x0 - qx) / return_s, (y0 - qy) / return_s
                    speed = math.hypot(bx, by)
                    scale = limit / speed if speed > limit else 1.0
                    wx, wy = wx + bx * scale, wy + by * scale
            ctrl[cx] = min(max(wx, -3.0), 3.0)
            ctrl[cy] = min(max(wy, -3.0), 3.0)
            if (
                abs(qpos[ix] - qx) > 1e-9
                or abs(qpos[iy] - qy) > 1e-9
                or abs(qpos[iyaw] - yaw0) > 1e-9
                or abs(qvel[vx_i] - qvx) > 1e-12
                or abs(qvel[vy_i] - qvy) > 1e-12
                or qvel[vyaw_i] != 0.0
            ):
                qpos[ix], qpos[iy], qpos[iyaw] = qx, qy, yaw0
                qvel[vx_i], qvel[vy_i], qvel[vyaw_i] = qvx, qvy, 0.0
                changed = True
        if self._poser is not None:
            for ped, pose in zip(self._pedestrians, body_poses, strict=True):
                ped.apply(physics, pose, root_xy=False)  # posture; x, y stay with the loop
            changed = True
        if changed:  # position/velocity-dependent quantities must see the new state
            mujoco.mj_step1(self._model, data)

    def _scan_wall_contacts(self, physics) -> None:
        """Flag a bumper-wall contact at the end of the control step."""
        data = self._data
        n = data.ncon
        if n == 0 or not self._wall_geom_ids.size:
            return
        # A handful of contacts: plain Python over the (geom1, geom2) pairs.
        bumper, walls = self._bumper_id, self._wall_set
        for g0, g1 in data.contact.geom[:n].tolist():
            if g0 == bumper:
                if g1 in walls:
                    self.step_wall_contact = True
                    return
            elif g1 == bumper and g0 in walls:
                self.step_wall_contact = True
                return

    def invalid_state(self, physics) -> str | None:
        """Why the physics state cannot be trusted (NaN, MuJoCo warnings, runaway), or None.

        After a MuJoCo warning the state may have been reset by MuJoCo itself, so
        nothing measured in that step is usable.
        """
        data = self._data
        qvel, all_of = data.qvel, np.logical_and.reduce  # what ndarray.all() reduces with
        if not (all_of(np.isfinite(data.qpos)) and all_of(np.isfinite(qvel))):
            return f"physics diverged: non-finite state at t = {data.time:.3f} s"
        counts = self._warning_counts
        if any(counts.tolist()):
            names = [
                n for n, c in zip(mujoco.mjtWarning.__members__, counts, strict=False) if c > 0
            ]
            return f"MuJoCo warning(s) {names} at t = {data.time:.3f} s"
        lin = qvel[self._free_dof_adr : self._free_dof_adr + 3]
        speed = math.sqrt(float(lin @ lin))
        if speed > 20.0:
            return f"physics diverged: chassis speed {speed:.1f} m/s at t = {data.time:.3f} s"
        return None

    def tipped_over(self, physics) -> str | None:
        """A (valid) state in which the chair lies tilted beyond ``tip_limit_deg``, or None."""
        up_z = float(self._data.site_xmat[self._ref_site_id, 8])
        if up_z < self._tip_cos:
            tilt = math.degrees(math.acos(max(-1.0, min(1.0, up_z))))
            return (
                f"wheelchair tipped over: chassis tilted {tilt:.0f} deg "
                f"(limit {self._options.tip_limit_deg:.0f} deg) at t = {physics.data.time:.3f} s"
            )
        return None

    def failure_reason(self, physics) -> str | None:
        """Why the episode must end (invalid state or tipped over), or None."""
        return self.invalid_state(physics) or self.tipped_over(physics)

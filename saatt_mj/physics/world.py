"""``MujocoWorld``: the ``World`` protocol on the MuJoCo physics (dm_control composer) world."""

from __future__ import annotations

import logging

import dm_env
import mujoco
import numpy as np
from dm_control import composer
from dm_control.rl.control import PhysicsError

from saatt_mj.errors import SimulationError
from saatt_mj.geometry import quat_matrix, quat_yaw
from saatt_mj.metrics.core import rmse
from saatt_mj.params import Params
from saatt_mj.pedestrians.facing import observed_pedestrians
from saatt_mj.physics import constants as C
from saatt_mj.physics.adapter import DiffDriveAdapter
from saatt_mj.physics.entities import STATE_SENSORS, STATE_SLICES
from saatt_mj.physics.observation import PlainUpdater
from saatt_mj.physics.options import PhysicsOptions
from saatt_mj.physics.scene import build_scene
from saatt_mj.physics.task import SocialNavTask, layout_structure
from saatt_mj.scenarios.motion import PedestrianMotion
from saatt_mj.seeding import stream_seed32
from saatt_mj.types import Command, Layout, Observation, WheelchairState, WorldScene

try:  # the message of dm_control's own warning check (advance() raises the same)
    from dm_control.mujoco.engine import _INVALID_PHYSICS_STATE
except ImportError:  # moved: composer's step is used
    _INVALID_PHYSICS_STATE = None

_STATE_KEY = "wheelchair/state"
_POS, _QUAT, _VEL, _GYRO, _ACCEL = (
    STATE_SLICES[k]
    for k in ("chassis_pos", "chassis_quat", "chassis_vel", "seat_gyro", "seat_accel")
)


class _Environment(composer.Environment):
    """composer's environment with :class:`PlainUpdater` (same observations, less Python)
    and a lean ``step`` (see :meth:`advance`) where composer's own is the same work."""

    _lean = False  # set at every reset: whether advance() may replace composer's loop

    def _make_observation_updater(self):
        pad_with_initial_value = (
            self._delayed_observation_padding == composer.ObservationPadding.INITIAL_VALUE
        )
        return PlainUpdater(
            self._task.observables,
            self._task.physics_steps_per_control_step,
            self._strip_singleton_obs_buffer_dim,
            pad_with_initial_value,
        )

    def reset(self):
        timestep = super().reset()
        self._lean = _lean_stepping(self)
        physics = self._physics
        self._model_ptr, self._data_ptr = physics.model.ptr, physics.data.ptr
        self._warnings = np.asarray(physics.data.warning.number)  # a live view
        return timestep

    @property
    def lean(self) -> bool:
        """``advance`` and ``step`` skip composer's loop (one fused legacy substep, no
        substep hooks, physics errors raised): the same work in fewer Python calls."""
        return self._lean

    def advance(self, action) -> None:
        """One control step without an observation: the step hooks around composer's single
        (fused) substep, whose legacy ``Physics.step`` is run here as ``mj_step2`` +
        ``mj_step1`` with the same warning check (``PhysicsError`` on a new warning).

        Only after a reset that found the environment lean (:attr:`lean`)."""
        proxy, random_state = self._physics_proxy, self._random_state
        self._hooks.before_step(proxy, action, random_state)
        warnings = self._warnings
        before = warnings.tolist()
        mujoco.mj_step2(self._model_ptr, self._data_ptr)
        mujoco.mj_step1(self._model_ptr, self._data_ptr)
        if warnings.tolist() != before:
            _raise_new_warnings(self._physics, before, warnings.tolist())
        self._hooks.after_step(proxy, random_state)

    def step(self, action):
        """composer's ``Environment.step``; the same steps through :meth:`advance` when lean."""
        if not self._lean or self._reset_next_step:
            return super().step(action)
        self.advance(action)
        updater, task, proxy = self._observation_updater, self._task, self._physics_proxy
        updater.update()
        reward = task.get_reward(proxy)
        discount = task.get_discount(proxy)
        terminating = (
            task.should_terminate_episode(proxy) or self._physics.time() >= self._time_limit
        )
        obs = updater.get_observation()
        if not terminating:
            return dm_env.TimeStep(dm_env.StepType.MID, reward, discount, obs)
        self._reset_next_step = True
        return dm_env.TimeStep(dm_env.StepType.LAST, reward, discount, obs)


def _trivial_hook(obj, name: str, base: type) -> bool:
    """``obj``'s hook ``name`` is the base class's no-op."""
    return getattr(type(obj), name, None) is getattr(base, name)


def _lean_stepping(env: _Environment) -> bool:
    """Whether composer's step of ``env`` is exactly: step hooks, one legacy physics step
    (``mj_step2`` + ``mj_step1``) with warnings raised, nothing per substep, and a fast
    observation updater. Anything else (or dm_control internals moved) keeps composer's."""
    try:
        physics, task, hooks = env._physics, env._task, env._hooks
        substep_hooks = ("before_substep", "after_substep")
        return (
            _INVALID_PHYSICS_STATE is not None
            and env._n_sub_steps == 1
            and env._raise_exception_on_physics_error
            and physics.legacy_step
            and physics.model.opt.integrator != mujoco.mjtIntegrator.mjINT_RK4
            and isinstance(env._observation_updater, PlainUpdater)
            and env._observation_updater.fast
            and all(_trivial_hook(task, n, composer.Task) for n in substep_hooks)
            and all(
                _trivial_hook(e, n, composer.Entity)
                for e in task.root_entity.iter_entities()
                for n in substep_hooks
            )
            and not any(getattr(hooks, "_" + n).extra_hooks for n in substep_hooks)
        )
    except AttributeError:
        return False


def _raise_new_warnings(physics, before: list[int], after: list[int]) -> None:
    """What dm_control's ``Physics.check_invalid_state`` does at the end of a step."""
    new = [a > b for a, b in zip(after, before, strict=True)]
    if not any(new):
        return
    names = [n for n, f in zip(mujoco.mjtWarning.__members__, new, strict=False) if f]
    message = _INVALID_PHYSICS_STATE.format(warning_names=", ".join(names))
    if physics._warnings_cause_exception:
        raise PhysicsError(message)
    logging.warning(message)


def make_environment(
    layout: Layout,
    options: PhysicsOptions | None = None,
    seed: int | None = None,
    time_limit_s: float = float("inf"),
    **task_kwargs,
) -> composer.Environment:
    """A dm_control composer environment of ``layout`` (observations without buffer dim).

    ``task_kwargs`` go to :class:`SocialNavTask` (``control_timestep_s``,
    ``goal_tolerance_m``, ``terminate_at_goal``).
    """
    task = SocialNavTask(layout, options, **task_kwargs)
    return _Environment(
        task,
        time_limit=time_limit_s,
        random_state=seed,
        strip_singleton_obs_buffer_dim=True,
        recompile_mjcf_every_episode=False,
        raise_exception_on_physics_error=True,
    )


class MujocoWorld:
    """The physics world: a rigid-body power wheelchair driven through its wheel motors.

    ``reset(layout)`` builds (or reuses, when the room and pedestrian count match) a
    composer environment; ``step(Command)`` turns (a, omega) into wheel-speed targets
    and advances 0.1 s. The observed wheelchair state is measured (chassis frame
    sensors, seat gyro); pedestrians follow their scripts exactly as in the 2D world.
    A diverged simulation raises :class:`SimulationError` from ``step`` and is kept
    as :meth:`failure_reason`; a tipped-over chair ends the episode the same way.
    """

    name = "mujoco"

    def __init__(self, params: Params | None = None, options: PhysicsOptions | None = None) -> None:
        self.params = params or Params()
        self.options = options or PhysicsOptions()
        self._envs: dict[tuple, tuple[composer.Environment, DiffDriveAdapter]] = {}
        self._broken: list[composer.Environment] = []
        self._env: composer.Environment | None = None
        self._structure: tuple | None = None
        self._adapter: DiffDriveAdapter | None = None
        self._layout: Layout | None = None
        self._step = 0
        self._failure: str | None = None
        self._last_obs: Observation | None = None
        self._scenes: dict[tuple, tuple[WorldScene, np.ndarray]] = {}
        self._scene_ids = np.zeros(0, int)
        self._scene_data = None
        self._gravity = np.zeros(3)
        self._lean = False  # step through env.advance (see _cache_state_reader)
        self._sensordata = np.zeros(0)
        self._state_index = np.zeros(0, dtype=np.intp)
        self._reset_accumulators()

    # ------------------------------------------------------------------ access
    @property
    def env(self) -> composer.Environment:
        """The current composer environment (after ``reset``)."""
        if self._env is None:
            raise SimulationError("MujocoWorld: call reset(layout) first")
        return self._env

    @property
    def task(self) -> SocialNavTask:
        return self.env.task

    @property
    def physics(self):
        """The live ``mjcf.Physics`` (a weak proxy; do not keep it across resets)."""
        return self.env.physics

    # ------------------------------------------------------------------ protocol
    def reset(self, layout: Layout) -> Observation:
        self._layout = layout
        self._step = 0
        self._failure = None
        self._reset_accumulators()
        for broken in self._broken:
            try:
                broken.close()
            except Exception:  # noqa: BLE001
                pass
        self._broken = []
        env = self._env_for(layout)
        env.random_state.seed(stream_seed32(layout.seed, "physics"))
        try:
            timestep = env.reset()
        except Exception as exc:  # noqa: BLE001 - a broken physics must not crash the run
            self._fail(f"reset failed: {type(exc).__name__}: {exc}")
            obs = self._fallback_observation()
            self._last_obs = obs
            return obs
        self._adapter.reset()
        self._gravity = np.array(env.physics.model.ptr.opt.gravity, dtype=float)
        self._cache_state_reader(env)
        invalid = self.task.invalid_state(env.physics)
        if invalid:  # recorded; the first step raises it, the trajectory stays clean
            self._fail(f"at reset: {invalid}")
            obs = self._fallback_observation()
        else:
            obs = self._observe(np.asarray(timestep.observation[_STATE_KEY], dtype=float))
            tipped = self.task.tipped_over(env.physics)
            if tipped:
                self._fail(f"at reset: {tipped}")
        self._last_obs = obs
        return obs

    def step(self, command: Command) -> Observation:
        if self._layout is None or self._adapter is None:
            raise SimulationError("MujocoWorld: call reset(layout) before step()")
        if self._failure:
            raise SimulationError(self._failure)
        wheels = self._adapter(command)
        env = self._env
        try:
            if self._lean:  # the same control step, no observation updater or TimeStep
                env.advance(wheels)
                state = None
            else:
                state = np.asarray(env.step(wheels).observation[_STATE_KEY], dtype=float)
        except Exception as exc:  # noqa: BLE001 - PhysicsError, mujoco.FatalError, ...
            self._fail(f"physics step {self._step + 1} failed: {type(exc).__name__}: {exc}")
            raise SimulationError(self._failure) from exc
        self._step += 1
        physics = env.physics
        task = env.task
        invalid = task.invalid_state(physics)
        if invalid:  # nothing measured in this step is usable: do not return it
            self._fail(invalid)
            raise SimulationError(invalid)
        # The state observable's value, read straight from MuJoCo when lean.
        obs = self._observe(self._sensordata[self._state_index] if state is None else state)
        self._record_step(obs)
        tipped = task.tipped_over(physics)
        if tipped:  # a valid last observation; the episode ends here
            self._fail(tipped)
        self._last_obs = obs
        return obs

    def failure_reason(self) -> str | None:
        return self._failure

    def pedestrians_reacting(self) -> frozenset[int]:
        """Ids of the pedestrians reacting to the chair in the last step (yielding or
        rushing, ``PedestrianMotion.reacting``): ground truth for the metrics, never
        part of the observation. Empty before the first reset."""
        if self._env is None:
            return frozenset()
        return frozenset(m.script.id for m in self.task.motions if m.reacting)

    def episode_extras(self) -> dict[str, float]:
        """Physics-only columns of episodes.csv for the episode so far (units in names)."""
        acc = np.array(self._seat_acc) if self._seat_acc else np.zeros((0, 3))
        mag = np.linalg.norm(acc, axis=1) if len(acc) else np.zeros(0)
        dt = self.params.env.dt_s
        jerk = np.linalg.norm(np.diff(acc, axis=0), axis=1) / dt if len(acc) > 1 else np.zeros(0)
        cmd = np.array(self._cmd) if self._cmd else np.zeros((0, 2))
        ach = np.array(self._ach) if self._ach else np.zeros((0, 2))
        nan = float("nan")
        return {
            "contact_steps": float(self._contact_steps),
            "peak_contact_force_n": float(self._peak_force),
            "seat_peak_accel": float(mag.max()) if mag.size else nan,
            "seat_mean_jerk": float(jerk.mean()) if jerk.size else nan,
            "tracking_rmse_v": rmse(cmd[:, 0] - ach[:, 0]),
            "tracking_rmse_omega": rmse(cmd[:, 1] - ach[:, 1]),
            "wall_contact_steps": float(self._wall_steps),
        }

    # ------------------------------------------------------------------ recorder view
    def scene(self) -> WorldScene | None:
        """The wheelchair's and pedestrians' bodies and geoms and the static scenery
        (after ``reset``; built once per compiled room and cast, then reused)."""
        if self._env is None or self._layout is None:
            return None
        key = (self._structure, tuple(p.id for p in self._layout.pedestrians))
        cached = self._scenes.get(key)
        if cached is None:
            cached = self._scenes[key] = build_scene(self._env.physics, self.task)
        self._scene_ids = cached[1]
        self._scene_data = self._env.physics.data.ptr  # raw MjData: no wrapper per step
        return cached[0]

    def body_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions (n, 3) and (w, x, y, z) quaternions (n, 4) of the scene's bodies now."""
        data = self._scene_data
        return data.xpos[self._scene_ids], data.xquat[self._scene_ids]  # fancy indexing copies

    def contact_force_n(self) -> float | None:
        """Peak wheelchair-pedestrian normal force during the last control step (N)."""
        return float(self.task.step_peak_force_n) if self._env is not None else None

    def close(self) -> None:
        envs, self._envs = list(self._envs.values()), {}
        self._env = None
        self._structure = None
        for env, _ in envs:
            try:
                env.close()
            except Exception:  # noqa: BLE001 - closing a broken physics must not raise
                pass

    # ------------------------------------------------------------------ internals
    def _env_for(self, layout: Layout) -> composer.Environment:
        """The compiled environment for the layout's structure (built once, then reused)."""
        structure = layout_structure(layout)
        cached = self._envs.get(structure)
        if cached is None:
            env = make_environment(
                layout,
                self.options,
                control_timestep_s=self.params.env.dt_s,
                goal_tolerance_m=self.params.env.goal_tolerance_m,
                wheelchair_radius_m=self.params.env.r_wc_m,
            )
            wc = env.task.wheelchair
            adapter = DiffDriveAdapter(
                wheel_radius_m=wc.wheel_radius_m,
                track_m=wc.track_m,
                dt_s=self.params.env.dt_s,
                v_max_mps=self.params.env.v_max_mps,
                omega_max_radps=self.params.env.omega_max_radps,
                max_wheel_speed_radps=wc.max_wheel_speed_radps(env.physics),
            )
            cached = self._envs[structure] = (env, adapter)
        env, self._adapter = cached
        env.task.set_layout(layout)
        self._env, self._structure = env, structure
        return env

    def _fail(self, reason: str) -> None:
        self._failure = reason
        # A broken physics is rebuilt at the next reset so it cannot poison other episodes
        # (the object stays reachable until then for failure_reason and debugging).
        broken = self._envs.pop(self._structure, None) if self._structure else None
        if broken is not None:
            self._broken.append(broken[0])

    def _reset_accumulators(self) -> None:
        self._contact_steps = 0
        self._wall_steps = 0
        self._peak_force = 0.0
        self._seat_acc: list[np.ndarray] = []
        self._cmd: list[tuple[float, float]] = []
        self._ach: list[tuple[float, float]] = []

    def _record_step(self, obs: Observation) -> None:
        task = self.task
        self._contact_steps += int(task.step_ped_contact)
        self._wall_steps += int(task.step_wall_contact)
        self._peak_force = max(self._peak_force, task.step_peak_force_n)
        self._cmd.append((self._adapter.v_cmd, self._adapter.omega_cmd))
        self._ach.append((obs.wheelchair.v, obs.wheelchair.omega))

    def _cache_state_reader(self, env) -> None:
        """Where the ``wheelchair/state`` observable reads ``data.sensordata`` (after reset):
        the lean step reads it there itself (the same values, no updater)."""
        self._lean = isinstance(env, _Environment) and env.lean
        physics = env.physics
        model = physics.model.ptr
        wc = env.task.wheelchair
        ids = [int(physics.bind(wc.sensor(n)).element_id) for n in STATE_SENSORS]
        self._state_index = np.concatenate(
            [np.arange(model.sensor_dim[i]) + model.sensor_adr[i] for i in ids]
        ).astype(np.intp)
        self._sensordata = physics.data.ptr.sensordata  # a live view of MuJoCo's array

    def _observe(self, state: np.ndarray) -> Observation:
        """The observation from the state observable's value ``state`` (float64, see
        :data:`STATE_SLICES`) and the task's pedestrians."""
        layout = self._layout
        values = state.tolist()  # Python floats: the same numbers, cheaper to pick apart
        pos = values[_POS]
        quat = values[_QUAT]
        vel = values[_VEL]
        gyro = values[_GYRO]
        # The seat IMU samples every physics step; its mean over the control step (a
        # 10 Hz anti-aliased reading) is rotated to the world frame (seat frame =
        # chassis frame, rigidly mounted) and gravity removed. At reset: the reading.
        env = self._env
        task, physics = env.task, env.physics
        gravity = self._gravity
        specific = task.seat_specific_force_mean(physics) if self._step > 0 else state[_ACCEL]
        self._seat_acc.append(quat_matrix(quat) @ specific + gravity)
        t_s = self._step * self.params.env.dt_s
        # On the script: exactly the 2D world's pedestrian; pushed off it: the measured body.
        off_script = task.off_script
        pushed = {j: task.measured_pedestrian(physics, j) for j in off_script} if off_script else {}
        peds = observed_pedestrians(task.motions, layout.groups, pushed)
        return Observation(
            step=self._step,
            t_s=t_s,
            wheelchair=WheelchairState(
                x=pos[0],
                y=pos[1],
                theta=quat_yaw(quat),
                v=vel[0],
                omega=gyro[2],
            ),
            pedestrians=tuple(peds),
            goal=layout.goal,
            room_width_m=layout.room_width_m,
            room_height_m=layout.room_height_m,
        )

    def _fallback_observation(self) -> Observation:
        """The layout's start state, for a reset whose physics could not be built."""
        layout = self._layout
        x, y, theta = layout.start
        motions = [PedestrianMotion(s, self.params.env.r_wc_m) for s in layout.pedestrians]
        peds = observed_pedestrians(motions, layout.groups)
        return Observation(
            step=0,
            t_s=0.0,
            wheelchair=WheelchairState(float(x), float(y), float(theta), 0.0, 0.0),
            pedestrians=peds,
            goal=layout.goal,
            room_width_m=layout.room_width_m,
            room_height_m=layout.room_height_m,
        )


__all__ = ["MujocoWorld", "make_environment", "C"]

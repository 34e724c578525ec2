"""Gymnasium views of the task for reinforcement-learning users.

``gymnasium.make("saatt_mj/SocialNav-v0", scenario="C", world="mujoco")`` (registered on
``import saatt_mj``) is :class:`SocialNavEnv`: the same worlds, layouts and commands as
the evaluation (any registered world: ``mujoco``, ``2d``, ``2d-calibrated``), so a
learned policy drives exactly what SAATT and the baselines drive.

* action: two numbers in [-1, 1] (float32) scaled onto the methods' command, 0 being
  no command: linear acceleration a (-1 -> a_min = -1.5, +1 -> a_max = 1.0 m/s^2, the
  pursuit's limits) and yaw rate omega (+-1 -> +-omega_max = 1 rad/s);
  :meth:`SocialNavEnv.command` gives the mapping;
* observation (float32, everything in the chair's frame, x forward, y left):
  ``[v, omega, goal_dx, goal_dy, x / W, y / H, cos theta, sin theta]`` followed by
  ``max_pedestrians`` slots of ``[dx, dy, vx, vy, present]`` for the nearest pedestrians
  (nearest first; absent slots are zeros); m, m/s, rad/s, clipped to the space's bounds
  (positions +-(W + H), velocities +-10);
* reward per 0.1 s step: the progress towards the goal (m), minus ``collision_penalty``
  in a step where a pedestrian is within r_wc + r_ped of the chair's centre, plus
  ``goal_bonus`` on reaching the goal;
* ``terminated``: the goal is reached (within the goal tolerance) or the world failed
  (tipped over, diverged physics: ``info["failure_reason"]``); ``truncated``: after
  ``max_steps`` steps (default the evaluation's 1000 = 100 s);
* ``reset(seed=s)``: with ``layout_seed=None`` (default) each episode samples a layout of
  the scenario with a seed drawn from the env's generator, so ``seed`` fixes the sequence;
  a fixed ``layout_seed`` replays one layout. ``info["layout_seed"]`` names it.

``gymnasium.make("saatt_mj/SocialNavWheels-v0", scenario="C", layout_seed=0)`` is the raw
dm_control composer task through ``shimmy.DmControlCompatibilityV0``: wheel-speed
targets (rad/s) and the composer's observation dict (MuJoCo only); dm_env's discount 0
at the goal becomes ``terminated``.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from saatt_mj.types import Command, Layout, Observation

PED_FEATURES = 5  # dx, dy, vx, vy, present
CHAIR_FEATURES = 8
VEL_BOUND = 10.0  # m/s and rad/s: observations are clipped to the space's bounds


class SocialNavEnv(gymnasium.Env):
    """A scenario in one of the suite's worlds as a Gymnasium environment (module doc)."""

    metadata = {"render_modes": [], "render_fps": 10}

    def __init__(
        self,
        scenario: str = "C",
        world: str = "mujoco",
        layout_seed: int | None = None,
        max_pedestrians: int = 8,
        max_steps: int | None = None,
        goal_bonus: float = 10.0,
        collision_penalty: float = 1.0,
        params: dict[str, Any] | None = None,
        render_mode: str | None = None,
    ) -> None:
        from saatt_mj import registry, scenarios
        from saatt_mj.params import Params, params_from_dict

        if render_mode is not None:
            raise ValueError("SocialNavEnv renders nothing (use python -m saatt_mj.view --video)")
        self.spec_scenario = scenarios.load(scenario)
        self.params: Params = params_from_dict(params) if params else Params()
        self.world_name = world
        self._world = registry.world(world).make(self.params)
        self.layout_seed = layout_seed
        self.max_pedestrians = int(max_pedestrians)
        env = self.params.env
        self.max_steps = int(max_steps if max_steps is not None else env.max_steps)
        self.goal_bonus = float(goal_bonus)
        self.collision_penalty = float(collision_penalty)
        pursuit = self.params.pursuit
        # the command's physical range; the action space is [-1, 1]^2 mapped onto it
        self.command_low = np.array([pursuit.a_min_mps2, -env.omega_max_radps], float)
        self.command_high = np.array([pursuit.a_max_mps2, env.omega_max_radps], float)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        span = float(self.spec_scenario.width_m + self.spec_scenario.height_m)
        chair_hi = [VEL_BOUND, VEL_BOUND, span, span, 1.5, 1.5, 1.0, 1.0]
        ped_hi = [span, span, VEL_BOUND, VEL_BOUND, 1.0]
        high = np.array(chair_hi + ped_hi * self.max_pedestrians, np.float32)
        low = -high
        low[CHAIR_FEATURES + PED_FEATURES - 1 :: PED_FEATURES] = 0.0  # present flags
        low[4:6] = -0.5  # x / W, y / H (a pushed chair may leave the room a little)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.layout: Layout | None = None
        self._obs: Observation | None = None
        self._steps = 0
        self._distance = 0.0

    # ------------------------------------------------------------------ helpers
    def _vector(self, obs: Observation) -> np.ndarray:
        wc = obs.wheelchair
        c, s = math.cos(wc.theta), math.sin(wc.theta)

        def ego(dx: float, dy: float) -> tuple[float, float]:
            return c * dx + s * dy, -s * dx + c * dy

        gx, gy = ego(obs.goal[0] - wc.x, obs.goal[1] - wc.y)
        out = np.zeros(self.observation_space.shape, np.float32)
        out[:CHAIR_FEATURES] = (
            wc.v,
            wc.omega,
            gx,
            gy,
            wc.x / obs.room_width_m,
            wc.y / obs.room_height_m,
            c,
            s,
        )
        peds = sorted(obs.pedestrians, key=lambda p: math.hypot(p.x - wc.x, p.y - wc.y))
        for j, p in enumerate(peds[: self.max_pedestrians]):
            dx, dy = ego(p.x - wc.x, p.y - wc.y)
            vx, vy = ego(p.vx, p.vy)
            k = CHAIR_FEATURES + PED_FEATURES * j
            out[k : k + PED_FEATURES] = (dx, dy, vx, vy, 1.0)
        return np.clip(out, self.observation_space.low, self.observation_space.high)

    def command(self, action: Any) -> Command:
        """The world command of a normalised action in [-1, 1]^2 (clipped there)."""
        x = np.clip(np.asarray(action, float).reshape(2), -1.0, 1.0)
        scale = np.where(x < 0.0, -self.command_low, self.command_high)  # 0 -> no command
        a, omega = x * scale
        return Command(float(a), float(omega))

    def _goal_distance(self, obs: Observation) -> float:
        return math.hypot(obs.goal[0] - obs.wheelchair.x, obs.goal[1] - obs.wheelchair.y)

    def _collision(self, obs: Observation) -> bool:
        wc, r = obs.wheelchair, self.params.env.r_wc_m
        return any(math.hypot(p.x - wc.x, p.y - wc.y) < r + p.radius_m for p in obs.pedestrians)

    def _info(self, obs: Observation, failure: str | None = None) -> dict[str, Any]:
        return {
            "layout_seed": None if self.layout is None else self.layout.seed,
            "scenario": self.spec_scenario.name,
            "world": self.world_name,
            "t_s": obs.t_s,
            "distance_to_goal_m": self._goal_distance(obs),
            "collision": self._collision(obs),
            "failure_reason": failure or "",
        }

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        chosen = (options or {}).get("layout_seed", self.layout_seed)
        if chosen is None:
            chosen = int(self.np_random.integers(0, 2**31 - 1))
        self.layout = self.spec_scenario.sample(int(chosen))
        self._obs = self._world.reset(self.layout)
        self._steps = 0
        self._distance = self._goal_distance(self._obs)
        return self._vector(self._obs), self._info(self._obs)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        from saatt_mj.errors import SimulationError

        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        failure = None
        try:
            obs = self._world.step(self.command(action))
        except SimulationError as exc:
            obs, failure = self._obs, str(exc)
        failure = failure or self._world.failure_reason()
        self._steps += 1
        distance = self._goal_distance(obs)
        reward = self._distance - distance
        self._distance = distance
        collision = self._collision(obs)
        if collision:
            reward -= self.collision_penalty
        at_goal = distance < self.params.env.goal_tolerance_m
        if at_goal:
            reward += self.goal_bonus
        self._obs = obs
        terminated = bool(at_goal or failure)
        truncated = bool(not terminated and self._steps >= self.max_steps)
        return self._vector(obs), float(reward), terminated, truncated, self._info(obs, failure)

    def close(self) -> None:
        self._world.close()


def make_wheels_env(
    scenario: str = "C",
    layout_seed: int = 0,
    time_limit_s: float = 100.0,
    render_mode: str | None = None,
    **task_kwargs: Any,
) -> gymnasium.Env:
    """The composer task of one layout through shimmy (wheel-speed actions, MuJoCo only)."""
    from shimmy.dm_control_compatibility import DmControlCompatibilityV0

    from saatt_mj import scenarios
    from saatt_mj.physics.world import make_environment

    layout = scenarios.load(scenario).sample(int(layout_seed))
    task_kwargs.setdefault("terminate_at_goal", True)
    env = make_environment(layout, seed=layout_seed, time_limit_s=time_limit_s, **task_kwargs)

    class WheelsEnv(DmControlCompatibilityV0):
        """shimmy's wrapper with a close() that may be called twice (gymnasium's rule)."""

        _closed = False

        def close(self) -> None:
            if not self._closed:
                self._closed = True
                super().close()

    return WheelsEnv(env, render_mode=render_mode)

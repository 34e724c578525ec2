"""The 2D world (the paper's simulator), implementing the ``World`` protocol."""

from __future__ import annotations

from collections import deque

import numpy as np

from saatt_mj.params import EnvironmentParams
from saatt_mj.pedestrians.facing import observed_pedestrians
from saatt_mj.scenarios.motion import PedestrianMotion
from saatt_mj.types import Command, Layout, Observation, WheelchairState
from saatt_mj.world2d.kinematics import clamp_to_room, unicycle_step
from saatt_mj.world2d.response import FirstOrderResponse


class World2D:
    """Unicycle wheelchair of radius r_wc, scripted pedestrians, walls; dt = 0.1 s.

    With a ``response`` (a calibrated drive, see :mod:`saatt_mj.world2d.response`) the
    commands pass through first-order lags and a dead time before moving the chair; the
    world is then named ``2d-calibrated``.
    """

    name = "2d"

    def __init__(
        self, env: EnvironmentParams | None = None, response: FirstOrderResponse | None = None
    ) -> None:
        self.env = env or EnvironmentParams()
        self.response = response
        if response is not None:
            self.name = "2d-calibrated"
        self._pending: deque[tuple[float, float]] = deque()
        self._v_cmd = 0.0
        self._layout: Layout | None = None
        self._state = (0.0, 0.0, 0.0, 0.0, 0.0)
        self._step = 0
        self.wall_contact_steps = 0
        self.pedestrians: list[PedestrianMotion] = []

    def reset(self, layout: Layout) -> Observation:
        self._layout = layout
        x, y, theta = layout.start
        self._state = (x, y, theta, 0.0, 0.0)
        self._step = 0
        self.wall_contact_steps = 0
        self._pending.clear()
        self._v_cmd = 0.0
        self.pedestrians = [PedestrianMotion(s, self.env.r_wc_m) for s in layout.pedestrians]
        return self._observe()

    def step(self, command: Command) -> Observation:
        assert self._layout is not None, "reset() first"
        env = self.env
        x, y, theta, v, w_prev = self._state
        if self.response is None:
            x, y, theta, v, w = unicycle_step(
                x,
                y,
                theta,
                v,
                command.a,
                command.omega,
                env.dt_s,
                env.v_max_mps,
                env.omega_max_radps,
            )
        else:
            x, y, theta, v, w = self._lagged_step(x, y, theta, v, w_prev, command)
        x, y, touched = clamp_to_room(
            x, y, env.r_wc_m, self._layout.room_width_m, self._layout.room_height_m
        )
        if touched:
            self.wall_contact_steps += 1
        wheelchair_before = (self._state[0], self._state[1])
        self._state = (x, y, theta, v, w)
        for ped in self.pedestrians:
            ped.step(self._step * env.dt_s, env.dt_s, wheelchair_before)
        self._step += 1
        return self._observe()

    def _lagged_step(
        self, x: float, y: float, theta: float, v: float, w: float, command: Command
    ) -> tuple[float, float, float, float, float]:
        """The calibrated drive: commanded speed/yaw rate through delay and first-order lags."""
        env, resp = self.env, self.response
        assert resp is not None
        self._v_cmd = min(max(self._v_cmd + command.a * env.dt_s, 0.0), env.v_max_mps)
        w_cmd = min(max(command.omega, -env.omega_max_radps), env.omega_max_radps)
        self._pending.append((self._v_cmd, w_cmd))
        if len(self._pending) > resp.delay_steps:
            v_target, w_target = self._pending.popleft()
        else:
            v_target, w_target = 0.0, 0.0
        v_new = v + resp.gain(resp.tau_v_s, env.dt_s) * (v_target - v)
        w_new = w + resp.gain(resp.tau_omega_s, env.dt_s) * (w_target - w)
        # The kinematic step with a = (v_new - v) / dt reproduces v_new exactly.
        return unicycle_step(
            x,
            y,
            theta,
            v,
            (v_new - v) / env.dt_s,
            w_new,
            env.dt_s,
            env.v_max_mps,
            env.omega_max_radps,
        )

    def _observe(self) -> Observation:
        assert self._layout is not None
        t_s = self._step * self.env.dt_s
        peds = observed_pedestrians(self.pedestrians, self._layout.groups)
        x, y, theta, v, w = self._state
        return Observation(
            step=self._step,
            t_s=t_s,
            wheelchair=WheelchairState(x, y, theta, v, w),
            pedestrians=peds,
            goal=self._layout.goal,
            room_width_m=self._layout.room_width_m,
            room_height_m=self._layout.room_height_m,
        )

    def failure_reason(self) -> str | None:
        return None

    def pedestrians_reacting(self) -> frozenset[int]:
        """Ids of the pedestrians reacting to the chair in the last step (yielding or
        rushing, ``PedestrianMotion.reacting``): ground truth for the metrics, never
        part of the observation."""
        return frozenset(m.script.id for m in self.pedestrians if m.reacting)

    def episode_extras(self) -> dict[str, float]:
        return {"wall_contact_steps": float(self.wall_contact_steps)}

    def scene(self) -> None:
        """No shapes of its own: a recorder draws cylinders from the observations."""
        return None

    def body_poses(self) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros((0, 3)), np.zeros((0, 4))

    def contact_force_n(self) -> None:
        """Contacts are not simulated (the wall clamp is counted in wall_contact_steps)."""
        return None

    def close(self) -> None:
        pass

"""The 2D world (the paper's simulator), implementing the ``World`` protocol."""

from __future__ import annotations

from saatt_mj.params import EnvironmentParams
from saatt_mj.types import Command, Layout, Observation, PedestrianState, WheelchairState
from saatt_mj.world2d.kinematics import clamp_to_room, unicycle_step


class World2D:
    """Unicycle wheelchair of radius r_wc, scripted pedestrians, walls; dt = 0.1 s."""

    name = "2d"

    def __init__(self, env: EnvironmentParams | None = None) -> None:
        self.env = env or EnvironmentParams()
        self._layout: Layout | None = None
        self._state = (0.0, 0.0, 0.0, 0.0, 0.0)
        self._step = 0
        self.wall_contact_steps = 0

    def reset(self, layout: Layout) -> Observation:
        self._layout = layout
        x, y, theta = layout.start
        self._state = (x, y, theta, 0.0, 0.0)
        self._step = 0
        self.wall_contact_steps = 0
        return self._observe()

    def step(self, command: Command) -> Observation:
        assert self._layout is not None, "reset() first"
        env = self.env
        x, y, theta, v, _ = self._state
        x, y, theta, v, w = unicycle_step(
            x, y, theta, v, command.a, command.omega, env.dt_s, env.v_max_mps, env.omega_max_radps
        )
        x, y, touched = clamp_to_room(
            x, y, env.r_wc_m, self._layout.room_width_m, self._layout.room_height_m
        )
        if touched:
            self.wall_contact_steps += 1
        self._state = (x, y, theta, v, w)
        self._step += 1
        return self._observe()

    def _observe(self) -> Observation:
        assert self._layout is not None
        t_s = self._step * self.env.dt_s
        peds = []
        for script in self._layout.pedestrians:
            p, vel = script.state_at(t_s)
            peds.append(
                PedestrianState(
                    id=script.id,
                    x=float(p[0]),
                    y=float(p[1]),
                    vx=float(vel[0]),
                    vy=float(vel[1]),
                    radius_m=script.radius_m,
                    yaw=script.yaw_at(t_s),
                )
            )
        x, y, theta, v, w = self._state
        return Observation(
            step=self._step,
            t_s=t_s,
            wheelchair=WheelchairState(x, y, theta, v, w),
            pedestrians=tuple(peds),
            goal=self._layout.goal,
            room_width_m=self._layout.room_width_m,
            room_height_m=self._layout.room_height_m,
        )

    def failure_reason(self) -> str | None:
        return None

    def episode_extras(self) -> dict[str, float]:
        return {"wall_contact_steps": float(self.wall_contact_steps)}

    def close(self) -> None:
        pass

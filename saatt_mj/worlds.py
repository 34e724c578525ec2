"""Backend names -> world objects."""

from __future__ import annotations

from saatt_mj.errors import ConfigError
from saatt_mj.params import Params
from saatt_mj.types import World

BACKENDS: tuple[str, ...] = ("2d", "mujoco")


def make_world(backend: str, params: Params) -> World:
    """A fresh world for ``backend`` ("2d" or "mujoco")."""
    if backend == "2d":
        from saatt_mj.world2d import World2D

        return World2D(params.env)
    if backend == "mujoco":
        from saatt_mj.physics import MujocoWorld

        return MujocoWorld(params)
    raise ConfigError(f"unknown backend {backend!r}; valid: {list(BACKENDS)}")

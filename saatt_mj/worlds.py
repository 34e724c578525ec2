"""Backend names -> world objects."""

from __future__ import annotations

from pathlib import Path

from saatt_mj.errors import ConfigError
from saatt_mj.params import Params
from saatt_mj.paths import assets_dir
from saatt_mj.types import World

BACKENDS: tuple[str, ...] = ("2d", "mujoco", "2d-calibrated")


def calibration_path() -> Path:
    """The 2D drive response fitted to the MuJoCo wheelchair (``python -m saatt_mj.fidelity``)."""
    return assets_dir() / "mjcf" / "wheelchair" / "calibration.toml"


def make_world(backend: str, params: Params) -> World:
    """A fresh world for ``backend``: "2d", "mujoco" or "2d-calibrated"."""
    if backend == "2d":
        from saatt_mj.world2d import World2D

        return World2D(params.env)
    if backend == "2d-calibrated":
        from saatt_mj.world2d import World2D
        from saatt_mj.world2d.response import FirstOrderResponse

        return World2D(params.env, FirstOrderResponse.load(calibration_path()))
    if backend == "mujoco":
        from saatt_mj.physics import MujocoWorld, PhysicsOptions

        return MujocoWorld(
            params, PhysicsOptions(articulated_pedestrians=params.env.articulated_pedestrians)
        )
    raise ConfigError(f"unknown backend {backend!r}; valid: {list(BACKENDS)}")

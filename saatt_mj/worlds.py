"""The worlds' factories (registered in :mod:`saatt_mj.registry`) and backend lookup."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

from saatt_mj import registry
from saatt_mj.params import Params
from saatt_mj.paths import assets_dir
from saatt_mj.types import World

BACKENDS: tuple[str, ...] = tuple(registry.names("world", builtin_only=True))


def calibration_path() -> Path:
    """The 2D drive response fitted to the MuJoCo wheelchair (``python -m saatt_mj.fidelity``)."""
    return assets_dir() / "mjcf" / "wheelchair" / "calibration.toml"


def make_world(backend: str, params: Params) -> World:
    """A fresh world for ``backend`` (a registered world name: "2d", "mujoco", ...)."""
    return registry.world(backend).make(params)


def make_2d(params: Params) -> World:
    """The paper's kinematic world."""
    from saatt_mj.world2d import World2D

    return World2D(params.env)


def make_2d_calibrated(params: Params) -> World:
    """The kinematic world behind the drive response fitted to the MuJoCo wheelchair."""
    from saatt_mj.world2d import World2D
    from saatt_mj.world2d.response import FirstOrderResponse

    return World2D(params.env, FirstOrderResponse.load(calibration_path()))


def calibrated_identity() -> dict[str, Any]:
    """The fitted response: part of the ``2d-calibrated`` world's identity."""
    from saatt_mj.world2d.response import FirstOrderResponse

    return asdict(FirstOrderResponse.load(calibration_path()))


def make_mujoco(params: Params) -> World:
    """The MuJoCo physics world (articulated pedestrians per ``params.env``)."""
    from saatt_mj.physics import MujocoWorld, PhysicsOptions

    return MujocoWorld(
        params, PhysicsOptions(articulated_pedestrians=params.env.articulated_pedestrians)
    )

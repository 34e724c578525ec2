"""The MuJoCo physics world: MJCF assets, dm_control composer entities and tasks.

``MujocoWorld(params)`` implements :class:`saatt_mj.types.World` (backend "mujoco").
See docs/physics.md for the model, the units and the choices made.
"""

from saatt_mj.physics.adapter import DiffDriveAdapter
from saatt_mj.physics.entities import Pedestrian, Room, Wheelchair
from saatt_mj.physics.options import PhysicsOptions
from saatt_mj.physics.task import SocialNavTask
from saatt_mj.physics.world import MujocoWorld, make_environment

__all__ = [
    "DiffDriveAdapter",
    "MujocoWorld",
    "Pedestrian",
    "PhysicsOptions",
    "Room",
    "SocialNavTask",
    "Wheelchair",
    "make_environment",
]

"""The paper's 2D kinematic world: a 10 m x 10 m room, a disc wheelchair, disc pedestrians."""

from saatt_mj.world2d.world import World2D

__all__ = ["World2D"]

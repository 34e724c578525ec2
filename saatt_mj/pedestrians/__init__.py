"""Articulated pedestrians: gait, facing, IK posing with mink, and a composer entity.

* :class:`PedestrianPoser` solves every pedestrian's pose each control step.
* :class:`ArticulatedPedestrian` is the composer entity the pose drives.
* :func:`facing_of` gives body and head yaw without IK (for the 2D world).

See ``docs/pedestrians.md`` for how the MuJoCo world wires them in.
"""

from saatt_mj.pedestrians.facing import Facing, PedSample, as_sample, facing_of, facing_targets
from saatt_mj.pedestrians.gait import Gait, GaitParams, GaitState, LegGeometry
from saatt_mj.pedestrians.poser import PedestrianPoser, SegmentPoses


def __getattr__(name: str):
    """``ArticulatedPedestrian`` on first use (it imports dm_control; the poser does not)."""
    if name == "ArticulatedPedestrian":
        from saatt_mj.pedestrians.entity import ArticulatedPedestrian

        return ArticulatedPedestrian
    raise AttributeError(f"module 'saatt_mj.pedestrians' has no attribute {name!r}")


__all__ = [
    "ArticulatedPedestrian",
    "Facing",
    "Gait",
    "GaitParams",
    "GaitState",
    "LegGeometry",
    "PedSample",
    "PedestrianPoser",
    "SegmentPoses",
    "as_sample",
    "facing_of",
    "facing_targets",
]

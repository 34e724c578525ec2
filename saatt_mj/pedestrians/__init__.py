"""Articulated pedestrians: gait, facing, IK posing with mink, and a composer entity.

* :class:`PedestrianPoser` solves every pedestrian's pose each control step.
* :class:`ArticulatedPedestrian` is the composer entity the pose drives.
* :func:`facing_of` gives body and head yaw without IK (both worlds use it).

See ``docs/pedestrians.md`` for how the MuJoCo world wires them in. Only the facing is
imported eagerly: the poser (mink) and the entity (dm_control) load on first use, so
the 2D world does not pay for them.
"""

from importlib import import_module

from saatt_mj.pedestrians.facing import Facing, PedSample, as_sample, facing_of, facing_targets

_LAZY = {
    "ArticulatedPedestrian": "saatt_mj.pedestrians.entity",
    "Gait": "saatt_mj.pedestrians.gait",
    "GaitParams": "saatt_mj.pedestrians.gait",
    "GaitState": "saatt_mj.pedestrians.gait",
    "LegGeometry": "saatt_mj.pedestrians.gait",
    "PedestrianPoser": "saatt_mj.pedestrians.poser",
    "SegmentPoses": "saatt_mj.pedestrians.poser",
}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'saatt_mj.pedestrians' has no attribute {name!r}")


__all__ = ["Facing", "PedSample", "as_sample", "facing_of", "facing_targets", *_LAZY]

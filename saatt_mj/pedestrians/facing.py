"""Where each pedestrian's body and head face: the targets the poser solves for.

Pure geometry, no IK, so the 2D world can report the same facing as the MuJoCo world
(the poser's *measured* yaws stay within a few degrees of these targets).

* Walking (speed at least ``still_speed_mps``): body and head face the walking
  direction.
* Standing member of a true group (``Layout.groups``) with at least one other member
  present: body and head face the group centre (the mean position of the members;
  from any member that is also the direction of the other members' mean), so in a pair
  each faces the other.
* Any other standing person: the script's facing (``PedestrianScript.facing_rad``, via
  :meth:`PedestrianMotion.yaw`), so a ``back_to_back_pair`` faces away from each other.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from saatt_mj.errors import ConfigError
from saatt_mj.types import PedestrianState

STILL_SPEED_MPS = 0.05


@dataclass(frozen=True)
class PedSample:
    """One pedestrian at one control step: id, centre (m), velocity (m/s), yaw (rad)."""

    id: int
    xy: np.ndarray
    velocity: np.ndarray
    yaw: float

    @property
    def speed(self) -> float:
        return float(math.hypot(self.velocity[0], self.velocity[1]))


@dataclass(frozen=True)
class Facing:
    """Target body yaw and head yaw (rad, world frame) of one pedestrian."""

    body_yaw: float
    head_yaw: float
    in_group: bool = False


def as_sample(ped: Any) -> PedSample:
    """A :class:`PedSample` from a ``PedestrianMotion``, a ``PedestrianState`` or a PedSample.

    Raises:
        ConfigError: for any other type.
    """
    if isinstance(ped, PedSample):
        return ped
    script = getattr(ped, "script", None)
    if script is not None and hasattr(ped, "position") and callable(getattr(ped, "yaw", None)):
        return PedSample(
            int(script.id),
            np.asarray(ped.position, float)[:2].copy(),
            np.asarray(ped.velocity, float)[:2].copy(),
            float(ped.yaw()),
        )
    if all(hasattr(ped, a) for a in ("id", "x", "y", "vx", "vy", "yaw")):
        vel = np.array([float(ped.vx), float(ped.vy)])
        yaw = float(ped.yaw)
        if math.hypot(*vel) >= STILL_SPEED_MPS:
            yaw = math.atan2(vel[1], vel[0])
        return PedSample(int(ped.id), np.array([float(ped.x), float(ped.y)]), vel, yaw)
    raise ConfigError(
        f"cannot read a pedestrian from {type(ped).__name__!r}; valid: PedestrianMotion, "
        "PedestrianState, PedSample"
    )


def _toward(frm: np.ndarray, to: np.ndarray, default: float) -> float:
    d = np.asarray(to, float) - np.asarray(frm, float)
    if math.hypot(d[0], d[1]) < 1e-6:
        return default
    return math.atan2(d[1], d[0])


def facing_targets(
    peds: Iterable[Any],
    groups: Sequence[Sequence[int]] = (),
    still_speed_mps: float = STILL_SPEED_MPS,
) -> dict[int, Facing]:
    """Target body and head yaw of every pedestrian, by id (see the module docstring)."""
    samples = [as_sample(p) for p in peds]
    by_id = {s.id: s for s in samples}
    out: dict[int, Facing] = {}
    member_of: dict[int, tuple[int, ...]] = {}
    for group in groups:
        present = tuple(int(i) for i in group if int(i) in by_id)
        if len(present) >= 2:
            for i in present:
                member_of.setdefault(i, present)
    for s in samples:
        if s.speed >= still_speed_mps:
            yaw = math.atan2(s.velocity[1], s.velocity[0])
            out[s.id] = Facing(yaw, yaw, s.id in member_of)
            continue
        group = member_of.get(s.id)
        if group is None:
            out[s.id] = Facing(s.yaw, s.yaw, False)
            continue
        centre = np.mean([by_id[i].xy for i in group], axis=0)
        yaw = _toward(s.xy, centre, s.yaw)
        out[s.id] = Facing(yaw, yaw, True)
    return out


def facing_of(
    peds: Iterable[Any], groups: Sequence[Sequence[int]] = ()
) -> dict[int, tuple[float, float]]:
    """``{id: (body_yaw, head_yaw)}``: what the 2D world can put in ``PedestrianState``."""
    return {i: (f.body_yaw, f.head_yaw) for i, f in facing_targets(peds, groups).items()}


def observed_pedestrians(
    motions: Sequence[Any],
    groups: Sequence[Sequence[int]] = (),
    measured: dict[int, tuple[float, float, float, float]] | None = None,
) -> tuple[PedestrianState, ...]:
    """What a world observes of its pedestrians: each motion's position and velocity
    (or, by index, a ``measured`` (x, y, vx, vy) for a body pushed off its path), its
    radius, and the body and head yaw of :func:`facing_of`."""
    facing = facing_of(motions, groups)
    out = []
    for j, m in enumerate(motions):
        if measured is not None and j in measured:
            x, y, vx, vy = measured[j]
        else:
            x, y = float(m.position[0]), float(m.position[1])
            vx, vy = float(m.velocity[0]), float(m.velocity[1])
        body, head = facing[m.script.id]
        out.append(PedestrianState(m.script.id, x, y, vx, vy, m.script.radius_m, body, head))
    return tuple(out)

"""Where each pedestrian's body and head face: the targets the poser solves for.

Pure geometry, no IK, so the 2D world can report the same facing as the MuJoCo world
(the poser's *measured* yaws stay within a few degrees of these targets).

* Walking (speed at least ``still_speed_mps``): body and head face the walking
  direction.
* Standing member of a true group (``Layout.groups``) with at least one other member
  present: body and head face the group centre (the mean position of the members;
  from any member that is also the direction of the other members' mean), so in a pair
  each faces the other. A member standing at the centre (within ``CENTRE_TOL_M``, the
  middle one of three in a row) faces the nearest other member instead, as a person in
  the middle of a group turns to one of it: the centre gives it no direction.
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
from saatt_mj.scenarios.motion import PedestrianMotion
from saatt_mj.types import PedestrianState

STILL_SPEED_MPS = 0.05
CENTRE_TOL_M = 0.25  # a group member this close to the centre faces its nearest member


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


def _row(ped: Any) -> tuple[int, float, float, float, float, float]:
    """(id, x, y, vx, vy, yaw) of :func:`as_sample` as Python floats (the same numbers)."""
    if isinstance(ped, PedestrianMotion):  # as_sample's motion branch, without the arrays
        p, v = ped.position, ped.velocity
        return (
            int(ped.script.id), float(p[0]), float(p[1]), float(v[0]), float(v[1]),
            float(ped.yaw()),
        )  # fmt: skip
    s = as_sample(ped)
    return (
        s.id, float(s.xy[0]), float(s.xy[1]), float(s.velocity[0]), float(s.velocity[1]),
        s.yaw,
    )  # fmt: skip


def _facings(
    rows: list[tuple[int, float, float, float, float, float]],
    groups: Sequence[Sequence[int]],
    still_speed_mps: float,
) -> dict[int, tuple[float, float, bool]]:
    """``{id: (body_yaw, head_yaw, in_group)}`` of :func:`_row` rows (module docstring).

    Plain floats, the same IEEE operations as on the samples' arrays: the group centre
    is the members' sum in order (from the first) over their count, as
    ``np.mean(..., axis=0)`` adds them."""
    by_id = {r[0]: r for r in rows}
    member_of: dict[int, tuple[int, ...]] = {}
    for group in groups:
        present = tuple(int(i) for i in group if int(i) in by_id)
        if len(present) >= 2:
            for i in present:
                member_of.setdefault(i, present)
    out: dict[int, tuple[float, float, bool]] = {}
    for pid, x, y, vx, vy, yaw in rows:
        if math.hypot(vx, vy) >= still_speed_mps:
            walk = math.atan2(vy, vx)
            out[pid] = (walk, walk, pid in member_of)
            continue
        group = member_of.get(pid)
        if group is None:
            out[pid] = (yaw, yaw, False)
            continue
        cx, cy = by_id[group[0]][1:3]
        for i in group[1:]:
            cx += by_id[i][1]
            cy += by_id[i][2]
        dx, dy = cx / len(group) - x, cy / len(group) - y
        if math.hypot(dx, dy) < CENTRE_TOL_M:  # at the centre: the nearest other member
            others = [by_id[i] for i in group if i != pid]
            near = min(others, key=lambda r: math.hypot(r[1] - x, r[2] - y))
            dx, dy = near[1] - x, near[2] - y
        toward = yaw if math.hypot(dx, dy) < 1e-6 else math.atan2(dy, dx)
        out[pid] = (toward, toward, True)
    return out


def facing_targets(
    peds: Iterable[Any],
    groups: Sequence[Sequence[int]] = (),
    still_speed_mps: float = STILL_SPEED_MPS,
) -> dict[int, Facing]:
    """Target body and head yaw of every pedestrian, by id (see the module docstring)."""
    facings = _facings([_row(p) for p in peds], groups, still_speed_mps)
    return {i: Facing(*f) for i, f in facings.items()}


def facing_of(
    peds: Iterable[Any], groups: Sequence[Sequence[int]] = ()
) -> dict[int, tuple[float, float]]:
    """``{id: (body_yaw, head_yaw)}``: what the 2D world can put in ``PedestrianState``."""
    return {i: f[:2] for i, f in _facings([_row(p) for p in peds], groups, STILL_SPEED_MPS).items()}


def observed_pedestrians(
    motions: Sequence[Any],
    groups: Sequence[Sequence[int]] = (),
    measured: dict[int, tuple[float, float, float, float]] | None = None,
) -> tuple[PedestrianState, ...]:
    """What a world observes of its pedestrians: each motion's position and velocity
    (or, by index, a ``measured`` (x, y, vx, vy) for a body pushed off its path), its
    radius, and the body and head yaw of :func:`facing_of`."""
    rows = [_row(m) for m in motions]
    facing = _facings(rows, groups, STILL_SPEED_MPS)
    out = []
    for j, m in enumerate(motions):
        if measured and j in measured:
            x, y, vx, vy = measured[j]
        else:
            _, x, y, vx, vy, _ = rows[j]
        body, head, _ = facing[m.script.id]
        out.append(PedestrianState(m.script.id, x, y, vx, vy, m.script.radius_m, body, head))
    return tuple(out)

"""The vocabulary of a scenario spec and the checks of single fields.

The valid keys of each table and pedestrian kind, the behaviours and sides, the numeric
limits of pedestrian fields (shared by the validator in :mod:`saatt_mj.scenarios.spec` and
the JSON Schema in :mod:`saatt_mj.scenarios.schema`), :class:`Range` (a scalar or uniform
``[low, high]`` field) and the shape checks of one field (a table, a coordinate range
inside the room, a group's size, a waypoint list).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from saatt_mj.errors import ScenarioError
from saatt_mj.limits import (
    ANGLE_MAX_DEG,
    DELAY_MAX_S,
    MEET_SPEED_MAX_MPS,
    PED_RADIUS_MAX_M,
    PED_RADIUS_MIN_M,
    PED_SPEED_MAX_MPS,
    number,
)

_TOP_KEYS = {"name", "description", "room", "start", "goal", "pedestrians", "min_start_goal_m"}
_ROOM_KEYS = {"width_m", "height_m"}
_START_KEYS = {"x", "y", "theta"}
_GOAL_KEYS = {"x", "y"}
_PED_KEYS = {
    "standing": {"kind", "x", "y", "along", "offset_m", "facing_deg", "radius_m", "behaviour"},
    "conversing_pair": {"kind", "along", "offset_m", "spacing_m", "radius_m"},
    "back_to_back_pair": {"kind", "along", "offset_m", "spacing_m", "radius_m"},
    "conversing_group": {
        "kind",
        "size",
        "x",
        "y",
        "along",
        "offset_m",
        "circle_radius_m",
        "rotation_deg",
        "radius_m",
    },
    "walking_group": {
        "kind",
        "size",
        "spacing_m",
        "waypoints",
        "speed_mps",
        "start_delay_s",
        "radius_m",
        "behaviour",
    },
    "walkers": {"kind", "count", "speed_mps", "min_walk_m", "radius_m", "behaviour"},
    "crossing": {
        "kind",
        "along",
        "offset_m",
        "speed_mps",
        "side",
        "radius_m",
        "meet_speed_mps",
        "meet_lag_s",
        "behaviour",
    },
    "path": {"kind", "waypoints", "speed_mps", "start_delay_s", "radius_m", "behaviour"},
}
_BEHAVIOURS = {"constant_velocity", "yield", "rush"}
_SIDES = ("left", "right", "random")
_GROUP_SIZE = (2, 5)  # members of a conversing or walking group


def ped_field_limits(diagonal_m: float) -> dict[str, tuple[float, float]]:
    """[low, high] of each numeric pedestrian field in a room of this diagonal (m); the
    validator's and the JSON Schema's (scenarios/schema.py) single source."""
    return {
        "along": (0.0, 1.0),
        "offset_m": (-diagonal_m, diagonal_m),
        "speed_mps": (0.0, PED_SPEED_MAX_MPS),
        "meet_speed_mps": (0.01, MEET_SPEED_MAX_MPS),
        "meet_lag_s": (0.0, DELAY_MAX_S),
        "start_delay_s": (0.0, DELAY_MAX_S),
        "spacing_m": (0.0, diagonal_m),
        "radius_m": (PED_RADIUS_MIN_M, PED_RADIUS_MAX_M),
        "min_walk_m": (0.0, diagonal_m),
        "facing_deg": (-ANGLE_MAX_DEG, ANGLE_MAX_DEG),
        "circle_radius_m": (0.0, diagonal_m),
        "rotation_deg": (-ANGLE_MAX_DEG, ANGLE_MAX_DEG),
    }


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _pt(p: Any) -> tuple[float, float]:
    return (float(p[0]), float(p[1]))


class Range:
    """A scalar or uniform ``[low, high]`` range from a spec field.

    Both ends must be finite numbers (not strings or booleans) in
    ``[low_bound, high_bound]``; ``integer`` also refuses non-integers (``count = 2.5``).
    """

    def __init__(
        self,
        value: Any,
        field: str,
        low_bound: float | None = None,
        high_bound: float | None = None,
        integer: bool = False,
    ) -> None:
        if isinstance(value, bool) or not isinstance(value, (int, float, list)):
            kind = "an integer" if integer else "a number"
            raise ScenarioError(f"{field}: expected {kind} or [low, high], got {_shown(value)}")
        if isinstance(value, list):
            if len(value) != 2:
                raise ScenarioError(
                    f"{field}: a range must be [low, high] numbers, got {_shown(value)}"
                )
            lo, hi = (number(v, field, low_bound, high_bound, integer=integer) for v in value)
        else:
            lo = hi = number(value, field, low_bound, high_bound, integer=integer)
        if lo > hi:
            raise ScenarioError(f"{field}: range low {lo} is above high {hi}")
        self.lo, self.hi, self.field = lo, hi, field

    def sample(self, rng: np.random.Generator) -> float:
        return self.lo if self.lo == self.hi else float(rng.uniform(self.lo, self.hi))


def _group_size(value: Any, field: str, rng: np.random.Generator) -> int:
    """A group's member count: an integer (or [low, high] range of integers) in 2-5."""
    r = Range(value, field)
    lo, hi = _GROUP_SIZE
    if r.lo != int(r.lo) or r.hi != int(r.hi) or r.lo < lo or r.hi > hi:
        raise ScenarioError(f"{field}: a group has {lo} to {hi} members (integers), got {value!r}")
    return int(r.lo) if r.lo == r.hi else int(rng.integers(int(r.lo), int(r.hi) + 1))


def _waypoints(wps: Any, field: str) -> tuple[tuple[float, float], ...]:
    if (
        not isinstance(wps, list)
        or not wps
        or not all(
            isinstance(w, list)
            and len(w) == 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in w)
            for w in wps
        )
    ):
        raise ScenarioError(f"{field}: expected a list of [x, y] pairs")
    return tuple((float(w[0]), float(w[1])) for w in wps)


def _table(data: Any, field: str, keys: set[str]) -> dict[str, Any]:
    if not isinstance(data, dict):
        raise ScenarioError(f"{field}: expected a table, got {type(data).__name__}")
    unknown = sorted(set(data) - keys)
    if unknown:
        raise ScenarioError(f"{field}: unknown key(s) {unknown}; valid keys: {sorted(keys)}")
    return data


def _room_range(value: Any, field: str, limit: float, margin: float = 0.0) -> Range:
    """A coordinate range that lies inside ``[margin, limit - margin]``."""
    r = Range(value, field)
    if r.lo < margin or r.hi > limit - margin:
        raise ScenarioError(
            f"{field}: range [{r.lo:g}, {r.hi:g}] lies outside the room [{margin:g}, "
            f"{limit - margin:g}]"
        )
    return r


def _most_pedestrians(ped: dict[str, Any]) -> int:
    """Upper bound of the people one [[pedestrians]] entry places."""
    if ped["kind"] in ("conversing_pair", "back_to_back_pair"):
        return 2
    if ped["kind"] in ("conversing_group", "walking_group"):
        return _GROUP_SIZE[1]
    if ped["kind"] == "walkers":
        return int(Range(ped.get("count", 6), "count", 0, integer=True).hi)
    return 1

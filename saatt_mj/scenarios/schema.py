"""A JSON Schema (draft 2020-12) of the scenario format, generated from the validator.

Every key set, kind, behaviour, side and numeric limit comes from the validator's own
tables in :mod:`saatt_mj.scenarios.spec` (``_TOP_KEYS``, ``_PED_KEYS``,
``ped_field_limits``, ...) and :mod:`saatt_mj.limits`, so the schema cannot drift from
what ``scenarios.load`` accepts. Limits that depend on the room (a position within the
room's width, a spacing up to its diagonal) use the largest room allowed; the validator
checks the exact ones, and the placement (no overlaps, everything inside the room) that
no schema can express.

``python -m saatt_mj.scenarios schema > scenario.schema.json`` writes it;
docs/scenario.schema.json is the shipped copy (a test keeps it current). Editors that
read JSON Schemas for TOML (Taplo / "Even Better TOML") use it with a first line
``#:schema ../docs/scenario.schema.json`` in a scenario file.
"""

from __future__ import annotations

import json
import math
from typing import Any

from saatt_mj.limits import ANGLE_MAX_DEG, MAX_PEDESTRIANS, MAX_WAYPOINTS, ROOM_MAX_M, ROOM_MIN_M
from saatt_mj.names import NAME_MAX_CHARS
from saatt_mj.scenarios import spec as S

# fields each kind cannot do without (the validator's "missing" checks)
PED_REQUIRED: dict[str, tuple[str, ...]] = {
    "crossing": ("speed_mps",),
    "conversing_pair": ("spacing_m",),
    "back_to_back_pair": ("spacing_m",),
    "path": ("waypoints",),
    "conversing_group": ("circle_radius_m",),
    "walking_group": ("spacing_m", "waypoints"),
}
DESCRIPTIONS: dict[str, str] = {
    "kind": "what the pedestrian entry places",
    "x": "absolute x (m), number or [low, high]",
    "y": "absolute y (m), number or [low, high]",
    "along": "fraction of the way from start to goal (0-1)",
    "offset_m": "signed lateral offset from the start-goal segment (m, left positive)",
    "facing_deg": "facing direction (deg, counter-clockwise from +x)",
    "radius_m": "body radius (m)",
    "behaviour": "true intent: constant_velocity, yield, rush, or a list to draw one per seed",
    "spacing_m": "centre distance of the pair (m)",
    "count": "number of walkers",
    "speed_mps": "walking speed (m/s)",
    "min_walk_m": "shortest walk between a walker's two points (m)",
    "side": "the side a crossing pedestrian starts from",
    "meet_speed_mps": "wheelchair speed used to time the meeting (m/s)",
    "meet_lag_s": "how long after the wheelchair the pedestrian reaches the path point (s)",
    "waypoints": "absolute [x, y] points (m) walked in order",
    "start_delay_s": "wait before walking (s)",
    "size": "members of the group (2-5), integer or [low, high]",
    "circle_radius_m": "each member's distance from the group centre (m)",
    "rotation_deg": "turn of the circle (deg; 0: first member on the path's left normal)",
}
KIND_DESCRIPTIONS: dict[str, str] = {
    "standing": "one still person",
    "conversing_pair": "two still people face to face across the path: a true social group",
    "back_to_back_pair": "the same placement, facing away from each other: not a group",
    "walkers": "people walking back and forth between random points of the room",
    "crossing": "walks along x across the path, timed to meet the wheelchair",
    "path": "walks absolute waypoints",
    "conversing_group": "2-5 still people on a circle facing its centre: a true social group",
    "walking_group": "2-5 people walking side by side along waypoints: a true group",
}


def _number_or_range(lo: float, hi: float, integer: bool = False, what: str = "") -> dict:
    kind = "integer" if integer else "number"
    scalar = {"type": kind, "minimum": lo, "maximum": hi}
    out: dict[str, Any] = {
        "oneOf": [
            scalar,
            {"type": "array", "items": dict(scalar), "minItems": 2, "maxItems": 2},
        ]
    }
    if what:
        out["description"] = what
    return out


def scenario_schema() -> dict[str, Any]:
    """The JSON Schema (a dict) of a scenario TOML file."""
    diagonal = math.hypot(ROOM_MAX_M, ROOM_MAX_M)
    limits = S.ped_field_limits(diagonal)
    behaviours = sorted(S._BEHAVIOURS)
    behaviour = {
        "description": DESCRIPTIONS["behaviour"],
        "oneOf": [
            {"enum": behaviours},
            {"type": "array", "items": {"enum": behaviours}, "minItems": 1},
        ],
    }

    def ped_property(key: str) -> dict[str, Any]:
        what = DESCRIPTIONS.get(key, "")
        if key in limits:
            return _number_or_range(*limits[key], what=what)
        if key in ("x", "y"):
            return _number_or_range(0.0, ROOM_MAX_M, what=what)
        if key == "count":
            return _number_or_range(0, MAX_PEDESTRIANS, integer=True, what=what)
        if key == "size":
            return _number_or_range(*S._GROUP_SIZE, integer=True, what=what)
        if key == "behaviour":
            return behaviour
        if key == "side":
            return {"enum": list(S._SIDES), "description": what}
        if key == "waypoints":
            point = {
                "type": "array",
                "items": {"type": "number", "minimum": 0.0, "maximum": ROOM_MAX_M},
                "minItems": 2,
                "maxItems": 2,
            }
            return {
                "type": "array",
                "items": point,
                "minItems": 1,
                "maxItems": MAX_WAYPOINTS,
                "description": what,
            }
        raise KeyError(f"scenario schema: no rule for pedestrian field {key!r}")

    kinds = []
    for kind in sorted(S._PED_KEYS):
        props: dict[str, Any] = {"kind": {"const": kind, "description": KIND_DESCRIPTIONS[kind]}}
        for key in sorted(S._PED_KEYS[kind] - {"kind"}):
            props[key] = ped_property(key)
        kinds.append(
            {
                "title": kind,
                "description": KIND_DESCRIPTIONS[kind],
                "type": "object",
                "properties": props,
                "required": ["kind", *PED_REQUIRED.get(kind, ())],
                "additionalProperties": False,
            }
        )
    room_side = {"type": "number", "minimum": ROOM_MIN_M, "maximum": ROOM_MAX_M}
    coord = _number_or_range(0.0, ROOM_MAX_M)
    top_props: dict[str, Any] = {
        "name": {
            "type": "string",
            "pattern": f"^[A-Za-z0-9][A-Za-z0-9_-]{{0,{NAME_MAX_CHARS - 1}}}$",
            "description": "the scenario's name (part of every episode's file names)",
        },
        "description": {"type": "string"},
        "room": {
            "type": "object",
            "properties": {
                "width_m": {**room_side, "description": "room width (m)"},
                "height_m": {**room_side, "description": "room height (m)"},
            },
            "additionalProperties": False,
        },
        "start": {
            "type": "object",
            "properties": {
                "x": coord,
                "y": coord,
                "theta": {
                    "description": '"toward_goal" or a heading in degrees (or [low, high])',
                    "oneOf": [
                        {"const": "toward_goal"},
                        _number_or_range(-ANGLE_MAX_DEG, ANGLE_MAX_DEG),
                    ],
                },
            },
            "required": ["x", "y"],
            "additionalProperties": False,
        },
        "goal": {
            "type": "object",
            "properties": {"x": coord, "y": coord},
            "required": ["x", "y"],
            "additionalProperties": False,
        },
        "min_start_goal_m": _number_or_range(0.0, diagonal, what="resample until this far apart"),
        "pedestrians": {
            "type": "array",
            "maxItems": MAX_PEDESTRIANS,
            "items": {"oneOf": kinds},
            "description": "[[pedestrians]] tables, one per entry",
        },
    }
    missing = set(S._TOP_KEYS) ^ set(top_props)
    if missing:
        raise KeyError(f"scenario schema and validator disagree on top-level keys {missing}")
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "saatt_mj scenario",
        "description": (
            "A scenario TOML file of saatt_mj (tasks/*.toml). Every number may be a scalar "
            "or a [low, high] uniform range sampled per seed. Generated from the validator "
            "(saatt_mj/scenarios/schema.py); the validator also checks placement."
        ),
        "type": "object",
        "properties": top_props,
        "required": ["name", "room", "start", "goal"],
        "additionalProperties": False,
    }


def schema_json() -> str:
    """The schema as JSON text (sorted keys, two-space indent, trailing newline)."""
    return json.dumps(scenario_schema(), indent=2, sort_keys=True) + "\n"

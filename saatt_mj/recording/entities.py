"""Entity paths, colours and small column helpers shared by the recording writers.

Entity tree (docs/recording.md): ``world/...`` the 3D scene (metres, z up),
``decisions/...`` text, ``series/...`` scalars; two timelines, ``step`` and ``sim_time``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

APP_ID = "saatt_mj"
LAYOUT_FILE = "layout.rbl"
RECORDINGS_DIR = "recordings"
TIMELINES: tuple[str, str] = ("step", "sim_time")

WHEELCHAIR = "world/wheelchair"
PEDESTRIANS = "world/pedestrians"
RATIONALE = "decisions/rationale"
CHOSEN = "decisions/chosen"
HYPOTHESES = "decisions/hypotheses"
HYPOTHESIS_TABLE = "decisions/hypothesis_table"
SERIES = (
    "series/v",
    "series/v_ref",
    "series/omega",
    "series/jerk",
    "series/clearance",
    "series/contact_force",
    "series/llm_latency",
)

TRAIL_MAX_POINTS = 200
WC_HEIGHT_M = 1.0
PED_HEIGHT_M = 1.7

# Colours (RGBA).
C_WC = (40, 110, 230, 255)
C_PED = (240, 140, 40, 255)
C_INTENT = {
    "yield": (60, 180, 90, 255),
    "rush": (220, 50, 50, 255),
    "constant_velocity": (240, 140, 40, 255),
}
C_GOAL = (40, 200, 90, 160)
C_TRUE_BUBBLE = (40, 200, 90, 200)
C_DET_BUBBLE = (220, 60, 200, 220)
C_PATH = (0, 200, 220, 255)
C_FORCE = (240, 210, 0, 255)
C_DETOUR = (220, 60, 200, 255)
C_WAYPOINT = (250, 250, 250, 255)
C_TRAIL = (90, 150, 250, 255)
C_WALL = (150, 150, 160, 255)
C_FLOOR = (60, 60, 66, 255)


def episode_name(scenario: str, method: str, seed: int) -> str:
    """``<scenario>_<method>_<seed>``, the stem of an episode's files."""
    return f"{scenario}_{method}_{seed}"


def recording_path(run_dir: str | Path, scenario: str, method: str, seed: int) -> Path:
    """``DIR/recordings/<scenario>_<method>_<seed>.rrd``."""
    return Path(run_dir) / RECORDINGS_DIR / f"{episode_name(scenario, method, seed)}.rrd"


def style(archetype: Any, rows: int, **fields: Any) -> Any:
    """Columns repeating one value per row (colour, radius, label...): styling that rides
    in the entity's own chunk instead of a separate static one."""
    cols: dict[str, Any] = {}
    for key, value in fields.items():
        if key == "colors":
            cols[key] = np.full(rows, pack(value), np.uint32)
        elif isinstance(value, str):
            cols[key] = [value] * rows
        else:
            cols[key] = np.full(rows, float(value))
    return archetype.columns(**cols)


def time_index(steps: np.ndarray, times: np.ndarray) -> list[rr.TimeColumn]:
    return [
        rr.TimeColumn("step", sequence=np.asarray(steps, np.int64)),
        rr.TimeColumn("sim_time", duration=np.asarray(times, float)),
    ]


def pack(c: tuple[int, int, int, int]) -> int:
    return (c[0] << 24) | (c[1] << 16) | (c[2] << 8) | c[3]


def trail_indices(T: int, L: int) -> np.ndarray:
    """(T, L) indices: row k runs from step 0 to step k (at most L points, evenly
    subsampled), padded with k so every row has L points (zero-length segments)."""
    k = np.arange(T)[:, None]
    j = np.arange(L)[None, :]
    if L < 2:
        return np.broadcast_to(k, (T, L)).copy()
    short = np.minimum(j, k)
    long = np.rint(j * k / (L - 1)).astype(int)
    return np.where(k + 1 <= L, short, long)

"""The stated limits of every input (one place; docs/limits.md lists the same numbers).

A value outside its limit is refused where it enters, with a one-line
:class:`~saatt_mj.errors.ConfigError` that names the file, the field and the limit.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

from saatt_mj.errors import ConfigError

# Input files
TOML_MAX_BYTES = 1 << 20  # a scenario, suite or params file: at most 1 MiB

# Scenarios
ROOM_MIN_M = 1.0  # each side of the room
ROOM_MAX_M = 50.0
PED_RADIUS_MIN_M = 0.05
PED_RADIUS_MAX_M = 1.0
PED_SPEED_MAX_MPS = 3.0  # a brisk run; walking is about 1.4 m/s
MEET_SPEED_MAX_MPS = 3.0  # crossing: the wheelchair speed used to time the meeting
MAX_PEDESTRIANS = 50  # per scenario, after walkers' counts and groups are expanded
MAX_WAYPOINTS = 1000  # per path pedestrian
ANGLE_MAX_DEG = 360.0  # |start.theta|, |facing_deg|
DELAY_MAX_S = 3600.0  # start_delay_s, meet_lag_s
WHEELCHAIR_RADIUS_M = 0.4  # the chair's footprint used by the reachability check
DEFAULT_GOAL_TOLERANCE_M = 0.5  # start and goal lie further apart than this
REACH_GRID_M = 0.1  # cell size of the load-time reachability check
ASTAR_MAX_CELLS = 1_000_000  # (room width / astar.resolution_m) x (room height / ...)

# Runs (suite files and flags)
SEED_MAX = 2**32 - 1
MAX_SEEDS = 10_000  # per run
WORKERS_PER_CORE = 4  # --workers at most this times the core count


def read_toml(path: str | Path, what: str = "") -> dict[str, Any]:
    """The table in a TOML file; a one-line ConfigError for an unreadable, oversized,
    non-UTF-8 (or byte-order-marked) or malformed file. ``what`` prefixes the message."""
    p = Path(path)
    head = f"{what} {p}".strip()
    try:
        size = p.stat().st_size
        if size > TOML_MAX_BYTES:
            raise ConfigError(f"{head}: {size} bytes, more than the limit of {TOML_MAX_BYTES}")
        data = p.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{head}: cannot read: {exc.strerror or exc}") from exc
    if data.startswith(b"\xef\xbb\xbf"):
        raise ConfigError(f"{head}: starts with a byte-order mark; save it as UTF-8 without BOM")
    if data[:2] in (b"\xff\xfe", b"\xfe\xff"):
        raise ConfigError(f"{head}: is UTF-16 text; save it as UTF-8 (TOML files are UTF-8)")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise ConfigError(
            f"{head}: not UTF-8 text (byte 0x{data[exc.start]:02x} at line {line}); "
            "TOML files are UTF-8"
        ) from exc
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        reason = " ".join(str(exc).split())
        raise ConfigError(f"{head}: not valid TOML: {reason}") from exc
    except RecursionError as exc:
        raise ConfigError(f"{head}: not valid TOML: nested too deeply") from exc


def number(
    value: Any,
    field: str,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    integer: bool = False,
) -> float:
    """``value`` as a finite float in [lo, hi] (``lo_open``: lo excluded); refuses strings,
    booleans, NaN, inf, and (``integer``) non-integers. The message states the limit."""
    kind = "an integer" if integer else "a number"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{field}: expected {kind}, got {_shown(value)}")
    if integer and not isinstance(value, int):
        raise ConfigError(f"{field}: expected {kind}, got {_shown(value)}")
    try:
        f = float(value)
    except OverflowError:
        f = math.inf if value > 0 else -math.inf
    if not math.isfinite(f):
        raise ConfigError(f"{field}: must be finite, got {_shown(value)}")
    below = lo is not None and (f <= lo if lo_open else f < lo)
    above = hi is not None and f > hi
    if below or above:
        raise ConfigError(f"{field}: {_shown(value)} is outside {interval(lo, hi, lo_open)}")
    return f


def interval(lo: float | None, hi: float | None, lo_open: bool = False) -> str:
    """Text of a limit such as ``(0, 1]`` or ``[0, inf)``."""
    left = "(" if lo_open or lo is None else "["
    a = "-inf" if lo is None else f"{lo:g}"
    b = "inf" if hi is None else f"{hi:g}"
    return f"{left}{a}, {b}{']' if hi is not None else ')'}"


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."

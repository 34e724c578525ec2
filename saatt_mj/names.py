"""Names that become parts of file names: scenarios, suites, episodes.

A scenario's ``name`` is part of every file its episodes write
(``DIR/trajectories/<scenario>_<method>_<seed>.npz`` and the ``.jsonl`` / ``.rrd``
beside it), so it must be one plain file-name component. The rules (docs/limits.md):

* scenario names: 1-64 ASCII characters from ``A-Z a-z 0-9 _ -``, starting with a letter
  or digit (no ``/``, ``\\``, ``.``, NUL, newline, space or leading dot);
* suite names: the same, and also ``.`` after the first character;
* episode names (``view --episode``): the same characters, at most 160 of them.

:func:`inside` is the second line of defence: every path the run store writes must
resolve inside the run directory.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from saatt_mj.errors import ConfigError

NAME_MAX_CHARS = 64
EPISODE_NAME_MAX_CHARS = 160
_NAME_RE = re.compile(rf"[A-Za-z0-9][A-Za-z0-9_-]{{0,{NAME_MAX_CHARS - 1}}}")
_SUITE_RE = re.compile(rf"[A-Za-z0-9][A-Za-z0-9_.-]{{0,{NAME_MAX_CHARS - 1}}}")
_EPISODE_RE = re.compile(rf"[A-Za-z0-9][A-Za-z0-9_-]{{0,{EPISODE_NAME_MAX_CHARS - 1}}}")
NAME_RULE = f"1-{NAME_MAX_CHARS} characters from A-Z a-z 0-9 _ -, starting with a letter or digit"
SUITE_NAME_RULE = (
    f"1-{NAME_MAX_CHARS} characters from A-Z a-z 0-9 _ - ., starting with a letter or digit"
)
EPISODE_NAME_RULE = (
    f"1-{EPISODE_NAME_MAX_CHARS} characters from A-Z a-z 0-9 _ -, starting with a letter or digit"
)


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def is_name(value: Any) -> bool:
    """True when ``value`` is a valid scenario (or method) name."""
    return isinstance(value, str) and _NAME_RE.fullmatch(value) is not None


def check_name(value: Any, field: str = "name") -> str:
    """``value`` if it is a valid scenario name, else a :class:`ConfigError` naming ``field``."""
    if not is_name(value):
        raise ConfigError(f"{field}: must be {NAME_RULE}; got {_shown(value)}")
    return value


def check_suite_name(value: Any, field: str = "name") -> str:
    """``value`` if it is a valid suite name (dots allowed after the first character)."""
    if not isinstance(value, str) or _SUITE_RE.fullmatch(value) is None:
        raise ConfigError(f"{field}: must be {SUITE_NAME_RULE}; got {_shown(value)}")
    return value


def check_episode_name(value: Any, field: str = "episode") -> str:
    """``value`` if it is a valid episode name (``<scenario>_<method>_<seed>``)."""
    if not isinstance(value, str) or _EPISODE_RE.fullmatch(value) is None:
        raise ConfigError(f"{field}: must be {EPISODE_NAME_RULE}; got {_shown(value)}")
    return value


def inside(root: Path, path: Path) -> Path:
    """``path`` if it resolves inside ``root`` (symlinks followed), else a ConfigError."""
    base = Path(root).resolve()
    resolved = Path(path).resolve()
    if resolved != base and not resolved.is_relative_to(base):
        raise ConfigError(
            f"refusing to write {str(path)!r}: it lies outside the run directory {str(base)!r}"
        )
    return path

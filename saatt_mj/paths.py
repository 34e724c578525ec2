"""Where the data folders (assets/, tasks/, eval/) live.

From a built wheel they are packaged as ``saatt_mj/_data/<name>``; from an editable
install or a source checkout they sit at the repository root.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE_DIR = Path(__file__).resolve().parent


def data_dir(name: str) -> Path:
    """Return the folder ``name`` ("assets", "tasks" or "eval")."""
    for candidate in (_PACKAGE_DIR / "_data" / name, _PACKAGE_DIR.parent / name):
        if candidate.is_dir():
            return candidate
    from saatt_mj.errors import ModelError

    raise ModelError(f"data folder {name!r} not found next to the package ({_PACKAGE_DIR})")


def assets_dir() -> Path:
    return data_dir("assets")


def tasks_dir() -> Path:
    return data_dir("tasks")


def suites_dir() -> Path:
    return data_dir("eval")

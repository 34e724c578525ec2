"""The run directory: crash-safe writes of episodes.csv, trajectories, decisions, run.json.

Every file but episodes.csv is written to a temporary name and renamed into place; a
row is appended to episodes.csv (flush + fsync) only after the episode's other files
exist, so the csv is the ledger of finished episodes. A killed run leaves at worst a
half-written last csv line (dropped on resume) and stray ``*.tmp`` files (ignored).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from saatt_mj.errors import ConfigError
from saatt_mj.metrics import METRIC_NAMES
from saatt_mj.names import check_episode_name, check_name, inside

REQUIRED_COLUMNS: tuple[str, ...] = (
    "suite",
    "backend",
    "scenario",
    "method",
    "seed",
    *METRIC_NAMES,
)
# Columns every row of this runner has after the metrics (EpisodeResult.row()).
STANDARD_TAIL: tuple[str, ...] = ("steps", "llm_calls", "failure_reason", "wall_time_s")
ERROR_PREFIX = "error:"


def episode_name(scenario: str, method: str, seed: int | str) -> str:
    """``<scenario>_<method>_<seed>``; refuses parts that are not plain names (they become
    file names: no ``/``, ``..``, NUL, newline; see :mod:`saatt_mj.names`)."""
    check_name(scenario, "scenario")
    check_name(method, "method")
    if isinstance(seed, bool) or not re.fullmatch(r"[0-9]{1,20}", str(seed)):
        raise ConfigError(f"seed: must be a non-negative integer, got {seed!r}")
    return f"{scenario}_{method}_{int(seed)}"


def fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file and rename."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (set, tuple)):
        return list(value)
    if isinstance(value, Path):
        return str(value)
    return repr(value)


def _finite(obj: Any) -> Any:
    """NaN/inf -> None, recursively (strict JSON)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def dumps(obj: Any, indent: int | None = None) -> str:
    """Strict JSON (NaN -> null, numpy -> Python)."""
    return json.dumps(_finite(json.loads(json.dumps(obj, default=_json_default))), indent=indent)


def write_json(path: Path, obj: Any) -> None:
    atomic_write_text(path, dumps(obj, indent=2) + "\n")


def format_value(value: Any) -> str:
    """One csv cell: floats at full precision (``nan`` kept), one line for text."""
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        f = float(value)
        if math.isnan(f):
            return "nan"
        return repr(f)
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    return " | ".join(str(value).splitlines()).replace("\r", " ")


class RunStore:
    """Reads and writes one run directory."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        self.csv_path = self.root / "episodes.csv"
        self.traj_dir = self.root / "trajectories"
        self.dec_dir = self.root / "decisions"
        self.rec_dir = self.root / "recordings"
        self.run_json = self.root / "run.json"
        self.header: list[str] = []
        self._fh: io.TextIOWrapper | None = None

    # ---------------------------------------------------------------- reading
    def exists(self) -> bool:
        return self.csv_path.exists() or self.run_json.exists()

    def read_run_json(self) -> dict[str, Any] | None:
        if not self.run_json.exists():
            return None
        try:
            return json.loads(self.run_json.read_text())
        except (OSError, json.JSONDecodeError):
            return None

    def read_rows(self) -> list[dict[str, str]]:
        """The csv's complete, distinct rows (first occurrence wins)."""
        header, rows = self._parse()
        return rows

    def _parse(self) -> tuple[list[str], list[dict[str, str]]]:
        if not self.csv_path.exists():
            return [], []
        text = self.csv_path.read_bytes().decode(errors="replace")
        if not text.endswith("\n"):
            text = text[: text.rfind("\n") + 1]  # drop a half-written last line
        lines = text.splitlines()
        if not lines:
            return [], []
        header = next(csv.reader([lines[0]]))
        seen: set[tuple[str, str, str]] = set()
        rows: list[dict[str, str]] = []
        for line in lines[1:]:
            if not line.strip():
                continue
            try:
                cells = next(csv.reader([line]))
            except (csv.Error, StopIteration):
                continue
            if len(cells) != len(header):
                continue  # torn line
            row = dict(zip(header, cells, strict=True))
            key = (row.get("scenario", ""), row.get("method", ""), row.get("seed", ""))
            if key in seen:
                continue
            seen.add(key)
            rows.append(row)
        return header, rows

    def done_keys(self) -> set[tuple[str, str, int]]:
        out = set()
        for r in self.read_rows():
            try:
                out.add((r["scenario"], r["method"], int(r["seed"])))
            except (KeyError, ValueError):
                continue
        return out

    # ---------------------------------------------------------------- writing
    def prepare(self, drop_errors: bool = False) -> int:
        """Create the folders and rewrite the csv cleanly (torn lines, duplicates dropped).

        ``drop_errors`` also drops rows whose failure_reason starts with ``error:`` (so
        those episodes run again). Returns the number of rows dropped that way.
        """
        for d in (self.root, self.traj_dir, self.dec_dir):
            d.mkdir(parents=True, exist_ok=True)
        header, rows = self._parse()
        n_before = len(rows)
        if drop_errors:
            rows = [r for r in rows if not r.get("failure_reason", "").startswith(ERROR_PREFIX)]
        self.header = header or list(REQUIRED_COLUMNS) + list(STANDARD_TAIL)
        self._rewrite(rows)
        for stray in list(self.root.rglob(".*.tmp")):
            try:
                stray.unlink()
            except OSError:
                pass
        return n_before - len(rows)

    def _rewrite(self, rows: list[dict[str, Any]]) -> None:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.header)
        for r in rows:
            w.writerow(
                [
                    r.get(c, "") if isinstance(r.get(c, ""), str) else format_value(r.get(c))
                    for c in self.header
                ]
            )
        self.close()
        atomic_write_text(self.csv_path, buf.getvalue())
        fsync_dir(self.root)

    def append_row(self, row: dict[str, Any]) -> None:
        """Append one episode's row (widening the header safely if it brings new columns)."""
        new = [k for k in row if k not in self.header]
        if new:
            _, rows = self._parse()
            self.header = self.header + new
            self._rewrite(rows)
        if self._fh is None:
            self._fh = open(self.csv_path, "a", newline="")
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(
            [format_value(row.get(c)) for c in self.header]
        )
        self._fh.write(buf.getvalue())
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def write_episode_files(
        self,
        name: str,
        arrays: dict[str, np.ndarray],
        decisions: list[dict[str, Any]],
        recording_tmp: str | None = None,
    ) -> None:
        """Trajectory npz and decision log (and move the recording into place)."""
        check_episode_name(name, "episode name")
        traj, dec, rec = (
            inside(self.root, d / f"{name}{ext}")
            for d, ext in (
                (self.traj_dir, ".npz"),
                (self.dec_dir, ".jsonl"),
                (self.rec_dir, ".rrd"),
            )
        )
        buf = io.BytesIO()
        np.savez_compressed(buf, **{k: np.asarray(v) for k, v in arrays.items()})
        atomic_write_bytes(traj, buf.getvalue())
        lines = "".join(dumps(d) + "\n" for d in decisions)
        atomic_write_text(dec, lines)
        if recording_tmp:
            src = Path(recording_tmp)
            if src.exists():
                self.rec_dir.mkdir(parents=True, exist_ok=True)
                os.replace(src, inside(self.root, rec))

    def close(self) -> None:
        if self._fh is not None:
            try:
                self._fh.close()
            finally:
                self._fh = None


def read_csv_rows(path: Path) -> list[dict[str, str]]:
    """Rows of an episodes.csv (torn lines and duplicates dropped)."""
    store = RunStore(Path(path).parent)
    store.csv_path = Path(path)
    return store.read_rows()


def as_float(text: Any) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan

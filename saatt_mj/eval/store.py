"""The run directory: crash-safe writes of episodes.csv, trajectories, decisions, run.json.

Every file but episodes.csv is written to a temporary name and renamed into place; a
row is appended to episodes.csv (flush + fsync) only after the episode's other files
exist, so the csv is the ledger of finished episodes. Each row carries the hashes of its
episode's files and of its own cells (:data:`INTEGRITY_COLUMNS`), so damage is found
(:mod:`saatt_mj.eval.integrity`). A killed run leaves at worst a half-written last csv
line (dropped on resume) and stray ``*.tmp`` files (ignored). One process writes a run
directory at a time (:meth:`RunStore.lock`).
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import hashlib
import io
import json
import math
import os
import re
import shutil
from collections.abc import Collection, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from saatt_mj.episode import ERROR_PREFIX
from saatt_mj.errors import ConfigError
from saatt_mj.metrics import METRIC_NAMES
from saatt_mj.names import check_episode_name, check_name, inside

__all__ = [
    "ERROR_PREFIX",
    "INTEGRITY_COLUMNS",
    "REQUIRED_COLUMNS",
    "STANDARD_TAIL",
    "RunLocked",
    "RunStore",
    "episode_name",
]

REQUIRED_COLUMNS: tuple[str, ...] = (
    "suite",
    "backend",
    "scenario",
    "method",
    "seed",
    *METRIC_NAMES,
)
# Columns every row of this runner has after the metrics (EpisodeResult.csv_row()).
STANDARD_TAIL: tuple[str, ...] = ("steps", "llm_calls", "failure_reason", "wall_time_s")
# Columns the store adds to each row it writes: hashes of the episode's files (first 16 hex
# digits of sha256; rrd empty when no recording) and of the row's own cells.
INTEGRITY_COLUMNS: tuple[str, ...] = ("npz_sha256", "jsonl_sha256", "rrd_sha256", "row_sha256")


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


@dataclass
class CsvRow:
    """One complete line of episodes.csv: its cells by column and its line number (1-based)."""

    line: int
    cells: dict[str, str]
    raw: str

    @property
    def key(self) -> tuple[str, str, str]:
        return (
            self.cells.get("scenario", ""),
            self.cells.get("method", ""),
            self.cells.get("seed", ""),
        )


@dataclass
class ParsedCsv:
    """episodes.csv as read: the header, every complete row (duplicates kept, in file order)
    and the lines that are not rows (``(line, text)``: torn or with the wrong cell count)."""

    header: list[str]
    rows: list[CsvRow]
    broken: list[tuple[int, str]]
    torn_tail: bool = False  # a half-written last line (a killed run; not damage)


def digest(data: bytes) -> str:
    """The integrity hash of a file's bytes: the first 16 hex digits of its sha256."""
    return hashlib.sha256(data).hexdigest()[:16]


def row_digest(cells: dict[str, str]) -> str:
    """The hash of a row's own cells as written (empty cells, ``row_sha256`` and the
    machine-dependent ``wall_time_s`` left out: same seed, same hash)."""
    items = sorted(
        (k, v) for k, v in cells.items() if v != "" and k not in ("row_sha256", "wall_time_s")
    )
    return digest(json.dumps(items, separators=(",", ":")).encode())


class RunLocked(ConfigError):
    """Another process is writing the run directory."""


class RunStore:
    """Reads and writes one run directory (one writer at a time: :meth:`lock`)."""

    LOCK_FILE = "run.lock"
    REJECTED_CSV = "episodes.rejected.csv"

    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        self.csv_path = self.root / "episodes.csv"
        self.traj_dir = self.root / "trajectories"
        self.dec_dir = self.root / "decisions"
        self.rec_dir = self.root / "recordings"
        self.run_json = self.root / "run.json"
        self.header: list[str] = []
        self._fh: io.TextIOWrapper | None = None

    # ---------------------------------------------------------------- locking
    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        """Hold the run directory's exclusive lock (``run.lock``, fcntl.flock) for the block.

        Raises :class:`RunLocked` (naming the holder's pid) if another process holds it.
        The kernel releases the lock when the holder exits, however it exits.
        """
        self.root.mkdir(parents=True, exist_ok=True)
        path = self.root / self.LOCK_FILE
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
                raise RunLocked(
                    f"{self.root} is being written by another run (pid {holder}); wait for it "
                    "to finish or choose another --out"
                ) from None
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
            try:
                yield
            finally:
                os.ftruncate(fd, 0)
                fcntl.flock(fd, fcntl.LOCK_UN)
        finally:
            os.close(fd)

    # ---------------------------------------------------------------- reading
    def exists(self) -> bool:
        return self.csv_path.exists() or self.run_json.exists()

    def read_run_json(self) -> dict[str, Any] | None:
        """run.json (None if absent); a ConfigError naming the file if it is not a JSON object."""
        if not self.run_json.exists():
            return None
        try:
            data = json.loads(self.run_json.read_bytes().decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ConfigError(
                f"{self.run_json}: damaged (not UTF-8 JSON: {exc}); restore it or start a new --out"
            ) from None
        except OSError as exc:
            raise ConfigError(f"{self.run_json}: cannot read ({exc})") from None
        if not isinstance(data, dict):
            raise ConfigError(f"{self.run_json}: damaged (not a JSON object)")
        return data

    def read_rows(self) -> list[dict[str, str]]:
        """The csv's complete, distinct rows (first occurrence of an episode wins)."""
        seen: set[tuple[str, str, str]] = set()
        out = []
        for r in self.parse().rows:
            if r.key not in seen:
                seen.add(r.key)
                out.append(r.cells)
        return out

    def parse(self) -> ParsedCsv:
        """Every line of episodes.csv, sorted into rows and broken lines."""
        if not self.csv_path.exists():
            return ParsedCsv([], [], [])
        text = self.csv_path.read_bytes().decode(errors="replace")
        torn = bool(text) and not text.endswith("\n")
        if torn:
            text = text[: text.rfind("\n") + 1]  # drop a half-written last line
        lines = text.splitlines()
        if not lines:
            return ParsedCsv([], [], [], torn)
        header = next(csv.reader([lines[0]]), [])
        rows: list[CsvRow] = []
        broken: list[tuple[int, str]] = []
        for n, line in enumerate(lines[1:], start=2):
            if not line.strip():
                continue
            try:
                cells = next(csv.reader([line]))
            except (csv.Error, StopIteration):
                broken.append((n, line))
                continue
            if len(cells) != len(header):
                broken.append((n, line))
                continue
            rows.append(CsvRow(n, dict(zip(header, cells, strict=True)), line))
        return ParsedCsv(header, rows, broken, torn)

    def done_keys(self) -> set[tuple[str, str, int]]:
        out = set()
        for r in self.read_rows():
            try:
                out.add((r["scenario"], r["method"], int(r["seed"])))
            except (KeyError, ValueError):
                continue
        return out

    # ---------------------------------------------------------------- writing
    def prepare(self, drop_errors: bool = False, drop: Collection[int] = ()) -> int:
        """Create the folders and rewrite the csv cleanly: broken lines, duplicates and the
        rows on the lines ``drop`` left out (rejected rows are kept in episodes.rejected.csv).

        ``drop_errors`` also drops rows whose failure_reason starts with ``error:`` (so
        those episodes run again). Returns the number of rows dropped that way.
        """
        for d in (self.root, self.traj_dir, self.dec_dir):
            d.mkdir(parents=True, exist_ok=True)
        parsed = self.parse()
        drop = set(drop)
        kept: list[dict[str, str]] = []
        rejected = [text for _, text in parsed.broken]
        seen: set[tuple[str, str, str]] = set()
        n_errors = 0
        for r in parsed.rows:
            if r.line in drop:
                rejected.append(r.raw)
            elif r.key in seen:
                continue  # an identical duplicate (a conflicting one is in ``drop``)
            elif drop_errors and r.cells.get("failure_reason", "").startswith(ERROR_PREFIX):
                n_errors += 1
            else:
                seen.add(r.key)
                kept.append(r.cells)
        if rejected:
            self._keep_rejected(parsed.header, rejected)
        self.header = parsed.header or list(REQUIRED_COLUMNS) + list(STANDARD_TAIL)
        self._rewrite(kept)
        for stray in list(self.root.rglob(".*.tmp")):
            with contextlib.suppress(FileNotFoundError):
                stray.unlink()
        return n_errors

    def _keep_rejected(self, header: list[str], lines: list[str]) -> None:
        """Append rejected csv lines (with the header they were written under)."""
        path = self.root / self.REJECTED_CSV
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(["# header:", *header])
        with open(path, "a", newline="") as f:
            f.write(buf.getvalue() + "".join(line + "\n" for line in lines))
            f.flush()
            os.fsync(f.fileno())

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
            kept = self.read_rows()
            self.header = self.header + new
            self._rewrite(kept)
        if self._fh is None:
            self._fh = open(self.csv_path, "a", newline="")
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(
            [format_value(row.get(c)) for c in self.header]
        )
        self._fh.write(buf.getvalue())
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def write_episode(
        self,
        name: str,
        row: dict[str, Any],
        arrays: dict[str, np.ndarray],
        decisions: list[dict[str, Any]],
        recording_tmp: str | Path | None = None,
    ) -> dict[str, str]:
        """One finished episode: its files, then its row with their hashes (the commit point).

        Returns the row as written (cells as text).
        """
        hashes = self.write_episode_files(name, arrays, decisions, recording_tmp)
        cells = {k: format_value(v) for k, v in row.items()}
        cells.update(hashes)
        cells["row_sha256"] = row_digest(cells)
        self.append_row(cells)
        return cells

    def write_episode_files(
        self,
        name: str,
        arrays: dict[str, np.ndarray],
        decisions: list[dict[str, Any]],
        recording_tmp: str | Path | None = None,
    ) -> dict[str, str]:
        """Trajectory npz and decision log (and move the recording into place); returns
        their hashes (:data:`INTEGRITY_COLUMNS` but ``row_sha256``; ``rrd_sha256`` "" if none)."""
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
        npz = buf.getvalue()
        atomic_write_bytes(traj, npz)
        lines = "".join(dumps(d) + "\n" for d in decisions).encode()
        atomic_write_bytes(dec, lines)
        hashes = {"npz_sha256": digest(npz), "jsonl_sha256": digest(lines), "rrd_sha256": ""}
        if recording_tmp:
            src = Path(recording_tmp)
            if src.exists():
                hashes["rrd_sha256"] = digest(src.read_bytes())
                self.rec_dir.mkdir(parents=True, exist_ok=True)
                os.replace(src, inside(self.root, rec))
        return hashes

    def clear_partial(self, folder: Path) -> None:
        """Remove the workers' folder of unfinished recordings."""
        if folder.is_dir():
            shutil.rmtree(folder, ignore_errors=True)

    def close(self) -> None:
        if self._fh is not None:
            try:
                self._fh.close()
            finally:
                self._fh = None


def as_float(text: Any) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan

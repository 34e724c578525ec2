"""Read recordings back: validation, episode listing, and the contents of one ``.rrd``.

Uses rerun's chunk reader (``rerun.chunk.RrdReader``); nothing here writes rerun data.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from saatt_mj.errors import ConfigError, RecordingError
from saatt_mj.names import check_episode_name
from saatt_mj.recording.entities import LAYOUT_FILE, RECORDINGS_DIR


def _reader(path: Path) -> Any:
    from rerun.chunk import RrdReader

    return RrdReader(str(path))


def validate_recording(path: str | Path) -> Path:
    """Return ``path`` if it is a readable rerun recording, else raise :class:`RecordingError`.

    Catches a missing file, a folder, an empty or non-rerun file, and a truncated file
    (no footer, or a frame cut short).
    """
    p = Path(path)
    if not p.exists():
        raise RecordingError(f"recording {p} does not exist")
    if not p.is_file():
        raise RecordingError(f"recording {p} is not a file")
    if p.stat().st_size == 0:
        raise RecordingError(f"recording {p} is empty (0 bytes): not a rerun .rrd file")
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            reader = _reader(p)
            stores = reader.recordings()
        if not stores:
            raise RecordingError(f"recording {p} holds no recording store (is it a blueprint?)")
        if any("no footer" in str(w.message) for w in caught):
            raise RecordingError(f"recording {p} is truncated or corrupt: it has no footer")
        reader.store()
    except RecordingError:
        raise
    except Exception as exc:  # rerun raises RuntimeError/ValueError with its own message
        raise RecordingError(f"recording {p} is corrupt or not a rerun .rrd file: {exc}") from exc
    return p


# ------------------------------------------------------------------------------ listing
@dataclass(frozen=True)
class EpisodeEntry:
    """One recorded episode of a run directory."""

    index: int
    name: str  # <scenario>_<method>_<seed>
    path: Path
    size_bytes: int

    @property
    def scenario(self) -> str:
        return self.name.split("_", 1)[0]

    @property
    def seed(self) -> int | None:
        tail = self.name.rsplit("_", 1)[-1]
        return int(tail) if tail.isdigit() else None


def _recordings_dir(path: Path) -> Path:
    if (path / RECORDINGS_DIR).is_dir():
        return path / RECORDINGS_DIR
    return path


def _natural_key(name: str) -> list[Any]:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name)]


def list_episodes(run_dir: str | Path) -> list[EpisodeEntry]:
    """The episodes recorded in a run directory (``DIR/recordings/*.rrd``, or a folder of
    ``.rrd`` files), in natural name order, indexed from 0."""
    d = Path(run_dir)
    if not d.exists():
        raise RecordingError(f"run directory {d} does not exist")
    if not d.is_dir():
        raise RecordingError(f"{d} is not a directory")
    files = sorted(_recordings_dir(d).glob("*.rrd"), key=lambda f: _natural_key(f.stem))
    return [EpisodeEntry(i, f.stem, f, f.stat().st_size) for i, f in enumerate(files)]


def format_listing(entries: list[EpisodeEntry], run_dir: str | Path) -> str:
    """A human-readable table of the episodes of ``run_dir``."""
    if not entries:
        return f"no recordings in {run_dir} (looked for {Path(run_dir) / RECORDINGS_DIR}/*.rrd)"
    width = max(len(e.name) for e in entries)
    lines = [f"{len(entries)} recorded episode(s) in {run_dir}:"]
    lines += [
        f"  [{e.index:>3}] {e.name:<{width}}  {e.size_bytes / 1024:8.1f} KiB" for e in entries
    ]
    lines.append("open one with: python -m saatt_mj.view DIR --episode NAME_OR_INDEX")
    return "\n".join(lines)


def resolve_episode(path: str | Path, episode: str | int | None = None) -> Path:
    """The validated recording that ``path`` (a .rrd, or a run directory plus ``episode``,
    a name such as ``C_saatt_3`` or an index into :func:`list_episodes`) refers to."""
    p = Path(path)
    if p.is_dir():
        entries = list_episodes(p)
        if not entries:
            raise RecordingError(format_listing(entries, p))
        if episode is None:
            if len(entries) == 1:
                return validate_recording(entries[0].path)
            raise RecordingError(
                f"{p} holds {len(entries)} episodes; choose one with --episode NAME_OR_INDEX. "
                f"Valid names: {', '.join(e.name for e in entries)}"
            )
        key = str(episode).strip()
        if key.endswith(".rrd"):
            key = key[:-4]
        if not re.fullmatch(r"-?[0-9]+", key):
            try:  # a name, never a path: refuse "../x", "/abs", NUL, newlines up front
                check_episode_name(key, "--episode")
            except ConfigError as exc:
                raise RecordingError(str(exc)) from exc
        by_name = {e.name: e for e in entries}
        if key in by_name:
            return validate_recording(by_name[key].path)
        if re.fullmatch(r"-?\d+", key):
            i = int(key)
            if -len(entries) <= i < len(entries):
                return validate_recording(entries[i].path)
            raise RecordingError(
                f"episode index {i} is out of range: {p} holds {len(entries)} episodes "
                f"(0-{len(entries) - 1})"
            )
        raise RecordingError(
            f"no episode {key!r} in {p}; valid names: {', '.join(e.name for e in entries)}"
        )
    if episode is not None:
        raise RecordingError(f"--episode needs a run directory, but {p} is not a directory")
    return validate_recording(p)


def layout_for(recording: str | Path) -> Path | None:
    """The run's saved layout (``layout.rbl`` beside the recording), if there is one."""
    candidate = Path(recording).parent / LAYOUT_FILE
    return candidate if candidate.is_file() else None


# ------------------------------------------------------------------------------ contents
@dataclass
class EntityData:
    """Everything one entity holds: static values, and per component its temporal values
    with their ``step`` values, sorted by step (log order within a step)."""

    path: str
    static: dict[str, list[Any]] = field(default_factory=dict)
    columns: dict[str, list[Any]] = field(default_factory=dict)
    steps: dict[str, list[int]] = field(default_factory=dict)

    def rows(self, component: str) -> int:
        """How many temporal rows the entity holds for ``component``
        (e.g. ``Transform3D:translation``)."""
        return len(self.steps.get(component, []))


@dataclass
class RecordingContents:
    """A recording read back: application id, its entities, and the embedded blueprints."""

    path: Path
    application_id: str
    recording_id: str
    entities: dict[str, EntityData]
    blueprint_count: int

    def entity(self, path: str) -> EntityData:
        key = path if path.startswith("/") else f"/{path}"
        if key not in self.entities:
            raise KeyError(f"no entity {key} in {self.path}; entities: {sorted(self.entities)}")
        return self.entities[key]

    def texts(self, path: str) -> list[str]:
        """The TextLog texts of an entity, in step order (empty if it has none)."""
        key = path if path.startswith("/") else f"/{path}"
        if key not in self.entities:
            return []
        col = self.entities[key].columns.get("TextLog:text", [])
        return [v[0] if isinstance(v, list) and v else v for v in col]


def read_recording(path: str | Path) -> RecordingContents:
    """Read every chunk of a recording into plain Python values (small recordings only)."""
    p = validate_recording(path)
    reader = _reader(p)
    store_entry = reader.recordings()[0]
    entities: dict[str, EntityData] = {}
    temporal: dict[str, dict[str, list[tuple[int, int, Any]]]] = {}
    for chunk in reader.store().stream().to_chunks():
        ent = str(chunk.entity_path)
        data = entities.setdefault(ent, EntityData(ent))
        batch = chunk.to_record_batch().to_pydict()
        comps = {k: v for k, v in batch.items() if ":" in k}
        if chunk.is_static:
            data.static.update(comps)
            continue
        steps = batch.get("step")
        if steps is None:
            continue
        for k, values in comps.items():
            rows = temporal.setdefault(ent, {}).setdefault(k, [])
            rows.extend(
                (int(s), len(rows) + i, v)
                for i, (s, v) in enumerate(zip(steps, values, strict=True))
            )
    for ent, comps in temporal.items():
        for k, rows in comps.items():
            rows.sort(key=lambda r: (r[0], r[1]))
            entities[ent].steps[k] = [r[0] for r in rows]
            entities[ent].columns[k] = [r[2] for r in rows]
    return RecordingContents(
        path=p,
        application_id=str(store_entry.application_id),
        recording_id=str(store_entry.recording_id),
        entities=entities,
        blueprint_count=len(reader.blueprints()),
    )

"""Is a run directory what its ledger says? Resume checks and damage detection.

:func:`check_resume` compares a directory's run.json with the configuration of a new run.
:func:`audit_run` checks each row of episodes.csv against the run's configuration and its
episode's files: broken lines, rows outside the configuration, values that are not what
the runner writes (``success = "abc"``), conflicting duplicates, an edited row (its
``row_sha256``), and missing or changed ``.npz`` / ``.jsonl`` / ``.rrd`` files (their
hashes in the row; rows of older runs without hashes get structural checks). ``--resume``
runs the damaged episodes again (their rows are kept in episodes.rejected.csv);
``--report-only`` refuses a damaged directory with the list.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from saatt_mj.episode import ERROR_PREFIX
from saatt_mj.errors import ConfigError
from saatt_mj.eval.store import CsvRow, RunStore, digest, row_digest
from saatt_mj.metrics import METRIC_NAMES


@dataclass
class Audit:
    """Problems found (one line each) and the csv lines whose rows must not be kept."""

    problems: list[str] = field(default_factory=list)
    rejected_rows: set[int] = field(default_factory=set)

    def reject(self, row: CsvRow, why: str) -> None:
        self.problems.append(f"episodes.csv line {row.line} ({'/'.join(row.key)}): {why}")
        self.rejected_rows.add(row.line)


@dataclass(frozen=True)
class Expected:
    """What a run's rows must be: suite, backend, the episode keys, whether it recorded."""

    suite: str
    backend: str
    keys: frozenset[tuple[str, str, str]]
    record: bool

    @classmethod
    def of_config(cls, cfg: Any) -> Expected:
        return cls(
            cfg.suite,
            cfg.backend,
            frozenset((sc, m, str(s)) for sc, m, s in cfg.episodes()),
            bool(cfg.record),
        )

    @classmethod
    def of_run_json(cls, meta: dict[str, Any], where: Path) -> Expected:
        try:
            ident = meta["identity"]
            names = [sc["name"] for sc in ident["scenarios"]]
            keys = frozenset(
                (sc, m, str(int(s)))
                for s in ident["seeds"]
                for sc in names
                for m in ident["methods"]
            )
            return cls(
                str(ident["suite"]), str(ident["backend"]), keys, bool(meta.get("recordings"))
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"{where}: damaged (field 'identity': {exc!r})") from None


def _config_diff(old: dict[str, Any], new: dict[str, Any], prefix: str = "") -> list[str]:
    out = []
    for k in sorted(set(old) | set(new)):
        a, b = old.get(k), new.get(k)
        if isinstance(a, dict) and isinstance(b, dict):
            out.extend(_config_diff(a, b, f"{prefix}{k}."))
        elif a != b:
            sa, sb = repr(a), repr(b)
            if len(sa) > 60:
                sa = sa[:57] + "..."
            if len(sb) > 60:
                sb = sb[:57] + "..."
            out.append(f"{prefix}{k}: {sa} -> {sb}")
    return out


def check_resume(store: RunStore, cfg: Any, resume: bool) -> dict[str, Any] | None:
    """The old run.json when ``cfg`` resumes the run in ``store`` (None: start afresh).

    Raises ConfigError when the directory holds a run and ``resume`` is not set, when its
    run.json is missing or damaged, or when its configuration differs from ``cfg``.
    """
    parsed = store.parse()
    if not parsed.rows and not parsed.broken:
        return None  # nothing finished there (e.g. a run that failed to start): start afresh
    if not resume:
        raise ConfigError(
            f"{store.root} already holds a run; pass --resume to finish it, or choose another --out"
        )
    old = store.read_run_json()
    if old is None:
        raise ConfigError(
            f"--resume: {store.root} has episodes.csv but no run.json; "
            "cannot check its configuration"
        )
    if old.get("config_hash") != cfg.config_hash():
        diff = _config_diff(old.get("identity", {}), cfg.identity())
        detail = (
            "; ".join(diff[:8]) + ("; ..." if len(diff) > 8 else "")
            if diff
            else "unknown difference"
        )
        raise ConfigError(
            f"--resume refused: {store.root} was made with a different configuration "
            f"(hash {old.get('config_hash')} vs {cfg.config_hash()}): {detail}. "
            "Resume with the original settings or use a new --out directory."
        )
    return old


def audit_run(store: RunStore, cfg: Any = None, *, record: bool | None = None) -> Audit:
    """Check every row of ``store`` against ``cfg`` (None: the run's own run.json)."""
    if cfg is not None:
        expected = Expected.of_config(cfg)
    else:
        meta = store.read_run_json()
        if meta is None:
            raise ConfigError(f"{store.run_json}: missing; cannot check the run's rows")
        expected = Expected.of_run_json(meta, store.run_json)
    if record is not None:
        expected = Expected(expected.suite, expected.backend, expected.keys, bool(record))
    parsed = store.parse()
    audit = Audit()
    for line, text in parsed.broken:
        audit.problems.append(f"episodes.csv line {line}: not a complete row: {text[:60]!r}")
    first: dict[tuple[str, str, str], CsvRow] = {}
    for row in parsed.rows:
        why = _row_problem(row, expected) or _files_problem(store, row, expected)
        if why:
            audit.reject(row, why)
            continue
        kept = first.get(row.key)
        if kept is None:
            first[row.key] = row
        elif _comparable(kept.cells) != _comparable(row.cells):
            audit.reject(row, f"conflicting duplicate of line {kept.line} (the first is kept)")
        else:
            audit.problems.append(
                f"episodes.csv line {row.line} ({'/'.join(row.key)}): duplicate of line {kept.line}"
            )
    return audit


def _comparable(cells: dict[str, str]) -> dict[str, str]:
    return {k: v for k, v in cells.items() if v != ""}


_BINARY = {"success"}


def _row_problem(row: CsvRow, exp: Expected) -> str:
    c = row.cells
    if row.key not in exp.keys:
        return "not an episode of this run's configuration"
    if c.get("suite") != exp.suite or c.get("backend") != exp.backend:
        return f"suite/backend {c.get('suite')!r}/{c.get('backend')!r} are not this run's"
    is_error = c.get("failure_reason", "").startswith(ERROR_PREFIX)
    for name in METRIC_NAMES:
        text = c.get(name, "")
        if is_error and text == "":
            continue  # an episode whose metrics raised
        try:
            value = float(text)
        except ValueError:
            return f"{name} = {text!r} is not a number"
        if name in _BINARY and value not in (0.0, 1.0):
            return f"{name} = {text!r} is not 0 or 1"
    for name in ("steps", "llm_calls"):
        if name in c and not c[name].isdigit():
            return f"{name} = {c[name]!r} is not a count"
    stored = c.get("row_sha256", "")
    if stored and stored != row_digest(c):
        return "the row was changed after it was written (row_sha256 does not match)"
    return ""


def _files_problem(store: RunStore, row: CsvRow, exp: Expected) -> str:
    name = "_".join(row.key)
    c = row.cells
    checks = [
        (store.traj_dir / f"{name}.npz", c.get("npz_sha256", "")),
        (store.dec_dir / f"{name}.jsonl", c.get("jsonl_sha256", "")),
    ]
    rrd = store.rec_dir / f"{name}.rrd"
    if c.get("rrd_sha256", ""):
        checks.append((rrd, c["rrd_sha256"]))
    for path, want in checks:
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            return f"{path.relative_to(store.root)} is missing"
        except OSError as exc:
            return f"{path.relative_to(store.root)} cannot be read ({exc})"
        if want and digest(data) != want:
            return f"{path.relative_to(store.root)} was changed or truncated (hash mismatch)"
    if "npz_sha256" not in c or not c["npz_sha256"]:
        return _legacy_problem(store, name, c, exp, rrd)
    return ""


def _legacy_problem(store: RunStore, name: str, c: dict[str, str], exp: Expected, rrd: Path) -> str:
    """Structural checks of a row written before rows carried hashes."""
    npz = store.traj_dir / f"{name}.npz"
    try:
        with np.load(npz) as z:
            n = len(z["t"])
            for key in z.files:
                z[key]  # noqa: B018 - reading each array checks its zip entry's CRC
    except Exception as exc:  # noqa: BLE001 - any failure to read is damage
        return f"{npz.relative_to(store.root)} cannot be read ({type(exc).__name__})"
    steps = c.get("steps", "")
    if steps.isdigit() and n != int(steps) + 1:
        return f"{npz.relative_to(store.root)} has {n} samples, the row says {steps} steps"
    jsonl = store.dec_dir / f"{name}.jsonl"
    try:
        lines = jsonl.read_text().splitlines()
        for line in lines:
            json.loads(line)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        return f"{jsonl.relative_to(store.root)} cannot be read ({type(exc).__name__})"
    if exp.record and not rrd.exists():
        return f"{rrd.relative_to(store.root)} is missing"
    return ""


def recording_problems(run_dir: Path, recordings: list[Path]) -> list[str]:
    """``recordings`` whose bytes differ from the hash their episode's row recorded.

    A recording without a row (or a row without ``rrd_sha256``: written by older code)
    cannot be checked this way and is not reported.
    """
    store = RunStore(Path(run_dir))
    want = {}
    for r in store.read_rows():
        if r.get("rrd_sha256"):
            want[f"{r['scenario']}_{r['method']}_{r['seed']}.rrd"] = r["rrd_sha256"]
    out = []
    for path in recordings:
        expected = want.get(path.name)
        if expected and digest(path.read_bytes()) != expected:
            out.append(f"{path}: changed since it was written (hash does not match episodes.csv)")
    return out

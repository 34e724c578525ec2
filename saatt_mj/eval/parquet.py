"""``episodes.parquet``: the run's episodes as a typed table for pandas, polars and duckdb.

The csv stays the crash-safe ledger the runner appends to; this file is derived from it
(by the report, and by ``--report-only``), one row per csv row, with fixed types:

* identity: ``episode`` (``<scenario>_<method>_<seed>``, the stem of the episode's
  npz/jsonl/rrd files), ``suite``, ``backend``, ``scenario``, ``method`` (string),
  ``seed`` (int64);
* the paper's metrics (float64, NaN where undefined; units as field metadata and in
  docs/eval.md); ``steps``, ``llm_calls`` (int64); ``failure_reason`` (string, null when
  the episode did not fail); ``errored`` (bool: the code raised, left out of the stats);
  ``wall_time_s`` (float64);
* every other column of the csv: float64 when every value is a number (or empty), else
  string (the integrity hashes ``*_sha256`` are strings).

Schema metadata: ``saatt_mj.schema_version`` (:data:`SCHEMA_VERSION`, raised when a
column changes meaning or type), ``saatt_mj.version``, ``saatt_mj.config_hash``,
``saatt_mj.suite``. Read it with ``pandas.read_parquet(DIR / "episodes.parquet")``,
``polars.read_parquet(...)`` or ``duckdb.sql("SELECT * FROM 'DIR/episodes.parquet'")``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from saatt_mj import registry
from saatt_mj.eval.store import ERROR_PREFIX, RunStore, episode_name

SCHEMA_VERSION = "1"
IDENTITY_STR = ("suite", "backend", "scenario", "method")
INT_COLUMNS = ("seed", "steps", "llm_calls")
UNITS = {"wall_time_s": "s", "steps": "control steps (0.1 s)", "seed": ""}


def _float(text: Any) -> float | None:
    """A csv cell as float (NaN for "", "nan"); None when it is not a number."""
    if text is None or text == "":
        return math.nan
    try:
        return float(text)
    except (TypeError, ValueError):
        return None


def _int(text: Any) -> int | None:
    f = _float(text)
    return None if f is None or not math.isfinite(f) else int(round(f))


def episodes_table(rows: list[dict[str, Any]], run_json: dict[str, Any] | None = None) -> Any:
    """The episodes as a ``pyarrow.Table`` with the schema described in the module doc."""
    import pyarrow as pa

    from saatt_mj import __version__ as version

    metric_keys = [m.key for m in registry.metrics()]
    header: list[str] = []
    for r in rows:
        header += [k for k in r if k not in header]
    fields: list[Any] = [pa.field("episode", pa.string())]
    columns: dict[str, list[Any]] = {
        "episode": [episode_name(r["scenario"], r["method"], r["seed"]) for r in rows]
    }
    for key in IDENTITY_STR:
        fields.append(pa.field(key, pa.string()))
        columns[key] = [str(r.get(key, "")) for r in rows]
    fields.append(pa.field("seed", pa.int64()))
    columns["seed"] = [_int(r.get("seed")) for r in rows]
    for key in metric_keys:
        info = registry.metric(key)
        meta = {
            "unit": info.unit,
            "label": info.label,
            "higher_is_better": str(info.higher_is_better),
        }
        fields.append(pa.field(key, pa.float64(), metadata=meta))
        columns[key] = [
            math.nan if _float(r.get(key)) is None else _float(r.get(key)) for r in rows
        ]
    for key in ("steps", "llm_calls"):
        fields.append(pa.field(key, pa.int64(), metadata={"unit": UNITS.get(key, "")}))
        columns[key] = [_int(r.get(key)) for r in rows]
    fields.append(pa.field("failure_reason", pa.string()))
    columns["failure_reason"] = [str(r.get("failure_reason") or "") or None for r in rows]
    fields.append(pa.field("errored", pa.bool_()))
    columns["errored"] = [str(r.get("failure_reason") or "").startswith(ERROR_PREFIX) for r in rows]
    done = set(columns) | set(metric_keys)
    for key in header:
        if key in done:
            continue
        values = [r.get(key, "") for r in rows]
        numbers = [_float(v) for v in values]
        if not key.endswith("_sha256") and all(n is not None for n in numbers):
            fields.append(pa.field(key, pa.float64(), metadata={"unit": UNITS.get(key, "")}))
            columns[key] = numbers
        else:
            fields.append(pa.field(key, pa.string()))
            columns[key] = [None if v in ("", None) else str(v) for v in values]
    rj = run_json or {}
    schema = pa.schema(
        fields,
        metadata={
            "saatt_mj.schema_version": SCHEMA_VERSION,
            "saatt_mj.version": str(version),
            "saatt_mj.config_hash": str(rj.get("config_hash", "")),
            "saatt_mj.suite": str(rj.get("suite", "")),
        },
    )
    return pa.table({f.name: columns[f.name] for f in fields}, schema=schema)


def write_episodes_parquet(run_dir: Path, rows: list[dict[str, Any]] | None = None) -> Path:
    """Write ``run_dir/episodes.parquet`` from its csv (atomically); returns the path."""
    import pyarrow.parquet as pq

    store = RunStore(Path(run_dir))
    rows = store.read_rows() if rows is None else rows
    table = episodes_table(rows, store.read_run_json())
    path = Path(run_dir) / "episodes.parquet"
    tmp = path.with_name(".episodes.parquet.tmp")
    pq.write_table(table, tmp, compression="zstd")
    tmp.replace(path)
    return path

"""Record-and-replay cache: one JSON file per call, keyed by model, prompt, settings, seed.

A rerun (or a CI run without the model) with the same ``llm_cache`` directory replays
every call it finds without loading the model; only a miss loads it. A replayed entry
is held to the limits of live output (:func:`checked_record`); one that fails them is a
miss (re-generated and overwritten), or, when the model cannot be loaded, a recorded
fallback. Text is sanitised once, here, where it enters.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

from saatt_mj.hypotheses.base import FALLBACK_REASON_MAX_CHARS, sanitize_text
from saatt_mj.hypotheses.llm.schema import RATIONALE_MAX_CHARS
from saatt_mj.types import INTENTS, Hypothesis

CACHE_VERSION = 1
ENTRY_MAX_BYTES = 1 << 20  # a real entry is about 6 KB; live output is bounded far below this
_NUMBER_FIELDS = ("latency_s", "cpu_s", "tokens_per_s", "prompt_tokens", "generated_tokens")


class ReplayRejected(ValueError):
    """A cache entry that live model output could not have produced (the reason)."""


def _clean(obj: Any, depth: int = 0) -> Any:
    """Strings sanitised (lone surrogates -> U+FFFD), NaN/inf refused, recursively."""
    if depth > 20:
        raise ReplayRejected("nested too deeply")
    if isinstance(obj, str):
        return sanitize_text(obj)
    if isinstance(obj, float) and not math.isfinite(obj):
        raise ReplayRejected(f"non-finite number {obj!r}")
    if isinstance(obj, dict):
        return {sanitize_text(str(k)): _clean(v, depth + 1) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_clean(v, depth + 1) for v in obj]
    return obj


def _int_in(value: Any, lo: int, hi: int, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ReplayRejected(f"{what} must be an integer in [{lo}, {hi}], got {value!r}"[:200])
    return value


def checked_record(
    entry: Any, ped_ids: list[int], k: int
) -> tuple[dict[str, Any], list[Hypothesis], int]:
    """(record, hypotheses, fallbacks) of a replayed entry, held to the limits of live
    output: the answer schema's intents and ids (exactly the visible pedestrians), groups
    of visible ids, rationales of at most RATIONALE_MAX_CHARS (a fallback's reason at most
    FALLBACK_REASON_MAX_CHARS), 1..k+1 hypotheses whose counts add up to at most k, a
    fallback count in [0, k], finite numbers. Raises ReplayRejected."""
    if not isinstance(entry, dict) or not isinstance(entry.get("record"), dict):
        raise ReplayRejected("no 'record' table")
    record = _clean(entry["record"])
    visible = sorted(int(i) for i in ped_ids)
    fallbacks = _int_in(record.get("fallbacks", 0), 0, k, "fallbacks")
    for name in _NUMBER_FIELDS:
        v = record.get(name, 0)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or v < 0:
            raise ReplayRejected(f"{name} must be a non-negative number, got {v!r}"[:200])
    raw_hyps = record.get("hypotheses")
    if not isinstance(raw_hyps, list) or not 1 <= len(raw_hyps) <= k + 1:
        raise ReplayRejected(f"'hypotheses' must be a list of 1-{k + 1} entries")
    hyps: list[Hypothesis] = []
    total = 0
    for n, d in enumerate(raw_hyps):
        where = f"hypotheses[{n}]"
        if not isinstance(d, dict) or not isinstance(d.get("intents"), dict):
            raise ReplayRejected(f"{where}: no 'intents' table")
        intents: dict[int, str] = {}
        for key, intent in d["intents"].items():
            if not (isinstance(key, str) and key.isdigit() and len(key) <= 9):
                raise ReplayRejected(f"{where}: pedestrian id {key!r} is not an id")
            if not isinstance(intent, str) or intent not in INTENTS:
                raise ReplayRejected(f"{where}: unknown intent {intent!r}"[:200])
            intents[int(key)] = intent
        if sorted(intents) != visible:
            raise ReplayRejected(f"{where}: ids {sorted(intents)} are not the visible {visible}")
        groups = d.get("groups", [])
        if not isinstance(groups, list) or not all(
            isinstance(g, list)
            and len(g) >= 2
            and all(not isinstance(m, bool) and isinstance(m, int) and m in intents for m in g)
            for g in groups
        ):
            raise ReplayRejected(f"{where}: groups must be lists of 2+ visible ids")
        fallback = d.get("fallback", False)
        if not isinstance(fallback, bool):
            raise ReplayRejected(f"{where}: 'fallback' must be true or false")
        rationale = d.get("rationale", "")
        limit = FALLBACK_REASON_MAX_CHARS if fallback else RATIONALE_MAX_CHARS
        if not isinstance(rationale, str) or len(rationale) > limit:
            raise ReplayRejected(f"{where}: rationale must be a string of at most {limit} chars")
        total += _int_in(d.get("count", 1), 1, k, f"{where}.count")
        hyps.append(Hypothesis.make(intents, groups, rationale, fallback=fallback))
    if total > k:
        raise ReplayRejected(f"the hypotheses' counts add up to {total}, more than k = {k}")
    return record, hyps, fallbacks


def cache_key(model_id: str, prompt: dict[str, Any], settings: dict[str, Any], seed: int) -> str:
    """sha256 of the canonical JSON of everything that determines a call's output."""
    payload = {
        "v": CACHE_VERSION,
        "model": model_id,
        "prompt": prompt,
        "settings": settings,
        "seed": int(seed),
    }
    blob = json.dumps(payload, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(blob.encode()).hexdigest()


class ReplayCache:
    """A directory of ``<key>.json`` files (written atomically, safe across workers)."""

    def __init__(self, directory: str | os.PathLike[str]) -> None:
        self.dir = Path(directory).expanduser()

    def path(self, key: str) -> Path:
        return self.dir / f"{key}.json"

    def load(self, key: str) -> dict[str, Any] | None:
        """The stored entry of ``key``; None when there is none. Raises ReplayRejected for
        a file over ENTRY_MAX_BYTES, not UTF-8 JSON (binary, truncated), nested too
        deeply, not a table, or stored under another key."""
        p = self.path(key)
        try:
            size = p.stat().st_size
        except OSError:
            return None
        if size > ENTRY_MAX_BYTES:
            raise ReplayRejected(f"{size} bytes, more than the limit of {ENTRY_MAX_BYTES}")
        try:
            data = json.loads(p.read_bytes().decode("utf-8"))
        except OSError as exc:
            raise ReplayRejected(f"cannot read: {exc.strerror or exc}") from exc
        except UnicodeDecodeError as exc:
            raise ReplayRejected("not UTF-8 text") from exc
        except ValueError as exc:
            raise ReplayRejected(f"not valid JSON: {exc}"[:200]) from exc
        except RecursionError as exc:
            raise ReplayRejected("JSON nested too deeply") from exc
        if not isinstance(data, dict) or data.get("key") != key:
            raise ReplayRejected("not an entry of this key")
        return data

    def get(self, key: str) -> dict[str, Any] | None:
        """The stored entry of ``key``, or None (missing or rejected by :meth:`load`)."""
        try:
            return self.load(key)
        except ReplayRejected:
            return None

    def put(self, key: str, entry: dict[str, Any]) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{key[:16]}.", suffix=".tmp", dir=self.dir)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                json.dump({**entry, "key": key}, f, indent=1, sort_keys=True)
            os.replace(tmp, self.path(key))
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)

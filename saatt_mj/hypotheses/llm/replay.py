"""Record-and-replay cache: one JSON file per call, keyed by model, prompt, settings, seed.

A rerun (or a CI run without the model) with the same ``llm_cache`` directory replays
every call it finds without loading the model; only a miss loads it.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any

CACHE_VERSION = 1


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

    def get(self, key: str) -> dict[str, Any] | None:
        p = self.path(key)
        try:
            with p.open(encoding="utf-8") as f:
                data = json.load(f)
        except (OSError, json.JSONDecodeError):
            return None
        return data if isinstance(data, dict) and data.get("key") == key else None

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

"""Corrupt replay-cache entries, replayed by an LLM source that has no model to fall back on.

Each case writes one entry under the exact key of a call and replays that call. Outcomes:
``hit`` (replayed as stored, text sanitised), ``rejected`` (a recorded fallback that says
why), ``accepted`` (replayed although live output could not look like it), ``crash``
(an exception), ``unwritable`` (the result's record cannot be written as UTF-8 JSON).

    python tests/fuzz/replay_corpus.py      (works against any checkout on PYTHONPATH)
"""

from __future__ import annotations

import json
import math
import tempfile
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

K = 8
N_PEDS = 2
BIG = 20 * 2**20  # the 20 MB rationale of issue 11


def scene(n_peds: int = N_PEDS) -> Any:
    """A small hand-made scene with a 2 s history (as in tests/test_llm_source.py)."""
    from saatt_mj.hypotheses.base import Scene
    from saatt_mj.types import Observation, PedestrianState, WheelchairState

    history = []
    for step in range(21):
        t = 2.0 - (20 - step) * 0.1
        peds = tuple(
            PedestrianState(id=i, x=3.0 + 2.0 * i, y=5.0, vx=0.0, vy=0.0, yaw=float(i))
            for i in range(n_peds)
        )
        history.append(
            Observation(
                step=int(round(t * 10)),
                t_s=t,
                wheelchair=WheelchairState(5.0, 1.0 + 0.1 * step, math.pi / 2, 1.0),
                pedestrians=peds,
                goal=(5.0, 9.0),
                room_width_m=10.0,
                room_height_m=10.0,
            )
        )
    return Scene(obs=history[-1], history=tuple(history), seed=0)


def valid_record() -> dict[str, Any]:
    hyp = {
        "intents": {"0": "constant_velocity", "1": "constant_velocity"},
        "groups": [[0, 1]],
        "rationale": "P0 and P1 talk face to face.",
        "fallback": False,
        "count": K,
    }
    return {
        "source": "llm",
        "hypotheses": [hyp],
        "fallbacks": 0,
        "latency_s": 0.5,
        "raw": [{"text": "{}", "count": K, "tokens": 10, "complete": True}],
        "errors": [],
    }


def _with(path: tuple, value: Any) -> dict[str, Any]:
    rec = valid_record()
    target: Any = rec
    for p in path[:-1]:
        target = target[p]
    target[path[-1]] = value
    return rec


def cases() -> list[tuple[str, Any, str]]:
    """(label, record dict or raw bytes, expected: 'hit' or 'rejected')."""
    h = ("hypotheses", 0)
    out: list[tuple[str, Any, str]] = [
        ("valid", valid_record(), "hit"),
        ("surrogate_rationale", _with((*h, "rationale"), "bad \ud800 text"), "hit"),
        ("surrogate_in_raw", _with(("raw", 0, "text"), "\udfff"), "hit"),
        ("rationale_20MB", _with((*h, "rationale"), "x" * BIG), "rejected"),
        ("rationale_200_chars", _with((*h, "rationale"), "y" * 200), "rejected"),
        ("rationale_int", _with((*h, "rationale"), 5), "rejected"),
        ("unknown_intent", _with((*h, "intents", "0"), "fly"), "rejected"),
        (
            "absent_id",
            _with((*h, "intents"), {"0": "yield", "1": "yield", "99": "rush"}),
            "rejected",
        ),
        ("missing_id", _with((*h, "intents"), {"0": "yield"}), "rejected"),
        ("intents_list", _with((*h, "intents"), ["yield", "rush"]), "rejected"),
        ("groups_strings", _with((*h, "groups"), [["a", "b"]]), "rejected"),
        ("groups_absent_id", _with((*h, "groups"), [[0, 7]]), "rejected"),
        ("fallbacks_negative", _with(("fallbacks",), -3), "rejected"),
        ("fallbacks_huge", _with(("fallbacks",), 10**6), "rejected"),
        ("fallbacks_string", _with(("fallbacks",), "2"), "rejected"),
        ("fallbacks_bool", _with(("fallbacks",), True), "rejected"),
        ("hypotheses_empty", _with(("hypotheses",), []), "rejected"),
        (
            "hypotheses_100",
            _with(("hypotheses",), [valid_record()["hypotheses"][0]] * 100),
            "rejected",
        ),
        ("hypotheses_dict", _with(("hypotheses",), {"0": 1}), "rejected"),
        ("count_zero", _with((*h, "count"), 0), "rejected"),
        ("count_over_k", _with((*h, "count"), K + 5), "rejected"),
        ("fallback_flag_string", _with((*h, "fallback"), "yes"), "rejected"),
        ("latency_nan", _with(("latency_s",), math.nan), "rejected"),
        ("latency_string", _with(("latency_s",), "fast"), "rejected"),
        ("record_list", b"LIST", "rejected"),
        ("no_record", b"NORECORD", "rejected"),
        ("wrong_key", b"WRONGKEY", "rejected"),
        ("truncated", b"TRUNCATED", "rejected"),
        ("binary", bytes(range(256)) * 4, "rejected"),
        ("latin1", b"LATIN1", "rejected"),
        ("empty", b"", "rejected"),
        ("nested_100k", b"NESTED", "rejected"),
    ]
    return out


def _bytes(key: str, body: Any) -> bytes:
    if isinstance(body, bytes):
        full = json.dumps({"key": key, "record": valid_record()})
        special = {
            b"LIST": json.dumps([1, 2]).encode(),
            b"NORECORD": json.dumps({"key": key}).encode(),
            b"WRONGKEY": json.dumps({"key": "0" * 64, "record": valid_record()}).encode(),
            b"TRUNCATED": full[: len(full) // 2].encode(),
            b"LATIN1": full.replace("face", "f\xe2ce").encode("latin-1"),
            b"NESTED": (
                f'{{"key": "{key}", "record": ' + "[" * 100_000 + "]" * 100_000 + "}"
            ).encode(),
        }
        return special.get(body, body)
    entry = body if "record" in body else {"record": body}
    return json.dumps({**entry, "key": key}).encode()


def _outcome(result: Any) -> str:
    rec = result.record
    try:
        json.dumps(rec, ensure_ascii=False).encode("utf-8")
    except (UnicodeEncodeError, ValueError, TypeError):
        return "unwritable"
    if rec.get("cache") == "hit":
        return "hit"
    if result.hypotheses and all(h.fallback for h in result.hypotheses):
        return "rejected"
    return "other"


def run(directory: Path | None = None) -> list[tuple[str, str, str, str]]:
    """(label, expected, outcome, detail) per case."""
    from saatt_mj.hypotheses.llm import LLMSource

    results = []
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(directory or tmp)
        for label, body, expected in cases():
            cache_dir = root / label
            cache_dir.mkdir(parents=True, exist_ok=True)
            src = LLMSource(llm_path=str(root / "no-model"), llm_cache=str(cache_dir))
            keys: list[str] = []
            real_get = src.cache.get
            src.cache.get = lambda key, _k=keys: _k.append(key)  # capture the call's key
            if hasattr(src.cache, "load"):
                src.cache.load = src.cache.get
            try:
                src.generate(scene(), K, 0.7, np.random.default_rng(0))
            except Exception:  # noqa: BLE001 - the miss has no model; only the key matters
                pass
            src.cache.get = real_get
            (cache_dir / f"{keys[0]}.json").write_bytes(_bytes(keys[0], body))
            replay = LLMSource(llm_path=str(root / "no-model"), llm_cache=str(cache_dir))
            try:
                result = replay.generate(scene(), K, 0.7, np.random.default_rng(0))
                outcome = _outcome(result)
                if outcome == "hit" and expected == "rejected":
                    outcome = "accepted"
                detail = str(result.record.get("cache_rejected", ""))[:100]
            except Exception as exc:  # noqa: BLE001 - counting crashes is the point
                outcome, detail = "crash", f"{type(exc).__name__}: {str(exc)[:100]}"
            results.append((label, expected, outcome, detail))
    return results


def main() -> None:
    results = run()
    for label, expected, outcome, detail in results:
        print(f"{label:24s} expected {expected:8s} got {outcome:10s} {detail!r}")
    c = Counter(o for _, _, o, _ in results)
    print(
        f"replay caches: tried {len(results)}, clean (hit or rejected as expected) "
        f"{sum(1 for _, e, o, _ in results if e == o)}, crash {c['crash']}, "
        f"unwritable {c['unwritable']}, accepted-corrupt {c['accepted']}"
    )


if __name__ == "__main__":
    main()

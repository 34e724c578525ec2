"""A seeded corpus of hostile scenario, suite and parameter files (issue 11, fuzz corpus).

``generate(seed)`` returns the same list of :class:`Case` for the same seed: mutations of
the shipped scenarios (``tasks/*.toml``), of suite files and of parameter files, at the
level of values (wrong types, non-finite and out-of-range numbers, traversal names, huge
crowds, missing and unknown keys) and of bytes (non-UTF-8, byte-order marks, truncation,
flipped bytes, binary noise, duplicate keys).

Run as a script it writes the corpus to a folder::

    python tests/fuzz/make_corpus.py OUT_DIR [--seed 0]

The TOML writer below is a few lines because the suite's dependencies hold a TOML
reader only (``tomllib``), and the corpus needs NaN, inf and deep nesting written exactly.
"""

from __future__ import annotations

import argparse
import copy
import math
import random
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
KINDS = ("scenario", "suite", "params")
# The shipped scenarios the corpus mutates (named, so files added to tasks/ keep it fixed).
SCENARIO_BASES = ("A", "B", "B_back", "C", "C_rush", "C_yield", "D_crowd")
COUNTS = {"scenario": 330, "suite": 130, "params": 130}

BAD_VALUES: list[Any] = [
    "far",
    "",
    True,
    False,
    math.nan,
    math.inf,
    -math.inf,
    -1.0,
    -0.3,
    0,
    0.0,
    1e-9,
    2.5,
    1e12,
    -1e12,
    10**30,
    10**400,
    ["a"],
    [],
    [1.0, 2.0, 3.0],
    [5.0, 1.0],
    [1.0, "a"],
    [[1.0, 2.0], [3.0]],
    {"x": 1.0},
    "../../x",
    "a\nb",
    "a\u0000b",
    200,
    3.0,
    1e308,
]

SUITE_BASE: dict[str, Any] = {
    "name": "fuzz",
    "description": "fuzzed suite",
    "backend": "2d",
    "scenarios": ["A", "B"],
    "methods": ["saatt", "astar"],
    "seeds": "0-2",
    "hypotheses": "heuristic",
    "record": False,
    "params": {"env": {"dt_s": 0.1, "max_steps": 1000}, "rollout": {"horizon_steps": 30}},
}
PARAMS_BASE: dict[str, Any] = {
    "env": {"dt_s": 0.1, "max_steps": 1000, "goal_tolerance_m": 0.5, "r_wc_m": 0.4},
    "trigger": {"k": 8, "temperature": 0.7, "t_period_steps": 30},
    "rollout": {"horizon_steps": 30, "alpha_yield": 0.2},
    "planner": {"v_nom_mps": 1.5, "yield_thresholds": {"d_stop_m": 1.0}},
    "astar": {"resolution_m": 0.1, "ped_inflation_m": 0.8},
    "sfm": {"ped_strength": 2.0},
}
# Values aimed at named physical limits (docs/limits.md).
TARGETED: dict[str, list[tuple[tuple[str, ...], Any]]] = {
    "params": [
        (("env", "dt_s"), 0.0),
        (("env", "dt_s"), -0.1),
        (("env", "dt_s"), math.nan),
        (("env", "max_steps"), 0),
        (("env", "max_steps"), 2.5),
        (("env", "max_steps"), True),
        (("env", "goal_tolerance_m"), 50.0),
        (("env", "r_wc_m"), -0.4),
        (("astar", "resolution_m"), 0.01),
        (("astar", "resolution_m"), 0.001),
        (("astar", "resolution_m"), 1.5),
        (("trigger", "k"), 0),
        (("trigger", "k"), 10**6),
        (("rollout", "horizon_steps"), 10**9),
        (("env", "articulated_pedestrians"), 1),
        (("env", "v_max_mps"), 40.0),
    ],
    "suite": [
        (("seeds",), "0-99999999999"),
        (("seeds",), "0-4294967296"),
        (("seeds",), 10**30),
        (("seeds",), [-1]),
        (("seeds",), "3-1"),
        (("seeds",), True),
        (("record",), 1),
        (("backend",), ["2d"]),
        (("methods",), "saatt,saatt"),
        (("name",), ".."),
        (("name",), "../runs"),
        (("scenarios",), ["../tasks/A"]),
        (("params_file",), "missing.toml"),
        (("params",), {"env": {"dt_s": -1.0}}),
        (("params",), {"nope": {"x": 1}}),
    ],
    "scenario": [
        (("name",), "../../x"),
        (("name",), "/tmp/abs"),
        (("room", "width_m"), 1000.0),
        (("room", "width_m"), -10.0),
        (("room", "height_m"), math.inf),
        (("min_start_goal_m",), "far"),
        (("min_start_goal_m",), 1e9),
        (("start", "x"), [9.0, 1.0]),
        (("start", "theta"), 1e300),
        (("goal", "x"), -0.5),
        (("goal", "y"), 10.5),
    ],
}


@dataclass(frozen=True)
class Case:
    """One corpus file: its kind, a short label of the mutation, and its bytes."""

    kind: str
    label: str
    data: bytes

    @property
    def filename(self) -> str:
        return f"{self.kind}_{self.label}.toml"


# ---------------------------------------------------------------- a small TOML writer
def _key(k: str) -> str:
    bare = k and all(c.isalnum() and c.isascii() or c in "_-" for c in k)
    return k if bare else _value(k)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        out = []
        for c in v:
            if c in '"\\':
                out.append("\\" + c)
            elif ord(c) < 0x20 or ord(c) == 0x7F:
                out.append(f"\\u{ord(c):04x}")
            else:
                out.append(c)
        return '"' + "".join(out) + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def dumps(doc: dict[str, Any]) -> str:
    """TOML text of ``doc``: scalars first, then tables, then arrays of tables."""
    lines: list[str] = []
    tables: list[tuple[str, dict]] = []
    arrays: list[tuple[str, list]] = []
    for k, v in doc.items():
        if isinstance(v, dict) and v and all(not isinstance(x, dict) for x in v.values()):
            tables.append((k, v))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            arrays.append((k, v))
        else:
            lines.append(f"{_key(k)} = {_value(v)}")
    for k, v in tables:
        lines += ["", f"[{_key(k)}]", *(f"{_key(a)} = {_value(b)}" for a, b in v.items())]
    for k, v in arrays:
        for item in v:
            lines += ["", f"[[{_key(k)}]]", *(f"{_key(a)} = {_value(b)}" for a, b in item.items())]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- mutations
def _leaves(obj: Any, path: tuple = ()) -> list[tuple]:
    out: list[tuple] = []
    if isinstance(obj, dict):
        for k, v in obj.items():
            out.append((*path, k))
            out += _leaves(v, (*path, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            if isinstance(v, (dict, list)):
                out += _leaves(v, (*path, i))
            else:
                out.append((*path, i))
    return out


def _set(doc: Any, path: tuple, value: Any) -> None:
    for p in path[:-1]:
        doc = doc[p]
    doc[path[-1]] = value


def _delete(doc: Any, path: tuple) -> None:
    for p in path[:-1]:
        doc = doc[p]
    del doc[path[-1]]


def _value_mutation(rng: random.Random, base: dict[str, Any], kind: str) -> tuple[str, dict]:
    doc = copy.deepcopy(base)
    op = rng.random()
    leaves = _leaves(doc)
    path = rng.choice(leaves)
    tag = "-".join(str(p) for p in path)[:40]
    if op < 0.08 and kind == "scenario":
        peds = doc.setdefault("pedestrians", [])
        n = rng.choice([60, 200])
        peds.append({"kind": "walkers", "count": n, "speed_mps": 1.0, "min_walk_m": 1.0})
        return f"crowd{n}", doc
    if op < 0.14 and kind == "scenario":
        peds = doc.setdefault("pedestrians", [])
        peds += [{"kind": "standing", "x": 5.0 + 0.01 * i, "y": 5.0} for i in range(3)]
        return "overlap", doc
    if op < 0.20 and kind == "scenario":
        doc["pedestrians"] = [
            {"kind": "standing", "x": 0.35 + 0.7 * i, "y": 5.0, "radius_m": 0.3}
            for i in range(int(doc["room"]["width_m"] / 0.7) + 1)
            if 0.35 + 0.7 * i <= doc["room"]["width_m"] - 0.35
        ]
        return "wall_of_people", doc
    if op < 0.30:
        _delete(doc, path)
        return f"del-{tag}", doc
    if op < 0.36:
        target = doc
        for p in path[:-1]:
            target = target[p]
        if isinstance(target, dict):
            target["unknown_" + str(rng.randrange(100))] = 1.0
        return f"unknown-{tag}", doc
    value = rng.choice(BAD_VALUES)
    _set(doc, path, value)
    return f"set-{tag}-{BAD_VALUES.index(value)}", doc


def _byte_mutation(rng: random.Random, text: str) -> tuple[str, bytes]:
    data = text.encode()
    op = rng.randrange(9)
    if op == 0:
        return "bom", b"\xef\xbb\xbf" + data
    if op == 1:
        return "latin1", text.replace("=", "= \xe9", 1).encode("latin-1", "replace")
    if op == 2:
        cut = rng.randrange(1, max(2, len(data)))
        return f"truncated{cut}", data[:cut]
    if op == 3:
        b = bytearray(data)
        for _ in range(rng.randrange(1, 8)):
            b[rng.randrange(len(b))] = rng.randrange(256)
        return "flipped", bytes(b)
    if op == 4:
        return "binary", bytes(rng.randrange(256) for _ in range(rng.randrange(1, 400)))
    if op == 5:
        return "empty", b""
    if op == 6:
        lines = text.splitlines()
        i = rng.randrange(len(lines))
        return "dupline", "\n".join(lines[: i + 1] + lines[i:]).encode()
    if op == 7:
        return "utf16", text.encode("utf-16")
    return "nul", data.replace(b"\n", b"\n\x00", 1)


def _bases(kind: str) -> list[dict[str, Any]]:
    if kind == "scenario":
        return [tomllib.loads((ROOT / "tasks" / f"{n}.toml").read_text()) for n in SCENARIO_BASES]
    if kind == "suite":
        return [SUITE_BASE]
    return [PARAMS_BASE]


def generate(seed: int = 0) -> list[Case]:
    """The corpus for ``seed``: COUNTS[kind] cases per kind (deterministic)."""
    cases: list[Case] = []
    for kind in KINDS:
        rng = random.Random(f"{seed}:{kind}")
        bases = _bases(kind)
        labels: set[str] = set()
        for path, value in TARGETED[kind]:
            doc = copy.deepcopy(bases[0])
            _set(doc, path, value)
            label = f"t{len(labels):03d}-" + "-".join(map(str, path))
            labels.add(label)
            cases.append(Case(kind, label, dumps(doc).encode()))
        while len(labels) < COUNTS[kind]:
            base = rng.choice(bases)
            if rng.random() < 0.25:
                label, data = _byte_mutation(rng, dumps(base))
            else:
                label, doc = _value_mutation(rng, base, kind)
                if rng.random() < 0.2:  # a second mutation on top
                    label2, doc = _value_mutation(rng, doc, kind)
                    label += "+" + label2
                data = dumps(doc).encode()
            label = f"{len(labels):03d}-" + "".join(c if c.isalnum() else "_" for c in label)
            labels.add(label)
            cases.append(Case(kind, label[:80], data))
    return cases


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    cases = generate(args.seed)
    for c in cases:
        (args.out / c.filename).write_bytes(c.data)
    print(f"wrote {len(cases)} files to {args.out}")


if __name__ == "__main__":
    main()

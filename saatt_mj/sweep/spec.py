"""Sweep files (``sweeps/*.toml``) -> validated :class:`Sweep` with one :class:`Point` each.

A sweep is a base suite plus parameter overrides::

    name = "quick"                    # the run's suite name in every point's rows
    description = "..."
    suite = "quick"                   # base suite: a name in eval/ or a path (from this file)
    [base]                            # optional: the base suite's fields overridden, as the
    backend = "2d"                    #   eval flags do (backend, scenarios, methods, seeds,
    hypotheses = "heuristic"          #   hypotheses, llm, llm_cache, llm_dtype, record)
    seeds = "0-4"

    [vary]                            # one parameter at a time, the others at the base
    "planner.d_stop_m" = [0.3, 0.9]   # values (a list), or
    "trigger.k" = {scale = [0.5, 1.5]}  # multiples of the base value (integers rounded)

    [grid]                            # every combination of the values (same forms)
    [[points]]                        # or explicit points: {"planner.d_stop_m" = 0.3, ...}

Exactly one of ``vary``, ``grid`` and ``points``. Keys are any ``--params`` key, dotted
(``planner.yield_thresholds.d_stop_m``). ``vary`` always includes the base point
(``base``); ``grid`` and ``points`` add it unless ``include_base = false``. Every point is
checked against :class:`~saatt_mj.params.Params` (and the scenarios) before anything runs;
errors are one line naming the file and the field.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from saatt_mj.errors import ConfigError
from saatt_mj.eval.suite import RunConfig, Suite, load_suite, merge_overrides, resolve
from saatt_mj.limits import read_toml
from saatt_mj.names import check_suite_name
from saatt_mj.params import Params, params_from_dict

_KEYS = {"name", "description", "suite", "base", "vary", "grid", "points", "include_base"}
_BASE_KEYS = {
    "backend",
    "scenarios",
    "methods",
    "seeds",
    "hypotheses",
    "llm",
    "llm_cache",
    "llm_dtype",
    "record",
}
MAX_POINTS = 10_000
POINT_NAME_MAX = 120
BASE_POINT = "base"


@dataclass(frozen=True)
class Point:
    """One run of the sweep: its directory name and its parameter overrides (dotted keys)."""

    name: str
    values: dict[str, Any]

    def overrides(self) -> dict[str, Any]:
        """The values as a nested ``--params`` table."""
        out: dict[str, Any] = {}
        for key, value in self.values.items():
            node = out
            *parents, leaf = key.split(".")
            for p in parents:
                node = node.setdefault(p, {})
            node[leaf] = value
        return out


@dataclass
class Sweep:
    """A validated sweep: the base suite (with ``[base]`` applied) and its points."""

    name: str
    source: str
    description: str
    mode: str  # "vary" | "grid" | "points"
    suite: Suite
    base_flags: dict[str, Any]
    parameters: list[str]  # the varied keys, in file order
    points: list[Point] = field(default_factory=list)

    def config(self, point: Point, **flags: Any) -> RunConfig:
        """The point's run configuration (``flags``: eval-flag overrides, e.g. seeds)."""
        suite = dataclasses.replace(
            self.suite, name=self.name, params=merge_overrides(self.suite.params, point.overrides())
        )
        given = {**self.base_flags, **{k: v for k, v in flags.items() if v is not None}}
        return resolve(suite, **given)

    def base_values(self) -> dict[str, Any]:
        """Each varied parameter's value at the base point."""
        params = params_from_dict(self.suite.params)
        return {k: param_value(params, k) for k in self.parameters}


def param_value(params: Params, key: str) -> Any:
    """The value of the dotted ``key`` in ``params`` (ConfigError if there is none)."""
    node: Any = params
    for part in key.split("."):
        if not dataclasses.is_dataclass(node) or part not in {
            f.name for f in dataclasses.fields(node)
        }:
            raise ConfigError(f"unknown parameter {key!r}")
        node = getattr(node, part)
    if dataclasses.is_dataclass(node):
        raise ConfigError(f"{key!r} is a table of parameters, not one parameter")
    return node


def _format_value(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def point_name(values: dict[str, Any]) -> str:
    """A file-name component from the overrides, e.g. ``planner.d_stop_m-0.3``."""
    if not values:
        return BASE_POINT
    parts = [f"{k}-{_format_value(v)}" for k, v in values.items()]
    text = re.sub(r"[^A-Za-z0-9_.-]", "_", "__".join(parts))
    if len(text) > POINT_NAME_MAX:
        import hashlib

        digest = hashlib.sha256(text.encode()).hexdigest()[:10]
        text = f"{text[: POINT_NAME_MAX - 11]}_{digest}"
    return check_suite_name(text, "point name")


def _values(key: str, spec: Any, base: Any, where: str) -> list[Any]:
    """The listed values of ``key``, or its base value scaled (``{scale = [...]}``)."""
    if isinstance(spec, dict):
        if set(spec) != {"scale"} or not isinstance(spec["scale"], list) or not spec["scale"]:
            raise ConfigError(f"{where}: expected a list of values or {{scale = [factors]}}")
        if isinstance(base, bool) or not isinstance(base, (int, float)):
            raise ConfigError(f"{where}: scale needs a numeric parameter, {key} is {base!r}")
        out = []
        for f in spec["scale"]:
            if isinstance(f, bool) or not isinstance(f, (int, float)) or not math.isfinite(f):
                raise ConfigError(f"{where}: scale factors must be numbers, got {f!r}")
            v = base * f
            out.append(int(round(v)) if isinstance(base, int) else float(v))
        spec = out
    if not isinstance(spec, list) or not spec:
        raise ConfigError(f"{where}: expected a non-empty list of values, got {spec!r}")
    seen: list[Any] = []
    for v in spec:
        if v not in seen:
            seen.append(v)
    return seen


def load_sweep(path: str | Path) -> Sweep:
    """Load and validate a sweep file; every point is resolved once here."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"sweep file {str(p)!r} not found")
    raw = read_toml(p, "sweep")
    where = f"sweep {p}"
    try:
        return _build(raw, p)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from exc


def _build(raw: dict[str, Any], p: Path) -> Sweep:
    unknown = sorted(set(raw) - _KEYS)
    if unknown:
        raise ConfigError(f"unknown field(s) {unknown}; valid fields: {sorted(_KEYS)}")
    for key in ("name", "suite"):
        if key not in raw:
            raise ConfigError(f"field {key!r} is missing")
    name = check_suite_name(raw["name"], "field 'name'")
    desc = raw.get("description", "")
    if not isinstance(desc, str):
        raise ConfigError("field 'description' must be a string")
    if not isinstance(raw["suite"], str) or not raw["suite"]:
        raise ConfigError("field 'suite' must be a suite name or a path")
    suite_ref = raw["suite"]
    if suite_ref.endswith(".toml") and not Path(suite_ref).is_absolute():
        suite_ref = str((p.parent / suite_ref).resolve())
    suite = load_suite(suite_ref)
    base = raw.get("base", {})
    if not isinstance(base, dict):
        raise ConfigError("field 'base' must be a table ([base])")
    bad = sorted(set(base) - _BASE_KEYS)
    if bad:
        raise ConfigError(f"field 'base': unknown key(s) {bad}; valid: {sorted(_BASE_KEYS)}")
    modes = [m for m in ("vary", "grid", "points") if m in raw]
    if len(modes) != 1:
        raise ConfigError("give exactly one of [vary], [grid] or [[points]]")
    mode = modes[0]
    include_base = raw.get("include_base", True)
    if not isinstance(include_base, bool):
        raise ConfigError("field 'include_base' must be true or false")
    base_params = params_from_dict(suite.params)
    points: list[Point] = [Point(BASE_POINT, {})] if include_base or mode == "vary" else []
    parameters: list[str] = []
    if mode in ("vary", "grid"):
        table = raw[mode]
        if not isinstance(table, dict) or not table:
            raise ConfigError(f"field {mode!r} must be a table of parameter = values")
        lists: dict[str, list[Any]] = {}
        for key, spec in table.items():
            here = f"field '{mode}.{key}'"
            try:
                base_value = param_value(base_params, key)
            except ConfigError as exc:
                raise ConfigError(f"{here}: {exc}") from exc
            lists[key] = _values(key, spec, base_value, here)
            parameters.append(key)
        if mode == "vary":
            for key, vals in lists.items():
                base_value = param_value(base_params, key)
                points += [Point(point_name({key: v}), {key: v}) for v in vals if v != base_value]
        else:
            n = math.prod(len(v) for v in lists.values())
            if n > MAX_POINTS:
                raise ConfigError(f"field 'grid': {n} points, more than the limit {MAX_POINTS}")
            for combo in itertools.product(*lists.values()):
                values = dict(zip(lists, combo, strict=True))
                points.append(Point(point_name(values), values))
    else:
        items = raw["points"]
        if not isinstance(items, list) or not items or not all(isinstance(i, dict) for i in items):
            raise ConfigError("field 'points' must be a list of tables ([[points]])")
        for i, item in enumerate(items):
            for key in item:
                try:
                    param_value(base_params, key)
                except ConfigError as exc:
                    raise ConfigError(f"field 'points[{i}].{key}': {exc}") from exc
                if key not in parameters:
                    parameters.append(key)
            points.append(Point(point_name(dict(item)), dict(item)))
    if len(points) > MAX_POINTS:
        raise ConfigError(f"{len(points)} points, more than the limit {MAX_POINTS}")
    names = [pt.name for pt in points]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(f"points repeat: {dup[:5]}")
    sweep = Sweep(
        name=name,
        source=str(p.resolve()),
        description=desc,
        mode=mode,
        suite=suite,
        base_flags=dict(base),
        parameters=parameters,
        points=points,
    )
    for pt in points:  # every point must resolve before any runs
        try:
            sweep.config(pt)
        except ConfigError as exc:
            raise ConfigError(f"point {pt.name}: {exc}") from exc
    return sweep

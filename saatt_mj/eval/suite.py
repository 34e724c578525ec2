"""Suites as data: ``eval/*.toml`` -> validated, resolved :class:`RunConfig`.

A suite file holds (every key optional except ``name``)::

    name = "paper"                 # shown in reports; default output runs/<name>
    description = "..."
    backend = "mujoco"             # "2d" | "mujoco" | "2d-calibrated"
    scenarios = ["A", "B", "C"]    # names from tasks/ or paths to scenario TOML files
    methods = ["saatt", "astar", "sfm", "ablation"]
    seeds = "0-29"                 # "0-29", "0,3,5", "0-4,10", an integer or a list
    hypotheses = "llm"             # SAATT's source: "llm" | "heuristic" | "oracle"
    llm = "path/to/model"          # optional: LLM weights (default: the source's own)
    llm_cache = "dir"              # optional: the LLM source's cache folder
    llm_dtype = "auto"             # optional: "auto" (bf16 where the CPU multiplies it
                                   #   natively, else float32), "bfloat16" or "float32"
    record = true                  # write a rerun recording per episode
    params_file = "file.toml"      # optional: Params overrides (relative to the suite)
    [params]                       # optional: inline Params overrides (win over params_file)
    rollout.horizon_steps = 30

Command-line flags override the suite. Every error is a :class:`ConfigError` whose
message names the file and the bad field.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from saatt_mj import registry
from saatt_mj.errors import ConfigError, SaattError
from saatt_mj.limits import ASTAR_MAX_CELLS, MAX_SEEDS, SEED_MAX, read_toml
from saatt_mj.names import check_suite_name
from saatt_mj.params import Params, params_from_dict, params_to_dict
from saatt_mj.paths import suites_dir

_SUITE_KEYS = {
    "name",
    "description",
    "backend",
    "scenarios",
    "methods",
    "seeds",
    "hypotheses",
    "llm",
    "llm_cache",
    "llm_dtype",
    "record",
    "params",
    "params_file",
}
_DEFAULTS: dict[str, Any] = {
    "description": "",
    "backend": "mujoco",
    "scenarios": ["A", "B", "C"],
    "methods": registry.names("method", builtin_only=True),
    "seeds": "0-29",
    "hypotheses": "llm",
    "llm": None,
    "llm_cache": None,
    "llm_dtype": "auto",
    "record": True,
}


# ----------------------------------------------------------------------------- seeds
def parse_seeds(value: Any, where: str = "seeds") -> tuple[int, ...]:
    """Seeds from ``"0-29"``, ``"0,3,5"``, ``"0-4,10"``, an int or a list of ints.

    Returns the sorted distinct seeds; raises :class:`ConfigError` naming ``where``.
    """
    items: list[int] = []
    limit = f"seeds lie in [0, {SEED_MAX}], at most {MAX_SEEDS} of them"
    if isinstance(value, bool):
        raise ConfigError(f"{where}: expected seeds like '0-29' or '0,3,5', got {value!r}")
    if isinstance(value, int):
        items = [value]
    elif isinstance(value, list):
        for v in value:
            if isinstance(v, bool) or not isinstance(v, int):
                raise ConfigError(f"{where}: every seed must be an integer, got {v!r}")
            items.append(v)
    elif isinstance(value, str):
        text = value.replace(" ", "")
        if not text:
            raise ConfigError(f"{where}: empty seed list")
        for part in text.split(","):
            m = re.fullmatch(r"([0-9]+)(?:-([0-9]+))?", part)
            if not m:
                raise ConfigError(
                    f"{where}: cannot read {part!r} in {value!r}; "
                    "use e.g. '0-29', '0,3,5' or '0-4,10'"
                )
            if max(len(g or "") for g in m.groups()) > 20:
                raise ConfigError(f"{where}: {part[:40]!r} is out of bounds: {limit}")
            lo = int(m.group(1))
            hi = int(m.group(2)) if m.group(2) is not None else lo
            if hi < lo:
                raise ConfigError(f"{where}: range {part!r} runs backwards")
            if hi > SEED_MAX or hi - lo + 1 > MAX_SEEDS or len(items) + hi - lo + 1 > MAX_SEEDS:
                raise ConfigError(f"{where}: {part!r} is out of bounds: {limit}")
            items.extend(range(lo, hi + 1))
    else:
        raise ConfigError(f"{where}: expected seeds like '0-29' or '0,3,5', got {value!r}")
    if not items:
        raise ConfigError(f"{where}: no seeds given")
    if any(s < 0 for s in items):
        raise ConfigError(f"{where}: seeds must be non-negative, got {min(items)}")
    if max(items) > SEED_MAX or len(set(items)) > MAX_SEEDS:
        raise ConfigError(f"{where}: out of bounds: {limit}")
    return tuple(sorted(set(items)))


def format_seeds(seeds: tuple[int, ...] | list[int]) -> str:
    """Compact text form, e.g. ``0-29`` or ``0-4,10``."""
    seeds = sorted(seeds)
    parts: list[str] = []
    i = 0
    while i < len(seeds):
        j = i
        while j + 1 < len(seeds) and seeds[j + 1] == seeds[j] + 1:
            j += 1
        parts.append(str(seeds[i]) if i == j else f"{seeds[i]}-{seeds[j]}")
        i = j + 1
    return ",".join(parts)


def _name_list(value: Any, where: str, valid: tuple[str, ...] | None, kind: str = "") -> list[str]:
    if isinstance(value, str):  # items are stripped, inner spaces kept ("my dir/x.toml")
        value = [v.strip() for v in value.split(",") if v.strip()]
    if not isinstance(value, list) or not value:
        raise ConfigError(f"{where}: expected a non-empty list of names, got {value!r}")
    out: list[str] = []
    for v in value:
        if not isinstance(v, str) or not v:
            raise ConfigError(f"{where}: expected names (strings), got {v!r}")
        if valid is not None and v not in valid:
            raise ConfigError(f"{where}: unknown {kind} {v!r}; valid: {list(valid)}")
        if v in out:
            raise ConfigError(f"{where}: {v!r} is listed twice")
        out.append(v)
    return out


def _registered(kind: registry.Kind, value: Any, where: str) -> str:
    """A registered name of ``kind`` (a ``module:attribute`` token loads a plug-in)."""
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{where}: unknown value {value!r}; valid: {registry.names(kind)}")
    return registry.resolve_names(kind, [value], where)[0]


def _methods(value: Any, where: str) -> list[str]:
    """Method names (plug-in tokens loaded and replaced by their names), no repeats."""
    names = [_registered("method", v, where) for v in _name_list(value, where, None, "method")]
    for i, name in enumerate(names):
        if name in names[:i]:
            raise ConfigError(f"{where}: {name!r} is listed twice")
    return names


# ----------------------------------------------------------------------------- suites
@dataclass
class Suite:
    """A suite file's settings, validated but not yet overridden by the CLI."""

    name: str
    source: str
    description: str = ""
    backend: str = "mujoco"
    scenarios: list[str] = field(default_factory=lambda: ["A", "B", "C"])
    methods: list[str] = field(default_factory=lambda: registry.names("method", builtin_only=True))
    seeds: tuple[int, ...] = tuple(range(30))
    hypotheses: str = "llm"
    llm: str | None = None
    llm_cache: str | None = None
    llm_dtype: str = "auto"
    record: bool = True
    params: dict[str, Any] = field(default_factory=dict)


def available_suites() -> list[str]:
    """Names of the suites shipped in eval/."""
    try:
        return sorted(p.stem for p in suites_dir().glob("*.toml"))
    except SaattError:
        return []


def _suite_path(name_or_path: str | Path) -> Path:
    path = Path(name_or_path)
    if path.suffix == ".toml":
        if not path.is_file():
            raise ConfigError(f"suite file {str(path)!r} not found")
        return path
    try:
        candidate = suites_dir() / f"{name_or_path}.toml"
    except SaattError as exc:
        raise ConfigError(f"unknown suite {str(name_or_path)!r}: {exc}") from exc
    if not candidate.is_file():
        raise ConfigError(f"unknown suite {str(name_or_path)!r}; available: {available_suites()}")
    return candidate


MODEL_NAMES = ("base", "trained")  # --llm names that are not paths (H-train, issue 12)


def _llm_arg(llm: str) -> str:
    """--llm: a model name kept as is, or a path made absolute."""
    return llm if llm in MODEL_NAMES else str(Path(llm).expanduser().resolve())


def _llm_identity(llm: str | None) -> str:
    """The model in the run's identity: "default" for the base model (as before), a LoRA
    adapter by its weights' hash (so a retrained adapter is not resumed over)."""
    if llm in (None, "", "default", "base"):
        return "default"
    from saatt_mj.hypotheses.llm import loader, model_key

    return model_key(llm) if loader.adapter_dir(llm) is not None else llm


def _llm_dtype(value: Any, where: str) -> str:
    """``value`` checked against the LLM dtypes (``ConfigError`` naming ``where``)."""
    from saatt_mj.hypotheses.llm.loader import DTYPE_CHOICES

    if value not in DTYPE_CHOICES:
        raise ConfigError(f"{where} must be one of {list(DTYPE_CHOICES)}, got {value!r}")
    return str(value)


def _resolve_rel(value: str, base: Path) -> str:
    p = Path(value).expanduser()
    if not p.is_absolute() and (base / p).exists():
        return str((base / p).resolve())
    return str(p)


def _read_toml(path: Path, what: str) -> dict[str, Any]:
    """The file's table (non-UTF-8, a byte-order mark, > 1 MiB, bad TOML: ConfigError)."""
    return read_toml(path, what)


def load_params_file(path: str | Path) -> dict[str, Any]:
    """Params overrides from a TOML file (checked against :class:`Params`)."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"params file {str(p)!r} not found")
    raw = _read_toml(p, "params file")
    try:
        params_from_dict(raw)
    except ConfigError as exc:
        raise ConfigError(f"params file {p}: {exc}") from exc
    return raw


def load_suite(name_or_path: str | Path) -> Suite:
    """Load and validate a suite by name (``paper``) or path; errors name the bad field."""
    path = _suite_path(name_or_path)
    raw = _read_toml(path, "suite")
    where = f"suite {path}"
    unknown = sorted(set(raw) - _SUITE_KEYS)
    if unknown:
        raise ConfigError(
            f"{where}: unknown field(s) {unknown}; valid fields: {sorted(_SUITE_KEYS)}"
        )
    if "name" not in raw:
        raise ConfigError(f"{where}: field 'name' is missing")
    try:  # the default output folder is runs/<name>: no "..", "/" or leading dot
        check_suite_name(raw["name"], "field 'name'")
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from exc
    vals = {**_DEFAULTS, **raw}
    base = path.parent
    try:
        if not isinstance(vals["description"], str):
            raise ConfigError(f"field 'description' must be a string, got {vals['description']!r}")
        backend = _registered("world", vals["backend"], "field 'backend'")
        scenarios = _name_list(vals["scenarios"], "field 'scenarios'", None)
        scenarios = [_resolve_rel(s, base) if s.endswith(".toml") else s for s in scenarios]
        methods = _methods(vals["methods"], "field 'methods'")
        seeds = parse_seeds(vals["seeds"], "field 'seeds'")
        hyp = _registered("source", vals["hypotheses"], "field 'hypotheses'")
        for key in ("llm", "llm_cache"):
            if vals[key] is not None and (not isinstance(vals[key], str) or not vals[key]):
                raise ConfigError(f"field {key!r} must be a path (string), got {vals[key]!r}")
        _llm_dtype(vals["llm_dtype"], "field 'llm_dtype'")
        if not isinstance(vals["record"], bool):
            raise ConfigError(f"field 'record' must be true or false, got {vals['record']!r}")
        params: dict[str, Any] = {}
        if "params_file" in raw:
            if not isinstance(raw["params_file"], str):
                raise ConfigError(f"field 'params_file' must be a path, got {raw['params_file']!r}")
            params = load_params_file(_resolve_rel(raw["params_file"], base))
        if "params" in raw:
            if not isinstance(raw["params"], dict):
                raise ConfigError("field 'params' must be a table ([params])")
            params = merge_overrides(params, raw["params"])
        try:
            params_from_dict(params)
        except ConfigError as exc:
            raise ConfigError(f"field 'params': {exc}") from exc
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from exc
    return Suite(
        name=raw["name"],
        source=str(path.resolve()),
        description=vals["description"],
        backend=backend,
        scenarios=scenarios,
        methods=methods,
        seeds=seeds,
        hypotheses=hyp,
        llm=(
            vals["llm"]
            if vals["llm"] in MODEL_NAMES
            else _resolve_rel(vals["llm"], base)
            if vals["llm"]
            else None
        ),
        llm_cache=vals["llm_cache"],
        llm_dtype=vals["llm_dtype"],
        record=vals["record"],
        params=params,
    )


def merge_overrides(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    """Deep-merge two nested Params override dicts (``extra`` wins)."""
    out = copy.deepcopy(base)
    for k, v in extra.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge_overrides(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


# ------------------------------------------------------------------- resolved config
@dataclass
class RunConfig:
    """Everything that determines a run's results (plus how to execute it)."""

    suite: str
    suite_source: str
    description: str
    backend: str
    scenarios: list[str]  # load() arguments: names or absolute paths
    scenario_names: list[str]
    scenario_hashes: dict[str, str]
    methods: list[str]
    seeds: tuple[int, ...]
    hypotheses: str
    llm: str | None
    llm_cache: str | None
    record: bool
    param_overrides: dict[str, Any]
    params: Params
    # the loaded scenarios by name (loaded once here; workers sample from them)
    specs: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)
    # the LLM's dtype, resolved here ("auto" by this machine's CPU) so that every worker,
    # local or on a Ray cluster, computes in the same one
    llm_dtype: str = field(default_factory=lambda: _resolved_dtype(None, "auto"))

    @property
    def uses_llm(self) -> bool:
        return self.uses_hypotheses and registry.source(self.hypotheses).uses_llm

    @property
    def uses_hypotheses(self) -> bool:
        """Whether a method of the run takes a hypothesis source."""
        return registry.uses_hypotheses(self.methods)

    def source_options(self) -> dict[str, Any]:
        """Options for ``make_source`` (only what was given)."""
        opts: dict[str, Any] = {}
        if registry.source(self.hypotheses).uses_llm:
            if self.llm:
                opts["llm_path"] = self.llm
            if self.llm_cache:
                opts["llm_cache"] = self.llm_cache
            if registry.source(self.hypotheses).accepts("llm_dtype"):
                opts["llm_dtype"] = self.llm_dtype  # a plug-in source may not take one
        return opts

    def episodes(self) -> list[tuple[str, str, int]]:
        """(scenario, method, seed) of every episode, seed-major so pairs finish together."""
        return [(sc, m, s) for s in self.seeds for sc in self.scenario_names for m in self.methods]

    def identity(self) -> dict[str, Any]:
        """The part of the configuration that determines results (hashed for --resume)."""
        return {
            "suite": self.suite,
            "backend": self.backend,
            "scenarios": [
                {"name": n, "spec_sha256": self.scenario_hashes[n]} for n in self.scenario_names
            ],
            "methods": list(self.methods),
            "seeds": list(self.seeds),
            "hypotheses": self.hypotheses if self.uses_hypotheses else None,
            "llm": _llm_identity(self.llm) if self.uses_llm else None,
            **({"llm_dtype": self.llm_dtype} if self.uses_llm else {}),
            "params": params_to_dict(self.params),
            "drive_response": registry.world(self.backend).identity_dict(),
        }

    def config_hash(self) -> str:
        return hash_of(self.identity())

    def to_dict(self) -> dict[str, Any]:
        return {
            **self.identity(),
            "suite_source": self.suite_source,
            "scenario_sources": dict(zip(self.scenario_names, self.scenarios, strict=True)),
            "seeds_text": format_seeds(self.seeds),
            "llm_cache": self.llm_cache,
            "record": self.record,
            "param_overrides": self.param_overrides,
        }


def check_params_fit(spec: Any, params: Params, origin: str) -> None:
    """Refuse parameters that make a scenario meaningless or crawl: a goal tolerance the
    start already meets, or an A* grid above ASTAR_MAX_CELLS cells (docs/limits.md)."""
    tol = params.env.goal_tolerance_m
    if tol >= spec.closest_start_goal_m:
        raise ConfigError(
            f"{origin}: {spec.source}: parameter env.goal_tolerance_m = {tol:g} m is not below the "
            f"start-goal distance ({spec.closest_start_goal_m:.2f} m in a sampled layout): every "
            "episode would start at the goal"
        )
    res = params.astar.resolution_m
    cells = math.ceil(spec.width_m / res) * math.ceil(spec.height_m / res)
    if cells > ASTAR_MAX_CELLS:
        raise ConfigError(
            f"{origin}: {spec.source}: parameter astar.resolution_m = {res:g} m gives {cells} A* "
            f"cells for the {spec.width_m:g} m x {spec.height_m:g} m room, more than the limit of "
            f"{ASTAR_MAX_CELLS}"
        )


def hash_of(obj: Any) -> str:
    text = json.dumps(obj, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def resolve(
    suite: Suite,
    *,
    backend: str | None = None,
    scenarios: str | list[str] | None = None,
    methods: str | list[str] | None = None,
    seeds: Any = None,
    hypotheses: str | None = None,
    llm: str | None = None,
    llm_cache: str | None = None,
    llm_dtype: str | None = None,
    params_file: str | None = None,
    record: bool | None = None,
) -> RunConfig:
    """Apply command-line overrides to a suite and validate the result."""
    from saatt_mj import scenarios as scen

    be = _registered("world", backend, "--backend") if backend is not None else suite.backend
    if scenarios is not None:
        items = _name_list(scenarios, "--scenarios", None)
        items = [str(Path(s).resolve()) if s.endswith(".toml") else s for s in items]
    else:
        items = list(suite.scenarios)
    meth = _methods(methods, "--methods") if methods is not None else list(suite.methods)
    sd = parse_seeds(seeds, "--seeds") if seeds is not None else suite.seeds
    hyp = (
        _registered("source", hypotheses, "--hypotheses")
        if hypotheses is not None
        else suite.hypotheses
    )
    overrides = suite.params
    if params_file is not None:
        overrides = merge_overrides(overrides, load_params_file(params_file))
    params = params_from_dict(overrides)
    origin = (
        "--scenarios"
        if scenarios is not None
        else f"suite {Path(suite.source).name}: field 'scenarios'"
    )
    names: list[str] = []
    hashes: dict[str, str] = {}
    specs: dict[str, Any] = {}
    for item in items:
        try:
            spec = scen.load(item)
        except ConfigError as exc:
            raise ConfigError(f"{origin}: {exc}") from exc
        if spec.name in names:
            raise ConfigError(f"{origin}: two scenarios are named {spec.name!r}")
        names.append(spec.name)
        hashes[spec.name] = hash_of(spec.raw)
        specs[spec.name] = spec
        check_params_fit(spec, params, origin)
    return RunConfig(
        suite=suite.name,
        suite_source=suite.source,
        description=suite.description,
        backend=be,
        scenarios=items,
        scenario_names=names,
        scenario_hashes=hashes,
        methods=meth,
        seeds=sd,
        hypotheses=hyp,
        llm=_llm_arg(llm) if llm else suite.llm,
        llm_cache=llm_cache if llm_cache else suite.llm_cache,
        llm_dtype=_resolved_dtype(llm_dtype, suite.llm_dtype),
        record=suite.record if record is None else record,
        param_overrides=overrides,
        params=params,
        specs=specs,
    )


def _resolved_dtype(flag: str | None, suite_value: str) -> str:
    """The flag's dtype, else the suite's, with "auto" resolved for this machine."""
    from saatt_mj.hypotheses.llm.loader import resolve_dtype

    value = _llm_dtype(flag, "--llm-dtype") if flag is not None else suite_value
    return resolve_dtype(value)

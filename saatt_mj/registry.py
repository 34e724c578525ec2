"""One registry per kind: navigation methods, hypothesis sources, worlds and metrics.

Each entry carries everything the rest of the suite needs about one name (factory,
display name, colour, unit, direction, when it is defined...), so adding a method, a
source, a world or a metric is one file plus one entry here (docs/extending.md).

Factories are ``"module:attribute"`` strings, imported on first use, so that importing
the registry stays cheap (no torch, no MuJoCo). Planners, sources and worlds from outside
the package plug in three ways:

* an entry point in the group ``saatt_mj.methods`` (``saatt_mj.sources``,
  ``saatt_mj.worlds``, ``saatt_mj.metrics``) whose value is ``"module:attribute"``;
* a ``module:attribute`` token where a name is expected (``--methods
  saatt,my_pkg.orca:ORCAMethod``): it is imported and registered under its own name;
* :func:`register` from Python.

The attribute is an entry (:class:`MethodInfo`, ...) or, for methods, sources and
worlds, a class or function with a ``name`` attribute (display name, colour and the
rest then take their defaults or the object's ``display_name``, ``color``,
``uses_hypotheses`` attributes).
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from importlib import metadata
from typing import TYPE_CHECKING, Any, Literal

from saatt_mj.errors import ConfigError
from saatt_mj.names import check_name

if TYPE_CHECKING:
    from saatt_mj.hypotheses.base import HypothesisSource
    from saatt_mj.params import Params
    from saatt_mj.types import Method, World

Factory = str | Callable[..., Any]
Kind = Literal["method", "source", "world", "metric"]
ENTRY_POINT_GROUPS: dict[str, str] = {
    "method": "saatt_mj.methods",
    "source": "saatt_mj.sources",
    "world": "saatt_mj.worlds",
    "metric": "saatt_mj.metrics",
}
DEFAULT_COLOR = "#7f7f7f"


def load_object(token: str, where: str = "factory") -> Any:
    """The object a ``"module:attribute"`` (``attribute`` may be dotted) token names."""
    module_name, sep, attr = token.partition(":")
    if not sep or not module_name or not attr:
        raise ConfigError(f"{where}: expected 'module:attribute', got {token!r}")
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError(f"{where}: cannot import module {module_name!r}: {exc}") from exc
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ConfigError(f"{where}: module {module_name!r} has no {attr!r}") from None
    return obj


def _call(factory: Factory, where: str, *args: Any, **kwargs: Any) -> Any:
    fn = load_object(factory, where) if isinstance(factory, str) else factory
    return fn(*args, **kwargs)


# ----------------------------------------------------------------------------- entries
@dataclass(frozen=True)
class MethodInfo:
    """A navigation method.

    Attributes:
        name: its name in suites, ``--methods``, csv rows and file names (a plain name).
        factory: ``factory(params)``, or ``factory(params, source)`` when it uses
            hypotheses; returns a ``types.Method``.
        display: the name in tables and figures ("A*").
        color: its matplotlib colour in figures.
        uses_hypotheses: it takes a hypothesis source (``--hypotheses``).
        proposed: the paper's own method: Table I's cell is green where it is in the
            first group (at most one method should say so).
    """

    name: str
    factory: Factory
    display: str = ""
    color: str = DEFAULT_COLOR
    uses_hypotheses: bool = False
    proposed: bool = False
    description: str = ""

    def make(self, params: Params, source: HypothesisSource | None = None) -> Method:
        """A fresh method; ``source`` is required when it uses hypotheses."""
        where = f"method {self.name!r}"
        if self.uses_hypotheses:
            if source is None:
                raise ConfigError(
                    f"{where} needs a hypothesis source (--hypotheses {'|'.join(source_names())})"
                )
            return _call(self.factory, where, params, source)
        return _call(self.factory, where, params)


@dataclass(frozen=True)
class SourceInfo:
    """A hypothesis source for methods that use one.

    ``factory(**options)`` returns a ``HypothesisSource``; ``uses_llm``: the source runs
    the language model (its options are ``llm_path``/``llm_cache``, its model id is
    recorded in run.json).
    """

    name: str
    factory: Factory
    uses_llm: bool = False
    description: str = ""

    def make(self, **options: Any) -> HypothesisSource:
        return _call(self.factory, f"hypothesis source {self.name!r}", **options)

    def accepts(self, option: str) -> bool:
        """Whether the factory takes keyword ``option`` (or any keyword, ``**kwargs``)."""
        import inspect

        fn = load_object(self.factory) if isinstance(self.factory, str) else self.factory
        try:
            params = inspect.signature(fn).parameters.values()
        except (TypeError, ValueError):
            return False
        return any(p.name == option or p.kind is p.VAR_KEYWORD for p in params)


@dataclass(frozen=True)
class WorldInfo:
    """A world (backend): ``factory(params)`` returns a ``types.World``.

    ``identity``: a function returning what, besides the parameters, determines this
    world's results (hashed into the run's identity), or None.
    """

    name: str
    factory: Factory
    description: str = ""
    identity: Factory | None = None

    def make(self, params: Params) -> World:
        return _call(self.factory, f"world {self.name!r}", params)

    def identity_dict(self) -> Any:
        return None if self.identity is None else _call(self.identity, f"world {self.name!r}")


Definedness = Literal["always", "pedestrians", "group"]


@dataclass(frozen=True)
class MetricInfo:
    """A per-episode metric (an episodes.csv column and a row of Table I).

    Attributes:
        key: the column name.
        compute: ``compute(episode: metrics.EpisodeData) -> float`` (NaN where undefined).
        label: Table I's row label, unit included ("Travel Time (s)").
        short: the axis label in figures.
        category: Table I's group ("Safety", "Social Compliance", "Efficiency", "Comfort").
        unit: SI unit ("" for counts and rates).
        higher_is_better: the ranking direction.
        defined_when: "always", or "pedestrians" / "group": the statistics mark the cell
            undefined in a scenario without pedestrians / without a social group.
        binary: a 0/1 outcome (Cochran's Q and McNemar instead of Friedman and Conover).
        table_order: position in Table I (ascending); the csv keeps registration order.
    """

    key: str
    compute: Factory
    label: str
    short: str
    category: str
    unit: str = ""
    higher_is_better: bool = False
    defined_when: Definedness = "always"
    binary: bool = False
    table_order: int = 1000

    @property
    def direction(self) -> str:
        return "high to low" if self.higher_is_better else "low to high"


Entry = MethodInfo | SourceInfo | WorldInfo | MetricInfo
_TYPES: dict[str, type] = {
    "method": MethodInfo,
    "source": SourceInfo,
    "world": WorldInfo,
    "metric": MetricInfo,
}
_REGISTRY: dict[str, dict[str, Any]] = {k: {} for k in _TYPES}
_BUILTIN: dict[str, tuple[str, ...]] = {}
_PLUGIN_TOKENS: dict[str, dict[str, str]] = {k: {} for k in _TYPES}
_ENTRY_POINTS_LOADED: set[str] = set()


def _key(entry: Any) -> str:
    return entry.key if isinstance(entry, MetricInfo) else entry.name


def register(entry: Entry, *, replace: bool = False) -> Entry:
    """Add an entry to its kind's registry (a name registered twice is an error)."""
    kind = next((k for k, t in _TYPES.items() if isinstance(entry, t)), None)
    if kind is None:
        raise ConfigError(f"register: not a registry entry: {entry!r}")
    name = _key(entry)
    check_name(name, f"{kind} name")
    table = _REGISTRY[kind]
    if name in table and not replace and table[name] != entry:
        raise ConfigError(f"{kind} {name!r} is already registered")
    table[name] = entry
    return entry


def _entry_from_object(kind: str, obj: Any, where: str) -> Any:
    """An entry from a plug-in object: an entry itself, or a factory with ``name``."""
    entry_type = _TYPES[kind]
    if isinstance(obj, entry_type):
        return obj
    name = getattr(obj, "name", None)
    if kind == "metric" or not callable(obj) or not isinstance(name, str):
        raise ConfigError(
            f"{where}: expected a {entry_type.__name__} or a factory with a 'name' attribute"
            f", got {obj!r}"
        )
    if kind == "method":
        return MethodInfo(
            name=name,
            factory=obj,
            display=str(getattr(obj, "display_name", "") or name),
            color=str(getattr(obj, "color", DEFAULT_COLOR)),
            uses_hypotheses=bool(getattr(obj, "uses_hypotheses", False)),
            description=(obj.__doc__ or "").strip().split("\n")[0],
        )
    if kind == "source":
        return SourceInfo(name=name, factory=obj, uses_llm=bool(getattr(obj, "uses_llm", False)))
    return WorldInfo(name=name, factory=obj)


def _load_entry_points(kind: str) -> None:
    if kind in _ENTRY_POINTS_LOADED:
        return
    _ENTRY_POINTS_LOADED.add(kind)
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUPS[kind]):
        where = f"entry point {ep.name!r} ({ENTRY_POINT_GROUPS[kind]})"
        entry = _entry_from_object(kind, load_object(ep.value, where), where)
        if _key(entry) not in _REGISTRY[kind]:
            register(entry)


def load_plugin(kind: Kind, token: str, where: str = "") -> Any:
    """Import a ``module:attribute`` token, register what it names and return the entry."""
    where = where or f"{kind} {token!r}"
    entry = _entry_from_object(kind, load_object(token, where), where)
    register(entry)
    _PLUGIN_TOKENS[kind][_key(entry)] = token
    return entry


def plugin_tokens() -> dict[str, dict[str, str]]:
    """``{kind: {name: token}}`` of the plug-ins loaded from tokens in this process
    (passed to worker processes, which call :func:`load_plugins`)."""
    return {k: dict(v) for k, v in _PLUGIN_TOKENS.items() if v}


def load_plugins(tokens: dict[str, dict[str, str]] | None) -> None:
    """Load the plug-ins of :func:`plugin_tokens` (in a worker process)."""
    for kind, by_name in (tokens or {}).items():
        for name, token in by_name.items():
            if name not in _REGISTRY[kind]:
                load_plugin(kind, token)  # type: ignore[arg-type]


def get(kind: Kind, name: str, where: str = "") -> Any:
    """The entry ``name`` of ``kind`` (a ``module:attribute`` token is loaded first)."""
    table = _REGISTRY[kind]
    if name in table:
        return table[name]
    if isinstance(name, str) and ":" in name:
        return load_plugin(kind, name, where)
    _load_entry_points(kind)
    if name in table:
        return table[name]
    what = {"source": "hypothesis source", "world": "backend"}.get(kind, kind)
    raise ConfigError(
        f"{where + ': ' if where else ''}unknown {what} {name!r}; valid: {names(kind)}"
    )


def names(kind: Kind, builtin_only: bool = False) -> list[str]:
    """Registered names of ``kind`` in registration order (entry points included)."""
    if builtin_only:
        return list(_BUILTIN[kind])
    _load_entry_points(kind)
    return list(_REGISTRY[kind])


def resolve_names(kind: Kind, values: Iterable[str], where: str) -> list[str]:
    """Validated names for ``values`` (tokens are loaded and replaced by their names)."""
    return [_key(get(kind, v, where)) for v in values]


# --------------------------------------------------------------------------- shortcuts
def method(name: str) -> MethodInfo:
    return get("method", name)


def source(name: str) -> SourceInfo:
    return get("source", name)


def world(name: str) -> WorldInfo:
    return get("world", name)


def metric(key: str) -> MetricInfo:
    return get("metric", key)


def method_names() -> list[str]:
    return names("method")


def source_names() -> list[str]:
    return names("source")


def world_names() -> list[str]:
    return names("world")


def metrics() -> list[MetricInfo]:
    """Every metric in csv (registration) order."""
    _load_entry_points("metric")
    return list(_REGISTRY["metric"].values())


def table_metrics() -> list[MetricInfo]:
    """Every metric in Table I's order."""
    return sorted(metrics(), key=lambda m: m.table_order)


def display(method_name: str) -> str:
    """A method's display name (the name itself for an unknown method)."""
    entry = _REGISTRY["method"].get(method_name)
    return (entry.display or entry.name) if entry is not None else method_name


def color(method_name: str) -> str:
    entry = _REGISTRY["method"].get(method_name)
    return entry.color if entry is not None else DEFAULT_COLOR


def uses_hypotheses(method_names_: Iterable[str]) -> bool:
    """Whether any of the methods takes a hypothesis source."""
    return any(method(m).uses_hypotheses for m in method_names_)


def proposed_method() -> str | None:
    """The paper's own method (Table I's green cells), if one is registered."""
    return next((m.name for m in _REGISTRY["method"].values() if m.proposed), None)


def is_finite(value: Any) -> bool:
    try:
        return math.isfinite(float(value))
    except (TypeError, ValueError):
        return False


# --------------------------------------------------------------------------- built-ins
for _entry in (
    MethodInfo(
        "saatt",
        "saatt_mj.nav.saatt:SAATTMethod",
        display="SAATT",
        color="#2ca02c",
        uses_hypotheses=True,
        proposed=True,
        description="SAATT Nav: hypotheses scored by rollouts drive the rule planner",
    ),
    MethodInfo(
        "astar",
        "saatt_mj.nav.astar:AStarMethod",
        display="A*",
        color="#d62728",
        description="A* on a grid, pedestrians as static obstacles",
    ),
    MethodInfo(
        "sfm",
        "saatt_mj.nav.sfm:SFMMethod",
        display="SFM",
        color="#1f77b4",
        description="the social force model",
    ),
    MethodInfo(
        "ablation",
        "saatt_mj.nav.saatt:AblationMethod",
        display="Ablation",
        color="#ff7f0e",
        description="SAATT's rule planner, every pedestrian constant velocity",
    ),
    SourceInfo(
        "llm",
        "saatt_mj.hypotheses.llm.source:LLMSource",
        uses_llm=True,
        description="a local language model (SmolLM2-135M)",
    ),
    SourceInfo(
        "heuristic",
        "saatt_mj.hypotheses.heuristic:HeuristicSource",
        description="rules on the observed motion",
    ),
    SourceInfo(
        "oracle",
        "saatt_mj.hypotheses.oracle:OracleSource",
        description="the layout's true intents and groups (SAATT's upper bound)",
    ),
    WorldInfo("2d", "saatt_mj.worlds:make_2d", description="the paper's kinematic world"),
    WorldInfo(
        "mujoco",
        "saatt_mj.worlds:make_mujoco",
        description="MuJoCo rigid-body physics (dm_control composer)",
    ),
    WorldInfo(
        "2d-calibrated",
        "saatt_mj.worlds:make_2d_calibrated",
        description="the kinematic world with the drive response fitted to MuJoCo",
        identity="saatt_mj.worlds:calibrated_identity",
    ),
    # episodes.csv order (registration order); Table I order in table_order
    MetricInfo(
        "success",
        "saatt_mj.metrics.core:success",
        label="Success Rate",
        short="Success",
        category="Efficiency",
        higher_is_better=True,
        binary=True,
        table_order=6,
    ),
    MetricInfo(
        "collision_count",
        "saatt_mj.metrics.core:collision_count",
        label="Collision Count",
        short="Collisions",
        category="Safety",
        unit="steps",
        defined_when="pedestrians",
        table_order=1,
    ),
    MetricInfo(
        "min_ped_distance",
        "saatt_mj.metrics.core:min_ped_distance",
        label="Minimum Pedestrian Distance (m)",
        short="Min ped dist",
        category="Safety",
        unit="m",
        higher_is_better=True,
        defined_when="pedestrians",
        table_order=2,
    ),
    MetricInfo(
        "bubble_intrusion_steps",
        "saatt_mj.metrics.core:bubble_intrusion_steps",
        label="Bubble Intrusion Steps",
        short="Bubble steps",
        category="Social Compliance",
        unit="steps",
        defined_when="group",
        table_order=3,
    ),
    MetricInfo(
        "travel_time",
        "saatt_mj.metrics.core:travel_time",
        label="Travel Time (s)",
        short="Travel time",
        category="Efficiency",
        unit="s",
        table_order=4,
    ),
    MetricInfo(
        "path_length",
        "saatt_mj.metrics.core:path_length",
        label="Path Length (m)",
        short="Path length",
        category="Efficiency",
        unit="m",
        table_order=5,
    ),
    MetricInfo(
        "mean_angular_velocity",
        "saatt_mj.metrics.core:mean_angular_velocity",
        label="Mean Angular Velocity (rad/s)",
        short="Mean |omega|",
        category="Comfort",
        unit="rad/s",
        table_order=7,
    ),
    MetricInfo(
        "mean_jerk",
        "saatt_mj.metrics.core:mean_jerk",
        label="Mean Jerk (m/s^3)",
        short="Mean jerk",
        category="Comfort",
        unit="m/s^3",
        table_order=8,
    ),
):
    register(_entry)
_BUILTIN.update({k: tuple(v) for k, v in _REGISTRY.items()})
del _entry

# When a metric with ``defined_when`` = condition is undefined in a scenario: the
# condition's test over the scenario's csv rows, and the reason the statistics give.
CONDITIONS: dict[str, tuple[Callable[[list[dict[str, Any]]], bool], str]] = {
    "always": (lambda rows: True, ""),
    "pedestrians": (
        lambda rows: any(is_finite(r.get("min_ped_distance")) for r in rows),
        "no pedestrians in this scenario",
    ),
    "group": (
        lambda rows: any(is_finite(r.get("bubble_intrusion_steps")) for r in rows),
        "no social group in this scenario",
    ),
}

"""Scenario specs (tasks/*.toml) -> validated :class:`ScenarioSpec` -> ``Layout`` per seed."""

from saatt_mj.scenarios.spec import ScenarioSpec, available, load

__all__ = ["ScenarioSpec", "available", "load"]

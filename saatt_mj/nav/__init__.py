"""Navigation methods: Observation -> Command (+ Decision). All share pure pursuit.

The methods are entries of :mod:`saatt_mj.registry` (name, factory, display name,
colour, whether they use a hypothesis source); docs/extending.md shows how to add one.
"""

from __future__ import annotations

from saatt_mj import registry
from saatt_mj.hypotheses.base import HypothesisSource
from saatt_mj.params import Params
from saatt_mj.types import Method

METHODS: tuple[str, ...] = tuple(registry.names("method", builtin_only=True))


def make_method(name: str, params: Params, hypotheses: HypothesisSource | None = None) -> Method:
    """A fresh method by name (or ``module:attribute``); ``hypotheses`` is the source of a
    method that uses one (required there, ignored elsewhere)."""
    return registry.method(name).make(params, hypotheses)

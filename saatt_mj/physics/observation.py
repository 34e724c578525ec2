"""A lighter observation updater for the composer environment (same observations).

dm_control's :class:`~dm_control.composer.observation.Updater` plans an update schedule
and runs a delay/buffer simulation for every enabled observable at every control step
(``prepare_for_next_control_step``), then copies each value through a buffer. For the
observables this project enables (read every physics step, no delay, a buffer of one,
no aggregator) and composer running one physics step per control step (the fused
substeps), the delivered observation is simply the value read after the last update:
:class:`PlainUpdater` reads it then and skips the planning. Any other configuration
(a delay, a longer buffer, an aggregator, several composer substeps) goes through the
base class unchanged.
"""

from __future__ import annotations

import numpy as np
from dm_control.composer.observation import updater
from dm_control.composer.observation.observable import MJCFFeature

_DEFAULTS = {
    "update_interval": updater.DEFAULT_UPDATE_INTERVAL,
    "delay": updater.DEFAULT_DELAY,
    "buffer_size": updater.DEFAULT_BUFFER_SIZE,
}


def _plain(enabled) -> bool:
    """Read every step, delivered at once, one value kept, no aggregation."""
    obs = enabled.observable
    if obs.aggregator is not None:
        return False
    for attr, default in _DEFAULTS.items():
        value = getattr(enabled, attr)
        if callable(value) or value != default:
            return False
    return True


def _reader(enabled, physics):
    """The observation's value as a fresh array: for an uncorrupted ``MJCFFeature``, the
    MuJoCo array indexed directly (what its binding copies from on every read), else the
    observable's own callable wrapped in ``np.array``. The direct reader is only used
    where it gives the callable's value exactly (checked here, once per reset)."""
    obs, call = enabled.observable, enabled.observation_callable
    plain = lambda: np.array(call())  # noqa: E731
    if not isinstance(obs, MJCFFeature) or obs.corruptor is not None or obs._index is not None:
        return plain
    try:
        binding = physics.bind(obs._mjcf_element)
        array, index = binding._get_cached_array_and_index(obs._kind)
        if isinstance(index, list) and all(type(i) is int for i in index):
            index = np.array(index, dtype=np.intp)  # the same fancy index, converted once
        direct = lambda: array[index]  # noqa: E731
        expected, got = np.array(call()), direct()
        if not (
            isinstance(got, np.ndarray)
            and got.dtype == expected.dtype
            and got.shape == expected.shape
            and np.array_equal(got, expected)
            and not np.shares_memory(got, array)
        ):
            return plain
    except Exception:  # noqa: BLE001 - dm_control internals moved: the plain path
        return plain
    return direct


class PlainUpdater(updater.Updater):
    """``Updater`` with a fast path when every enabled observable is plain (see module)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._fast = False
        self._names: tuple[str, ...] = ()
        self._callables: tuple = ()
        self._values: dict[str, np.ndarray] = {}
        self._dict_type = dict
        self._handed_out = False

    def reset(self, physics, random_state) -> None:
        super().reset(physics, random_state)
        structure = self._enabled_structure
        self._fast = (
            not self._is_nested
            and self._physics_steps_per_control_step == 1
            and self._strip_singleton_buffer_dim
            and all(_plain(e) for e in structure.values())
        )
        if self._fast:
            self._names = tuple(structure)
            self._callables = tuple(_reader(e, physics) for e in structure.values())
            # The base class already took the first reading (at time 0) into its buffers.
            self._dict_type = type(structure)
            self._values = self._dict_type((n, e.buffer.read(0)) for n, e in structure.items())
            self._handed_out = False

    @property
    def fast(self) -> bool:
        """The fast path is on (decided at every reset)."""
        return self._fast

    def prepare_for_next_control_step(self) -> None:
        if not self._fast:
            super().prepare_for_next_control_step()

    def update(self) -> None:
        if not self._fast:
            super().update()
            return
        self._step_counter += 1
        # Fresh arrays (the buffer's copy of the value; a binding may return a live view).
        self._values = self._dict_type(
            zip(self._names, [f() for f in self._callables], strict=True)
        )
        self._handed_out = False

    def get_observation(self):
        if not self._fast:
            return super().get_observation()
        # Fresh arrays for every caller, as the base class's buffer.read gives.
        if self._handed_out:
            return self._dict_type((n, v.copy()) for n, v in self._values.items())
        self._handed_out = True
        return self._dict_type(self._values)

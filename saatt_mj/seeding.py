"""One seed derivation: every random stream of an episode comes from its seed and a name.

``stream_rng(seed, "saatt")`` is the method's generator, ``stream_rng(seed, "A")`` the
scenario's layout sampler, ``stream_seed32(seed, "physics")`` the physics'
``random_state``: independent streams, identical for the same seed on any machine.
"""

from __future__ import annotations

import zlib

import numpy as np


def stream_key(seed: int, stream: str) -> list[int]:
    """The entropy of one named stream of an episode seed."""
    return [int(seed), zlib.crc32(stream.encode())]


def stream_rng(seed: int, stream: str) -> np.random.Generator:
    """A generator for one named stream of randomness of an episode seed."""
    return np.random.default_rng(stream_key(seed, stream))


def stream_seed32(seed: int, stream: str) -> int:
    """A 32-bit seed for one named stream (for APIs that take an int, e.g. dm_control)."""
    return int(np.random.SeedSequence(stream_key(seed, stream)).generate_state(1)[0])

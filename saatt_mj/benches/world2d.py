"""2D-world figures: ``world2d_episode_rtf`` and ``saatt_step_ms`` (see :mod:`saatt_mj.benches`)."""

from __future__ import annotations

import statistics
import time

import numpy as np

from saatt_mj.episode import run_episode
from saatt_mj.hypotheses import make_source
from saatt_mj.nav import make_method
from saatt_mj.params import Params
from saatt_mj.scenarios import load
from saatt_mj.world2d import World2D


def world2d_rtf(episodes: int = 7) -> dict[str, float]:
    """A* in scenario C on the 2D world: median simulated seconds per wall second."""
    params, spec = Params(), load("C")
    rtfs = []
    for seed in range(episodes):
        started = time.perf_counter()
        result = run_episode(
            World2D(params.env), make_method("astar", params), spec.sample(seed), params
        )
        rtfs.append(result.trajectory.t[-1] / (time.perf_counter() - started))
    return {"world2d_episode_rtf": round(statistics.median(rtfs), 1)}


def saatt_step(episodes: int = 3) -> dict[str, float]:
    """Median wall time (ms) of one SAATT step (heuristic source) in scenarios B and C."""
    params = Params()
    times = []
    for name in ("B", "C"):
        spec = load(name)
        for seed in range(episodes):
            method = make_method("saatt", params, make_source("heuristic"))
            world = World2D(params.env)
            layout = spec.sample(seed)
            obs = world.reset(layout)
            method.reset(layout, np.random.default_rng(seed))
            for _ in range(60):
                started = time.perf_counter()
                command, _ = method.act(obs)
                times.append((time.perf_counter() - started) * 1000.0)
                obs = world.step(command)
    return {
        "saatt_step_ms": round(statistics.median(times), 3),
        "saatt_step_p95_ms": round(sorted(times)[int(0.95 * len(times))], 3),
    }

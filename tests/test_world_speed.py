"""The fast paths of the worlds give exactly the numbers of the plain code they replace.

* ``astar_grid`` (neighbour and heuristic tables, a byte grid, closed cells as g_cost
  -inf, the two-addition loop for cells with no blocked neighbour) against the plain
  search it replaced (the 6dea871 version, kept here), on random grids: the same paths.
* ``AStarMethod.occupancy`` (each pedestrian's disc tested on a window around it)
  against the test on the whole grid, pedestrians inside, at and beyond the walls.
* ``DiffDriveAdapter`` (scalar min/max) against the np.clip formulation.
* The composer environment's ``PlainUpdater`` against dm_control's own ``Updater``:
  the same observations, bit for bit, over an episode with contacts.
"""

from __future__ import annotations

import heapq
import math

import numpy as np
import pytest

from saatt_mj.nav.astar import _MOVES, _SQRT2, BLOCKED_COST, AStarMethod, astar_grid
from saatt_mj.params import Params
from saatt_mj.physics.adapter import DiffDriveAdapter
from saatt_mj.types import Command, Layout, Observation, PedestrianState, WheelchairState


def plain_astar(blocked, start, goal):
    """The search as it was before the tables (same heap entries, same update rule)."""
    rows, cols = blocked.shape
    n = rows * cols
    block = blocked.ravel().tolist()
    s = start[0] * cols + start[1]
    g_idx = goal[0] * cols + goal[1]
    gr, gc = goal
    g_cost = [math.inf] * n
    g_cost[s] = 0.0
    parent = [-2] * n
    parent[s] = -1
    closed = bytearray(n)
    heap = [(0.0, 0.0, s)]
    while heap:
        _, g, cur = heapq.heappop(heap)
        if closed[cur]:
            continue
        if cur == g_idx:
            break
        closed[cur] = 1
        r, c = divmod(cur, cols)
        for dr, dc, step in _MOVES:
            nr, nc = r + dr, c + dc
            if nr < 0 or nc < 0 or nr >= rows or nc >= cols:
                continue
            nxt = nr * cols + nc
            if closed[nxt]:
                continue
            ng = g + (step * BLOCKED_COST if block[nxt] else step)
            if ng < g_cost[nxt]:
                g_cost[nxt] = ng
                parent[nxt] = cur
                ar, ac = abs(nr - gr), abs(nc - gc)
                h = (ar + ac) + (_SQRT2 - 2.0) * min(ar, ac)
                heapq.heappush(heap, (ng + h, ng, nxt))
    if parent[g_idx] == -2:
        return [start]
    path = []
    cur = g_idx
    while cur != -1:
        path.append(divmod(cur, cols))
        cur = parent[cur]
    return path[::-1]


@pytest.mark.parametrize("shape", [(1, 1), (1, 6), (9, 7), (40, 60), (100, 100)])
def test_astar_grid_gives_the_plain_search_paths(shape) -> None:
    rng = np.random.default_rng(sum(shape))
    rows, cols = shape
    for _ in range(25):
        blocked = rng.random(shape) < rng.uniform(0.0, 0.6)
        rr, cc = np.ogrid[:rows, :cols]
        for _ in range(int(rng.integers(0, 4))):
            r0, c0, rad = rng.integers(0, rows), rng.integers(0, cols), rng.integers(1, 12)
            blocked |= (rr - r0) ** 2 + (cc - c0) ** 2 < rad**2
        start = (int(rng.integers(0, rows)), int(rng.integers(0, cols)))
        goal = (int(rng.integers(0, rows)), int(rng.integers(0, cols)))
        assert astar_grid(blocked, start, goal) == plain_astar(blocked, start, goal)


def _obs(peds: list[tuple[float, float]], width: float, height: float) -> Observation:
    return Observation(
        step=0,
        t_s=0.0,
        wheelchair=WheelchairState(1.0, 1.0, 0.0, 0.0, 0.0),
        pedestrians=tuple(
            PedestrianState(i, x, y, 0.0, 0.0, 0.3, 0.0, 0.0) for i, (x, y) in enumerate(peds)
        ),
        goal=(width - 1.0, height - 1.0),
        room_width_m=width,
        room_height_m=height,
    )


def test_occupancy_window_equals_the_whole_grid_test() -> None:
    params = Params()
    method = AStarMethod(params)
    width, height = 10.0, 8.0
    layout = Layout(
        scenario="T",
        seed=0,
        start=(1.0, 1.0, 0.0),
        goal=(width - 1.0, height - 1.0),
        pedestrians=(),
        room_width_m=width,
        room_height_m=height,
    )
    method.reset(layout, np.random.default_rng(0))
    rng = np.random.default_rng(3)
    infl = params.astar.ped_inflation_m
    points = [tuple(p) for p in rng.uniform(-2.0, 12.0, size=(200, 2))]
    points += [(0.0, 0.0), (width, height), (0.05, 4.0), (5.0, 5.0), (-0.8, 3.0), (30.0, 3.0)]
    points += [(0.1 * k + 1e-12, 0.1 * k) for k in range(-10, 110)]  # on cell edges
    for k in range(0, len(points), 3):
        peds = points[k : k + 3]
        expected = method._static.copy()
        for x, y in peds:
            d2 = (method._centres[..., 0] - x) ** 2 + (method._centres[..., 1] - y) ** 2
            expected |= d2 < infl**2
        assert np.array_equal(method.occupancy(_obs(peds, width, height)), expected)


def test_adapter_matches_the_clip_formulation() -> None:
    adapter = DiffDriveAdapter(0.17, 0.52, 0.1, 1.5, 1.2, max_wheel_speed_radps=9.0)
    rng = np.random.default_rng(0)
    v_cmd = 0.0
    values = list(rng.normal(0.0, 3.0, size=(400, 2)))
    values += [(np.inf, 0.0), (np.nan, -0.0), (-0.0, np.nan), (0.0, -np.inf), (-50.0, 50.0)]
    for a_raw, w_raw in values:
        a = float(a_raw) if np.isfinite(a_raw) else 0.0
        w = float(w_raw) if np.isfinite(w_raw) else 0.0
        v_cmd = float(np.clip(v_cmd + a * 0.1, 0.0, 1.5))
        omega = float(np.clip(w, -1.2, 1.2))
        half = 0.5 * omega * 0.52
        expected = np.clip(np.array([v_cmd - half, v_cmd + half]) / 0.17, -9.0, 9.0)
        got = adapter(Command(a_raw, w_raw))
        assert adapter.v_cmd == v_cmd and adapter.omega_cmd == omega
        assert got.dtype == expected.dtype and np.array_equal(got, expected)
        assert np.array_equal(np.signbit(got), np.signbit(expected))


def test_plain_updater_gives_composers_observations() -> None:
    from dm_control import composer

    from saatt_mj.physics.observation import PlainUpdater
    from saatt_mj.physics.task import SocialNavTask
    from saatt_mj.physics.world import make_environment
    from saatt_mj.scenarios import load

    layout = load("C").sample(0)  # the chair meets the crossing pedestrian: contacts
    fast = make_environment(layout, seed=0)
    plain = composer.Environment(
        SocialNavTask(layout),
        random_state=0,
        strip_singleton_obs_buffer_dim=True,
        recompile_mjcf_every_episode=False,
        raise_exception_on_physics_error=True,
    )
    assert isinstance(fast._observation_updater, PlainUpdater)
    for _ in range(2):  # a second episode reuses the compiled model
        steps = [(fast.reset(), plain.reset())]
        assert fast._observation_updater._fast
        wheels = np.full(2, 1.2 / 0.17)
        for _ in range(40):
            steps.append((fast.step(wheels), plain.step(wheels)))
        for a, b in steps:
            assert list(a.observation) == list(b.observation)
            assert a.reward == b.reward and a.discount == b.discount
            for key, value in a.observation.items():
                assert value.dtype == b.observation[key].dtype
                assert np.array_equal(value, b.observation[key]), key
        # every call hands out fresh arrays
        first = fast._observation_updater.get_observation()
        again = fast._observation_updater.get_observation()
        for key in first:
            assert not np.shares_memory(first[key], again[key])
    fast.close()
    plain.close()

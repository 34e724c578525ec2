"""A* on small hand-made grids against a brute-force Dijkstra, and the path follower."""

from __future__ import annotations

import heapq
import math

import numpy as np
import pytest

from saatt_mj.nav.astar import BLOCKED_COST, AStarMethod, astar_grid, lookahead_point
from saatt_mj.params import Params
from saatt_mj.types import Layout, Observation, PedestrianState, WheelchairState

SQ2 = math.sqrt(2.0)
MOVES = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0)]


def step_cost(blocked, a, b):
    """Cost of moving between 8-neighbours a -> b: length (1 or sqrt 2), x BLOCKED_COST
    into a blocked cell."""
    dr, dc = abs(a[0] - b[0]), abs(a[1] - b[1])
    assert max(dr, dc) == 1, f"{a} -> {b} are not neighbours"
    length = SQ2 if dr and dc else 1.0
    return length * (BLOCKED_COST if blocked[b] else 1.0)


def path_cost(blocked, path):
    return sum(step_cost(blocked, a, b) for a, b in zip(path[:-1], path[1:], strict=True))


def dijkstra(blocked, start, goal):
    """Plain Dijkstra over every cell (no heuristic): the reference optimum."""
    rows, cols = blocked.shape
    dist = {start: 0.0}
    heap = [(0.0, start)]
    done = set()
    while heap:
        d, cur = heapq.heappop(heap)
        if cur in done:
            continue
        done.add(cur)
        if cur == goal:
            return d
        for dr, dc in MOVES:
            nxt = (cur[0] + dr, cur[1] + dc)
            if not (0 <= nxt[0] < rows and 0 <= nxt[1] < cols):
                continue
            nd = d + step_cost(blocked, cur, nxt)
            if nd < dist.get(nxt, math.inf):
                dist[nxt] = nd
                heapq.heappush(heap, (nd, nxt))
    return math.inf


def check_path(blocked, path, start, goal):
    assert tuple(path[0]) == tuple(start) and tuple(path[-1]) == tuple(goal)
    rows, cols = blocked.shape
    for r, c in path:
        assert 0 <= r < rows and 0 <= c < cols
    return path_cost(blocked, path)


def test_free_grid_octile():
    blocked = np.zeros((6, 8), bool)
    path = astar_grid(blocked, (0, 0), (3, 7))
    # 3 diagonal + 4 straight moves
    assert check_path(blocked, path, (0, 0), (3, 7)) == pytest.approx(3 * SQ2 + 4)
    assert len(path) == 8
    assert astar_grid(blocked, (2, 2), (2, 2)) == [(2, 2)]


def test_wall_forces_detour():
    # 5 x 5, a wall in column 2 over rows 0-3; the only gap is (4, 2).
    #   S . # . G
    #   . . # . .
    #   . . # . .
    #   . . # . .
    #   . . . . .
    blocked = np.zeros((5, 5), bool)
    blocked[0:4, 2] = True
    path = astar_grid(blocked, (0, 0), (0, 4))
    cost = check_path(blocked, path, (0, 0), (0, 4))
    # (0,0) -> (4,2): 2 diagonal + 2 straight; (4,2) -> (0,4): the same: 4 + 4 sqrt 2 = 9.657
    assert cost == pytest.approx(4 + 4 * SQ2)
    assert (4, 2) in path
    assert not any(blocked[c] for c in path)
    # going through the wall would cost 1 + 50 + 1 + 1 = 53: much worse
    assert cost < 1 + BLOCKED_COST + 2


def test_thin_wall_crossed_when_no_way_around():
    # a full wall: crossing it once is the cheapest (blocked cells are costly, not forbidden)
    blocked = np.zeros((3, 5), bool)
    blocked[:, 2] = True
    path = astar_grid(blocked, (1, 0), (1, 4))
    cost = check_path(blocked, path, (1, 0), (1, 4))
    assert cost == pytest.approx(3 + BLOCKED_COST)
    assert sum(bool(blocked[c]) for c in path) == 1


def test_start_inside_blocked_zone():
    blocked = np.zeros((5, 5), bool)
    blocked[0:2, 0:2] = True  # the start stands inside an inflated zone
    path = astar_grid(blocked, (0, 0), (4, 4))
    cost = check_path(blocked, path, (0, 0), (4, 4))
    # every neighbour of the start is blocked: the cheapest exit enters (0, 1) or (1, 0)
    # straight (50), then 1 straight + 3 diagonal free moves: 51 + 3 sqrt 2
    assert cost == pytest.approx(dijkstra(blocked, (0, 0), (4, 4)))
    assert cost == pytest.approx(51 + 3 * SQ2)


@pytest.mark.parametrize("seed", range(25))
def test_optimal_against_dijkstra(seed):
    rng = np.random.default_rng(seed)
    rows, cols = int(rng.integers(4, 10)), int(rng.integers(4, 10))
    blocked = rng.random((rows, cols)) < 0.35
    cells = [(r, c) for r in range(rows) for c in range(cols)]
    start = cells[int(rng.integers(len(cells)))]
    goal = cells[int(rng.integers(len(cells)))]
    path = astar_grid(blocked, start, goal)
    cost = check_path(blocked, path, start, goal)
    assert cost == pytest.approx(dijkstra(blocked, start, goal), rel=1e-12)


def test_lookahead_point():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [1.0, 3.0]])
    assert lookahead_point(path, np.array([0.0, 0.0]), 0.4) == pytest.approx([0.4, 0.0])
    assert lookahead_point(path, np.array([0.0, 0.0]), 1.5) == pytest.approx([1.0, 0.5])
    # measured from the vertex nearest the position: (1, 1)
    assert lookahead_point(path, np.array([1.1, 0.9]), 1.5) == pytest.approx([1.0, 2.5])
    # beyond the end: the last point
    assert lookahead_point(path, np.array([0.0, 0.0]), 10.0) == pytest.approx([1.0, 3.0])
    assert lookahead_point(path[:1], np.array([5.0, 5.0]), 1.0) == pytest.approx([0.0, 0.0])


def _obs(wc_xy, goal, peds=()):
    return Observation(
        step=0,
        t_s=0.0,
        wheelchair=WheelchairState(wc_xy[0], wc_xy[1], math.pi / 2, 0.0),
        pedestrians=tuple(PedestrianState(i, x, y, 0.0, 0.0) for i, (x, y) in enumerate(peds)),
        goal=goal,
        room_width_m=10.0,
        room_height_m=10.0,
    )


def test_method_occupancy_and_plan_around_pedestrian():
    params = Params()
    m = AStarMethod(params)
    m.reset(
        Layout("T", 0, 10.0, 10.0, (5.0, 1.0, math.pi / 2), (5.0, 9.0)), np.random.default_rng(0)
    )
    obs = _obs((5.0, 1.0), (5.0, 9.0), peds=[(5.0, 5.0)])
    occ = m.occupancy(obs)
    assert occ.shape == (100, 100)  # 10 m / 0.1 m
    # cell (row 50, col 50) has centre (5.05, 5.05): inside the 0.8 m disc; col 57 (0.75 m
    # away) is inside, col 59 (0.95 m away) is free
    assert occ[50, 50] and occ[50, 57] and not occ[50, 59]
    # walls inflated by 0.45 m: centres 0.05..0.45 blocked (cols 0-3), 0.55 free
    assert occ[20, 3] and not occ[20, 5] and occ[20, 96] and not occ[20, 94]
    path = m.plan(obs)
    assert path[0] == pytest.approx([5.0, 1.0]) and path[-1] == pytest.approx([5.0, 9.0])
    # every path vertex keeps clear of the pedestrian's inflated disc
    d = np.linalg.norm(path - np.array([5.0, 5.0]), axis=1)
    assert d.min() >= params.astar.ped_inflation_m - 0.1
    # and the detour is short: at most the straight line plus a swing around the 0.8 m disc
    length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
    assert 8.0 < length < 8.0 + 1.5
    cmd, dec = m.act(obs)
    assert dec.v_ref == params.planner.v_nom_mps
    assert math.dist(dec.waypoint, (5.0, 1.0)) == pytest.approx(params.astar.lookahead_m, abs=0.1)


def test_search_reads_only_cells_it_leaves_finite():
    # Flipping any flag where g_cost is inf leaves the path unchanged (plan() relies on it).
    from saatt_mj.nav.astar import _search

    rng = np.random.default_rng(3)
    blocked = np.zeros((30, 30), bool)
    blocked[10:20, 12:15] = True
    path, g_cost = _search(blocked, (2, 13), (27, 13))
    unread = np.flatnonzero(np.isinf(np.array(g_cost)) & (np.array(g_cost) > 0))
    assert 0 < len(unread) < blocked.size
    for flat in rng.choice(unread, 40, replace=False):
        flipped = blocked.copy()
        flipped.flat[flat] = not flipped.flat[flat]
        assert _search(flipped, (2, 13), (27, 13))[0] == path


def test_plan_reuses_only_an_unchanged_search(monkeypatch):
    import saatt_mj.nav.astar as astar

    calls = []
    real = astar._search
    monkeypatch.setattr(astar, "_search", lambda *a: calls.append(a) or real(*a))
    m = AStarMethod(Params())
    m.reset(
        Layout("T", 0, 10.0, 10.0, (5.0, 1.0, math.pi / 2), (5.0, 9.0)), np.random.default_rng(0)
    )
    first = m.plan(_obs((5.0, 1.0), (5.0, 9.0), peds=[(8.5, 3.0)]))
    # same start cell, the pedestrian moved, away from the explored cells: reused
    again = m.plan(_obs((5.01, 1.01), (5.0, 9.0), peds=[(8.4, 3.1)]))
    assert len(calls) == 1
    assert np.array_equal(again[1:-1], first[1:-1])
    # the pedestrian moved onto the explored cells: searched again, and as from scratch
    moved = _obs((5.01, 1.01), (5.0, 9.0), peds=[(5.3, 5.0)])
    path = m.plan(moved)
    assert len(calls) == 2
    fresh = AStarMethod(Params())
    fresh.reset(m._layout, np.random.default_rng(0))
    assert np.array_equal(path, fresh.plan(moved))
    # another start cell: searched again (the fresh method's search was the third)
    m.plan(_obs((5.5, 1.5), (5.0, 9.0), peds=[(5.3, 5.0)]))
    assert len(calls) == 4


@pytest.mark.parametrize(
    ("rows", "cols", "gr", "gc"), [(100, 100, 87, 50), (7, 3, 0, 2), (1, 1, 0, 0)]
)
def test_octile_table_equals_the_cell_loop(rows, cols, gr, gc):
    from saatt_mj.nav.astar import _octile_to

    loop = []
    for r in range(rows):
        for c in range(cols):
            ar, ac = abs(r - gr), abs(c - gc)
            loop.append((ar + ac) + (SQ2 - 2.0) * min(ar, ac))
    table = _octile_to.__wrapped__(rows, cols, gr, gc)
    assert table == tuple(loop) and all(type(h) is float for h in table)

"""The compiled A* search (numba) makes the pure-Python reference's search: the same path
and the same per-cell costs, so the A* baseline drives exactly as before (issue 15)."""

from __future__ import annotations

import numpy as np
import pytest

from saatt_mj.nav.astar import _search, _search_python


@pytest.mark.parametrize("density", [0.0, 0.15, 0.45, 0.9])
def test_the_compiled_search_gives_the_reference_path_and_costs(density):
    rng = np.random.default_rng(int(density * 100))
    for _ in range(25):
        rows, cols = (int(v) for v in rng.integers(1, 70, 2))
        blocked = rng.random((rows, cols)) < density
        start = (int(rng.integers(rows)), int(rng.integers(cols)))
        goal = (int(rng.integers(rows)), int(rng.integers(cols)))
        path, g_cost = _search(blocked, start, goal)
        ref_path, ref_g = _search_python(blocked, start, goal)
        assert path == ref_path
        assert np.array_equal(g_cost, np.asarray(ref_g))
        assert path[0] == start[0] * cols + start[1] and path[-1] == goal[0] * cols + goal[1]


def test_ties_between_equal_paths_break_as_the_reference_breaks_them():
    # an open room: many paths of equal cost, and the pop order picks one of them
    blocked = np.zeros((40, 60), bool)
    blocked[10:30, 25] = True  # a wall to go round, equal either way
    for start, goal in [((20, 5), (20, 55)), ((0, 0), (39, 59)), ((39, 0), (0, 59))]:
        assert _search(blocked, start, goal)[0] == _search_python(blocked, start, goal)[0]

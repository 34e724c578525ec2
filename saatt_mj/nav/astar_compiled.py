"""The A* grid search compiled with numba: the same pops, path and ``g_cost`` as the
pure-Python search in :mod:`saatt_mj.nav.astar` (issue 15: the 2D world's episodes were
bound by that search).

Why the same: a heap entry is ``(f, g, cell)``, and no two entries are equal (a cell is
pushed again only with a smaller ``g``), so every correct priority queue pops them in one
order, the order of ``heapq``. The arithmetic is the same IEEE double additions as the
Python loop (``ng = g + step``, ``f = ng + h``; numba does not reorder float operations
without ``fastmath``). ``tests/test_astar_compiled.py`` checks both on random grids.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_SQRT2 = math.sqrt(2.0)
# the moves of astar._MOVES: row step, column step, length (cells)
MOVE_ROWS = np.array([-1, 1, 0, 0, -1, -1, 1, 1], dtype=np.int64)
MOVE_COLS = np.array([0, 0, -1, 1, -1, 1, -1, 1], dtype=np.int64)
MOVE_STEPS = np.array([1.0, 1.0, 1.0, 1.0, _SQRT2, _SQRT2, _SQRT2, _SQRT2])


@njit(cache=True, nogil=True)
def _less(fa: float, ga: float, ca: int, fb: float, gb: float, cb: int) -> bool:
    """(fa, ga, ca) < (fb, gb, cb), as Python compares tuples."""
    if fa != fb:
        return fa < fb
    if ga != gb:
        return ga < gb
    return ca < cb


@njit(cache=True, nogil=True)
def search(
    block: np.ndarray,
    rows: int,
    cols: int,
    start: int,
    goal: int,
    hcost: np.ndarray,
    blocked_cost: float,
    dr: np.ndarray,
    dc: np.ndarray,
    step: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(path as flat cells from ``start`` to ``goal``, per-cell ``g_cost``: ``inf`` where
    never reached, ``-inf`` once closed) on the grid ``block`` (one uint8 per flat cell,
    1 blocked); ``hcost`` the octile heuristic per cell; a blocked cell costs its step
    times ``blocked_cost``; ``dr``/``dc``/``step`` the moves (MOVE_ROWS, MOVE_COLS,
    MOVE_STEPS). Without a path: ``[start]``."""
    n = rows * cols
    g_cost = np.full(n, np.inf)
    parent = np.full(n, -2, dtype=np.int64)  # -2: not reached, -1: the start
    g_cost[start] = 0.0
    parent[start] = -1
    cap = 1024
    hf = np.empty(cap)
    hg = np.empty(cap)
    hc = np.empty(cap, dtype=np.int64)
    hf[0], hg[0], hc[0] = 0.0, 0.0, start
    size = 1
    while size > 0:
        # pop the least entry
        g, cur = hg[0], hc[0]
        size -= 1
        if size > 0:
            lf, lg, lc = hf[size], hg[size], hc[size]
            i = 0
            while True:
                child = 2 * i + 1
                if child >= size:
                    break
                right = child + 1
                if right < size and _less(
                    hf[right], hg[right], hc[right], hf[child], hg[child], hc[child]
                ):
                    child = right
                if not _less(hf[child], hg[child], hc[child], lf, lg, lc):
                    break
                hf[i], hg[i], hc[i] = hf[child], hg[child], hc[child]
                i = child
            hf[i], hg[i], hc[i] = lf, lg, lc
        if g != g_cost[cur]:
            continue  # a stale entry: its cell was reached more cheaply since
        if cur == goal:
            break
        g_cost[cur] = -np.inf  # closed: the relaxation test below skips it
        r = cur // cols
        c = cur - r * cols
        for m in range(8):
            nr = r + dr[m]
            nc = c + dc[m]
            if nr < 0 or nr >= rows or nc < 0 or nc >= cols:
                continue
            nxt = nr * cols + nc
            ng = g + (step[m] * blocked_cost if block[nxt] else step[m])
            if ng < g_cost[nxt]:
                g_cost[nxt] = ng
                parent[nxt] = cur
                nf = ng + hcost[nxt]
                if size == cap:  # grow the heap
                    cap *= 2
                    hf2, hg2, hc2 = np.empty(cap), np.empty(cap), np.empty(cap, dtype=np.int64)
                    hf2[:size], hg2[:size], hc2[:size] = hf[:size], hg[:size], hc[:size]
                    hf, hg, hc = hf2, hg2, hc2
                # push: sift up
                i = size
                size += 1
                while i > 0:
                    up = (i - 1) // 2
                    if not _less(nf, ng, nxt, hf[up], hg[up], hc[up]):
                        break
                    hf[i], hg[i], hc[i] = hf[up], hg[up], hc[up]
                    i = up
                hf[i], hg[i], hc[i] = nf, ng, nxt
    if parent[goal] == -2:
        return np.array([start], dtype=np.int64), g_cost
    length = 0
    cur = goal
    while cur != -1:
        length += 1
        cur = parent[cur]
    path = np.empty(length, dtype=np.int64)
    cur = goal
    for k in range(length - 1, -1, -1):
        path[k] = cur
        cur = parent[cur]
    return path, g_cost

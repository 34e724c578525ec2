"""A* baseline: shortest path on an occupancy grid, replanned every control step.

Pedestrians are inanimate obstacles: discs inflated by ``ped_inflation_m`` around their
current centres; walls are inflated by ``wall_inflation_m``. The path is followed by
pure pursuit towards a lookahead point ``lookahead_m`` ahead along it, at v_nom.
Blocked cells cost ``BLOCKED_COST`` per cell instead of being forbidden, so a path
exists even when the wheelchair already stands inside an inflated zone.
"""

from __future__ import annotations

import functools
import heapq
import math

import numpy as np

from saatt_mj.nav.progress import BackOff, recovery_decision
from saatt_mj.nav.pure_pursuit import pure_pursuit
from saatt_mj.params import Params
from saatt_mj.types import Command, Decision, Layout, Observation, PathTrace

BLOCKED_COST = 50.0
_SQRT2 = math.sqrt(2.0)
_MOVES = (
    (-1, 0, 1.0),
    (1, 0, 1.0),
    (0, -1, 1.0),
    (0, 1, 1.0),
    (-1, -1, _SQRT2),
    (-1, 1, _SQRT2),
    (1, -1, _SQRT2),
    (1, 1, _SQRT2),
)


@functools.lru_cache(maxsize=8)
def _neighbours(rows: int, cols: int) -> tuple[tuple[tuple[int, float, float], ...], ...]:
    """Per flat cell: its in-grid neighbours as (cell, step cost free, step cost blocked),
    in ``_MOVES`` order (built once per grid shape)."""
    table = []
    for r in range(rows):
        for c in range(cols):
            out = []
            for dr, dc, step in _MOVES:
                nr, nc = r + dr, c + dc
                if 0 <= nr < rows and 0 <= nc < cols:
                    out.append((nr * cols + nc, step, step * BLOCKED_COST))
            table.append(tuple(out))
    return tuple(table)


@functools.lru_cache(maxsize=8)
def _free_neighbours(
    rows: int, cols: int
) -> tuple[tuple[tuple[int, ...], ...], tuple[tuple[int, ...], ...]]:
    """Per flat cell: its in-grid straight neighbours and its diagonal ones, each in
    ``_MOVES`` order (straight moves come first there), for cells with no blocked
    neighbour."""
    straight, diagonal = [], []
    for out in _neighbours(rows, cols):
        straight.append(tuple(nxt for nxt, step, _ in out if step == 1.0))
        diagonal.append(tuple(nxt for nxt, step, _ in out if step != 1.0))
    return tuple(straight), tuple(diagonal)


def _near_blocked(blocked: np.ndarray) -> bytes:
    """One byte per flat cell: 1 where the cell or one of its 8 neighbours is blocked.

    Shifts of the flat array by one cell and by one row; at the row ends the first shift
    also marks cells next to the neighbouring row's end, which is harmless (a marked cell
    only takes the general loop, exact for every cell).
    """
    cols = blocked.shape[1]
    flat = blocked.ravel()
    across = flat.copy()
    across[1:] |= flat[:-1]
    across[:-1] |= flat[1:]
    near = across.copy()
    near[cols:] |= across[:-cols]
    near[:-cols] |= across[cols:]
    return near.tobytes()


@functools.lru_cache(maxsize=8)
def _octile_to(rows: int, cols: int, gr: int, gc: int) -> tuple[float, ...]:
    """Per flat cell: the octile-distance heuristic to the goal cell (built once per goal).

    ``(ar + ac) + (sqrt 2 - 2) * min(ar, ac)`` with ``ar``/``ac`` the row/column
    distances: numpy's float64 additions and products round like Python's, so the values
    are the ones a loop over the cells gives.
    """
    ar = np.abs(np.arange(rows) - gr)[:, None]
    ac = np.abs(np.arange(cols) - gc)[None, :]
    h = (ar + ac).astype(float) + (_SQRT2 - 2.0) * np.minimum(ar, ac).astype(float)
    return tuple(h.ravel().tolist())


@functools.lru_cache(maxsize=8)
def _octile_array(rows: int, cols: int, gr: int, gc: int) -> np.ndarray:
    """:func:`_octile_to` as a read-only float64 array (the compiled search's input)."""
    h = np.array(_octile_to(rows, cols, gr, gc))
    h.flags.writeable = False
    return h


def astar_grid(
    blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int]
) -> list[tuple[int, int]]:
    """Least-cost 8-connected path from ``start`` to ``goal`` (row, col cells), inclusive.

    Free cells cost their step length (1 or sqrt 2); blocked cells cost that times
    ``BLOCKED_COST``. The octile-distance heuristic is admissible, so the path is optimal.
    """
    cols = blocked.shape[1]
    return [divmod(cell, cols) for cell in _search(blocked, start, goal)[0]]


def _search(
    blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int]
) -> tuple[list[int], np.ndarray]:
    """:func:`astar_grid`'s path as flat cells (row * cols + col), and its per-cell
    ``g_cost`` at the end of the search (``inf``: never reached, ``-inf``: closed).

    Every cell whose blocked flag the search read ends with a ``g_cost`` other than
    ``inf`` (each read is followed by a relaxation test that leaves the cell finite or
    closed), so a flag changed only at ``inf`` cells cannot change the search.

    Compiled (:mod:`saatt_mj.nav.astar_compiled`, imported on first use: numba's import
    and cached code take about a second); it makes the pops of :func:`_search_python`,
    which is kept as the readable reference the tests compare it with.
    """
    from saatt_mj.nav import astar_compiled as compiled

    rows, cols = blocked.shape
    path, g_cost = compiled.search(
        np.ascontiguousarray(blocked, dtype=np.uint8).ravel(),
        rows,
        cols,
        start[0] * cols + start[1],
        goal[0] * cols + goal[1],
        _octile_array(rows, cols, int(goal[0]), int(goal[1])),
        BLOCKED_COST,
        compiled.MOVE_ROWS,
        compiled.MOVE_COLS,
        compiled.MOVE_STEPS,
    )
    return path.tolist(), g_cost


def _search_python(
    blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int]
) -> tuple[list[int], list[float]]:
    """:func:`_search` in pure Python (heapq), the reference: path and ``g_cost`` list."""
    rows, cols = blocked.shape
    n = rows * cols
    blocked = np.ascontiguousarray(blocked, dtype=bool)
    # One byte per cell (0 free, 1 blocked): indexing bytes is as fast as a list, and
    # building it is a copy instead of n Python objects.
    block = blocked.tobytes()
    near = _near_blocked(blocked)
    s = start[0] * cols + start[1]
    g_idx = goal[0] * cols + goal[1]
    # Flat lists instead of dicts and a set; the neighbours, their step costs and the
    # heuristic come from tables built once per grid shape / goal with the very same
    # arithmetic. The heap entries and the update rule are unchanged, so the pop order
    # and the path are the same.
    nbrs = _neighbours(rows, cols)
    straight, diagonal = _free_neighbours(rows, cols)
    hcost = _octile_to(rows, cols, int(goal[0]), int(goal[1]))
    # g_cost holds the best cost found so far, and -inf once a cell is closed: the
    # relaxation test ``ng < g_cost[nxt]`` then also skips closed cells, and a popped
    # entry is live exactly when its g is its cell's g_cost (a stale entry has a larger
    # g, and pops after the live one by the (f, g, cell) order). Same pops and path as
    # a closed set.
    g_cost = [math.inf] * n
    g_cost[s] = 0.0
    parent = [-2] * n  # -2: not reached, -1: the start
    parent[s] = -1
    heap = [(0.0, 0.0, s)]
    pop, push = heapq.heappop, heapq.heappush
    closed = -math.inf
    while heap:
        _, g, cur = pop(heap)
        if g != g_cost[cur]:
            continue
        if cur == g_idx:
            break
        g_cost[cur] = closed
        if near[cur]:
            for nxt, step, step_blocked in nbrs[cur]:
                ng = g + (step_blocked if block[nxt] else step)
                if ng < g_cost[nxt]:
                    g_cost[nxt] = ng
                    parent[nxt] = cur
                    push(heap, (ng + hcost[nxt], ng, nxt))
        else:
            # No blocked neighbour: every step costs its length; the same neighbours in
            # the same order (straight, then diagonal), two additions instead of eight.
            ng = g + 1.0
            for nxt in straight[cur]:
                if ng < g_cost[nxt]:
                    g_cost[nxt] = ng
                    parent[nxt] = cur
                    push(heap, (ng + hcost[nxt], ng, nxt))
            ng = g + _SQRT2
            for nxt in diagonal[cur]:
                if ng < g_cost[nxt]:
                    g_cost[nxt] = ng
                    parent[nxt] = cur
                    push(heap, (ng + hcost[nxt], ng, nxt))
    if parent[g_idx] == -2:
        return [s], g_cost
    path = []
    cur = g_idx
    while cur != -1:
        path.append(cur)
        cur = parent[cur]
    return path[::-1], g_cost


def lookahead_point(path_xy: np.ndarray, position: np.ndarray, lookahead_m: float) -> np.ndarray:
    """The point ``lookahead_m`` along the path from its vertex nearest ``position``."""
    if len(path_xy) == 1:
        return path_xy[0]
    # np.linalg.norm(d, axis=1) is sqrt(add.reduce(d * d, axis=1)): the same numbers.
    d = path_xy - position
    nearest = int(np.argmin(np.sqrt(np.add.reduce(d * d, axis=1))))
    segs = path_xy[nearest + 1 :] - path_xy[nearest:-1]  # the same rows as one by one
    remaining = lookahead_m
    for k, seg in enumerate(segs, nearest):
        # np.linalg.norm of a 1-D float vector is sqrt(x.dot(x)): the same number.
        length = math.sqrt(seg.dot(seg))
        if length >= remaining:
            return path_xy[k] + seg * (remaining / length)
        remaining -= length
    return path_xy[-1]


class AStarMethod:
    """Grid A* replanned each step, pedestrians as inflated static obstacles."""

    name = "astar"

    def __init__(self, params: Params) -> None:
        self.params = params
        self._static: np.ndarray | None = None
        self._centres: np.ndarray | None = None
        self._layout: Layout | None = None
        # The last search: (blocked, start, goal, path cells, g_cost), see plan().
        self._last: tuple | None = None
        # Off by default: the paper's A* has no recovery (params.recovery.astar).
        self.recovery = BackOff(params, params.recovery.astar)

    def reset(self, layout: Layout, rng: np.random.Generator) -> None:
        del rng  # deterministic method
        self._layout = layout
        self._last = None
        self.recovery.reset()
        res = self.params.astar.resolution_m
        cols = int(round(layout.room_width_m / res))
        rows = int(round(layout.room_height_m / res))
        ys = (np.arange(rows) + 0.5) * res
        xs = (np.arange(cols) + 0.5) * res
        self._centres = np.stack(np.meshgrid(xs, ys), axis=-1)  # (rows, cols, 2) as (x, y)
        infl = self.params.astar.wall_inflation_m
        cx, cy = self._centres[..., 0], self._centres[..., 1]
        self._static = (
            (cx < infl)
            | (cy < infl)
            | (cx > layout.room_width_m - infl)
            | (cy > layout.room_height_m - infl)
        )

    def _cell(self, xy: np.ndarray) -> tuple[int, int]:
        res = self.params.astar.resolution_m
        assert self._static is not None
        rows, cols = self._static.shape
        return (
            min(max(int(xy[1] / res), 0), rows - 1),
            min(max(int(xy[0] / res), 0), cols - 1),
        )

    def occupancy(self, obs: Observation) -> np.ndarray:
        """Blocked cells: inflated walls plus every pedestrian's inflated disc."""
        assert self._static is not None and self._centres is not None
        blocked = self._static.copy()
        infl = self.params.astar.ped_inflation_m
        res = self.params.astar.resolution_m
        rows, cols = blocked.shape
        for ped in obs.pedestrians:
            # Only the cells around the disc can be in it (a cell centre farther than
            # infl along x or y is outside): the same test on that window, with a
            # margin of two cells, gives the same cells as the test on the whole grid.
            if not (math.isfinite(ped.x) and math.isfinite(ped.y)):
                window = (slice(None), slice(None))
            else:
                c0 = min(max(int(math.floor((ped.x - infl) / res)) - 2, 0), cols)
                c1 = min(max(int(math.ceil((ped.x + infl) / res)) + 3, 0), cols)
                r0 = min(max(int(math.floor((ped.y - infl) / res)) - 2, 0), rows)
                r1 = min(max(int(math.ceil((ped.y + infl) / res)) + 3, 0), rows)
                window = (slice(r0, r1), slice(c0, c1))
            centres = self._centres[window]
            d2 = (centres[..., 0] - ped.x) ** 2 + (centres[..., 1] - ped.y) ** 2
            blocked[window] |= d2 < infl**2
        return blocked

    def plan(self, obs: Observation) -> np.ndarray:
        """The current A* path as (n, 2) world points from the wheelchair to the goal."""
        blocked = self.occupancy(obs)
        start, goal = self._cell(obs.wheelchair.xy), self._cell(obs.goal_xy)
        last = self._unchanged_search(blocked, start, goal)
        cells, g_cost = last if last is not None else _search(blocked, start, goal)
        self._last = (blocked, start, goal, cells, g_cost)
        res = self.params.astar.resolution_m
        rows, cols = divmod(np.array(cells), blocked.shape[1])
        path = (np.stack((cols, rows), axis=1) + 0.5) * res  # cell centres as (x, y)
        path[0] = obs.wheelchair.xy
        path[-1] = obs.goal_xy
        return path

    def _unchanged_search(
        self, blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int]
    ) -> tuple[list[int], list[float]] | None:
        """The last search's path (flat cells) and g_cost if this one would repeat it,
        else None.

        A search is a function of the grid shape, its start, its goal and the blocked
        flags it reads, and it reads only cells its g_cost leaves other than ``inf``
        (see :func:`_search`). With the same shape, start and goal cells and no flag
        changed at those cells, it would make the same pops and return the same path.
        """
        if self._last is None:
            return None
        last_blocked, last_start, last_goal, cells, g_cost = self._last
        if start != last_start or goal != last_goal or blocked.shape != last_blocked.shape:
            return None
        changed = np.flatnonzero(blocked != last_blocked)
        if np.any(np.asarray(g_cost)[changed] != math.inf):
            return None
        return cells, g_cost

    def act(self, obs: Observation) -> tuple[Command, Decision]:
        backing = self.recovery.step(obs)
        if backing is not None:
            return recovery_decision(self.name, obs, backing, "A*: ")
        path = self.plan(obs)
        wc = obs.wheelchair
        wp = lookahead_point(path, wc.xy, self.params.astar.lookahead_m)
        v_ref = self.params.planner.v_nom_mps
        cmd = pure_pursuit(wc.x, wc.y, wc.theta, wc.v, (wp[0], wp[1]), v_ref, self.params.pursuit)
        decision = Decision(
            step=obs.step,
            method=self.name,
            command=cmd,
            waypoint=(float(wp[0]), float(wp[1])),
            v_ref=v_ref,
            rationale="A*: shortest grid path, pedestrians as static obstacles",
            plan=PathTrace(path[:: max(1, len(path) // 40)].round(3)),
        )
        return cmd, decision

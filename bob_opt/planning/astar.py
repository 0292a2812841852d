"""A* in the occupancy grid: 26-connected, with the lattice's own distance as heuristic.

A step from cell (i, j, k) to (i+a, j+b, k+c) costs || (a dr, b dh, c dtheta rho) ||:
the Euclidean length in the grid's metric (:attr:`GridSpec.scale`). The heuristic is the
length of the shortest 26-connected path to the goal in an empty grid (the "octile"
distance: as many three-axis diagonal steps as the smallest cell difference, then
two-axis steps, then straight ones), which is exact where nothing is in the way, and
admissible and consistent everywhere: the first time the goal is popped its path is
optimal on the grid. (The Euclidean distance, also admissible, is up to 15 % short of
it and made the search expand several times more cells.)

Start and goal snap to the nearest free cell (in the same metric) when theirs is
occupied; the snap distances are reported.

The search runs compiled (numba, ``cache=True``): the same expansions, heap order
(f, then deeper g, then cell index) and costs as the pure-Python loop kept beside it
(``compiled=False``, for ``bob bench plan``'s comparison), at a fraction of the cost per
expansion. Its work arrays (cost-so-far, parent, a search stamp per cell) are kept per
grid size and reused: a new search only bumps the stamp.
"""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from bob_opt.collision.bounds import HELPER_OPTIONS
from bob_opt.errors import PlanningError
from bob_opt.planning.grid import OccupancyGrid

_OFFSETS = np.array([d for d in itertools.product((-1, 0, 1), repeat=3) if d != (0, 0, 0)])


@dataclass(frozen=True)
class GridPath:
    """Cells from start to goal, shape (m, 3), and the search figures."""

    cells: np.ndarray
    cost: float  # [m] in the grid metric
    expansions: int
    start_snap: float  # [m] how far the start moved to a free cell
    goal_snap: float


def snap_to_free(grid: OccupancyGrid, cell: tuple[int, int, int], max_radius: int = 12,
                 label: str = "cell") -> tuple[tuple[int, int, int], float]:
    """The nearest free cell to ``cell`` and its distance [m]; PlanningError if none
    within ``max_radius`` cells."""
    occ = grid.occupied
    if not occ[cell]:
        return cell, 0.0
    scale = grid.spec.scale
    lo = np.maximum(np.array(cell) - max_radius, 0)
    hi = np.minimum(np.array(cell) + max_radius + 1, occ.shape)
    window = occ[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]
    free = np.argwhere(~window)
    if len(free) == 0:
        raise PlanningError(f"no free grid cell within {max_radius} cells of the {label}")
    d = np.linalg.norm((free + lo - np.array(cell)) * scale, axis=1)
    best = int(np.argmin(d))
    i, j, k = (int(v) for v in free[best] + lo)
    return (i, j, k), float(d[best])


def _h_py(a: int, b: int, c: int, sx: float, sy: float, sz: float) -> float:
    """The heuristic for cell differences (a, b, c) on axes of lengths (sx, sy, sz) [m]:
    the shortest 26-connected path in an empty grid, the same arithmetic compiled and in
    Python. (Taking the most three-axis steps, then the most two-axis steps, is optimal:
    checked against Dijkstra in the tests.)"""
    a, b, c = abs(a), abs(b), abs(c)
    m = min(a, b, c)
    t = m * math.sqrt(sx * sx + sy * sy + sz * sz)
    a, b, c = a - m, b - m, c - m
    if a == 0:
        m = min(b, c)
        t += m * math.sqrt(sy * sy + sz * sz)
        b, c = b - m, c - m
    elif b == 0:
        m = min(a, c)
        t += m * math.sqrt(sx * sx + sz * sz)
        a, c = a - m, c - m
    else:
        m = min(a, b)
        t += m * math.sqrt(sx * sx + sy * sy)
        a, b = a - m, b - m
    return t + a * sx + b * sy + c * sz


_h = njit(cache=True)(_h_py)


@njit(cache=True, **HELPER_OPTIONS)  # (called only from compiled code)
def _before(f, g, c, i, j):
    """Heap order: smaller f, then larger g (deeper), then smaller cell."""
    if f[i] != f[j]:
        return f[i] < f[j]
    if g[i] != g[j]:
        return g[i] > g[j]
    return c[i] < c[j]


@njit(cache=True)
def _search(blocked, start_f, goal_f, offsets, costs, s1, s2, sx, sy, sz, g, parent, stamp, sid):
    """Compiled A*: returns (found, expansions). ``g`` and ``parent`` hold for a cell
    whose ``stamp`` is ``sid`` (open) or ``-sid`` (closed); other stamps are stale."""
    cap = 1 << 14
    hf = np.empty(cap)
    hg = np.empty(cap)
    hc = np.empty(cap, dtype=np.int64)
    gi, rem = goal_f // s1, goal_f % s1
    gj, gk = rem // s2, rem % s2
    i0, rem = start_f // s1, start_f % s1
    j0, k0 = rem // s2, rem % s2
    stamp[start_f] = sid
    g[start_f] = 0.0
    parent[start_f] = -1
    hf[0] = _h(i0 - gi, j0 - gj, k0 - gk, sx, sy, sz)
    hg[0] = 0.0
    hc[0] = start_f
    size = 1
    expansions = 0
    closed_mark = -sid
    while size > 0:
        # pop the root
        cur, g_cur = hc[0], hg[0]
        size -= 1
        if size > 0:
            hf[0], hg[0], hc[0] = hf[size], hg[size], hc[size]
            k = 0
            while True:
                l, r, m = 2 * k + 1, 2 * k + 2, k
                if l < size and _before(hf, hg, hc, l, m):
                    m = l
                if r < size and _before(hf, hg, hc, r, m):
                    m = r
                if m == k:
                    break
                hf[k], hf[m] = hf[m], hf[k]
                hg[k], hg[m] = hg[m], hg[k]
                hc[k], hc[m] = hc[m], hc[k]
                k = m
        if stamp[cur] == closed_mark:
            continue
        if cur == goal_f:
            return True, expansions
        stamp[cur] = closed_mark
        expansions += 1
        for q in range(offsets.shape[0]):
            nb = cur + offsets[q]
            if blocked[nb] or stamp[nb] == closed_mark:
                continue
            ng = g_cur + costs[q]
            if stamp[nb] == sid and ng >= g[nb]:
                continue
            stamp[nb] = sid
            g[nb] = ng
            parent[nb] = cur
            i, rem = nb // s1, nb % s1
            j, kk = rem // s2, rem % s2
            f = ng + _h(i - gi, j - gj, kk - gk, sx, sy, sz)
            if size == cap:
                cap *= 2
                hf2, hg2, hc2 = np.empty(cap), np.empty(cap), np.empty(cap, dtype=np.int64)
                hf2[:size], hg2[:size], hc2[:size] = hf[:size], hg[:size], hc[:size]
                hf, hg, hc = hf2, hg2, hc2
            hf[size], hg[size], hc[size] = f, ng, nb
            k = size
            size += 1
            while k > 0:
                up = (k - 1) // 2
                if not _before(hf, hg, hc, k, up):
                    break
                hf[k], hf[up] = hf[up], hf[k]
                hg[k], hg[up] = hg[up], hg[k]
                hc[k], hc[up] = hc[up], hc[k]
                k = up
    return False, expansions


class _Work:
    """Per-cell arrays of the compiled search, kept for one grid size."""

    def __init__(self, n: int) -> None:
        self.g = np.empty(n)
        self.parent = np.empty(n, dtype=np.int64)
        self.stamp = np.zeros(n, dtype=np.int64)
        self.sid = 0


_WORK: dict[int, _Work] = {}


def astar(grid: OccupancyGrid, start: tuple[int, int, int], goal: tuple[int, int, int],
          start_label: str = "start", goal_label: str = "goal", compiled: bool = True) -> GridPath:
    """Shortest 26-connected path between two cells (``compiled=False``: the same
    search in pure Python).

    Raises:
        PlanningError: naming the start and goal when they are not connected.
    """
    start, start_snap = snap_to_free(grid, start, label=start_label)
    goal, goal_snap = snap_to_free(grid, goal, label=goal_label)
    if compiled:
        return _astar_compiled(grid, start, goal, start_snap, goal_snap, start_label, goal_label)
    lay = _layout(grid)
    s1, s2 = lay.s1, lay.s2
    blocked = grid.padded.tobytes()  # one byte per cell; indexing bytes is fast
    closed = bytearray(len(blocked))
    neighbours = list(zip(lay.offsets.tolist(), lay.costs.tolist()))
    sx, sy, sz = lay.scale
    gi, gj, gk = goal[0] + 1, goal[1] + 1, goal[2] + 1
    h = _h_py

    goal_f, start_f = lay.flat(goal), lay.flat(start)
    g = {start_f: 0.0}
    parent = {start_f: -1}
    i0, rem = divmod(start_f, s1)
    j0, k0 = divmod(rem, s2)
    open_heap = [(h(i0 - gi, j0 - gj, k0 - gk, sx, sy, sz), -0.0, start_f)]
    # heap entries (f, -g, cell): ties on f pop the deeper cell first
    expansions = 0
    push, pop = heapq.heappush, heapq.heappop
    g_get = g.get
    inf = math.inf
    while open_heap:
        _, neg_g, cur = pop(open_heap)
        if closed[cur]:
            continue
        if cur == goal_f:
            break
        closed[cur] = 1
        expansions += 1
        g_cur = -neg_g
        for off, cost in neighbours:
            nb = cur + off
            if blocked[nb] or closed[nb]:
                continue
            ng = g_cur + cost
            if ng < g_get(nb, inf):
                g[nb] = ng
                parent[nb] = cur
                i, rem = divmod(nb, s1)
                j, k = divmod(rem, s2)
                push(open_heap, (ng + h(i - gi, j - gj, k - gk, sx, sy, sz), -ng, nb))
    else:
        raise PlanningError(f"no path in the occupancy grid from the {start_label} to the "
                            f"{goal_label} ({expansions} cells explored)")
    return GridPath(lay.path(parent, start_f, goal_f), float(g[goal_f]), expansions,
                    start_snap, goal_snap)


def _astar_compiled(grid, start, goal, start_snap, goal_snap, start_label, goal_label) -> GridPath:
    lay = _layout(grid)
    blocked = np.ascontiguousarray(grid.padded).reshape(-1).view(np.uint8)
    work = _WORK.get(blocked.size)
    if work is None:
        work = _WORK[blocked.size] = _Work(blocked.size)
    work.sid += 1
    start_f, goal_f = lay.flat(start), lay.flat(goal)
    found, expansions = _search(blocked, start_f, goal_f, lay.offsets, lay.costs, lay.s1, lay.s2,
                                *lay.scale, work.g, work.parent, work.stamp, work.sid)
    if not found:
        raise PlanningError(f"no path in the occupancy grid from the {start_label} to the "
                            f"{goal_label} ({expansions} cells explored)")
    return GridPath(lay.path(work.parent, start_f, goal_f), float(work.g[goal_f]),
                    int(expansions), start_snap, goal_snap)


class _Layout(NamedTuple):
    """How a padded grid is walked as a flat array: strides, the 26 neighbour offsets and
    their costs [m], the metric scale per axis."""

    s1: int
    s2: int
    offsets: np.ndarray
    costs: np.ndarray
    scale: tuple[float, float, float]

    def flat(self, cell) -> int:
        """Flat index of an interior cell (i, j, k)."""
        return (cell[0] + 1) * self.s1 + (cell[1] + 1) * self.s2 + (cell[2] + 1)

    def path(self, parent, start_f: int, goal_f: int) -> np.ndarray:
        """The cells (m, 3) from start to goal, following ``parent`` back from the goal."""
        chain = [goal_f]
        while chain[-1] != start_f:
            chain.append(int(parent[chain[-1]]))
        i, rem = np.divmod(np.array(chain[::-1]), self.s1)
        j, k = np.divmod(rem, self.s2)
        return np.stack([i - 1, j - 1, k - 1], axis=-1)


def _layout(grid: OccupancyGrid) -> _Layout:
    _, n1, n2 = grid.occupied.shape
    s1, s2 = (n1 + 2) * (n2 + 2), n2 + 2
    scale = grid.spec.scale
    return _Layout(s1, s2, (_OFFSETS @ np.array([s1, s2, 1])).astype(np.int64),
                   np.linalg.norm(_OFFSETS * scale, axis=1),
                   (float(scale[0]), float(scale[1]), float(scale[2])))

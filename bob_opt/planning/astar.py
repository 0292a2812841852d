"""A* in the occupancy grid: 26-connected, Euclidean heuristic in the same metric.

A step from cell (i, j, k) to (i+a, j+b, k+c) costs || (a dr, b dh, c dtheta rho) ||:
the Euclidean length in the grid's metric (:attr:`GridSpec.scale`). The heuristic is the
same Euclidean distance to the goal, so it is admissible and consistent and the first
time the goal is popped its path is optimal on the grid.

Start and goal snap to the nearest free cell (in the same metric) when theirs is
occupied; the snap distances are reported.
"""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass

import numpy as np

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
    return tuple(int(v) for v in free[best] + lo), float(d[best])


def astar(grid: OccupancyGrid, start: tuple[int, int, int], goal: tuple[int, int, int],
          start_label: str = "start", goal_label: str = "goal") -> GridPath:
    """Shortest 26-connected path between two cells.

    Raises:
        PlanningError: naming the start and goal when they are not connected.
    """
    start, start_snap = snap_to_free(grid, start, label=start_label)
    goal, goal_snap = snap_to_free(grid, goal, label=goal_label)
    n0, n1, n2 = grid.occupied.shape
    s1, s2 = (n1 + 2) * (n2 + 2), n2 + 2
    blocked = grid.padded.tobytes()  # one byte per cell; indexing bytes is fast
    closed = bytearray(len(blocked))
    offsets = (_OFFSETS @ np.array([s1, s2, 1])).tolist()
    scale = grid.spec.scale
    step_cost = np.linalg.norm(_OFFSETS * scale, axis=1).tolist()
    neighbours = list(zip(offsets, step_cost))
    sx, sy, sz = (float(v) for v in scale)

    def flat(c) -> int:
        return (c[0] + 1) * s1 + (c[1] + 1) * s2 + (c[2] + 1)

    gx, gy, gz = (goal[0] + 1) * sx, (goal[1] + 1) * sy, (goal[2] + 1) * sz
    hypot = math.hypot

    goal_f, start_f = flat(goal), flat(start)
    g = {start_f: 0.0}
    parent = {start_f: -1}
    i0, rem = divmod(start_f, s1)
    j0, k0 = divmod(rem, s2)
    open_heap = [(hypot(i0 * sx - gx, j0 * sy - gy, k0 * sz - gz), -0.0, start_f)]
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
                push(open_heap, (ng + hypot(i * sx - gx, j * sy - gy, k * sz - gz), -ng, nb))
    else:
        raise PlanningError(f"no path in the occupancy grid from the {start_label} to the "
                            f"{goal_label} ({expansions} cells explored)")

    def coords(f: np.ndarray) -> np.ndarray:
        i, rem = np.divmod(f, s1)
        j, k = np.divmod(rem, s2)
        return np.stack([i - 1, j - 1, k - 1], axis=-1)

    chain = [goal_f]
    while chain[-1] != start_f:
        chain.append(int(parent[chain[-1]]))
    cells = coords(np.array(chain[::-1]))
    return GridPath(cells, float(g[goal_f]), expansions, start_snap, goal_snap)

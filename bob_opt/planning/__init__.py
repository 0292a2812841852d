"""Planning: the BOB report's (x', y', theta1) occupancy grid, A*, and FCL refinement."""

from __future__ import annotations

from typing import TYPE_CHECKING

from bob_opt._lazy import attach

if TYPE_CHECKING:
    from bob_opt.planning.astar import GridPath, astar
    from bob_opt.planning.grid import GridSpec, OccupancyGrid, build_grid
    from bob_opt.planning.planner import PlannedPath, Planner, PlannerConfig

__getattr__, __dir__, __all__ = attach(__name__, {
    "GridPath": "bob_opt.planning.astar",
    "astar": "bob_opt.planning.astar",
    "GridSpec": "bob_opt.planning.grid",
    "OccupancyGrid": "bob_opt.planning.grid",
    "build_grid": "bob_opt.planning.grid",
    "PlannedPath": "bob_opt.planning.planner",
    "Planner": "bob_opt.planning.planner",
    "PlannerConfig": "bob_opt.planning.planner",
})

"""Planning: the BOB report's (x', y', theta1) occupancy grid, A*, and FCL refinement."""

from bob_opt.planning.astar import GridPath, astar
from bob_opt.planning.grid import GridSpec, OccupancyGrid, build_grid
from bob_opt.planning.planner import PlannedPath, Planner, PlannerConfig

__all__ = ["GridPath", "GridSpec", "OccupancyGrid", "PlannedPath", "Planner", "PlannerConfig",
           "astar", "build_grid"]

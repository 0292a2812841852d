"""Planning: the BOB report's (x', y', theta1) occupancy grid, A*, and FCL refinement."""

from __future__ import annotations

from typing import TYPE_CHECKING

from bob_opt._lazy import attach

if TYPE_CHECKING:
    from bob_opt.planning.astar import GridPath, astar
    from bob_opt.planning.grid import GridSpec, OccupancyGrid, build_grid
    from bob_opt.planning.planner import PlannedPath, Planner, PlannerConfig

#: The public names: those imported for type checkers above, each loaded on first use.
__getattr__, __dir__, __all__ = attach(__name__)

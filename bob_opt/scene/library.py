"""Named scenes that tests and benchmarks share (task files build theirs the same way)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bob_opt.collision import geometry
from bob_opt.collision.world import Obstacle


def pose(x: float, y: float, z: float, yaw: float = 0.0) -> np.ndarray:
    """A 4x4 pose: translation [m] and a turn ``yaw`` [rad] about z."""
    T = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = (x, y, z)
    return T


@dataclass(frozen=True)
class Holder:
    """A cube holder at (x, y) [m] on the table, turned by ``yaw`` [rad], holding a cube
    of ``cube_edge`` [m] (or none when 0)."""

    name: str
    x: float
    y: float
    yaw: float = 0.0
    height: float = 0.03
    width: float = 0.035
    cube_edge: float = 0.025

    @property
    def top(self) -> float:
        return self.height

    def cube_pose(self) -> np.ndarray:
        return pose(self.x, self.y, self.height + self.cube_edge / 2, self.yaw)


#: The BOB report's Task 2 layout: three holders in front of the arm, two with cubes.
REPORT_HOLDERS = (
    Holder("holder_a", 0.20, 0.10, math.radians(26.6)),
    Holder("holder_b", 0.225, -0.075, math.radians(-18.4)),
    Holder("holder_c", 0.125, 0.15, math.radians(50.2), cube_edge=0.0),
)


def pick_and_place_scene(holders=REPORT_HOLDERS, with_table: bool = True) -> list[Obstacle]:
    """Table, holders and the cubes on them (cube ``cube_<holder>``)."""
    obstacles = [Obstacle("table", geometry.table())] if with_table else []
    for h in holders:
        obstacles.append(Obstacle(h.name, geometry.cube_holder(h.width, h.height),
                                  pose(h.x, h.y, 0.0, h.yaw)))
        if h.cube_edge > 0:
            obstacles.append(Obstacle(f"cube_{h.name}", geometry.cube(h.cube_edge), h.cube_pose()))
    return obstacles

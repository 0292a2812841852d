"""Named scenes for the collision and planning tests."""

from __future__ import annotations

import numpy as np

from bob_opt.collision import geometry
from bob_opt.collision.world import CollisionWorld, Obstacle
from bob_opt.scene.library import pick_and_place_scene, pose
from bob_opt.model.arm_model import default_model

MODEL = default_model()


def thin_plate(x0=0.20, x1=0.33, thickness=0.001, height=0.30) -> Obstacle:
    """A 1 mm plate standing in the x-z plane, right in front of the arm."""
    return Obstacle("plate", geometry.box_between([x0, -thickness / 2, 0.0], [x1, thickness / 2, height]))


def pick_world(**kwargs) -> CollisionWorld:
    return CollisionWorld(MODEL, obstacles=pick_and_place_scene(), **kwargs)


def block(name, x, y, z, size) -> Obstacle:
    return Obstacle(name, geometry.cube(size), pose(x, y, z))


__all__ = ["block", "np", "pick_world", "thin_plate"]

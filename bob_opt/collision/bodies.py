"""The bodies of a collision world: scene obstacles, a held object, the robot's parts as
FCL objects, and the results of queries."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh


@dataclass(frozen=True)
class Obstacle:
    """A scene object: ``mesh`` in its own frame, placed at ``pose`` (4x4) in the base frame."""

    name: str
    mesh: trimesh.Trimesh
    pose: np.ndarray = field(default_factory=lambda: np.eye(4))


@dataclass(frozen=True)
class Attachment:
    """An object held by the tool: ``mesh`` at ``tip_to_object`` (4x4) from the tip frame."""

    name: str
    mesh: trimesh.Trimesh
    tip_to_object: np.ndarray = field(default_factory=lambda: np.eye(4))


@dataclass(frozen=True)
class CollisionResult:
    """Whether a configuration collides, and every colliding pair by name."""

    colliding: bool
    pairs: tuple[tuple[str, str], ...]


@dataclass(frozen=True)
class Clearance:
    """The minimum distance [m] over all checked pairs (<= 0 in contact), the pair, and
    the witness points on each body in the base frame [m]."""

    distance: float
    pair: tuple[str, str]
    points: tuple[np.ndarray, np.ndarray]


def bvh(mesh: trimesh.Trimesh):
    import fcl

    model = fcl.BVHModel()
    model.beginModel(len(mesh.vertices), len(mesh.faces))
    model.addSubModel(np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces, dtype=np.int32))
    model.endModel()
    return model


def box_corners(mesh: trimesh.Trimesh) -> np.ndarray:
    """The 8 corners of a mesh's axis-aligned bounding box, homogeneous, shape (8, 4)."""
    lo, hi = mesh.bounds
    return np.array([[x, y, z, 1.0] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                     for z in (lo[2], hi[2])])


class Body:
    """A robot part: ``mesh`` carried by chain frame ``frame`` at ``offset`` (4x4)."""

    __slots__ = ("name", "frame", "offset", "mesh", "obj", "corners")

    def __init__(self, name: str, frame: int, offset: np.ndarray, mesh: trimesh.Trimesh) -> None:
        import fcl

        self.name = name
        self.frame = frame
        self.offset = offset
        self.mesh = mesh
        self.obj = fcl.CollisionObject(bvh(mesh), fcl.Transform())
        self.corners = box_corners(mesh)


def pair_key(a: str, b: str) -> frozenset:
    """An unordered pair of body names."""
    return frozenset((a, b))

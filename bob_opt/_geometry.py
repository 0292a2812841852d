"""Small geometry helpers that more than one stage uses."""

from __future__ import annotations

import numpy as np


def distance_to_polyline(points, line) -> np.ndarray:
    """The distance from each of ``points`` (k, d) to the polyline through ``line``
    (m, d), vectorised over points and segments; a one-point line is that point."""
    points = np.atleast_2d(np.asarray(points, dtype=float))
    line = np.atleast_2d(np.asarray(line, dtype=float))
    if len(line) == 1:
        return np.linalg.norm(points - line[0], axis=1)
    return distance_to_segments(points, *polyline_segments(line))


def polyline_segments(line: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The segments of the polyline through ``line`` (m, d), m >= 2, for
    :func:`distance_to_segments`: starts (m - 1, d), directions (m - 1, d) and their
    squared lengths (m - 1,), at least 1e-18 (a slice of each is the segments of a
    piece of the line)."""
    ab = np.diff(line, axis=0)
    return line[:-1], ab, np.maximum(np.einsum("md,md->m", ab, ab), 1e-18)


def distance_to_segments(points: np.ndarray, a: np.ndarray, ab: np.ndarray,
                         length2: np.ndarray) -> np.ndarray:
    """The distance from each of ``points`` (k, d) to the nearest of the segments from
    ``a`` along ``ab`` (squared lengths ``length2``, at least 1e-18), as
    :func:`polyline_segments` gives them."""
    rel = points[:, None, :] - a[None, :, :]  # (k, m - 1, d)
    t = np.clip(np.einsum("kmd,md->km", rel, ab) / length2, 0.0, 1.0)
    return np.linalg.norm(rel - t[..., None] * ab, axis=2).min(axis=1)


def quaternion_wxyz(R) -> np.ndarray:
    """The unit quaternion (w, x, y, z) of a rotation matrix (3x3, or the top left of a
    4x4)."""
    R = np.asarray(R, dtype=float)[:3, :3]
    w = np.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    x = np.sqrt(max(0.0, 1.0 + R[0, 0] - R[1, 1] - R[2, 2])) / 2
    y = np.sqrt(max(0.0, 1.0 - R[0, 0] + R[1, 1] - R[2, 2])) / 2
    z = np.sqrt(max(0.0, 1.0 - R[0, 0] - R[1, 1] + R[2, 2])) / 2
    q = np.array([w, np.copysign(x, R[2, 1] - R[1, 2]), np.copysign(y, R[0, 2] - R[2, 0]),
                  np.copysign(z, R[1, 0] - R[0, 1])])
    return q / np.linalg.norm(q)

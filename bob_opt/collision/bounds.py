"""Vectorised lower bounds on the distance of every checked pair, from sphere covers.

Each robot body's cover (:mod:`.spheres`) is arranged as a binary tree of spheres: the
leaves are the cover's spheres, every node is the smallest sphere round its two
children, the root encloses the body. Scene obstacles are boxes: a box obstacle
exactly, anything else by the box of its mesh in its own frame, which contains it.

A query takes the bodies' world transforms for ``n`` configurations at once and, per
checked pair, walks the tree (two trees for a robot-robot pair) branch-and-bound: a node
is opened only when it is closer than both ``refine_below`` and the best value found so
far for the pair. Every value is the distance between sets that contain the two solids,
so each is a lower bound on the true distance; a value below ``refine_below`` is the
distance between the covers themselves, at most the covers' slack (3 mm per body)
below the truth, for a box obstacle or between two robot bodies. A robot body that never
moves (the base) is bounded by its box, like an obstacle.

The loops are compiled with numba (``cache=True``): numpy's per-element cost on short
axes made the same query several times slower than the whole budget of a planning
query (``bob bench collision`` prints both).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numba import njit

from bob_opt import _precompile

if TYPE_CHECKING:
    from bob_opt.collision.spheres import SphereSet


def _tree(s: SphereSet) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A binary tree over the spheres by recursive median splits along the longest
    extent: node centres (m, 3), radii (m,), children (m, 2) (-1 for a leaf); node 0
    is the root, nodes numbered depth first, left before right. Every node contains
    its children. Built once per cover and kept (:data:`_TREES`, by the cover's bytes)."""
    key = (s.centres.tobytes(), s.radii.tobytes())
    tree = _TREES.get(key)
    if tree is None:
        tree = _TREES[key] = _build_tree(np.ascontiguousarray(s.centres, dtype=float),
                                         np.ascontiguousarray(s.radii, dtype=float))
    return tree


#: Each cover's tree, by the bytes of its centres and radii: a collision world (nine
#: per pick-and-place task) reuses its bodies' trees instead of rebuilding them.
_TREES: dict[tuple[bytes, bytes], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def _build_tree(centres: np.ndarray, radii: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The tree of :func:`_tree`, a level at a time: each level splits every range of
    the sphere order in two at its median along its longest extent (a stable sort, so
    ties keep their order), then the nodes are enclosed from the deepest level up.
    (Plain numpy: a compiled builder cost seconds of compilation on a first run.)"""
    n = len(radii)
    m = max(2 * n - 1, 0)
    node_c, node_r = np.zeros((m, 3)), np.zeros(m)
    kids = np.full((m, 2), -1, dtype=np.int64)
    if n == 0:
        return node_c, node_r, kids
    order = np.arange(n)
    # the level's nodes: their ranges [lo, hi) of ``order`` and their depth-first
    # numbers (a subtree over s spheres has 2 s - 1 nodes: a right child's number is
    # its parent's + 2 x the left child's spheres)
    lo, hi, ids = np.array([0]), np.array([n]), np.array([0])
    levels = []
    while len(lo):
        levels.append((lo, hi, ids))
        split = hi - lo > 1
        lo, hi, ids = lo[split], hi[split], ids[split]
        if not len(lo):
            break
        size = hi - lo
        seg = np.repeat(np.arange(len(lo)), size)
        pos = np.concatenate([np.arange(a, b) for a, b in zip(lo, hi)])
        pts = centres[order[pos]]
        extent = (np.maximum.reduceat(pts, np.cumsum(size) - size, axis=0)
                  - np.minimum.reduceat(pts, np.cumsum(size) - size, axis=0))
        axis = np.argmax(extent, axis=1)
        key = pts[np.arange(len(pos)), axis[seg]]
        order[pos] = order[pos][np.lexsort((key, seg))]
        mid = lo + size // 2
        left, right = ids + 1, ids + 2 * (mid - lo)
        kids[ids, 0], kids[ids, 1] = left, right
        lo, hi, ids = np.concatenate([lo, mid]), np.concatenate([mid, hi]), \
            np.concatenate([left, right])
    for lo, hi, ids in reversed(levels):  # children sit one level deeper: enclose upwards
        leaf = hi - lo == 1
        node_c[ids[leaf]] = centres[order[lo[leaf]]]
        node_r[ids[leaf]] = radii[order[lo[leaf]]]
        k = ids[~leaf]
        if not len(k):
            continue
        a, b = kids[k, 0], kids[k, 1]
        c1, r1, c2, r2 = node_c[a], node_r[a], node_c[b], node_r[b]
        dx, dy, dz = c2[:, 0] - c1[:, 0], c2[:, 1] - c1[:, 1], c2[:, 2] - c1[:, 2]
        d = np.sqrt(dx * dx + dy * dy + dz * dz)
        with np.errstate(divide="ignore", invalid="ignore"):
            r = (d + r1 + r2) / 2
            c = c1 + (c2 - c1) * ((r - r1) / d)[:, None]
        first, second = d + r2 <= r1, (d + r1 <= r2) & ~(d + r2 <= r1)
        node_c[k] = np.where(first[:, None], c1, np.where(second[:, None], c2, c))
        node_r[k] = np.where(first, r1, np.where(second, r2, r * (1 + 1e-12) + 1e-12))
    return node_c, node_r, kids


#: numba's target options (not in its type stubs) for the kernels' helpers, called only
#: from compiled code: no Python wrapper or C callback is built for them, which is a
#: tenth of a first run's compilation of the bounds (``bob bench startup``, cold).
HELPER_OPTIONS: dict[str, Any] = {"no_cpython_wrapper": True, "no_cfunc_wrapper": True}
_inner = njit(cache=True, **HELPER_OPTIONS)


@_inner
def _moved(T, i, b, c, n):
    """Point ``c[n]`` moved by transform ``T[i, b]``."""
    x, y, z = c[n, 0], c[n, 1], c[n, 2]  # (each element indexed once: compiles faster)
    return (T[i, b, 0, 0] * x + T[i, b, 0, 1] * y + T[i, b, 0, 2] * z + T[i, b, 0, 3],
            T[i, b, 1, 0] * x + T[i, b, 1, 1] * y + T[i, b, 1, 2] * z + T[i, b, 1, 3],
            T[i, b, 2, 0] * x + T[i, b, 2, 1] * y + T[i, b, 2, 2] * z + T[i, b, 2, 3])


@_inner
def _box(x, y, z, box_R, box_t, box_h, o):
    """Signed distance of point (x, y, z) to box ``o`` (axes = columns of its R, centre
    t, half extents h). The kernels index whole arrays instead of taking views of them:
    views cost seconds of compilation on a first run, and nothing once compiled."""
    dx, dy, dz = x - box_t[o, 0], y - box_t[o, 1], z - box_t[o, 2]
    qx = abs(dx * box_R[o, 0, 0] + dy * box_R[o, 1, 0] + dz * box_R[o, 2, 0]) - box_h[o, 0]
    qy = abs(dx * box_R[o, 0, 1] + dy * box_R[o, 1, 1] + dz * box_R[o, 2, 1]) - box_h[o, 1]
    qz = abs(dx * box_R[o, 0, 2] + dy * box_R[o, 1, 2] + dz * box_R[o, 2, 2]) - box_h[o, 2]
    ox, oy, oz = max(qx, 0.0), max(qy, 0.0), max(qz, 0.0)
    return math.sqrt(ox * ox + oy * oy + oz * oz) + min(max(qx, max(qy, qz)), 0.0)


@_inner
def _node_box(T, i, b, node_c, node_r, node, box_R, box_t, box_h, o):
    x, y, z = _moved(T, i, b, node_c, node)
    return _box(x, y, z, box_R, box_t, box_h, o) - node_r[node]


@_inner
def _node_node(T, i, a, b, node_c, node_r, na, nb):
    xa, ya, za = _moved(T, i, a, node_c, na)
    xb, yb, zb = _moved(T, i, b, node_c, nb)
    dx, dy, dz = xa - xb, ya - yb, za - zb  # (products: a power compiles its own helper)
    return math.sqrt(dx * dx + dy * dy + dz * dz) - node_r[na] - node_r[nb]


def stacks() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Scratch for the walks (:func:`_walk_box`, :func:`_walk_pair`): two node stacks
    and their distances. A walk holds at most one node for each level it has gone down
    (in either tree, for two bodies), far fewer than these 4096."""
    return (np.empty(4096, dtype=np.int64), np.empty(4096, dtype=np.int64), np.empty(4096))


@njit(cache=True, inline="always")
def _walk_box(T, i, b, o, root, node_c, node_r, node_kids, box_R, box_t, box_h, best,
              refine, stop, stack, dist):
    """Branch and bound of body ``b``'s cover tree against box ``o`` at transforms
    ``T[i]``: the smallest of ``best`` and the pair's bound. The stack holds nodes with
    their distance, nearer child on top; a node is opened only below both ``refine`` and
    the best so far, and the walk returns as soon as the best is below ``stop``."""
    top = 0
    stack[0] = root[b]
    dist[0] = _node_box(T, i, b, node_c, node_r, root[b], box_R, box_t, box_h, o)
    while top >= 0:
        node, d = stack[top], dist[top]
        top -= 1
        if d >= best:
            continue
        if d >= refine or node_kids[node, 0] < 0:
            best = d
            if best < stop:
                return best
            continue
        c0, c1 = node_kids[node, 0], node_kids[node, 1]
        d0 = _node_box(T, i, b, node_c, node_r, c0, box_R, box_t, box_h, o)
        d1 = _node_box(T, i, b, node_c, node_r, c1, box_R, box_t, box_h, o)
        if d0 > d1:
            c0, c1, d0, d1 = c1, c0, d1, d0
        if d1 < best:
            top += 1
            stack[top], dist[top] = c1, d1
        if d0 < best:
            top += 1
            stack[top], dist[top] = c0, d0
    return best


@njit(cache=True, inline="always")
def _walk_pair(T, i, a, b, root, node_c, node_r, node_kids, best, refine, stop, stack,
               stack_b, dist):
    """:func:`_walk_box` for two bodies' cover trees: the larger node is opened."""
    top = 0
    stack[0], stack_b[0] = root[a], root[b]
    dist[0] = _node_node(T, i, a, b, node_c, node_r, root[a], root[b])
    while top >= 0:
        na, nb, d = stack[top], stack_b[top], dist[top]
        top -= 1
        if d >= best:
            continue
        leaf_a, leaf_b = node_kids[na, 0] < 0, node_kids[nb, 0] < 0
        if d >= refine or (leaf_a and leaf_b):
            best = d
            if best < stop:
                return best
            continue
        if leaf_b or (not leaf_a and node_r[na] >= node_r[nb]):
            a0, a1, b0, b1 = node_kids[na, 0], node_kids[na, 1], nb, nb
        else:
            a0, a1, b0, b1 = na, na, node_kids[nb, 0], node_kids[nb, 1]
        d0 = _node_node(T, i, a, b, node_c, node_r, a0, b0)
        d1 = _node_node(T, i, a, b, node_c, node_r, a1, b1)
        if d0 > d1:
            a0, a1, b0, b1, d0, d1 = a1, a0, b1, b0, d1, d0
        if d1 < best:
            top += 1
            stack[top], stack_b[top], dist[top] = a1, b1, d1
        if d0 < best:
            top += 1
            stack[top], stack_b[top], dist[top] = a0, b0, d0
    return best


@njit(cache=True)
def _pair_bounds(T, root, node_c, node_r, node_kids, box_R, box_t, box_h, rs, rr,
                 refine, out_rs, out_rr, stack, stack_b, dist):
    """Each pair's bound at each of the transforms ``T``, refined up to ``refine``
    (``stack``, ``stack_b`` and ``dist``: the walks' scratch, :func:`stacks`)."""
    for i in range(T.shape[0]):
        for k in range(rs.shape[0]):
            out_rs[i, k] = _walk_box(T, i, rs[k, 0], rs[k, 1], root, node_c, node_r,
                                     node_kids, box_R, box_t, box_h, np.inf, refine,
                                     -np.inf, stack, dist)
        for k in range(rr.shape[0]):
            out_rr[i, k] = _walk_pair(T, i, rr[k, 0], rr[k, 1], root, node_c, node_r,
                                      node_kids, np.inf, refine, -np.inf, stack, stack_b,
                                      dist)


class SphereBounds:
    """Lower bounds on the distance of a world's checked pairs.

    Args:
        covers: One :class:`SphereSet` per robot body, in the body's own frame.
        boxes: One (pose 4x4 of the box centre, half extents (3,)) per obstacle.
        rs_pairs: (robot body, obstacle) index pairs to bound, (n_rs, 2).
        rr_pairs: (robot body, robot body) index pairs, (n_rr, 2).
        fixed: Robot bodies that never move (the base), each with its box (pose 4x4 of
            the box centre, half extents) in the world: their pairs are bounded like an
            obstacle's, one tree against a box instead of two trees.
    """

    def __init__(self, covers: list[SphereSet], boxes: list[tuple[np.ndarray, np.ndarray]],
                 rs_pairs: np.ndarray, rr_pairs: np.ndarray,
                 fixed: dict[int, tuple[np.ndarray, np.ndarray]] | None = None) -> None:
        fixed = fixed or {}
        self.slack = max((c.slack for c in covers), default=0.0)
        roots, cs, rs_, ks = [], [], [], []
        offset = 0
        for cov in covers:
            c, r, kids = _tree(cov)
            roots.append(offset)
            cs.append(c)
            rs_.append(r)
            ks.append(np.where(kids >= 0, kids + offset, -1))
            offset += len(r)
        self.root = np.array(roots, dtype=np.int64)
        self.node_c = np.concatenate(cs) if cs else np.zeros((0, 3))
        self.node_r = np.concatenate(rs_) if rs_ else np.zeros(0)
        self.node_kids = np.concatenate(ks) if ks else np.zeros((0, 2), dtype=np.int64)
        boxes = list(boxes)
        box_of = {}
        for body, box in fixed.items():
            box_of[body] = len(boxes)
            boxes.append(box)
        self.box_R = np.array([T[:3, :3] for T, _ in boxes], dtype=float).reshape(-1, 3, 3)
        self.box_t = np.array([T[:3, 3] for T, _ in boxes], dtype=float).reshape(-1, 3)
        self.box_h = np.array([h for _, h in boxes], dtype=float).reshape(-1, 3)
        rs_pairs = np.asarray(rs_pairs, dtype=np.int64).reshape(-1, 2)
        rr_pairs = np.asarray(rr_pairs, dtype=np.int64).reshape(-1, 2)
        self._n_rs, self._n_rr = len(rs_pairs), len(rr_pairs)
        as_box = [(int(b), box_of[int(a)]) if int(a) in box_of else (int(a), box_of[int(b)])
                  for a, b in rr_pairs if int(a) in box_of or int(b) in box_of]
        self._rr_boxed = np.array([k for k, (a, b) in enumerate(rr_pairs)
                                   if int(a) in box_of or int(b) in box_of], dtype=np.int64)
        self._rr_trees = np.setdiff1d(np.arange(len(rr_pairs)), self._rr_boxed)
        self.rs = np.ascontiguousarray(np.vstack([rs_pairs, np.array(as_box, dtype=np.int64).reshape(-1, 2)]))
        self.rr = np.ascontiguousarray(rr_pairs[self._rr_trees])
        self.n_spheres = int(sum(len(c) for c in covers))
        self._stacks = stacks()

    @property
    def pair_order(self) -> np.ndarray:
        """For each pair as the kernels walk them (the rows of ``rs``, then of ``rr``), its
        index in the world's checked pairs (robot-obstacle pairs, then robot-robot)."""
        return np.concatenate([np.arange(self._n_rs), self._n_rs + self._rr_boxed,
                               self._n_rs + self._rr_trees]).astype(np.int64)

    def pair_bounds(self, T: np.ndarray, refine_below: float) -> tuple[np.ndarray, np.ndarray]:
        """Lower bounds [m] for body transforms ``T`` (n, n_bodies, 4, 4): robot-obstacle
        (n, n_rs) and robot-robot (n, n_rr); exact distances between the covers where
        they are below ``refine_below``."""
        T = np.ascontiguousarray(T, dtype=float).reshape(-1, *T.shape[-3:])
        _precompile.ready("bounds")  # (a first run: the helper may be compiling it)
        out_rs = np.empty((len(T), len(self.rs)))
        out_rr = np.empty((len(T), len(self.rr)))
        _pair_bounds(T, self.root, self.node_c, self.node_r, self.node_kids, self.box_R,
                     self.box_t, self.box_h, self.rs, self.rr, float(refine_below), out_rs,
                     out_rr, *self._stacks)
        d_rr = np.empty((len(T), self._n_rr))
        d_rr[:, self._rr_boxed] = out_rs[:, self._n_rs:]
        d_rr[:, self._rr_trees] = out_rr
        return out_rs[:, :self._n_rs], d_rr

    def lower_bound(self, T: np.ndarray, refine_below: float) -> np.ndarray:
        """Lower bound [m] on the clearance (the minimum over every checked pair), (n,)."""
        d_rs, d_rr = self.pair_bounds(T, refine_below)
        both = np.concatenate([d_rs, d_rr], axis=1)
        return both.min(axis=1) if both.shape[1] else np.full(len(d_rs), np.inf)


def tiny() -> SphereBounds:
    """Two one-sphere bodies and a box, checked against each other: a problem for
    compiling the kernels on (:func:`warm_up`)."""
    from bob_opt.collision.spheres import SphereSet

    one = SphereSet(np.zeros((1, 3)), np.full(1, 0.01), 0.0)
    box = np.eye(4)
    box[0, 3] = 0.1
    return SphereBounds([one, one], [(box, np.full(3, 0.01))], np.array([[0, 0]]),
                        np.array([[0, 1]]))


def warm_up() -> None:
    """Compile (or load from the cache) the bounds' kernel as :meth:`SphereBounds.pair_bounds`
    calls it (for :mod:`bob_opt._precompile`)."""
    tiny().pair_bounds(np.broadcast_to(np.eye(4), (1, 2, 4, 4)), 0.03)

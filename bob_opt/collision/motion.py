"""Compiled validity and motion checks, for sampling planners and the planner's shortcuts.

A :class:`MotionChecker` answers the two questions a sampling planner asks thousands of
times -- *is this configuration free?* and *is the straight joint-space motion between
two configurations free?* -- in one compiled call each: forward kinematics of the
bodies (:func:`bob_opt.kinematics.forward.place_bodies`), then the sphere-cover trees
of :mod:`.bounds` against the obstacles' boxes and each other, branch and bound, all in
numba. FCL is asked only where the covers cannot decide, so every answer is FCL's:

* :meth:`MotionChecker.free` -- no checked pair penetrates. Certified when every cover
  bound is above zero; otherwise FCL's narrow phase on the pairs the covers could not
  clear (:meth:`CollisionWorld.collision_free_batch`). Same answer as
  :meth:`CollisionWorld.in_collision`, for every configuration.
* :meth:`MotionChecker.motion_free` -- conservative advancement along the segment, as
  :func:`bob_opt.collision.swept.check_path` does: with a lower bound ``L`` on the
  clearance at one point, the next point is ``max(L - threshold, resolution)`` of
  motion further on (no robot point moves more than the motion measure
  ``sum_i R_i |dq_i|`` of :meth:`CollisionWorld.motion_radii`), where ``threshold`` is
  the larger of the margin and the resolution. Where the bound is below the threshold,
  FCL measures the pairs whose bounds are below it, and the advancement resumes: a
  measured distance ``d`` at position ``p0`` (metres of motion measure along the motion)
  bounds its pair by ``d - |p - p0|`` for the rest of it, so a pair near contact costs
  one FCL distance per step and the others none; a cover bound computed whole bounds
  its pair the same way, so a pair far from its obstacle is not walked again until the
  motion could have closed its gap. So every visited point keeps at least ``threshold``
  of exact clearance, and between visited points nothing comes closer than ``threshold
  - resolution``: the guarantee of the swept check, on its own set of points. Where it
  first comes near contact (on a long motion, at once), a probe looks further on, where
  the covers' bound is deepest: FCL there below ``threshold - resolution`` is a point
  the advancement cannot pass, so the verdict is the same, and most of a sampling
  planner's blocked motions end after one look instead of a walk in 1 mm steps up to
  the obstacle.

* :meth:`MotionChecker.points_clear` -- the verdict the planner's shortcut search asks
  of :func:`bob_opt.collision.swept.check_path` (every point it checks at least a
  margin from everything), exactly, on the same points: a coarse pass looks at the
  deepest point first, where a blocked shortcut is most likely caught, then the points
  are walked in order, each bound clearing the next ones within it less the margin, FCL
  measuring where the covers cannot tell.

Only the arm's joints are coordinates here: a buzzer loop keeps the world's angle.
``bob bench collision`` prints what a call costs.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from bob_opt import _precompile
from bob_opt.collision.bounds import (_box, _moved, _node_box, _walk_box, _walk_pair, stacks,
                                      tiny)
from bob_opt.collision.world import CollisionWorld
from bob_opt.errors import InputError
from bob_opt.kinematics.forward import place_bodies

#: Default resolution [m] of the motion check: the contact distance and the smallest
#: step, as in :mod:`.swept`.
RESOLUTION = 1e-3
#: Cover bounds are refined up to this distance [m]: further pairs are taken at their
#: coarser (smaller) bound, which only shortens the advancement's steps.
REFINE = 0.03
#: Motions in worlds of more (body, obstacle) pairs than this first leave out the pairs
#: that stay far apart (:func:`_cull`); with fewer, that costs more than it saves.
_CULL_FROM = 200


#: The cover trees and pairs as the kernels take them: root, node_c, node_r, kids,
#: box_R, box_t, box_h, rs, rr.
_Trees = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
               np.ndarray, np.ndarray, np.ndarray]

#: :meth:`MotionChecker.points_clear`'s coarse pass: the bounds of every this many
#: points (the deepest is looked at first: a failing one ends the check at once) ...
_PROBE_STRIDE = 8
#: ... refined up to the threshold plus this many resolutions (enough for two bounds to
#: reach over the stretch between them, as in :mod:`.swept`'s first pass)
_PROBE_REACH = _PROBE_STRIDE / 2 + 1.5

#: Where :meth:`MotionChecker.motion_free`'s advancement first comes near contact, it
#: probes the rest of the motion for a blocking point: the covers' bounds every this many
#: resolutions of motion (and at its end) ...
_BLOCK_SPACING = 32
#: ... and the first this many resolutions below zero, else the deepest, looked at with
#: FCL.
_BLOCK_DEEP = 3
#: A motion longer than this many probe spacings is probed before its advancement
#: starts (a long one is more often blocked); a shorter one once it comes near contact.
_BLOCK_AT_ONCE = 3

#: No pair's exact distance known (the anchors of :func:`_lowest` for a single
#: configuration).
_NO_ANCHORS = np.empty(0)


@njit(cache=True)
def _lowest(T, root, node_c, node_r, kids, box_R, box_t, box_h, rs, rr, cap, stop,
            stack, stack_b, dist, anchor_d, anchor_s, s, total):
    """The smallest cover bound over the pairs ``rs`` (body, box) and ``rr`` (body,
    body) at body transforms ``T[0]``, capped at ``cap``: one best value is shared by
    all pairs, so nodes at or above the smallest value so far are not opened. Returns as
    soon as the value is below ``stop``.

    ``anchor_d`` (empty, or one per pair in the order of ``rs`` then ``rr``) holds lower
    bounds [m] on the pairs' distances taken at positions ``anchor_s`` along the motion:
    pair ``p`` is at least ``anchor_d[p] - total |s - anchor_s[p]|`` at position ``s``
    (no point moves more than ``total`` of the motion measure per unit of position),
    which stands in where it is the better bound. FCL's exact distances are kept there
    (by the caller), and so are the bounds this computes whole -- a root's, or a walk
    that ran to its end -- where they beat the anchor's: along a forward motion the newer
    dominates, so a pair away from everything is looked at again only once the motion
    since could have used up its room."""
    best = cap
    anchored = anchor_d.shape[0] > 0
    n_rs = rs.shape[0]
    # each body's root sphere placed once: most pairs end at their root
    n_b = root.shape[0]
    cx, cy, cz = np.empty(n_b), np.empty(n_b), np.empty(n_b)
    for b in range(n_b):
        cx[b], cy[b], cz[b] = _moved(T, 0, b, node_c, root[b])
    for k in range(n_rs):
        a = -np.inf
        if anchored:
            a = anchor_d[k] - total * abs(s - anchor_s[k])
            if a >= best:
                continue
        b = rs[k, 0]
        r0 = _box(cx[b], cy[b], cz[b], box_R, box_t, box_h, rs[k, 1]) - node_r[root[b]]
        if r0 >= best:
            if anchored and r0 > a:  # the root's bound, kept for the rest of the motion
                anchor_d[k], anchor_s[k] = r0, s
            continue
        # below the anchor nothing counts: the walk may stop at the first leaf under it
        low = max(stop, a)
        w = _walk_box(T, 0, rs[k, 0], rs[k, 1], root, node_c, node_r, kids, box_R,
                      box_t, box_h, best, np.inf, low, stack, dist)
        if anchored and w >= low and w > a:  # a whole walk: a bound, kept likewise
            anchor_d[k], anchor_s[k] = w, s
        v = max(w, a)
        if v < best:
            best = v
            if best < stop:
                return best
    for k in range(rr.shape[0]):
        a = -np.inf
        if anchored:
            a = anchor_d[n_rs + k] - total * abs(s - anchor_s[n_rs + k])
            if a >= best:
                continue
        low = max(stop, a)
        w = _walk_pair(T, 0, rr[k, 0], rr[k, 1], root, node_c, node_r, kids, best,
                       np.inf, low, stack, stack_b, dist)
        if anchored and w >= low and w > a:
            anchor_d[n_rs + k], anchor_s[n_rs + k] = w, s
        v = max(w, a)
        if v < best:
            best = v
            if best < stop:
                return best
    return best


@njit(cache=True)
def _near(T, root, node_c, node_r, kids, box_R, box_t, box_h, rs, rr, threshold, stack,
          stack_b, dist, anchor_d, anchor_s, s, total, out):
    """The pairs (their numbers in the order of ``rs`` then ``rr``, into ``out``) whose
    bound at ``T[0]`` -- the covers', or the anchors' of :func:`_lowest` -- is below
    ``threshold``: those an exact look must decide. Returns how many."""
    n = 0
    n_rs = rs.shape[0]
    for k in range(n_rs + rr.shape[0]):
        if anchor_d[k] - total * abs(s - anchor_s[k]) >= threshold:
            continue
        if k < n_rs:
            v = _walk_box(T, 0, rs[k, 0], rs[k, 1], root, node_c, node_r, kids, box_R,
                          box_t, box_h, threshold, threshold, threshold, stack, dist)
        else:
            v = _walk_pair(T, 0, rr[k - n_rs, 0], rr[k - n_rs, 1], root, node_c, node_r,
                           kids, threshold, threshold, threshold, stack, stack_b, dist)
        if v < threshold:
            out[n] = k
            n += 1
    return n


@njit(cache=True)
def _cull(T, root, node_c, node_r, kids, box_R, box_t, box_h, rs, reach, out):
    """The rows of ``rs`` (body, box) whose body comes within ``reach`` of its box at
    ``T[0]``, into ``out``; returns how many. A body is within the union of its cover
    tree's nodes at any one depth: the root, its two children and their children are
    tried, a pair is dropped once every node of a depth is at least ``reach`` away."""
    n = 0
    for k in range(rs.shape[0]):
        b, o = rs[k, 0], rs[k, 1]
        r0 = root[b]
        keep = _node_box(T, 0, b, node_c, node_r, r0, box_R, box_t, box_h, o) < reach
        if keep and kids[r0, 0] >= 0:
            keep = False
            for c in (kids[r0, 0], kids[r0, 1]):
                if _node_box(T, 0, b, node_c, node_r, c, box_R, box_t, box_h, o) >= reach:
                    continue
                if kids[c, 0] < 0:
                    keep = True
                    break
                for g in (kids[c, 0], kids[c, 1]):
                    if _node_box(T, 0, b, node_c, node_r, g, box_R, box_t, box_h, o) < reach:
                        keep = True
                        break
                if keep:
                    break
        if keep:
            out[n] = k
            n += 1
    return n


@njit(cache=True)
def _state(q_in, consts, joints, stage, tail, root, node_c, node_r, kids, box_R, box_t,
           box_h, rs, rr, q, T, stack, stack_b, dist):
    """1 when the covers clear every pair at ``q_in`` (no penetration is possible), 0
    when they cannot tell, -1 for a non-finite configuration."""
    for j in range(q_in.shape[0]):
        if not math.isfinite(q_in[j]):
            return -1
        q[0, j] = q_in[j]
    place_bodies(q, consts, joints, stage, tail, T)
    none = np.empty(0)  # no anchors (a local: a global array is read-only in a kernel)
    lower = _lowest(T, root, node_c, node_r, kids, box_R, box_t, box_h, rs, rr, 1e-9, 1e-12,
                    stack, stack_b, dist, none, none, 0.0, 0.0)
    return 1 if lower > 0.0 else 0


@njit(cache=True)
def _at(qs, cum, p, k, q):
    """Set ``q[0]`` to the point ``p`` [m of motion] along the polyline ``qs`` whose
    vertices are at ``cum``, searching from segment ``k``; returns the segment."""
    m = qs.shape[0]
    while k < m - 2 and cum[k + 1] <= p:
        k += 1
    seg = cum[k + 1] - cum[k]
    u = min(max((p - cum[k]) / seg, 0.0), 1.0) if seg > 0.0 else 1.0
    for j in range(qs.shape[1]):
        q[0, j] = qs[k, j] + u * (qs[k + 1, j] - qs[k, j])
    return k


@njit(cache=True)
def _measure(qs, radii, cum):
    """The motion measure [m] from the first vertex of ``qs`` (m, n) to each (into
    ``cum``, m): ``sum_i R_i |dq_i|`` per segment, summed. Returns the whole, or -1.0
    for a non-finite vertex."""
    cum[0] = 0.0
    for i in range(qs.shape[0]):
        for j in range(qs.shape[1]):
            if not math.isfinite(qs[i, j]):
                return -1.0
        if i > 0:
            d = 0.0
            for j in range(qs.shape[1]):
                d += radii[j] * abs(qs[i, j] - qs[i - 1, j])
            cum[i] = cum[i - 1] + d
    return cum[qs.shape[0] - 1]


@njit(cache=True)
def _advance(qs, radii, cum, p, first, threshold, resolution, cap, consts, joints, stage,
             tail, root, node_c, node_r, kids, box_R, box_t, box_h, rs, rr, q, T, stack,
             stack_b, dist, anchor_d, anchor_p):
    """Conservative advancement along the joint polyline ``qs`` (m, n) from ``p`` [m of
    motion measure] to its end; on the ``first`` call of a motion the vertices' positions
    are measured into ``cum`` first (:func:`_measure`, with the joints' motion radii
    ``radii``) and the anchors are cleared. Returns
    a value above the whole measure when every visited point's bound (the covers', or the
    exact anchors') is at least ``threshold``, else the position [m] of the first point
    where it is not (for an exact look; ``q`` and ``T`` are left there), or -1.0 for a
    non-finite vertex. The end point is checked too."""
    if first:
        if _measure(qs, radii, cum) < 0.0:
            return -1.0
        anchor_d[:] = -np.inf  # nothing measured yet
    total = cum[qs.shape[0] - 1]
    k = 0
    while True:
        k = _at(qs, cum, p, k, q)
        place_bodies(q, consts, joints, stage, tail, T)
        # the bound is refined only as far as it can help: past the rest of the motion
        # (plus the threshold) one value certifies the whole rest
        rest = total - p
        lower = _lowest(T, root, node_c, node_r, kids, box_R, box_t, box_h, rs, rr,
                        min(cap, threshold + rest), threshold, stack, stack_b, dist,
                        anchor_d, anchor_p, p, 1.0)
        if lower < threshold:
            return p
        if lower - rest >= threshold:
            return total + 2.0
        p = min(total, p + max(lower - threshold, resolution))


@njit(cache=True)
def _probe(qs, cum, p, spacing, below, deep, consts, joints, stage, tail, root, node_c,
           node_r, kids, box_R, box_t, box_h, rs, rr, q, T, stack, stack_b, dist):
    """Cover bounds, capped at ``below``, at points ``spacing`` [m of motion measure]
    apart along the polyline ``qs`` (vertices at ``cum``) from position ``p`` [m] to its
    end, the end included. Returns the position [m] of the first point found below
    ``deep``, else of the smallest bound below ``below``, ``q`` and ``T`` left there;
    -1.0 where none is."""
    none = np.empty(0)  # no anchors (a local: a global array is read-only in a kernel)
    total = cum[qs.shape[0] - 1]
    best, at = below, -1.0
    k = 0
    while True:
        k = _at(qs, cum, p, k, q)
        place_bodies(q, consts, joints, stage, tail, T)
        v = _lowest(T, root, node_c, node_r, kids, box_R, box_t, box_h, rs, rr, best, deep,
                    stack, stack_b, dist, none, none, 0.0, 0.0)
        if v < best:
            best, at = v, p
            if best < deep:
                return p
        if p >= total:
            break
        p = min(total, p + spacing)
    if at >= 0.0:
        _at(qs, cum, at, 0, q)
        place_bodies(q, consts, joints, stage, tail, T)
    return at


@njit(cache=True)
def _coarse(q_grid, stride, cap, threshold, first, consts, joints, stage, tail, root, node_c,
            node_r, kids, box_R, box_t, box_h, rs, rr, q, T, stack, stack_b, dist, out):
    """Cover bounds capped at ``cap`` at every ``stride``-th point of ``q_grid`` and the
    last (into ``out``; one found below zero may stand for a deeper one). Returns the
    point of the smallest below ``threshold``, ``q`` and ``T`` left there, or -1; with
    ``first``, the first point found below zero at once, as ``-2 - point`` (``out``
    then filled only so far)."""
    k = q_grid.shape[0]
    none = np.empty(0)  # no anchors (a local: a global array is read-only in a kernel)
    best, at = threshold, -1
    c, i = 0, 0
    while True:
        for j in range(q_grid.shape[1]):
            q[0, j] = q_grid[i, j]
        place_bodies(q, consts, joints, stage, tail, T)
        out[c] = _lowest(T, root, node_c, node_r, kids, box_R, box_t, box_h, rs, rr, cap,
                         0.0, stack, stack_b, dist, none, none, 0.0, 0.0)
        if out[c] < best:
            best, at = out[c], i
            if first and best < 0.0:
                return -2 - i
        if i == k - 1:
            break
        c, i = c + 1, min(i + stride, k - 1)
    if at >= 0:
        for j in range(q_grid.shape[1]):
            q[0, j] = q_grid[at, j]
        place_bodies(q, consts, joints, stage, tail, T)
    return at


@njit(cache=True)
def _walk_points(q_grid, pos, i, coarse, stride, threshold, cap, consts, joints, stage, tail,
                 root, node_c, node_r, kids, box_R, box_t, box_h, rs, rr, q, T, stack,
                 stack_b, dist, anchor_d, anchor_p):
    """The points ``q_grid`` (k, n) at motion positions ``pos`` [m], from point ``i`` on.
    A stretch between two points of :func:`_coarse` (``coarse``, every ``stride``-th and
    the last) whose bounds reach over it together is clear whole: a point x from one end
    and y from the other is at least max(La - x, Lb - y). Elsewhere a point whose bound
    is at least ``threshold`` clears the next ones within the bound less the threshold
    (clearance changes by at most the motion). Returns the first point the bounds cannot
    clear (``q`` and ``T`` left there, for an exact look), or k when all are."""
    k = q_grid.shape[0]
    total = pos[k - 1]
    while i < k:
        c = i // stride
        a, b = c * stride, min(c * stride + stride, k - 1)
        if b > a and coarse[c] + coarse[c + 1] - (pos[b] - pos[a]) >= 2.0 * threshold:
            i = b + 1  # (b too: its side of the stretch says so)
            continue
        for j in range(q_grid.shape[1]):
            q[0, j] = q_grid[i, j]
        place_bodies(q, consts, joints, stage, tail, T)
        rest = total - pos[i]
        lower = _lowest(T, root, node_c, node_r, kids, box_R, box_t, box_h, rs, rr,
                        min(cap, threshold + rest), threshold, stack, stack_b, dist,
                        anchor_d, anchor_p, pos[i], 1.0)
        if lower < threshold:
            return i
        if lower - rest >= threshold:
            return k
        reach = pos[i] + (lower - threshold)
        i += 1
        while i < k and pos[i] <= reach:
            i += 1
    return k


class MotionChecker:
    """Compiled :meth:`free` and :meth:`motion_free` for one collision world.

    Args:
        world: A collision world built with sphere covers (the default).
        margin: Clearance [m] the motion check demands at its visited points (the
            resolution when smaller).
        resolution: Contact distance and smallest advancement step [m].

    Attributes:
        exact_calls: FCL look-ups made so far (where the covers could not decide).
    """

    def __init__(self, world: CollisionWorld, margin: float = 0.0,
                 resolution: float = RESOLUTION) -> None:
        if world.bounds is None:
            raise InputError("world", "the motion checker needs a world with sphere covers")
        _precompile.ready("motion")  # (a first run: the helper may be compiling them)
        if not resolution > 0:
            raise InputError("resolution", f"must be > 0 m, got {resolution}")
        self.world = world
        self.resolution = float(resolution)
        self.threshold = max(float(margin), self.resolution)
        self.exact_calls = 0
        self._n = world.model.n_joints
        self._radii = np.ascontiguousarray(world.motion_radii()[: self._n])
        fk = world.placed_frames
        bounds = world.bounds
        self._fk = (fk.consts, fk.joints, fk.stage, fk.tail)
        self._trees = (bounds.root, bounds.node_c, bounds.node_r, bounds.node_kids,
                       bounds.box_R, bounds.box_t, bounds.box_h, bounds.rs, bounds.rr)
        self._q = np.zeros((1, self._n))
        self._T = np.zeros((1, len(fk.stage), 4, 4))
        self._stacks = stacks()
        self._pair_order = bounds.pair_order
        n_pairs = len(self._pair_order)
        self._anchor_d, self._anchor_p = np.empty(n_pairs), np.empty(n_pairs)
        self._near = np.empty(n_pairs, dtype=np.int64)
        self._kept = np.empty(len(bounds.rs), dtype=np.int64)
        self._ends, self._cum = np.empty((2, self._n)), np.empty(2)
        # the blocked-motion probe's own configuration, transforms and (empty) anchors
        self._probe_q, self._probe_T = np.zeros_like(self._q), np.zeros_like(self._T)
        self._probe_anchors = np.full(n_pairs, -np.inf)

    def _config(self, q, name: str) -> np.ndarray:
        """``q`` as a float array of the joints' shape (finiteness is the kernels' check)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self._n,):
            raise InputError(name, f"expected shape ({self._n},), got {q.shape}")
        return q

    def lower_bound(self, q, cap: float = REFINE) -> float:
        """A lower bound [m] on the clearance at ``q`` (the covers'), capped at ``cap``;
        at most the covers' slack below the truth where it is below ``cap``."""
        q = self._config(q, "q")
        if not np.all(np.isfinite(q)):
            raise InputError("q", f"must be finite, got {q}")
        self._q[0] = q
        place_bodies(self._q, *self._fk, self._T)
        return float(_lowest(self._T, *self._trees, float(cap), -np.inf, *self._stacks,
                             _NO_ANCHORS, _NO_ANCHORS, 0.0, 0.0))

    def free(self, q) -> bool:
        """Whether ``q`` [rad] is collision-free: :meth:`CollisionWorld.in_collision`'s
        answer, certified by the covers where they clear every pair."""
        q = self._config(q, "q")
        state = _state(q, *self._fk, *self._trees, self._q, self._T, *self._stacks)
        if state > 0:
            return True
        if state < 0:
            raise InputError("q", f"must be finite, got {q}")
        self.exact_calls += 1
        return bool(self.world.collision_free_batch(q[None])[0])

    def motion_free(self, qa, qb) -> bool:
        """Whether the straight joint-space motion ``qa`` -> ``qb`` [rad] keeps the
        threshold (see the module docstring), both ends included."""
        qs = self._ends
        qs[0], qs[1] = self._config(qa, "qa"), self._config(qb, "qb")
        return self._polyline_free(qs, ("qa", "qb"))

    def path_free(self, path) -> bool:
        """:meth:`motion_free` along the joint polyline ``path`` (m, 4) as one motion: the
        advancement runs on through its vertices, and a pair measured near contact stays
        bounded past them."""
        qs = np.asarray(path, dtype=float)
        if qs.ndim != 2 or len(qs) < 1 or qs.shape[1] != self._n:
            raise InputError("path", f"expected shape (m, {self._n}), got {qs.shape}")
        if len(qs) == 1:
            qs = np.vstack([qs, qs])
        return self._polyline_free(np.ascontiguousarray(qs), ("path", "path"))

    def points_clear(self, path, margin: float) -> bool:
        """Whether every point :func:`~bob_opt.collision.swept.check_path` checks along
        the joint polyline ``path`` (m, n) [rad] -- evenly spaced, at most the resolution
        of motion apart -- has at least ``max(margin, resolution)`` [m] of FCL's exact
        clearance: the verdict ``res.ok and res.min_clearance >= margin`` of
        ``check_path(world, path, resolution, exact_below=margin)``, found by walking
        the points in order (the covers skip those that the last bound clears, FCL looks
        where they cannot tell) and stopping at the first that fails."""
        from bob_opt.collision.swept import check_points

        qs = np.asarray(path, dtype=float)
        if qs.ndim != 2 or len(qs) < 1 or qs.shape[1] != self._n:
            raise InputError("path", f"expected shape (m, {self._n}), got {qs.shape}")
        if len(qs) == 1:
            qs = np.vstack([qs, qs])
        if not np.all(np.isfinite(qs)):
            bad = next(k for k in range(len(qs)) if not np.all(np.isfinite(qs[k])))
            raise InputError("path", f"must be finite, got {qs[bad]}")
        q_grid, pos, _ = check_points(qs, self._radii, self.resolution)
        threshold = max(float(margin), self.resolution)
        trees, order, anchor_d, anchor_p = self._pairs(
            qs, self._cum if len(qs) == 2 else np.empty(len(qs)))
        anchor_d[:] = -np.inf  # nothing measured yet
        # A coarse pass first: its deepest point, where a blocked motion is most likely
        # caught, is looked at at once, and the stretches it clears are not walked.
        coarse = np.empty(len(pos) // _PROBE_STRIDE + 2)
        first = True
        while True:
            i = _coarse(q_grid, _PROBE_STRIDE, threshold + _PROBE_REACH * self.resolution,
                        threshold, first, *self._fk, *trees, self._q, self._T,
                        *self._stacks, coarse)
            at = -2 - i if i <= -2 else i
            if at >= 0 and not self._exact_look(trees, order, anchor_d, anchor_p,
                                                float(pos[at]), threshold):
                return False
            if i > -2:
                break
            first = False  # (the point below zero was not: the whole pass, for the walk)
        i = 0
        while True:
            i = _walk_points(q_grid, pos, i, coarse, _PROBE_STRIDE, threshold, REFINE,
                             *self._fk, *trees, self._q, self._T, *self._stacks, anchor_d,
                             anchor_p)
            if i >= len(pos):
                return True
            if not self._exact_look(trees, order, anchor_d, anchor_p, float(pos[i]), threshold):
                return False

    def _pairs(self, qs: np.ndarray, cum: np.ndarray
               ) -> tuple[_Trees, np.ndarray, np.ndarray, np.ndarray]:
        """The pairs a motion along ``qs`` must watch, with their anchor arrays: all of
        them, or in a world of more than ``_CULL_FROM`` pairs those that come near
        enough (``cum``: scratch for the vertices' positions)."""
        trees, order = self._trees, self._pair_order
        anchor_d, anchor_p = self._anchor_d, self._anchor_p
        if len(trees[7]) > _CULL_FROM and (total := _measure(qs, self._radii, cum)) >= 0.0:
            # No body point moves more than total / 2 from where it is halfway along: a
            # pair further apart than that plus REFINE there stays above every cap
            # the walks use, and is left out of this motion (exactly: its true distance
            # is above the cap everywhere, so no bound of the others is lifted past it).
            _at(qs, cum, 0.5 * total, 0, self._q)
            place_bodies(self._q, *self._fk, self._T)
            rs = trees[7]
            n = _cull(self._T, *trees[:7], rs, REFINE + 0.5 * total, self._kept)
            kept = self._kept[:n]
            trees = (*trees[:7], np.ascontiguousarray(rs[kept]), trees[8])
            order = np.concatenate([order[kept], order[len(rs):]])
            anchor_d, anchor_p = anchor_d[:len(order)], anchor_p[:len(order)]
        return trees, order, anchor_d, anchor_p

    def _exact_look(self, trees: _Trees, order: np.ndarray, anchor_d: np.ndarray,
                    anchor_p: np.ndarray, p: float, threshold: float) -> bool:
        """FCL on the pairs whose bounds are below ``threshold`` at the transforms in
        ``self._T`` (position ``p`` [m] of the motion): False if one is closer; else each
        measured distance anchors its pair, and True."""
        self.exact_calls += 1
        n = _near(self._T, *trees, threshold, *self._stacks, anchor_d, anchor_p, p, 1.0,
                  self._near)
        for k in self._near[:n]:
            d = self.world.pair_distance(self._T[0], int(order[k]))
            if d < threshold:
                return False
            anchor_d[k], anchor_p[k] = d, p
        if n == 0:  # (the kernels agree, so never; should they not, still no hang)
            c = self.world.clearance_of(self._T[0], np.inf).distance
            if c < threshold:
                return False
            anchor_d[:], anchor_p[:] = c, p  # the whole clearance bounds every pair
        return True

    def _blocked(self, qs: np.ndarray, cum: np.ndarray, trees: _Trees, order: np.ndarray,
                 p: float) -> bool:
        """Whether a probe finds the motion along ``qs`` (vertices at ``cum``) blocked past
        position ``p`` [m]. It looks with FCL where the covers' bound is deepest (or at the
        first well below zero: :func:`_probe`). A pair there closer than the threshold
        less the resolution, or in contact, is a point the advancement cannot pass: it
        passes nothing closer (the module docstring) nor, where that is 0, anything within
        half a resolution (two visited points, each at least the threshold and at most a
        resolution apart, leave nothing between them nearer than the threshold less half
        of it). So True is the advancement's verdict too. The probe has buffers of its own:
        the advancement's transforms and anchors are left as they were."""
        res = self.resolution
        below = max(self.threshold - res, 0.0)
        q, T, anchor_d = self._probe_q, self._probe_T, self._probe_anchors
        at = _probe(qs, cum, p, _BLOCK_SPACING * res, below, -_BLOCK_DEEP * res, *self._fk,
                    *trees, q, T, *self._stacks)
        if at < 0.0:
            return False
        self.exact_calls += 1
        # (a pair whose bound is at least this is neither closer than below nor in contact)
        n = _near(T, *trees, max(below, 0.5 * res), *self._stacks, anchor_d[:len(order)],
                  anchor_d[:len(order)], at, 1.0, self._near)
        for k in self._near[:n]:
            d = self.world.pair_distance(T[0], int(order[k]))
            if d < below or d <= 0.0:  # (FCL's distance of a mesh pair in contact is 0)
                return True
        return False

    def _polyline_free(self, qs: np.ndarray, names: tuple[str, str],
                       probe: bool = True) -> bool:
        """The advancement along ``qs`` (m >= 2, n), with FCL's looks where the covers
        cannot certify a point: FCL measures only the pairs whose bounds are below the
        threshold there, and each measured distance ``d`` at ``p0`` [m] then bounds its
        pair by ``d - |p - p0|`` along the rest, so a pair near contact costs one FCL
        distance per step and the pairs far from anything none. With ``probe``, the rest
        of the motion is probed for a blocking point (:meth:`_blocked`) at the first point
        the covers cannot certify, or at once where the motion is long: the same verdict,
        sooner where it is False."""
        cum = self._cum if len(qs) == 2 else np.empty(len(qs))
        trees, order, anchor_d, anchor_p = self._pairs(qs, cum)
        p, first = 0.0, True
        if probe and (_measure(qs, self._radii, cum)
                      > _BLOCK_AT_ONCE * _BLOCK_SPACING * self.resolution):
            probe = False  # (a long motion: probed at once)
            if self._blocked(qs, cum, trees, order, 0.0):
                return False
        while True:
            p = _advance(qs, self._radii, cum, p, first, self.threshold, self.resolution,
                         REFINE, *self._fk, *trees, self._q, self._T, *self._stacks, anchor_d,
                         anchor_p)
            first = False
            if p < 0.0:  # (before cum is read: it is not filled past a bad vertex)
                bad = next(k for k in range(len(qs)) if not np.all(np.isfinite(qs[k])))
                name = names[0] if bad == 0 else names[1]
                raise InputError(name, f"must be finite, got {qs[bad]}")
            if p > cum[-1] + 1.0:
                return True
            if probe:  # (once: a motion near contact is most often blocked further on)
                probe = False
                if self._blocked(qs, cum, trees, order, p):
                    return False
            if not self._exact_look(trees, order, anchor_d, anchor_p, p, self.threshold):
                return False
            # every pair is now at least the threshold here: _advance steps on from p


def warm_up() -> None:
    """Compile (or load from the cache) the kernels of :meth:`MotionChecker.lower_bound`
    and :meth:`MotionChecker.points_clear` (the planner's), with the argument types they
    pass (for :mod:`bob_opt._precompile`)."""
    b = tiny()
    trees = (b.root, b.node_c, b.node_r, b.node_kids, b.box_R, b.box_t, b.box_h, b.rs, b.rr)
    _lowest(np.zeros((1, 2, 4, 4)), *trees, float(REFINE), -np.inf, *stacks(), _NO_ANCHORS,
            _NO_ANCHORS, 0.0, 0.0)
    # one joint, two bodies on the base's frame: place_bodies' argument types
    fk = (np.eye(4)[None], np.zeros(1, dtype=np.int64), np.zeros(2, dtype=np.int64),
          np.broadcast_to(np.eye(4), (2, 4, 4)).copy())
    q_grid, pos = np.zeros((2, 1)), np.array([0.0, RESOLUTION])
    q, T = np.zeros((1, 1)), np.zeros((1, 2, 4, 4))
    anchors = np.full(len(b.rs) + len(b.rr), -np.inf), np.zeros(len(b.rs) + len(b.rr))
    coarse = np.empty(2)
    _coarse(q_grid, _PROBE_STRIDE, 2 * RESOLUTION, RESOLUTION, True, *fk, *trees, q, T,
            *stacks(), coarse)
    _walk_points(q_grid, pos, 0, coarse, _PROBE_STRIDE, RESOLUTION, REFINE, *fk, *trees, q, T,
                 *stacks(), *anchors)

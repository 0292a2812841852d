"""Grid A* planning refined with full-arm FCL checks (the BOB report's section 2.3, made whole).

1. **Grid**: the (x', y', theta1) occupancy grid for this move (see :mod:`.grid`).
2. **Search**: A* from the start tip's cell to the goal tip's cell (:mod:`.astar`).
3. **Pitch**: the tool pitch is not searched; it is interpolated along the path by arc
   length, with at least 15 waypoints per 90 deg of pitch change (the BOB report's rule).
4. **IK**: task-space points go through the closed form on one elbow branch.
5. **Refinement**: the grid knows only the tip. Straight task-space segments between
   grid-path nodes are swept-checked against the full arm, tool and held object;
   shortcutting keeps the longest segment from each node that stays collision-free with
   at least ``clearance_margin`` of clearance (the swept check's verdict, from the
   compiled motion checker: :meth:`~bob_opt.collision.motion.MotionChecker.points_clear`).
   If even the grid path's own next step collides, the obstacle in contact is inflated in
   the grid and the move replanned.
6. **Fallback**: where the grid cannot start, finish or connect (a tip in a cell the
   inflation filled, a tip outside the grid, a gap narrower than the inflation), a
   joint-space RRTConnect on the compiled motion checker plans the move (:mod:`.rrt`).
7. The output joint path passes the swept check, or the plan fails.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from bob_opt.collision.motion import MotionChecker
from bob_opt.collision.swept import check_path
from bob_opt.collision.world import CollisionWorld
from bob_opt.errors import GoalInCollision, PlanningError, StartInCollision, UnreachableError
from bob_opt.ik.closed_form import inverse_kinematics, solve_closed_form
from bob_opt.kinematics.forward import tool_pitch
from bob_opt.kinematics.planar import planar_arm
from bob_opt.planning.astar import astar
from bob_opt.planning.grid import (GridSpec, ObstacleLayer, build_grid, grid_to_tip,
                                   obstacle_layer, tip_to_grid)
from bob_opt.planning.rrt import RRTConfig, rrt_connect, shortcut


@dataclass(frozen=True)
class PlannerConfig:
    """Planner settings. Lengths [m], angles [rad].

    Attributes:
        grid: Grid limits and resolution (None: :meth:`GridSpec.for_model` of the world's arm).
        inflation: Tool size around the tip, added to every object in the grid (a held
            object's own radius is added on top).
        clearance_margin: Shortcut segments keep at least this clearance.
        resolution: Swept-check resolution (contact distance and step bound).
        task_step: Spacing of IK samples along a task-space segment.
        waypoints_per_90deg: Minimum waypoints per 90 deg of pitch change.
        via_spacing: Spacing of the output vias along the tip path.
        max_replans: Grid re-inflations before giving up.
        replan_inflation: Extra inflation per replan for the obstacle in contact.
        elbow: IK branch.
        compiled_search: Run A* compiled (False: the same search in pure Python).
        fallback: Where the grid cannot start, finish or connect, plan in joint space
            with RRTConnect on the compiled motion checker (:mod:`.rrt`).
        rrt: The fallback's settings.
        joint_shortcuts: Random joint-space shortcuts tried on the finished path, each
            kept where the compiled motion checker certifies it at the fallback's
            threshold (:func:`rrt_margin`), with the fallback's seed; 0 (the default):
            none. Shorter motions, but the tip leaves the task-space path between the
            kept vias (``bob bench plan`` prints what it gains).
    """

    grid: GridSpec | None = None
    inflation: float = 0.02
    clearance_margin: float = 0.003
    resolution: float = 1e-3
    task_step: float = 0.005
    waypoints_per_90deg: int = 15
    via_spacing: float = 0.02
    max_replans: int = 3
    replan_inflation: float = 0.02
    elbow: str = "up"
    compiled_search: bool = True
    fallback: bool = True
    rrt: RRTConfig = RRTConfig()
    joint_shortcuts: int = 0


@dataclass(frozen=True)
class PlannedPath:
    """A collision-free joint path and how it was found.

    Attributes:
        q: Joint vias [rad], shape (m, 4), start to goal.
        tip: Tip positions at the vias [m], (m, 3).
        stage_times: Wall time [s] per stage: grid, search, ik+refine, total.
        joint_length: Sum of ||dq|| over the vias [rad].
        tip_length: Length of the tip's path [m] (FK of the joint-linear motion).
        min_clearance: Smallest clearance along the path [m], and its pair: exact (FCL)
            below the clearance margin, above it a lower bound from the sphere covers
            (``bob bench plan`` measures the exact value).
        start_snap, goal_snap: How far [m] the start and goal moved to free cells.
        expansions: A* cells expanded (over all replans).
        replans: Grid re-inflations needed.
        used_grid: False when the direct task-space segment was clear (no search needed).
        used_rrt: The grid could not plan the move and the joint-space fallback did.
    """

    q: np.ndarray
    tip: np.ndarray
    stage_times: dict
    joint_length: float
    tip_length: float
    min_clearance: float
    min_pair: tuple[str, str]
    start_snap: float
    goal_snap: float
    expansions: int
    replans: int
    used_grid: bool
    used_rrt: bool = False


def path_lengths(world: CollisionWorld, q: np.ndarray, samples: int = 20) -> tuple[float, float]:
    """Joint-space length [rad] and tip path length [m] of the joint-linear path ``q``."""
    joint = float(np.linalg.norm(np.diff(q, axis=0), axis=1).sum())
    s = np.linspace(0.0, 1.0, samples, endpoint=False)
    dense = (q[:-1, None, :] + s[None, :, None] * np.diff(q, axis=0)[:, None, :]).reshape(-1, 4)
    dense = np.vstack([dense, q[-1:]])
    tip = world.tip_positions(dense)
    return joint, float(np.linalg.norm(np.diff(tip, axis=0), axis=1).sum())


class Planner:
    """Plans moves of the tool tip in one collision world."""

    def __init__(self, world: CollisionWorld, config: PlannerConfig | None = None) -> None:
        self.world = world
        self.config = config or PlannerConfig()
        self.arm = planar_arm(world.model)
        self.grid = self.config.grid or GridSpec.for_model(world.model)
        held = 0.0
        if world.attached is not None:
            held = float(np.linalg.norm(world.attached.mesh.bounds, axis=1).max())
        self.inflation = self.config.inflation + held
        self._layers: dict[tuple[tuple[str, float], ...], ObstacleLayer] = {}
        self._checker_cache: MotionChecker | None = None
        self._ends_memo: tuple[tuple[bytes, bytes], tuple[float, float]] | None = None

    def _ends_clearance(self, start_q: np.ndarray, goal_q: np.ndarray) -> tuple[float, float]:
        """The clearances [m] of a move's ends up to the margin (FCL's; asked for once
        per move, however often it is refined)."""
        key = (start_q.tobytes(), goal_q.tobytes())
        if self._ends_memo is None or self._ends_memo[0] != key:
            margin = self.config.clearance_margin
            self._ends_memo = key, (self.world.clearance(start_q, margin).distance,
                                    self.world.clearance(goal_q, margin).distance)
        return self._ends_memo[1]

    @property
    def _checker(self) -> MotionChecker:
        """The shortcut search's motion checker (built at its first use)."""
        if self._checker_cache is None:
            self._checker_cache = MotionChecker(self.world, resolution=self.config.resolution)
        return self._checker_cache

    # ------------------------------------------------------------------ public

    def plan(self, start_q, goal_position, goal_pitch: float, start_label: str = "start",
             goal_label: str = "goal") -> PlannedPath:
        """A collision-free path from configuration ``start_q`` to the tip at
        ``goal_position`` [m] with pitch ``goal_pitch`` [rad].

        Raises:
            StartInCollision, GoalInCollision: naming the colliding pairs.
            UnreachableError: the goal has no IK solution.
            PlanningError: no path (the grid's reason and the fallback's), or with
                ``fallback=False`` the grid's alone (a start or goal outside it, ...).
        """
        t_total = time.perf_counter()
        cfg, world = self.config, self.world
        start_q = np.asarray(start_q, dtype=float)
        hit = world.in_collision(start_q)
        if hit.colliding:
            raise StartInCollision(f"the {start_label} configuration is in collision: "
                                   + _pairs_text(hit.pairs), hit.pairs)
        goal_position = np.asarray(goal_position, dtype=float)
        try:
            goal_q = inverse_kinematics(goal_position, goal_pitch, world.tool, cfg.elbow, world.model)
        except UnreachableError as exc:
            raise UnreachableError(f"{goal_label}: {exc}", reason=exc.reason, distance=exc.distance,
                                   joint=exc.joint, excess=exc.excess) from None
        hit = world.in_collision(goal_q)
        if hit.colliding:
            raise GoalInCollision(f"the {goal_label} configuration is in collision: "
                                  + _pairs_text(hit.pairs), hit.pairs)
        times = {"grid": 0.0, "search": 0.0, "refine": 0.0, "rrt": 0.0}
        try:
            result, used_grid, expansions, snaps, replan = self._grid_path(
                start_q, goal_q, goal_position, goal_pitch, start_label, goal_label, times)
            used_rrt = False
        except PlanningError as exc:
            if not cfg.fallback:
                raise
            t0 = time.perf_counter()
            result = self._rrt(start_q, goal_q, exc, start_label, goal_label)
            times["rrt"] = time.perf_counter() - t0
            used_grid, used_rrt, expansions, snaps, replan = False, True, 0, (0.0, 0.0), 0
        if cfg.joint_shortcuts > 0:
            t0 = time.perf_counter()
            result = self._joint_shortcuts(result[0], start_label, goal_label)
            times["shortcuts"] = time.perf_counter() - t0
        q, min_clearance, min_pair = result
        joint_length, tip_length = path_lengths(world, q)
        times["total"] = time.perf_counter() - t_total
        return PlannedPath(
            q=q,
            tip=world.tip_positions(q),
            stage_times=times,
            joint_length=joint_length,
            tip_length=tip_length,
            min_clearance=min_clearance,
            min_pair=min_pair,
            start_snap=snaps[0],
            goal_snap=snaps[1],
            expansions=expansions,
            replans=replan,
            used_grid=used_grid,
            used_rrt=used_rrt,
        )

    # ------------------------------------------------------------------ stages

    def _grid_path(self, start_q: np.ndarray, goal_q: np.ndarray, goal_position: np.ndarray,
                   goal_pitch: float, start_label: str, goal_label: str,
                   times: dict[str, float]
                   ) -> tuple[tuple[np.ndarray, float, tuple[str, str]], bool, int,
                              tuple[float, float], int]:
        """The grid stages: the direct segment, else A* in the grid and refinement, with
        re-inflation. Returns (vias, clearance, pair), whether the grid was searched, the
        cells expanded, the snaps and the replans; PlanningError where it cannot."""
        cfg, world = self.config, self.world
        start_tip = world.tip_positions(start_q)
        start_pitch = float(tool_pitch(start_q))
        zs = self.arm.shoulder_height
        start_g, goal_g = tip_to_grid(start_tip, zs), tip_to_grid(goal_position, zs)
        spec = self.grid
        cells: list[tuple[int, int, int]] = []
        for label, (r, h, th) in ((start_label, start_g), (goal_label, goal_g)):
            cell = spec.index_of(r, h, th)
            if cell is None:
                raise PlanningError(f"the {label} tip (r {r:.3f} m, h {h:.3f} m, theta1 "
                                    f"{math.degrees(th):.1f} deg) is outside the planning grid")
            cells.append(cell)
        pitches = [start_pitch, goal_pitch, 0.5 * (start_pitch + goal_pitch)]

        extra: dict[str, float] = {}
        expansions = 0
        snaps = (0.0, 0.0)
        # The first shortcut the refinement tries is the straight task-space segment from
        # start to goal; when it is clear, the grid search has nothing to add.
        t0 = time.perf_counter()
        ends = np.array([[*start_g, start_pitch], [*goal_g, goal_pitch]])
        result = self._refine(ends, start_q, goal_q, direct_only=True)
        used_grid = not isinstance(result, tuple)
        times["refine"] += time.perf_counter() - t0
        replan = 0
        for replan in range(cfg.max_replans + 1):
            if isinstance(result, tuple):
                break
            t0 = time.perf_counter()
            grid = build_grid(spec, world.model, world.tool, list(world.obstacles), pitches,
                              self.inflation, extra, layer=self._layer(extra))
            t1 = time.perf_counter()
            found = astar(grid, cells[0], cells[1], start_label, goal_label, compiled=cfg.compiled_search)
            t2 = time.perf_counter()
            times["grid"] += t1 - t0
            times["search"] += t2 - t1
            expansions += found.expansions
            snaps = (found.start_snap, found.goal_snap)
            nodes = self._nodes(found.cells, start_g, goal_g, start_pitch, goal_pitch)
            result = self._refine(nodes, start_q, goal_q)
            times["refine"] += time.perf_counter() - t2
            if isinstance(result, tuple):
                break
            contact = result
            if contact is None or contact not in {o.name for o in world.obstacles}:
                raise PlanningError(f"no collision-free path from the {start_label} to the "
                                    f"{goal_label}: the arm meets {contact or 'itself'} along "
                                    f"the grid path")
            extra[contact] = extra.get(contact, 0.0) + cfg.replan_inflation
        if not isinstance(result, tuple):
            raise PlanningError(f"no collision-free path from the {start_label} to the "
                                f"{goal_label} after {cfg.max_replans} re-inflations of the grid")
        return result, used_grid, expansions, snaps, replan

    def _layer(self, extra: dict[str, float]) -> ObstacleLayer:
        """The scene's cells in the grid at these extra inflations: built once per
        planner (its world's scene does not change) and inflation, then kept."""
        key = tuple(sorted(extra.items()))
        layer = self._layers.get(key)
        if layer is None:
            world = self.world
            layer = self._layers[key] = obstacle_layer(self.grid, world.model,
                                                       list(world.obstacles), self.inflation,
                                                       extra)
        return layer

    def _rrt(self, start_q: np.ndarray, goal_q: np.ndarray, grid_error: PlanningError,
             start_label: str, goal_label: str) -> tuple[np.ndarray, float, tuple[str, str]]:
        """The joint-space fallback: RRTConnect keeping the clearance margin, relaxed to
        the ends' own clearance as the grid's refinement relaxes it (:func:`rrt_margin`),
        then vias as for a grid path (which pass the swept check, or the move fails)."""
        cfg, world = self.config, self.world
        prefix = f"no collision-free path from the {start_label} to the {goal_label}"
        reason = str(grid_error).removeprefix(prefix).lstrip(": ")
        checker = MotionChecker(world, rrt_margin(world, start_q, goal_q, cfg,
                                                  self._ends_clearance(start_q, goal_q)),
                                cfg.resolution)
        model = world.model
        path = rrt_connect(checker, start_q, goal_q, model.lower, model.upper, cfg.rrt)
        if path is None:
            raise PlanningError(f"{prefix}: the grid: {reason}; joint-space RRTConnect: none "
                                f"found in {cfg.rrt.samples} samples") from None
        try:
            return self._vias(dense_edges(path))
        except PlanningError as exc:
            raise PlanningError(f"{prefix}: the grid: {reason}; joint-space RRTConnect: "
                                f"{exc}") from None

    def _joint_shortcuts(self, q: np.ndarray, start_label: str, goal_label: str
                         ) -> tuple[np.ndarray, float, tuple[str, str]]:
        """``q`` with random pairs of its vias joined straight in joint space where the
        motion checker certifies it (:func:`~bob_opt.planning.rrt.shortcut`), then vias
        as for any path (which pass the swept check)."""
        cfg, world = self.config, self.world
        checker = MotionChecker(world, rrt_margin(world, q[0], q[-1], cfg,
                                                  self._ends_clearance(q[0], q[-1])),
                                cfg.resolution)
        path = shortcut(checker, q, cfg.joint_shortcuts, np.random.default_rng(cfg.rrt.seed))
        try:
            return self._vias(dense_edges(path))
        except PlanningError as exc:  # (the vias' own check: never seen to fail)
            raise PlanningError(f"no collision-free path from the {start_label} to the "
                                f"{goal_label}: its joint-space shortcuts: {exc}") from None

    def _nodes(self, cells, start_g, goal_g, start_pitch, goal_pitch) -> np.ndarray:
        """Turning points of the grid path in (r, h, theta, pitch), exact start and goal,
        pitch interpolated by metric arc length."""
        spec = self.grid
        coords = np.column_stack([spec.r(cells[:, 0]), spec.h(cells[:, 1]), spec.theta(cells[:, 2])])
        coords = np.vstack([start_g, coords[1:-1], goal_g]) if len(coords) > 2 else np.array([start_g, goal_g])
        if len(cells) > 3:  # keep the turning points of straight runs of cells
            steps = np.diff(cells, axis=0)
            keep = np.concatenate([[True, True], np.any(steps[2:] != steps[1:-1], axis=1), [True]])
            keep[-2] = True  # the last cell links to the exact goal
            coords = coords[keep]
        metric = np.array([1.0, 1.0, spec.rho])
        seg = np.linalg.norm(np.diff(coords, axis=0) * metric, axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        frac = s / s[-1] if s[-1] > 0 else np.linspace(0.0, 1.0, len(s))
        pitch = start_pitch + frac * (goal_pitch - start_pitch)
        return np.column_stack([coords, pitch])

    def _segment(self, a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
        """Joint polyline of the straight task-space segment a -> b (r, h, theta, pitch),
        sampled every ``task_step`` of tip motion and at least the pitch rule's density;
        None where IK fails on it."""
        cfg = self.config
        metric = np.array([1.0, 1.0, self.grid.rho])
        length = float(np.linalg.norm((b[:3] - a[:3]) * metric))
        n_pitch = math.ceil(cfg.waypoints_per_90deg * abs(b[3] - a[3]) / (math.pi / 2))
        n = max(int(math.ceil(length / cfg.task_step)), n_pitch + 1, 1)
        s = np.linspace(0.0, 1.0, n + 1)[:, None]
        pts = a + s * (b - a)
        tips = grid_to_tip(pts[:, 0], pts[:, 1], pts[:, 2], self.arm.shoulder_height)
        sol = solve_closed_form(tips, pts[:, 3], tool=self.world.tool, elbow=cfg.elbow,
                                model=self.world.model)
        if not np.all(sol.ok):
            return None
        return sol.q

    def _refine(self, nodes: np.ndarray, start_q: np.ndarray, goal_q: np.ndarray,
                direct_only: bool = False):
        """Greedy shortcutting over the grid-path nodes. Returns the joint vias, or the
        name of the obstacle that blocks the grid path itself (None for self-contact).
        With ``direct_only`` just the first-to-last segment is tried (False if it fails)."""
        cfg, world = self.config, self.world
        # the margin is relaxed to the ends' own clearance where they are closer than it
        ends = self._ends_clearance(start_q, goal_q)
        # (the compiled walk gives check_path's verdict, identically: shortcuts are tried
        # on it, and check_path names the contact where a grid step itself is blocked)
        checker = self._checker if world.bounds is not None else None
        m = len(nodes)
        i = 0
        pieces: list[np.ndarray] = []
        while i < m - 1:
            j = m - 1
            chosen = None
            while j > i:
                seg = self._segment(nodes[i], nodes[j])
                if seg is not None:
                    seg[0] = pieces[-1][-1] if pieces else start_q
                    if j == m - 1:
                        seg[-1] = goal_q
                    margin = min(cfg.clearance_margin, ends[0] if i == 0 else np.inf,
                                 ends[1] if j == m - 1 else np.inf)
                    if checker is not None:  # check_path's verdict below, compiled
                        margin_ok = checker.points_clear(seg, margin)
                    else:
                        res = check_path(world, seg, cfg.resolution,
                                         exact_below=cfg.clearance_margin, first_contact=False)
                        margin_ok = res.ok and res.min_clearance >= margin
                    if margin_ok:
                        chosen = seg
                        break
                    if direct_only:
                        return False
                    if j == i + 1 and checker is not None:  # what blocks it, by name
                        res = check_path(world, seg, cfg.resolution,
                                         exact_below=cfg.clearance_margin, first_contact=False)
                    if j == i + 1 and not res.ok:
                        pair = res.contact_pair or ("", "")
                        robot = set(world.robot_names)
                        return next((n for n in pair if n not in robot), None)
                elif direct_only:
                    return False
                elif j == i + 1:
                    raise PlanningError("the grid path passes a point the IK cannot reach")
                j = i + max((j - i) // 2, 1) if j - i > 1 else i
            if chosen is None:
                # adjacent nodes passed the swept check but not the margin: keep them
                chosen = self._segment(nodes[i], nodes[i + 1])
                if chosen is None:
                    raise PlanningError("the grid path passes a point the IK cannot reach")
                chosen[0] = pieces[-1][-1] if pieces else start_q
                j = i + 1
            pieces.append(chosen)
            i = j
        return self._vias(pieces)

    def _vias(self, pieces: list[np.ndarray]) -> tuple[np.ndarray, float, tuple[str, str]]:
        """Thin each checked piece to vias every ``via_spacing`` of tip motion, keeping the
        pitch rule's density. The joint-linear path between the kept vias is what the
        output is, so it is swept-checked again (falling back to the dense piece).

        Returns the vias and the smallest clearance along them, with its pair."""
        cfg = self.config
        out = [pieces[0][:1]]
        min_c, min_pair = np.inf, ("", "")
        for piece in pieces:
            tip = self.world.tip_positions(piece)
            along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(tip, axis=0), axis=1))])
            pitch = tool_pitch(piece)
            n_pitch = math.ceil(cfg.waypoints_per_90deg * abs(pitch[-1] - pitch[0]) / (math.pi / 2))
            n = max(int(math.ceil(along[-1] / cfg.via_spacing)), n_pitch + 1, 1)
            idx = np.unique(np.round(np.linspace(0, len(piece) - 1, n + 1)).astype(int))
            kept = piece[idx]
            res = check_path(self.world, kept, cfg.resolution, exact_below=cfg.clearance_margin)
            if not res.ok:
                kept = piece
                res = check_path(self.world, kept, cfg.resolution, exact_below=cfg.clearance_margin)
                if not res.ok:  # a grid piece passed this check before; a fallback's may not
                    raise PlanningError(f"the path fails the swept check: {res.contact}")
            if res.min_clearance < min_c:
                min_c, min_pair = res.min_clearance, res.min_pair
            out.append(kept[1:])
        return np.vstack(out), float(min_c), min_pair


def rrt_margin(world: CollisionWorld, start_q, goal_q, config: PlannerConfig,
               ends: tuple[float, float] | None = None) -> float:
    """The clearance [m] a joint-space search keeps between ``start_q`` and ``goal_q``:
    the planner's margin, relaxed to just under the ends' own clearance where they are
    closer than it, and at least the resolution (the contact distance). ``ends``: the
    ends' clearances up to the margin, where the caller has them."""
    if ends is None:
        ends = (world.clearance(start_q, config.clearance_margin).distance,
                world.clearance(goal_q, config.clearance_margin).distance)
    return max(min(config.clearance_margin, 0.999 * min(ends)), config.resolution)


def dense_edges(path: np.ndarray, step: float = 0.02) -> list[np.ndarray]:
    """Each edge of the joint polyline ``path`` as a dense polyline, at most ``step``
    [rad] per joint apart, both its ends included (the swept check's and the vias'
    input)."""
    pieces = []
    for a, b in zip(path[:-1], path[1:]):
        n = max(2, int(math.ceil(float(np.abs(b - a).max()) / step)) + 1)
        pieces.append(a + np.linspace(0.0, 1.0, n)[:, None] * (b - a))
    return pieces


def _pairs_text(pairs) -> str:
    return ", ".join(f"{a} touches {b}" for a, b in pairs)

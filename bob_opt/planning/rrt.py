"""Joint-space RRTConnect on the compiled motion checker: the planner's way out where the
occupancy grid cannot start, finish or connect (a tip in a cell the grid's inflation
filled, a tip outside the grid, a gap narrower than the inflation).

Two trees grow from the start and the goal; each round one tree extends a step towards
a random sample and the other tries to connect to the new node, as in Kuffner and
LaValle's RRT-Connect (and OMPL's ``RRTConnect``). Every edge is a straight joint-space
motion that :meth:`MotionChecker.motion_free` has certified, so the path keeps the
checker's threshold. The path is then shortened by random shortcuts that keep it free.

Deterministic: the samples come from a seeded generator and the budget is a number of
samples, never a time, so the same problem gives the same path on every machine.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bob_opt.collision.motion import MotionChecker


@dataclass(frozen=True)
class RRTConfig:
    """RRTConnect settings.

    Attributes:
        step: Longest edge [rad] (the Euclidean norm over the joints), OMPL's "range".
        samples: Random samples before giving up.
        shortcuts: Random shortcut attempts on the found path.
        seed: Seed of the samples and of the shortcuts.
    """

    step: float = 0.3
    samples: int = 4000
    shortcuts: int = 60
    seed: int = 0


class _Tree:
    def __init__(self, root: np.ndarray, capacity: int) -> None:
        self.q = np.empty((capacity, len(root)))
        self.parent = np.empty(capacity, dtype=np.int64)
        self.q[0], self.parent[0], self.n = root, -1, 1

    def nearest(self, q: np.ndarray) -> int:
        d = self.q[: self.n] - q
        return int(np.argmin(np.einsum("ij,ij->i", d, d)))

    def add(self, q: np.ndarray, parent: int) -> int:
        if self.n == len(self.q):
            self.q = np.vstack([self.q, np.empty_like(self.q)])
            self.parent = np.concatenate([self.parent, np.empty_like(self.parent)])
        self.q[self.n], self.parent[self.n] = q, parent
        self.n += 1
        return self.n - 1

    def branch(self, node: int) -> np.ndarray:
        """The configurations from ``node`` back to the root."""
        out = []
        while node >= 0:
            out.append(self.q[node])
            node = int(self.parent[node])
        return np.array(out)


def _toward(a: np.ndarray, b: np.ndarray, step: float) -> np.ndarray:
    d = b - a
    n = float(np.linalg.norm(d))
    return b.copy() if n <= step else a + d * (step / n)


def rrt_connect(checker: MotionChecker, start, goal, lower, upper,
                config: RRTConfig | None = None) -> np.ndarray | None:
    """A free joint path (m, n) from ``start`` to ``goal`` [rad] within the joint limits
    ``lower`` .. ``upper``, shortcut; None when the sample budget runs out."""
    cfg = config or RRTConfig()
    start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    if checker.motion_free(start, goal):
        return np.array([start, goal])
    rng = np.random.default_rng(cfg.seed)
    trees = (_Tree(start, 256), _Tree(goal, 256))
    for k in range(cfg.samples):
        grow, other = trees[k % 2], trees[1 - k % 2]
        sample = rng.uniform(lower, upper)
        near = grow.nearest(sample)
        new = _toward(grow.q[near], sample, cfg.step)
        if not checker.motion_free(grow.q[near], new):
            continue
        node = grow.add(new, near)
        # connect: the other tree steps towards the new node until it reaches or is blocked
        o = other.nearest(new)
        while True:
            nxt = _toward(other.q[o], new, cfg.step)
            if not checker.motion_free(other.q[o], nxt):
                break
            o = other.add(nxt, o)
            if np.array_equal(nxt, new):
                a, b = grow.branch(node)[::-1], other.branch(o)[1:]
                path = np.vstack([a, b]) if grow is trees[0] else np.vstack([b[::-1], a[::-1]])
                return shortcut(checker, path, cfg.shortcuts, rng)
    return None


def shortcut(checker: MotionChecker, path: np.ndarray, tries: int,
             rng: np.random.Generator) -> np.ndarray:
    """``path`` with random pairs of its vertices joined straight where the checker
    certifies the joining motion (the vertices in between dropped)."""
    path = np.asarray(path, dtype=float)
    for _ in range(tries):
        if len(path) <= 2:
            break
        i, j = sorted(rng.choice(len(path), size=2, replace=False))
        if j - i < 2:
            continue
        if checker.motion_free(path[i], path[j]):
            path = np.vstack([path[: i + 1], path[j:]])
    return path

"""Sphere models of the robot's bodies: covers of each mesh by spheres, for fast
vectorised lower bounds on distances. FCL stays the judge wherever the spheres cannot
decide (:mod:`bob_opt.collision.world`).

**The guarantee.** A cover with slack ``delta`` of a closed mesh is a set of spheres
such that

1. every point of the solid lies inside some sphere (so the distance between two covers,
   or from a cover to an obstacle, is a lower bound on the distance between the solids);
2. every point of every sphere lies within ``delta`` of the solid (so the bound is at
   most ``delta`` below the truth, per body).

**The construction** makes both hold by design, from exact signed distances (trimesh):

* An octree of cubic cells over the mesh's bounding box is refined where a cell
  straddles the surface, down to cells of half-diagonal ``leaf``. A cell whose centre
  is further than its half-diagonal ``e`` outside the solid holds no solid point and is
  dropped; the kept cells (centre ``c``, ``e``) contain the whole solid.
* A candidate sphere at centre ``C`` has radius ``sd(C) + delta`` (``sd`` is the signed
  distance, positive inside). The ball of radius ``sd(C)`` lies in the solid, so every
  point of the candidate is within ``delta`` of it: property 2.
* A sphere covers a cell when ``|c - C| + e <= R``. Greedy set cover picks candidates
  until every kept cell is covered: property 1.

``tests/test_spheres.py`` checks both properties independently, on dense random points
of every committed mesh and of every sphere.

The robot's covers are generated from the committed STL files into
``meshes/spheres.json`` by ``bob meshes``, keyed by each file's SHA-256; a mesh with no
matching entry (a held object, an edited file) is covered when it is first used and the
result kept for the process. Links have :data:`SLACK`; the tools' parts, which are what
passes closest to the scene, :data:`TOOL_SLACK` (:func:`settings_for`).
"""

from __future__ import annotations

import hashlib
import heapq
import json
import logging
import math
from typing import TYPE_CHECKING, TypeGuard
from dataclasses import dataclass
from pathlib import Path

import numpy as np

if TYPE_CHECKING:  # (imported where used: the bounds' kernels need only SphereSet)
    import trimesh

log = logging.getLogger(__name__)

#: Slack [m] of the covers.
SLACK = 0.003
#: Slack [m] of the covers of tool parts (bodies, fingers, loop).
TOOL_SLACK = 0.0015
#: Half-diagonal [m] of the smallest octree cell of the construction (a third of the
#: slack: each cell costs up to its half-diagonal of the slack).
LEAF = 0.001
TOOL_LEAF = 0.0005
SPHERE_FILE = "spheres.json"


@dataclass(frozen=True)
class SphereSet:
    """Spheres in a body's own frame: ``centres`` (k, 3) [m], ``radii`` (k,) [m], which
    cover the body's solid with at most ``slack`` [m] outside it."""

    centres: np.ndarray
    radii: np.ndarray
    slack: float

    def __len__(self) -> int:
        return len(self.radii)

    def to_list(self) -> list[list[float]]:
        """Rows (x, y, z, r) rounded to 0.1 um, each radius grown by 0.2 um so that the
        rounded spheres still contain the exact ones."""
        return [[round(float(v), 7) for v in c] + [round(float(r) + 2e-7, 7)]
                for c, r in zip(self.centres, self.radii)]

    @classmethod
    def from_list(cls, rows, slack: float) -> "SphereSet":
        a = np.asarray(rows, dtype=float).reshape(-1, 4)
        return cls(a[:, :3].copy(), a[:, 3].copy(), float(slack))


def _signed_distance(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    import trimesh

    if len(points) == 0:
        return np.zeros(0)
    return trimesh.proximity.signed_distance(mesh, points)


def _cells(mesh: trimesh.Trimesh, leaf: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Octree cells that contain the solid: centres (n, 3), half-diagonals (n,), and the
    signed distance at each centre (n,)."""
    lo, hi = mesh.bounds
    side_leaf = 2.0 * leaf / math.sqrt(3.0)
    extent = float((hi - lo).max())
    levels = max(0, math.ceil(math.log2(max(extent / 8.0, side_leaf) / side_leaf)))
    side = side_leaf * 2**levels
    counts = np.maximum(np.ceil((hi - lo) / side).astype(int), 1)
    start = (lo + hi) / 2 - counts * side / 2
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in counts], indexing="ij"), -1).reshape(-1, 3)
    centres = start + (idx + 0.5) * side
    kept_c, kept_e, kept_sd = [], [], []
    while len(centres):
        e = side * math.sqrt(3.0) / 2
        sd = _signed_distance(mesh, centres)
        inside = sd >= e
        straddle = (np.abs(sd) < e) & ~inside
        leafs = straddle if side <= side_leaf * 1.0001 else np.zeros(len(sd), bool)
        done = inside | leafs
        kept_c.append(centres[done])
        kept_e.append(np.full(int(done.sum()), e))
        kept_sd.append(sd[done])
        split = centres[straddle & ~leafs]
        side /= 2.0
        if len(split) == 0:
            break
        octants = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * side / 2
        centres = (split[:, None, :] + octants[None]).reshape(-1, 3)
    return np.concatenate(kept_c), np.concatenate(kept_e), np.concatenate(kept_sd)


def settings_for(rel: str | None) -> tuple[float, float]:
    """(slack, leaf) [m] of the cover of the mesh file ``rel`` (None: a held object)."""
    if rel is not None and rel.startswith("tools/"):
        return TOOL_SLACK, TOOL_LEAF
    return SLACK, LEAF


def cover(mesh: trimesh.Trimesh, slack: float = SLACK, leaf: float = LEAF) -> SphereSet:
    """A sphere cover of the closed ``mesh`` with at most ``slack`` [m] outside it (see
    the module docstring for the construction and the guarantee)."""
    from scipy.spatial import cKDTree

    if not slack > 2 * leaf:
        raise ValueError(f"slack {slack} must exceed twice the leaf cell {leaf}")
    c, e, sd = _cells(mesh, leaf)
    radius = sd + slack
    chosen: list[int] = []
    todo = np.arange(len(c))  # cells not covered yet
    pool = np.flatnonzero(radius > e)  # every kept cell can centre a candidate
    while len(todo):
        # Candidates: the whole pool first, then the cells near the ones still uncovered,
        # which always cover themselves (radius >= e), so this ends.
        tree = cKDTree(c[todo])
        if not chosen:
            cand = pool
        else:
            near = tree.query_ball_point(c[todo], slack)
            cand = np.unique(todo[np.concatenate([np.asarray(n, int) for n in near])])
            cand = cand[radius[cand] > e[cand]]
        lists = []
        for k, members in zip(cand, tree.query_ball_point(c[cand], radius[cand] - leaf * 0.5)):
            members = todo[np.asarray(members, dtype=int)]
            ok = np.linalg.norm(c[members] - c[k], axis=1) + e[members] <= radius[k] + 1e-12
            lists.append(members[ok])
        covered = np.ones(len(c), bool)
        covered[todo] = False
        heap = [(-len(m), i) for i, m in enumerate(lists) if len(m)]
        heapq.heapify(heap)
        while heap:  # lazy greedy set cover
            _, i = heapq.heappop(heap)
            gain = int((~covered[lists[i]]).sum())
            if gain == 0:
                continue
            if heap and gain < -heap[0][0]:
                heapq.heappush(heap, (-gain, i))
                continue
            chosen.append(int(cand[i]))
            covered[lists[i]] = True
        todo = np.flatnonzero(~covered)
    C, R = c[chosen], radius[chosen]
    return SphereSet(C, R, float(slack))


# ---------------------------------------------------------------------- the committed file


def file_digest(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def mesh_digest(mesh: trimesh.Trimesh) -> str:
    """The SHA-256 of the mesh as binary STL: the committed file's digest when ``mesh``
    is a fresh generation of it."""
    import trimesh

    return hashlib.sha256(trimesh.exchange.stl.export_stl(mesh)).hexdigest()


def _read_bodies(path: Path) -> dict:
    """The ``bodies`` of a sphere file ({} when it is missing or unreadable)."""
    try:
        return json.loads(path.read_text()).get("bodies", {})
    except (OSError, ValueError, AttributeError):
        return {}


def _fresh(entry: dict | None, rel: str, digest: str) -> TypeGuard[dict]:
    """Whether a file's ``entry`` covers the bytes with SHA-256 ``digest``, made with
    the settings its kind has now."""
    return (entry is not None and entry.get("sha256") == digest
            and (entry.get("slack"), entry.get("leaf")) == settings_for(rel))


def stale_covers(mesh_dir: str | Path, rels: list[str]) -> list[str]:
    """The files among ``rels`` whose cover in ``mesh_dir/spheres.json`` is missing or
    was made from other bytes (or with other settings)."""
    mesh_dir = Path(mesh_dir)
    bodies = _read_bodies(mesh_dir / SPHERE_FILE)
    return [rel for rel in rels if not (mesh_dir / rel).is_file()
            or not _fresh(bodies.get(rel), rel, file_digest(mesh_dir / rel))]


def write_sphere_file(mesh_dir: str | Path, rels: list[str]) -> Path:
    """Cover the meshes ``rels`` (paths under ``mesh_dir``) and write
    ``mesh_dir/spheres.json``; covers that are still fresh are kept as they are."""
    from bob_opt.collision.meshes import load_mesh

    mesh_dir = Path(mesh_dir)
    stale = set(stale_covers(mesh_dir, rels))
    old = _read_bodies(mesh_dir / SPHERE_FILE)
    bodies = {}
    for rel in rels:
        path = mesh_dir / rel
        if rel not in stale:
            bodies[rel] = old[rel]
            continue
        slack, leaf = settings_for(rel)
        bodies[rel] = {"sha256": file_digest(path), "slack": slack, "leaf": leaf,
                       "spheres": cover(load_mesh(path), slack, leaf).to_list()}
    out = mesh_dir / SPHERE_FILE
    # one sphere per line: readable diffs when a mesh changes
    lines = ["{", ' "bodies": {']
    for k, (rel, entry) in enumerate(bodies.items()):
        rows = ",\n".join("   " + json.dumps(r) for r in entry["spheres"])
        head = {key: entry[key] for key in ("sha256", "slack", "leaf")}
        lines.append(f'  {json.dumps(rel)}: {json.dumps(head)[:-1]}, "spheres": [\n'
                     f'{rows}\n  ]}}' + ("," if k < len(bodies) - 1 else ""))
    lines += [" }", "}"]
    out.write_text("\n".join(lines) + "\n")
    _FILES.pop(out.resolve(), None)
    return out


_FILES: dict[Path, dict] = {}
_MEMO: dict[tuple, SphereSet] = {}


def _sphere_file(mesh_dir: Path) -> dict:
    """:func:`_read_bodies`, read once per process."""
    path = (mesh_dir / SPHERE_FILE).resolve()
    if path not in _FILES:
        _FILES[path] = _read_bodies(path)
    return _FILES[path]


def spheres_for(mesh: trimesh.Trimesh, digest: str | None = None,
                mesh_dir: str | Path | None = None, rel: str | None = None) -> SphereSet:
    """The cover of ``mesh``: from ``mesh_dir/spheres.json`` when its entry for ``rel``
    has the same ``digest`` (the mesh file's SHA-256), else generated once per process."""
    slack, leaf = settings_for(rel)
    if mesh_dir is not None and rel is not None and digest is not None:
        entry = _sphere_file(Path(mesh_dir)).get(rel)
        if _fresh(entry, rel, digest):
            return SphereSet.from_list(entry["spheres"], slack)
        log.info("no sphere cover of %s in %s: generating it", rel, mesh_dir)
    key = (digest or hashlib.sha256(np.asarray(mesh.vertices, float).tobytes()
                                    + np.asarray(mesh.faces, np.int64).tobytes()).hexdigest(),
           slack, leaf)
    if key not in _MEMO:
        _MEMO[key] = _cached_cover(mesh, key)
    return _MEMO[key]


def _cached_cover(mesh: trimesh.Trimesh, key: tuple) -> SphereSet:
    """:func:`cover`, kept on disk (:mod:`bob_opt._cache`) by the mesh's digest, the
    settings and this package's source: a held cube's cover is made once per machine,
    not once per run. Exact floats (repr), so a cached cover is the one computed."""
    from bob_opt._cache import cached_text, source_digest

    digest, slack, leaf = key

    def make() -> str:
        made = cover(mesh, slack, leaf)
        return json.dumps({"centres": made.centres.tolist(), "radii": made.radii.tolist()})

    text = cached_text("spheres", f"{digest}\0{slack!r}\0{leaf!r}\0{source_digest('collision')}",
                       make)
    data = json.loads(text)
    return SphereSet(np.asarray(data["centres"], dtype=float).reshape(-1, 3),
                     np.asarray(data["radii"], dtype=float), float(slack))

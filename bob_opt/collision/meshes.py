"""The project's meshes/ folder: generate, write, load and check the STL files.

``bob meshes`` (or :func:`write_meshes`) regenerates every file from dimensions; the
test suite checks the committed files against a fresh generation so they cannot drift.
The check compares geometry, not bytes (:func:`geometry_difference`, within
:data:`GEOMETRY_TOLERANCE`): another version of manifold3d or trimesh triangulates the
same solid differently, which changes no surface, while a changed dimension is caught.
Files are binary STL in metres:

* ``robot/<link>.stl`` -- base, link1..link4, each in its link's frame;
* ``tools/<tool>.stl`` and ``tools/<tool>_finger.stl`` / ``tools/buzzer_loop.stl`` --
  in joint 4's frame (``link4``); one finger centred on the tool plane;
* ``props/<prop>.stl`` -- the default props, each in its own frame (see geometry.py);
* ``spheres.json`` -- the sphere covers of the robot and tool files
  (:mod:`bob_opt.collision.spheres`), each keyed by its file's SHA-256.
"""

from __future__ import annotations

import stat
from pathlib import Path

import numpy as np
import trimesh

from bob_opt import _resources
from bob_opt.collision import geometry
from bob_opt.errors import InputError
from bob_opt.model.arm_model import ArmModel

#: meshes/ at the top of the source tree (:mod:`bob_opt._resources`).
MESH_DIR = _resources.MESH_DIR
#: [m] How far a committed file's surface may lie from a fresh generation's (either way)
#: and still be the same solid: 1 um, some 30 times the float32 rounding of an STL
#: coordinate at the arm's reach, and far below any dimension of the design.
GEOMETRY_TOLERANCE = 1e-6


def generate(model: ArmModel) -> dict[str, trimesh.Trimesh]:
    """Every mesh of ``model``'s arm and tools, by its path relative to meshes/."""
    out: dict[str, trimesh.Trimesh] = {}
    for name, frame, mesh in geometry.robot_design(model):
        out[f"robot/{name}.stl"] = geometry.to_frame(model, model.tool_names[0], frame, mesh)
    for tool_name in model.tool_names:
        tool = model.tool(tool_name)
        for part, mesh in geometry.tool_design(model, tool).items():
            suffix = "" if part == "body" else f"_{part}"
            out[f"tools/{tool_name}{suffix}.stl"] = geometry.to_frame(model, tool, "link4", mesh)
    for name, make in geometry.DEFAULT_PROPS.items():
        out[f"props/{name}.stl"] = make()
    return out


def _stl_files(model: ArmModel) -> dict[str, bytes]:
    """A fresh generation, as STL bytes per path relative to the mesh directory."""
    return {rel: trimesh.exchange.stl.export_stl(mesh) for rel, mesh in generate(model).items()}


def write_meshes(directory: str | Path, model: ArmModel) -> list[Path]:
    """Write every STL file whose geometry differs from a fresh generation (or is
    missing), then the sphere covers of the robot and tool files whose cover is missing
    or stale. A file that holds the same solid is left as it is, so its cover stays."""
    from bob_opt.collision.spheres import stale_covers, write_sphere_file

    directory = Path(directory)
    written = []
    stale = set(_stale_stl(directory, model))
    for rel, data in _stl_files(model).items():
        if rel not in stale:
            continue
        path = directory / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
        written.append(path)
    bodies = _robot_files(model)
    if stale_covers(directory, bodies):
        written.append(write_sphere_file(directory, bodies))
    return written


def _robot_files(model: ArmModel) -> list[str]:
    """The files of robot bodies: the links and every tool's parts."""
    return sorted(rel for rel in generate(model) if not rel.startswith("props/"))


def load_mesh(path: str | Path) -> trimesh.Trimesh:
    """Load one STL; a missing, empty or corrupt file is an InputError naming it.

    Each file is read once per process (and again when its size or modification time
    changes); every call returns a copy, which the caller may change."""
    path = Path(path)
    try:
        found = path.stat()
    except OSError:
        found = None
    if found is None or not stat.S_ISREG(found.st_mode):
        raise InputError("mesh", "file not found", str(path))
    key = (str(path.resolve()), found.st_mtime_ns, found.st_size)
    mesh = _LOADED.get(key)
    if mesh is None:
        mesh = _LOADED[key] = _read_mesh(path)
    return mesh.copy()


#: The meshes read so far, by (file, modification time, size).
_LOADED: dict[tuple[str, int, int], trimesh.Trimesh] = {}


def _read_mesh(path: Path) -> trimesh.Trimesh:
    try:
        mesh = trimesh.load_mesh(path, file_type="stl", process=True)
    except Exception as exc:  # trimesh raises many kinds on a corrupt file
        raise InputError("mesh", f"cannot read the STL ({type(exc).__name__}: {exc})",
                         str(path)) from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise InputError("mesh", "no triangles in the file", str(path))
    if not np.all(np.isfinite(mesh.vertices)):
        raise InputError("mesh", "vertices are not finite", str(path))
    return mesh


def geometry_difference(a: trimesh.Trimesh, b: trimesh.Trimesh, samples: int = 500,
                        seed: int = 0) -> float:
    """How far [m] the surface of one mesh lies from the other's, at most, either way:
    every vertex and ``samples`` seeded surface points of each, to the other's closest
    surface point (a symmetric Hausdorff distance over those points). Two
    triangulations of one solid give float rounding; a moved face gives its offset."""
    if len(a.faces) == 0 or len(b.faces) == 0:
        return float("inf") if len(a.faces) != len(b.faces) else 0.0
    worst = float(np.abs(a.bounds - b.bounds).max())
    for src, dst in ((a, b), (b, a)):
        pts, _ = trimesh.sample.sample_surface(src, samples, seed=seed)
        pts = np.vstack([src.vertices, pts])
        _, dist, _ = trimesh.proximity.closest_point(dst, pts)
        worst = max(worst, float(dist.max()))
    return worst


def _stale_stl(directory: Path, model: ArmModel) -> list[str]:
    fresh = generate(model)
    stale = []
    for rel, mesh in fresh.items():
        path = directory / rel
        if not path.is_file():
            stale.append(rel)
            continue
        if path.read_bytes() == trimesh.exchange.stl.export_stl(mesh):
            continue  # the same bytes: no need to measure
        try:
            committed = load_mesh(path)
        except InputError:
            stale.append(rel)
            continue
        # as loaded from STL (float32, merged), like the committed file
        regenerated = trimesh.load_mesh(trimesh.util.wrap_as_stream(
            trimesh.exchange.stl.export_stl(mesh)), file_type="stl", process=True)
        if geometry_difference(committed, regenerated) > GEOMETRY_TOLERANCE:
            stale.append(rel)
    return stale


def stale_files(directory: str | Path, model: ArmModel) -> list[str]:
    """Files in ``directory`` whose solid differs from a fresh generation's by more
    than :data:`GEOMETRY_TOLERANCE` (or that are missing), and the sphere file if a
    cover is missing or stale."""
    from bob_opt.collision.spheres import SPHERE_FILE, stale_covers

    directory = Path(directory)
    stale = _stale_stl(directory, model)
    if stale_covers(directory, _robot_files(model)):
        stale.append(SPHERE_FILE)
    return stale

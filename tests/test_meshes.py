"""meshes/: committed files match a fresh generation, are watertight, and sit on FK."""

import numpy as np
import pytest
import trimesh

from bob_opt import forward_kinematics
from bob_opt.collision import geometry
from bob_opt.collision.meshes import (GEOMETRY_TOLERANCE, MESH_DIR, generate, geometry_difference,
                                     load_mesh, stale_files, write_meshes)
from bob_opt.collision.world import Attachment, CollisionWorld
from bob_opt.errors import InputError
from bob_opt.model.arm_model import default_model

MODEL = default_model()

GENERATED = generate(MODEL)


def test_committed_meshes_match_fresh_generation():
    assert stale_files(MESH_DIR, MODEL) == []


def test_another_triangulation_of_the_same_solid_is_fresh():
    """What a newer manifold3d or trimesh does: the same surface, other triangles."""
    mesh = GENERATED["robot/link2.stl"]
    finer = mesh.subdivide()  # every face split in four, the surface unchanged
    assert len(finer.faces) == 4 * len(mesh.faces)
    assert geometry_difference(mesh, finer) < GEOMETRY_TOLERANCE / 10


@pytest.mark.parametrize("change", ["moved", "scaled", "face"])
def test_a_changed_design_is_stale(change, tmp_path):
    """A real change of the generator -- 20 um of offset, 0.01 % of scale, one bulging
    face -- is caught, as bytes or as geometry, in the file and by ``stale_files``."""
    import shutil

    shutil.copytree(MESH_DIR, tmp_path / "meshes")
    rel = "tools/standard.stl"
    mesh = GENERATED[rel].copy()
    if change == "moved":
        mesh.apply_translation([2e-5, 0, 0])
    elif change == "scaled":
        mesh.apply_scale(1.0001)
    else:
        v = mesh.vertices.copy()
        v[mesh.faces[0]] += 3 * GEOMETRY_TOLERANCE * mesh.face_normals[0]
        mesh = trimesh.Trimesh(v, mesh.faces, process=False)
    assert geometry_difference(GENERATED[rel], mesh) > GEOMETRY_TOLERANCE
    (tmp_path / "meshes" / rel).write_bytes(trimesh.exchange.stl.export_stl(mesh))
    assert rel in stale_files(tmp_path / "meshes", MODEL)


def test_write_meshes_keeps_a_file_of_the_same_solid(tmp_path):
    """``bob meshes`` on a machine whose generator triangulates differently leaves the
    committed files (and so their sphere covers) alone, and restores a changed one
    (and its cover)."""
    import shutil

    shutil.copytree(MESH_DIR, tmp_path / "meshes")
    before = {p: p.read_bytes() for p in (tmp_path / "meshes").rglob("*.stl")}
    broken = tmp_path / "meshes" / "robot" / "link1.stl"
    broken.write_bytes(trimesh.exchange.stl.export_stl(GENERATED["robot/link1.stl"].copy()
                                                       .apply_scale(1.01)))
    written = write_meshes(tmp_path / "meshes", MODEL)
    assert written == [broken, tmp_path / "meshes" / "spheres.json"]  # its cover renewed
    assert stale_files(tmp_path / "meshes", MODEL) == []
    for path, data in before.items():
        if path != broken:
            assert path.read_bytes() == data, path


def test_no_extra_files():
    on_disk = {str(p.relative_to(MESH_DIR)) for p in MESH_DIR.rglob("*.stl")}
    assert on_disk == set(GENERATED)


@pytest.mark.parametrize("rel", sorted(GENERATED))
def test_watertight(rel):
    mesh = load_mesh(MESH_DIR / rel)
    assert mesh.is_watertight, rel
    assert mesh.volume > 0


def _finger_pads(world, q):
    """World centres of the two fingers' pads, FINGER_OVERHANG back from their ends."""
    T = world.body_transforms(q)
    names = world.body_names
    corners = world.robot_corners()
    centres = []
    for label in ("finger_left", "finger_right"):
        box = corners[names.index(label)]
        lo, hi = box[:, :3].min(axis=0), box[:, :3].max(axis=0)
        pad = np.array([hi[0] - geometry.FINGER_OVERHANG, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2])
        centres.append((T[names.index(label)] @ np.append(pad, 1.0))[:3])
    return (centres[0] + centres[1]) / 2, centres


@pytest.mark.parametrize("tool", ["standard", "offset"])
def test_gripper_tip_is_between_the_fingers(tool, rng, model):
    world = CollisionWorld(MODEL, tool=tool, opening=0.03)
    qs = np.vstack([np.zeros(4), rng.uniform(model.lower, model.upper, (20, 4))])
    for q in qs:
        mid, (left, right) = _finger_pads(world, q)
        tip = forward_kinematics(q, tool=tool)
        np.testing.assert_allclose(mid, tip[:3, 3], atol=1e-6)  # STL is float32
        # the fingers sit opening + thickness apart, across the arm plane (tip y axis)
        np.testing.assert_allclose(left - right, (0.03 + geometry.FINGER[1]) * tip[:3, 1], atol=1e-6)


def test_buzzer_loop_centred_on_tip(rng, model):
    for angle in (0.0, 0.7, -1.2):
        world = CollisionWorld(MODEL, tool="buzzer", buzzer_angle=angle)
        idx = world.body_names.index("buzzer_loop")
        for q in np.vstack([np.zeros(4), rng.uniform(model.lower, model.upper, (10, 4))]):
            T = world.body_transforms(q)[idx]
            ring = world.robot_corners()[idx]
            centre = (T @ np.append(ring[:, :3].mean(axis=0), 1.0))[:3]
            np.testing.assert_allclose(centre, forward_kinematics(q, "buzzer")[:3, 3], atol=1e-6)


def test_pen_runs_between_the_jaws(rng, model):
    """The held pen (tip at the tool tip, standing on it) sits in the jaws' gap."""
    world = CollisionWorld(MODEL, tool="pen", attached=Attachment("held_pen", geometry.pen()))
    for q in np.vstack([np.zeros(4), rng.uniform(model.lower, model.upper, (5, 4))]):
        d = world.distance_between(q, "tool", "held_pen")
        assert d == pytest.approx(geometry.PEN_PLAY, abs=2e-5)


def test_props_sized_at_load_time():
    big = geometry.cube(0.04)
    assert np.allclose(big.extents, 0.04)
    holder = geometry.cube_holder(height=0.05)
    assert holder.bounds[1, 2] == pytest.approx(0.05)
    wire = geometry.buzz_wire([(0, 0), (0.05, 0.02), (0.1, 0.0)])
    assert wire.is_watertight and wire.bounds[1, 0] == pytest.approx(0.1, abs=0.002)


@pytest.mark.parametrize("make, field", [
    (lambda: geometry.cube(0.0), "cube.edge"),
    (lambda: geometry.cube(-0.02), "cube.edge"),
    (lambda: geometry.cube_holder(height=float("nan")), "holder.height"),
    (lambda: geometry.whiteboard(thickness=0), "whiteboard.thickness"),
    (lambda: geometry.buzz_wire([(0, 0)]), "wire.bends"),
    (lambda: geometry.buzz_wire([(0, 0), (0, 0), (0.1, 0)]), "wire.bends"),
])
def test_degenerate_props_name_the_field(make, field):
    with pytest.raises(InputError) as exc:
        make()
    assert exc.value.field == field


def test_missing_mesh_file_is_named(tmp_path):
    import shutil

    shutil.copytree(MESH_DIR, tmp_path / "meshes")
    (tmp_path / "meshes" / "robot" / "link3.stl").unlink()
    with pytest.raises(InputError, match="link3.stl"):
        CollisionWorld(MODEL, mesh_dir=tmp_path / "meshes")


def test_corrupt_mesh_file_is_named(tmp_path):
    import shutil

    shutil.copytree(MESH_DIR, tmp_path / "meshes")
    (tmp_path / "meshes" / "tools" / "standard.stl").write_bytes(b"solid broken\nfacet nonsense")
    with pytest.raises(InputError, match="standard.stl"):
        CollisionWorld(MODEL, mesh_dir=tmp_path / "meshes")


@pytest.mark.slow
def test_generated_in_memory_without_mesh_dir(tmp_path):
    world = CollisionWorld(MODEL, mesh_dir=tmp_path / "absent")
    assert not world.in_collision(np.zeros(4)).colliding
    assert isinstance(GENERATED["robot/base.stl"], trimesh.Trimesh)

"""Outside a source checkout (an installed wheel: no meshes/ or tasks/ beside the
package) what needs those folders still works, or says what is missing."""

import pytest

from bob_opt import _resources
from bob_opt.cli import main
from bob_opt.collision import meshes
from bob_opt.errors import InputError


def test_a_shipped_task_outside_a_checkout_is_a_clear_error(tmp_path, monkeypatch):
    assert _resources.shipped_task("square").is_file()
    monkeypatch.setattr(_resources, "TASKS_DIR", tmp_path / "absent")
    with pytest.raises(InputError, match="source checkout's tasks/"):
        _resources.shipped_task("square")


def test_urdf_export_without_the_meshes_folder_writes_generated_meshes(tmp_path, monkeypatch):
    import trimesh

    monkeypatch.setattr(meshes, "MESH_DIR", tmp_path / "absent")
    assert main(["export", "urdf", "--out", str(tmp_path / "out")]) == 0
    written = sorted((tmp_path / "out" / "meshes").rglob("*.stl"))
    assert written
    for path in written:  # the same solids as the committed ones
        rel = path.relative_to(tmp_path / "out" / "meshes")
        committed = trimesh.load(_resources.MESH_DIR / rel)
        assert meshes.geometry_difference(trimesh.load(path), committed) < meshes.GEOMETRY_TOLERANCE

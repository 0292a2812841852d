"""``bob export``: the arm model for other tools, read back by independent readers."""

import mujoco
import numpy as np
import pytest
import yourdfpy

from bob_opt.cli import main
from bob_opt.kinematics.forward import frames
from bob_opt.model.arm_model import default_model


@pytest.mark.parametrize("tool", ["standard", "pen"])
def test_urdf_read_by_yourdfpy_has_our_kinematics_and_masses(tmp_path, tool):
    assert main(["export", "urdf", "--tool", tool, "--out", str(tmp_path)]) == 0
    urdf = yourdfpy.URDF.load(str(tmp_path / "openmanipulator_x.urdf"), load_meshes=True,
                              build_collision_scene_graph=False, load_collision_meshes=False)
    model = default_model()
    for link in urdf.robot.links:  # every mesh it names was written beside it
        for visual in link.visuals:
            assert (tmp_path / visual.geometry.mesh.filename).is_file()
    mass = sum(link.inertial.mass for link in urdf.robot.links if link.inertial is not None)
    expected = sum(m.mass for m in model.masses)
    expected += 2 * model.gripper.finger_mass if tool == "standard" else 0.0
    assert mass == pytest.approx(expected, rel=1e-12)
    rng = np.random.default_rng(7)
    worst = 0.0
    for q in rng.uniform(model.lower, model.upper, size=(1000, 4)):
        urdf.update_cfg(dict(zip(["joint1", "joint2", "joint3", "joint4"], q)))
        ours = frames(q, model.tool(tool), model)
        for name in ours.names[1:]:
            child = name if name.endswith("_tip") else f"{name}_frame"
            worst = max(worst, float(np.abs(urdf.get_transform(child, "base") - ours[name]).max()))
    assert worst < 1e-9


def test_mjcf_export_loads_in_mujoco_with_the_task_scene(tmp_path):
    assert main(["export", "mjcf", "--task", "tasks/pick_and_place.toml", "--out", str(tmp_path)]) == 0
    mj = mujoco.MjModel.from_xml_path(str(tmp_path / "openmanipulator_x.xml"))
    data = mujoco.MjData(mj)
    model = default_model()
    for name in ("cube_A", "cube_B", "A", "B", "C", "table"):
        assert mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, name) >= 0, name
    q = np.array([0.4, -0.3, 0.5, 0.2])
    for k, joint in enumerate(["joint1", "joint2", "joint3", "joint4"]):
        data.qpos[mj.joint(joint).qposadr[0]] = q[k]
    mujoco.mj_forward(mj, data)
    tip = frames(q, model.tool("standard"), model)["standard_tip"][:3, 3]
    np.testing.assert_allclose(data.site("tip").xpos, tip, atol=1e-12)


def test_export_of_an_unknown_tool_is_one_line(capsys):
    assert main(["export", "urdf", "--tool", "spoon", "--out", "/tmp/never"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "spoon" in err[0]

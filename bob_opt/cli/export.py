"""``bob export``: the arm model as MJCF or URDF, for other tools."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub) -> None:
    """The subcommand's arguments, on ``sub`` (the ``bob`` parser's subparsers)."""
    export = sub.add_parser("export", help="write the arm model for other tools: MuJoCo (MJCF) "
                            "or URDF (RViz, MoveIt, pinocchio)")
    export.add_argument("format", choices=("mjcf", "urdf"), help="MuJoCo MJCF or URDF")
    export.add_argument("--tool", default="standard", help="the tool on the arm (default standard)")
    export.add_argument("--task", type=Path, default=None,
                        help="mjcf: with this task file's scene and tool (default: the bare table)")
    export.add_argument("--out", type=Path, default=Path("out/model"), help="output directory")


def main(args: argparse.Namespace) -> int:
    from bob_opt.model.arm_model import default_model

    model = default_model()
    out = args.out
    if args.format == "mjcf":
        from bob_opt.physics.mjcf import build_mjcf

        scene = None
        if args.task is not None:
            from bob_opt.tasks.task import load_task

            scene = load_task(args.task, model).scene.spec()
        elif args.tool != "standard":
            from bob_opt.scene.scene import Scene

            scene = Scene(model.tool(args.tool).name, model).spec()
        out.mkdir(parents=True, exist_ok=True)
        path = out / f"{model.name.lower().replace('-', '_')}.xml"
        path.write_text(build_mjcf(model, scene))
        print(f"wrote {path} (load it with mujoco.MjModel.from_xml_path)")
        return 0
    from bob_opt.physics.urdf import write_urdf

    path, meshes = write_urdf(model, out, args.tool)
    print(f"wrote {path} and {meshes} mesh files under {out / 'meshes'}")
    return 0


"""``bob meshes``: regenerate (or check) the STL files in meshes/."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub) -> None:
    """The subcommand's arguments, on ``sub`` (the ``bob`` parser's subparsers)."""
    meshes = sub.add_parser("meshes", help="regenerate the STL files in meshes/")
    meshes.add_argument("--out", type=Path, default=None, help="folder (default: meshes/)")
    meshes.add_argument("--check", action="store_true",
                        help="only report files that differ from a fresh generation")


def main(args: argparse.Namespace) -> int:
    from bob_opt.collision.meshes import MESH_DIR, stale_files, write_meshes
    from bob_opt.model.arm_model import default_model

    out, model = args.out or MESH_DIR, default_model()
    if args.check:
        stale = stale_files(out, model)
        for rel in stale:
            print(f"stale: {out / rel}")
        print(f"{len(stale)} stale mesh files in {out}")
        return 1 if stale else 0
    written = write_meshes(out, model)
    print(f"wrote {len(written)} mesh files into {out}")
    return 0


"""``bob plot``: draw the arm."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub) -> None:
    """The subcommand's arguments, on ``sub`` (the ``bob`` parser's subparsers)."""
    plot = sub.add_parser("plot", help="draw the arm")
    plot_sub = plot.add_subparsers(dest="what", required=True)
    arm = plot_sub.add_parser("arm", help="the arm and every frame, like the BOB report's Figure 2")
    arm.add_argument("--q", type=float, nargs=4, default=[0.0, 0.0, 0.0, 0.0],
                     metavar=("Q1", "Q2", "Q3", "Q4"), help="joint angles [rad]")
    arm.add_argument("--tool", default="standard", help="the tool on the arm (default standard)")
    arm.add_argument("--out", type=Path, default=Path("out/arm.png"), help="the picture (PNG)")


def main(args: argparse.Namespace) -> int:
    from bob_opt.model.arm_model import default_model
    from bob_opt.report.arm_plot import plot_arm

    out = plot_arm(args.q, args.out, tool=args.tool, model=default_model())
    print(f"wrote {out}")
    return 0


"""3-D drawings of the arm and its frames (the BOB report's Figure 2) and of traced squares."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from bob_opt.kinematics.forward import frames
from bob_opt.model.arm_model import ArmModel, Tool

_AXIS_COLOURS = ("red", "green", "blue")  # X, Y, Z


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def draw_arm(ax, q, tool: str | Tool = "standard", *, model: ArmModel, axis_length: float = 0.025,
             world_axis_length: float = 0.07) -> None:
    """Draw ``model``'s links as black lines and every frame's axes (X red, Y green, Z
    blue)."""
    fr = frames(q, tool, model)
    origins = fr.origins
    ax.plot(origins[:, 0], origins[:, 1], origins[:, 2], color="black", linewidth=2.5)
    for k, T in enumerate(fr.transforms):
        length = world_axis_length if k == 0 else axis_length
        for axis, colour in enumerate(_AXIS_COLOURS):
            end = T[:3, 3] + length * T[:3, axis]
            ax.plot(*zip(T[:3, 3], end), color=colour, linewidth=2.0 if k == 0 else 1.0)


def _square_axes(ax, points: np.ndarray) -> None:
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 0.05)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(max(centre[2] - half, 0.0), max(centre[2] - half, 0.0) + 2 * half)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")


def plot_arm(q, out: str | Path, tool: str | Tool = "standard", *, model: ArmModel) -> Path:
    """Save a PNG of ``model``'s arm at ``q`` [rad] with all its frames."""
    plt = _pyplot()
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    draw_arm(ax, q, tool, model=model)
    pts = frames(q, tool, model).origins
    _square_axes(ax, np.vstack([pts, [[0.3, 0.2, 0.35], [-0.1, -0.2, 0.0]]]))
    q = np.asarray(q, dtype=float)
    ax.set_title("q = (" + ", ".join(f"{v:.2f}" for v in q) + f") rad, tool {model.tool(tool).name}")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out


def plot_squares(targets: Sequence[np.ndarray], joints: Sequence[np.ndarray], out: str | Path,
                 tool: str | Tool = "standard", *, model: ArmModel) -> Path:
    """Save a PNG of the traced squares: FK of the IK solutions over the targets, with
    the arm drawn at the first point of each square."""
    from bob_opt.kinematics.forward import forward_kinematics

    plt = _pyplot()
    fig = plt.figure(figsize=(8, 7))
    ax = fig.add_subplot(projection="3d")
    colours = ("tab:orange", "tab:purple", "tab:cyan", "tab:olive")
    all_pts = [np.zeros((1, 3))]
    for i, (pts, q) in enumerate(zip(targets, joints)):
        tip = forward_kinematics(q, tool, model)[:, :3, 3]
        colour = colours[i % len(colours)]
        ax.plot(*pts.T, color=colour, linewidth=4, alpha=0.35)
        ax.plot(*tip.T, color=colour, linewidth=1.5, label=f"square {i + 1} (FK of IK)")
        draw_arm(ax, q[0], tool, model=model, axis_length=0.015)
        all_pts.append(pts)
    _square_axes(ax, np.vstack(all_pts))
    ax.legend(loc="upper left")
    ax.set_title("IK square tracing in the three planes")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out

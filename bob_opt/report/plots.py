"""PNG plots of a run: joint profiles with the vias, tracking error, the scene in 3-D."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bob_opt.kinematics.forward import forward_kinematics
from bob_opt.report.arm_plot import _pyplot


def run_plots(out: Path, timed, samples: dict, records) -> list[Path]:
    """joints.png, tracking.png (when executed), scene.png, and drawing.png or squares.png
    for the tasks that have them."""
    plt = _pyplot()
    plan = timed.plan
    written = []
    # joint position, velocity, acceleration, jerk with the via points
    fig, axes = plt.subplots(4, 1, figsize=(10, 10), sharex=True)
    labels = ("position [rad]", "velocity [rad/s]", "acceleration [rad/s²]", "jerk [rad/s³]")
    for ax, key, label in zip(axes, ("q", "v", "a", "j"), labels):
        for j in range(4):
            ax.plot(samples["t"], samples[key][:, j], lw=1, label=f"joint {j + 1}")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    for start, traj in zip(samples["starts"], timed.trajectories):
        axes[0].plot(traj.via_times + start, traj.vias, "k.", ms=2)
    axes[0].legend(ncol=4, fontsize=8)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"{Path(plan.source).name or 'steps'}: {timed.method} timing, vias as dots")
    fig.tight_layout()
    fig.savefig(out / "joints.png", dpi=100)
    plt.close(fig)
    written.append(out / "joints.png")
    if records:
        fig, ax = plt.subplots(figsize=(10, 4))
        origin = records[0].start
        for k, rec in enumerate(records):
            t0 = rec.start - origin
            for j in range(4):
                ax.plot(rec.t + t0, np.degrees(rec.e[:, j]), lw=0.8, color=f"C{j}",
                        label=f"joint {j + 1}" if k == 0 else None)
        ax.set_xlabel("t [s] (bus clock)")
        ax.set_ylabel("tracking error [deg]")
        ax.grid(alpha=0.3)
        ax.legend(ncol=4, fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "tracking.png", dpi=100)
        plt.close(fig)
        written.append(out / "tracking.png")
    # the scene and the tip path
    fig = plt.figure(figsize=(8, 7))
    ax = fig.add_subplot(projection="3d")
    world = plan.phases[0].world
    for obs in world.obstacles:
        if obs.name == "table":
            continue
        v = (obs.pose @ np.column_stack([obs.mesh.vertices, np.ones(len(obs.mesh.vertices))]).T).T
        ax.plot_trisurf(v[:, 0], v[:, 1], obs.mesh.faces, v[:, 2], alpha=0.35, color="tan",
                        linewidth=0)
    tip = forward_kinematics(samples["q"][::10], plan.tool, plan.model)[:, :3, 3]
    ax.plot(*tip.T, color="tab:blue", lw=1.2, label="planned tip path")
    if records:
        q = np.vstack([r.q for r in records if len(r.q)])
        tip_x = forward_kinematics(q[::5], plan.tool, plan.model)[:, :3, 3]
        ax.plot(*tip_x.T, color="tab:red", lw=0.8, label="executed tip path")
    from bob_opt.report.arm_plot import draw_arm

    draw_arm(ax, plan.phases[0].vias[0], plan.tool, model=plan.model, axis_length=0.015)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    # equal axes around everything drawn: the scene, the tip's path, the arm as it moves
    from bob_opt.kinematics.forward import frames

    points = [tip, frames(samples["q"][::50], plan.tool, plan.model).transforms[..., :3, 3].reshape(-1, 3)]
    for obs in world.obstacles:
        if obs.name != "table":
            points.append((obs.pose[:3, :3] @ np.asarray(obs.mesh.bounds).T).T + obs.pose[:3, 3])
    corners = np.vstack(points)
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    c, half = (lo + hi) / 2, max((hi - lo).max() / 2 * 1.05, 0.1)
    ax.set_xlim(c[0] - half, c[0] + half)
    ax.set_ylim(c[1] - half, c[1] + half)
    ax.set_zlim(c[2] - half, c[2] + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))
    ax.legend(loc="upper left")
    fig.tight_layout()
    fig.savefig(out / "scene.png", dpi=100)
    plt.close(fig)
    written.append(out / "scene.png")
    if any(ph.drawing for ph in plan.phases):
        written.append(_drawing_plot(plt, out, plan, records))
    if plan.kind == "square":
        from bob_opt.report.arm_plot import plot_squares

        traced = [ph for ph in plan.phases if ph.ideal is not None]
        written.append(plot_squares([ph.ideal for ph in traced], [ph.vias for ph in traced],
                                    out / "squares.png", tool=plan.tool, model=plan.model))
    return written


def _drawing_plot(plt, out: Path, plan, records) -> Path:
    """The executed pen-tip path while drawing, over the ideal strokes (top view)."""
    fig, ax = plt.subplots(figsize=(6, 6))
    for k, ph in enumerate(p for p in plan.phases if p.drawing):
        ax.plot(ph.ideal[:, 0], ph.ideal[:, 1], color="0.6", lw=4, alpha=0.6,
                label="ideal strokes" if k == 0 else None)
    first = True
    for ph, rec in zip(plan.phases, records):
        if ph.drawing and len(rec.q):
            tip = forward_kinematics(rec.q, plan.tool, plan.model)[:, :3, 3]
            ax.plot(tip[:, 0], tip[:, 1], color="tab:red", lw=1,
                    label="executed pen tip" if first else None)
            first = False
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title("drawing: executed pen tip over the ideal strokes")
    fig.tight_layout()
    fig.savefig(out / "drawing.png", dpi=100)
    plt.close(fig)
    return out / "drawing.png"

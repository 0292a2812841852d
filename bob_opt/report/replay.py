"""An interactive 3-D replay of a run (viser): ``replay.html`` and ``bob view``.

The scene holds the arm from ``meshes/`` posed by our FK, the scene's obstacles and
objects, and, after a run:

* the planned motion (the arm, opaque) and the executed one (a translucent ghost, posed
  by the measured joint angles);
* the tip's planned path (blue) and executed path (orange);
* the objects where the plan has them, and -- on the emulated arm -- translucent copies
  where the physics put them at the end of each phase (carried by the executed gripper
  while it holds them);
* the phase's name above the arm as the run goes.

:func:`write_replay` records it as timed frames with viser's scene serializer into one
self-contained HTML page (the viewer's code embedded; it loads from ``file://`` with no
network): play, pause and scrub at real speed. :mod:`bob_opt.report.viewer` shows the same
scene live on a local viser server, with a timeline, a phase list and tracking plots
(``bob view``).
"""

from __future__ import annotations

import contextlib
import io
import socket
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from bob_opt._geometry import quaternion_wxyz
from bob_opt.kinematics.forward import forward_kinematics

if TYPE_CHECKING:
    from bob_opt.collision.world import CollisionWorld

FPS = 25  # frames per second of motion
GHOST = 0.35  # opacity of the executed arm and of the objects where the physics put them
COLOURS = {"robot": (70, 75, 90), "tool": (40, 40, 45), "table": (205, 205, 200),
           "wire": (210, 130, 30), "whiteboard": (245, 245, 245), "cube": (200, 60, 50),
           "pen": (40, 70, 170), "obstacle": (180, 150, 110)}
PLANNED_PATH = (40, 110, 230)
EXECUTED_PATH = (240, 140, 20)


@dataclass
class Frame:
    """One frame: time from the start [s], phase index, planned and executed
    configuration (the joints, and the buzzer loop's angle when there is one); executed
    None where nothing was executed."""

    t: float
    phase: int
    planned: np.ndarray
    executed: np.ndarray | None


def frames_from_run(timed, records, fps: int = FPS) -> list[Frame]:
    """Frames at ``fps`` through every phase of ``timed`` (a TimedPlan), the executed
    configuration interpolated from ``records`` (one ExecutionRecord per executed phase)."""
    from bob_opt.timing.plan import via_schedule

    out, offset = [], 0.0
    for k, (ph, traj) in enumerate(zip(timed.plan.phases, timed.trajectories)):
        n = max(1, int(round(traj.duration * fps)))
        t = np.linspace(0.0, traj.duration, n + 1)[:-1] if k < len(timed.trajectories) - 1 else \
            np.linspace(0.0, traj.duration, n + 1)
        q = traj.sample(t).position
        loop = None
        if ph.loop is not None and ph.kind != "hold":
            schedule = via_schedule(traj, ph.loop)
            loop = np.array([schedule(x) for x in t])
        rec = records[k] if k < len(records) else None
        for i, ti in enumerate(t):
            planned = q[i] if loop is None else np.append(q[i], loop[i])
            executed = None
            if rec is not None and len(rec.t) and ti <= rec.t[-1] + 1e-9:
                qe = np.array([np.interp(ti, rec.t, rec.q[:, j]) for j in range(rec.q.shape[1])])
                executed = qe if loop is None else np.append(qe, loop[i])
            out.append(Frame(offset + float(ti), k, planned, executed))
        offset += traj.duration
    return out


def frames_from_outputs(timed, out_dir, fps: int = FPS) -> list[Frame]:
    """The same frames from a run's ``executed.csv`` (planned motion from ``timed``)."""
    path = Path(out_dir) / "executed.csv"
    records = []
    if path.is_file():
        data = np.atleast_2d(np.genfromtxt(path, delimiter=",", skip_header=1))
        if data.size:
            phases = data[:, 1].astype(int)
            for k in range(int(phases.max()) + 1):
                rows = data[phases == k]
                records.append(_Record(rows[:, 2], rows[:, 7:11]))
    return frames_from_run(timed, records, fps)


@dataclass
class _Record:
    t: np.ndarray
    q: np.ndarray


def _colour(name: str, kind: str = "") -> tuple[int, int, int]:
    if name in ("base", "link1", "link2", "link3", "link4"):
        return COLOURS["robot"]
    if "holder" in name:
        return COLOURS["obstacle"]
    for key in ("wire", "table", "whiteboard", "pen", "cube"):
        if key in name or key == kind:
            return COLOURS[key]
    if name in ("tool", "finger_left", "finger_right", "buzzer_loop"):
        return COLOURS["tool"]
    return COLOURS["obstacle"]


class _Scene:
    """The replay's scene nodes, and how a frame poses them."""

    def __init__(self, viser_scene, plan, observed, physics) -> None:
        self.s, self.plan = viser_scene, plan
        self.observed = dict(observed or [])
        self.final = (physics or {}).get("objects")
        s = viser_scene
        s.set_up_direction("+z")
        for obs in plan.scene.obstacles:
            self._mesh(f"/scene/{obs.name}", obs.mesh, _colour(obs.name), obs.pose)
        self.objects = {}
        self.ghost_objects = {}
        for name, obj in plan.scene.objects.items():
            self.objects[name] = self._mesh(f"/objects/{name}", obj.mesh, _colour(name, obj.kind), obj.pose)
            if observed is not None:
                self.ghost_objects[name] = self._mesh(f"/physics/{name}", obj.mesh, _colour(name, obj.kind),
                                                      obj.pose, GHOST)
        # per robot body set: (planned, executed) handles by body name
        self._worlds: dict[tuple[str, ...], tuple[dict[str, Any], dict[str, Any]]] = {}
        self.label = None
        self.phase = -1

    def _mesh(self, name, mesh, colour, pose, opacity=None):
        return self.s.add_mesh_simple(name, np.asarray(mesh.vertices, dtype=np.float32),
                                      np.asarray(mesh.faces, dtype=np.uint32), color=colour,
                                      opacity=opacity, flat_shading=True, cast_shadow=False,
                                      receive_shadow=False, wxyz=quaternion_wxyz(pose),
                                      position=np.asarray(pose)[:3, 3])

    def _arm(self, world: CollisionWorld):
        """The robot bodies of ``world`` (links, tool, fingers at its opening, the held
        object), planned and ghost; made on first use, hidden when another world is on."""
        names = world.robot_names
        held = world.attached.name if world.attached is not None else None
        key = tuple(n for n in names if n != held)  # the fingers' opening is in their poses
        if key not in self._worlds:
            meshes = world.robot_meshes()
            planned: dict[str, Any] = {}
            ghost: dict[str, Any] = {}
            for name, mesh in zip(names, meshes):
                if name == held:
                    continue
                planned[name] = self._mesh(f"/arm{len(self._worlds)}/planned/{name}", mesh,
                                           _colour(name), np.eye(4))
                ghost[name] = self._mesh(f"/arm{len(self._worlds)}/executed/{name}", mesh,
                                         _colour(name), np.eye(4), GHOST)
            self._worlds[key] = (planned, ghost)
        planned, ghost = self._worlds[key]
        return names, held, planned, ghost, key

    def show(self, frame: Frame) -> None:
        plan = self.plan
        phase = plan.phases[frame.phase]
        if frame.phase != self.phase:
            self._enter(frame.phase)
        names, held, planned, ghost, _ = self._arm(phase.world)
        T = phase.world.body_transforms(frame.planned)
        for name, Tk in zip(names, T):
            if name == held:
                self._pose(self.objects[name], Tk)
            else:
                self._pose(planned[name], Tk)
        if frame.executed is not None:
            Te = phase.world.body_transforms(frame.executed)
            for name, Tk in zip(names, Te):
                if name == held:
                    if name in self.ghost_objects:
                        self._pose(self.ghost_objects[name], Tk)
                else:
                    ghost[name].visible = True
                    self._pose(ghost[name], Tk)
        else:
            for handle in ghost.values():
                handle.visible = False

    def _enter(self, k: int) -> None:
        """A new phase: its world's arm on, the others off; the label; the physics'
        objects where the previous phase left them."""
        plan = self.plan
        phase = plan.phases[k]
        current = self._arm(phase.world)[-1]
        for key, (planned, ghost) in self._worlds.items():
            if key != current:
                for handle in list(planned.values()) + list(ghost.values()):
                    handle.visible = False
        for handle in self._worlds[current][0].values():
            handle.visible = True
        poses = self.observed.get(k - 1) if k > 0 else None
        if poses:
            for name, pose in poses.items():
                if name in self.ghost_objects:
                    self._pose(self.ghost_objects[name], np.asarray(pose))
        self.label = self.s.add_label("/phase", f"[{k + 1}/{len(plan.phases)}] {phase.name}",
                                      position=(0.1, 0.0, 0.3))
        self.phase = k

    def finish(self) -> None:
        """The objects where the physics left them when all had settled."""
        if self.final:
            for name, pose in self.final.items():
                if name in self.ghost_objects:
                    self._pose(self.ghost_objects[name], np.asarray(pose))

    @staticmethod
    def _pose(handle, T) -> None:
        handle.wxyz = quaternion_wxyz(T)
        handle.position = np.asarray(T)[:3, 3]

    def paths(self, frames: list[Frame]) -> None:
        plan = self.plan
        for key, colour, pick in (("planned", PLANNED_PATH, lambda f: f.planned),
                                  ("executed", EXECUTED_PATH, lambda f: f.executed)):
            pts = [forward_kinematics(pick(f)[:4], plan.tool, plan.model)[:3, 3] for f in frames
                   if pick(f) is not None]
            if len(pts) > 1:
                p32 = np.asarray(pts, dtype=np.float32)
                self.s.add_line_segments(f"/paths/{key}", np.stack([p32[:-1], p32[1:]], axis=1),
                                         colors=colour, thickness=0.0012)


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def viewer_server(port: int | None = None, quiet: bool = True):
    """A viser server on 127.0.0.1 (``port``, else a free one), its camera on the arm's
    workspace; ``quiet``: without viser's banner. The replay, ``bob view`` and ``bob
    studio`` serve from it."""
    import viser

    with contextlib.redirect_stdout(io.StringIO()) if quiet else contextlib.nullcontext():
        server = viser.ViserServer(host="127.0.0.1", port=port or _free_port(), verbose=False)
    server.initial_camera.position = (0.36, -0.3, 0.26)
    server.initial_camera.look_at = (0.13, 0.0, 0.07)
    return server


def replay_html(plan, frames: list[Frame], observed=None, physics=None) -> str:
    """The replay as one self-contained HTML page."""
    server = viewer_server()
    try:
        scene = _Scene(server.scene, plan, observed, physics)
        scene.paths(frames)
        if frames:
            scene.show(frames[0])
        serializer = server.get_scene_serializer()
        for prev, frame in zip(frames, frames[1:]):
            serializer.insert_sleep(frame.t - prev.t)
            scene.show(frame)
        scene.finish()
        serializer.insert_sleep(1.0 / FPS)
        return _titled(serializer.as_html(), replay_title(plan))
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()


def replay_title(plan) -> str:
    """The page's title: the task's name (its file's stem, or the plan's kind)."""
    name = Path(plan.source).stem if plan.source else plan.kind
    return f"{name}: bob_opt replay"


def _titled(page: str, title: str) -> str:
    """``page`` with its ``<title>`` (viser's own, "Viser") made ``title``."""
    import html
    import re

    return re.sub(r"<title>[^<]*</title>", lambda m: f"<title>{html.escape(title)}</title>", page,
                  count=1)


def write_replay(run, path) -> Path:
    """``replay.html`` of ``run`` (a :class:`~bob_opt.control.run.Run`)."""
    timed = run.verified.timed
    frames = frames_from_run(timed, run.records or [])
    path = Path(path)
    path.write_text(replay_html(timed.plan, frames, run.observed, run.physics))
    return path

"""``bob studio``: plan as you drag. A task's scene in the browser (viser), a gizmo on the
tool tip's target and a pitch slider; each release of the gizmo, and each pause of
:data:`SETTLE` while it is held still, plans the move from where the last kept move
ended, times it (TOPP-RA) and verifies the timed motion as the verify stage does
(limits, the torque the servos have at each 1 ms sample's speed, the swept collision
check), then shows the tip's path, the arm at the goal, the clearance
and what each stage took.
"Keep" adds the move to the list, "Undo" takes the last one back, "Save" writes the list
as a ``kind = "moves"`` task file that ``bob run`` accepts (in the task's scene), and
"Run on the emulated arm" runs the list through the whole pipeline (plan, time, verify,
execute in simulated time) in the background and says how it ended. The
reachable region at the chosen pitch (:func:`bob_opt.ik.reach.reachable`) is drawn as a
translucent shell.

The state and the work live in :class:`Studio` (``target``, ``replan``, ``keep``,
``undo``, ``save``, ``run_moves``); the GUI's callbacks only call those, so the same behaviour is tested
without a browser, and ``bob bench studio`` (:mod:`bob_opt.bench.studio_bench`) measures
the replanning latency.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from bob_opt._geometry import quaternion_wxyz
from bob_opt.errors import BobError, UnreachableError
from bob_opt.ik.reach import reachable
from bob_opt.kinematics.forward import forward_kinematics
from bob_opt.physics.dynamics import for_tool
from bob_opt.planning.planner import Planner
from bob_opt.tasks.moves import task_text
from bob_opt.timing import JointLimits, time_path
from bob_opt.verify.checks import Verification, verify_trajectory

if TYPE_CHECKING:
    from bob_opt.control.stop import StopRequest
    from bob_opt.timing.trajectory import Trajectory

GHOST = 0.45
SHELL = 0.12  # opacity of the reachable shell
GIZMO = 0.06  # the target gizmo's arrows [m]
#: [s] A gizmo held still this long plans where it is, as a release does (a release
#: whose message never reaches the server then still plans, too).
SETTLE = 0.4


@dataclass(frozen=True)
class Preview:
    """One replanned move: its vias [rad], the timed trajectory, its verification (what
    :func:`~bob_opt.verify.checks.verify_trajectory` found: limits, torque, swept
    collision) and the wall time [s] of each stage (plan, time, check, total)."""

    target: tuple[float, float, float]
    pitch: float
    q: np.ndarray
    trajectory: Trajectory
    check: Verification
    stage_s: dict[str, float]


@dataclass(frozen=True)
class Shown:
    """What the studio's 3-D view shows: the kept moves' tip paths drawn, whether the
    preview's is, the arm's body positions [m] (n, 3) (at the preview's goal) and the
    reachable shells computed (one per pitch)."""

    kept_paths: int
    preview_path: bool
    arm: np.ndarray
    shells: int


class Studio:
    """Interactive planning in ``task``'s scene on ``server`` (a ``viser.ViserServer``).

    Args:
        server: The viser server (None: no GUI, for benches and tests).
        task: A :class:`~bob_opt.tasks.task.Task` (its scene, its start).
        pitch: The initial tool pitch [rad].
        settle: [s] How long the gizmo must be held still to plan where it is (None:
            only on release).

    Attributes:
        gizmo_phases: The phases of the last 200 gizmo events ("start", "update", "end").
        gizmo_events: How many gizmo events have come.
        planned_by: What planned the preview: "release", "pause" or "" (the API).
    """

    def __init__(self, server, task, pitch: float = math.radians(70.0),
                 settle: float | None = SETTLE) -> None:
        scene = task.scene
        self.task, self.scene, self.model = task, scene, scene.model
        self.world = scene.world()
        self.planner = Planner(self.world)
        self.limits = JointLimits.from_model(self.model)
        self.start = np.asarray(self.model.rest_pose if task.start is None else task.start, float)
        self.moves: list[Preview] = []
        self.preview: Preview | None = None
        self.error = ""
        self.pitch = float(pitch)
        self.goal = _point3(self.tip(self.start))
        self.server = server
        self._regions: dict = {}
        self._lock = threading.RLock()
        self._stop: StopRequest | None = None
        self._running: threading.Thread | None = None
        self.run_text = ""
        self.settle = settle
        self.gizmo_phases: deque[str] = deque(maxlen=200)
        self.gizmo_events = 0
        self.planned_by = ""
        self._timer: threading.Timer | None = None
        if server is not None:
            self._gui(server)

    # ------------------------------------------------------------------ state

    @property
    def q_end(self) -> np.ndarray:
        """Where the next move starts: the last kept move's end, else the start."""
        return self.moves[-1].q[-1] if self.moves else self.start

    def tip(self, q) -> np.ndarray:
        return forward_kinematics(q, self.scene.tool, self.model)[:3, 3]

    def target(self, position, pitch: float | None = None) -> Preview | None:
        """Set the tip target (x, y, z) [m] (and pitch [rad]) and replan. (The GUI's
        callbacks run in a thread pool: one replan at a time.)"""
        with self._lock:
            self.goal = _point3(position)
            if pitch is not None:
                self.pitch = float(pitch)
            return self.replan()

    def replan(self) -> Preview | None:
        """Plan, time and check the move from :attr:`q_end` to the target. Returns the
        preview, or None with :attr:`error` saying why there is none."""
        t0 = time.perf_counter()
        try:
            res = self.planner.plan(self.q_end, np.array(self.goal), self.pitch)
            t1 = time.perf_counter()
            traj = time_path(res.q, "toppra", self.limits)
            t2 = time.perf_counter()
            check = verify_trajectory(traj, self.model, self.limits, self.world,
                                      dynamics=for_tool(self.model, self.scene.tool))
            t3 = time.perf_counter()
        except BobError as exc:
            self.preview, self.error = None, str(exc)
            if isinstance(exc, UnreachableError):
                near = self.region().nearest(self.goal)
                self.error += (f"; the nearest it reaches at {math.degrees(self.pitch):.0f} deg: "
                               f"({near[0]:.3f}, {near[1]:.3f}, {near[2]:.3f}) m")
            self._show()
            return None
        stages = {"plan": t1 - t0, "time": t2 - t1, "check": t3 - t2, "total": t3 - t0}
        self.preview = Preview(self.goal, self.pitch, res.q, traj, check, stages)
        self.error = "" if check.ok else "not runnable: " + "; ".join(check.problems)
        self._show()
        return self.preview

    def keep(self) -> None:
        """Add the previewed move to the list (it must have passed its checks)."""
        if self.preview is None or not self.preview.check.ok:
            raise ValueError("no clear move to keep: move the target first")
        self.moves.append(self.preview)
        self.preview = None
        self._show()

    def undo(self) -> None:
        """Take the last kept move back."""
        if self.moves:
            self.moves.pop()
        self.preview = None
        self._show()

    def save(self, path) -> Path:
        """Write the kept moves as a ``kind = "moves"`` task file at ``path``, in this
        task's scene (its file referred to relative to ``path``)."""
        if not self.moves:
            raise ValueError("no moves kept to save")
        path = Path(path)
        source = Path(self.task.source).resolve()
        scene = os.path.relpath(source, path.resolve().parent)
        text = task_text([(m.target, m.pitch) for m in self.moves], scene=scene,
                         start_deg=np.degrees(self.start) if self.task.start is not None else None)
        path.write_text(text)
        return path

    def run_moves(self, stop=None, **options):
        """Run the kept moves on the emulated arm (simulated time) through the whole
        pipeline -- planned from the start, timed, verified -- as ``bob run`` runs the
        saved file; returns the :class:`~bob_opt.api.Run`. ``options`` are the run's
        settings (:class:`~bob_opt.control.run.RunConfig`); ``stop`` (a
        :class:`~bob_opt.control.stop.StopRequest`, a new one by default) is what
        :meth:`stop_run` sets."""
        from bob_opt.api import plan
        from bob_opt.control.stop import StopRequest
        from bob_opt.planning.steps import Move

        if not self.moves:
            raise ValueError("no moves kept to run")
        steps = [Move(m.target, m.pitch, f"move {k + 1}") for k, m in enumerate(self.moves)]
        verified = plan(self.scene, steps, self.start, source=self.task.source,
                        kind="moves").time("toppra").verify()
        # (run from a thread of the GUI: no signal handlers of its own, a stop request)
        self._stop = stop if stop is not None else StopRequest()
        return verified.execute(progress=False, stop=self._stop, **options)

    def stop_run(self) -> None:
        """Ask a run in progress to stop (the arm is commanded to rest)."""
        if self._stop is not None:
            self._stop.request()

    def run_in_background(self) -> None:
        """What the "Run on the emulated arm" button does: :meth:`run_moves` in a thread
        (one at a time), its outcome in :attr:`run_text`; :meth:`wait_for_run` waits."""
        if self._running is not None and self._running.is_alive():
            self.error = "a run is in progress"
            self._show()
            return

        from bob_opt.control.stop import StopRequest

        self._stop = stop = StopRequest()

        def work() -> None:
            try:
                run = self.run_moves(stop)
                self.run_text = (f"run: **{run.status}**, {run.motion_time:.1f} s of motion "
                                 f"(simulated) in {run.wall_time:.1f} s")
            except (ValueError, BobError) as exc:
                self.run_text = f"run: not started ({exc})"
            self._show()

        self.run_text = "run: on the emulated arm..."
        self._show()
        self._running = threading.Thread(target=work, daemon=True)
        self._running.start()

    def wait_for_run(self, timeout: float | None = None) -> bool:
        """Wait for a background run to end (at most ``timeout`` s); whether none is left
        running."""
        if self._running is not None:
            self._running.join(timeout)
        return self._running is None or not self._running.is_alive()

    def shown(self) -> Shown:
        """What the 3-D view shows now (without a GUI: no paths, no arm)."""
        if self.server is None:
            return Shown(0, False, np.zeros((0, 3)), len(self._regions))
        return Shown(kept_paths=len(self._paths), preview_path=self._preview_path is not None,
                     arm=np.array([h.position for h in self._arm_handles]),
                     shells=len(self._regions))

    # ------------------------------------------------------------------ GUI

    def _gui(self, server) -> None:
        s = server.scene
        s.set_up_direction("+z")
        for obs in self.scene.obstacles:
            self._mesh(f"/scene/{obs.name}", obs.mesh, (190, 180, 160), obs.pose, None)
        for name, obj in self.scene.objects.items():
            self._mesh(f"/objects/{name}", obj.mesh, (200, 60, 50), obj.pose, None)
        self._arm_handles = [self._mesh(f"/arm/{name}", mesh, (70, 75, 90), np.eye(4), GHOST)
                             for name, mesh in zip(self.world.robot_names, self.world.robot_meshes())]
        self._paths: list = []
        self._preview_path = None
        self.gizmo = s.add_transform_controls("/target", scale=GIZMO, disable_rotations=True,
                                              position=self.goal)
        self.gizmo.on_update(self.on_gizmo)
        gui = server.gui
        with gui.add_folder("Target"):
            self.pitch_slider = gui.add_slider("pitch [deg]", min=-90.0, max=90.0, step=1.0,
                                               initial_value=round(math.degrees(self.pitch)))
            self.status = gui.add_markdown("drag the gizmo to plan a move")
        self.pitch_slider.on_update(lambda _: self.pitch_changed())
        with gui.add_folder("Moves"):
            keep, undo = gui.add_button("Keep"), gui.add_button("Undo")
            self.file = gui.add_text("file", initial_value="studio.toml")
            save = gui.add_button("Save")
            run = gui.add_button("Run on the emulated arm")
            self.moves_text = gui.add_markdown("")
        keep.on_click(lambda _: self._try(self.keep))
        run.on_click(lambda _: self.run_in_background())
        undo.on_click(lambda _: self.undo())
        save.on_click(lambda _: self._try(lambda: self.save(self.file.value)))
        self._shell()
        self._show()

    def on_gizmo(self, event) -> None:
        """The gizmo's callback: a release (``event.phase == "end"``) replans to where it
        is; while it is dragged, a pause of :attr:`settle` does the same."""
        phase = getattr(event, "phase", "end")
        self.gizmo_phases.append(phase)
        self.gizmo_events += 1
        position = np.array(self.gizmo.position, dtype=float)
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        if phase == "end":
            self._plan_gizmo(position, "release")
        elif phase == "update" and self.settle is not None:
            self._timer = threading.Timer(self.settle, self._plan_gizmo, (position, "pause"))
            self._timer.daemon = True
            self._timer.start()

    def _plan_gizmo(self, position: np.ndarray, how: str) -> None:
        """Replan to the gizmo's ``position`` unless the preview is already there (a
        release after a pause); an unexpected error is shown, not lost in a thread."""
        with self._lock:
            if how == "pause" and not np.array_equal(position, self.gizmo.position):
                return  # moved on since
            if self.preview is not None and np.array_equal(position, self.preview.target):
                return
            try:
                self.target(position)
            except Exception as exc:  # noqa: BLE001 - a GUI thread: say it, keep serving
                self.preview, self.error = None, f"{type(exc).__name__}: {exc}"
                self._show()
            else:
                self.planned_by = how

    def close(self) -> None:
        """Cancel a pending pause's replan (before the server stops)."""
        if self._timer is not None:
            self._timer.cancel()

    def _try(self, action) -> None:
        try:
            result = action()
        except (ValueError, OSError, BobError) as exc:
            self.error = str(exc)
        else:
            self.error = f"saved {result}" if isinstance(result, Path) else ""
        self._show()

    def pitch_changed(self) -> None:
        """What the pitch slider does: its value [deg] becomes the pitch, its reachable
        shell is drawn and the target replanned."""
        with self._lock:
            self.pitch = math.radians(float(self.pitch_slider.value))
            self._shell()
            self.replan()

    def _mesh(self, name, mesh, colour, pose, opacity):
        return self.server.scene.add_mesh_simple(
            name, np.asarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.uint32),
            color=colour, opacity=opacity, flat_shading=True, wxyz=quaternion_wxyz(pose),
            position=np.asarray(pose)[:3, 3])

    def _shell(self) -> None:
        """The reachable region's outer surface at the pitch, revolved over joint 1's range."""
        region = self.region()
        rows = [(z, iv[-1][1]) for z, iv in zip(region.heights, region.intervals) if iv]
        lo, hi = region.azimuth
        th = np.linspace(lo, hi, 48)
        z, r = np.array(rows).T
        verts = np.stack([np.outer(r, np.cos(th)), np.outer(r, np.sin(th)),
                          np.repeat(z[:, None], len(th), axis=1)], axis=-1).reshape(-1, 3)
        n = len(th)
        faces = [(i * n + j, i * n + j + 1, (i + 1) * n + j) for i in range(len(r) - 1)
                 for j in range(n - 1)]
        faces += [((i + 1) * n + j, i * n + j + 1, (i + 1) * n + j + 1) for i in range(len(r) - 1)
                  for j in range(n - 1)]
        self.server.scene.add_mesh_simple("/reach", verts.astype(np.float32),
                                          np.array(faces, dtype=np.uint32), color=(60, 160, 90),
                                          opacity=SHELL, side="double")

    def _path(self, name: str, move: Preview, colour):
        """The tip's path of ``move`` as a line (80 points, one batched FK)."""
        t = np.linspace(0.0, move.trajectory.duration, 80)
        tips = forward_kinematics(move.trajectory.position(t), self.scene.tool,
                                  self.model)[:, :3, 3].astype(np.float32)
        return self.server.scene.add_line_segments(name, np.stack([tips[:-1], tips[1:]], 1),
                                                   colors=colour, thickness=0.0015)

    def region(self, pitch: float | None = None):
        """The reachable region at ``pitch`` [rad] (default: the current), kept per pitch."""
        pitch = self.pitch if pitch is None else float(pitch)
        if pitch not in self._regions:
            self._regions[pitch] = reachable(self.scene, pitch)
        return self._regions[pitch]

    def _show(self) -> None:
        if self.server is None:
            return
        p = self.preview
        q = p.q[-1] if p is not None else self.q_end
        for handle, T in zip(self._arm_handles, self.world.body_transforms(q)):
            handle.wxyz, handle.position = quaternion_wxyz(T), T[:3, 3]
        # the kept moves' paths (blue) stay drawn; the preview's (orange) is redrawn
        while len(self._paths) > len(self.moves):
            self._paths.pop().remove()
        for k in range(len(self._paths), len(self.moves)):
            self._paths.append(self._path(f"/paths/{k}", self.moves[k], (40, 110, 230)))
        if self._preview_path is not None:
            self._preview_path.remove()
            self._preview_path = None
        if p is not None:
            self._preview_path = self._path("/paths/preview", p, (240, 140, 20))
        lines = []
        if p is not None:
            st = p.stage_s
            clear = p.check.swept.min_clearance if p.check.swept is not None else math.nan
            lines.append(f"**{p.trajectory.duration:.2f} s**, clearance "
                         f"{clear * 1e3:.1f} mm · plan {st['plan'] * 1e3:.0f} + time "
                         f"{st['time'] * 1e3:.0f} + check {st['check'] * 1e3:.0f} = "
                         f"**{st['total'] * 1e3:.0f} ms**")
        if self.error:
            lines.append(f"⚠ {self.error}")
        self.status.content = "\n\n".join(lines) or "drag the gizmo to plan a move"
        if self.run_text:
            lines.append(self.run_text)
            self.status.content = "\n\n".join(lines)
        self.moves_text.content = "\n".join(
            f"{k + 1}. to ({m.target[0]:.3f}, {m.target[1]:.3f}, {m.target[2]:.3f}) m at "
            f"{math.degrees(m.pitch):.0f} deg" for k, m in enumerate(self.moves)) or "no moves kept"


def _point3(p) -> tuple[float, float, float]:
    x, y, z = (float(v) for v in np.asarray(p, dtype=float).reshape(3))
    return x, y, z


def serve_studio(task, port: int = 8080, ready=None, stop=None) -> None:
    """Serve the studio at http://127.0.0.1:``port`` until Ctrl-C or ``stop`` is set."""
    from bob_opt.report.replay import viewer_server

    server = viewer_server(port)
    studio: Studio | None = None
    try:
        studio = Studio(server, task)
        if ready is not None:
            ready(studio)
        while stop is None or not stop.is_set():
            time.sleep(0.1)
    finally:
        if studio is not None:
            studio.close()
        if studio is not None and not studio.wait_for_run(0.0):
            studio.stop_run()  # the arm to rest before the server goes
            studio.wait_for_run(30.0)
        server.stop()

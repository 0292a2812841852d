"""``bob view``'s live viewer: the replay's 3-D scene with a timeline, a phase list, joint
tracking plots and the judged outcome, on a local viser server.

* **Timeline**: play / pause, a time slider to scrub, and the speed (0.25x to 4x).
* **Phases**: one button per phase; a click jumps to the phase's start.
* **Tracking**: per joint, the planned and the executed angle [deg] over the run (viser's
  uPlot plots), when the run executed.
* **Outcome**: the run's status and each judged figure against its tolerance, from
  ``report.json``.

The state lives in :class:`Viewer` (``seek``, ``jump``, ``play``, ``pause``, ``tick``);
the GUI's callbacks only call those, so the same behaviour is tested without a browser.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from bob_opt.report.replay import FPS, Frame, _Scene

SPEEDS = ("0.25x", "0.5x", "1x", "2x", "4x")
#: [m] How far above its object an outcome label floats.
LABEL_RISE = 0.04


class Viewer:
    """The viewer's state and GUI on ``server`` (a ``viser.ViserServer``).

    Args:
        server: The viser server.
        plan: The :class:`~bob_opt.planning.plan.Plan` shown.
        frames: The replay's frames (:func:`~bob_opt.report.replay.frames_from_outputs`).
        report: The run's ``report.json`` contents, or None (a plan never executed).
        observed, physics: As for the replay: where the physics put the objects.
    """

    def __init__(self, server, plan, frames: list[Frame], report: dict | None = None,
                 observed=None, physics=None) -> None:
        if not frames:
            raise ValueError("no frames to show")
        self.plan, self.frames = plan, frames
        self.times = np.array([f.t for f in frames])
        self.duration = float(self.times[-1])
        self.starts = [float(self.times[[f.phase for f in frames].index(k)])
                       if any(f.phase == k for f in frames) else math.nan
                       for k in range(len(plan.phases))]
        self.scene = _Scene(server.scene, plan, observed, physics)
        self.scene.paths(frames)
        self.t, self.playing, self.speed = 0.0, True, 1.0
        self.index = -1
        self._setting = False  # a slider move made here, not by the user
        gui = server.gui
        with gui.add_folder("Timeline"):
            self.play_button = gui.add_button("Pause")
            self.slider = gui.add_slider("time [s]", min=0.0, max=round(self.duration, 3),
                                         step=1.0 / FPS, initial_value=0.0)
            self.speed_control = gui.add_dropdown("speed", SPEEDS, initial_value="1x")
            self.phase_text = gui.add_markdown("")
        self.play_button.on_click(lambda _: self.pause() if self.playing else self.play())
        self.slider.on_update(lambda _: None if self._setting else self.seek(self.slider.value))
        self.speed_control.on_update(
            lambda _: setattr(self, "speed", float(self.speed_control.value.rstrip("x"))))
        self.phase_buttons = []
        with gui.add_folder("Phases"):
            for k, phase in enumerate(plan.phases):
                button = gui.add_button(f"{k + 1}. {phase.name}")
                button.on_click(lambda _, k=k: self.jump(k))
                self.phase_buttons.append(button)
        if report is not None:
            with gui.add_folder("Outcome"):
                self.outcome = gui.add_markdown(outcome_markdown(report))
        self.outcome_labels = self._outcome_labels(server.scene, report, physics)
        self.plots = self._tracking_plots(gui)
        self.show()

    # ------------------------------------------------------------------ state

    def seek(self, t: float) -> None:
        """Show the frame at time ``t`` [s] (clipped to the run)."""
        self.t = min(max(float(t), 0.0), self.duration)
        self.show()

    def jump(self, phase: int) -> None:
        """Show the start of phase ``phase`` (0-based)."""
        if not 0 <= phase < len(self.starts) or math.isnan(self.starts[phase]):
            raise ValueError(f"no phase {phase + 1}: the run has {len(self.starts)}")
        self.seek(self.starts[phase])

    def play(self) -> None:
        self.playing = True
        self.play_button.label = "Pause"

    def pause(self) -> None:
        self.playing = False
        self.play_button.label = "Play"

    def tick(self, dt: float) -> None:
        """``dt`` [s] of wall time passed: move on by ``dt`` times the speed while playing,
        from the start again after the end."""
        if not self.playing:
            return
        t = self.t + dt * self.speed
        self.seek(0.0 if t > self.duration + 1.0 / FPS else min(t, self.duration))

    def show(self) -> None:
        """Pose the scene for the current time, and move the slider and phase text there."""
        k = int(np.clip(np.searchsorted(self.times, self.t + 1e-9, side="right") - 1, 0,
                        len(self.frames) - 1))
        if k != self.index:
            self.index = k
            frame = self.frames[k]
            self.scene.show(frame)
            phase = self.plan.phases[frame.phase]
            self.phase_text.content = (f"**{frame.phase + 1}/{len(self.plan.phases)}** "
                                       f"{phase.name} · t = {frame.t:.2f} s")
        if abs(self.slider.value - self.t) > 0.5 / FPS:
            self._setting = True
            try:
                self.slider.value = round(self.t, 3)
            finally:
                self._setting = False

    @property
    def frame(self) -> Frame:
        return self.frames[self.index]

    def _outcome_labels(self, scene, report: dict | None, physics) -> dict[str, Any]:
        """A label over each judged object, where the physics left it (``physics``, else
        the report's ``final_position_m``, else where it started): its name, outcome and
        position error."""
        judged = ((report or {}).get("task_figures") or {}).get("objects") or []
        final = (physics or {}).get("objects") or {}
        labels = {}
        for item in judged:
            name = item.get("name")
            if name not in self.plan.scene.objects:
                continue
            pose = np.array(final.get(name, self.plan.scene.objects[name].pose), dtype=float)
            if name not in final and item.get("final_position_m") is not None:
                pose[:3, 3] = item["final_position_m"]
            error = item.get("position_error_mm")
            text = f"{name}: {item.get('outcome', '?')}" + (
                f" ({error:.1f} mm)" if isinstance(error, (int, float)) else "")
            labels[name] = scene.add_label(f"/outcomes/{name}", text,
                                           position=pose[:3, 3] + np.array([0.0, 0.0, LABEL_RISE]),
                                           anchor="bottom-center")
        return labels

    def _tracking_plots(self, gui) -> list[Any]:
        """Planned and executed angle per joint [deg] against time, where executed."""
        from viser import uplot

        executed = [f for f in self.frames if f.executed is not None]
        if not executed:
            return []
        t = np.array([f.t for f in executed])
        plots = []
        with gui.add_folder("Tracking"):
            for j, joint in enumerate(self.plan.model.joints):
                planned = np.degrees([f.planned[j] for f in executed])
                measured = np.degrees([f.executed[j] for f in executed])  # type: ignore[index]
                plots.append(gui.add_uplot(
                    (t, planned, measured),
                    (uplot.Series(label="t [s]"),
                     uplot.Series(label="planned", stroke="#2870e6", width=1.5),
                     uplot.Series(label="executed", stroke="#f08c14", width=1.5)),
                    title=f"{joint.name} [deg]", aspect=2.0))
        return plots


def outcome_markdown(report: dict) -> str:
    """The run's status and each judged figure against its tolerance, as markdown."""
    lines = [f"**status: {report.get('status', '?')}**"]
    failed = set(report.get("out_of_tolerance") or [])
    figures = report.get("task_figures") or {}
    for tol in report.get("tolerances") or []:
        name = tol.get("figure")
        value = figures.get(name)
        if value is None:
            continue
        mark = "✗" if name in failed else "✓"
        op = "≤" if tol.get("bound") == "max" else "≥"
        lines.append(f"- {mark} {name}: {value:.3g} ({op} {tol.get('limit')})")
    for key, value in figures.items():
        if isinstance(value, list) and value and isinstance(value[0], dict):
            for item in value:
                who = item.get("name") or item.get("object") or item.get("phase") or key
                nums = ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}"
                                 for k, v in item.items()
                                 if k not in ("name", "object", "phase", "index"))
                lines.append(f"- {who}: {nums}")
    if report.get("stop"):
        lines.append(f"- stop: {report['stop']}")
    return "\n".join(lines)


def serve_viewer(plan, frames: list[Frame], port: int = 8080, report: dict | None = None,
                 observed=None, physics=None, ready=None, stop=None) -> None:
    """Serve the viewer at http://127.0.0.1:``port`` until Ctrl-C (KeyboardInterrupt) or
    until ``stop`` (a ``threading.Event``) is set; ``ready`` is called with the
    :class:`Viewer` once it is up. The server is stopped on the way out."""
    from bob_opt.report.replay import viewer_server

    server = viewer_server(port)
    try:
        viewer = Viewer(server, plan, frames, report, observed, physics)
        if ready is not None:
            ready(viewer)
        last = time.perf_counter()
        while stop is None or not stop.is_set():
            time.sleep(1.0 / FPS)
            now = time.perf_counter()
            viewer.tick(now - last)
            last = now
    finally:
        server.stop()

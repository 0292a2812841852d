"""The README's chain: each stage's value with a method that makes the next one.

    plan = bob_opt.plan(scene, steps)     # Plan
    timed = plan.time("toppra")           # TimedPlan
    verified = timed.verify()             # VerifiedPlan
    run = verified.execute()              # Run
    figures = run.report("out")           # the report's figures (a dict)

Each stage's value is made in its own subpackage, by a function of the stage before
(:func:`bob_opt.planning.plan.plan`, :func:`bob_opt.timing.plan.time_plan`,
:func:`bob_opt.verify.plan.verify_plan`, :func:`bob_opt.control.run.execute_plan`,
:func:`bob_opt.report.writer.report`), and none of them imports a later stage. The chain
lives here, the one module above the stages: each class below is its stage's value
(a subclass with no fields of its own) with the method that calls the next stage's
function. The stages' functions take and return the plain values, so the benches and the
CLI may use either.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar

from bob_opt.control import run as _control
from bob_opt.control.run import Progress, RunConfig, execute_plan
from bob_opt.planning import plan as _planning
from bob_opt.planning.planner import PlannerConfig
from bob_opt.report.writer import report as _report
from bob_opt.scene.scene import Scene
from bob_opt.timing import plan as _timing
from bob_opt.timing.plan import time_plan
from bob_opt.verify import plan as _verify
from bob_opt.verify.plan import verify_plan

__all__ = ["Plan", "Run", "TimedPlan", "VerifiedPlan", "plan"]

_Stage = TypeVar("_Stage")


def _chained(cls: type[_Stage], value: object) -> _Stage:
    """``value`` (a stage's plain value) as ``cls``, the same value with its chaining
    method: the same fields, shared, not copied."""
    if isinstance(value, cls):
        return value
    chained = object.__new__(cls)
    chained.__dict__.update(vars(value))  # (frozen dataclasses: no __setattr__ involved)
    return chained


class Plan(_planning.Plan):
    """A :class:`bob_opt.planning.plan.Plan` that times itself."""

    def time(self, method: str = "toppra", *, torque_margin: float | None = None) -> TimedPlan:
        """This plan timed by ``method``: a :class:`TimedPlan` (``torque_margin``: see
        :func:`~bob_opt.timing.plan.time_plan`)."""
        return _chained(TimedPlan, time_plan(self, method, torque_margin=torque_margin))


class TimedPlan(_timing.TimedPlan):
    """A :class:`bob_opt.timing.plan.TimedPlan` that verifies itself."""

    def verify(self) -> VerifiedPlan:
        """Check every trajectory before anything moves: a :class:`VerifiedPlan`, or
        :class:`~bob_opt.errors.PlanningError`."""
        return _chained(VerifiedPlan, verify_plan(self))


class VerifiedPlan(_verify.VerifiedPlan):
    """A :class:`bob_opt.verify.plan.VerifiedPlan` that runs itself."""

    def execute(self, port: str | None = None, *, progress: Progress = True,
                emulator_config: Any = None, bus: Any = None, stop: Any = None, sink: Any = None,
                **settings: Any) -> Run:
        """Run it: on the emulated arm (simulated time) by default, on the real arm at
        ``port``. ``settings`` are a :class:`~bob_opt.control.run.RunConfig`'s (``plant=``,
        ``controller=``, ``margin=``, ...; an unknown one is an InputError); the rest as
        :func:`bob_opt.control.run.execute_plan`."""
        return _chained(Run, execute_plan(self, port, RunConfig.of(settings), progress=progress,
                                          emulator_config=emulator_config, bus=bus, stop=stop,
                                          sink=sink))


class Run(_control.Run):
    """A :class:`bob_opt.control.run.Run` that reports itself."""

    @property
    def status(self) -> str:
        """The run's status, judged (the report's ``"status"``: ``outcome``, or
        ``"out_of_tolerance"`` for a motion that ended ok but broke a tolerance -- an object
        not where the plan leaves it, a tip path off its commanded one, the task's own)."""
        return str(self.report()["status"])

    def report(self, out: str | Path | None = None, plots: bool = True, replay: bool = True,
               recorder: Any = None, progress: Progress = True) -> dict:
        """The report's figures; with ``out``, also written there. As
        :func:`bob_opt.report.writer.report`."""
        return _report(self, out, plots=plots, replay=replay, recorder=recorder,
                       progress=progress)


def plan(scene: Scene, steps: Any, start: Any = None, config: PlannerConfig | None = None,
         source: str = "", kind: str = "steps", figures: dict | None = None,
         tolerances: Any = ()) -> Plan:
    """:func:`bob_opt.planning.plan.plan` (the same arguments and errors), as a
    :class:`Plan` that times itself."""
    return _chained(Plan, _planning.plan(scene, steps, start, config, source, kind, figures,
                                         tolerances))

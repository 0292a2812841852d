"""Verifying a whole timed plan: every phase's trajectory in its own collision world,
with the buzzer loop's schedule where the tool has one. Nothing moves unless all pass."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from bob_opt.errors import PlanningError
from bob_opt.verify.checks import Verification, verify_trajectory

if TYPE_CHECKING:  # the stages before's values, for their types
    from bob_opt.model.arm_model import ArmModel
    from bob_opt.planning.plan import Plan
    from bob_opt.timing.plan import TimedPlan


@dataclass(frozen=True)
class VerifiedPlan:
    """A timed plan whose every trajectory passed :func:`verify_trajectory`."""

    timed: TimedPlan
    checks: tuple[Verification, ...]

    @property
    def plan(self) -> Plan:
        return self.timed.plan

    @property
    def model(self) -> ArmModel:
        return self.timed.plan.model

    @property
    def min_clearance(self) -> float | None:
        """The smallest planned clearance over all phases [m]."""
        found = [c.swept.min_clearance for c in self.checks if c.swept is not None]
        return float(min(found)) if found else None


def verify_plan(timed: TimedPlan) -> VerifiedPlan:
    """Check every trajectory of ``timed`` (limits, the torque each sample needs against
    what the servos have at its speed -- within ``timed.torque_margin`` of their line when
    it was timed to one, else the default margin --, swept collision).

    Raises:
        PlanningError: naming the phase and the first problem found.
    """
    from bob_opt.physics.dynamics import DEFAULT_MARGIN, for_phase
    from bob_opt.timing.plan import via_schedule

    plan = timed.plan
    # the servos' line within the margin the plan was timed to (toppra-torque's), else the default
    margin = DEFAULT_MARGIN if timed.torque_margin is None else timed.torque_margin
    checks = []
    for phase, traj in zip(plan.phases, timed.trajectories):
        loop = via_schedule(traj, phase.loop) if phase.loop is not None and phase.kind != "hold" else None
        check = verify_trajectory(traj, plan.model, timed.limits, phase.world, loop_angle=loop,
                                  dynamics=for_phase(plan.model, plan.tool, phase, margin))
        if not check.ok:
            where = f"{plan.source}: " if plan.source else ""
            raise PlanningError(f"{where}{phase.name}: the {timed.method}-timed trajectory fails "
                                f"verification: {check.problems[0]}")
        checks.append(check)
    return VerifiedPlan(timed, tuple(checks))

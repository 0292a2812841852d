"""A task's own tolerance on one of its executed figures: the task file states it, the plan
carries it (``Plan.tolerances``), the report judges the run by it (``"status":
"out_of_tolerance"``, exit code 5)."""

from __future__ import annotations

from dataclasses import dataclass

#: [mm] How far the measured tip may stray from a tip-path step's commanded path (lines,
#: paths, arcs, a square's sides), unless the task file says (``tip_tolerance_mm``).
TIP_TOLERANCE_MM = 2.0


@dataclass(frozen=True)
class Tolerance:
    """A task's own tolerance on one of its executed figures.

    Attributes:
        figure: The key in the report's ``task_figures``, e.g. ``"drawing_max_deviation_mm"``.
        limit: The bound, in the figure's unit.
        at_most: True: the figure must be <= ``limit``; False: it must be >= ``limit``.
        key: Where the bound comes from, for the message (a task-file key).
    """

    figure: str
    limit: float
    at_most: bool
    key: str

    def broken(self, figures: dict) -> str | None:
        """A sentence when the executed ``figures`` break the tolerance, else None."""
        value = figures.get(self.figure)
        if value is None:
            return None
        if self.at_most and value <= self.limit or not self.at_most and value >= self.limit:
            return None
        relation = "at most" if self.at_most else "at least"
        return f"{self.figure} is {value:.3g}, the task allows {relation} {self.limit:g} ({self.key})"

    def as_dict(self) -> dict:
        return {"figure": self.figure, "limit": self.limit,
                "bound": "max" if self.at_most else "min", "key": self.key}

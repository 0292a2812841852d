"""What the control loop needs of a bus: :class:`Bus`, the protocol the executor
(:func:`bob_opt.control.executor.execute`) and the control laws
(:mod:`bob_opt.control.laws`) are written against. :class:`~bob_opt.hardware.bus.
DynamixelBus` is the one implementation (real arm and emulated arm alike); a test or
another driver may bring its own.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Callable, Protocol

import numpy as np

if TYPE_CHECKING:
    from bob_opt.hardware.clock import Clock
    from bob_opt.hardware.config import BusState, StopReport
    from bob_opt.model.arm_model import ArmModel


class Bus(Protocol):
    """The arm's servos, as the control loop drives them. Joint order: the model's."""

    @property
    def model(self) -> ArmModel:
        """The arm model the bus converts units with (ticks, currents, limits)."""
        ...

    @property
    def clock(self) -> Clock:
        """Where time comes from: the wall clock, or the emulated arm's simulated clock."""
        ...

    #: Current mode: the currents [A] that hold the arm weightless at q, which
    #: :meth:`stop` writes; None: zero.
    hold_currents: Callable[[np.ndarray], np.ndarray] | None

    def read_state(self) -> BusState:
        """One sync read of every joint (and the gripper): never data that was not read,
        a stale state at most for the bus's hold window."""
        ...

    def write_velocities(self, v: np.ndarray) -> None:
        """Goal Velocity [rad/s] of every joint (velocity mode)."""

    def write_positions(self, q: np.ndarray) -> None:
        """Goal Position [rad] of every joint (position mode)."""

    def write_currents(self, amps: np.ndarray) -> None:
        """Goal Current [A] of every joint (current mode)."""

    def write_gripper(self, position: float) -> None:
        """The gripper servo's Goal Position [rad], when it changes."""

    def read_gripper(self) -> tuple[float, float]:
        """The gripper servo's Present Position [rad] and Present Current [A]."""
        ...

    def arm_watchdog(self) -> None:
        """Arm every servo's Bus Watchdog (read back) before streaming."""

    def stop(self) -> StopReport:
        """Command the arm to rest, whatever state the port was left in; the read-back."""
        ...

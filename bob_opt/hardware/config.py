"""The bus's settings and what it gives back: :class:`BusConfig`, :class:`BusState`,
:class:`StopReport`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bob_opt.errors import InputError
from bob_opt.hardware import control_table as ct


@dataclass(frozen=True)
class BusConfig:
    """Bus settings.

    Attributes:
        port: Serial device, e.g. ``/dev/ttyUSB0`` (or the emulator's pseudo-terminal).
        baud: [bit/s].
        gripper_mode: Operating mode of the gripper servo: 5 (current-based position,
            with the model's current limit) or 3 (position).
        watchdog: Bus Watchdog [s] (rounded to 20 ms units): the servos stop by
            themselves when the host goes quiet for this long. 0 disables it.
        hold_window: How long [s] the last good state may stand in for failed reads.
        latency: The adapter's latency [s], part of every reply timeout. None: read it
            from a USB serial adapter's latency timer (Linux), else 16 ms, the
            SDK's default.
        torque_on_close: ``"hold"`` (keep torque on, goal velocities 0) or ``"release"``.
        joint_mode: Operating mode of the joints: 1 (velocity, the executor's) or 3
            (position, for the position-streaming baseline).
        fast_sync_read: Read the joints with Fast Sync Read (one status packet for
            all; firmware that has it) instead of sync read.
        configure: Write Velocity Limit, Drive Mode and Homing Offset where they do not
            match the model, instead of refusing to start.
        read_current: Also read each joint's Present Current every cycle (two bytes
            more per servo on the wire), into :attr:`BusState.current`: what
            identification measures.
        velocity_gains: (Velocity P Gain, Velocity I Gain) register values the joints'
            own velocity loop gets at start-up (RAM: reset at power-up), or None to
            leave the servos' (factory 100 and 1920). Raised, they hold a heavier arm
            to its velocity more tightly (``bob bench robustness --velocity-gains``).
    """

    port: str
    baud: int = ct.DEFAULT_BAUD
    gripper_mode: int = ct.MODE_CURRENT_POSITION
    watchdog: float = 0.1
    hold_window: float = 0.1
    latency: float | None = None
    torque_on_close: str = "hold"
    joint_mode: int = ct.MODE_VELOCITY
    fast_sync_read: bool = False
    configure: bool = False
    read_current: bool = False
    velocity_gains: tuple[int, int] | None = None

    def __post_init__(self) -> None:
        if self.velocity_gains is not None:
            p, i = self.velocity_gains
            if not all(isinstance(g, int) and 0 <= g <= 16383 for g in (p, i)):
                raise InputError("velocity gains", f"expected two register values in "
                                 f"0..16383, got {self.velocity_gains!r}")


@dataclass(frozen=True)
class BusState:
    """One cycle's measurement. q [rad], v [rad/s] per joint; ``stale`` when the last
    good state is standing in for a failed read; t [s] the bus clock's time when the
    read began (:attr:`DynamixelBus.clock`); ``current`` [A] per joint when the bus
    reads it (:attr:`BusConfig.read_current`), else None."""

    q: np.ndarray
    v: np.ndarray
    t: float
    stale: bool
    current: np.ndarray | None = None


@dataclass(frozen=True)
class StopReport:
    """What :meth:`DynamixelBus.stop` did: zero-velocity writes that went out (of 2), and
    each joint's Goal Velocity read back [velocity units] (None: the read failed)."""

    writes: int
    goal_velocity: dict[int, int | None] = field(default_factory=dict)

    @property
    def verified(self) -> bool:
        """Every joint read back a Goal Velocity of 0."""
        return bool(self.goal_velocity) and all(v == 0 for v in self.goal_velocity.values())

    def as_dict(self) -> dict:
        """For the report: ``{"writes", "goal_velocity" {servo: units or None}, "verified"}``."""
        return {"writes": self.writes, "goal_velocity": {str(k): v for k, v in self.goal_velocity.items()},
                "verified": self.verified}

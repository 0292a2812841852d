"""The project's exceptions: one root, subclasses that carry what failed.

Every error a user can cause or meet derives from :class:`BobError`. The CLI turns
each one into a single line on stderr and the exit code in :attr:`BobError.exit_code`:

* 2 -- bad input (a task file, an argument, a model file);
* 3 -- unreachable target or planning failure;
* 4 -- execution fault (bus, hardware, tracking);
* 5 -- the run completed but broke one of the task's own tolerances (``bob run``'s
  status ``out_of_tolerance``; not an exception);
* 130 -- interrupted (Ctrl-C, SIGTERM): the arm was commanded to rest.

Errors raised while the arm moves (:class:`ExecutionError`) carry ``record``: the
execution record up to the last control cycle, so the phase that failed is never lost.
"""

from __future__ import annotations

EXIT_BAD_INPUT = 2
EXIT_UNREACHABLE = 3
EXIT_EXECUTION = 4
EXIT_OUT_OF_TOLERANCE = 5
EXIT_INTERRUPTED = 130


class BobError(Exception):
    """Root of every bob_opt error."""

    exit_code: int = EXIT_BAD_INPUT


class InputError(BobError, ValueError):
    """An argument or a file field is malformed (NaN, wrong shape, unknown name...).

    Attributes:
        field: The argument name or key path that is wrong, e.g. ``"position"`` or
            ``"holders[2].x"``.
    """

    exit_code = EXIT_BAD_INPUT

    def __init__(self, field: str, problem: str, source: str | None = None) -> None:
        self.field = field
        self.problem = problem
        self.source = source
        where = f"{source}: " if source else ""
        super().__init__(f"{where}{field}: {problem}")


class ModelError(InputError):
    """The arm model data is missing, malformed or inconsistent."""


class UnknownToolError(InputError):
    """A tool name that the arm model does not define."""

    def __init__(self, name: str, known: list[str]) -> None:
        self.name = name
        self.known = list(known)
        super().__init__("tool", f"unknown tool {name!r}; known tools: {', '.join(known)}")


class UnreachableError(BobError):
    """A target the arm cannot reach, or reach only outside its joint limits.

    Attributes:
        reason: ``"out_of_reach"`` or ``"joint_limit"``.
        distance: For ``out_of_reach``, how far [m] the wrist target lies outside the
            reachable shell (positive).
        joint: For ``joint_limit``, the 1-based joint number that breaks its limit.
        excess: For ``joint_limit``, by how much [rad] the limit is broken.
    """

    exit_code = EXIT_UNREACHABLE

    def __init__(
        self,
        message: str,
        *,
        reason: str,
        distance: float | None = None,
        joint: int | None = None,
        excess: float | None = None,
    ) -> None:
        self.reason = reason
        self.distance = distance
        self.joint = joint
        self.excess = excess
        super().__init__(message)


class PlanningError(BobError):
    """No collision-free path or no valid timing was found."""

    exit_code = EXIT_UNREACHABLE


class StartInCollision(PlanningError):
    """The start configuration of a move is in collision.

    Attributes:
        pairs: The colliding pairs of body names.
    """

    def __init__(self, message: str, pairs: tuple[tuple[str, str], ...] = ()) -> None:
        self.pairs = tuple(pairs)
        super().__init__(message)


class GoalInCollision(StartInCollision):
    """The goal configuration of a move is in collision (``pairs`` names them)."""


class TimingError(PlanningError):
    """A retimer (TOPP-RA, Ruckig) or the quintic solver failed on valid input."""


class ExecutionError(BobError):
    """Something went wrong while the arm was moving (or about to).

    Attributes:
        record: The :class:`~bob_opt.control.ExecutionRecord` of the motion up to its
            last control cycle, when the error came from inside one (else None).
    """

    exit_code = EXIT_EXECUTION
    record = None


class Interrupted(ExecutionError):
    """The run was asked to stop (SIGINT or SIGTERM); the arm was commanded to rest."""

    exit_code = EXIT_INTERRUPTED


class CollisionRisk(ExecutionError):
    """The measured arm came closer to a collision than the monitor allows.

    Attributes:
        pair: The two bodies, e.g. ``("link4", "cube_holder_A")``, or None for the
            task-space check. distance: Their clearance [m] (or the tip's deviation).
    """

    def __init__(self, message: str, pair: tuple[str, str] | None = None,
                 distance: float | None = None) -> None:
        self.pair = pair
        self.distance = distance
        super().__init__(message)


class GraspError(ExecutionError):
    """A grasp that holds nothing: the fingers closed fully.

    Attributes:
        opening: The fingers' gap [m]. current: The gripper servo's current [A].
    """

    def __init__(self, message: str, opening: float, current: float) -> None:
        self.opening = opening
        self.current = current
        super().__init__(message)


class ServoSettingError(ExecutionError):
    """A servo's setting does not match what the arm model needs (found before moving).

    Attributes:
        servo, register: Which. found, needed: The values (register units).
    """

    def __init__(self, message: str, servo: int, register: str, found: int, needed) -> None:
        self.servo = servo
        self.register = register
        self.found = found
        self.needed = needed
        super().__init__(message)


class BusError(ExecutionError):
    """Communication with the servos failed (after retries and the hold window).

    Attributes:
        servo: The servo ID that failed, or None for the port itself.
        result: The dynamixel-sdk result text, e.g. ``"[TxRxResult] There is no status packet!"``.
    """

    def __init__(self, message: str, servo: int | None = None, result: str = "") -> None:
        self.servo = servo
        self.result = result
        super().__init__(message)


class RecordError(ExecutionError):
    """The run's record could not be written (a full disk, a folder gone): the arm was
    commanded to rest, as for any fault."""


class WatchdogTripped(BusError):
    """Servos whose Bus Watchdog tripped (the host was quiet longer than its setting)
    and that therefore refuse every goal until it is cleared.

    Attributes:
        servos: Their IDs. stall: The host's longest quiet time [s] before it was found.
    """

    def __init__(self, message: str, servos: tuple[int, ...], stall: float) -> None:
        self.servos = tuple(servos)
        self.stall = stall
        super().__init__(message, self.servos[0] if self.servos else None, "bus watchdog")


class HardwareError(ExecutionError):
    """A servo reported a hardware error (alert bit; Hardware Error Status, address 70).

    Attributes:
        servo: Servo ID. bits: the register value. names: the set bits in words.
    """

    def __init__(self, message: str, servo: int, bits: int, names: str) -> None:
        self.servo = servo
        self.bits = bits
        self.names = names
        super().__init__(message)


class TrackingError(ExecutionError):
    """The arm left the trajectory's tolerance (start, path, goal or time limit).

    Attributes:
        kind: ``"start"``, ``"path"``, ``"goal"``, ``"time"`` or ``"stall"`` (a control
            cycle longer than the Bus Watchdog).
        joint: 1-based joint with the largest error, or None.
        error: That error [rad].
    """

    def __init__(self, message: str, kind: str, joint: int | None = None,
                 error: float | None = None) -> None:
        self.kind = kind
        self.joint = joint
        self.error = error
        super().__init__(message)


__all__ = [
    "BusError",
    "RecordError",
    "WatchdogTripped",
    "HardwareError",
    "TrackingError",
    "BobError",
    "EXIT_BAD_INPUT",
    "EXIT_EXECUTION",
    "EXIT_INTERRUPTED",
    "EXIT_OUT_OF_TOLERANCE",
    "CollisionRisk",
    "GraspError",
    "Interrupted",
    "ServoSettingError",
    "EXIT_UNREACHABLE",
    "ExecutionError",
    "GoalInCollision",
    "InputError",
    "ModelError",
    "PlanningError",
    "StartInCollision",
    "TimingError",
    "UnknownToolError",
    "UnreachableError",
]

"""The arm model as data: the DH chain, joints, gripper, tools and servo units.

Everything that needs the arm's geometry reads an :class:`ArmModel`, loaded from one
TOML file (``openmanipulator_x.toml`` in this package by default). Nothing else in the
project types link lengths by hand.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Mapping

import numpy as np
import numpy.typing as npt

from bob_opt.errors import UnknownToolError

DEFAULT_MODEL_PATH = Path(__file__).with_name("openmanipulator_x.toml")

_HALF_PI = math.pi / 2


@dataclass(frozen=True)
class DHRow:
    """One modified-DH row: ``T = Rx(alpha) Tx(a) Rz(theta + q[joint]) Tz(d)``.

    Attributes:
        frame: Name of the frame this row ends in.
        alpha: Twist about the previous x axis [rad].
        a: Offset along the previous x axis [m].
        theta: Constant rotation about the new z axis [rad].
        d: Offset along the new z axis [m].
        joint: 0-based index into q of the joint that adds to theta, or None (fixed).
    """

    frame: str
    alpha: float
    a: float
    theta: float
    d: float
    joint: int | None = None


@dataclass(frozen=True)
class Joint:
    """One arm joint and its servo. Limits in [rad], [rad/s], [rad/s^2], [rad/s^3]."""

    name: str
    servo_id: int
    lower: float
    upper: float
    velocity_limit: float
    acceleration_limit: float
    jerk_limit: float
    trajectory_velocity: float = 0.0  # [rad/s] timing limit; velocity_limit when 0
    #: The joint's own rotor inertia [kg m^2], viscous [N m s/rad] and Coulomb [N m]
    #: friction on the output shaft (an identified model's); None: the servo table's.
    armature: float | None = None
    viscous_friction: float | None = None
    coulomb_friction: float | None = None
    #: The joint's servo's torque constant as a factor of the servo table's (an
    #: identified model's: servos differ); None: 1.
    torque_scale: float | None = None

    @property
    def timing_velocity(self) -> float:
        """The velocity [rad/s] trajectories are timed to (at most velocity_limit)."""
        return self.trajectory_velocity or self.velocity_limit


@dataclass(frozen=True)
class LinkMass:
    """A link's mass [kg], centre of mass [m] and inertia tensor [kg m^2] about it: in
    the base frame's axes at q = 0, the centre relative to the origin of ``frame``, the
    chain frame that carries the link. ``inertia`` is (ixx, iyy, izz, ixy, ixz, iyz)."""

    frame: str
    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, ...] = ()


@dataclass(frozen=True)
class Gripper:
    """The gripper servo (current-based position control) and its finger opening map."""

    name: str
    servo_id: int
    closed_position: float  # [rad] at the servo
    open_position: float  # [rad] at the servo
    closed_opening: float  # [m] between the finger pads
    open_opening: float  # [m] between the finger pads
    current_limit: float  # [A] the most the gripper servo may draw (its grip)
    inertia: float  # [kg m^2] at the servo
    finger_mass: float = 0.001  # [kg] each
    rack: float = 0.02  # [m] of each finger's travel per rad of the servo

    def position_for_opening(self, opening: float) -> float:
        """Servo angle [rad] that leaves ``opening`` [m] between the finger pads."""
        span = self.open_opening - self.closed_opening
        frac = (opening - self.closed_opening) / span
        return self.closed_position + frac * (self.open_position - self.closed_position)

    def opening_for_position(self, position: float) -> float:
        """Gap [m] between the finger pads at servo angle ``position`` [rad]."""
        frac = (position - self.closed_position) / (self.open_position - self.closed_position)
        return self.closed_opening + frac * (self.open_opening - self.closed_opening)


@dataclass(frozen=True)
class Tool:
    """A tool on the wrist: the tip is L4 along the tool axis and L5 below it (in the
    arm plane, at pitch 0) from the joint-4 axis. Lengths in [m]."""

    name: str
    L4: float
    L5: float
    description: str = ""

    def dh_rows(self) -> tuple[DHRow, ...]:
        """The tool as DH rows appended to the arm chain (the BOB report's Table 2 entries).

        Out along the tool axis by L4, turn 90 deg down, out by L5, turn back, then a
        final twist so that the tip frame is aligned with the base frame at q = 0
        (x along the tool axis, z up).
        """
        return (
            DHRow(f"{self.name}_axis", 0.0, self.L4, _HALF_PI, 0.0),
            DHRow(f"{self.name}_offset", 0.0, self.L5, -_HALF_PI, 0.0),
            DHRow(f"{self.name}_tip", _HALF_PI, 0.0, 0.0, 0.0),
        )


@dataclass(frozen=True)
class ServoUnits:
    """Dynamixel unit conversions, at the one place they happen."""

    model_number: int
    ticks_per_rev: int
    zero_tick: int
    velocity_unit_rpm: float
    current_unit_ma: float  # [mA] per unit of Goal/Present Current and Current Limit
    stall_torque: float  # [N m] at 12 V, on the output shaft
    stall_current: float  # [A] at 12 V
    no_load_speed_rpm: float  # at 12 V, on the output shaft
    gear_ratio: float
    profile_acceleration_unit_rpm2: float  # one unit of Profile Acceleration
    rotor_inertia: float  # [kg m^2] reflected to the output shaft, with the horn
    coulomb_friction: float  # [N m]
    viscous_friction: float  # [N m s / rad]
    backdrive_stiction: float  # [N m] what holds a torque-off motor still

    @property
    def torque_constant(self) -> float:
        """[N m / A] on the output shaft: stall torque / stall current."""
        return self.stall_torque / self.stall_current

    @property
    def no_load_speed(self) -> float:
        """[rad/s] on the output shaft."""
        return self.no_load_speed_rpm * 2.0 * math.pi / 60.0

    def current_units_from_amps(self, amps: float) -> int:
        return int(round(amps * 1000.0 / self.current_unit_ma))

    def amps_from_current_units(self, units) -> np.ndarray:
        return np.asarray(units, dtype=float) * self.current_unit_ma / 1000.0

    @property
    def rad_per_tick(self) -> float:
        return 2.0 * math.pi / self.ticks_per_rev

    @property
    def rad_s_per_velocity_unit(self) -> float:
        return self.velocity_unit_rpm * 2.0 * math.pi / 60.0

    def ticks_from_rad(self, q: npt.ArrayLike) -> np.ndarray:
        """Position ticks for angles [rad]; 0 rad is ``zero_tick``."""
        return np.rint(np.asarray(q) / self.rad_per_tick + self.zero_tick).astype(np.int64)

    def rad_from_ticks(self, ticks: npt.ArrayLike) -> np.ndarray:
        if isinstance(ticks, list):  # a sync read's, every cycle: the same values, sooner
            zero, per = self.zero_tick, self.rad_per_tick
            return np.array([(float(t) - zero) * per for t in ticks])
        return (np.asarray(ticks, dtype=float) - self.zero_tick) * self.rad_per_tick

    def velocity_units_from_rad_s(self, v: npt.ArrayLike) -> np.ndarray:
        return np.rint(np.asarray(v) / self.rad_s_per_velocity_unit).astype(np.int64)

    def rad_s_from_velocity_units(self, units: npt.ArrayLike) -> np.ndarray:
        if isinstance(units, list):
            per = self.rad_s_per_velocity_unit
            return np.array([float(u) * per for u in units])
        return np.asarray(units, dtype=float) * self.rad_s_per_velocity_unit


@dataclass(frozen=True)
class ArmModel:
    """The whole arm as data. See ``openmanipulator_x.toml`` for the conventions."""

    name: str
    chain: tuple[DHRow, ...]
    joints: tuple[Joint, ...]
    gripper: Gripper
    tools: Mapping[str, Tool]
    servo: ServoUnits
    rest_pose: tuple[float, ...] = ()
    masses: tuple[LinkMass, ...] = ()
    source: str = "<memory>"
    #: [kg] The mass the arm is rated to carry at the tool (None: not given).
    rated_payload: float | None = None

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def lower(self) -> np.ndarray:
        """Lower joint limits [rad], shape (n_joints,)."""
        return np.array([j.lower for j in self.joints])

    @property
    def upper(self) -> np.ndarray:
        """Upper joint limits [rad], shape (n_joints,)."""
        return np.array([j.upper for j in self.joints])

    @property
    def velocity_limit(self) -> np.ndarray:
        return np.array([j.velocity_limit for j in self.joints])

    @property
    def timing_velocity(self) -> np.ndarray:
        """Per-joint velocity [rad/s] that timing plans to, shape (n_joints,)."""
        return np.array([j.timing_velocity for j in self.joints])

    @property
    def acceleration_limit(self) -> np.ndarray:
        return np.array([j.acceleration_limit for j in self.joints])

    @property
    def jerk_limit(self) -> np.ndarray:
        return np.array([j.jerk_limit for j in self.joints])

    @property
    def joint_armature(self) -> np.ndarray:
        """Per-joint rotor inertia [kg m^2] on the output shaft, shape (n_joints,)."""
        return np.array([self.servo.rotor_inertia if j.armature is None else j.armature
                         for j in self.joints])

    @property
    def joint_viscous(self) -> np.ndarray:
        """Per-joint viscous friction [N m s/rad], shape (n_joints,)."""
        return np.array([self.servo.viscous_friction if j.viscous_friction is None
                         else j.viscous_friction for j in self.joints])

    @property
    def joint_torque_constant(self) -> np.ndarray:
        """Per-joint torque constant [N m / A] on the output shaft, shape (n_joints,): the
        servo table's, times the joint's ``torque_scale`` where the model has one."""
        kt = self.servo.torque_constant
        return np.array([kt if j.torque_scale is None else kt * j.torque_scale
                         for j in self.joints])

    @property
    def joint_coulomb(self) -> np.ndarray:
        """Per-joint Coulomb friction [N m], shape (n_joints,)."""
        return np.array([self.servo.coulomb_friction if j.coulomb_friction is None
                         else j.coulomb_friction for j in self.joints])

    @property
    def tool_names(self) -> list[str]:
        return list(self.tools)

    def tool(self, name: str | Tool) -> Tool:
        """The named tool; raises :class:`UnknownToolError` listing the known ones."""
        if isinstance(name, Tool):
            return name
        try:
            return self.tools[name]
        except (KeyError, TypeError):
            raise UnknownToolError(str(name), self.tool_names) from None

    def chain_with_tool(self, tool: str | Tool) -> tuple[DHRow, ...]:
        """The arm chain followed by the tool's rows: base to tool tip."""
        return self.chain + self.tool(tool).dh_rows()

    def with_tool(self, tool: Tool) -> "ArmModel":
        """A copy of this model with ``tool`` added (or replaced) under its name."""
        tools = dict(self.tools)
        tools[tool.name] = tool
        return replace(self, tools=tools)


def load_arm_model(path: str | Path | None = None) -> ArmModel:
    """Load and validate an arm model TOML file (the package's default when None)."""
    from bob_opt.model.loading import load

    return load(Path(path) if path is not None else DEFAULT_MODEL_PATH)


@lru_cache(maxsize=1)
def default_model() -> ArmModel:
    """The package's OpenMANIPULATOR-X model, loaded once."""
    return load_arm_model()

"""A plant that is not the model: the emulated arm's physical parameters drawn around
the arm model file's.

The planner, the timing and the controllers always use the model file. The emulated
arm's physics uses it too unless it is given a :class:`Plant`, which changes, on the
compiled MuJoCo model only:

* each link's mass (its inertia tensor scaled with it) and centre of mass;
* each free object's mass and inertia (the payload: cubes, the pen);
* each joint's armature (the rotor reflected through the gears), viscous friction and
  Coulomb friction, with Stribeck stiction at low speed: a joint's dry friction is
  ``F_c + (F_s - F_c) exp(-(v / v_s)^2)``, ``F_s`` at rest falling to ``F_c`` in motion;
* each servo's torque constant, so the same PWM or current gives a different torque (its
  stall torque scales with it, its no-load speed is kept), and a current read back is the
  true torque over the servo's true constant;
* the encoder: Gaussian noise on Present Position [ticks], on top of its quantisation;
* each joint's gear backlash, when asked for (``draw(..., backlash=)``): the play
  between the motor and the link, which the encoder on the output shaft sees across
  (the joint's motor side becomes a rotor of its own, :mod:`bob_opt.physics.mjcf`).

:func:`draw` makes a plant from a seed, with the ranges of :data:`RANGES`; the same seed
and model give the same plant. Backlash is drawn from a stream of its own, so a seed's
plant with backlash is the same plant with play added. :meth:`Plant.nominal` is the model
file itself, and the emulated arm then runs exactly as with no plant at all.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from bob_opt.errors import InputError
from bob_opt.model.arm_model import ArmModel

#: Where each range comes from. The model file's friction and armature figures are its
#: own estimates (openmanipulator_x.toml, [servo]); the link inertials are the ROBOTIS
#: URDF's CAD figures, which leave out cables and screws.
RANGES = {
    "link_mass": (0.15, "+-15 %, uniform: an assumption (URDF CAD masses without cables, "
                        "horns and screws)"),
    "com_shift": (0.005, "+-5 mm per axis, uniform: an assumption (cables along the links)"),
    "payload": (0.30, "+-30 %, uniform: an assumption (3-D printed cubes of unknown infill)"),
    "armature": (0.5, "x0.5-1.5, uniform: the model file's 0.012 kg m^2 is an estimate"),
    "viscous": (2.0, "x0.5-2, log-uniform: the model file's 0.02 N m s/rad is an estimate"),
    "coulomb": (2.0, "x0.5-2, log-uniform: the model file's 0.05 N m is an estimate"),
    "stiction": (2.0, "static friction x1-2 of Coulomb, uniform: the BOB report saw the arm "
                      "stick at low speed"),
    "stribeck_speed": (0.05, "0.05 rad/s: an assumption"),
    "torque_constant": (0.10, "+-10 % per servo, uniform: an assumption (the e-Manual gives "
                              "one stall torque, 4.1 N m at 12 V, for every unit)"),
    "encoder_noise": (0.5, "0.5 tick standard deviation: an assumption (a 12-bit magnetic "
                           "encoder's last bit)"),
    "backlash": (0.3, "0 to the --backlash given [deg] of total play per joint, uniform; 0.3 deg "
                      "is about the 15 arcmin (0.25 deg) the e-Manual gives for the X series' "
                      "metal gears (XH430, XM540)"),
}


@dataclass(frozen=True)
class Plant:
    """How the emulated arm differs from the arm model. Factors multiply the model's
    figure; each per-joint tuple has one entry per joint (4), ``torque_scale`` one per
    servo (the joints, then the gripper).

    Attributes:
        seed: The seed it was drawn from; None for the nominal plant or one made by hand.
        link_mass: Per ``[[masses]]`` entry of the model (in its order): mass factor.
        com_shift: Per ``[[masses]]`` entry: centre-of-mass offset [m] (3,), in the link
            body's frame.
        payload: Mass factor of every free object (cube, pen).
        armature, viscous, coulomb: Per joint: factors on the model's rotor inertia,
            viscous friction and Coulomb friction.
        stiction: Per joint: static friction over Coulomb friction (>= 1; 1: none).
        stribeck_speed: [rad/s] over which static friction falls to Coulomb.
        torque_scale: Per servo: factor on the torque constant (and the stall torque).
        encoder_noise: Standard deviation [ticks] of the noise on Present Position.
        backlash: Per joint: the gears' total play [rad] (0: none).
    """

    seed: int | None = None
    link_mass: tuple[float, ...] = ()
    com_shift: tuple[tuple[float, float, float], ...] = ()
    payload: float = 1.0
    armature: tuple[float, ...] = (1.0,) * 4
    viscous: tuple[float, ...] = (1.0,) * 4
    coulomb: tuple[float, ...] = (1.0,) * 4
    stiction: tuple[float, ...] = (1.0,) * 4
    stribeck_speed: float = 0.05
    torque_scale: tuple[float, ...] = (1.0,) * 5
    encoder_noise: float = 0.0
    backlash: tuple[float, ...] = (0.0,) * 4

    def __post_init__(self) -> None:
        if len(self.backlash) != 4 or not all(math.isfinite(v) and 0 <= v <= MAX_PLAY
                                              for v in self.backlash):
            raise InputError("plant.backlash", f"expected 4 plays in [0, {MAX_PLAY}] rad, got "
                             f"{self.backlash!r}")
        for name in ("armature", "viscous", "coulomb", "stiction"):
            values = getattr(self, name)
            if len(values) != 4 or not all(math.isfinite(v) and v >= 0 for v in values):
                raise InputError(f"plant.{name}", f"expected 4 factors >= 0, got {values!r}")
        if any(v < 1.0 for v in self.stiction):
            raise InputError("plant.stiction", f"static over Coulomb friction must be >= 1, "
                             f"got {self.stiction!r}")
        if len(self.torque_scale) != 5 or not all(0 < v < 10 for v in self.torque_scale):
            raise InputError("plant.torque_scale", f"expected 5 factors in (0, 10), got "
                             f"{self.torque_scale!r}")
        if len(self.com_shift) != len(self.link_mass):
            raise InputError("plant.com_shift", "expected one shift per link_mass entry")
        if not all(v > 0 for v in self.link_mass) or not self.payload > 0:
            raise InputError("plant.link_mass", "mass factors must be > 0")
        if not (self.stribeck_speed > 0 and self.encoder_noise >= 0):
            raise InputError("plant.stribeck_speed", "expected a speed > 0 and a noise >= 0")

    @classmethod
    def nominal(cls) -> Plant:
        """The arm model file itself."""
        return cls()

    @property
    def is_nominal(self) -> bool:
        return (all(v == 1.0 for v in self.link_mass) and not any(any(s) for s in self.com_shift)
                and self.payload == 1.0
                and all(v == 1.0 for name in ("armature", "viscous", "coulomb", "stiction",
                                              "torque_scale") for v in getattr(self, name))
                and self.encoder_noise == 0.0 and not any(self.backlash))

    def to_dict(self) -> dict:
        """JSON-ready: what report.json and the emulator's config carry."""
        d = asdict(self)
        d["com_shift"] = [list(s) for s in self.com_shift]
        for k, v in d.items():
            if isinstance(v, tuple):
                d[k] = list(v)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Plant:
        d = dict(d)
        known = set(cls.__dataclass_fields__)
        unknown = set(d) - known
        if unknown:
            raise InputError("plant", f"unknown keys {sorted(unknown)}; keys: {sorted(known)}")
        for k, v in d.items():
            if isinstance(v, list):
                d[k] = tuple(tuple(x) if isinstance(x, list) else x for x in v)
        return cls(**d)


def draw(seed: int, model: ArmModel, backlash: float = 0.0) -> Plant:
    """A plant drawn from :data:`RANGES` around ``model``, the same for the same seed;
    with ``backlash`` [deg] > 0 each joint's play is drawn in [0, backlash] too (from its
    own stream: the rest of the plant is the seed's without it)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError("plant", f"a plant seed is an integer >= 0, got {seed!r}")
    check_backlash(backlash)
    rng = np.random.default_rng([0x504C414E, int(seed)])  # "PLAN": its own stream
    n_links = len(model.masses)

    def uniform(spread: float, n: int) -> tuple[float, ...]:
        return tuple(float(x) for x in 1.0 + rng.uniform(-spread, spread, n))

    def log_uniform(ratio: float, n: int) -> tuple[float, ...]:
        return tuple(float(x) for x in np.exp(rng.uniform(-math.log(ratio), math.log(ratio), n)))

    link_mass = uniform(RANGES["link_mass"][0], n_links)
    shift = rng.uniform(-RANGES["com_shift"][0], RANGES["com_shift"][0], (n_links, 3))
    payload = uniform(RANGES["payload"][0], 1)[0]
    armature = uniform(RANGES["armature"][0], 4)
    viscous = log_uniform(RANGES["viscous"][0], 4)
    coulomb = log_uniform(RANGES["coulomb"][0], 4)
    stiction = tuple(float(x) for x in rng.uniform(1.0, RANGES["stiction"][0], 4))
    torque = uniform(RANGES["torque_constant"][0], 5)
    play: tuple[float, ...] = (0.0,) * 4
    if backlash > 0:
        plays = np.random.default_rng([0x504C4159, int(seed)]).uniform(0.0, math.radians(backlash), 4)
        play = tuple(float(x) for x in plays)  # "PLAY": a stream of its own
    return Plant(seed=int(seed), link_mass=link_mass,
                 com_shift=tuple((float(a), float(b), float(c)) for a, b, c in shift),
                 payload=payload, armature=armature, viscous=viscous, coulomb=coulomb,
                 stiction=stiction, stribeck_speed=RANGES["stribeck_speed"][0],
                 torque_scale=torque, encoder_noise=RANGES["encoder_noise"][0], backlash=play)


#: [rad] The most play a plant may have (2 deg: far beyond any servo's gears).
MAX_PLAY = math.radians(2.0)


def check_backlash(degrees, where: str = "backlash") -> float:
    """``degrees`` as the largest play to draw [deg], or an InputError naming ``where``."""
    if isinstance(degrees, bool) or not isinstance(degrees, (int, float)) or not (
            math.isfinite(degrees) and 0 <= degrees <= math.degrees(MAX_PLAY)):
        raise InputError(where, f"a backlash is 0 to {math.degrees(MAX_PLAY):g} deg of play, "
                                f"got {degrees!r}")
    return float(degrees)


def plant_for(value, model: ArmModel) -> Plant | None:
    """``value`` as a plant: None (the model itself), a seed, a :class:`Plant` or its dict."""
    if value is None or isinstance(value, Plant):
        return value
    if isinstance(value, dict):
        return Plant.from_dict(value)
    return draw(value, model)


def as_model(plant: Plant, model: ArmModel) -> ArmModel:
    """The plant written as an arm model: each link's mass and inertia scaled and its
    centre shifted, each joint's armature, viscous and (moving) Coulomb friction scaled,
    as the emulated arm applies them, and each joint's servo's torque constant. What a
    perfect identification would find; what it cannot say: stiction, the encoders'
    noise, the payload and the gears' play (and of the torque constants, from current
    alone, their common factor: :func:`bob_opt.physics.identify.fit`)."""
    from dataclasses import replace

    masses = list(model.masses)
    for k, (factor, shift) in enumerate(zip(plant.link_mass, plant.com_shift)):
        m = masses[k]
        com = (float(m.com[0] + shift[0]), float(m.com[1] + shift[1]), float(m.com[2] + shift[2]))
        masses[k] = replace(m, mass=m.mass * factor, com=com,
                            inertia=tuple(float(i * factor) for i in m.inertia))
    joints = tuple(replace(j, armature=float(a * plant.armature[i]),
                           viscous_friction=float(v * plant.viscous[i]),
                           coulomb_friction=float(c * plant.coulomb[i]),
                           torque_scale=float((j.torque_scale or 1.0) * plant.torque_scale[i]))
                   for i, (j, a, v, c) in enumerate(zip(model.joints, model.joint_armature,
                                                        model.joint_viscous, model.joint_coulomb)))
    return replace(model, masses=tuple(masses), joints=joints)

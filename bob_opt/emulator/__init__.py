"""The emulated arm: five XM430-W350 servos speaking Dynamixel protocol 2.0 on a
pseudo-terminal, so that the unmodified dynamixel-sdk opens it like ``/dev/ttyUSB0``.

* :mod:`.servo` -- one servo's firmware: control table, write rules, its loops;
* :mod:`.physics` -- the motors, friction, gravity and hard stops of the four joints and
  the gripper;
* :mod:`.arm` -- the servos on the physics, stepped on the emulator's clock, with faults;
* :mod:`.dispatch` -- packets in, replies out, each at its time on the wire;
* :mod:`.scheduler` -- when that happens: simulated time (the default) or real time;
* :mod:`.process` -- the arm in its own process (:class:`EmulatorProcess`, ``bob emulator``).
"""

from bob_opt.emulator.config import EmulatorConfig

__all__ = ["EmulatorConfig", "EmulatorProcess"]


def __getattr__(name):  # the process wrapper imports the SDK side lazily
    if name == "EmulatorProcess":
        from bob_opt.emulator.process import EmulatorProcess

        return EmulatorProcess
    raise AttributeError(name)

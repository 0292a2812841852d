"""The joint controllers by name, the servo Operating Mode each needs, and the run's
defaults the command line offers (light: it builds its options from here without
loading the control loop)."""

from __future__ import annotations

from bob_opt.errors import InputError

#: The joint controllers ``execute_plan`` and ``bob run --controller`` offer.
CONTROLLERS = ("velocity-pid", "computed-torque")
#: [m] The clearance monitor stops the arm when its measured clearance falls under this
#: (``RunConfig.margin``, ``bob run --margin`` in mm); it is also the room to brake.
MONITOR_MARGIN = 0.001


def joint_mode(controller: str) -> int:
    """The joints' Operating Mode for ``controller`` (one of :data:`CONTROLLERS`)."""
    from bob_opt.hardware import control_table as ct

    if controller not in CONTROLLERS:
        raise InputError("controller", f"unknown controller {controller!r}; expected one of "
                                       f"{', '.join(CONTROLLERS)}")
    return ct.MODE_CURRENT if controller == "computed-torque" else ct.MODE_VELOCITY

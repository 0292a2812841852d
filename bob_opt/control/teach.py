"""Gravity compensation and teaching by hand.

The joints run in current mode; every cycle each gets the torque that cancels gravity at
the measured pose (the arm's inverse dynamics, :class:`~bob_opt.physics.dynamics.
ArmDynamics`) and a light virtual damping, τ = g(q) − B q̇: the arm floats where a hand
leaves it and follows the hand while it pushes, stopping within a few milliseconds of
being let go. The gear trains' own dry friction is left in: it is what holds the arm
against the quantisation of the sensors. Each recorded waypoint is the tip's position
and the tool's pitch.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from bob_opt.kinematics.forward import forward_kinematics, tool_pitch

#: [N m s/rad] per joint: a push of 0.2 N m moves a joint at 0.1 rad/s.
DAMPING = 2.0


def hold_weightless(bus, dynamics, until: Callable[[float, np.ndarray], bool],
                    damping: float = DAMPING, on_cycle: Callable[[float, np.ndarray], None] | None = None):
    """Hold the arm weightless on ``bus`` (its joints in current mode) until
    ``until(t, q)`` is true, calling ``on_cycle(t, q)`` every cycle; every way out goes
    through ``bus.stop()``. Returns the last measured q [rad]."""
    kt = bus.model.joint_torque_constant
    bus.hold_currents = lambda q: dynamics.gravity(q) / kt
    clock = bus.clock
    t0 = clock.now()
    try:
        bus.arm_watchdog()
        while True:
            state = bus.read_state()
            t = state.t - t0
            if not state.stale:
                tau = dynamics.gravity(state.q) - damping * state.v
                bus.write_currents(tau / kt)
            if on_cycle is not None:
                on_cycle(t, state.q)
            if until(t, state.q):
                return state.q
    finally:
        bus.stop()


def waypoint(q, tool: str, model) -> dict:
    """The tip's position [m] and the tool's pitch [deg] at ``q``."""
    T = forward_kinematics(np.asarray(q, dtype=float), tool, model)
    return {"x": float(T[0, 3]), "y": float(T[1, 3]), "z": float(T[2, 3]),
            "pitch_deg": math.degrees(float(tool_pitch(np.asarray(q, dtype=float))))}


def task_fragment(waypoints: list[dict], tool: str) -> str:
    """Waypoints as a task-file fragment (TOML)."""
    lines = [f"# taught with bob teach, tool {tool!r}: the tip's position [m] and pitch [deg]"]
    def num(v: float, digits: int) -> str:
        return f"{round(v, digits) + 0.0:.{digits}f}"  # no "-0.0000"

    for w in waypoints:
        lines += ["[[waypoints]]", f"x = {num(w['x'], 4)}", f"y = {num(w['y'], 4)}",
                  f"z = {num(w['z'], 4)}", f"pitch_deg = {num(w['pitch_deg'], 1)}", ""]
    return "\n".join(lines)

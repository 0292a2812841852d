"""The emulated arm: five XM430-W350 servos (:mod:`.servo`) on one physics model
(:mod:`.physics`), stepped on a fixed step of the emulator's own clock.

The clock is :attr:`EmulatedArm.sim_time`; it moves only when a scheduler
(:mod:`.scheduler`) steps the physics, in simulated time or against the wall clock. Faults
that happen at a time (overload, a servo going silent, the port vanishing) are on the
same clock. :meth:`EmulatedArm.command` is the test and task API (state, fault
injection), also reached over the emulator process's control socket.
"""

from __future__ import annotations

import logging
import random
from collections import deque

import numpy as np

from bob_opt.emulator.config import EmulatorConfig
from bob_opt.emulator.physics import ArmPhysics
from bob_opt.emulator.plant import plant_for
from bob_opt.emulator.servo import PWM_MAX, Servo
from bob_opt.hardware import control_table as ct
from bob_opt.model.arm_model import ArmModel

log = logging.getLogger(__name__)
_NO_NOISE = (0.0,) * 5  # the encoders of the model itself


class EmulatedArm:
    """Five servos and their physics. Joint order: the model's joints, then the gripper."""

    def __init__(self, config: EmulatorConfig, model: ArmModel) -> None:
        self.config = config
        self.model = model
        units = self.model.servo
        self.ids = [j.servo_id for j in self.model.joints] + [self.model.gripper.servo_id]
        self.servos = {i: Servo(i, units) for i in self.ids}
        self._servo_list = [self.servos[i] for i in self.ids]  # in physics order
        g = self.model.gripper
        q0 = list(self.model.rest_pose if self.config.q0 is None else self.config.q0) + [g.open_position]
        self.plant = plant_for(self.config.plant, self.model)
        self.physics = ArmPhysics(self.model, q0, self.config.scene, gravity=self.config.gravity,
                                  friction=self.config.friction, plant=self.plant,
                                  payload=self.config.payload)
        for k, s in enumerate(self._servo_list):
            s.set("present_position", int(units.ticks_from_rad(q0[k])))
            s.set("goal_position", int(units.ticks_from_rad(q0[k])))
        # [N m / A] per servo: the true constant (the model's, or the plant's)
        self._kt = [units.torque_constant * s for s in
                    (self.plant.torque_scale if self.plant is not None else (1.0,) * 5)]
        self._amps_per_unit = units.current_unit_ma / 1000.0
        self._noise, self._noise_rng = 0.0, None
        if self.plant is not None and self.plant.encoder_noise > 0:  # its own seeded stream
            self._noise = self.plant.encoder_noise
            self._noise_rng = np.random.default_rng([0x454E43, self.plant.seed or 0])
        self.rng = random.Random(self.config.seed)
        self.steps = 0
        # (t, q of the joints) after every physics step, when asked for (a bench's yardstick)
        self.truth: list[tuple[float, ...]] | None = [] if self.config.record_truth else None
        # (t, address, length, {id: value}), the last 100 000 sync writes
        self.sync_writes: deque[tuple[float, int, int, dict]] = deque(maxlen=100_000)
        # (t, id, address, data, error code), the last 10 000 single writes
        self.writes: deque[tuple[float, int, int, bytes, int]] = deque(maxlen=10_000)
        self.overload_at = dict(self.config.overload_at)
        self.silent_at = dict(self.config.silent_at)
        self.vanish_at = self.config.vanish_at
        self.drop_rate = self.config.drop_rate
        self.crc_rate = self.config.crc_rate

    @property
    def sim_time(self) -> float:
        """The emulator's clock [s]: physics steps taken times the step."""
        return self.steps * self.config.step

    @property
    def vanished(self) -> bool:
        return self.vanish_at is not None and self.sim_time >= self.vanish_at

    # ------------------------------------------------------------------ physics

    def advance_to(self, t: float) -> None:
        """Step the physics while a whole step fits before ``t`` [s]."""
        step = self.config.step
        while (self.steps + 1) * step <= t + 1e-12:
            self.step_physics()

    def step_physics(self) -> None:
        """One physics step: watchdogs, firmware loops, motor and joint dynamics, the
        present-value registers, then any fault that is due."""
        dt = self.config.step
        now = self.sim_time
        units = self.model.servo
        rad_per_tick, zero = units.rad_per_tick, units.zero_tick
        per_unit = units.rad_s_per_velocity_unit
        q, v = self.physics.q.tolist(), self.physics.v.tolist()
        u = [0.0] * 5
        torque = [False] * 5
        limit = list(self.physics.stall)
        kt = self._kt
        for k, s in enumerate(self._servo_list):
            on, pwm, cap = s.step(q[k] / rad_per_tick + zero, v[k] / per_unit, dt, now)
            if on:
                torque[k] = True
                u[k] = pwm / PWM_MAX
                if cap is not None:
                    limit[k] = cap * self._amps_per_unit * kt[k]
        self.physics.step(dt, u, torque, limit, now)
        self.steps += 1
        q, v = self.physics.q.tolist(), self.physics.v.tolist()
        if self.truth is not None:
            self.truth.append((self.sim_time, *q[: len(self.model.joints)]))
        tau = self.physics.motor_torque
        noise = (_NO_NOISE if self._noise_rng is None
                 else (self._noise_rng.standard_normal(5) * self._noise).tolist())
        for k, s in enumerate(self._servo_list):
            s.show_present(abs(v[k]) > per_unit * s.moving_threshold, round(u[k] * PWM_MAX),
                           round(tau[k] / kt[k] / self._amps_per_unit), round(v[k] / per_unit),
                           round(q[k] / rad_per_tick + zero + noise[k]))
        now = self.sim_time
        if self.overload_at:
            for i, t in list(self.overload_at.items()):
                if now >= t:
                    self.servos[i].raise_fault(ct.HW_OVERLOAD)
                    del self.overload_at[i]
        if self.silent_at:
            for i, t in list(self.silent_at.items()):
                if now >= t:
                    self.servos[i].silent = True

    def reboot(self, dxl_id: int) -> None:
        self.servos[dxl_id].reboot()
        self.physics.v[self.ids.index(dxl_id)] = 0.0

    # ------------------------------------------------------------------ control API

    def command(self, cmd: tuple):
        """The test and task API, also used over the process's control socket.

        ``("state",)``, ``("sync_writes",)``, ``("writes",)``, ``("truth",)`` (with
        ``record_truth``: ``t`` (n,) and the joints' true ``q`` (n, 4) after each step);
        faults: ``("overload", id, after [s])``, ``("silent", id, after)``,
        ``("late", id, delay [s])`` (its next reply), ``("vanish", after)``, ``("drop_rate", p)``, ``("crc_rate", p)``; the world:
        ``("physics",)`` (the objects' poses, where the pen touched the board, the buzzer
        loop against the wire: observations only), ``("set_q", q)``,
        ``("set_register", id, name, value)``, ``("push", force [N] (3,), after [s], for [s])``
        (a hand on the tip).
        """
        kind = cmd[0]
        if kind == "state":
            return {"t": self.sim_time, "q": self.physics.q.copy(), "v": self.physics.v.copy(),
                    "torque": [self.servos[i].torque_on for i in self.ids],
                    "hardware_error": {i: self.servos[i].get("hardware_error_status") for i in self.ids},
                    "watchdog": {i: self.servos[i].get("bus_watchdog") for i in self.ids},
                    "register": {i: bytes(self.servos[i].table) for i in self.ids}}
        if kind == "truth":  # the joints' true angles, if the config records them
            if self.truth is None:
                raise ValueError("the emulator does not record the true angles (record_truth)")
            rows = np.array(self.truth).reshape(-1, 1 + len(self.model.joints))
            return {"t": rows[:, 0], "q": rows[:, 1:]}
        if kind == "sync_writes":
            return list(self.sync_writes)
        if kind == "writes":
            return list(self.writes)
        if kind == "physics":  # what a camera and the wire's buzzer would tell
            ph = self.physics
            return {"t": self.sim_time, "objects": ph.object_poses(),
                    "pen_contacts": list(ph.pen_contacts), "buzzes": ph.buzzes,
                    "loop_wire_min_distance": ph.loop_wire_min, "contacts": ph.contacts(),
                    "wire_points": (None if ph.wire_points is None else ph.wire_points.tolist()),
                    "wire_threaded": (None if ph.wire_threaded is None else ph.wire_threaded.tolist())}
        if kind == "overload":
            self.overload_at[cmd[1]] = self.sim_time + cmd[2]
        elif kind == "silent":
            self.silent_at[cmd[1]] = self.sim_time + cmd[2]
        elif kind == "late":
            self.servos[cmd[1]].late = float(cmd[2])
        elif kind == "vanish":
            self.vanish_at = self.sim_time + cmd[1]
        elif kind == "drop_rate":
            self.drop_rate = float(cmd[1])
        elif kind == "crc_rate":
            self.crc_rate = float(cmd[1])
        elif kind == "set_q":
            self.physics.set_joints(cmd[1])
        elif kind == "push":  # (force (3,) [N] in the base frame, after [s], for [s]): a hand
            start = self.sim_time + float(cmd[2])
            self.physics.push(cmd[1], start, start + float(cmd[3]))
        elif kind == "set_register":  # (id, name, value): as a technician would, with a tool
            self.servos[cmd[1]].set(cmd[2], cmd[3])
        else:
            raise ValueError(f"unknown emulator command {kind!r}")
        return True

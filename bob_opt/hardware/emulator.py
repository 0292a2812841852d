"""The emulated arm: five XM430-W350 servos speaking protocol 2.0 on a pseudo-terminal.

The unmodified dynamixel-sdk opens the pseudo-terminal's path just like /dev/ttyUSB0.
The emulator runs in its own process (:mod:`.emulator_process`, or ``bob emulator`` in
the foreground) and serves:

* **protocol**: ping, read, write, sync read, sync write, reboot (and broadcast ping),
  byte-exact framing with CRC-16 and byte stuffing, the status error codes;
* **control table**: the XM430-W350 registers (:mod:`.control_table`), EEPROM writes
  refused while torque is on, operating modes, limits, Hardware Error Status, Shutdown,
  Bus Watchdog, Status Return Level, Return Delay Time;
* **timing**: every reply is written when its last byte would have arrived at the
  configured baud (10 bits per byte), after the instruction's own wire time and the
  Return Delay Time; sync-read replies follow one another as on a real bus;
* **physics**: :mod:`.physics` on a fixed 1 ms step against the wall clock;
* **faults**: packet drops, CRC corruption, a servo raising overload at time t (Hardware
  Error Status bit 5, torque off, alert bit on every reply), a servo going silent, the
  whole port vanishing. Set in :class:`EmulatorConfig` or through the test API.
"""

from __future__ import annotations

import logging
import math
import os
import random
import select
import time
import tty
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from bob_opt.hardware import control_table as ct
from bob_opt.hardware import protocol as p
from bob_opt.hardware.emulated_servo import Servo
from bob_opt.hardware.physics import PWM_MAX, ArmPhysics
from bob_opt.model.arm_model import ArmModel, default_model

log = logging.getLogger(__name__)

#: Velocity-loop integration rate of the emulated firmware [1/s].
FIRMWARE_TICKS_PER_S = 8000.0

#: The arm's resting pose at power-up [rad]: folded, as the OpenMANIPULATOR-X stands.
REST_POSE = (0.0, -1.05, 0.35, 0.70)


@dataclass(frozen=True)
class EmulatorConfig:
    """Emulated arm settings.

    Attributes:
        baud: Bus speed [bit/s] used for the timing model.
        q0: Initial joint positions [rad] (4,); the gripper starts open.
        gravity, friction: Physics switches.
        step: Physics step [s].
        drop_rate: Probability that a servo does not reply to an instruction.
        crc_rate: Probability that a reply's CRC is corrupted.
        overload_at: {servo id: emulator time [s]} when the servo raises overload.
        silent_at: {servo id: time [s]} after which the servo never replies.
        vanish_at: Time [s] at which the whole port disappears.
        seed: Random seed for the fault draws.
        adapter_latency: Delay [s] from a reply's last byte on the bus to the host, as a
            USB serial adapter adds (an FTDI latency timer set to 1 ms gives ~1 ms);
            0 models the wire alone.
    """

    baud: int = 1_000_000
    q0: tuple[float, ...] = REST_POSE
    gravity: bool = True
    friction: bool = True
    step: float = 0.001
    drop_rate: float = 0.0
    crc_rate: float = 0.0
    overload_at: dict = field(default_factory=dict)
    silent_at: dict = field(default_factory=dict)
    vanish_at: float | None = None
    seed: int = 0
    adapter_latency: float = 0.0


class EmulatedArm:
    """The bus and physics of five servos, driven by :meth:`serve` on a file descriptor."""

    def __init__(self, config: EmulatorConfig | None = None, model: ArmModel | None = None) -> None:
        self.config = config or EmulatorConfig()
        self.model = model or default_model()
        self.ids = [j.servo_id for j in self.model.joints] + [self.model.gripper.servo_id]
        self.servos = {i: Servo(i) for i in self.ids}
        self._servo_list = [self.servos[i] for i in self.ids]  # in physics order
        g = self.model.gripper
        q0 = list(self.config.q0) + [g.open_position]
        self.physics = ArmPhysics(self.model, q0, gravity=self.config.gravity,
                                  friction=self.config.friction)
        units = self.model.servo
        for k, i in enumerate(self.ids):
            s = self.servos[i]
            s.set("present_position", int(units.ticks_from_rad(q0[k])))
            s.set("goal_position", int(units.ticks_from_rad(q0[k])))
        self.rng = random.Random(self.config.seed)
        self.parser = p.PacketParser()
        self.sim_time = 0.0
        self.bus_free = 0.0  # when the last scheduled byte has crossed the bus [s]
        self.lateness: deque[float] = deque(maxlen=20_000)  # reply write - when it was due [s]
        # (t, address, length, {id: value}), the last 100 000 sync writes
        self.sync_writes: deque[tuple[float, int, int, dict]] = deque(maxlen=100_000)
        self.overload_at = dict(self.config.overload_at)
        self.silent_at = dict(self.config.silent_at)
        self.vanish_at = self.config.vanish_at
        self.drop_rate = self.config.drop_rate
        self.crc_rate = self.config.crc_rate

    # ------------------------------------------------------------------ physics

    def step_physics(self) -> None:
        dt = self.config.step
        units = self.model.servo
        rad_per_tick, zero = units.rad_per_tick, units.zero_tick
        per_unit = units.rad_s_per_velocity_unit
        u = [0.0] * 5
        torque = [False] * 5
        servos = self._servo_list
        for k, s in enumerate(servos):
            self._watchdog(s)
            torque[k] = s.torque_on
            if torque[k]:
                u[k] = self._firmware(s, k, dt) / PWM_MAX
        self.physics.step(dt, u, torque)
        self.sim_time += dt
        q, v = self.physics.q.tolist(), self.physics.v.tolist()
        for k, s in enumerate(servos):
            s.set("present_position", round(q[k] / rad_per_tick + zero))
            s.set("present_velocity", round(v[k] / per_unit))
            s.set("present_pwm", round(u[k] * PWM_MAX))
            s.set("moving", abs(v[k]) > per_unit * s.get("moving_threshold"))
        if self.overload_at:
            for i, t in list(self.overload_at.items()):
                if self.sim_time >= t:
                    self.servos[i].raise_fault(ct.HW_OVERLOAD)
                    del self.overload_at[i]
        if self.silent_at:
            for i, t in list(self.silent_at.items()):
                if self.sim_time >= t:
                    self.servos[i].silent = True

    def _watchdog(self, s: Servo) -> None:
        wd = s.get("bus_watchdog")
        if 0 < wd < 255 and s.torque_on and self.sim_time - s.last_packet > wd * ct.WATCHDOG_UNIT:
            s.set("goal_velocity", 0)
            s.set("bus_watchdog", 255)

    def _firmware(self, s: Servo, k: int, dt: float) -> float:
        """PWM [-885, 885] from the servo's own controller."""
        units = self.model.servo
        mode = s.get("operating_mode")
        limit = s.get("pwm_limit")
        v_units = float(self.physics.v[k]) / units.rad_s_per_velocity_unit
        if mode == ct.MODE_VELOCITY:
            err = s.get("goal_velocity") - v_units
            # The integral accumulates once per firmware tick, taken as 125 us: with the
            # default gains that gives the ~25 ms velocity step response of a real servo.
            s.integral += err * dt * FIRMWARE_TICKS_PER_S
            ki = s.get("velocity_i_gain") / 65536.0
            i_max = limit / max(ki, 1e-9)
            s.integral = max(-i_max, min(i_max, s.integral))
            pwm = s.get("velocity_p_gain") / 128.0 * err + ki * s.integral
        elif mode in (ct.MODE_POSITION, ct.MODE_CURRENT_POSITION, ct.MODE_EXTENDED_POSITION):
            goal = float(s.get("goal_position"))
            target = self._profile(s, goal, dt)
            pos = float(self.physics.q[k]) / units.rad_per_tick + units.zero_tick
            err = target - pos
            s.integral += err * dt * 1000.0
            pwm = (s.get("position_p_gain") / 128.0 * err
                   + s.get("position_i_gain") / 65536.0 * s.integral
                   - s.get("position_d_gain") / 16.0 * v_units)
        else:
            pwm = 0.0
        return max(-limit, min(limit, pwm))

    def _profile(self, s: Servo, goal: float, dt: float) -> float:
        """Trapezoidal profile towards ``goal`` [ticks] (Profile Velocity/Acceleration;
        0 means a step)."""
        v_max = s.get("profile_velocity") * 0.229 * 4096 / 60.0  # ticks/s
        a_max = s.get("profile_acceleration") * 214.577 * 4096 / 3600.0  # ticks/s^2
        if s.profile_pos is None:
            s.profile_pos = s.get("present_position") * 1.0
        if v_max <= 0:
            s.profile_pos, s.profile_vel = goal, 0.0
            return goal
        dist = goal - s.profile_pos
        a = a_max if a_max > 0 else 1e9
        stop = s.profile_vel**2 / (2 * a)
        want = math.copysign(v_max, dist) if abs(dist) > stop else 0.0
        dv = max(-a * dt, min(a * dt, want - s.profile_vel))
        s.profile_vel += dv
        s.profile_pos += s.profile_vel * dt
        if (goal - s.profile_pos) * dist <= 0:
            s.profile_pos, s.profile_vel = goal, 0.0
        return s.profile_pos

    # ------------------------------------------------------------------ protocol

    def wire_time(self, n_bytes: int) -> float:
        return n_bytes * 10.0 / self.config.baud

    def handle(self, data: bytes, t_rx: float) -> list[tuple[float, bytes]]:
        """Replies to the packets in ``data`` received at ``t_rx``, each with the time
        its last byte would arrive."""
        out = []
        t = max(t_rx, self.bus_free)  # the bus may still carry earlier packets
        for dxl_id, instruction, params in self.parser.feed(data):
            n_in = 10 + len(params) + 2 if instruction is not None else 12
            t += self.wire_time(n_in)
            for reply_id, packet in self._dispatch(dxl_id, instruction, params):
                s = self.servos[reply_id]
                if s.silent or self.rng.random() < self.drop_rate:
                    continue
                if self.rng.random() < self.crc_rate:
                    packet = packet[:-1] + bytes([packet[-1] ^ 0x5A])
                t += s.get("return_delay_time") * ct.RETURN_DELAY_UNIT + self.wire_time(len(packet))
                out.append((t + self.config.adapter_latency, packet))
        self.bus_free = t
        return out

    def _dispatch(self, dxl_id: int, instruction: int | None, params: bytes):
        now = self.sim_time
        targets = self.ids if dxl_id == p.BROADCAST_ID else ([dxl_id] if dxl_id in self.servos else [])
        if instruction is None:  # CRC error: the addressed servo says so
            return [(i, p.status_packet(i, self.servos[i].error_byte(p.ERR_CRC))) for i in targets
                    if dxl_id != p.BROADCAST_ID]
        if instruction in (p.SYNC_READ, p.SYNC_WRITE, p.BULK_READ):
            return self._group(instruction, params, now)
        replies = []
        for i in targets:
            s = self.servos[i]
            s.last_packet = now
            level = s.get("status_return_level")
            if instruction == p.PING:
                replies.append((i, p.status_packet(i, s.error_byte(), p.le(ct.MODEL_NUMBER, 2)
                                                   + bytes([s.get("firmware_version")]))))
                continue
            if dxl_id == p.BROADCAST_ID:
                continue  # only ping answers a broadcast
            if instruction == p.READ:
                if len(params) != 4:
                    code, body = p.ERR_DATA_LENGTH, b""
                else:
                    addr, length = p.from_le(params[:2]), p.from_le(params[2:])
                    if addr + length > ct.TABLE_SIZE or length == 0:
                        code, body = p.ERR_DATA_RANGE, b""
                    else:
                        code, body = 0, bytes(s.table[addr:addr + length])
                if level >= 1:
                    replies.append((i, p.status_packet(i, s.error_byte(code), body)))
            elif instruction == p.WRITE:
                code = p.ERR_DATA_LENGTH if len(params) < 3 else s.write(p.from_le(params[:2]), params[2:])
                if level >= 2:
                    replies.append((i, p.status_packet(i, s.error_byte(code))))
            elif instruction == p.REBOOT:
                if level >= 2:
                    replies.append((i, p.status_packet(i, s.error_byte())))
                s.reboot()
                k = self.ids.index(i)
                self.physics.v[k] = 0.0
            else:
                replies.append((i, p.status_packet(i, s.error_byte(p.ERR_INSTRUCTION))))
        return replies

    def _group(self, instruction: int, params: bytes, now: float):
        if instruction == p.SYNC_READ:
            if len(params) < 5:
                return []
            addr, length = p.from_le(params[:2]), p.from_le(params[2:4])
            replies = []
            for i in params[4:]:
                if i in self.servos:
                    s = self.servos[i]
                    s.last_packet = now
                    replies.append((i, p.status_packet(i, s.error_byte(), bytes(s.table[addr:addr + length]))))
            return replies
        if instruction == p.SYNC_WRITE:
            if len(params) < 4:
                return []
            addr, length = p.from_le(params[:2]), p.from_le(params[2:4])
            values = {}
            body = params[4:]
            for k in range(0, len(body) - length, length + 1):
                i, data = body[k], body[k + 1:k + 1 + length]
                if i in self.servos:
                    s = self.servos[i]
                    s.last_packet = now
                    if s.write(addr, data) == 0 and length == 4:
                        values[i] = p.from_le(data, signed=True)
            self.sync_writes.append((now, addr, length, values))
            return []
        # bulk read: (id, addr, len) triples
        replies = []
        for k in range(0, len(params) - 4, 5):
            i, addr, length = params[k], p.from_le(params[k + 1:k + 3]), p.from_le(params[k + 3:k + 5])
            if i in self.servos:
                s = self.servos[i]
                s.last_packet = now
                replies.append((i, p.status_packet(i, s.error_byte(), bytes(s.table[addr:addr + length]))))
        return replies

    # ------------------------------------------------------------------ control API

    def command(self, cmd: tuple):
        """The test and task API, also used over the process pipe."""
        kind = cmd[0]
        if kind == "state":
            return {"t": self.sim_time, "q": self.physics.q.copy(), "v": self.physics.v.copy(),
                    "torque": [self.servos[i].torque_on for i in self.ids],
                    "hardware_error": {i: self.servos[i].get("hardware_error_status") for i in self.ids},
                    "watchdog": {i: self.servos[i].get("bus_watchdog") for i in self.ids},
                    "register": {i: bytes(self.servos[i].table) for i in self.ids}}
        if kind == "sync_writes":
            return list(self.sync_writes)
        if kind == "lateness":
            late = np.array(self.lateness) if self.lateness else np.zeros(1)
            return {"median": float(np.median(late)), "p95": float(np.percentile(late, 95)),
                    "n": len(self.lateness)}
        if kind == "overload":
            self.overload_at[cmd[1]] = self.sim_time + cmd[2]
        elif kind == "silent":
            self.silent_at[cmd[1]] = self.sim_time + cmd[2]
        elif kind == "vanish":
            self.vanish_at = self.sim_time + cmd[1]
        elif kind == "drop_rate":
            self.drop_rate = float(cmd[1])
        elif kind == "crc_rate":
            self.crc_rate = float(cmd[1])
        elif kind == "object":  # (width [m] or None, mass [kg])
            width, mass = cmd[1], cmd[2]
            g = self.model.gripper
            self.physics.object_stop = None if width is None else g.position_for_opening(width)
            self.physics.held_mass = float(mass)
        elif kind == "set_q":
            self.physics.q[:4] = cmd[1]
            self.physics.v[:] = 0.0
        else:
            raise ValueError(f"unknown emulator command {kind!r}")
        return True

    # ------------------------------------------------------------------ serving

    def serve(self, fd: int, conn=None, stop_after: float | None = None) -> None:
        """Serve the bus on ``fd`` (a pty master) until stopped (or the port vanishes).

        Timing: the replies to an instruction are due at its arrival plus the wire times
        (:meth:`handle`); the arrival is when the emulator saw the bytes, never earlier,
        so the pseudo-terminal's own delivery delay (tens of microseconds each way) is
        charged to the host, as an adapter's would be.

        Scheduling: the emulator is one Python process, blind to the port while it steps
        the physics. So physics steps go where they cannot delay a packet: while the
        host waits for replies (protocol 2.0 is half duplex; the host sends nothing
        then), in the room before the next reply is due. With no reply pending the host
        may send at any moment: the port is polled for ``watch`` after each reply (a
        host mid-cycle answers within that, and a sleeping reader wakes late), then
        watched in ``select``. Whatever the traffic, the physics steps once it has
        fallen ``max_lag`` behind the wall clock, so its state is at most that old.
        """
        t0 = time.perf_counter()
        clock = time.perf_counter
        pending: list[tuple[float, bytes]] = []  # (due, packet)
        step = self.config.step
        spin = 0.0003  # replies due sooner than this are waited for by spinning
        watch = 0.001  # the port is polled for this long after each reply
        max_lag = 4 * step
        step_cost = 2e-4  # running estimate of one physics step's duration [s]
        room = 1.5 * step_cost + 5e-5  # time before a reply's due time that a step needs
        last_reply = -1.0
        while True:
            now = clock() - t0
            # Replies first, on time: spin for the last fraction of a millisecond.
            while pending and pending[0][0] - now < spin:
                due, packet = pending[0]
                if self.sim_time + step <= now and due - now > room:
                    break  # a physics step fits first
                while clock() - t0 < due:
                    pass
                pending.pop(0)
                self.lateness.append(clock() - t0 - due)
                try:
                    os.write(fd, packet)
                except OSError:
                    return
                now = last_reply = clock() - t0
            while self.sim_time + step <= now:
                if now - self.sim_time < max_lag:
                    if not pending:
                        break  # keep watching the port
                    if pending[0][0] - now < room:
                        break  # no room before the next reply
                began = clock()
                self.step_physics()
                took = clock() - began
                step_cost = 0.9 * step_cost + 0.1 * took if took < 4 * step_cost else step_cost
                room = 1.5 * step_cost + 5e-5
                now = clock() - t0
            if self.vanish_at is not None and self.sim_time >= self.vanish_at:
                log.info("emulator: the port vanishes")
                os.close(fd)
                return
            if conn is not None and conn.poll():
                cmd = conn.recv()
                if cmd[0] == "stop":
                    conn.send(True)
                    return
                try:
                    conn.send(self.command(cmd))
                except Exception as exc:  # report API misuse to the caller
                    conn.send(exc)
            if stop_after is not None and now > stop_after:
                return
            if pending:
                next_event = min(pending[0][0] - spin, max(self.sim_time + step, now))
            elif now - last_reply < watch:
                next_event = now  # poll
            else:
                next_event = self.sim_time + max_lag
            timeout = max(0.0, next_event - (clock() - t0))
            if timeout <= 0.0:
                os.sched_yield()  # polling: let the kernel's pty work run on this core
            before = clock() - t0
            ready, _, _ = select.select([fd], [], [], min(timeout, 0.001))
            after = clock() - t0
            if ready:
                try:
                    data = os.read(fd, 4096)
                except OSError:
                    return
                if data:
                    # Arrival: when select woke for the bytes, or, if they were already
                    # waiting, when select was entered -- never earlier than they were.
                    arrival = after if after - before > 1e-5 else before
                    pending.extend(self.handle(data, arrival))
                    pending.sort(key=lambda item: item[0])


def open_pty() -> tuple[int, int, str]:
    """A raw pseudo-terminal pair: (master fd, slave fd, slave path)."""
    master, slave = os.openpty()
    tty.setraw(slave)
    tty.setraw(master)
    return master, slave, os.ttyname(slave)

"""The emulated bus: instruction packets in, status packets out, each at its time.

Timing, as on a half-duplex RS-485 bus at the configured baud (10 bits per byte): an
instruction's first byte goes on the bus at ``t_start`` (never before the bus is free);
the servos act on it when its last byte is in; each reply follows the Return Delay Time
and the reply before it, and reaches the host ``adapter_latency`` after its last byte.

Instructions: ping, read, write, sync read, Fast Sync Read, sync write, bulk read,
reboot, and the broadcast ping; a bad CRC is answered with the CRC error; an unknown instruction with
the instruction error. Faults on the replies: drops, CRC corruption, a silent servo, a
late servo (its next reply delayed, holding the line).
"""

from __future__ import annotations

from typing import Callable

from bob_opt.emulator.arm import EmulatedArm
from bob_opt.hardware import control_table as ct
from bob_opt.hardware import protocol as p


class Dispatcher:
    """Answers the packets of one byte stream for ``arm``."""

    def __init__(self, arm: EmulatedArm) -> None:
        self.arm = arm
        self.parser = p.PacketParser()
        self.byte_time = 10.0 / arm.config.baud  # [s] per byte on the wire
        self.bus_free = 0.0  # when the last scheduled byte has crossed the bus [s]
        model = arm.model
        self._model_number = p.le(model.servo.model_number, 2)

    def handle(self, packet: p.Packet, t_start: float,
               before: Callable[[float], None] | None = None) -> tuple[float, list[tuple[float, bytes]]]:
        """Answer ``packet``, whose first byte is sent at ``t_start`` [s].

        ``before(t_in)`` runs when the packet's last byte is in, before the servos act
        on it (the simulated scheduler advances the physics there).

        Returns:
            (t_in, replies): when the packet was in, and each reply with the time its
            last byte reaches the host.
        """
        arm = self.arm
        t = max(t_start, self.bus_free) + packet.size * self.byte_time
        t_in = t
        if before is not None:
            before(t_in)
        out = []
        if packet.instruction == p.FAST_SYNC_READ:
            reply, delay = self._fast_sync_read(packet.params, t_in)
            if reply is not None:
                t += delay + len(reply) * self.byte_time
                out.append((t + arm.config.adapter_latency, reply))
            self.bus_free = t
            return t_in, out
        for reply_id, reply in self._answer(packet, t_in):
            s = arm.servos[reply_id]
            if s.silent or arm.rng.random() < arm.drop_rate:
                continue
            if arm.rng.random() < arm.crc_rate:
                reply = reply[:-1] + bytes([reply[-1] ^ 0x5A])
            t += (s.get("return_delay_time") * ct.RETURN_DELAY_UNIT + len(reply) * self.byte_time
                  + s.late)
            s.late = 0.0
            out.append((t + arm.config.adapter_latency, reply))
        self.bus_free = t
        return t_in, out

    # ------------------------------------------------------------------ instructions

    def _fast_sync_read(self, params: bytes, now: float) -> tuple[bytes | None, float]:
        """One packet for all the servos asked (None when any of them does not answer:
        the chain of parts breaks), and the delay before it: the servos' Return Delay
        Times and late faults."""
        arm = self.arm
        if len(params) < 5:
            return None, 0.0
        addr, length = p.from_le(params[:2]), p.from_le(params[2:4])
        parts, delay, answered = [], 0.0, True
        for i in params[4:]:
            s = arm.servos.get(i)
            if s is None:
                continue
            s.last_packet = now
            if s.silent or arm.rng.random() < arm.drop_rate:
                answered = False
            delay += s.get("return_delay_time") * ct.RETURN_DELAY_UNIT + s.late
            s.late = 0.0
            parts.append((s.error_byte(), i, bytes(s.table[addr:addr + length])))
        if not answered or not parts:
            return None, delay
        reply = p.fast_status_packet(parts)
        if arm.rng.random() < arm.crc_rate:
            reply = reply[:-1] + bytes([reply[-1] ^ 0x5A])
        return reply, delay

    def _answer(self, packet: p.Packet, now: float) -> list[tuple[int, bytes]]:
        arm = self.arm
        dxl_id, instruction, params = packet.id, packet.instruction, packet.params
        servos = arm.servos
        targets = arm.ids if dxl_id == p.BROADCAST_ID else ([dxl_id] if dxl_id in servos else [])
        if instruction is None:  # CRC error: the addressed servo says so
            return [(i, p.status_packet(i, servos[i].error_byte(p.ERR_CRC))) for i in targets
                    if dxl_id != p.BROADCAST_ID]
        if instruction in (p.SYNC_READ, p.SYNC_WRITE, p.BULK_READ):
            return self._group(instruction, params, now)
        replies = []
        for i in targets:
            s = servos[i]
            s.last_packet = now
            level = s.get("status_return_level")
            if instruction == p.PING:
                replies.append((i, p.status_packet(i, s.error_byte(), self._model_number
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
                if len(params) >= 3:
                    arm.writes.append((now, i, p.from_le(params[:2]), bytes(params[2:]), code))
                if level >= 2:
                    replies.append((i, p.status_packet(i, s.error_byte(code))))
            elif instruction == p.REBOOT:
                if level >= 2:
                    replies.append((i, p.status_packet(i, s.error_byte())))
                arm.reboot(i)
            else:
                replies.append((i, p.status_packet(i, s.error_byte(p.ERR_INSTRUCTION))))
        return replies

    def _group(self, instruction: int, params: bytes, now: float) -> list[tuple[int, bytes]]:
        servos = self.arm.servos
        if instruction == p.SYNC_READ:
            if len(params) < 5:
                return []
            addr, length = p.from_le(params[:2]), p.from_le(params[2:4])
            replies = []
            for i in params[4:]:
                if i in servos:
                    s = servos[i]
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
                if i in servos:
                    s = servos[i]
                    s.last_packet = now
                    if s.write(addr, data) == 0 and length in (1, 2, 4):
                        values[i] = p.from_le(data, signed=True)
            self.arm.sync_writes.append((now, addr, length, values))
            return []
        # bulk read: (id, addr, len) triples
        replies = []
        for k in range(0, len(params) - 4, 5):
            i, addr, length = params[k], p.from_le(params[k + 1:k + 3]), p.from_le(params[k + 3:k + 5])
            if i in servos:
                s = servos[i]
                s.last_packet = now
                replies.append((i, p.status_packet(i, s.error_byte(), bytes(s.table[addr:addr + length]))))
        return replies

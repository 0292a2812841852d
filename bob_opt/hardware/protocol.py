"""Dynamixel protocol 2.0 framing: CRC-16, byte stuffing, instruction and error codes.

The host side uses dynamixel-sdk itself; this module is for the emulated arm, which
must speak the protocol byte-exactly (and for tests that look at raw packets).

Packet: FF FF FD 00 | ID | LEN_L LEN_H | INSTRUCTION | PARAMETERS... | CRC_L CRC_H,
LEN = number of bytes after LEN_H (instruction + parameters + CRC). In everything after
the header, any FF FF FD is stuffed to FF FF FD FD; the CRC covers the stuffed packet.
"""

from __future__ import annotations

import struct
from typing import Callable, NamedTuple

HEADER = bytes([0xFF, 0xFF, 0xFD, 0x00])
BROADCAST_ID = 0xFE

PING, READ, WRITE, REG_WRITE, ACTION, FACTORY_RESET, REBOOT, CLEAR = (
    0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x08, 0x10)
STATUS, SYNC_READ, SYNC_WRITE, BULK_READ, BULK_WRITE = 0x55, 0x82, 0x83, 0x92, 0x93
FAST_SYNC_READ = 0x8A

# Status packet error byte
ERR_RESULT_FAIL, ERR_INSTRUCTION, ERR_CRC, ERR_DATA_RANGE = 0x01, 0x02, 0x03, 0x04
ERR_DATA_LENGTH, ERR_DATA_LIMIT, ERR_ACCESS = 0x05, 0x06, 0x07
ALERT = 0x80

_CRC_TABLE = []
for _i in range(256):
    _crc = _i << 8
    for _ in range(8):
        _crc = ((_crc << 1) ^ 0x8005) if _crc & 0x8000 else (_crc << 1)
    _CRC_TABLE.append(_crc & 0xFFFF)

_crc_table16: list[int] = []  # the CRC of every two-byte word (built on first use)
_words: dict[int, Callable[[bytes], tuple[int, ...]]] = {}  # big-endian word unpackers


def _table16() -> list[int]:
    """The CRC register after the word ``w`` (two bytes, big-endian) from 0: with it the
    register takes a word at a time, ``crc = T[crc ^ w]`` (a CRC is linear, and a 16-bit
    register shifts a 16-bit word out whole)."""
    import numpy as np

    t8 = np.array(_CRC_TABLE, dtype=np.int64)
    w = np.arange(1 << 16)
    first = t8[w >> 8]
    _crc_table16[:] = (((first << 8) & 0xFFFF) ^ t8[((first >> 8) ^ w) & 0xFF]).tolist()
    return _crc_table16


def crc16(data, crc: int = 0) -> int:
    """CRC-16 (polynomial 0x8005, as the e-Manual and dynamixel-sdk compute it) of the
    bytes ``data`` (bytes, or a list of ints), continuing from ``crc``. Two bytes a
    step, both the host and the emulator taking six per control cycle."""
    if type(data) is not bytes:
        data = bytes(data)
    n = len(data) >> 1
    words = _words.get(n)
    if words is None:
        words = _words[n] = struct.Struct(f">{n}H").unpack_from
    table = _crc_table16 or _table16()
    for w in words(data):
        crc = table[crc ^ w]
    if len(data) & 1:
        crc = ((crc << 8) ^ _CRC_TABLE[((crc >> 8) ^ data[-1]) & 0xFF]) & 0xFFFF
    return crc


_STUFF = bytes([0xFF, 0xFF, 0xFD])


def stuff(body: bytes) -> bytes:
    """Insert 0xFD after every FF FF FD in ``body`` (instruction and parameters)."""
    if _STUFF not in body:
        return bytes(body)  # the usual case, found in C
    out = bytearray()
    for i, b in enumerate(body):
        out.append(b)
        if b == 0xFD and i >= 2 and body[i - 1] == 0xFF and body[i - 2] == 0xFF:
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    """Remove the stuffing :func:`stuff` inserted."""
    if _STUFF not in body:
        return bytes(body)
    out = bytearray()
    i = 0
    while i < len(body):
        b = body[i]
        out.append(b)
        if (b == 0xFD and i >= 2 and body[i - 1] == 0xFF and body[i - 2] == 0xFF
                and i + 1 < len(body) and body[i + 1] == 0xFD):
            i += 1  # skip the stuffed 0xFD
        i += 1
    return bytes(out)


_FRAME = struct.Struct("<4sBH")  # header, ID, length
_CRC = struct.Struct("<H")


def build_packet(dxl_id: int, instruction: int, params: bytes = b"") -> bytes:
    """A complete packet: header, ID, length, instruction, stuffed parameters, CRC."""
    body = bytes((instruction,)) + bytes(params)
    if 0xFD in body:  # (stuffing needs one)
        body = stuff(body)
    packet = _FRAME.pack(HEADER, dxl_id, len(body) + 2) + body
    return packet + _CRC.pack(crc16(packet))


def status_packet(dxl_id: int, error: int, params: bytes = b"") -> bytes:
    return build_packet(dxl_id, STATUS, bytes((error,)) + bytes(params))


def fast_status_packet(parts: list[tuple[int, int, bytes]]) -> bytes:
    """The one status packet that answers a Fast Sync Read: for each servo, in order,
    (error, id, data); each part but the last ends with the CRC of the packet so far,
    the last with the packet's CRC. Not stuffed (dynamixel-sdk does not unstuff it).

    Layout: FF FF FD 00 | FE | LEN_L LEN_H | 55 | ERR_1 ID_1 DATA_1 CRC_1 | ... |
    ERR_n ID_n DATA_n | CRC."""
    size = sum(2 + len(data) + 2 for _, _, data in parts)  # the last CRC is the packet's
    length = 1 + size
    packet = bytearray(HEADER + bytes([BROADCAST_ID, length & 0xFF, length >> 8, STATUS]))
    for k, (error, dxl_id, data) in enumerate(parts):
        packet += bytes([error, dxl_id]) + bytes(data)
        if k < len(parts) - 1:
            crc = crc16(packet)
            packet += bytes([crc & 0xFF, crc >> 8])
    crc = crc16(packet)
    return bytes(packet + bytes([crc & 0xFF, crc >> 8]))


class Packet(NamedTuple):
    """One instruction packet as the parser found it.

    Attributes:
        start: Offset of its first byte in the stream fed to the parser.
        size: Its length on the wire [bytes], stuffing included.
        id: Servo ID (or :data:`BROADCAST_ID`).
        instruction: Instruction code, or None for a packet with a bad CRC.
        params: Parameters, unstuffed (empty for a bad CRC).
    """

    start: int
    size: int
    id: int
    instruction: int | None
    params: bytes


class PacketParser:
    """Incremental parser: feed bytes, get complete packets.

    A packet with a bad CRC is reported with ``instruction=None`` so the caller can
    answer with a CRC error; garbage before a header is skipped.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self._offset = 0  # stream offset of _buf[0]

    def feed(self, data: bytes) -> list[tuple[int, int | None, bytes]]:
        """(id, instruction, params) of the packets completed by ``data``."""
        return [(pk.id, pk.instruction, pk.params) for pk in self.packets(data)]

    def packets(self, data: bytes) -> list[Packet]:
        """The :class:`Packet` s completed by ``data``, in stream order."""
        self._buf += data
        out: list[Packet] = []
        while True:
            start = self._buf.find(HEADER)
            if start < 0:
                self._drop(max(len(self._buf) - 3, 0))  # keep a possible partial header
                return out
            if start:
                self._drop(start)
            if len(self._buf) < 7:
                return out
            length = self._buf[5] | (self._buf[6] << 8)
            total = 7 + length
            if length < 3 or length > 1024:
                self._drop(4)
                continue
            if len(self._buf) < total:
                return out
            packet = bytes(self._buf[:total])
            offset = self._offset
            self._drop(total)
            dxl_id = packet[4]
            crc = packet[-2] | (packet[-1] << 8)
            if crc16(packet[:-2]) != crc:
                out.append(Packet(offset, total, dxl_id, None, b""))
                continue
            body = unstuff(packet[7:-2])
            out.append(Packet(offset, total, dxl_id, body[0], body[1:]))

    def _drop(self, n: int) -> None:
        del self._buf[:n]
        self._offset += n


def le(value: int, size: int) -> bytes:
    """``value`` as ``size`` little-endian bytes (two's complement when negative)."""
    return int(value & ((1 << (8 * size)) - 1)).to_bytes(size, "little")


def from_le(data: bytes, signed: bool = False) -> int:
    return int.from_bytes(data, "little", signed=signed)

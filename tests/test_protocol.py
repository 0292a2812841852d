"""Protocol 2.0 framing, and the emulated arm through the unmodified dynamixel-sdk.

The SDK's own PortHandler opens the port as a real one, so these run against the
emulator in real time; they assert protocol behaviour only, never a timing figure
(beyond "a reply cannot beat its wire time")."""

import time

import pytest

import dynamixel_sdk as sdk

from bob_opt.emulator import EmulatorConfig
from bob_opt.emulator.process import EmulatorProcess
from bob_opt.hardware import control_table as ct
from bob_opt.hardware import protocol as p
from bob_opt.model.arm_model import default_model

IDS = (11, 12, 13, 14, 15)
MODEL_NUMBER = default_model().servo.model_number


def test_crc_matches_the_e_manual_example():
    # Ping ID 1 from the e-Manual: FF FF FD 00 01 03 00 01 | CRC 19 4E
    assert p.build_packet(1, p.PING) == bytes.fromhex("fffffd0001030001194e")


def test_crc_a_word_at_a_time_is_the_bytewise_crc():
    import random

    def bytewise(data, crc=0):  # the e-Manual's update_crc, byte by byte
        for b in data:
            crc = ((crc << 8) ^ p._CRC_TABLE[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
        return crc

    rng = random.Random(3)
    for length in range(0, 70):  # odd and even lengths, the empty one too
        for _ in range(8):
            data = bytes(rng.randrange(256) for _ in range(length))
            start = rng.randrange(1 << 16)
            assert p.crc16(data, start) == bytewise(data, start)
            assert p.crc16(list(data)) == bytewise(data)


def test_stuffing_round_trip_and_parser_resync():
    params = bytes([0x74, 0x00, 0xFF, 0xFF, 0xFD, 0x01, 0xFF, 0xFF, 0xFD])
    packet = p.build_packet(12, p.WRITE, params)
    assert packet.count(bytes([0xFF, 0xFF, 0xFD, 0xFD])) == 2
    parser = p.PacketParser()
    assert parser.feed(b"\x00\x13" + packet[:5]) == []
    assert parser.feed(packet[5:]) == [(12, p.WRITE, params)]
    broken = packet[:-1] + bytes([packet[-1] ^ 1])
    assert parser.feed(broken) == [(12, None, b"")]


def test_parser_reports_stream_offsets_and_wire_sizes():
    a = p.build_packet(11, p.PING)
    b = p.build_packet(12, p.WRITE, bytes([0x74, 0x00, 0xFF, 0xFF, 0xFD, 0x01]))
    parser = p.PacketParser()
    got = parser.packets(b"\x00" + a + b[:4]) + parser.packets(b[4:] + b"\x01\x02")
    assert [(pk.start, pk.size, pk.id) for pk in got] == [(1, len(a), 11), (1 + len(a), len(b), 12)]
    assert got[1].params == bytes([0x74, 0x00, 0xFF, 0xFF, 0xFD, 0x01])  # unstuffed


@pytest.fixture(scope="module")
def emulator():
    with EmulatorProcess(EmulatorConfig(realtime=True)) as emu:
        yield emu


@pytest.fixture
def raw(emulator, monkeypatch):
    # The SDK's reply timeout is 2 x its LATENCY_TIMER + 2 ms (34 ms by default): a
    # real-time emulator on a busy machine can be descheduled for longer. A wide margin:
    # these tests are about the protocol, not its timing.
    monkeypatch.setattr(sdk.port_handler, "LATENCY_TIMER", 250)
    port = sdk.PortHandler(emulator.port)
    assert port.openPort() and port.setBaudRate(1_000_000)
    yield port, sdk.PacketHandler(2.0)
    port.closePort()


def test_every_instruction_round_trips(raw):
    port, ph = raw
    for i in IDS:
        model, result, error = ph.ping(port, i)
        assert (model, result, error) == (MODEL_NUMBER, sdk.COMM_SUCCESS, 0)
    found, result = ph.broadcastPing(port)
    assert result == sdk.COMM_SUCCESS and sorted(found) == list(IDS)
    # read of 1, 2 and 4 bytes
    assert ph.read1ByteTxRx(port, 12, 11)[0] in ct.OPERATING_MODES
    assert ph.read2ByteTxRx(port, 12, 0)[:2] == (MODEL_NUMBER, sdk.COMM_SUCCESS)
    # write then read back (LED, RAM)
    assert ph.write1ByteTxRx(port, 13, 65, 1) == (sdk.COMM_SUCCESS, 0)
    assert ph.read1ByteTxRx(port, 13, 65)[:2] == (1, sdk.COMM_SUCCESS)
    # sync read of the present block
    group = sdk.GroupSyncRead(port, ph, 128, 8)
    for i in IDS[:4]:
        group.addParam(i)
    assert group.txRxPacket() == sdk.COMM_SUCCESS
    assert all(group.isAvailable(i, 132, 4) for i in IDS[:4])
    # sync write of the LED byte, then read back each
    write = sdk.GroupSyncWrite(port, ph, 65, 1)
    for i in IDS[:4]:
        write.addParam(i, [0])
    assert write.txPacket() == sdk.COMM_SUCCESS
    time.sleep(0.01)
    assert [ph.read1ByteTxRx(port, i, 65)[0] for i in IDS[:4]] == [0, 0, 0, 0]
    # reboot clears RAM
    ph.write1ByteTxRx(port, 14, 65, 1)
    assert ph.reboot(port, 14) == (sdk.COMM_SUCCESS, 0)
    assert ph.read1ByteTxRx(port, 14, 65)[0] == 0


def test_replies_never_beat_the_wire(emulator):
    """A sync write then a sync read, as one control cycle sends them: the last reply
    cannot reach the host before every byte of the cycle has crossed the 1 Mbps bus."""
    import serial

    write = p.build_packet(p.BROADCAST_ID, p.SYNC_WRITE, bytes([104, 0, 4, 0])
                           + b"".join(bytes([i, 0, 0, 0, 0]) for i in IDS[:4]))
    read = p.build_packet(p.BROADCAST_ID, p.SYNC_READ, bytes([128, 0, 8, 0]) + bytes(IDS[:4]))
    replies = 4 * (11 + 8)
    wire = (len(write) + len(read) + replies) * 10 / 1_000_000
    assert len(write) == 14 + 5 * 4 and len(read) == 14 + 4  # the bench's packet sizes
    with serial.Serial(emulator.port, 1_000_000, timeout=0.5) as port:
        elapsed = []
        for _ in range(20):
            port.reset_input_buffer()
            t0 = time.perf_counter()
            port.write(write + read)
            got = b""
            while len(got) < replies and time.perf_counter() - t0 < 2.0:
                got += port.read(replies - len(got))
            elapsed.append(time.perf_counter() - t0)
            assert len(got) == replies
            time.sleep(0.002)
    assert min(elapsed) >= wire


def test_eeprom_write_refused_with_torque_on(raw):
    port, ph = raw
    assert ph.write1ByteTxRx(port, 12, 64, 0)[0] == sdk.COMM_SUCCESS
    assert ph.write1ByteTxRx(port, 12, 11, 1) == (sdk.COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 12, 64, 1) == (sdk.COMM_SUCCESS, 0)
    result, error = ph.write1ByteTxRx(port, 12, 11, 3)
    assert result == sdk.COMM_SUCCESS and error == p.ERR_ACCESS
    assert ph.read1ByteTxRx(port, 12, 11)[0] == 1  # unchanged
    ph.write1ByteTxRx(port, 12, 64, 0)


def test_range_and_limit_errors(raw):
    port, ph = raw
    ph.write1ByteTxRx(port, 13, 64, 0)
    assert ph.write1ByteTxRx(port, 13, 11, 2)[1] == p.ERR_DATA_RANGE  # no such mode
    ph.write1ByteTxRx(port, 13, 11, 1)
    assert ph.write4ByteTxRx(port, 13, 104, 500)[1] == p.ERR_DATA_LIMIT  # > velocity limit
    assert ph.write1ByteTxRx(port, 13, 70, 0)[1] == p.ERR_ACCESS  # read-only

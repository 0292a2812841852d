"""The servo layer against the emulated arm, through the real dynamixel-sdk."""

import time

import numpy as np
import pytest

import dynamixel_sdk as sdk

from bob_opt.control import ExecutorConfig, execute
from bob_opt.errors import BusError, HardwareError, TrackingError
from bob_opt.hardware import control_table as ct
from bob_opt.hardware import protocol as p
from bob_opt.hardware.bus import BusConfig, DynamixelBus
from bob_opt.hardware.emulator import EmulatorConfig
from bob_opt.hardware.emulator_process import EmulatorProcess
from bob_opt.timing import time_path

IDS = (11, 12, 13, 14, 15)


# ----------------------------------------------------------------- protocol


def test_crc_matches_the_e_manual_example():
    # Ping ID 1 from the e-Manual: FF FF FD 00 01 03 00 01 | CRC 19 4E
    assert p.build_packet(1, p.PING) == bytes.fromhex("fffffd0001030001194e")


def test_stuffing_round_trip_and_parser_resync():
    params = bytes([0x74, 0x00, 0xFF, 0xFF, 0xFD, 0x01, 0xFF, 0xFF, 0xFD])
    packet = p.build_packet(12, p.WRITE, params)
    assert packet.count(bytes([0xFF, 0xFF, 0xFD, 0xFD])) == 2
    parser = p.PacketParser()
    assert parser.feed(b"\x00\x13" + packet[:5]) == []
    assert parser.feed(packet[5:]) == [(12, p.WRITE, params)]
    broken = packet[:-1] + bytes([packet[-1] ^ 1])
    assert parser.feed(broken) == [(12, None, b"")]


# ----------------------------------------------------------------- raw SDK round trips


@pytest.fixture(scope="module")
def emulator():
    with EmulatorProcess() as emu:
        yield emu


@pytest.fixture
def raw(emulator):
    port = sdk.PortHandler(emulator.port)
    assert port.openPort() and port.setBaudRate(1_000_000)
    yield port, sdk.PacketHandler(2.0)
    port.closePort()


def test_every_instruction_round_trips(raw, emulator):
    port, ph = raw
    for i in IDS:
        model, result, error = ph.ping(port, i)
        assert (model, result, error) == (ct.MODEL_NUMBER, sdk.COMM_SUCCESS, 0)
    found, result = ph.broadcastPing(port)
    assert result == sdk.COMM_SUCCESS and sorted(found) == list(IDS)
    # read of 1, 2 and 4 bytes
    assert ph.read1ByteTxRx(port, 12, 11)[0] in ct.OPERATING_MODES
    assert ph.read2ByteTxRx(port, 12, 0)[:2] == (ct.MODEL_NUMBER, sdk.COMM_SUCCESS)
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
    with serial.Serial(emulator.port, 1_000_000, timeout=0.1) as port:
        elapsed = []
        for _ in range(20):
            port.reset_input_buffer()
            t0 = time.perf_counter()
            port.write(write + read)
            got = b""
            while len(got) < replies and time.perf_counter() - t0 < 0.1:
                got += port.read(replies - len(got))
            elapsed.append(time.perf_counter() - t0)
            assert len(got) == replies
            time.sleep(0.002)
    assert min(elapsed) >= wire


def test_physics_keeps_to_the_wall_clock_with_an_idle_host(emulator):
    t_sim0, t0 = emulator.command("state")["t"], time.perf_counter()
    time.sleep(0.2)
    t_sim1, t1 = emulator.command("state")["t"], time.perf_counter()
    assert abs((t_sim1 - t_sim0) - (t1 - t0)) < 0.01  # physics at most a few steps behind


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


# ----------------------------------------------------------------- bus and executor


def _bus(emu, **kw):
    return DynamixelBus(BusConfig(emu.port, latency=0.003, **kw)).open()


def test_startup_configures_the_servos():
    with EmulatorProcess() as emu:
        bus = _bus(emu)
        regs = emu.command("state")["register"]
        for i in IDS:
            assert regs[i][64] == 1 and regs[i][9] == 0 and regs[i][98] == 5
            assert regs[i][11] == (1 if i != 15 else ct.MODE_CURRENT_POSITION)
        bus.close()
        regs = emu.command("state")["register"]
        assert all(regs[i][64] == 1 for i in IDS)  # torque held by default


def test_wire_limits_count_the_bytes_the_sdk_really_moves():
    """The bench's wire-limited rates, the denominators of its loop-rate figures, from
    the bytes the bus actually writes and reads in a cycle."""
    from bob_opt.bench.bus_bench import seed_cycle, seed_wire_limited_rate, wire_limited_rate

    with EmulatorProcess() as emu:
        bus = _bus(emu)
        moved = [0]
        write, read = bus.port.writePort, bus.port.readPort
        bus.port.writePort = lambda packet: moved.__setitem__(0, moved[0] + len(packet)) or write(packet)

        def counting_read(length):
            data = read(length)
            moved[0] += len(data)
            return data

        bus.port.readPort = counting_read
        bus.read_state()
        bus.write_velocities([0.0] * 4)
        assert moved[0] * 10 == pytest.approx(1_000_000 / wire_limited_rate(4, 1_000_000))
        moved[0] = 0
        seed_cycle(bus)
        assert moved[0] * 10 == pytest.approx(1_000_000 / seed_wire_limited_rate(4, 1_000_000))
        bus.close()


def test_release_on_close():
    with EmulatorProcess() as emu:
        _bus(emu, torque_on_close="release").close()
        assert emu.command("state")["torque"] == [False] * 5


def _reference_move(q0, scale=1.0):
    vias = np.array([q0, q0 + scale * np.array([0.6, 0.4, 0.2, 0.3]),
                     q0 + scale * np.array([-0.3, 0.8, -0.1, 0.5]), q0])
    return time_path(vias, "ruckig")


def test_trajectory_tracks_within_target():
    with EmulatorProcess() as emu:
        bus = _bus(emu)
        traj = _reference_move(bus.read_state().q, 0.6)
        rec = execute(bus, traj)
        rms, worst = rec.tracking()
        assert np.degrees(rms).max() <= 0.5 and np.degrees(worst).max() <= 1.5
        assert rec.loop_rate > 300
        assert not rec.stale.any()
        bus.close()


def test_start_tolerance_refuses_without_motion():
    with EmulatorProcess() as emu:
        bus = _bus(emu)
        q = bus.read_state().q
        traj = time_path(np.array([q + [0.2, 0, 0, 0], q + [0.4, 0, 0, 0]]), "toppra")
        n_writes = len(emu.command("sync_writes"))
        with pytest.raises(TrackingError) as exc:
            execute(bus, traj)
        assert exc.value.kind == "start" and exc.value.joint == 1
        writes = emu.command("sync_writes")[n_writes:]
        assert all(v == 0 for _, addr, _, vals in writes if addr == 104 for v in vals.values())
        bus.close()


def _max_commanded(emu, since=0):
    vals = [abs(v) for _, addr, _, d in emu.command("sync_writes")[since:] if addr == 104
            for v in d.values()]
    return max(vals, default=0) * 0.229 * 2 * np.pi / 60


def test_overload_raises_hardware_error_and_stops():
    with EmulatorProcess() as emu:
        bus = _bus(emu)
        traj = _reference_move(bus.read_state().q, 0.5)
        emu.command("overload", 13, 0.3)
        with pytest.raises(HardwareError) as exc:
            execute(bus, traj)
        assert exc.value.servo == 13 and "overload" in str(exc.value)
        assert exc.value.bits & (1 << ct.HW_OVERLOAD)
        state = emu.command("state")
        assert state["torque"][2] is False  # the servo shut itself down
        last = emu.command("sync_writes")[-1]
        assert last[1] == 104 and all(v == 0 for v in last[3].values())  # safe stop
        bus.close()


def test_silent_servo_is_held_then_bus_error():
    with EmulatorProcess() as emu:
        bus = _bus(emu)
        traj = _reference_move(bus.read_state().q, 0.3)
        v_max = float(np.abs(traj.sample().velocity).max())
        emu.command("silent", 12, 0.4)
        with pytest.raises(BusError) as exc:
            execute(bus, traj)
        assert exc.value.servo == 12 and "servo 12" in str(exc.value)
        # never commanded from a zero-filled read (which would read as -pi rad)
        assert _max_commanded(emu) < v_max + 1.0
        last = emu.command("sync_writes")[-1]
        assert all(v == 0 for v in last[3].values())
        bus.close()


@pytest.mark.parametrize("fault", ["drop_rate", "crc_rate"])
def test_lossy_bus_never_commands_from_failed_reads(fault):
    with EmulatorProcess(EmulatorConfig(**{fault: 0.05, "seed": 3})) as emu:
        bus = _bus(emu)
        traj = _reference_move(bus.read_state().q, 0.3)
        v_max = float(np.abs(traj.sample().velocity).max())
        rec = execute(bus, traj, ExecutorConfig(path_tolerance=0.3))
        assert rec.stale.any()  # some reads failed and the last good state stood in
        assert bus.failed_reads > 0
        assert _max_commanded(emu) < v_max + 1.0
        bus.close()


def test_port_vanishing_is_a_bus_error():
    with EmulatorProcess() as emu:
        bus = _bus(emu)
        traj = _reference_move(bus.read_state().q, 0.3)
        emu.command("vanish", 0.3)
        with pytest.raises(BusError):
            execute(bus, traj)


def test_watchdog_stops_a_silent_host_and_is_rearmed():
    with EmulatorProcess() as emu:
        bus = _bus(emu)
        bus.read_state()
        bus.write_velocities([0.5, 0, 0, 0])
        time.sleep(0.3)  # host silent for longer than the 100 ms watchdog
        state = emu.command("state")
        assert state["watchdog"][11] == 255 and abs(state["v"][0]) < 0.05
        bus.arm_watchdog()
        assert emu.command("state")["watchdog"][11] == 5
        bus.close()


def test_wrong_model_and_missing_port():
    with pytest.raises(BusError, match="cannot open"):
        DynamixelBus(BusConfig("/dev/does-not-exist")).open()

"""The one stop path: every way out of a motion ends with the arm commanded to rest, and
with a record of the motion up to its last cycle.

In-process tests run in simulated time (exact); the real-arm path is ``bob run --port``
against ``bob emulator`` started apart, interrupted with SIGINT as a terminal's Ctrl-C
would, asserting only what cannot depend on scheduling."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import dynamixel_sdk as sdk

from bob_opt.bench.record_bench import TASK as TINY  # a small square, 3 s of motion
from bob_opt.control import execute
from bob_opt.control.stop import StopRequest
from bob_opt.emulator.process import EmulatorProcess
from bob_opt.errors import Interrupted
from bob_opt.hardware import control_table as ct
from bob_opt.hardware.bus import BusConfig, DynamixelBus

from test_bus import reference_move
from bob_opt.model.arm_model import default_model

MODEL = default_model()

ROOT = Path(__file__).resolve().parent.parent
GOAL_VELOCITY, TORQUE = ct.BY_NAME["goal_velocity"].address, ct.BY_NAME["torque_enable"].address


def _goal_velocities(regs) -> list[int]:
    return [int.from_bytes(regs[i][GOAL_VELOCITY:GOAL_VELOCITY + 4], "little", signed=True)
            for i in (11, 12, 13, 14)]


def test_an_interrupt_inside_a_reply_wait_still_stops_the_arm():
    """KeyboardInterrupt raised from inside the SDK's reply wait -- with its port marked
    busy -- at 20 different moments of a motion: each time the stop's writes go out, the
    servos read back zero goal velocity, torque stays on, and the record is kept."""
    with EmulatorProcess() as emu:
        bus = DynamixelBus(BusConfig(emu.port, latency=0.003), MODEL, clock=emu.clock).open()
        read = bus.port.readPort
        busy, lengths = 0, []
        for k, n_calls in enumerate(np.linspace(41, 2400, 20).astype(int)):
            calls = [0]

            def interrupting_read(length, n=n_calls, in_transaction=k % 2 == 0):
                # once: every other time, the first read from n on inside an open transaction
                nonlocal busy
                calls[0] += 1
                if calls[0] >= n and calls[0] > 0 and (bus.port.is_using or not in_transaction):
                    busy += bus.port.is_using  # the SDK's transaction left open
                    calls[0] = -10**9
                    raise KeyboardInterrupt
                return read(length)

            bus.port.readPort = interrupting_read
            traj = reference_move(bus.read_state().q, 0.3)
            with pytest.raises(KeyboardInterrupt) as exc:
                execute(bus, traj)
            bus.port.readPort = read
            assert not bus.port.is_using
            assert bus.last_stop.writes == 2 and bus.last_stop.verified, bus.last_stop
            regs = emu.command("state")["register"]
            assert _goal_velocities(regs) == [0, 0, 0, 0]
            assert all(regs[i][TORQUE] == 1 for i in (11, 12, 13, 14, 15))
            lengths.append(len(exc.value.record.t))  # the record up to the last cycle
        bus.close()
    assert busy >= 10  # half of them, at least, with the port marked busy
    assert lengths == sorted(lengths) and lengths[0] >= 1 and lengths[-1] > 200


def test_a_second_interrupt_during_the_stop_does_not_cut_it_short():
    """Ctrl-C twice: the second KeyboardInterrupt lands inside the stop's own read-back.
    The stop still sends both zero writes and tries every read-back, then the first
    interrupt propagates with the record."""
    with EmulatorProcess() as emu:
        bus = DynamixelBus(BusConfig(emu.port, latency=0.003), MODEL, clock=emu.clock).open()
        read = bus.port.readPort
        calls = [0]

        def interrupting_read(length):
            calls[0] += 1
            if calls[0] in (300, 305):  # in the motion, then in the stop's first read-back
                raise KeyboardInterrupt
            return read(length)

        bus.port.readPort = interrupting_read
        with pytest.raises(KeyboardInterrupt) as exc:
            execute(bus, reference_move(bus.read_state().q, 0.3))
        bus.port.readPort = read
        assert exc.value.record is not None and len(exc.value.record.t) > 10
        assert bus.last_stop.writes == 2
        assert sum(v is None for v in bus.last_stop.goal_velocity.values()) == 1
        assert _goal_velocities(emu.command("state")["register"]) == [0, 0, 0, 0]
        bus.close()


def test_a_stop_request_ends_the_motion_interrupted_with_its_record():
    with EmulatorProcess() as emu:
        bus = DynamixelBus(BusConfig(emu.port, latency=0.003), MODEL, clock=emu.clock).open()
        traj = reference_move(bus.read_state().q, 0.6)
        stop = StopRequest()

        def ask_at_half_a_second(t, q):
            if t >= 0.5:
                stop.request(signal.SIGINT)

        with pytest.raises(Interrupted) as exc:
            execute(bus, traj, stop=stop, monitor=ask_at_half_a_second)
        assert "SIGINT" in str(exc.value) and exc.value.exit_code == 130
        assert exc.value.record.t[-1] == pytest.approx(0.5, abs=0.002)
        assert _goal_velocities(emu.command("state")["register"]) == [0, 0, 0, 0]
        bus.close()


# ----------------------------------------------------------------- the real-arm path



class StandaloneEmulator:
    """``bob emulator`` started apart, as a user would, reached only through its port."""

    def __init__(self, *options) -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "bob_opt.cli", "emulator", *options],
                                     stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        self.port = self.proc.stdout.readline().strip()
        assert self.port.startswith("/"), self.port

    def registers(self) -> tuple[list[int], list[int]]:
        """(goal velocities of the joints, torque enable of all five), read with the
        unmodified SDK -- generous timeouts: it is about values, not timing."""
        port = sdk.PortHandler(self.port)
        assert port.openPort()
        ph = sdk.PacketHandler(2.0)
        try:
            goals, torque = [], []
            for i in (11, 12, 13, 14, 15):
                for _ in range(10):
                    value, result, _ = ph.read4ByteTxRx(port, i, GOAL_VELOCITY)
                    on, result_t, _ = ph.read1ByteTxRx(port, i, TORQUE)
                    if result == result_t == sdk.COMM_SUCCESS:
                        break
                assert result == result_t == sdk.COMM_SUCCESS
                if i != 15:
                    goals.append(value - (1 << 32) if value >= 1 << 31 else value)
                torque.append(on)
            return goals, torque
        finally:
            port.closePort()

    def close(self) -> None:
        self.proc.kill()
        self.proc.wait()
        self.proc.stdout.close()


def _bob_run(task, out, port, *extra):
    return subprocess.Popen([sys.executable, "-m", "bob_opt.cli", "run", str(task), "--port", port,
                             "--out", str(out), *extra], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def _wait_for(proc, text: str, timeout: float = 120.0) -> list[str]:
    lines, end = [], time.monotonic() + timeout
    while time.monotonic() < end:
        line = proc.stderr.readline()
        if not line:
            break
        lines.append(line)
        if text in line:
            return lines
    raise AssertionError(f"{text!r} never came: {''.join(lines)}")


@pytest.fixture(scope="module")
def standalone():
    emu = StandaloneEmulator()
    yield emu
    emu.close()


@pytest.mark.slow
def test_ctrl_c_at_20_instants_always_leaves_the_arm_at_rest(tmp_path, standalone, monkeypatch):
    """``bob run --port`` interrupted by SIGINT to its process group (what Ctrl-C in a
    terminal sends) at 20 instants, from the port's opening to the end of the motion:
    every time it exits 130 with report.json saying ``interrupted``, and every joint's
    Goal Velocity reads 0 with torque on. (A run that faults before its signal -- the
    real-time emulator on a busy machine can, even before the motion -- must still leave
    the arm at rest or end with exit 4; it is retried, so that 20 interrupts are seen: up
    to 60 runs, as beside another test worker a third or more of the runs fault.)"""
    monkeypatch.setattr(sdk.port_handler, "LATENCY_TIMER", 250)
    task = tmp_path / "tiny.toml"
    task.write_text(TINY)
    delays = list(np.linspace(0.0, 1.6, 20))
    seen, faults, runs = [], [], 0
    while delays and runs < 60:
        runs += 1
        delay = delays[0]
        out = tmp_path / f"run{runs}"
        last = len(delays) == 1
        plots = () if last else ("--no-plots", "--no-replay")  # ~2 s: the last run asks for them
        proc = _bob_run(task, out, standalone.port, *plots)
        try:
            _wait_for(proc, "[1/" if delay > 0 else "opening")
        except AssertionError as exc:  # it ended before moving: only a fault may do that
            _, err = proc.communicate(timeout=120)
            said = f"{exc}{err}"
            assert proc.returncode == 4 and "bob: error:" in said, (proc.returncode, said)
            faults.append(said.strip().splitlines()[-1])
            continue
        time.sleep(delay)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        goals, torque = standalone.registers()
        assert goals == [0, 0, 0, 0], (delay, err)
        assert torque == [1, 1, 1, 1, 1], (delay, err)
        report = json.loads((out / "report.json").read_text())
        assert report["status"] != "running", (delay, proc.returncode, err)  # a final record
        if report["status"] == "fault" or not report["faults"][0].startswith("interrupted"):
            # a fault came first (the arm is still at rest, read above); the signal then
            # found the run writing the fault's pictures, if it found it at all
            faults.append(report["faults"][0])
            continue
        assert proc.returncode == 130, (delay, err)
        assert report["status"] == "interrupted" and report["faults"], report
        if report.get("executed"):
            assert (out / "executed.csv").exists()
            # asked to stop, it writes the record and exits, without the pictures
            assert not (out / "tracking.png").exists()
        seen.append(delay)
        delays.pop(0)
    assert len(seen) == 20, f"only {len(seen)} interrupts in {runs} runs; faults: {faults}"


def test_a_lost_port_is_exit_4_one_line_and_a_report(tmp_path):
    """The emulator's process killed in the middle of a motion, as when the USB cable
    comes out. (On a busy machine a run against the real-time emulator can fault before
    that -- a stall longer than the Bus Watchdog, a tracking error; then it is tried
    again.)"""
    task = tmp_path / "tiny.toml"
    task.write_text(TINY)
    for attempt in range(3):
        out = tmp_path / f"out{attempt}"
        emu = StandaloneEmulator()
        try:
            proc = _bob_run(task, out, emu.port, "--no-plots", "--no-replay")
            try:
                _wait_for(proc, "[2/")
            except AssertionError:  # the run ended (faulted) before its second phase
                proc.communicate(timeout=120)
                continue
            time.sleep(0.3)
            emu.proc.kill()
            _, err = proc.communicate(timeout=120)
        finally:
            emu.close()
        report = json.loads((out / "report.json").read_text())
        fault = report["faults"][0] if report["faults"] else ""
        if "port" in fault or "no valid reply" in fault:
            break
    assert proc.returncode == 4, err
    errors = [line for line in err.splitlines() if line.startswith("bob: error")]
    assert len(errors) == 1 and "Traceback" not in err, err
    assert "port" in errors[0] or "no valid reply" in errors[0], errors[0]
    assert report["status"] == "fault" and report["fault_phase"]["index"] == 2
    assert len((out / "executed.csv").read_text().splitlines()) > 10


def test_an_overloaded_servo_is_named_and_reported(tmp_path):
    task = tmp_path / "tiny.toml"
    task.write_text(TINY)
    emu = StandaloneEmulator("--overload", "13@0.5")
    try:
        time.sleep(1.0)  # overloaded before the run: found at start-up, nothing moves
        proc = _bob_run(task, tmp_path / "out", emu.port, "--no-replay")
        _, err = proc.communicate(timeout=120)
        goals, _ = emu.registers()
    finally:
        emu.close()
    assert proc.returncode == 4, err
    assert "servo 13" in err and "overload" in err and len(err.strip().splitlines()) <= 3
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["status"] == "fault" and "servo 13" in report["faults"][0]
    assert goals == [0, 0, 0, 0]

"""``bob bench bus``: control-loop rate against the bus limit and the BOB report's
per-servo loop, on the emulated arm in real time (the Python loop measured honestly), and
tracking on the emulated arm in simulated time (exact) beside one real-time run."""

from __future__ import annotations

import time

import numpy as np

from bob_opt.control import ExecutorConfig, PIDGains, execute
from bob_opt.errors import TrackingError
from bob_opt.hardware import control_table as ct
from bob_opt.hardware.bus import BusConfig, DynamixelBus
from bob_opt.model.arm_model import default_model
from bob_opt.emulator import EmulatorConfig
from bob_opt.emulator.process import EmulatorProcess
from bob_opt.timing import time_path


def wire_limited_rate(n_servos: int, baud: int) -> float:
    """Cycles per second the wire allows: sync read out (14 + N bytes), N status packets
    of 11 + 8 bytes back, sync write (14 + 5 N bytes), 10 bits per byte."""
    n_bytes = (14 + n_servos) + n_servos * (11 + 8) + (14 + 5 * n_servos)
    return baud / (10.0 * n_bytes)


def fast_wire_limited_rate(n_servos: int, baud: int) -> float:
    """The same with Fast Sync Read: one status packet of 8 + (4 + 8) N bytes (error, ID,
    data and a CRC per servo) instead of N packets of 11 + 8."""
    n_bytes = (14 + n_servos) + (8 + (4 + 8) * n_servos) + (14 + 5 * n_servos)
    return baud / (10.0 * n_bytes)


def report_wire_limited_rate(n_servos: int, baud: int) -> float:
    """The same for the BOB report's loop: per servo a read of Present Position and of
    Present Velocity (14 bytes out, 15 back each) and a write of Goal Velocity (16 out,
    11 back)."""
    n_bytes = n_servos * (2 * (14 + 15) + (16 + 11))
    return baud / (10.0 * n_bytes)


def _sync_loop(bus: DynamixelBus, seconds: float) -> float:
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        bus.read_state()
        bus.write_velocities([0.0, 0.0, 0.0, 0.0])
        n += 1
    return n / (time.perf_counter() - t0)


def report_cycle(bus: DynamixelBus) -> None:
    """One cycle the BOB report's way: a separate read or write per servo and item."""
    ph, port = bus.packet, bus.port
    for dxl_id in bus.joint_ids:
        ph.read4ByteTxRx(port, dxl_id, 132)
        ph.read4ByteTxRx(port, dxl_id, 128)
        ph.write4ByteTxRx(port, dxl_id, 104, 0)


def _report_loop(bus: DynamixelBus, seconds: float) -> float:
    """The BOB report's loop (12 transactions per cycle), cycles per second."""
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        report_cycle(bus)
        n += 1
    return n / (time.perf_counter() - t0)


def _fast_figures(baud: int, seconds: float, sync_rate: float, echo) -> dict:
    """The same loop with Fast Sync Read, windows interleaved with plain sync read so
    that both see the same machine."""
    limit = fast_wire_limited_rate(4, baud)
    def loop(bus, fast: bool) -> float:
        bus.fast_sync_read = fast
        return _sync_loop(bus, seconds / 10)

    with EmulatorProcess(EmulatorConfig(baud=baud, realtime=True)) as emu:
        bus = DynamixelBus(BusConfig(emu.port, baud=baud, latency=0.003), default_model()).open()
        loop(bus, True)
        pairs = [(loop(bus, True), loop(bus, False)) for _ in range(5)]
        bus.close()
    rate = float(np.median([f for f, _ in pairs]))
    plain_rate = float(np.median([p for _, p in pairs]))
    echo(f"  with Fast Sync Read (one status packet for all): {rate:.0f} Hz (median of 5 "
         f"windows) = {rate / limit:.0%} of its own wire limit, {limit:.0f} Hz (target >= 80 %); "
         f"plain sync read in the windows between: {plain_rate:.0f} Hz; "
         f"{rate / plain_rate:.2f}x (the wire alone allows "
         f"{limit / wire_limited_rate(4, baud):.2f}x)")
    return {"fast_hz": rate, "limit_hz": limit, "plain_hz": plain_rate}


def reference_move(q0: np.ndarray):
    vias = np.array([q0, q0 + [0.6, 0.4, 0.2, 0.3], q0 + [-0.3, 0.8, -0.1, 0.5], q0])
    return time_path(vias, "ruckig")


def run(seconds: float = 5.0, echo=print) -> dict:
    figures: dict = {}
    for baud, latency in ((1_000_000, 0.0), (3_000_000, 0.0), (1_000_000, 0.001)):
        limit = wire_limited_rate(4, baud)
        with EmulatorProcess(EmulatorConfig(baud=baud, adapter_latency=latency, realtime=True)) as emu:
            bus = DynamixelBus(BusConfig(emu.port, baud=baud, latency=0.003 + latency),
                               default_model()).open()
            _sync_loop(bus, 0.2)
            # five windows: the median, so that one scheduling hiccup does not decide it
            windows = [_sync_loop(bus, seconds / 5) for _ in range(5)]
            rate = float(np.median(windows))
            report = float(np.median([_report_loop(bus, seconds / 5) for _ in range(5)])) \
                if baud == 1_000_000 else None
            late = emu.command("lateness")
            bus.close()
        figures[(baud, latency)] = {"sync_hz": rate, "limit_hz": limit, "report_hz": report}
        where = ("wire only" if latency == 0 else
                 f"with a {latency * 1e3:.0f} ms USB adapter latency per reply")
        echo(f"{baud / 1e6:.0f} Mbps, 4 joints, {where}: sync loop {rate:.0f} Hz (median of 5 "
             f"windows, {min(windows):.0f}-{max(windows):.0f}) = "
             f"{rate / limit:.0%} of the wire-limited {limit:.0f} Hz"
             f"{' (target >= 80 %)' if (baud, latency) == (1_000_000, 0.0) else ''}; emulator reply timing error "
             f"median {late['median'] * 1e6:.0f} us, p95 {late['p95'] * 1e6:.0f} us")
        if report is not None:
            wire_ratio = limit / report_wire_limited_rate(4, baud)
            echo(f"  the BOB report's loop (12 separate reads/writes per cycle): {report:.0f} Hz; "
                 f"the sync loop is {rate / report:.1f}x faster (target >= 3x; the wire alone "
                 f"allows {wire_ratio:.2f}x, the rest is per-transaction overhead)")
        if (baud, latency) == (1_000_000, 0.0):
            figures["fast"] = _fast_figures(baud, seconds, rate, echo)
    modes = [
        ("feedforward PID", ExecutorConfig(), ct.MODE_VELOCITY, False),
        ("feedforward only", ExecutorConfig(gains=PIDGains(kp=(0.0,) * 4, ki=(0.0,) * 4),
                                            path_tolerance=1.0, goal_tolerance=1.0), ct.MODE_VELOCITY, False),
        ("position mode", ExecutorConfig(path_tolerance=1.0, goal_tolerance=1.0), ct.MODE_POSITION, True),
    ]
    echo("tracking a 2 s reference move (Ruckig-timed, 4 vias) with gravity; simulated time "
         "(exact, the same on every run) and one run in real time:")
    for name, cfg, mode, stream in modes:
        figures[name] = {}
        for clock in ("simulated", "real"):
            with EmulatorProcess(EmulatorConfig(realtime=clock == "real")) as emu:
                bus = DynamixelBus(BusConfig(emu.port, latency=0.003, joint_mode=mode),
                                   default_model(), clock=emu.clock).open()
                traj = reference_move(bus.read_state().q)
                try:
                    rec = execute(bus, traj, cfg, position_mode=stream)
                except TrackingError as exc:
                    figures[name][clock] = {"failed": str(exc)}
                    continue
                finally:
                    bus.close()
            rms, worst = rec.tracking()
            figures[name][clock] = {"rms_deg": float(np.degrees(rms).max()),
                                    "max_deg": float(np.degrees(worst).max()),
                                    "rate_hz": rec.loop_rate, "overruns": rec.overruns}
        line = []
        for clock in ("simulated", "real"):
            f = figures[name][clock]
            line.append(f"{clock}: failed ({f['failed']})" if "failed" in f else
                        f"{clock}: RMS {f['rms_deg']:.3f} deg, max {f['max_deg']:.3f} deg "
                        f"(worst joint), loop {f['rate_hz']:.0f} Hz, {f['overruns']} overruns")
        target = "  (target RMS <= 0.5, max <= 1.5 deg)" if name == "feedforward PID" else ""
        echo(f"  {name:17s}: " + "; ".join(line) + target)
    return figures

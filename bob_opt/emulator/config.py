"""Settings of the emulated arm."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

from bob_opt.hardware import control_table as ct

@dataclass(frozen=True)
class EmulatorConfig:
    """Emulated arm settings. Times in seconds of the emulator's clock.

    Attributes:
        realtime: False (the default): **simulated time**. The emulator's clock advances
            only by modelled time -- each packet's wire time at ``baud``, the servos'
            Return Delay Time, ``adapter_latency`` and ``host_overhead`` -- and never by
            wall time, so a run gives the same result on a busy machine as on an idle one.
            The host must use the emulator's clock (:class:`EmulatorProcess.clock`).
            True: **real time**. Replies are written when their last byte would arrive
            at the wall clock and the physics keeps to it; any program can open the port
            as a real one (``bob emulator``, ``bob run --realtime``, ``bob bench bus``).
        baud: Bus speed [bit/s] used for the timing model (10 bits per byte).
        host_overhead: Simulated time only: the host's turnaround [s] before each of its
            instruction packets -- from its time when it sent the packet before (or
            received the last reply) to the packet's first byte: the time the host's
            own code takes. A packet also waits for the bus to be free. 0.2 ms gives
            a 1 Mbps control cycle (sync write, sync read of 4 servos) of 1.48 ms,
            676 Hz: what the real-time emulated bus reaches on an idle machine here.
        adapter_latency: Delay [s] from a reply's last byte on the bus to the host, as a
            USB serial adapter adds (an FTDI latency timer set to 1 ms gives ~1 ms);
            0 models the wire alone.
        q0: Initial joint positions [rad] (4,), or None: the arm model's rest pose; the
            gripper starts open.
        gravity, friction: Physics switches.
        step: Physics step [s].
        drop_rate: Probability that a servo does not reply to an instruction.
        crc_rate: Probability that a reply's CRC is corrupted.
        overload_at: {servo id: emulator time [s]} when the servo raises overload.
        silent_at: {servo id: time [s]} after which the servo never replies.
        vanish_at: Time [s] at which the whole port disappears.
        seed: Random seed for the fault draws.
        scene: What stands around the arm, for its physics: a
            :meth:`bob_opt.scene.scene.Scene.spec` (None: the bare table).
        plant: How the arm's physics differs from the arm model: a
            :meth:`bob_opt.emulator.plant.Plant.to_dict` (None: the model itself).
        record_truth: Keep the joints' true angles after every physics step, for the
            ``("truth",)`` command: what the encoders' quantisation and noise hide from
            the host (benches only; off, the run is the same and nothing is kept).
        payload: Mass [kg] of a body fixed at the tool tip, centred on it (a 25 mm
            cube's inertia): the known payload of ``bob identify --payload``. 0: none.
            A plant's payload factor does not touch it (it is weighed, not guessed).
    """

    realtime: bool = False
    baud: int = ct.DEFAULT_BAUD
    host_overhead: float = 2e-4
    adapter_latency: float = 0.0
    q0: tuple[float, ...] | None = None
    gravity: bool = True
    friction: bool = True
    step: float = 0.001
    drop_rate: float = 0.0
    crc_rate: float = 0.0
    overload_at: dict = field(default_factory=dict)
    silent_at: dict = field(default_factory=dict)
    vanish_at: float | None = None
    seed: int = 0
    scene: dict | None = None
    plant: dict | None = None
    record_truth: bool = False
    payload: float = 0.0

    def to_json(self) -> str:
        d = asdict(self)
        d["overload_at"] = {str(k): v for k, v in self.overload_at.items()}
        d["silent_at"] = {str(k): v for k, v in self.silent_at.items()}
        return json.dumps(d)

    @classmethod
    def from_json(cls, text: str) -> "EmulatorConfig":
        d = json.loads(text)
        d["overload_at"] = {int(k): v for k, v in d.get("overload_at", {}).items()}
        d["silent_at"] = {int(k): v for k, v in d.get("silent_at", {}).items()}
        d["q0"] = None if d.get("q0") is None else tuple(d["q0"])
        return cls(**d)


def add_fault_options(parser) -> None:
    """``bob emulator``'s options: the baud rate and the faults to inject."""
    parser.add_argument("--baud", type=int, default=ct.DEFAULT_BAUD,
                        help=f"bus rate [bit/s] (default {ct.DEFAULT_BAUD})")
    parser.add_argument("--overload", action="append", default=[], metavar="ID@T",
                        help="servo ID raises overload T s after the emulator starts")
    parser.add_argument("--silent", action="append", default=[], metavar="ID@T",
                        help="servo ID stops answering T s after the emulator starts")
    parser.add_argument("--vanish", type=float, default=None, metavar="T",
                        help="the port vanishes T s after the emulator starts")
    parser.add_argument("--drop-rate", type=float, default=0.0,
                        help="probability that a servo does not reply")
    parser.add_argument("--crc-rate", type=float, default=0.0,
                        help="probability that a reply's CRC is corrupted")


def config_from_options(args) -> EmulatorConfig:
    """A real-time :class:`EmulatorConfig` from :func:`add_fault_options`' options."""
    from bob_opt.errors import InputError

    def at(values, option):
        out = {}
        for text in values:
            dxl_id, sep, t = text.partition("@")
            try:
                out[int(dxl_id)] = float(t)
            except ValueError:
                raise InputError(option, f"expected ID@SECONDS, e.g. 13@2.5, got {text!r}") from None
        return out

    for name, value in (("--drop-rate", args.drop_rate), ("--crc-rate", args.crc_rate)):
        if not 0.0 <= value <= 1.0:
            raise InputError(name, f"must be within 0..1, got {value}")
    if args.baud <= 0:
        raise InputError("--baud", f"must be > 0, got {args.baud}")
    return EmulatorConfig(realtime=True, baud=args.baud, overload_at=at(args.overload, "--overload"),
                          silent_at=at(args.silent, "--silent"), vanish_at=args.vanish,
                          drop_rate=args.drop_rate, crc_rate=args.crc_rate)

"""``bob identify``: run an excitation on the arm, fit its dynamics, write the model file.

1. :func:`bob_opt.sysid.excitation.design` chooses the motion.
2. :func:`measure` runs it with the velocity PID on the emulated arm (a perturbed one
   with ``plant``) or on the real arm (``port``), reading Present Position, Velocity and
   Current every cycle. On the real arm the motion is preceded by a move from where the
   arm is to the excitation's centre. Every way out ends with the arm commanded to rest
   (the bus's close); Ctrl-C stops it. With a known payload it runs a second time,
   holding that mass at the tool tip.
3. :func:`samples` turns the record into fitting samples: stale cycles dropped, the
   signals put on a uniform grid, low-passed forwards and backwards (no lag) with the
   same filter, the acceleration the filtered velocity's derivative, the torque the
   current times the model's torque constant.
4. :func:`bob_opt.physics.identify.fit` identifies the parameters, and
   :func:`identified_model` writes them into a copy of the model: each link's mass,
   centre of mass and inertia, each joint's armature and friction.

What the identified figures mean: the torque is measured as current times the model's
torque constant, and the fit finds each servo's factor on it. Without a known payload
only their ratios can be seen (current alone cannot tell a stronger motor from a heavier
arm), so their mean is taken as 1 and every parameter is off by the servos' common
factor; a model identified this way still commands the currents the arm needs, which is
what the computed-torque controller uses it for. A run holding a payload of known mass
adds a torque known in newton metres, which fixes that common factor too.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable

import numpy as np

from bob_opt.control.executor import ExecutionRecord
from bob_opt.errors import InputError
from bob_opt.model.arm_model import ArmModel, LinkMass
from bob_opt.physics.identify import LINKS, Identified, Regressor, centre_inertia, fit
from bob_opt.sysid.excitation import Excitation, design

#: [Hz] The low-pass filter's cutoff on the measured signals.
CUTOFF = 4.0
#: [s] Cut from each end of the record after filtering (the filter's edges).
TRIM = 0.5
#: [m] The default edge of the cube a known payload fits in: the project's cubes' (a
#: 25 mm steel cube weighs 122 g); with it the default excitation is the same as without.
PAYLOAD_SIZE = 0.025


def measure(excitation: Excitation, model: ArmModel, plant=None, port: str | None = None,
            progress: Callable[[str], None] = lambda _: None,
            payload: float = 0.0, velocity_gains: tuple[int, int] | None = None,
            payload_size: float = PAYLOAD_SIZE) -> ExecutionRecord:
    """Run ``excitation`` on the arm and record it, Present Current included. ``payload``
    [kg]: the emulated arm holds that mass at the tool tip (the real arm holds what it
    was given, a cube of ``payload_size`` [m] at most, which the approach to the
    excitation's start keeps clear)."""
    from bob_opt.control.executor import execute
    from bob_opt.control.stop import stop_on_signals
    from bob_opt.emulator import EmulatorConfig
    from bob_opt.emulator.process import EmulatorProcess
    from bob_opt.hardware.bus import BusConfig, DynamixelBus
    from bob_opt.timing import time_path
    from bob_opt.timing.limits import JointLimits

    traj = excitation.trajectory()
    with stop_on_signals() as stop:
        if port is None:
            from bob_opt.emulator.plant import plant_for

            drawn = plant_for(plant, model)
            config = EmulatorConfig(q0=tuple(excitation.q0), plant=None if drawn is None
                                    else drawn.to_dict(), payload=float(payload))
            with EmulatorProcess(config) as emu:
                bus = DynamixelBus(BusConfig(emu.port, latency=0.003, read_current=True,
                                             velocity_gains=velocity_gains), model,
                                   clock=emu.clock).open()
                try:
                    progress(f"running the {traj.duration:.0f} s excitation on the emulated arm "
                             f"(simulated time{'' if drawn is None else f', plant {drawn.seed}'}"
                             f"{_holding(payload)})")
                    return execute(bus, traj, stop=stop)
                finally:
                    bus.close()
        if plant is not None:
            raise InputError("--plant", "a perturbed plant is the emulated arm's; not with --port")
        bus = DynamixelBus(BusConfig(port, read_current=True, velocity_gains=velocity_gains),
                           model).open()
        try:
            here = bus.read_state().q
            if np.abs(here - excitation.q0).max() > 0.02:
                check_approach(model, here, excitation.q0,
                               held=payload_size if payload > 0 else 0.0)
                approach = time_path(np.array([here, excitation.q0]), "toppra",
                                     JointLimits.from_model(model, scale=0.5))
                progress(f"moving to the excitation's start ({approach.duration:.1f} s)")
                execute(bus, approach, stop=stop)
            progress(f"running the {traj.duration:.0f} s excitation on the arm at {port}"
                     f"{_holding(payload).replace(',', '', 1)}")
            return execute(bus, traj, stop=stop)
        finally:
            bus.close()


def _holding(payload: float) -> str:
    return f", holding {payload * 1000:.0f} g at the tip" if payload > 0 else ""


def check_approach(model: ArmModel, here, q0, clearance: float = 0.01,
                   held: float = 0.0) -> None:
    """Refuse a straight joint move from ``here`` to the excitation's start that would
    come within ``clearance`` [m] of the table or of the arm itself; ``held`` [m]: the
    edge of a cube held centred on the tip, kept as clear (0: none)."""
    from bob_opt.collision.motion import MotionChecker
    from bob_opt.sysid.excitation import clearance_world

    checker = MotionChecker(clearance_world(model, held=held), margin=clearance)
    if not checker.motion_free(np.asarray(here, dtype=float), np.asarray(q0, dtype=float)):
        raise InputError("the arm", f"the straight move from where it stands "
                         f"({np.round(here, 2).tolist()} rad) to the excitation's start "
                         f"({np.round(q0, 2).tolist()} rad) comes within "
                         f"{clearance * 1000:.0f} mm of the table or of itself; move it nearer "
                         f"the start first (nothing moved)")


def samples(record: ExecutionRecord, model: ArmModel, cutoff: float = CUTOFF,
            trim: float = TRIM) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(q, qd, qdd, tau, usable), each (n, 4), from a record with currents. ``usable``
    leaves out each joint's samples near where its measured velocity changes sign
    faster than the filter passes (an oscillation about zero, or a reversal): there
    dry friction flips with the raw velocity while the filtered one keeps its sign."""
    from scipy.ndimage import minimum_filter1d
    from scipy.signal import butter, filtfilt

    if record.current is None or record.v is None:
        raise InputError("record", "it has no Present Current: run with read_current")
    good = ~record.stale
    t = record.t[good]
    if len(t) < 50:
        raise InputError("record", f"only {len(t)} good cycles")
    dt = float(np.median(np.diff(t)))
    grid = np.arange(t[0], t[-1], dt)

    def on_grid(x):
        return np.column_stack([np.interp(grid, t, x[good][:, j]) for j in range(x.shape[1])])

    b, a = butter(4, cutoff * 2 * dt)
    q = filtfilt(b, a, on_grid(record.q), axis=0)
    raw_v = on_grid(record.v)
    qd = filtfilt(b, a, raw_v, axis=0)
    tau = filtfilt(b, a, on_grid(record.current), axis=0) * model.joint_torque_constant
    qdd = np.gradient(qd, dt, axis=0)
    agree = (np.sign(raw_v) == np.sign(qd)).astype(np.int8)
    usable = minimum_filter1d(agree, size=max(1, int(round(1.0 / (cutoff * dt)))), axis=0) > 0
    keep = (grid >= grid[0] + trim) & (grid <= grid[-1] - trim)
    return q[keep], qd[keep], qdd[keep], tau[keep], usable[keep]


def identified_model(model: ArmModel, found: Identified) -> ArmModel:
    """``model`` with the identified links (mass, centre, inertia about the centre, in
    the base frame's axes at q = 0) and joints (armature, viscous, Coulomb friction, the
    servo's torque constant as a factor of the servo table's)."""
    pi = found.pi
    by_frame = {m.frame: m for m in model.masses}
    masses = []
    for k, link in enumerate(LINKS):
        m, c, Ic = centre_inertia(pi[10 * k: 10 * k + 10])
        masses.append(LinkMass(link, float(m), (float(c[0]), float(c[1]), float(c[2])),
                               (float(Ic[0, 0]), float(Ic[1, 1]), float(Ic[2, 2]),
                                float(Ic[0, 1]), float(Ic[0, 2]), float(Ic[1, 2]))))
    masses += [m for f, m in by_frame.items() if f not in LINKS]
    n = len(LINKS) * 10
    joints = tuple(replace(j, armature=float(pi[n + 3 * i]), viscous_friction=float(pi[n + 3 * i + 1]),
                           coulomb_friction=float(pi[n + 3 * i + 2]),
                           torque_scale=float((j.torque_scale or 1.0) * found.torque_scale[i]))
                   for i, j in enumerate(model.joints))
    return replace(model, masses=tuple(masses), joints=joints, source="<identified>")


@dataclass(frozen=True)
class IdentifyResult:
    """What ``bob identify`` found: the fit, the model it gives, the run it came from."""

    excitation: Excitation
    record: ExecutionRecord
    found: Identified
    model: ArmModel
    plant: dict | None
    payload: float = 0.0
    loaded_record: ExecutionRecord | None = None


def identify(model: ArmModel, plant=None, port: str | None = None, seed: int = 0,
             progress: Callable[[str], None] = lambda _: None, payload: float = 0.0,
             attach: Callable[[float], None] = lambda _: None,
             velocity_gains: tuple[int, int] | None = None, payload_size: float = PAYLOAD_SIZE,
             **design_args) -> IdentifyResult:
    """Design, run and fit (see the module's steps). With a ``payload`` [kg] > 0 the
    excitation runs twice, the second time holding that known mass at the tool tip
    (``attach(payload)`` is called in between, the arm at rest: on the real arm it
    asks for the payload), and the fit finds the servos' torque constants whole
    (:func:`bob_opt.physics.identify.fit`'s ``loaded``). ``velocity_gains``: the joints'
    Velocity P and I Gain in both runs (None: the servos' own). ``payload_size`` [m]: the
    edge of a cube centred on the tip that the payload fits in; the excitation keeps it
    clear of the table and the arm in both runs."""
    from bob_opt.emulator.plant import plant_for

    progress("designing the excitation")
    ex = design(model, seed=seed, held=payload_size if payload > 0 else 0.0, **design_args)
    record = measure(ex, model, plant=plant, port=port, progress=progress,
                     velocity_gains=velocity_gains)
    loaded, loaded_record = None, None
    if payload > 0:
        attach(payload)
        loaded_record = measure(ex, model, plant=plant, port=port, progress=progress,
                                payload=payload, velocity_gains=velocity_gains,
                                payload_size=payload_size)
        loaded = (Regressor(model, payload=payload), samples(loaded_record, model))
    cycles = len(record.t) + (0 if loaded_record is None else len(loaded_record.t))
    progress(f"fitting {cycles} cycles")
    found = fit(Regressor(model), *samples(record, model), loaded=loaded)
    drawn = plant_for(plant, model) if port is None else None
    return IdentifyResult(ex, record, found, identified_model(model, found),
                          None if drawn is None else drawn.to_dict(), float(payload),
                          loaded_record)


def write(result: IdentifyResult, out: Path, source: str) -> tuple[Path, Path]:
    """``out/identified.toml`` (the model file) and ``out/identify.json`` (the figures)."""
    from bob_opt.model.writing import model_toml

    out.mkdir(parents=True, exist_ok=True)
    f = result.found
    where = "the emulated arm" if source == "emulated" else f"the arm at {source}"
    if result.plant is not None:
        where += f" (plant seed {result.plant.get('seed')})"
    factors = (f"(from a second run holding a known {result.payload * 1000:.0f} g)"
               if result.payload > 0 else "(mean 1)")
    header = (f"{result.model.name}, identified by bob identify on {where}: links' inertials, "
              f"joints' armature,\nfriction and servos' torque-constant factors {factors} "
              f"fitted to {f.samples} torque samples "
              f"(RMS residual {', '.join(f'{r * 1000:.1f}' for r in f.rms)} mN m per joint).")
    model_path, figures_path = out / "identified.toml", out / "identify.json"
    model_path.write_text(model_toml(result.model, header))
    ex = result.excitation
    figures = {
        "source": source, "plant": result.plant, "payload_kg": result.payload,
        "samples": f.samples,
        "excitation": {"q0": ex.q0.tolist(), "period_s": ex.period, "periods": ex.periods,
                       "harmonics": int(ex.a.shape[1]), "condition": ex.condition},
        "condition": f.condition, "rms_residual_nm": f.rms.tolist(),
        "torque_scale": f.torque_scale.tolist(),
        "base": [{"name": d, "value": float(v), "least_squares": float(ls), "std": float(s)}
                 for d, v, ls, s in zip(f.basis.describe(f.names), f.base, f.base_ls, f.base_std)],
        "parameters": dict(zip(f.names, f.pi.tolist())),
    }
    figures_path.write_text(json.dumps(figures, indent=1, default=lambda x: None
                                       if isinstance(x, float) and math.isnan(x) else x))
    return model_path, figures_path

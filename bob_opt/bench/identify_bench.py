"""``bob bench identify``: identification on perturbed emulated arms, and what it buys
the computed-torque controller (simulated time: exact, the same on every run).

Each case is one plant (``bob run --plant SEED``'s): ``bob identify`` on it, then

* the fit against the plant's own parameters (:func:`bob_opt.emulator.plant.as_model`):
  each well-determined base parameter's relative error, and each joint's viscous and
  Coulomb friction's. The plant's servos have their own torque constants (+-10 %): the
  fit finds each one's factor but not their common one (current alone cannot see it),
  so every parameter is off by that factor, the plant's mean torque constant against
  the model's (a few per cent); the factors found are compared after dividing it out;
* validation: a second excitation (another seed) run on the same plant, and the RMS
  error of the torque (current x the model's torque constant) each model predicts from
  its measured motion: the model file's, the identified one's and the plant's own;
* computed torque on the same plant with the same three dynamics, on two motions: the
  BOB report's full-reach case and the longest move of pick_and_place timed by
  toppra-torque. RMS tracking error, worst joint.

``--same-torque-constants`` draws the plants with the model's torque constants: what is
left is what a fit can find. ``--payload KG`` identifies with a second run holding that
known mass at the tip, which finds the constants whole: then nothing is divided out.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path

import numpy as np

MOTIONS = ("full reach", "pick_and_place move")
MODELS = ("nominal", "identified", "plant")


@dataclass(frozen=True)
class PlantCase:
    plant: int
    torque_constants: bool = True  # the plant's own (False: the model's)
    payload: float = 0.0  # [kg] held through a second excitation (0: none)
    velocity_gains: tuple[int, int] | None = None  # (None: the servos')

    @property
    def key(self) -> str:
        return (f"plant/{self.plant}" + ("" if self.torque_constants else "/same-kt")
                + (f"/payload-{self.payload * 1000:g}g" if self.payload > 0 else "")
                + ("" if self.velocity_gains is None
                   else "/gains-{}-{}".format(*self.velocity_gains)))


@lru_cache(maxsize=1)
def _motions():
    from bob_opt.bench.dynamics_bench import hard_cases
    from bob_opt._resources import shipped_task
    from bob_opt.model.arm_model import default_model
    from bob_opt.tasks.task import load_task

    model = default_model()
    timed = load_task(shipped_task("pick_and_place"), model).plan().time("toppra-torque")
    longest = max(timed.trajectories, key=lambda tr: float(np.abs(np.diff(tr.vias, axis=0)).sum()))
    return {"full reach": hard_cases(model)["full reach"], "pick_and_place move": longest}


def run_case(case: PlantCase) -> dict:
    from bob_opt.bench.dynamics_bench import track
    from bob_opt.emulator.plant import as_model, draw
    from bob_opt.model.arm_model import default_model
    from bob_opt.physics.dynamics import ArmDynamics
    from bob_opt.physics.identify import Regressor
    from bob_opt.sysid.experiment import identify

    from bob_opt.physics.identify import moving
    from bob_opt.sysid.excitation import design
    from bob_opt.sysid.experiment import measure, samples

    model = default_model()
    plant = draw(case.plant, model)
    if not case.torque_constants:
        plant = replace(plant, torque_scale=(1.0,) * len(plant.torque_scale))
    result = identify(model, plant=plant, payload=case.payload,
                      velocity_gains=case.velocity_gains)
    found = result.found
    true_model = as_model(plant, model)
    truth = Regressor(true_model).nominal
    expected = found.basis.of(truth)
    seen = found.well_identified()
    rel = np.abs(found.base - expected) / np.abs(expected)
    friction = {f"joint{j}.{k}": float(abs(found.pi[i] - truth[i]) / truth[i])
                for j in range(1, 5) for k in ("viscous", "coulomb")
                for i in [found.names.index(f"joint{j}.{k}")]}
    regressor = Regressor(model)
    q, qd, qdd, tau, usable = samples(measure(design(model, seed=1), model, plant=plant,
                                              velocity_gains=case.velocity_gains), model)
    use = moving(qd) & usable
    # each model's torque, in the measured torque's units (current times the model file's
    # torque constant): divided by the model's own torque-constant factors
    prediction = {label: float(np.sqrt(np.mean((regressor.torque(pi, q, qd, qdd) / scale
                                                - tau)[use] ** 2)))
                  for label, pi, scale in (("nominal", regressor.nominal, 1.0),
                                           ("identified", found.pi, found.torque_scale),
                                           ("plant", truth, true_model.joint_torque_constant
                                            / model.joint_torque_constant))}
    tracking: dict[str, dict] = {}
    true_tracking: dict[str, dict] = {}
    for name, traj in _motions().items():
        tracking[name], true_tracking[name] = {}, {}
        for label, m in (("nominal", model), ("identified", result.model), ("plant", true_model)):
            f = track(traj, "computed-torque", dynamics=ArmDynamics(m), plant=plant.to_dict(),
                      truth=True)
            tracking[name][label] = f["failed"] if "failed" in f else f["rms_deg"]
            true_tracking[name][label] = f["failed"] if "failed" in f else f["true_rms_deg"]
    return {"key": case.key, "status": "ok", "plant": case.plant,
            "base": {"n": int(len(found.base)), "well_determined": int(seen.sum()),
                     "max_rel_error": float(rel[seen].max()),
                     "within_10pct": int((rel[seen] <= 0.1).sum())},
            "friction_rel_error": friction, "rms_residual_nm": found.rms.tolist(),
            "torque_scale": {"found": found.torque_scale.tolist(),
                             "plant": list(plant.torque_scale[:4])}, "payload_kg": case.payload,
            "validation_rms_nm": prediction,
            "tracking_rms_deg": tracking, "true_tracking_rms_deg": true_tracking}


def _stderr(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def run(plants: int = 20, seed: int = 0, out: str | Path = "out/bench_identify", jobs: int = 1,
        ray: str | None = None, echo=print, torque_constants: bool = True,
        payload: float = 0.0, velocity_gains: tuple[int, int] | None = None) -> dict:
    """Every plant of ``seed .. seed + plants - 1`` as a case of the sweep engine."""
    from bob_opt.bench.sweep import run_cases, write_results

    out = Path(out)
    cases = [PlantCase(seed + k, torque_constants, payload, velocity_gains) for k in range(plants)]
    records = run_cases(cases, run_case, out / "cases.jsonl", jobs, ray, _stderr)
    write_results(records, out / "results.jsonl")
    done = [r for r in records if r.get("status") == "ok"]
    failed = [r for r in records if r.get("status") != "ok"]
    echo(f"identification on {len(done)} perturbed emulated arms (plants {seed}..{seed + plants - 1}; "
         f"simulated time){f'; {len(failed)} failed' if failed else ''}:")
    if not done:
        return {"records": records}
    base = [r["base"] for r in done]
    fr = np.array([max(r["friction_rel_error"].values()) for r in done])
    echo(f"  base parameters: {base[0]['n']} identifiable, {min(b['well_determined'] for b in base)}-"
         f"{max(b['well_determined'] for b in base)} well determined (std < 2 %); of those, "
         f"{sum(b['within_10pct'] for b in base)} of {sum(b['well_determined'] for b in base)} "
         f"within 10 % of the plant's; worst per plant: median "
         f"{np.median([b['max_rel_error'] for b in base]):.1%}, max "
         f"{max(b['max_rel_error'] for b in base):.1%}")
    echo(f"  friction (8 per plant): worst per plant median {np.median(fr):.1%}, max {fr.max():.1%}; "
         f"{int((fr <= 0.2).sum())} of {len(fr)} plants all within 20 %")
    kt = [np.array(r["torque_scale"]["found"]) / np.array(r["torque_scale"]["plant"])
          for r in done if "torque_scale" in r]
    if kt:
        spread = np.array([np.abs(k / k.mean() - 1).max() for k in kt])
        common = np.array([k.mean() - 1 for k in kt])
        echo(f"  servos' torque constants, found / the plant's: after their common factor, worst "
             f"joint per plant median {np.median(spread):.1%}, max {spread.max():.1%}; the "
             f"common factor (what every parameter is off by) median {np.median(np.abs(common)):.1%}, "
             f"max {np.abs(common).max():.1%}")
        if payload > 0:
            whole = np.array([np.abs(k - 1).max() for k in kt])
            joint1 = np.abs(np.array([k[0] for k in kt]) - 1)
            rest = np.array([np.abs(k[1:] - 1).max() for k in kt])
            echo(f"  (with the {payload * 1000:g} g payload run the constants are found whole: "
                 f"worst joint per plant median {np.median(whole):.1%}, max {whole.max():.1%}; "
                 f"joint 1 median {np.median(joint1):.1%}, max {joint1.max():.1%}; joints 2-4 "
                 f"median {np.median(rest):.1%}, max {rest.max():.1%})")
    val = {m: np.array([r["validation_rms_nm"][m] for r in done]) for m in MODELS}
    echo(f"  torque predicted on a second excitation (RMS, median over plants): model file "
         f"{np.median(val['nominal']) * 1000:.1f} mN m, identified "
         f"{np.median(val['identified']) * 1000:.1f}, the plant's own parameters "
         f"{np.median(val['plant']) * 1000:.1f}; identified / model file median "
         f"{np.median(val['identified'] / val['nominal']):.2f}, worst "
         f"{np.max(val['identified'] / val['nominal']):.2f}")
    figures: dict = {"records": records, "tracking": {}, "true_tracking": {}, "validation_rms_nm": {
        m: v.tolist() for m, v in val.items()}}
    for field, key, against in (("tracking_rms_deg", "tracking", "the angle read"),
                                ("true_tracking_rms_deg", "true_tracking", "the true angle")):
        for motion in MOTIONS:
            rows = [r[field][motion] for r in done if field in r]
            ok = [row for row in rows if all(isinstance(row[m], float) for m in MODELS)]
            if not ok:
                continue
            ratio = np.array([row["identified"] / row["nominal"] for row in ok])
            floor = np.array([row["plant"] / row["nominal"] for row in ok])
            med = {m: float(np.median([row[m] for row in ok])) for m in MODELS}
            figures[key][motion] = {"median_rms_deg": med, "identified_over_nominal": ratio.tolist()}
            echo(f"  computed torque, {motion}, against {against}: RMS (median) nominal "
                 f"{med['nominal']:.4f} deg, identified {med['identified']:.4f}, the plant's own "
                 f"{med['plant']:.4f}; identified / nominal median {np.median(ratio):.2f} (plant's "
                 f"own / nominal {np.median(floor):.2f}); identified <= half of nominal on "
                 f"{int((ratio <= 0.5).sum())} of {len(ratio)}"
                 + (f"; {len(rows) - len(ok)} runs failed" if len(ok) < len(rows) else ""))
    echo(f"wrote {out / 'results.jsonl'}")
    return figures

"""``bob bench robustness``: the shipped tasks on emulated arms that are not the model.

Each case is one task, timed one way, run by one controller on one perturbed plant
(:mod:`bob_opt.emulator.plant`, drawn from its seed) in simulated time: independent,
seeded and exactly repeatable. The plan and the controller always use the arm model
file; only the emulated arm's physics differs. A case's outcome is judged as every run
is (:func:`bob_opt.report.summary.summary`): ``ok``, ``out_of_tolerance`` (the motion
ended but an object, a tip path or the task's own figure is off) or ``fault`` (the arm
was stopped: tracking, clearance, grasp, ...), with the fault's kind.

Results are stored one line per case in ``cases.jsonl`` in the output folder as each
case finishes (:mod:`bob_opt.bench.sweep`: serially, on local processes or on Ray); a
sweep run again with the same arguments computes only the cases that are missing. Then
``results.jsonl`` (sorted by case, the same bytes however the sweep ran), ``summary.md``
(tables) and ``robustness.png`` (one plot).
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from bob_opt._resources import shipped_task
from bob_opt.bench.task_timing import SHIPPED
from bob_opt.control.modes import CONTROLLERS

TIMINGS = ("toppra", "toppra-torque", "toppra-jerk")
STATUSES = ("ok", "out_of_tolerance", "fault")
#: Task figures kept per case (where the task has them).
FIGURES = ("tip_path_max_deviation_mm", "cube_position_error_mm", "cube_rotation_error_deg",
           "objects_not_on_target", "drawing_max_deviation_mm", "drawn_fraction", "buzzes",
           "wire_threaded_fraction", "executed_wire_clearance_mm")


@dataclass(frozen=True, order=True)
class Case:
    """One run of the sweep: ``plant`` is the plant's seed (None: the model itself)."""

    task: str
    timing: str
    controller: str
    plant: int | None
    torque_margin: float | None = None  # toppra-torque's (None: the default)
    model: str | None = None  # the arm model file the plan and controller use (None: the package's)
    velocity_gains: tuple[int, int] | None = None  # the joints' Velocity P and I Gain
    backlash: float | None = None  # the most gear play drawn per joint [deg] (None: none)

    @property
    def key(self) -> str:
        return f"{self.task}/{_timing(asdict(self))}/{self.controller}/" + (
            "nominal" if self.plant is None else f"plant{self.plant}") + (
            "" if self.model is None else f"/model:{self.model}") + (
            "" if self.velocity_gains is None else "/vgain:{}-{}".format(*self.velocity_gains)) + (
            "" if self.backlash is None else f"/backlash:{self.backlash:g}")

    def plant_value(self):
        """What the run's ``plant=`` takes: the seed, or with backlash the plant itself."""
        if self.plant is None or self.backlash is None:
            return self.plant
        from bob_opt.emulator.plant import draw
        from bob_opt.model.arm_model import default_model

        return draw(self.plant, default_model(), backlash=self.backlash)


def cases(plants: int, seed: int = 0, tasks: Iterable[str] = SHIPPED,
          timings: Iterable[str] = TIMINGS, controllers: Iterable[str] = CONTROLLERS,
          nominal: bool = True, torque_margins: Iterable[float | None] = (None,),
          model: str | None = None, velocity_gains: tuple[int, int] | None = None,
          backlash: float | None = None) -> list[Case]:
    """The sweep: every task x timing x controller on plants ``seed .. seed + plants - 1``
    (and, with ``nominal``, on the model itself); ``toppra-torque`` at each of
    ``torque_margins`` (None: the default margin); ``backlash`` [deg]: the perturbed
    plants' gears get play up to it (the nominal arm has none)."""
    seeds: list[int | None] = ([None] if nominal else []) + list(range(seed, seed + plants))
    return [Case(t, m, c, p, tm, model, velocity_gains, None if p is None else backlash)
            for t in tasks for m in timings
            for tm in (torque_margins if m == "toppra-torque" else (None,))
            for c in controllers for p in seeds]


@lru_cache(maxsize=None)
def _verified(task: str, timing: str, torque_margin: float | None, model: str | None = None):
    from bob_opt.model.arm_model import load_arm_model
    from bob_opt.tasks.task import load_task

    plan = load_task(shipped_task(task), load_arm_model(model)).plan()
    return plan.time(timing, torque_margin=torque_margin).verify()


def run_case(case: Case) -> dict[str, Any]:
    """One case's record (JSON-ready): its outcome, fault, tracking and task figures (an
    exception is the case's error record, made by the sweep)."""
    t0 = time.perf_counter()
    record: dict[str, Any] = {"key": case.key, **asdict(case)}
    verified = _verified(case.task, case.timing, case.torque_margin, case.model)
    run = verified.execute(controller=case.controller, plant=case.plant_value(), progress=False,
                           velocity_gains=case.velocity_gains)
    report = run.report(progress=False)
    figures = report["task_figures"]
    record.update(
        status=report["status"], fault_kind=report["fault_kind"],
        fault=report["faults"][0] if report["faults"] else None,
        out_of_tolerance=report["out_of_tolerance"],
        duration_s=report["duration_s"], motion_s=run.motion_time,
        tracking_rms_deg=max(report["tracking_rms_deg"], default=None),
        tracking_max_deg=max(report["tracking_max_deg"], default=None),
        figures={k: figures[k] for k in FIGURES if k in figures},
        wall_s=time.perf_counter() - t0)
    return record


def sweep(todo: list[Case], out: Path, jobs: int = 1, ray: str | None = None,
          echo: Callable[[str], None] = print) -> list[dict]:
    """Every case of ``todo``, each stored in ``out/cases.jsonl`` as it finishes
    (:func:`bob_opt.bench.sweep.run_cases`); the records, in ``todo``'s order."""
    from bob_opt.bench.sweep import run_cases

    return run_cases(todo, run_case, Path(out) / "cases.jsonl", jobs, ray, echo)


def _timing(r: dict) -> str:
    """A record's timing, with toppra-torque's margin where it was not the default."""
    m = r.get("torque_margin")
    return r["timing"] if m is None else f"{r['timing']}@{m:g}"


def _groups(records: list[dict]) -> list[tuple[str, str]]:
    """(controller, timing) pairs in the records, controllers in order, timings as met."""
    timings = list(dict.fromkeys(_timing(r) for r in records))
    present = {(r["controller"], _timing(r)) for r in records}
    return [(c, m) for c in CONTROLLERS for m in timings if (c, m) in present]


def summarize(records: list[dict]) -> str:
    """The tables (markdown): outcome per controller x timing over the perturbed plants
    (and the nominal one beside it), per task, and the faults by kind."""
    perturbed = [r for r in records if r["plant"] is not None]
    nominal = {(r["task"], _timing(r), r["controller"]): r for r in records if r["plant"] is None}
    n_plants = len({r["plant"] for r in perturbed})
    plays = sorted({r["backlash"] for r in perturbed if r.get("backlash") is not None})
    lines = [f"{len(records)} cases: {n_plants} perturbed plants"
             + (f" (gear backlash up to {', '.join(f'{b:g}' for b in plays)} deg)" if plays else "")
             + (" and the nominal one" if nominal else ""), ""]
    lines += ["| controller | timing | ok | out of tolerance | fault | error | median tracking "
              "RMS [deg] | nominal ok |", "|---|---|---|---|---|---|---|---|"]
    for controller, timing in _groups(records):
        rows = [r for r in perturbed if (r["controller"], _timing(r)) == (controller, timing)]
        if not rows:
            continue
        count = Counter(r["status"] for r in rows)
        rms = [r["tracking_rms_deg"] for r in rows if r.get("tracking_rms_deg") is not None]
        nom = [r for k, r in nominal.items() if k[1:] == (timing, controller)]
        nom_ok = f"{sum(r['status'] == 'ok' for r in nom)}/{len(nom)}" if nom else "-"
        lines.append(f"| {controller} | {timing} | {count['ok'] / len(rows):.0%} | "
                     f"{count['out_of_tolerance'] / len(rows):.0%} | "
                     f"{count['fault'] / len(rows):.0%} | {count['error']} | "
                     f"{np.median(rms) if rms else float('nan'):.3f} | {nom_ok} |")
    lines += ["", "| task | cases | ok | out of tolerance | fault |", "|---|---|---|---|---|"]
    for task in sorted({r["task"] for r in perturbed}):
        rows = [r for r in perturbed if r["task"] == task]
        count = Counter(r["status"] for r in rows)
        lines.append(f"| {task} | {len(rows)} | {count['ok']} | {count['out_of_tolerance']} | "
                     f"{count['fault']} |")
    kinds = Counter(r.get("fault_kind") or "-" for r in perturbed if r["status"] == "fault")
    broken = Counter(why.split(" is ")[0] for r in perturbed if r["status"] == "out_of_tolerance"
                     for why in r.get("out_of_tolerance", []))
    lines += ["", "| faults by kind | cases |", "|---|---|"]
    lines += [f"| {k} | {n} |" for k, n in kinds.most_common()] or ["| none | 0 |"]
    lines += ["", "| tolerance broken (out of tolerance) | cases |", "|---|---|"]
    lines += [f"| {k} | {n} |" for k, n in broken.most_common()] or ["| none | 0 |"]
    return "\n".join(lines) + "\n"


def plot(records: list[dict], path: Path) -> None:
    """Outcome shares per controller x timing over the perturbed plants, stacked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    perturbed = [r for r in records if r["plant"] is not None]
    groups = _groups(perturbed)
    colours = {"ok": "#4a9", "out_of_tolerance": "#db4", "fault": "#c44", "error": "#777"}
    fig, ax = plt.subplots(figsize=(8, 4))
    bottom = np.zeros(len(groups))
    for status in (*STATUSES, "error"):
        share = np.array([np.mean([r["status"] == status for r in perturbed
                                   if (r["controller"], _timing(r)) == g]) for g in groups])
        ax.bar(range(len(groups)), share, bottom=bottom, color=colours[status],
               label=status.replace("_", " "))
        bottom += share
    ax.set_xticks(range(len(groups)), [f"{c}\n{m}" for c, m in groups], fontsize=7)
    ax.set_ylabel("share of perturbed plants")
    ax.set_ylim(0, 1)
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title("the shipped tasks on perturbed emulated arms")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run(plants: int = 5, seed: int = 0, jobs: int = 1, out: str | Path = "out/bench_robustness",
        tasks: Iterable[str] = SHIPPED, timings: Iterable[str] = TIMINGS,
        controllers: Iterable[str] = CONTROLLERS, torque_margins: Iterable[float | None] = (None,),
        ray: str | None = None, echo: Callable[[str], None] = print,
        model: str | None = None, velocity_gains: tuple[int, int] | None = None,
        backlash: float | None = None) -> str:
    """The sweep, stored, summarised and plotted in ``out``; the summary's text.
    ``model``: an arm model file for the plans and the controllers (every plant is
    still drawn around the package's); ``backlash`` [deg]: the plants' gears get play
    up to it."""
    out = Path(out)
    todo = cases(plants, seed, tuple(tasks), tuple(timings), tuple(controllers),
                 torque_margins=tuple(torque_margins), model=model,
                 velocity_gains=velocity_gains, backlash=backlash)
    records = sweep(todo, out, jobs, ray, echo)
    from bob_opt.bench.sweep import write_results

    write_results(records, out / "results.jsonl")
    table = summarize(records)
    (out / "summary.md").write_text(table)
    plot(records, out / "robustness.png")
    echo("")
    echo(table)
    echo(f"wrote {out / 'results.jsonl'} (the store: {out / 'cases.jsonl'}), "
         f"{out / 'summary.md'} and {out / 'robustness.png'}")
    return table

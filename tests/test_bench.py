"""The benchmarks run and print their figures (small sizes; the figures themselves are
measured with the full commands, not asserted here)."""

import io
import json
from contextlib import redirect_stderr, redirect_stdout

import numpy as np
import pytest

from bob_opt import cli


def _bob(*args):
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = cli.main(list(map(str, args)))
    return code, out.getvalue(), err.getvalue()


def test_bench_ik():
    code, out, _ = _bob("bench", "ik", "--n", 20)
    assert code == 0 and "poses/s" in out and "success 20/20" in out


def test_bench_collision():
    code, out, _ = _bob("bench", "collision", "--n", 50)
    assert code == 0 and "same answer for every one" in out
    assert "collision_free_batch per config" in out and "swept (FCL only): clear" in out
    assert "compiled motion checker" in out and "(FCL's answer on all 50)" in out


@pytest.mark.slow
def test_bench_plan_against_typical_and_fair_ompl():
    code, out, _ = _bob("bench", "plan", "--layouts", 1, "--budget", 0.5)
    assert code == 0 and "bob_opt, FCL + Python A*" in out and "success" in out
    assert "generator report (seed 0)" in out and "generator hard (seed 0)" in out
    assert "faster" in out and "swept check of a world without sphere covers" in out
    pytest.importorskip("ompl")  # the bench extra (CI installs it)
    for row in ("OMPL RRTConnect, as usually set up", "OMPL RRTConnect, fair", "OMPL BIT*, fair",
                "OMPL PRM*, fair"):
        assert out.count(row) == 2, row
    assert out.count("against fair OMPL RRTConnect: success") == 2
    assert out.count("motion time (TOPP-RA) on the") == 4
    assert out.count("bob_opt, joint shortcuts") >= 2


def test_bench_plan_times_every_path_alike():
    """A path's motion time is TOPP-RA's through vias on its segments: one joint's
    1 rad is the bang-bang optimum 2 sqrt(d / a), and a corner is a stop."""
    from bob_opt.bench.plan_bench import motion_duration
    from bob_opt.model.arm_model import default_model
    from bob_opt.timing.limits import JointLimits

    limits = JointLimits.from_model(default_model())
    a = float(limits.acceleration[0])
    assert 1.0 * float(limits.velocity[0]) ** 2 / a > 1.0  # (it never cruises)
    one = motion_duration(np.array([[0.0] * 4, [1.0, 0, 0, 0]]), limits)
    assert one == pytest.approx(2 * (1.0 / a) ** 0.5, rel=2e-3)
    corner = motion_duration(np.array([[0.0] * 4, [0.5, 0, 0, 0], [0.5, 0.5, 0, 0]]), limits)
    assert corner == pytest.approx(2 * 2 * (0.5 / a) ** 0.5, rel=0.03)
    assert corner > one  # (the same 1 rad, with a stop in it)


@pytest.mark.slow
def test_bench_plan_scaling_table():
    code, out, _ = _bob("bench", "plan", "--scaling", "--moves", 2, "--budget", 0.2)
    assert code == 0 and "the same 2 moves" in out
    rows = [line.split() for line in out.splitlines() if line.strip()[:3] in ("2  ", "8  ", "32 ", "128")]
    assert [r[0] for r in rows] == ["2", "8", "32", "128"]
    assert "bob_opt: median grows" in out
    code, _, err = _bob("bench", "plan", "--scaling", "--moves", 0)
    assert code != 0 and "--moves" in err


@pytest.mark.slow
def test_bench_timing_writes_tables_and_plots(tmp_path):
    code, out, err = _bob("bench", "timing", "--random", 2, "--repeat", 1, "--sequences", 4,
                          "--out", tmp_path)
    assert code == 0, err
    assert "| toppra |" in out and "TOPP-RA, 20-via move" in out
    assert "jerk-limited timing per move (4 sparse sequences" in out
    worst = [float(line.split()[5]) for line in out.splitlines()
             if line.split()[:2] in (["sparse", "toppra-jerk"], ["dense", "toppra-jerk"])]
    assert len(worst) == 2 and max(worst) <= 1.005  # never more than 0.5 % behind Ruckig
    for name in ("results.csv", "summary.md", "jerk_vs_duration.png", "profiles_pick_and_place.png"):
        assert (tmp_path / name).stat().st_size > 0
    from bob_opt.bench.task_timing import METHODS

    rows = (tmp_path / "results.csv").read_text().splitlines()
    assert len(METHODS) == 9 and "toppra-jerk" in METHODS and "topp3" in METHODS
    assert len(rows) == 1 + 6 * len(METHODS)  # header, (4 shipped + 2 random) scenes x methods
    assert "10 cases: 0 stored" in err and "[10/10]" in err  # the sweep's progress
    assert (tmp_path / "results.jsonl").read_text().count("\n") == 10  # one line per scene


@pytest.mark.parametrize("args", [("bench", "timing", "--jobs", 0), ("bench", "ik", "--n", 0),
                                  ("bench", "record", "--tries", 0),
                                  ("bench", "robustness", "--plants", -1)])
def test_bench_bad_options(args):
    code, _, err = _bob(*args)
    assert code == 2 and "must be >=" in err


def test_bench_robustness_names_an_unknown_task_or_controller():
    for args, text in ((("--tasks", "juggling"), "--tasks: unknown 'juggling'"),
                       (("--controllers", "bang-bang"), "--controllers: unknown 'bang-bang'")):
        code, _, err = _bob("bench", "robustness", *args)
        assert code == 2 and text in err and len(err.strip().splitlines()) == 1


def test_robustness_cases_and_their_summary():
    from bob_opt.bench import robustness_bench as rb
    from bob_opt.emulator.plant import draw
    from bob_opt.model.arm_model import default_model

    todo = rb.cases(3, seed=10, tasks=("square",), timings=("toppra",))
    assert len(todo) == 2 * 4 and len({c.key for c in todo}) == 8
    assert [c.plant for c in todo[:4]] == [None, 10, 11, 12]
    with_model = rb.cases(3, seed=10, tasks=("square",), timings=("toppra",), model="/m.toml")
    assert [c.key for c in with_model] == [c.key + "/model:/m.toml" for c in todo]
    played = rb.cases(3, seed=10, tasks=("square",), timings=("toppra",), backlash=0.3)
    assert [c.key for c in played] == [c.key + ("" if c.plant is None else "/backlash:0.3")
                                       for c in todo]  # the nominal arm keeps its gears
    assert played[0].plant_value() is None and todo[1].plant_value() == 10
    assert played[1].plant_value() == draw(10, default_model(), backlash=0.3)
    summary = rb.summarize([{"key": c.key, "task": c.task, "timing": c.timing, "controller":
                             c.controller, "plant": c.plant, "backlash": c.backlash, "status": "ok",
                             "tracking_rms_deg": 0.1} for c in played])
    assert summary.startswith("8 cases: 3 perturbed plants (gear backlash up to 0.3 deg) and the")
    records = [{"key": c.key, "task": c.task, "timing": c.timing, "controller": c.controller,
                "plant": c.plant, "status": s, "fault_kind": k, "tracking_rms_deg": 0.1,
                "out_of_tolerance": ["tip_path_max_deviation_mm is 3, the task allows at most 2"]
                if s == "out_of_tolerance" else []}
               for c, s, k in zip(todo, ["ok", "ok", "fault", "out_of_tolerance"] * 2,
                                  [None, None, "TrackingError:goal", None] * 2)]
    table = rb.summarize(records)
    assert "| velocity-pid | toppra | 33% | 33% | 33% | 0 | 0.100 | 1/1 |" in table
    assert "| TrackingError:goal | 2 |" in table
    assert "| tip_path_max_deviation_mm | 2 |" in table


@pytest.mark.slow
def test_bench_robustness_stores_each_case_and_a_rerun_computes_only_the_missing(tmp_path):
    from bob_opt.bench import robustness_bench as rb

    args = dict(plants=1, seed=4, out=tmp_path, tasks=("square",), timings=("toppra",),
                controllers=("velocity-pid",), echo=lambda s: None)
    rb.run(**args)
    store = tmp_path / "cases.jsonl"
    lines = store.read_text().splitlines()
    assert len(lines) == 2 and (tmp_path / "robustness.png").stat().st_size > 0
    first = [json.loads(line) for line in lines]
    assert [r["plant"] for r in first] == [None, 4]
    assert all(r["status"] in ("ok", "out_of_tolerance", "fault") for r in first)
    said = []
    rb.run(**{**args, "echo": said.append})  # nothing to run
    assert "2 cases: 2 stored" in said[0] and "0 to run" in said[0]
    assert store.read_text().splitlines() == lines
    store.write_text(lines[0] + "\n" + lines[1][:40])  # a sweep killed mid-write
    said.clear()
    rb.run(**{**args, "echo": said.append})
    assert "1 to run" in said[0]
    now = store.read_text().splitlines()
    assert len(now) == 2 and now[0] == lines[0]  # the torn line cut, the case stored again
    redone = json.loads(now[1])
    for key in ("status", "tracking_rms_deg", "figures", "motion_s"):
        assert redone[key] == first[1][key]  # simulated time: the same case, the same result


@pytest.mark.slow
def test_bench_bus():
    code, out, err = _bob("bench", "bus", "--seconds", 0.5)
    assert code == 0, err
    assert "of the wire-limited 781 Hz" in out and "faster" in out
    assert "with Fast Sync Read" in out and "its own wire limit, 926 Hz" in out
    assert "feedforward PID" in out and "position mode" in out


@pytest.mark.slow
def test_bench_dynamics_times_a_random_layout_with_every_method():
    from bob_opt.bench.dynamics_bench import TIMINGS, timing_row
    from bob_opt.bench.task_timing import plan_scene
    from bob_opt.model.arm_model import default_model

    name, phases, why = plan_scene(("random", 0, 0))
    assert phases is not None, why
    row = timing_row(phases, default_model(), "standard")
    assert set(row) == set(TIMINGS)
    d = {m: row[m]["duration_s"] for m in TIMINGS}
    # torque-limited beats the caps; the jerk-limited methods pay for the jerk limit, and
    # toppra-jerk, the shorter of topp3 and the average move by move, is never the longer
    assert d["toppra-torque"] < 0.6 * d["toppra"] < d["toppra"] < d["toppra-jerk"] < d["ruckig"]
    assert d["toppra"] < d["topp3"] < d["ruckig"] and d["toppra-jerk"] <= d["topp3"]
    assert 0.0 < row["toppra-torque"]["peak_stall"] <= 0.7 + 1e-6  # the default margin


@pytest.mark.slow
def test_bench_startup_measures_every_figure(tmp_path, capsys):
    from bob_opt.bench import startup_bench
    from bob_opt.bench.record_bench import TASK

    task = tmp_path / "tiny.toml"
    task.write_text(TASK)
    figures = startup_bench.run(task, repeat=1, runs=1)
    assert set(figures) == {"import bob_opt", "bob --help", "broken task file's error",
                            "--plan-only, warm", "--plan-only, cold", "full run, warm",
                            "full run, cold"}
    assert all(f["median_s"] > 0 and f["n"] == 1 for f in figures.values())
    assert figures["full run, warm"]["motion_s"] == pytest.approx(
        figures["full run, cold"]["motion_s"])  # simulated time: the same motion
    assert "cold / warm" in capsys.readouterr().out


def _canned(case):
    """Stand-in records for the dynamics bench's merge: figures from the case's key."""
    kind, *rest = case.part
    if kind == "timing" and rest[0] == "random":
        if rest[1] == 1:
            return {"key": case.key, "status": "unplannable", "scene": "random_001", "why": "x"}
        return {"key": case.key, "status": "ok", "scene": f"random_{rest[1]:03d}",
                "row": {m: {"duration_s": 1.0 + i + rest[1], "peak_stall": 0.1 * i}
                        for i, m in enumerate(("toppra", "toppra-torque", "toppra-jerk", "topp3", "ruckig"))}}
    if kind == "timing":
        return {"key": case.key, "status": "ok", "scene": rest[0],
                "row": {m: {"duration_s": 2.0, "peak_stall": 0.5}
                        for m in ("toppra", "toppra-torque", "toppra-jerk", "topp3", "ruckig")}}
    if kind == "hard" and rest[1] == "computed-torque":
        raise RuntimeError("the emulator did not start")
    return {"key": case.key, "status": "ok", "figures": {"rms_deg": 0.5, "max_deg": 1.0, "rate_hz": 400.0}}


def test_bench_dynamics_merges_its_stored_cases_and_names_the_failed(tmp_path, monkeypatch):
    from bob_opt.bench import dynamics_bench

    monkeypatch.setattr(dynamics_bench, "run_case", _canned)
    lines = []
    figures = dynamics_bench.run(tasks=False, n_random=2, out=tmp_path, echo=lines.append,
                                 shipped=("buzz_wire",))
    text = "\n".join(lines)
    # random layout 1 did not plan: the first two that did are 0 and 2
    assert sorted(figures["random"]) == ["random_000", "random_002"]
    assert "2 random layouts (seed 0; 1 drawn layouts did not plan)" in text
    assert sorted(figures["failed"]) == ["hard/reach/computed-torque", "hard/slow/computed-torque"]
    assert figures["hard"]["full reach"]["velocity-pid"]["rms_deg"] == 0.5
    assert "failed (RuntimeError: the emulator did not start)" in text
    assert len((tmp_path / "results.jsonl").read_text().splitlines()) == len(dynamics_bench.cases(
        False, 2, 0, ("buzz_wire",)))
    # a rerun computes only the failed cases again
    calls = []
    monkeypatch.setattr(dynamics_bench, "run_case", lambda c: calls.append(c.key) or _canned(c))
    dynamics_bench.run(tasks=False, n_random=2, out=tmp_path, echo=lines.append, shipped=("buzz_wire",))
    assert sorted(calls) == sorted(figures["failed"])


@pytest.mark.slow
def test_bench_dynamics_on_two_processes_is_the_serial_bench(tmp_path):
    from bob_opt.bench import dynamics_bench

    def bench(out, jobs):
        dynamics_bench.run(tasks=True, n_random=0, out=out, jobs=jobs, echo=lambda _: None,
                           shipped=("buzz_wire",))
        return (out / "results.jsonl").read_bytes()

    serial = bench(tmp_path / "serial", 1)
    assert serial == bench(tmp_path / "pool", 2)
    records = [json.loads(line) for line in serial.splitlines()]
    assert [r["status"] for r in records] == ["ok"] * 7
    pid = {r["key"]: r["figures"] for r in records if r["key"].startswith("hard/")}
    # computed torque tracks the hard cases closer than the velocity PID does
    for case in ("slow", "reach"):
        assert pid[f"hard/{case}/computed-torque"]["rms_deg"] < pid[f"hard/{case}/velocity-pid"]["rms_deg"]


def test_bench_identify_merges_its_plants(tmp_path, monkeypatch):
    from bob_opt.bench import identify_bench

    def canned(case):
        k = case.plant
        return {"key": case.key, "status": "ok", "plant": k,
                "base": {"n": 32, "well_determined": 18 + k, "max_rel_error": 0.05 * (k + 1),
                         "within_10pct": 18 + k - (k == 2)},
                "friction_rel_error": {"joint1.viscous": 0.1 * (k + 1), "joint1.coulomb": 0.01},
                "rms_residual_nm": [0.003] * 4,
                "validation_rms_nm": {"nominal": 0.04, "identified": 0.01 * (k + 1), "plant": 0.02},
                "tracking_rms_deg": {m: {"nominal": 0.1, "identified": 0.04 + 0.02 * k, "plant": 0.05}
                                     for m in identify_bench.MOTIONS},
                "true_tracking_rms_deg": {m: {"nominal": 0.1, "identified": 0.03, "plant": 0.02}
                                          for m in identify_bench.MOTIONS}}

    monkeypatch.setattr(identify_bench, "run_case", canned)
    lines = []
    figures = identify_bench.run(plants=3, out=tmp_path, echo=lines.append)
    text = "\n".join(lines)
    assert "18-20 well determined" in text and "56 of 57 within 10 %" in text
    assert "2 of 3 plants all within 20 %" in text  # friction 10 %, 20 %, 30 %
    assert "identified / model file median 0.50, worst 0.75" in text
    # identified / nominal: 0.4, 0.6, 0.8 -> one plant at or under half
    assert figures["tracking"]["full reach"]["identified_over_nominal"] == pytest.approx([0.4, 0.6, 0.8])
    assert "against the angle read" in text and "identified <= half of nominal on 1 of 3" in text
    # against the true angle: 0.3 on every plant
    assert figures["true_tracking"]["full reach"]["identified_over_nominal"] == pytest.approx([0.3] * 3)
    assert "against the true angle" in text and "identified <= half of nominal on 3 of 3" in text

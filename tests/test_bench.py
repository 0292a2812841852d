"""The benchmarks run and print their figures (small sizes; the figures themselves are
measured with the full commands, not asserted here)."""

import io
from contextlib import redirect_stderr, redirect_stdout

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


@pytest.mark.slow
def test_bench_plan_without_or_with_ompl():
    code, out, _ = _bob("bench", "plan", "--layouts", 1)
    assert code == 0 and "bob_opt, FCL + Python A*" in out and "success" in out
    assert "faster" in out


@pytest.mark.slow
def test_bench_timing_writes_tables_and_plots(tmp_path):
    code, out, err = _bob("bench", "timing", "--random", 2, "--repeat", 1, "--out", tmp_path)
    assert code == 0, err
    assert "| toppra |" in out and "TOPP-RA, 20-via move" in out
    for name in ("results.csv", "summary.md", "jerk_vs_duration.png", "profiles_pick_and_place.png"):
        assert (tmp_path / name).stat().st_size > 0
    from bob_opt.bench.task_timing import METHODS

    rows = (tmp_path / "results.csv").read_text().splitlines()
    assert len(METHODS) == 9 and "toppra-jerk" in METHODS and "topp3" in METHODS
    assert len(rows) == 1 + 6 * len(METHODS)  # header, (4 shipped + 2 random) scenes x methods
    assert "bob bench timing [" in err  # the progress bar


@pytest.mark.parametrize("args", [("bench", "timing", "--jobs", 0), ("bench", "ik", "--n", 0),
                                  ("bench", "record", "--tries", 0)])
def test_bench_bad_options(args):
    code, _, err = _bob(*args)
    assert code == 2 and "must be >=" in err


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

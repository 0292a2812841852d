"""The flight recorder: a record on disk from the first moment of a run, whatever ends
it -- a fault, a full disk, an unwritable folder, Ctrl-C at any stage, SIGKILL.

In-process runs are in simulated time (exact); the signal tests run ``bob run`` as a
process and assert only what cannot depend on scheduling (the exit, the status, the
stage, and that what was recorded is a prefix of the full run's record)."""

import errno
import io
import json
import os
import signal
import subprocess
import sys
import time
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest

from bob_opt import cli
from bob_opt.errors import InputError, RecordError
from bob_opt.report import record
from bob_opt.report.record import FLUSH_EVERY, OUTPUTS, FlightRecorder

from bob_opt.bench.record_bench import TASK as TINY  # a small square, 3 s of motion


def _report(out: Path) -> dict:
    return json.loads((out / "report.json").read_text())


def _events(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]


def _bob(*argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = cli.main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The tiny task file, and one nominal run of it (its output folder)."""
    folder = tmp_path_factory.mktemp("tiny")
    task = folder / "tiny.toml"
    task.write_text(TINY)
    code, _, err = _bob("run", task, "--out", folder / "out", "--no-replay", "--no-plots")
    assert code == 0, err
    return task, folder / "out"


# ----------------------------------------------------------------- the recorder alone


def test_report_says_running_with_its_stage_from_the_first_moment(tmp_path):
    rec = FlightRecorder(tmp_path / "out", "t.toml")
    assert _report(tmp_path / "out")["status"] == "running"
    assert _report(tmp_path / "out")["stage"] == "loading"
    assert _report(tmp_path / "out")["pid"] == os.getpid()
    rec.stage("planning")
    assert _report(tmp_path / "out")["stage"] == "planning"
    rec.finish({"status": "ok"})
    assert _report(tmp_path / "out") == {"status": "ok", "stage": "planning"}
    assert [e["event"] for e in _events(tmp_path / "out")] == ["stage", "stage", "finished"]
    assert not list((tmp_path / "out").glob(".*.tmp"))  # replaced atomically, nothing left
    rec.close()


def test_an_earlier_runs_files_are_removed_and_others_kept(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    for name in OUTPUTS:
        (out / name).write_text("old")
    (out / "notes.txt").write_text("mine")
    FlightRecorder(out).close()
    assert sorted(p.name for p in out.iterdir()) == ["events.jsonl", "notes.txt", "report.json"]


def test_an_unwritable_folder_is_an_error_on_out(tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(InputError) as exc:
        FlightRecorder(tmp_path / "file" / "out")
    assert exc.value.field == "--out" and "cannot write" in str(exc.value)


class FakeWall:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _row(t):
    z = (0.0, 0.0, 0.0, 0.0)
    return (t, z, z, z, z, z, False, 0.0)


def test_cycles_are_flushed_every_50_ms_of_wall_time_and_at_each_phase(tmp_path):
    wall = FakeWall()
    rec = FlightRecorder(tmp_path, wall=wall)
    rec.phase(0, "first")
    rec.start(10.0)
    lines = lambda: (tmp_path / "executed.csv").read_text().count("\n")  # noqa: E731
    for k in range(5):
        rec.cycle(_row(k * 0.001))
        wall.t += 0.009
    assert lines() == 0  # 45 ms: still buffered
    rec.cycle(_row(0.005))
    wall.t += FLUSH_EVERY
    rec.cycle(_row(0.006))
    assert lines() == 1 + 7  # header and every cycle so far
    rec.cycle(_row(0.007))
    rec.phase(1, "second")  # a phase boundary flushes
    assert lines() == 1 + 8
    rec.start(10.5)
    rec.cycle(_row(0.0))
    rec.flush()
    last = (tmp_path / "executed.csv").read_text().splitlines()[-1].split(",")
    assert last[:3] == ["0.500000", "1", "0.000000"]  # bus time from the first phase's start
    rec.close()


class FullDisk(io.StringIO):
    """A file on a disk that takes ``room`` characters, then refuses (ENOSPC)."""

    def __init__(self, room: int) -> None:
        super().__init__()
        self.room = room

    def write(self, text: str) -> int:
        if self.tell() + len(text) > self.room:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return super().write(text)


def _full_disk_for(monkeypatch, name: str, room: int) -> None:
    real = record._open

    def opener(path, mode="r", *args, **kwargs):
        return FullDisk(room) if Path(path).name == name else real(path, mode, *args, **kwargs)

    monkeypatch.setattr(record, "_open", opener)


def test_a_full_disk_is_a_record_error_once_and_for_all(tmp_path, monkeypatch):
    _full_disk_for(monkeypatch, "executed.csv", 2000)
    rec = FlightRecorder(tmp_path)
    rec.phase(0, "p")
    rec.start(0.0)
    with pytest.raises(RecordError, match="No space left on device"):
        for k in range(100):
            rec.cycle(_row(k * 0.001))
            rec.flush()
    with pytest.raises(RecordError):  # and from then on, every cycle
        rec.cycle(_row(1.0))
    rec.close()


# ----------------------------------------------------------------- bob run


def test_the_streamed_record_is_the_one_written_after_the_run(tiny, tmp_path):
    """executed.csv as streamed while the arm moved is byte for byte what the report
    writes from the run's records (the API's ``run.report(out)``)."""
    task, out = tiny
    from bob_opt.tasks.task import load_task

    t = load_task(task)
    run = t.plan().time(t.timing).verify().execute()
    run.report(tmp_path / "api", plots=False, replay=False)
    assert (tmp_path / "api" / "executed.csv").read_bytes() == (out / "executed.csv").read_bytes()
    report = _report(out)
    assert report["status"] == "ok" and report["stage"] == "done"
    assert report["stop"]["verified"] and report["stop"]["writes"] == 2
    events = _events(out)
    stages = [e["stage"] for e in events if e["event"] == "stage"]
    assert stages == ["loading", "planning", "timing", "verifying", "start-up", "moving", "writing"]
    assert [e["index"] for e in events if e["event"] == "phase"] == [1, 2]
    assert [e["event"] for e in events][-2:] == ["stop", "finished"] or \
        [e["event"] for e in events][-3:-1] == ["stop", "stage"]


def test_an_unwritable_out_is_exit_2_before_anything_moves(tiny, tmp_path, monkeypatch):
    task, _ = tiny
    (tmp_path / "file").write_text("")
    import bob_opt.emulator.process as process

    def no_arm(*a, **k):
        raise AssertionError("the emulated arm was started")

    monkeypatch.setattr(process.EmulatorProcess, "__init__", no_arm)
    code, _, err = _bob("run", task, "--out", tmp_path / "file" / "out")
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("bob: error: --out: cannot write"), err


def test_a_rejected_run_leaves_no_earlier_file_beside_its_report(tiny, tmp_path):
    task, _ = tiny
    out = tmp_path / "out"
    code, _, _ = _bob("run", task, "--out", out, "--no-replay")
    assert code == 0 and (out / "tracking.png").exists()
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.replace("0.22", "0.92"))  # out of reach
    code, _, err = _bob("run", bad, "--out", out)
    assert code == 3, err
    assert sorted(p.name for p in out.iterdir()) == ["events.jsonl", "report.json"]
    report = _report(out)
    assert report["status"] == "rejected" and report["stage"] == "planning"


@pytest.mark.parametrize("flush_every", [FLUSH_EVERY, float("inf")])
def test_a_full_disk_while_moving_stops_the_arm_and_exits_4(tiny, tmp_path, monkeypatch,
                                                            flush_every):
    """Phase 1 writes some 500 rows (105 kB). With room for half of them the disk fills
    in phase 1 however the wall clock times the flushes, even when only the flush at the
    phase's end comes (``inf``): that one belongs to the phase too."""
    task, _ = tiny
    monkeypatch.setattr(record, "FLUSH_EVERY", flush_every)
    _full_disk_for(monkeypatch, "executed.csv", 50_000)
    code, _, err = _bob("run", task, "--out", tmp_path / "out")
    assert code == 4
    lines = err.strip().splitlines()
    assert "Traceback" not in err and lines[-1].startswith("bob: error: cannot write"), err
    assert "No space left on device" in lines[-1] and "(phase 1: " in lines[-1], lines[-1]
    report = _report(tmp_path / "out")
    assert report["status"] == "fault" and report["fault_phase"]["index"] >= 1
    assert report["stop"]["verified"]  # the arm commanded to rest, and read back


def test_ctrl_c_while_writing_is_exit_130_interrupted_with_the_figures(tiny, tmp_path, monkeypatch):
    task, _ = tiny
    import bob_opt.report.plots as plots

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(plots, "run_plots", interrupted)
    code, _, err = _bob("run", task, "--out", tmp_path / "out")
    assert code == 130, err
    report = _report(tmp_path / "out")
    assert report["status"] == "interrupted" and report["stage"] == "writing"
    assert report["tracking_rms_deg"] and report["executed"]  # what the run did is kept
    assert (tmp_path / "out" / "executed.csv").exists()


@pytest.mark.parametrize("stage, target", [
    ("loading", "bob_opt.tasks.task.load_task"),
    ("planning", "bob_opt.tasks.task.Task.plan"),
    ("timing", "bob_opt.api.Plan.time"),
    ("verifying", "bob_opt.api.TimedPlan.verify"),
    ("start-up", "bob_opt.emulator.process.EmulatorProcess.__init__"),
])
def test_an_interrupt_at_each_stage_is_exit_130_with_the_stage(stage, target, tiny, tmp_path,
                                                                monkeypatch):
    task, _ = tiny

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(target, interrupted)
    code, _, err = _bob("run", task, "--out", tmp_path / "out")
    assert code == 130, err
    report = _report(tmp_path / "out")
    assert report["status"] == "interrupted" and report["stage"] == stage, report


def test_a_bug_at_any_stage_still_ends_the_record_as_a_fault(tiny, tmp_path, monkeypatch):
    """An exception that is not the project's (a bug) while planning: it propagates, with
    its traceback, and report.json says fault, the stage and the error, not running."""
    task, _ = tiny

    def broken(*a, **k):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr("bob_opt.tasks.task.Task.plan", broken)
    with pytest.raises(ZeroDivisionError):
        _bob("run", task, "--out", tmp_path / "out")
    report = _report(tmp_path / "out")
    assert report["status"] == "fault" and report["stage"] == "planning", report
    assert report["faults"] == ["internal error while planning: ZeroDivisionError: a bug"]


def _spawn(task, out, *extra):
    return subprocess.Popen([sys.executable, "-m", "bob_opt.cli", "run", str(task), "--out",
                             str(out), "--no-plots", "--no-replay", *extra],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _await(proc, text: str) -> None:
    while True:
        line = proc.stderr.readline()
        assert line, f"{text!r} never came"
        if text in line:
            return


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_while_planning_ends_the_run_interrupted(sig, tiny, tmp_path):
    """SIGTERM (or SIGINT) once planning has begun: exit 130 and the stage it came in.
    (How soon it acts is a figure, in the README; here, only what it does.)"""
    task, _ = tiny
    proc = _spawn(task, tmp_path / "out")
    _await(proc, "bob: planning")
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    report = _report(tmp_path / "out")
    assert report["status"] == "interrupted" and report["stage"] in (
        "planning", "timing", "verifying", "start-up", "moving"), report
    assert signal.Signals(sig).name in report["faults"][0]


@pytest.mark.slow
def test_sigkill_at_10_instants_leaves_a_prefix_of_the_record(tiny, tmp_path):
    """SIGKILL at 10 instants of the motion: report.json says ``running`` (a reader
    can tell the run is incomplete), and executed.csv holds whole rows, each the same as
    the full run's (simulated time: exact), up to where the kill came. The ten runs go
    side by side, each killed its own time after its first phase began."""
    import threading

    task, nominal = tiny
    full = (nominal / "executed.csv").read_text().splitlines(keepends=True)
    delays = [0.0, 0.1, 0.25, 0.4, 0.6, 0.8, 1.0, 1.3, 1.6, 2.0]
    outs = [tmp_path / f"kill{k}" for k in range(len(delays))]

    def kill_after(out, delay):
        proc = _spawn(task, out)
        _await(proc, "[1/")
        time.sleep(delay)
        proc.kill()
        proc.communicate(timeout=120)

    threads = [threading.Thread(target=kill_after, args=a) for a in zip(outs, delays)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=300)
    seen = []
    for out in outs:
        report = _report(out)
        text = (out / "executed.csv").read_text() if (out / "executed.csv").exists() else ""
        rows = text.splitlines(keepends=True)
        if report["status"] != "running":  # on a fast machine the run was over first
            assert report["status"] == "ok" and rows == full
            continue
        if rows and not rows[-1].endswith("\n"):
            rows = rows[:-1]  # a row cut by the kill: a reader drops it
        assert rows == full[:len(rows)]
        seen.append(len(rows))
    assert len(seen) >= 7 and max(seen) > 100  # killed while the arm moved, and recorded


def test_a_fault_before_the_port_is_open_is_labelled_start_up(tiny, tmp_path):
    task, _ = tiny
    code, _, err = _bob("run", task, "--port", "/dev/nope", "--out", tmp_path / "out")
    assert code == 4 and err.count("bob: error") == 1 and "cannot open /dev/nope" in err
    report = _report(tmp_path / "out")
    assert report["status"] == "fault" and report["stage"] == "start-up"
    assert not report["executed"]


def test_the_collector_leaves_what_existed_before_the_run_alone_while_it_moves(tiny):
    """A full collection over the plan's objects stalls the loop for tens of ms; while
    the arm moves they are frozen (skipped by the collector), and given back after."""
    import gc

    from bob_opt.control.run import execute_plan
    from bob_opt.tasks.task import load_task

    task, _ = tiny
    t = load_task(task)
    verified = t.plan().time(t.timing).verify()
    frozen = []

    class Sink:  # (the count walks the frozen objects: once per phase, as it starts)
        def phase(self, index, name): pass
        def event(self, kind, **fields): pass
        def start(self, t0): frozen.append(gc.get_freeze_count())
        def flush(self): pass
        def cycle(self, row): pass

    before = gc.get_freeze_count()
    run = execute_plan(verified, progress=False, sink=Sink())
    assert run.outcome == "ok"
    assert len(frozen) == 2 and min(frozen) > 10_000  # the plan, its worlds, the modules
    assert gc.get_freeze_count() == before

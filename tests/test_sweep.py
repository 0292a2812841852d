"""Sweeps of seeded cases (bob_opt.bench.sweep): stored as they finish, resumed where
they stopped, identical however they run (serially, on local processes, on Ray), and no
case lost to a worker that dies."""

import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from bob_opt.bench.sweep import TRIES, load, run_cases, write_results


@dataclass(frozen=True)
class Case:
    index: int
    seed: int = 0
    marker: str = ""  # a file: its case kills its worker once, while the file is absent
    always_dies: bool = False
    interrupted: str = ""  # a file: while it is absent, its case's run is interrupted

    @property
    def key(self) -> str:
        return f"case{self.index:04d}"


def timing_case(case: Case) -> dict:
    """A real, cheap case: TOPP-RA over random vias of a seeded generator."""
    from bob_opt.timing import time_path

    if case.always_dies:
        os._exit(3)
    if case.seed < 0:
        raise ValueError("a negative seed")
    if case.interrupted and not Path(case.interrupted).exists():
        return {"key": case.key, "status": "interrupted"}  # a Ctrl-C or a kill, mid-run
    if case.marker and not Path(case.marker).exists():
        Path(case.marker).write_text("died once")
        os._exit(3)
    rng = np.random.default_rng([case.seed, case.index])
    vias = np.cumsum(rng.uniform(-0.3, 0.3, (4, 4)), axis=0)
    traj = time_path(vias, "toppra")
    return {"key": case.key, "status": "ok", "duration_s": traj.duration,
            "peak": float(np.abs(traj.velocity(np.linspace(0, traj.duration, 50))).max()),
            "wall_s": 0.001 * case.index}


def test_a_sweep_stores_each_case_and_a_rerun_runs_only_the_missing(tmp_path):
    cases = [Case(i) for i in range(6)]
    said = []
    first = run_cases(cases, timing_case, tmp_path / "s.jsonl", echo=said.append)
    assert "6 cases: 0 stored" in said[0] and "6 to run" in said[0]
    assert [r["key"] for r in first] == [c.key for c in cases]
    assert "[6/6]" in said[-1] and "0 failed, 0 left" in said[-1]
    store = tmp_path / "s.jsonl"
    lines = store.read_text().splitlines()
    store.write_text("\n".join(lines[:3]) + "\n" + lines[3][:25])  # killed mid-write
    said.clear()
    again = run_cases(cases, timing_case, store, echo=said.append)
    assert "3 stored" in said[0] and "3 to run" in said[0]
    assert again == first and len(store.read_text().splitlines()) == 6
    assert set(load(store)) == {c.key for c in cases}


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_case_that_raises_is_recorded_with_its_error_and_the_rest_run(tmp_path, jobs):
    cases = [Case(0), Case(1, seed=-1), Case(2)]
    records = run_cases(cases, timing_case, tmp_path / "s.jsonl", jobs=jobs, echo=lambda s: None)
    assert [r["status"] for r in records] == ["ok", "error", "ok"]
    assert records[1]["error"] == "ValueError: a negative seed"
    assert records[1]["index"] == 1 and records[1]["seed"] == -1  # the case's own fields


@pytest.mark.parametrize("jobs", [1, 2])
def test_an_interrupted_run_stops_the_sweep_and_is_not_stored_as_an_outcome(tmp_path, jobs):
    """A Ctrl-C or a kill interrupts the case that is running (its run stops the arm and
    says "interrupted"): the sweep stops there, that case is not stored (it would count
    as an outcome, and never be run again), and the same command then runs it."""
    flag = tmp_path / "go on"
    cases = [Case(0), Case(1), Case(2, interrupted=str(flag)), Case(3)]
    store = tmp_path / "s.jsonl"
    said = []
    with pytest.raises(KeyboardInterrupt):
        run_cases(cases, timing_case, store, jobs=jobs, echo=said.append)
    assert "case0002: interrupted, not stored; the sweep stops" in said[-1]
    stored = load(store)
    assert "case0002" not in stored and {"case0000", "case0001"} <= set(stored)
    assert all(r["status"] == "ok" for r in stored.values())
    flag.write_text("")
    said.clear()
    records = run_cases(cases, timing_case, store, jobs=jobs, echo=said.append)
    assert [r["status"] for r in records] == ["ok"] * 4
    assert f"{4 - len(stored)} to run" in said[0]
    # a store written before interruptions stopped a sweep: its interrupted case runs again
    lines = [json.loads(line) for line in store.read_text().splitlines()]
    lines[1]["status"] = "interrupted"
    store.write_text("".join(json.dumps(r) + "\n" for r in lines))
    said.clear()
    assert run_cases(cases, timing_case, store, jobs=jobs, echo=said.append) == records
    assert "3 stored" in said[0] and "1 to run" in said[0]


def test_records_made_by_other_code_are_not_reused(tmp_path, monkeypatch):
    from bob_opt.bench import sweep

    cases = [Case(i) for i in range(3)]
    first = run_cases(cases, timing_case, tmp_path / "s.jsonl", echo=lambda s: None)
    assert {r["version"] for r in first} == {sweep.code_version()}
    monkeypatch.setattr(sweep, "code_version", lambda: "another-program")
    said = []
    again = run_cases(cases, timing_case, tmp_path / "s.jsonl", echo=said.append)
    assert "0 stored" in said[0] and "3 to run" in said[0]
    assert {r["version"] for r in again} == {"another-program"}


def test_local_processes_give_the_serial_results_and_a_dying_worker_is_retried(tmp_path):
    cases = [Case(i) for i in range(8)]
    serial = run_cases(cases, timing_case, tmp_path / "serial.jsonl", echo=lambda s: None)
    marked = [Case(i, marker=str(tmp_path / "died") if i == 5 else "") for i in range(8)]
    pool = run_cases(marked, timing_case, tmp_path / "pool.jsonl", jobs=2, echo=lambda s: None)
    assert (tmp_path / "died").exists()  # case 5's first worker died
    assert pool == serial
    write_results(serial, tmp_path / "a.jsonl")
    write_results(list(reversed(pool)), tmp_path / "b.jsonl")
    assert (tmp_path / "a.jsonl").read_bytes() == (tmp_path / "b.jsonl").read_bytes()
    assert "wall_s" not in (tmp_path / "a.jsonl").read_text()


def test_a_case_that_always_kills_its_worker_is_recorded_not_lost(tmp_path):
    cases = [Case(0), Case(1, always_dies=True), Case(2)]
    records = run_cases(cases, timing_case, tmp_path / "s.jsonl", jobs=2, echo=lambda s: None)
    assert [r["status"] for r in records] == ["ok", "error", "ok"]
    assert f"died {TRIES} times" in records[1]["error"]
    said = []  # run again: the failed case is tried again, the others are kept
    run_cases(cases, timing_case, tmp_path / "s.jsonl", jobs=2, echo=said.append)
    assert "3 cases: 2 stored" in said[0] and "1 to run" in said[0]


@pytest.mark.slow
def test_a_sweep_on_local_ray_is_the_serial_sweep_and_survives_a_dying_worker(tmp_path):
    ray = pytest.importorskip("ray", reason="Ray is the cluster extra: pip install -e '.[cluster]'")
    import ray.cloudpickle

    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the test's own cases
    cases = [Case(i, seed=1, marker=str(tmp_path / "died") if i == 17 else "") for i in range(200)]
    plain = [Case(i, seed=1) for i in range(200)]
    serial = run_cases(plain, timing_case, tmp_path / "serial.jsonl", echo=lambda s: None)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        said = []
        on_ray = run_cases(cases, timing_case, tmp_path / "ray.jsonl", ray="auto", echo=said.append)
    finally:
        ray.shutdown()
    assert (tmp_path / "died").exists()  # one worker died mid-case, and its case was retried
    assert "200 to run on Ray" in said[0] and "[200/200]" in said[-1]
    assert on_ray == serial
    write_results(serial, tmp_path / "a.jsonl")
    write_results(on_ray, tmp_path / "b.jsonl")
    assert (tmp_path / "a.jsonl").read_bytes() == (tmp_path / "b.jsonl").read_bytes()
    assert len({json.loads(line)["key"] for line in (tmp_path / "ray.jsonl").read_text().splitlines()}) == 200

"""A first run's kernels compiled by a second process (bob_opt._precompile and its helper,
``python -m bob_opt.cli.precompile``)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from bob_opt import _precompile
from bob_opt.cli import precompile as helper


@pytest.fixture
def fresh(monkeypatch, tmp_path):
    """No helper started in this process yet; ``fake(body)`` makes the helper a script."""
    monkeypatch.setattr(_precompile, "_helper", None)
    monkeypatch.setattr(_precompile, "_named", set())
    monkeypatch.setattr(_precompile, "_waited", 0.0)
    monkeypatch.delenv("BOB_OPT_PRECOMPILE", raising=False)

    def fake(body: str) -> None:
        (tmp_path / "fake_helper.py").write_text(body)
        monkeypatch.setattr(_precompile, "HELPER", "fake_helper")
        monkeypatch.setenv("PYTHONPATH", str(tmp_path))

    yield fake
    _precompile.stop()


NAMES_THEN_HANG = """import sys, time
for name in sys.argv[1:]:
    print(name, flush=True)
time.sleep(600)
"""


def test_ready_returns_once_the_helper_names_the_group(fresh):
    fresh(NAMES_THEN_HANG)
    _precompile.start(["bounds", "motion"])
    _precompile.ready("motion")
    assert _precompile._named == {"bounds", "motion"}
    _precompile.ready("bounds")  # named already: no read
    running = _precompile._helper
    assert running is not None and running.poll() is None
    _precompile.stop()
    assert running.poll() is not None and _precompile._helper is None


def test_a_group_the_helper_ends_without_naming_is_not_waited_for_again(fresh):
    fresh("import sys\nprint('bounds', flush=True)\n")
    _precompile.start(["bounds", "motion"])
    _precompile.ready("motion")  # the helper ends: EOF
    assert _precompile._helper is None and _precompile._named == {"bounds"}
    _precompile.ready("monitor")  # no helper: at once


def test_a_silent_helper_is_given_up_after_the_wait(fresh, monkeypatch):
    fresh("import time\ntime.sleep(600)\n")
    monkeypatch.setattr(_precompile, "WAIT", 0.2)
    _precompile.start(["bounds"])
    running = _precompile._helper
    _precompile.ready("bounds")
    assert _precompile._helper is None and running.poll() is not None


def test_start_is_off_with_the_environment_switch_and_once_per_process(fresh, monkeypatch):
    fresh(NAMES_THEN_HANG)
    monkeypatch.setenv("BOB_OPT_PRECOMPILE", "0")
    _precompile.start(["bounds"])
    assert _precompile._helper is None
    _precompile.ready("bounds")
    monkeypatch.delenv("BOB_OPT_PRECOMPILE")
    _precompile.start(["bounds"])
    first = _precompile._helper
    _precompile.start(["bounds"])
    assert _precompile._helper is first


def test_the_helper_refuses_a_group_it_does_not_know(capsys):
    assert helper.main(["bounds", "everything"]) == 2
    assert "unknown kernel groups: everything" in capsys.readouterr().err


_COMPILES = """
import sys
from numba.core import event
from bob_opt.tasks.task import load_task

seen = []

class Listener(event.Listener):
    def on_start(self, ev):
        seen.append(ev.data["dispatcher"].py_func.__qualname__)
    def on_end(self, ev):
        pass

event.register("numba:compile", Listener())
task = load_task(sys.argv[1])
run = task.plan().time(task.timing).verify().execute(progress=False)
print(run.outcome, ",".join(sorted(set(seen))) or "-")
"""


@pytest.mark.slow
def test_after_the_helper_a_run_compiles_none_of_its_kernels(tmp_path):
    """The helper's warm-ups give each kernel the argument types the run's own calls have:
    a run on the cache the helper filled finds every one of them there."""
    from bob_opt.bench.record_bench import TASK

    task = tmp_path / "tiny.toml"
    task.write_text(TASK)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    env.pop("BOB_OPT_PRECOMPILE", None)
    named = subprocess.run([sys.executable, "-m", _precompile.HELPER, *helper.GROUPS],
                           env=env, capture_output=True, text=True, timeout=600)
    assert named.returncode == 0, named.stderr[-2000:]
    assert named.stdout.split() == list(helper.GROUPS)
    done = subprocess.run([sys.executable, "-c", _COMPILES, str(task)], env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    outcome, compiled = done.stdout.split()[-2:]
    assert outcome == "ok"
    kernels = {"_pair_bounds", "_lowest", "_coarse", "_walk_points", "tip_deviation",
               "place_bodies"}
    assert not kernels & set(compiled.split(",")), compiled

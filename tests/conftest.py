"""Shared fixtures: the default model, seeded reachable targets per tool, and one
``bob run`` of each shipped task on the emulated arm (simulated time)."""

from __future__ import annotations

import os
from pathlib import Path
import tempfile

import numpy as np
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
# generated files (the emulated arm's MJCF) are cached in a folder of this session's
# own, which the emulator processes inherit: no test reads what an earlier program wrote
os.environ["BOB_OPT_CACHE"] = tempfile.mkdtemp(prefix="bob_opt_cache_")

from bob_opt.bench.common import reachable_targets  # noqa: E402
from bob_opt.model.arm_model import default_model  # noqa: E402

TOOLS = ("standard", "offset", "pen", "buzzer")


@pytest.fixture(scope="session")
def model():
    return default_model()


@pytest.fixture(scope="session", params=TOOLS)
def tool_targets(request, model):
    """(tool, positions (n,3), pitches (n,), q (n,4)): 1000 seeded reachable targets."""
    p, phi, q = reachable_targets(model, request.param, 1000, seed=1234)
    return request.param, p, phi, q


@pytest.fixture
def rng():
    return np.random.default_rng(42)


@pytest.fixture(scope="session")
def shipped_runs(tmp_path_factory):
    """{task name: (exit code, output folder, stdout)}, each shipped task run once by
    ``bob run`` on the emulated arm, in simulated time. Once per test run: the xdist
    workers share the folders. Each task has its own lock: a worker runs every task no
    other worker is running, then waits for the rest, so two workers make the four runs
    side by side. Tests only read them."""
    import fcntl
    import io
    import json
    from contextlib import redirect_stderr, redirect_stdout

    from bob_opt import cli

    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent  # this run's folder, above each worker's own
    shared = root / "shipped_runs"
    shared.mkdir(exist_ok=True)
    tasks = Path(__file__).resolve().parent.parent / "tasks"

    def made(name: str, wait: bool):
        """The task's run, made here if no other worker has it; None if one is making it
        (and not ``wait``)."""
        done = shared / f"{name}.json"
        with open(shared / f"{name}.lock", "w") as lock:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
            except BlockingIOError:
                return None  # another worker is making it
            if not done.is_file():
                out_dir = shared / name
                out_dir.mkdir(exist_ok=True)
                out = io.StringIO()
                with redirect_stdout(out), redirect_stderr(io.StringIO()):
                    code = cli.main(["run", str(tasks / f"{name}.toml"), "--out", str(out_dir)])
                done.write_text(json.dumps([code, str(out_dir), out.getvalue()]))
            code, out_dir, stdout = json.loads(done.read_text())
            return code, Path(out_dir), stdout

    names = ("square", "pick_and_place", "drawing", "buzz_wire")
    runs = {name: made(name, wait=False) for name in names}
    return {name: run if run is not None else made(name, wait=True) for name, run in runs.items()}


class ShippedTasks:
    """The shipped tasks planned, timed and verified once per test session, each stage
    on demand: ``plan(name)``, ``timed(name, method)``, ``verified(name, method)``
    (method None: the task file's). Tests only read them."""

    TASKS = ("square", "pick_and_place", "drawing", "buzz_wire")

    def __init__(self) -> None:
        from pathlib import Path

        self.folder = Path(__file__).resolve().parent.parent / "tasks"
        self._cache: dict = {}

    def _get(self, key, make):
        if key not in self._cache:
            self._cache[key] = make()
        return self._cache[key]

    def task(self, name: str):
        from bob_opt.tasks.task import load_task

        return self._get(("task", name), lambda: load_task(self.folder / f"{name}.toml"))

    def plan(self, name: str):
        return self._get(("plan", name), lambda: self.task(name).plan())

    def timed(self, name: str, method: str | None = None):
        method = method or self.task(name).timing
        return self._get(("timed", name, method), lambda: self.plan(name).time(method))

    def verified(self, name: str, method: str | None = None):
        method = method or self.task(name).timing
        return self._get(("verified", name, method), lambda: self.timed(name, method).verify())


@pytest.fixture(scope="session")
def shipped():
    """:class:`ShippedTasks`: the shipped tasks' plans, timed plans and verified plans,
    each computed once per session."""
    return ShippedTasks()


@pytest.fixture(scope="session")
def chromium():
    """Debian's Chromium; installed by .ci/install-chromium when the machine lacks it."""
    import subprocess

    from bob_opt.bench.browser import chromium_path

    if chromium_path() is None:
        script = Path(__file__).resolve().parent.parent / ".ci" / "install-chromium"
        done = subprocess.run(["bash", str(script)], capture_output=True, text=True)
        assert done.returncode == 0, f"no chromium for the browser test: {done.stderr.strip()}"
    return chromium_path()

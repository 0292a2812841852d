"""Shared fixtures: the default model, seeded reachable targets per tool, and one
``bob run`` of each shipped task on the emulated arm (simulated time)."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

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
    ``bob run`` on the emulated arm, in simulated time."""
    import io
    from contextlib import redirect_stderr, redirect_stdout
    from pathlib import Path

    from bob_opt import cli

    tasks = Path(__file__).resolve().parent.parent / "tasks"
    runs = {}
    for name in ("square", "pick_and_place", "drawing", "buzz_wire"):
        out_dir = tmp_path_factory.mktemp(name)
        out = io.StringIO()
        with redirect_stdout(out), redirect_stderr(io.StringIO()):
            code = cli.main(["run", str(tasks / f"{name}.toml"), "--out", str(out_dir)])
        runs[name] = (code, out_dir, out.getvalue())
    return runs

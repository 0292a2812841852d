"""Shared fixtures: the default model and seeded reachable targets per tool."""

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

"""Shared fixtures: the paper scenario and the Girona 500 parameters."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

os.environ.setdefault("MAVLINK20", "1")

# CI runs the property tests on a fixed seed, so a run is reproducible; locally they explore.
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "missions"


@pytest.fixture(scope="session")
def paper_yaml() -> Path:
    return MISSIONS / "paper.yaml"


@pytest.fixture(scope="session")
def girona():
    from sim_bridge.sim.scenario import load_scenario

    return load_scenario(MISSIONS / "paper.yaml").vehicle

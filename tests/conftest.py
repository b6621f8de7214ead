"""Shared fixtures: the paper scenario and the Girona 500 parameters."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "missions"


@pytest.fixture(scope="session")
def paper_yaml() -> Path:
    return MISSIONS / "paper.yaml"


@pytest.fixture(scope="session")
def girona():
    from sim_bridge.scenario import load_scenario

    return load_scenario(MISSIONS / "paper.yaml").vehicle

"""Shared fixtures: the paper scenario and the Girona 500 parameters, and a silent port."""

from __future__ import annotations

import os
import socket
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import settings

os.environ.setdefault("MAVLINK20", "1")

# Property tests. No deadline in either profile: an example's wall time says nothing about
# its result, and a loaded machine stretches it tenfold. `dev` (the default) explores new
# examples on every run and keeps the failing ones in .hypothesis/; `ci`, which .ci/run
# selects (`make test PYTEST_ARGS=--hypothesis-profile=ci`), draws each test's examples
# from a seed fixed by the test itself (derandomize), so every run checks the same cases,
# keeps no example database, and prints the blob that reproduces a failure.
settings.register_profile("dev", deadline=None)
settings.register_profile("ci", deadline=None, derandomize=True, database=None, print_blob=True)
settings.load_profile("dev")

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "missions"


@pytest.fixture
def silent_port() -> Iterator[int]:
    """A loopback UDP port held open for the test and never read: an autopilot that does not
    answer (a port that was merely free could be bound by another process meanwhile)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        yield int(sock.getsockname()[1])


@pytest.fixture(scope="session")
def paper_yaml() -> Path:
    return MISSIONS / "paper.yaml"


@pytest.fixture(scope="session")
def girona():
    from sim_bridge.sim.scenario import load_scenario

    return load_scenario(MISSIONS / "paper.yaml").vehicle

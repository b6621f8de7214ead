"""Shared fixtures: the paper scenario and the Girona 500 parameters, a silent port, and
the demo's loop run in real time three ways at once (`realtime_runs`)."""

from __future__ import annotations

import os
import socket
import traceback
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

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


# --- the loop over UDP in real time, three runs at once --------------------------------------

#: The bad radio of tests/test_lossy_loop.py on the bridge's link to the companion.
LOSSY_RADIO = "loss=0.2&delay_ms=50&seed=4"


@dataclass(frozen=True)
class RealtimeRun:
    """One `run_demo` of `realtime_runs`: its folder, and its result or what went wrong."""

    out_dir: Path
    radio: str
    result: Any = None  # sim_bridge.lab.demo.DemoResult
    error: str | None = None

    def done(self) -> Any:
        """The DemoResult; the test fails with the run's error if it did not complete."""
        if self.error is not None:
            pytest.fail(f"the run in {self.out_dir} failed: {self.error}")
        return self.result


@pytest.fixture(scope="session")
def realtime_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, RealtimeRun]:
    """The demo's loop (`run_demo`: bridge and companion as processes over UDP loopback) at
    --speedup 1, three runs at the same time: "clean" (the paper mission), "radio" (the
    same behind `LOSSY_RADIO`) and "depths" (missions/paper_depths.yaml). Concurrent, so
    that the runs compared with each other saw the same machine load, and the suite waits
    for one mission's wall time (about 65 s) instead of three. Real time, because a stall
    of the machine is then as long in vehicle time as in wall time (at --speedup 5 it is
    five times longer, and the loop runs open that long).

    Used by tests/test_depth_loop.py, test_lossy_loop.py and test_sitl_loop.py."""
    from sim_bridge.lab.demo import run_demo

    specs = {
        "clean": ("paper", ""),
        "radio": ("paper", LOSSY_RADIO),
        "depths": ("paper_depths", ""),
    }

    def run(name: str, mission: str, radio: str) -> RealtimeRun:
        out = tmp_path_factory.mktemp(f"realtime-{name}")
        try:
            result = run_demo(
                out, scenario=MISSIONS / f"{mission}.yaml",
                mission=MISSIONS / f"{mission}.waypoints", speedup=1.0, timeout_s=300.0,
                figures=False, companion_radio=radio,
            )  # fmt: skip
        except Exception as exc:  # reported by the test that uses the run
            return RealtimeRun(out, radio, error="".join(traceback.format_exception(exc)))
        return RealtimeRun(out, radio, result=result)

    with ThreadPoolExecutor(len(specs)) as pool:
        futures = {name: pool.submit(run, name, *spec) for name, spec in specs.items()}
        return {name: future.result() for name, future in futures.items()}

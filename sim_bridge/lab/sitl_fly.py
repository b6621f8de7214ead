"""The real-SITL harness's flight (`sitl_ardusub`'s docstring, step 5): whoever flies the
uploaded mission, until it is complete or the run's budget is spent.

The budget is vehicle time (`GroundStation.t_s`, the autopilot's `time_boot_ms`) from the
upload, so a run sped up ends where a real-time one would; the wall clock bounds only a
hang (a SITL that stopped stepping): `WALL_MARGIN` times the budget at the speed-up asked
for, plus `WALL_SLACK_S`.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Final

from sim_bridge.lab.sitl_gcs import MODE_AUTO, GroundStation, LineReader, SitlError, stop_process
from sim_bridge.lab.sitl_missions import SitlMission

if TYPE_CHECKING:
    from sim_bridge.lab.sitl_ardusub import RunSpec

COMPANION_URL: Final = "tcp:127.0.0.1:5762"
#: The wall-clock deadline against a hang, in budgets at the speed-up asked for: a loaded
#: machine runs the SITL slower than asked, never three times slower (measured under 1.5).
WALL_MARGIN: Final = 3.0
#: ... plus this, for a run's first wall seconds (connections, processes) [s].
WALL_SLACK_S: Final = 60.0


class Flight:
    """Whether a flight is over: its vehicle-time budget from `t0_s`, and the wall
    deadline against a hang (module docstring)."""

    def __init__(self, gcs: GroundStation, budget_s: float, speedup: float) -> None:
        self.gcs = gcs
        self.t0_s = gcs.t_s
        self.budget_s = budget_s
        self._deadline = time.monotonic() + WALL_MARGIN * budget_s / speedup + WALL_SLACK_S

    def over(self) -> bool:
        if self.gcs.t_s - self.t0_s > self.budget_s:
            return True
        if time.monotonic() > self._deadline:
            raise SitlError(
                f"the vehicle's clock stood still: {self.gcs.t_s - self.t0_s:.1f} s of "
                f"{self.budget_s:g} s of vehicle time by the wall deadline"
            )
        return False


def fly_auto(
    gcs: GroundStation, mission: SitlMission, flight: Flight
) -> tuple[float, float, bool, float | None]:
    """AUTO: the ground station arms (the drifting start: for the first time) and switches
    to AUTO; done at MISSION_ITEM_REACHED of the last item. (start, end, completed, when
    AUTO said waypoint 1)."""
    gcs.arm(60.0)  # the drifting start: disarmed until now (hold: armed already)
    t_start = gcs.set_mode(MODE_AUTO, 10.0)
    last = len(mission.waypoints_ne_m)
    while not any(seq == last for _, seq in gcs.reached):
        if flight.over():
            break
        gcs.pump(0.2)
    done = [t for t, seq in gcs.reached if seq == last]
    wp1 = [t for t, seq in gcs.reached if seq == 1]  # its own WPNAV_RADIUS
    return t_start, done[0] if done else gcs.t_s, bool(done), wp1[0] if wp1 else None


def start_companion(spec: RunSpec, out_dir: Path) -> tuple[subprocess.Popen[str], LineReader]:
    """`selos-companion run --engage` on the companion's port, its stderr read into
    companion.log."""
    cmd = [sys.executable, "-m", "companion.cli", "run", "--connect", COMPANION_URL]
    cmd += ["--engage", "--log", str(out_dir / "companion.mcap")]
    if spec.config:
        cmd += ["--config", spec.config]
    companion = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=out_dir
    )
    reader = LineReader(companion.stderr, out_dir / "companion.log")
    reader.start()
    return companion, reader


def fly_companion(
    gcs: GroundStation,
    spec: RunSpec,
    out_dir: Path,
    flight: Flight,
    started: tuple[subprocess.Popen[str], LineReader] | None = None,
) -> tuple[float, float, bool, float | None]:
    """The companion flies the uploaded mission (`started`: already running, since the
    start began, as on a vehicle whose companion runs from its boot); done when it says
    "mission complete"."""
    companion, reader = started if started is not None else start_companion(spec, out_dir)
    try:
        while reader.find("mission complete") is None:
            if flight.over() or companion.poll() is not None:
                break
            gcs.pump(0.2)
        engaged = reader.find("engaged:")
        finished = reader.find("mission complete")
        if engaged is None:
            raise SitlError("the companion never engaged (see companion.log)")
        t_end = finished if finished is not None else gcs.t_s
        # it heads for waypoint 2: waypoint 1 is behind it by its own acceptance
        return engaged, t_end, finished is not None, reader.find("waypoint 2/")
    finally:
        stop_process(companion)
        reader.join(10.0)

"""Long link outages mid-mission: the companion's link to the autopilot silent both ways
for a minute and for ten, then back.

In vehicle time, against the bridge's vehicle in-process (`LoopbackLink.paused` drops
everything both ways; what the companion sent meanwhile is kept in `lost`): the setpoints
stop with the samples, the operator is told within the staleness limit, the autopilot's
own GUIDED timeout (3 s, velocity to zero, heading held: ArduSub's `guided_vel_control_run`,
MAVLINK.md "Setpoints") stops the vehicle's surge over ground, and on return the companion
heads again for the waypoint it was heading for, then completes the mission. The bridge's
Girona 500 is underactuated: holding zero surge it drifts across its heading with the
current, so the return starts from well off the track.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from companion.missions.geodesy import geodetic_from_ned
from companion.missions.model import Mission, MissionItem
from companion.run.engage import Phase
from companion.run.runner import Runner
from companion.settings import AUTOPILOT_SETPOINT_TIMEOUT_S, CompanionConfig
from sim_bridge.mavlink.ardusub import VehicleCore
from sim_bridge.mavlink.ardusub_state import VehicleOptions
from sim_bridge.mavlink.loopback import LoopbackLink
from sim_bridge.mavlink.types import SubMode
from sim_bridge.sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
STEP_S = 0.05
#: One step of the loop, with room for the rounding of vehicle times summed step by step.
ONE_STEP_S = STEP_S + 1e-9
#: The lawnmower's lanes (missions/lawnmower.yaml: 0.6 m/s across them).
LANES = [(0.0, 0.0), (30.0, 0.0), (30.0, 5.0), (0.0, 5.0), (0.0, 10.0), (30.0, 10.0)]


def lawnmower_mission(lat0_deg: float, lon0_deg: float) -> Mission:
    home = MissionItem.global_position(
        seq=0, lat_deg=lat0_deg, lon_deg=lon0_deg, alt_m=0.0, frame=0
    )
    items = []
    for seq, (north, east) in enumerate(LANES, start=1):
        lat, lon = geodetic_from_ned(north, east, lat0_deg, lon0_deg)
        items.append(MissionItem.global_position(seq=seq, lat_deg=lat, lon_deg=lon, alt_m=0.0))
    return Mission(home=home, items=tuple(items))


class Clock:
    """The companion's wall clock, moved by the test with the vehicle's."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class Outage:
    """The lawnmower scenario's vehicle, the companion, and what was said when (in the
    vehicle's time)."""

    def __init__(self) -> None:
        scenario = load_scenario(ROOT / "missions" / "lawnmower.yaml")
        self.clock = Clock()
        self.link = LoopbackLink(VehicleCore(scenario, VehicleOptions()), wall=self.clock)
        self.link.gcs_upload(
            lawnmower_mission(scenario.origin_lat_deg, scenario.origin_lon_deg)
        )
        self.said: list[tuple[float, str]] = []
        self.runner = Runner(
            CompanionConfig(),
            self.link,
            auto_engage=True,
            report=lambda line: self.said.append((self.vehicle.t_s, line)),
            clock=self.clock,
        )

    @property
    def vehicle(self) -> VehicleCore:
        return self.link.vehicle

    def run(self, seconds: float, until=None, each=None) -> None:
        for _ in range(round(seconds / STEP_S)):
            self.link.advance(STEP_S)
            self.clock.t += STEP_S
            self.runner.step(0.0)
            if each is not None:
                each()
            if until is not None and until():
                return

    def first_said(self, text: str, since_s: float) -> float:
        """Vehicle time at which `text` was first said at or after `since_s`."""
        return next(t for t, line in self.said if t >= since_s and text in line)

    def setpoint_times(self) -> list[float]:
        return [
            t for t, m in self.link.received if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
        ]


@pytest.mark.slow
@pytest.mark.parametrize("outage_s", [60.0, 600.0])
def test_a_long_outage_stops_the_setpoints_the_vehicle_holds_and_the_mission_resumes(
    outage_s: float,
) -> None:
    w = Outage()
    follower = w.runner.follower
    # GIVEN the companion half-way along the second lane (heading for waypoint 3 of 6)
    w.run(120.0, until=lambda: follower.progress == 2 and w.vehicle.nav().north_m > 15.0)
    assert follower.phase is Phase.ENGAGED and follower.progress == 2
    heading_for = follower.progress
    # WHEN the link goes silent both ways
    t0 = w.vehicle.t_s
    w.link.paused = True
    surge: list[tuple[float, float, float]] = []  # (t, ground surge m/s, yaw rad)

    def watch() -> None:
        nav = w.vehicle.nav()
        along = nav.vel_north_m_s * math.cos(nav.yaw_rad) + nav.vel_east_m_s * math.sin(
            nav.yaw_rad
        )
        surge.append((w.vehicle.t_s, along, nav.yaw_rad))

    w.run(outage_s, each=watch)
    # THEN the companion sent no setpoint into the silence (it steers one per sample, and
    # no sample came), but kept its heartbeat
    lost = [m.get_type() for _, m in w.link.lost]
    assert "SET_POSITION_TARGET_LOCAL_NED" not in lost and "HEARTBEAT" in lost
    assert max(w.setpoint_times()) <= t0
    # AND the operator was told within the staleness limit (0.5 s of vehicle time, plus a
    # step of 50 ms), and that the autopilot fell silent after its 3 s (heartbeats are 1 Hz)
    stale_after_s = w.runner.config.link.stale_after_s
    assert w.first_said("telemetry stale", t0) - t0 <= stale_after_s + ONE_STEP_S
    assert w.first_said("autopilot silent for 3 s", t0) - t0 <= 3.0 + 1.0 + ONE_STEP_S
    # AND the autopilot stopped the vehicle itself: GUIDED and armed throughout, its
    # velocity target zeroed at its 3 s timeout, the surge over ground near zero within 3 s
    # more (the bridge's surge loop), the heading held
    assert (w.vehicle.mode, w.vehicle.armed) == (SubMode.GUIDED, True)
    settled = [(u, yaw) for t, u, yaw in surge if t >= t0 + AUTOPILOT_SETPOINT_TIMEOUT_S + 3.0]
    assert max(abs(u) for u, _ in settled) < 0.05
    yaws = [yaw for _, yaw in settled]
    assert max(yaws) - min(yaws) < math.radians(2.0)
    drifted_m = math.dist(
        (w.vehicle.nav().north_m, w.vehicle.nav().east_m), LANES[2]
    )  # the current carried it sideways
    assert drifted_m > 0.3 * outage_s
    # WHEN the link comes back
    t1 = w.vehicle.t_s
    w.link.paused = False
    w.run(1.0)
    # THEN the companion says so, and heads again for the waypoint it was heading for (not
    # the ones the drift carried it past), re-planned from where the vehicle is
    assert w.first_said(f"telemetry back after {outage_s:.1f} s", t1) - t1 <= ONE_STEP_S
    assert w.first_said(f"resumed towards waypoint {heading_for + 1}/6", t1) - t1 <= ONE_STEP_S
    assert follower.progress == heading_for and follower.phase is Phase.ENGAGED
    assert w.setpoint_times()[-1] >= w.vehicle.t_s - ONE_STEP_S  # one per sample again
    # AND it completes the mission, through every waypoint from there on, in order
    w.run(outage_s + 600.0, until=lambda: follower.phase is Phase.COMPLETE)
    assert follower.phase is Phase.COMPLETE
    reached = [line for t, line in w.said if t >= t1 and "info: waypoint" in line]
    assert [line.split("waypoint ")[1].split(" ")[0] for line in reached] == [
        f"{k}/6" for k in range(heading_for + 1, 7)
    ]
    nav = w.vehicle.nav()
    assert math.dist((nav.north_m, nav.east_m), LANES[-1]) < 2.0

"""companion.run.runner against the bridge's simulated ArduSub in-process: deterministic, no
sockets.

The vehicle is `sim_bridge.mavlink.ardusub.VehicleCore`, the one `selos-bridge serve` runs (modes,
arming, GUIDED with its timeouts, the mission protocol, telemetry rates, the Girona 500's
dynamics in the paper's current), behind `sim_bridge.mavlink.loopback.LoopbackLink`: real MAVLink 2
frames both ways, on a clock the test advances. Each step runs 50 ms of vehicle time and
moves the companion's wall clock by as much; then the tests break things on purpose:
pilot takeover, autopilot restart, telemetry pause, new mission, cleared mission, unusable
mission, GUIDED refused (no position estimate yet), arming refused, nobody there.

Faults the bridge's vehicle cannot produce are injected into the link, each saying why: a
refused arm (the simulated vehicle always arms), a new EKF origin (its origin is the
scenario's), a NaN position (it never sends one).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.errors import LinkError
from companion.mavlink.enums import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    Severity,
)
from companion.missions.geodesy import geodetic_from_ned
from companion.missions.model import MAV_CMD_NAV_LOITER_UNLIM, Mission, MissionItem
from companion.run.engage import Phase
from companion.run.runner import Runner
from companion.settings import CompanionConfig
from sim_bridge.mavlink.ardusub import VehicleCore
from sim_bridge.mavlink.ardusub_state import VehicleOptions
from sim_bridge.mavlink.loopback import GCS, LoopbackLink
from sim_bridge.mavlink.types import MissionCount, MissionItemIn, SubMode
from sim_bridge.sim.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parent.parent
LAT0, LON0 = 41.9794, 2.8214
PAPER_NE = [(10.0, 5.0), (14.0, 22.0), (21.0, 22.0), (26.0, 8.0), (32.0, 17.5)]
STEP_S = 0.05
MSG_ATTITUDE, MSG_LOCAL_POSITION_NED, MSG_MISSION_CURRENT, MSG_VFR_HUD = 30, 32, 42, 74


@pytest.fixture(scope="module")
def paper_scenario() -> Scenario:
    return load_scenario(ROOT / "missions" / "paper.yaml")


def make_mission(points=PAPER_NE, loiter_at: int | None = None) -> Mission:
    home = MissionItem.global_position(seq=0, lat_deg=LAT0, lon_deg=LON0, alt_m=0.0, frame=0)
    items = []
    for i, (n, e) in enumerate(points, start=1):
        lat, lon = geodetic_from_ned(n, e, LAT0, LON0)
        command = MAV_CMD_NAV_LOITER_UNLIM if i == loiter_at else 16
        items.append(
            MissionItem.global_position(seq=i, lat_deg=lat, lon_deg=lon, alt_m=0.0, command=command)
        )
    return Mission(home=home, items=tuple(items))


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class RefusingArm(LoopbackLink):
    """A fake in front of the real vehicle, because the bridge's vehicle always arms: while
    `refuse` is set, COMMAND_LONG ARM is answered FAILED (as ArduSub answers a failed
    pre-arm check) and never reaches the vehicle."""

    refuse = True

    def send(self, msg) -> None:
        if (
            self.refuse
            and msg.get_type() == "COMMAND_LONG"
            and msg.command == MAV_CMD_COMPONENT_ARM_DISARM
        ):
            self.received.append((self.vehicle.t_s, msg))
            self.inject(mavlink.MAVLink_command_ack_message(msg.command, 4, 0, 0, 1, 191))
            return
        super().send(msg)


class World:
    """The bridge's vehicle, the companion, their clocks, and what the companion said."""

    def __init__(
        self,
        scenario: Scenario,
        mission: Mission | None = None,
        *,
        engage: bool = True,
        config: CompanionConfig | None = None,
        link_class: type[LoopbackLink] = LoopbackLink,
        speedup: float = 1.0,
        **options,
    ) -> None:
        self.scenario = scenario
        self.speedup = speedup  # vehicle seconds per wall second (a lock-step simulator)
        self.options = VehicleOptions(**options)
        self.clock = Clock()
        self.link = link_class(VehicleCore(scenario, self.options), wall=self.clock)
        self.mission = make_mission() if mission is None else mission
        self.link.gcs_upload(self.mission)
        self.said: list[str] = []
        self.runner = Runner(
            config or CompanionConfig(),
            self.link,
            auto_engage=engage,
            report=self.said.append,
            clock=self.clock,
        )

    @property
    def vehicle(self) -> VehicleCore:
        return self.link.vehicle

    def run(self, seconds: float, until=None) -> None:
        for _ in range(round(seconds / STEP_S)):
            self.link.advance(STEP_S)
            self.clock.t += STEP_S / self.speedup
            self.runner.step(0.0)
            if until is not None and until():
                return

    def reboot(self) -> None:
        """A new boot: clock from 0, MANUAL, disarmed, default rates, at the start; the
        mission re-uploaded (what a real ArduSub keeps in its storage)."""
        self.link.reboot(VehicleCore(self.scenario, self.options))
        self.link.gcs_upload(self.mission)

    def saw(self, text: str) -> bool:
        return any(text in line for line in self.said)

    def sent(self, kind: str, command: int | None = None) -> list:
        return [
            m for _, m in self.link.received
            if m.get_type() == kind and (command is None or m.command == command)
        ]  # fmt: skip

    def setpoints(self) -> list[tuple[float, object]]:
        """(vehicle time of receipt, message) of every setpoint the vehicle got."""
        return [
            (t, m) for t, m in self.link.received if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
        ]

    def intervals(self, since: int = 0) -> dict[int, int]:
        """The message intervals the companion asked for (SET_MESSAGE_INTERVAL), by id, in
        the messages the vehicle received from index `since` on."""
        return {
            int(m.param1): int(m.param2)
            for _, m in self.link.received[since:]
            if m.get_type() == "COMMAND_LONG" and m.command == MAV_CMD_SET_MESSAGE_INTERVAL
        }

    def set_current(self) -> list[int]:
        return [m.seq for m in self.sent("MISSION_SET_CURRENT")]

    @property
    def phase(self) -> Phase:
        return self.runner.follower.phase


def test_finds_asks_downloads_engages_and_streams_one_setpoint_per_sample(paper_scenario) -> None:
    w = World(paper_scenario)
    w.run(2.0)
    # 20 Hz (MAVLINK.md: 10-20 Hz); MISSION_CURRENT at 1 Hz for its mission_id
    assert w.intervals() == {
        MSG_LOCAL_POSITION_NED: 50_000, MSG_ATTITUDE: 50_000, MSG_MISSION_CURRENT: 1_000_000,
        MSG_VFR_HUD: 50_000,  # the speed through the water, for the current estimate
    }  # fmt: skip
    assert (w.vehicle.mode, w.vehicle.armed) == (SubMode.GUIDED, True)  # --engage
    assert w.phase is Phase.ENGAGED and w.set_current()[0] == 1
    assert any(m.text == "selos: engaged: 5 waypoints" for m in w.sent("STATUSTEXT"))
    n_before = len(w.setpoints())
    w.run(1.0)
    # one setpoint per LOCAL_POSITION_NED sample: 20 per second of vehicle time, all alike
    setpoints = w.setpoints()
    assert len(setpoints) - n_before == 20
    assert {(m.type_mask, m.coordinate_frame) for _, m in setpoints} == {(2503, 1)}
    assert all(math.isfinite(m.vx + m.vy + m.yaw) for _, m in setpoints)
    # the setpoint answers the sample of the same vehicle time (its time_boot_ms)
    assert all(m.time_boot_ms == round(t * 1000) for t, m in setpoints)
    # ... and the vehicle follows it: GUIDED, no setpoint dropped
    assert sum(w.vehicle.drops.values()) == 0
    w.run(80.0, until=lambda: w.phase is Phase.COMPLETE)
    assert w.phase is Phase.COMPLETE and w.set_current() == [1, 2, 3, 4, 5]
    assert any("mission complete" in m.text for m in w.sent("STATUSTEXT"))
    # the Girona 500 reached the last waypoint (within its acceptance radius)
    n, e = w.vehicle.state.north_m, w.vehicle.state.east_m
    assert math.hypot(n - PAPER_NE[-1][0], e - PAPER_NE[-1][1]) < 0.8 + 0.1
    assert 50.0 < w.vehicle.t_s < 70.0  # the paper mission's 60 s
    # end: stop and hold heading (default), still streamed
    w.run(1.0)
    _, last = w.setpoints()[-1]
    assert (last.vx, last.vy) == (0.0, 0.0)


def test_without_engage_it_waits_for_the_pilot(paper_scenario) -> None:
    w = World(paper_scenario, engage=False)
    w.run(3.0)
    assert w.phase is Phase.READY and not w.setpoints()
    assert not w.sent("COMMAND_LONG", MAV_CMD_DO_SET_MODE)
    assert not w.sent("COMMAND_LONG", MAV_CMD_COMPONENT_ARM_DISARM)
    # the pilot engages (the RC switch: no message on the companion's link)
    assert w.vehicle.set_mode(SubMode.GUIDED.value).name == "ACCEPTED"
    w.vehicle.arm()
    w.run(1.05)  # the next HEARTBEAT says so
    assert w.phase is Phase.ENGAGED and w.setpoints()


def test_guided_refused_without_a_position_is_asked_again_until_accepted(paper_scenario) -> None:
    # GIVEN a vehicle whose EKF has no position for its first 5 s (ArduSub refuses GUIDED
    # then, and has no GPS_GLOBAL_ORIGIN to give)
    w = World(paper_scenario, ekf_delay_s=5.0)
    w.run(4.5)
    # THEN the companion says so, keeps asking, sends no setpoint, and meanwhile takes
    # HOME_POSITION as the origin of local NED
    assert w.saw("the autopilot refused mode GUIDED")
    assert w.saw("no GPS_GLOBAL_ORIGIN: using HOME_POSITION as the origin of local NED")
    assert w.vehicle.mode is SubMode.MANUAL and w.phase is not Phase.ENGAGED
    assert not w.setpoints()
    asked = len(w.sent("COMMAND_LONG", MAV_CMD_DO_SET_MODE))
    assert asked >= 3  # once per engage.retry_s (1 s), each resent until acknowledged
    # WHEN the position arrives, the next request is accepted and the mission followed
    w.run(3.0, until=lambda: w.phase is Phase.ENGAGED)
    assert w.phase is Phase.ENGAGED and w.vehicle.mode is SubMode.GUIDED
    assert 5.0 <= w.vehicle.t_s <= 6.5
    assert min(t for t, _ in w.setpoints()) >= 5.0
    w.run(80.0, until=lambda: w.phase is Phase.COMPLETE)
    assert w.phase is Phase.COMPLETE


def test_a_refused_arm_is_reported_and_nothing_is_streamed(paper_scenario) -> None:
    w = World(paper_scenario, link_class=RefusingArm)
    w.run(3.0)
    assert w.saw("the autopilot refused arm")
    assert w.vehicle.mode is SubMode.GUIDED and not w.vehicle.armed
    assert w.phase is not Phase.ENGAGED and not w.setpoints()
    assert len(w.sent("COMMAND_LONG", MAV_CMD_COMPONENT_ARM_DISARM)) >= 2  # asked again
    # the pre-arm problem goes away: the next request arms it and the mission is followed
    w.link.refuse = False
    w.run(3.0, until=lambda: w.phase is Phase.ENGAGED)
    assert w.vehicle.armed and w.phase is Phase.ENGAGED
    w.run(80.0, until=lambda: w.phase is Phase.COMPLETE)
    assert w.phase is Phase.COMPLETE


def test_pilot_takeover_stops_setpoints_at_once_and_return_resumes(paper_scenario) -> None:
    w = World(paper_scenario)
    w.run(6.0)
    assert w.phase is Phase.ENGAGED
    w.vehicle.set_mode(SubMode.MANUAL.value)  # the pilot takes over; the next heartbeat says so
    w.run(1.0)
    assert w.phase is Phase.SUSPENDED and w.saw("pilot has control (mode MANUAL)")
    takeover_s = w.vehicle.t_s
    modes_before = len(w.sent("COMMAND_LONG", MAV_CMD_DO_SET_MODE))
    w.run(3.0)
    assert not [t for t, _ in w.setpoints() if t > takeover_s]
    assert len(w.sent("COMMAND_LONG", MAV_CMD_DO_SET_MODE)) == modes_before  # no fighting
    # the pilot moved it 5 m north, off the leg (no pilot input exists in the simulation)
    w.vehicle.state = dataclasses.replace(w.vehicle.state, north_m=w.vehicle.state.north_m + 5.0)
    w.vehicle.set_mode(SubMode.GUIDED.value)
    w.run(1.0)
    assert w.phase is Phase.ENGAGED and w.saw("resumed towards waypoint")
    route = w.runner.follower.route
    assert route is not None
    # re-planned from where the vehicle was when it resumed (it moved on a little since)
    assert route.path.waypoints_ne_m[0] == pytest.approx(
        (w.vehicle.state.north_m, w.vehicle.state.east_m), abs=1.5
    )
    w.run(90.0, until=lambda: w.phase is Phase.COMPLETE)
    assert w.phase is Phase.COMPLETE


def test_autopilot_restart_mid_mission_is_noticed_and_the_mission_resumed(paper_scenario) -> None:
    w = World(paper_scenario)
    w.run(30.0)
    assert w.phase is Phase.ENGAGED
    progress = w.runner.follower.progress
    assert progress >= 1
    t_before = w.runner.t_s
    downloads = len(w.sent("MISSION_REQUEST_LIST"))
    before_reboot = len(w.link.received)
    assert w.intervals(since=before_reboot) == {}
    w.reboot()
    w.run(3.0)
    assert w.saw("autopilot restarted (its clock went back)")
    assert w.intervals(since=before_reboot) == {  # the new boot was asked for its rates
        MSG_LOCAL_POSITION_NED: 50_000, MSG_ATTITUDE: 50_000, MSG_MISSION_CURRENT: 1_000_000,
        MSG_VFR_HUD: 50_000,  # the speed through the water, for the current estimate
    }  # fmt: skip
    assert len(w.sent("MISSION_REQUEST_LIST")) > downloads  # downloaded again
    assert (w.vehicle.mode, w.vehicle.armed) == (SubMode.GUIDED, True)  # --engage: a new boot
    assert w.phase is Phase.ENGAGED and w.runner.follower.progress == progress
    assert w.runner.t_s > t_before  # the companion's clock kept going
    w.run(120.0, until=lambda: w.phase is Phase.COMPLETE)
    assert w.phase is Phase.COMPLETE


def test_a_telemetry_pause_stops_setpoints_and_they_resume_on_the_same_path(
    paper_scenario,
) -> None:
    w = World(paper_scenario)
    w.run(5.0)
    route = w.runner.follower.route
    w.link.paused = True  # the link drops everything, both ways
    w.run(2.0)
    assert w.runner.navigation.stale and w.saw("telemetry stale: no setpoints until it returns")
    w.link.paused = False
    n_before = len(w.setpoints())
    w.run(1.0)
    assert w.saw("telemetry back after 2.0 s")
    assert len(w.setpoints()) - n_before == 20
    assert w.runner.follower.route is route  # not re-planned: the same path
    assert w.phase is Phase.ENGAGED


def ground_surge_m_s(vehicle: VehicleCore) -> float:
    """The vehicle's speed over ground along its bow."""
    nav = vehicle.nav()
    return nav.vel_north_m_s * math.cos(nav.yaw_rad) + nav.vel_east_m_s * math.sin(nav.yaw_rad)


def test_a_long_pause_lets_the_autopilot_stop_the_vehicle(paper_scenario) -> None:
    # the companion stops streaming when telemetry is stale; the autopilot's own 3 s
    # setpoint timeout (the bridge's GUIDED controller) then stops the vehicle over ground
    w = World(paper_scenario)
    w.run(8.0)
    nav = w.vehicle.nav()
    assert math.hypot(nav.vel_north_m_s, nav.vel_east_m_s) > 0.5  # under way (crabbing)
    w.link.paused = True
    last_setpoint_s = w.setpoints()[-1][0]
    w.run(6.0)
    assert w.vehicle.t_s - last_setpoint_s > 3.0 + 2.0
    assert abs(ground_surge_m_s(w.vehicle)) < 0.05
    w.link.paused = False
    n_before = len(w.setpoints())
    w.run(2.0)
    assert w.phase is Phase.ENGAGED and len(w.setpoints()) - n_before == 40
    w.run(90.0, until=lambda: w.phase is Phase.COMPLETE)  # and it gets going again
    assert w.phase is Phase.COMPLETE


def test_a_new_mission_is_noticed_downloaded_and_followed_from_the_vehicle(
    paper_scenario,
) -> None:
    w = World(paper_scenario)
    w.run(8.0)
    assert w.runner.follower.progress >= 1
    w.link.gcs_upload(make_mission([(n + 20.0, e - 10.0) for n, e in PAPER_NE[:3]]))
    new_id = w.vehicle.mission.mission_id()
    w.run(1.5)
    assert w.saw(f"mission changed on the autopilot (id {new_id}): downloading")
    assert w.saw(f"new mission of 3 waypoints (id {new_id}): following it from waypoint 1")
    route = w.runner.follower.route
    assert route is not None and len(route.path.legs) == 3
    assert route.path.waypoints_ne_m[1] == pytest.approx((30.0, -5.0), abs=0.01)
    assert w.set_current()[-1] == 1
    w.run(80.0, until=lambda: w.phase is Phase.COMPLETE)
    assert w.phase is Phase.COMPLETE


def test_a_download_while_a_ground_station_uploads_waits_for_the_upload(paper_scenario) -> None:
    # GIVEN the ground station halfway through uploading a new mission when the companion
    # starts: the vehicle denies every download until the upload ends, as ArduPilot does
    w = World(paper_scenario)
    upload = make_mission(PAPER_NE[:3]).all_items()
    w.vehicle.handle(MissionCount(len(upload), 0), GCS, w.clock())
    w.vehicle.handle(MissionItemIn(0, 0, upload[0], True), GCS, w.clock())
    w.run(1.0)
    # THEN the companion says it waits, without an error, and has no mission yet
    assert w.saw("mission download waits: the autopilot is receiving a mission upload")
    assert not w.saw("DENIED") and w.runner.follower.route is None
    assert w.vehicle.mission.counters["downloads_denied"] >= 1
    # WHEN the upload ends THEN it downloads that mission and follows it
    for item in upload[1:]:
        w.link.deliver(w.vehicle.handle(MissionItemIn(item.seq, 0, item, True), GCS, w.clock()))
    w.run(3.0)
    route = w.runner.follower.route
    assert route is not None and len(route.path.legs) == 3 and w.phase is Phase.ENGAGED


def test_a_changed_ekf_origin_keeps_the_progress(paper_scenario) -> None:
    # GIVEN the companion engaged and past its first waypoint
    w = World(paper_scenario)
    w.run(60.0, until=lambda: w.runner.follower.progress >= 2)
    progress = w.runner.follower.progress
    assert progress >= 2
    # WHEN the autopilot announces a new EKF origin (e.g. GPS fix after HOME_POSITION;
    # injected: the simulated vehicle's origin is the scenario's and never moves)
    w.link.inject(mavlink.MAVLink_gps_global_origin_message(419_795_000, 28_214_000, 0))
    w.run(1.0)
    # THEN the same mission is re-expressed about it and followed on from the same leg
    assert w.saw("EKF origin changed: waypoints moved, progress kept")
    assert w.runner.follower.progress >= progress
    assert w.phase is Phase.ENGAGED


def test_a_mission_cleared_on_the_autopilot_stops_the_setpoints(paper_scenario) -> None:
    # GIVEN the companion engaged on the paper mission
    w = World(paper_scenario)
    w.run(8.0)
    assert w.phase is Phase.ENGAGED
    # WHEN a ground station clears the mission (MISSION_CLEAR_ALL: total = UINT16_MAX, id 0)
    w.link.gcs_clear()
    w.run(2.0)
    # THEN it notices, downloads the empty mission and stops steering
    assert w.saw("mission cleared on the autopilot: downloading")
    assert w.phase is not Phase.ENGAGED
    sent_before = len(w.setpoints())
    w.run(2.0)
    assert len(w.setpoints()) == sent_before


def test_a_mission_with_a_navigation_command_it_cannot_follow_is_refused(paper_scenario) -> None:
    w = World(paper_scenario, make_mission(loiter_at=3))
    w.run(3.0)
    assert w.saw(
        "no mission to follow: refused: mission: item 3: navigation command 17 "
        "(NAV_LOITER_UNLIM) is not supported, only NAV_WAYPOINT (16)"
    )
    assert w.phase is Phase.NO_MISSION and not w.setpoints()
    assert not w.sent("COMMAND_LONG", MAV_CMD_DO_SET_MODE)  # nothing to engage for
    assert any(m.severity == Severity.ERROR for m in w.sent("STATUSTEXT"))
    assert w.vehicle.mode is SubMode.MANUAL and not w.vehicle.armed


def test_bad_telemetry_is_reported_and_skipped(paper_scenario) -> None:
    w = World(paper_scenario)
    w.run(2.0)
    # injected: the simulated vehicle never sends a NaN position
    t_ms = round(w.vehicle.t_s * 1000) + 1
    w.link.inject(mavlink.MAVLink_local_position_ned_message(t_ms, math.nan, 0, 0, 0, 0, 0))
    n_before = len(w.setpoints())
    w.run(0.05)
    assert w.saw(
        "ignored a bad LOCAL_POSITION_NED from the autopilot: LOCAL_POSITION_NED: x is not"
    )
    assert len(w.setpoints()) == n_before + 1  # the next good sample is answered


class Silent:
    """Nobody on the other end: a link that only records what it is given (no vehicle can
    be silent, so this one is not the bridge's)."""

    url = "fake:autopilot"
    bad_frames = 0
    signed = False
    unsigned_frames = 0
    bad_signature_frames = 0
    source_system = 1

    def __init__(self, clock: Clock) -> None:
        self.clock = clock
        self.sent: list = []

    def set_source_system(self, sysid: int) -> None:
        self.source_system = sysid

    def send(self, msg) -> None:
        frame = msg.pack(mavlink.MAVLink(None, srcSystem=self.source_system, srcComponent=191))
        self.sent.extend(mavlink.MAVLink(None).parse_buffer(bytearray(frame)) or [])

    def poll(self, timeout_s):
        self.clock.t += 0.25
        return iter(())


def test_an_unreachable_autopilot_ends_the_run_with_a_link_error() -> None:
    clock = Clock()
    link = Silent(clock)
    config = CompanionConfig()
    config = replace(config, link=replace(config.link, connect_timeout_s=2.0))
    runner = Runner(config, link, clock=clock)
    with pytest.raises(LinkError, match=r"no autopilot heartbeat on fake:autopilot within 2 s"):
        runner.run(lambda: False)
    beats = [m for m in link.sent if m.get_type() == "HEARTBEAT"]
    assert len(beats) == 2  # 1 Hz while waiting (a udpin autopilot learns our address)
    assert (beats[0].type, beats[0].get_srcComponent()) == (18, 191)


def test_the_current_estimate_goes_to_the_gcs_at_1_hz_of_vehicle_time(paper_scenario) -> None:
    """The paper's current (1 m/s towards 045): the water-track estimate from the vehicle's
    VFR_HUD airspeed, sent as NAMED_VALUE_FLOAT once per second of vehicle time."""
    w = World(paper_scenario)
    w.run(40.0)
    est = w.runner.currents.estimate
    assert est.source.value == "water_track" and est.valid
    assert est.speed_m_s == pytest.approx(1.0, abs=0.1)
    assert math.degrees(est.direction_rad) == pytest.approx(45.0, abs=10.0)
    values = [(m.name, m.value, m.time_boot_ms) for m in w.sent("NAMED_VALUE_FLOAT")]
    smg = [(v, t) for name, v, t in values if name == "SMG_LEG"]
    cur = [(v, t) for name, v, t in values if name == "CUR_SPD"]
    assert len(smg) == pytest.approx(40, abs=2)  # ~1 Hz over 40 s of vehicle time
    assert all(b[1] - a[1] == 1000 for a, b in itertools.pairwise(smg))
    assert cur and abs(cur[-1][0] - 1.0) < 0.1
    assert {name for name, _, _ in values} == {
        "CUR_SPD", "CUR_DIR", "SMG_LEG",
        "DTG_LEG", "DTG_MIS", "ETA_LEG", "ETA_MIS", "XTE",  # the progress (test_progress.py)
    }  # fmt: skip
    assert not w.saw("too strong")  # 1 m/s: every leg of the paper mission can be made good


class SlowRadio(LoopbackLink):
    """The in-process vehicle behind a radio that holds every message 0.1 s each way (the
    same over real UDP is `test_lossy_loop.py`'s; here the delay is exact and the run
    deterministic)."""

    def __init__(self, vehicle: VehicleCore, wall) -> None:
        super().__init__(vehicle, wall=wall, delay_s=0.1)


def test_the_link_delay_is_measured_with_timesync_and_steered_ahead_of(paper_scenario) -> None:
    # GIVEN the companion behind a radio with 0.1 s each way
    w = World(paper_scenario, link_class=SlowRadio)
    w.run(6.0)
    # THEN it asks TIMESYNC once a second and learns from the answers how long after its
    # sample a setpoint takes effect (below)
    syncs = [m for _, m in w.link.received if m.get_type() == "TIMESYNC"]
    assert 4 <= len(syncs) <= 7 and all(m.tc1 == 0 for m in syncs)
    assert w.runner.delay.measured_s == pytest.approx(0.15, abs=1e-9)
    # WHEN it steers for a while
    assert w.phase is Phase.ENGAGED
    n_before = w.runner.stats.lead_s.count
    w.run(5.0)
    # THEN each sample went to the guidance moved forward by the time from its measurement
    # to its setpoint's effect: in this world a sample of vehicle time t is in hand 0.1 s
    # of wall later, its setpoint reaches the vehicle 0.1 s after that, at the start of the
    # physics step from t + 0.15 (the vehicle's clock leads the wall by one 50 ms step);
    # the median is over every lead of the run, within the sketch's 1 %
    assert w.runner.stats.lead_s.count - n_before >= 90
    assert w.runner.stats.lead_median_ms == pytest.approx(150.0, rel=0.01 + 0.01)
    assert w.runner.stats.summary().endswith(" ms")  # "link delay compensated: median ..."


def test_without_compensation_no_timesync_is_sent_and_samples_are_steered_as_measured(
    paper_scenario,
) -> None:
    config = CompanionConfig(link=replace(CompanionConfig().link, max_lead_s=0.0))
    w = World(paper_scenario, link_class=SlowRadio, config=config)
    w.run(6.0)
    assert not [m for _, m in w.link.received if m.get_type() == "TIMESYNC"]
    assert w.phase is Phase.ENGAGED and w.runner.stats.setpoints > 0
    assert w.runner.stats.lead_s.count == 0  # every lead was 0: none counted
    assert "link delay" not in w.runner.stats.summary()


def _steering_on_a_clock(scenario: Scenario, speedup: float) -> list[tuple[float, ...]]:
    """Every setpoint the vehicle took over the paper mission, its clock running `speedup`
    times the wall, behind a radio that holds each message 0.1 s of the vehicle's clock each
    way (a lock-step simulator's link: its wall-clock delay is the vehicle's over the
    speed-up): (vehicle time, velocity north and east, yaw)."""

    class Radio(LoopbackLink):
        def __init__(self, vehicle: VehicleCore, wall) -> None:
            super().__init__(vehicle, wall=wall, delay_s=0.1 / speedup)

    w = World(scenario, link_class=Radio, speedup=speedup)
    w.run(200.0, until=lambda: w.phase is Phase.COMPLETE)
    assert w.phase is Phase.COMPLETE
    assert w.runner.stats.lead_median_ms == pytest.approx(150.0, rel=0.02)  # compensated
    return [(t, m.vx, m.vy, m.yaw) for t, m in w.setpoints()]


def test_telemetry_ten_times_faster_than_the_wall_gives_the_real_time_setpoints(
    paper_scenario,
) -> None:
    # GIVEN the same run with the vehicle's clock at the wall's rate and at ten times it
    real, fast = (_steering_on_a_clock(paper_scenario, x) for x in (1.0, 10.0))
    # THEN the companion steered alike, setpoint for setpoint: everything that shapes the
    # guidance steps on the vehicle's clock (the lead on TIMESYNC answered on it), and the
    # wall times only the link's timeouts, which no answer here waited for
    assert len(real) > 1000
    assert fast == real


class VerySlowRadio(LoopbackLink):
    """0.25 s each way: an acoustic modem's order of delay (deterministic, lossless)."""

    def __init__(self, vehicle: VehicleCore, wall) -> None:
        super().__init__(vehicle, wall=wall, delay_s=0.25)


def _rms_after_the_approach(scenario: Scenario, config: CompanionConfig) -> tuple[float, float]:
    """(distance-to-path RMS of the vehicle's true track from 5 s after engagement to the
    end of the mission, mission time) behind `VerySlowRadio`."""
    from companion.logs.metrics import distances_to_polyline

    w = World(scenario, link_class=VerySlowRadio, config=config)
    w.run(20.0, until=lambda: w.phase is Phase.ENGAGED)
    assert w.phase is Phase.ENGAGED
    t_engaged = w.vehicle.t_s
    start = (w.vehicle.state.north_m, w.vehicle.state.east_m)
    track = []
    while w.phase is not Phase.COMPLETE and w.vehicle.t_s < t_engaged + 120.0:
        w.run(STEP_S)
        track.append((w.vehicle.t_s, w.vehicle.state.north_m, w.vehicle.state.east_m))
    assert w.phase is Phase.COMPLETE
    after = [(n, e) for t, n, e in track if t >= t_engaged + 5.0]
    north, east = (np.array(c) for c in zip(*after))
    d = distances_to_polyline(north, east, [start, *PAPER_NE])
    return float(np.sqrt(np.mean(d * d))), w.vehicle.t_s - t_engaged


def test_over_a_slow_radio_steering_ahead_of_the_delay_keeps_the_vehicle_on_the_path(
    paper_scenario,
) -> None:
    # GIVEN the paper mission behind 0.25 s each way, with and without the compensation
    off = CompanionConfig(link=replace(CompanionConfig().link, max_lead_s=0.0))
    rms_off, time_off = _rms_after_the_approach(paper_scenario, off)
    rms_on, time_on = _rms_after_the_approach(paper_scenario, CompanionConfig())
    # THEN with it the vehicle stays much closer to the path (measured: 0.147 -> 0.102 m;
    # over a perfect link 0.092 m) and finishes sooner (the detours the delay caused)
    assert rms_on < 0.8 * rms_off, (rms_on, rms_off)
    assert time_on < time_off


def test_no_setpoints_while_the_autopilots_ekf_has_no_position(paper_scenario) -> None:
    # Against the real ArduSub SITL with its GPS off, the EKF lost its absolute position
    # 7 s before LOCAL_POSITION_NED stopped, and the companion streamed on a dead-reckoned
    # position in the meantime (docs/FAULT_DRILLS.md). The bridge's vehicle has no EKF:
    # its EKF_STATUS_REPORT is injected (flags as ArduSub's SITL sent them).
    w = World(paper_scenario)
    w.run(6.0)
    assert w.phase is Phase.ENGAGED
    w.link.inject(mavlink.MAVLink_ekf_status_report_message(831, 0.01, 0.01, 0.01, 0.01, 0.0))
    w.run(0.5)
    assert not w.saw("EKF has")  # a position, as before: nothing to say
    # WHEN the EKF loses its position (flags 39: no EKF_POS_HORIZ_ABS)
    w.link.inject(mavlink.MAVLink_ekf_status_report_message(39, 0.5, 0.5, 0.01, 0.01, 0.0))
    w.run(0.1)
    lost_s = w.vehicle.t_s
    w.run(2.0)
    # THEN no setpoint, said once, and GUIDED is left alone
    assert not [t for t, _ in w.setpoints() if t > lost_s]
    assert sum("EKF has no position" in line for line in w.said) == 1
    assert (w.vehicle.mode, w.vehicle.armed) == (SubMode.GUIDED, True)
    # WHEN it has one again: setpoints again, on the same leg
    w.link.inject(mavlink.MAVLink_ekf_status_report_message(831, 0.01, 0.01, 0.01, 0.01, 0.0))
    w.run(0.5)
    assert w.saw("the autopilot's EKF has a position again")
    assert [t for t, _ in w.setpoints() if t > w.vehicle.t_s - 0.4]
    assert w.phase is Phase.ENGAGED and not w.saw("resumed towards")  # 2 s: the same route
    # WHEN it is lost for longer than the autopilot's 3 s setpoint timeout, while the
    # positions go on (dead-reckoned, as ArduSub's did), and then comes back
    w.link.inject(mavlink.MAVLink_ekf_status_report_message(39, 0.5, 0.5, 0.01, 0.01, 0.0))
    w.run(5.0)
    w.link.inject(mavlink.MAVLink_ekf_status_report_message(831, 0.01, 0.01, 0.01, 0.01, 0.0))
    w.run(0.5)
    # THEN the leg is re-planned from where the vehicle is, as after a takeover
    assert w.saw("past the autopilot's 3 s setpoint timeout") and w.saw("resumed towards")
    route = w.runner.follower.route
    assert route is not None and route.path.waypoints_ne_m[0] == pytest.approx(
        (w.vehicle.state.north_m, w.vehicle.state.east_m), abs=1.0
    )

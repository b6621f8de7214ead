"""companion.runner against an in-process fake ArduSub: deterministic, no sockets.

The fake autopilot speaks real MAVLink frames (packed and parsed by pymavlink), tracks
velocity setpoints perfectly, and keeps its own boot clock; the tests advance it and the
companion's wall clock together, 50 ms per step (real time), and break it on purpose:
pilot takeover, autopilot restart, telemetry pause, new mission, unusable mission,
nobody there.
"""

from __future__ import annotations

import math
import struct
from collections import deque
from dataclasses import replace

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from pymavlink.generator import mavcrc

from companion import link as mav
from companion.companion_config import CompanionConfig
from companion.engage import Phase
from companion.errors import LinkError
from companion.geodesy import geodetic_from_ned
from companion.mission import MAV_CMD_NAV_LOITER_UNLIM, Mission, MissionItem
from companion.runner import Runner

LAT0, LON0 = 41.9794, 2.8214
PAPER_NE = [(10.0, 5.0), (14.0, 22.0), (21.0, 22.0), (26.0, 8.0), (32.0, 17.5)]
STEP_MS = 50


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


def parse(frame: bytes):
    msgs = mavlink.MAVLink(None).parse_buffer(bytearray(frame))
    assert msgs is not None and len(msgs) == 1
    return msgs[0]


class FakeAutopilot:
    """Enough of ArduSub for the companion (MAVLINK.md), with a perfect velocity loop."""

    def __init__(self, mission: Mission | None = None, *, mission_id: int = 1234) -> None:
        self.enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.mission = mission
        self.mission_id = mission_id
        self.outbox: deque = deque()
        self.paused = False
        self.gps_origin = True
        self.received: list = []
        self.setpoints: list[tuple[int, object]] = []
        self.set_current: list[int] = []
        self.boot()

    def boot(self) -> None:
        self.boot_ms = 0
        self.mode = mav.SubMode.MANUAL
        self.armed = False
        self.intervals: dict[int, int] = {}
        self.north, self.east, self.yaw = 4.0, 5.0, 0.0
        self.down = 0.0
        self.target = None
        self.target_ms = -10_000

    # -- from the companion
    def receive(self, msg) -> None:
        if self.paused:
            return
        self.received.append(msg)
        kind = msg.get_type()
        items = self.mission.all_items() if self.mission else ()
        if kind == "COMMAND_LONG":
            result = 0
            if msg.command == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
                self.intervals[int(msg.param1)] = int(msg.param2)
            elif msg.command == mav.MAV_CMD_REQUEST_MESSAGE:
                if int(msg.param1) == 49 and self.gps_origin:
                    self.send(mavlink.MAVLink_gps_global_origin_message(419_794_000, 28_214_000, 0))
                elif int(msg.param1) == 242:
                    self.send(mavlink.MAVLink_home_position_message(
                        419_794_000, 28_214_000, 0, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0))  # fmt: skip
                elif int(msg.param1) == 49:
                    result = 4  # FAILED: no origin
            elif msg.command == mav.MAV_CMD_DO_SET_MODE:
                self.mode = int(msg.param2)
            elif msg.command == mav.MAV_CMD_COMPONENT_ARM_DISARM:
                self.armed = msg.param1 > 0.5
            self.send(mavlink.MAVLink_command_ack_message(msg.command, result, 0, 0, 1, 191))
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            self.setpoints.append((self.boot_ms, msg))
            if self.mode == mav.SubMode.GUIDED and self.armed:
                self.target, self.target_ms = msg, self.boot_ms
        elif kind == "MISSION_REQUEST_LIST":
            self.send(mavlink.MAVLink_mission_count_message(1, 191, len(items), 0))
        elif kind == "MISSION_REQUEST_INT":
            self.send(mav.mission_item_int_message(1, 191, items[msg.seq]))
        elif kind == "MISSION_SET_CURRENT":
            self.set_current.append(msg.seq)

    def send(self, msg) -> None:
        if not self.paused:
            self.outbox.append(parse(msg.pack(self.enc)))

    def mission_current(self) -> None:
        # total = UINT16_MAX when there is no mission (MAVLink MISSION_CURRENT)
        total = len(self.mission.all_items()) if self.mission and self.mission.items else 0xFFFF
        payload = struct.pack("<HHBBI", 1, total, 0, 0, self.mission_id)
        header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, self.enc.seq, 1, 1, 42, 0)
        crc = mavcrc.x25crc(header[1:] + payload)
        crc.accumulate([mavlink.MAVLink_mission_current_message.crc_extra])
        self.enc.seq = (self.enc.seq + 1) % 256
        if not self.paused:
            self.outbox.append(parse(header + payload + struct.pack("<H", crc.crc)))

    # -- the vehicle's time
    def advance(self) -> None:
        self.boot_ms += STEP_MS
        dt = STEP_MS / 1000.0
        tgt = self.target
        if tgt is not None and self.boot_ms - self.target_ms <= 3000 and self.mode == 4:
            self.north += tgt.vx * dt
            self.east += tgt.vy * dt
            self.yaw = tgt.yaw
            vn, ve = tgt.vx, tgt.vy
        else:
            vn = ve = 0.0
        t = self.boot_ms
        if t % 1000 == 0:
            base = 81 + (8 if self.mode == 4 else 0) + (128 if self.armed else 0)
            self.send(mavlink.MAVLink_heartbeat_message(12, 3, base, self.mode, 4, 3))
        if t % 500 == 0:
            self.mission_current()
        for msg_id, default_ms in ((30, 100), (32, 300)):  # ATTITUDE first, like the bridge
            interval_ms = self.intervals.get(msg_id, default_ms * 1000) // 1000
            if t % max(interval_ms, STEP_MS) == 0:
                if msg_id == 30:
                    self.send(mavlink.MAVLink_attitude_message(t, 0, 0, self.yaw, 0, 0, 0))
                else:
                    self.send(mavlink.MAVLink_local_position_ned_message(
                        t, self.north, self.east, self.down, vn, ve, 0.0))  # fmt: skip


class FakeLink:
    url = "fake:autopilot"

    def __init__(self, ap: FakeAutopilot) -> None:
        self.ap = ap
        self.bad_frames = 0
        self._src = 1

    @property
    def source_system(self) -> int:
        return self._src

    def set_source_system(self, sysid: int) -> None:
        self._src = sysid

    def send(self, msg) -> None:
        self.ap.receive(
            parse(msg.pack(mavlink.MAVLink(None, srcSystem=self._src, srcComponent=191)))
        )

    def poll(self, timeout_s: float):
        while self.ap.outbox:
            yield self.ap.outbox.popleft(), 0.0


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class World:
    """The fake autopilot, the companion, their clocks, and what the companion said."""

    def __init__(self, mission=None, *, engage=True, config=None, **ap_kwargs) -> None:
        self.ap = FakeAutopilot(make_mission() if mission is None else mission, **ap_kwargs)
        self.clock = Clock()
        self.said: list[str] = []
        self.runner = Runner(
            config or CompanionConfig(),
            FakeLink(self.ap),
            auto_engage=engage,
            report=self.said.append,
            clock=self.clock,
        )

    def run(self, seconds: float, until=None) -> None:
        for _ in range(round(seconds * 1000 / STEP_MS)):
            self.ap.advance()
            self.clock.t += STEP_MS / 1000.0
            self.runner.step(0.0)
            if until is not None and until():
                return

    def saw(self, text: str) -> bool:
        return any(text in line for line in self.said)

    def sent(self, kind: str, command: int | None = None) -> list:
        return [
            m for m in self.ap.received
            if m.get_type() == kind and (command is None or m.command == command)
        ]  # fmt: skip

    @property
    def phase(self) -> Phase:
        return self.runner.follower.phase


def test_finds_asks_downloads_engages_and_streams_one_setpoint_per_sample() -> None:
    w = World()
    w.run(2.0)
    # 20 Hz (MAVLINK.md: 10-20 Hz); MISSION_CURRENT at 1 Hz for its mission_id
    assert w.ap.intervals == {32: 50_000, 30: 50_000, 42: 1_000_000}
    assert (w.ap.mode, w.ap.armed) == (mav.SubMode.GUIDED, True)  # --engage
    assert w.phase is Phase.ENGAGED and w.ap.set_current[0] == 1
    assert any(m.text == "selos: engaged: 5 waypoints" for m in w.sent("STATUSTEXT"))
    n_before = len(w.ap.setpoints)
    w.run(1.0)
    # one setpoint per LOCAL_POSITION_NED sample: 20 per second of vehicle time, all alike
    assert len(w.ap.setpoints) - n_before == 20
    assert {(m.type_mask, m.coordinate_frame) for _, m in w.ap.setpoints} == {(2503, 1)}
    assert all(math.isfinite(m.vx + m.vy + m.yaw) for _, m in w.ap.setpoints)
    # the setpoint answers the sample of the same vehicle time (its time_boot_ms)
    assert all(m.time_boot_ms == t for t, m in w.ap.setpoints)
    w.run(80.0, until=lambda: w.phase is Phase.COMPLETE)
    assert w.phase is Phase.COMPLETE and w.ap.set_current == [1, 2, 3, 4, 5]
    assert any("mission complete" in m.text for m in w.sent("STATUSTEXT"))
    # end: stop and hold heading (default), still streamed
    w.run(1.0)
    _, last = w.ap.setpoints[-1]
    assert (last.vx, last.vy) == (0.0, 0.0) and len(w.sent("SET_POSITION_TARGET_LOCAL_NED")) > 0


def test_path_mode_streams_position_velocity_targets_at_the_engagement_depth() -> None:
    from companion.core.guidance import GuidanceParams, VelocitySetpoint
    from companion.metrics import distances_to_polyline

    params = GuidanceParams(velocity_setpoint=VelocitySetpoint.PATH)
    w = World(config=CompanionConfig(guidance=params))
    w.ap.down = 2.5  # engaged 2.5 m down
    w.run(2.0)
    assert w.phase is Phase.ENGAGED
    w.run(120.0, until=lambda: w.phase is Phase.COMPLETE)
    assert w.phase is Phase.COMPLETE
    w.run(1.0)
    sent = [m for _, m in w.ap.setpoints]
    # position + velocity + yaw (2496), LOCAL_NED, the depth held at engagement
    assert {(m.type_mask, m.coordinate_frame) for m in sent} == {(2496, 1)}
    assert {m.z for m in sent} == {2.5}
    # every position target is on the path: engagement point (4, 5), then the waypoints
    # (to the mission's 1e-7 degree resolution, about 1 cm)
    xs = np.array([m.x for m in sent])
    ys = np.array([m.y for m in sent])
    off = distances_to_polyline(xs, ys, [(4.0, 5.0), *PAPER_NE])
    assert float(off.max()) < 0.01
    # at the end it holds the final waypoint's position, not only zero velocity
    last = sent[-1]
    assert (last.x, last.y) == pytest.approx(PAPER_NE[-1], abs=0.01)
    assert (last.vx, last.vy) == (0.0, 0.0)


def test_without_engage_it_waits_for_the_pilot() -> None:
    w = World(engage=False)
    w.run(3.0)
    assert w.phase is Phase.READY and not w.ap.setpoints
    assert not w.sent("COMMAND_LONG", mav.MAV_CMD_DO_SET_MODE)
    w.ap.mode, w.ap.armed = mav.SubMode.GUIDED, True  # the pilot engages
    w.run(1.05)
    assert w.phase is Phase.ENGAGED and w.ap.setpoints


def test_pilot_takeover_stops_setpoints_at_once_and_return_resumes() -> None:
    w = World()
    w.run(6.0)
    assert w.phase is Phase.ENGAGED
    w.ap.mode = mav.SubMode.MANUAL  # the pilot takes over; the next heartbeat says so
    w.run(1.0)
    assert w.phase is Phase.SUSPENDED and w.saw("pilot has control (mode MANUAL)")
    takeover_ms = w.ap.boot_ms
    modes_before = len(w.sent("COMMAND_LONG", mav.MAV_CMD_DO_SET_MODE))
    w.run(3.0)
    assert not [t for t, _ in w.ap.setpoints if t > takeover_ms]
    assert len(w.sent("COMMAND_LONG", mav.MAV_CMD_DO_SET_MODE)) == modes_before  # no fighting
    w.ap.north += 5.0  # the pilot moved it off the leg
    w.ap.mode = mav.SubMode.GUIDED
    w.run(1.0)
    assert w.phase is Phase.ENGAGED and w.saw("resumed towards waypoint")
    route = w.runner.follower.route
    assert route is not None
    assert route.path.waypoints_ne_m[0] == pytest.approx((w.ap.north, w.ap.east), abs=1.0)
    w.run(90.0, until=lambda: w.phase is Phase.COMPLETE)
    assert w.phase is Phase.COMPLETE


def test_autopilot_restart_mid_mission_is_noticed_and_the_mission_resumed() -> None:
    w = World()
    w.run(30.0)
    assert w.phase is Phase.ENGAGED
    progress = w.runner.follower.progress
    assert progress >= 1
    t_before = w.runner.t_s
    downloads = len(w.sent("MISSION_REQUEST_LIST"))
    w.ap.boot()  # a reboot: clock from 0, MANUAL, disarmed, default rates, mission kept
    w.run(3.0)
    assert w.saw("autopilot restarted (its clock went back)")
    assert w.ap.intervals == {32: 50_000, 30: 50_000, 42: 1_000_000}  # asked again
    assert len(w.sent("MISSION_REQUEST_LIST")) > downloads  # downloaded again
    assert (w.ap.mode, w.ap.armed) == (mav.SubMode.GUIDED, True)  # --engage: a new boot
    assert w.phase is Phase.ENGAGED and w.runner.follower.progress == progress
    assert w.runner.t_s > t_before  # the companion's clock kept going
    w.run(120.0, until=lambda: w.phase is Phase.COMPLETE)
    assert w.phase is Phase.COMPLETE


def test_a_telemetry_pause_stops_setpoints_and_they_resume_on_the_same_path() -> None:
    w = World()
    w.run(5.0)
    route = w.runner.follower.route
    w.ap.paused = True  # the link drops everything, both ways
    w.run(2.0)
    assert w.runner._stale and w.saw("telemetry stale: no setpoints until it returns")
    w.ap.paused = False
    n_before = len(w.ap.setpoints)
    w.run(1.0)
    assert w.saw("telemetry back after 2.0 s")
    assert len(w.ap.setpoints) - n_before == 20
    assert w.runner.follower.route is route  # not re-planned: the same path
    assert w.phase is Phase.ENGAGED


def test_a_new_mission_is_noticed_downloaded_and_followed_from_the_vehicle() -> None:
    w = World()
    w.run(8.0)
    assert w.runner.follower.progress >= 1
    w.ap.mission = make_mission([(n + 20.0, e - 10.0) for n, e in PAPER_NE[:3]])
    w.ap.mission_id = 999
    w.run(1.0)
    assert w.saw("mission changed on the autopilot (id 999): downloading")
    assert w.saw("new mission of 3 waypoints (id 999): following it from waypoint 1")
    route = w.runner.follower.route
    assert route is not None and len(route.path.legs) == 3
    assert route.path.waypoints_ne_m[1] == pytest.approx((30.0, -5.0), abs=0.01)
    assert w.ap.set_current[-1] == 1
    w.run(80.0, until=lambda: w.phase is Phase.COMPLETE)
    assert w.phase is Phase.COMPLETE


def test_a_changed_ekf_origin_keeps_the_progress() -> None:
    # GIVEN the companion engaged and past its first waypoint
    w = World()
    w.run(60.0, until=lambda: w.runner.follower.progress >= 2)
    progress = w.runner.follower.progress
    assert progress >= 2
    # WHEN the autopilot announces a new EKF origin (e.g. GPS fix after HOME_POSITION)
    w.ap.send(mavlink.MAVLink_gps_global_origin_message(419_795_000, 28_214_000, 0))
    w.run(1.0)
    # THEN the same mission is re-expressed about it and followed on from the same leg
    assert w.saw("EKF origin changed: waypoints moved, progress kept")
    assert w.runner.follower.progress >= progress
    assert w.phase is Phase.ENGAGED


def test_a_mission_cleared_on_the_autopilot_stops_the_setpoints() -> None:
    # GIVEN the companion engaged on the paper mission
    w = World()
    w.run(8.0)
    assert w.phase is Phase.ENGAGED
    # WHEN a ground station clears the mission (MISSION_CLEAR_ALL: total = UINT16_MAX, id 0)
    w.ap.mission = Mission(home=make_mission().home)
    w.ap.mission_id = 0
    w.run(2.0)
    # THEN it notices, downloads the empty mission and stops steering
    assert w.saw("mission cleared on the autopilot: downloading")
    assert w.phase is not Phase.ENGAGED
    sent_before = len(w.ap.setpoints)
    w.run(2.0)
    assert len(w.ap.setpoints) == sent_before


def test_a_mission_with_a_navigation_command_it_cannot_follow_is_refused() -> None:
    w = World(make_mission(loiter_at=3))
    w.run(3.0)
    assert w.saw(
        "no mission to follow: refused: mission: item 3: navigation command 17 "
        "(NAV_LOITER_UNLIM) is not supported, only NAV_WAYPOINT (16)"
    )
    assert w.phase is Phase.NO_MISSION and not w.ap.setpoints
    assert not w.sent("COMMAND_LONG", mav.MAV_CMD_DO_SET_MODE)  # nothing to engage for
    assert any(m.severity == mav.Severity.ERROR for m in w.sent("STATUSTEXT"))


def test_home_position_is_the_origin_when_there_is_no_gps_global_origin() -> None:
    w = World()
    w.ap.gps_origin = False
    w.run(4.0)
    assert w.saw("no GPS_GLOBAL_ORIGIN: using HOME_POSITION as the origin of local NED")
    assert w.phase is Phase.ENGAGED


def test_bad_telemetry_is_reported_and_skipped() -> None:
    w = World()
    w.run(2.0)
    w.ap.send(mavlink.MAVLink_local_position_ned_message(w.ap.boot_ms + 1, math.nan, 0, 0, 0, 0, 0))
    n_before = len(w.ap.setpoints)
    w.run(0.05)
    assert w.saw(
        "ignored a bad LOCAL_POSITION_NED from the autopilot: LOCAL_POSITION_NED: x is not"
    )
    assert len(w.ap.setpoints) == n_before + 1  # the next good sample is answered


def test_an_unreachable_autopilot_ends_the_run_with_a_link_error() -> None:
    class Silent(FakeLink):
        def poll(self, timeout_s):
            clock.t += 0.25
            return iter(())

    clock = Clock()
    link = Silent(FakeAutopilot())
    config = CompanionConfig()
    config = replace(config, link=replace(config.link, connect_timeout_s=2.0))
    runner = Runner(config, link, clock=clock)
    with pytest.raises(LinkError, match=r"no autopilot heartbeat on fake:autopilot within 2 s"):
        runner.run(lambda: False)
    beats = [m for m in link.ap.received if m.get_type() == "HEARTBEAT"]
    assert len(beats) == 2  # 1 Hz while waiting (a udpin autopilot learns our address)
    assert (beats[0].type, beats[0].get_srcComponent()) == (18, 191)

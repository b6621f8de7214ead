"""The simulated ArduSub behind the link, as a pure object: modes, arming, commands, GUIDED
setpoints, AUTO, parameters, telemetry scheduling, failsafe (no sockets, no clock)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.core.angles import ssa
from companion.core.guidance import NavSample
from companion.core.guidance_params import Law
from companion.missions.files import read_mission
from companion.missions.geodesy import geodetic_from_ned
from sim_bridge.mavlink.ardusub import VehicleCore
from sim_bridge.mavlink.ardusub_state import VehicleOptions
from sim_bridge.mavlink.control import (
    POSITION_GAIN_1_S,
    DropReason,
    GuidedController,
    GuidedLimits,
    GuidedTarget,
    TargetKind,
    YawMode,
    resolve_position_target,
    yaw_from_quaternion,
)
from sim_bridge.mavlink.telemetry import Msg, Stream, TelemetryScheduler
from sim_bridge.mavlink.types import (
    AttitudeTarget,
    CommandAck,
    CommandRequest,
    Heartbeat,
    MavResult,
    MessageInterval,
    MissionCount,
    MissionItemIn,
    MissionItemReached,
    MissionRequestOut,
    MissionSetCurrent,
    MissionState,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValue,
    Peer,
    PingReply,
    PingRequest,
    PositionTarget,
    Reply,
    SendMessage,
    SetModeRequest,
    StatusText,
    SubMode,
    SystemStatus,
    TimesyncReply,
    TimesyncRequest,
    UnsupportedTarget,
)
from sim_bridge.sim.closedloop import run_closed_loop
from sim_bridge.sim.navnoise import NoiseModel
from sim_bridge.sim.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parent.parent
PAPER_YAML = ROOT / "missions" / "paper.yaml"
PAPER_WPL = ROOT / "missions" / "paper.waypoints"
GCS = Peer(0, 255, 190)
COMPANION = Peer(1, 1, 191)

#: type_mask of the recommended companion setpoint: velocity + yaw (position, acceleration
#: and yaw_rate ignored), MAVLINK.md "Setpoints".
MASK_VELOCITY_YAW = 2503
MASK_POSITION_ONLY = 0b1101_1111_1000  # velocity, acceleration, yaw, yaw_rate ignored


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return load_scenario(PAPER_YAML)


def make(scenario: Scenario, **options: object) -> VehicleCore:
    return VehicleCore(scenario, VehicleOptions(**options))  # type: ignore[arg-type]


def command(
    v: VehicleCore, cmd: int, *params: float, peer: Peer = GCS
) -> tuple[MavResult, list[Reply]]:
    padded = (list(params) + [0.0] * 7)[:7]
    replies = v.handle(CommandRequest(cmd, tuple(padded)), peer, 0.0)  # type: ignore[arg-type]
    first = replies[0]
    assert first.to == peer and isinstance(first.body, CommandAck) and first.body.command == cmd
    return first.body.result, replies[1:]


def set_mode(v: VehicleCore, mode: SubMode) -> MavResult:
    return command(v, 176, 1, int(mode))[0]


def still_water(v: VehicleCore) -> None:
    v.handle(ParamSet("SIM_CURRENT_SPD", 0.0, 9), GCS, 0.0)


def run(v: VehicleCore, seconds: float) -> list[Reply]:
    return v.advance(round(seconds / v.step_s))[0]


def target(
    *,
    vel: tuple[float, float] | None = None,
    pos: tuple[float, float] | None = None,
    yaw: float | None = None,
    yaw_rate: float | None = None,
    frame: int = 1,
) -> PositionTarget:
    mask = 0b1_1100_0000  # acceleration ignored
    if pos is None:
        mask |= 0b111
    if vel is None:
        mask |= 0b111_000
    if yaw is None:
        mask |= 1 << 10
    if yaw_rate is None:
        mask |= 1 << 11
    n, e = pos or (0.0, 0.0)
    vn, ve = vel or (0.0, 0.0)
    return PositionTarget(frame, mask, n, e, 0.0, vn, ve, 0.0, yaw or 0.0, yaw_rate or 0.0)


def stream(
    v: VehicleCore, sp: PositionTarget | AttitudeTarget, seconds: float, rate_hz: float = 10.0
) -> None:
    """Send `sp` at `rate_hz` (vehicle time) for `seconds`, as a companion does."""
    for _ in range(round(seconds * rate_hz)):
        assert v.handle(sp, COMPANION, 0.0) == []
        run(v, 1.0 / rate_hz)


def guided_armed(scenario: Scenario) -> VehicleCore:
    v = make(scenario)
    still_water(v)
    assert set_mode(v, SubMode.GUIDED) is MavResult.ACCEPTED
    assert command(v, 400, 1)[0] is MavResult.ACCEPTED
    return v


def upload_paper(v: VehicleCore) -> None:
    items = read_mission(PAPER_WPL).all_items()
    replies = v.handle(MissionCount(len(items), 0), GCS, 0.0)
    while isinstance(replies[-1].body, MissionRequestOut):
        item = items[replies[-1].body.seq]
        replies = v.handle(MissionItemIn(item.seq, 0, item, True), GCS, 0.0)


def speed(v: VehicleCore) -> float:
    nav = v.nav()
    return math.hypot(nav.vel_north_m_s, nav.vel_east_m_s)


# --- modes, arming, commands ------------------------------------------------------------------


def test_boots_disarmed_in_manual_and_drifts(scenario: Scenario) -> None:
    v = make(scenario)
    assert (v.mode, v.armed, v.system_status) == (SubMode.MANUAL, False, SystemStatus.STANDBY)
    run(v, 5.0)
    # no thrust: the vehicle is carried by the paper's 1 m/s north-east current
    assert v.tau_x_n == 0.0 and v.tau_n_nm == 0.0
    assert v.state.north_m > scenario.initial.north_m + 1.0
    assert v.state.east_m > scenario.initial.east_m + 1.0


def test_mode_changes(scenario: Scenario) -> None:
    v = make(scenario)
    assert set_mode(v, SubMode.GUIDED) is MavResult.ACCEPTED
    assert v.mode is SubMode.GUIDED
    assert command(v, 176, 1, 5)[0] is MavResult.FAILED  # 5 is no ArduSub mode
    assert command(v, 176, 0, 19)[0] is MavResult.DENIED  # custom-mode flag missing
    assert set_mode(v, SubMode.AUTO) is MavResult.FAILED  # no mission yet
    assert v.mode is SubMode.GUIDED
    # the SET_MODE message is acknowledged as command 11
    (reply,) = v.handle(SetModeRequest(1, int(SubMode.STABILIZE)), GCS, 0.0)
    assert reply.body == CommandAck(11, MavResult.ACCEPTED)
    assert v.mode is SubMode.STABILIZE
    upload_paper(v)
    assert set_mode(v, SubMode.AUTO) is MavResult.ACCEPTED


def test_guided_and_auto_need_a_position_estimate(scenario: Scenario) -> None:
    v = make(scenario, ekf_delay_s=40.0)
    assert set_mode(v, SubMode.GUIDED) is MavResult.FAILED
    assert set_mode(v, SubMode.ALT_HOLD) is MavResult.ACCEPTED  # needs no position
    run(v, 40.0)
    assert set_mode(v, SubMode.GUIDED) is MavResult.ACCEPTED


def test_arm_and_disarm(scenario: Scenario) -> None:
    v = make(scenario)
    assert command(v, 400, 1)[0] is MavResult.ACCEPTED
    assert v.armed and v.system_status is SystemStatus.ACTIVE
    assert command(v, 400, 0, 21196)[0] is MavResult.ACCEPTED  # force disarm
    assert not v.armed
    assert command(v, 400, 1, 2989)[0] is MavResult.ACCEPTED  # force arm
    assert command(v, 400, 0.5)[0] is MavResult.DENIED


def test_duplicate_commands_are_harmless_and_each_is_acked(scenario: Scenario) -> None:
    # MAVSDK resends a command every 0.5 s until acked: four copies, four ACKs, one effect.
    v = guided_armed(scenario)
    stream(v, target(vel=(0.8, 0.0), yaw=0.0), 5.0)
    for _ in range(4):
        assert set_mode(v, SubMode.GUIDED) is MavResult.ACCEPTED
        assert command(v, 400, 1)[0] is MavResult.ACCEPTED
    assert v.guided.target is not None, "re-entering the same mode keeps the target"
    assert v.counters["mode_changes"] == 1 and v.counters["arms"] == 1


def test_unknown_commands_are_unsupported(scenario: Scenario) -> None:
    v = make(scenario)
    assert command(v, 31010)[0] is MavResult.UNSUPPORTED
    assert command(v, 246, 1)[0] is MavResult.UNSUPPORTED  # no reboot in the bridge


def test_requested_messages_go_to_the_requester(scenario: Scenario) -> None:
    v = make(scenario)
    for cmd, params, msg in [
        (512, (148,), Msg.AUTOPILOT_VERSION),
        (512, (49,), Msg.GPS_GLOBAL_ORIGIN),
        (512, (245,), Msg.EXTENDED_SYS_STATE),
        (410, (), Msg.HOME_POSITION),
        (520, (1,), Msg.AUTOPILOT_VERSION),
    ]:
        result, extra = command(v, cmd, *params)
        assert result is MavResult.ACCEPTED
        assert extra == [Reply(GCS, SendMessage(msg))]
    assert command(v, 512, 9999)[0] is MavResult.FAILED


def test_ping_and_timesync_are_answered(scenario: Scenario) -> None:
    v = make(scenario)
    run(v, 1.5)
    assert v.handle(PingRequest(123, 7), GCS, 0.0) == [Reply(GCS, PingReply(123, 7))]
    assert v.handle(TimesyncRequest(55), GCS, 0.0) == [Reply(GCS, TimesyncReply(1_500_000_000, 55))]


# --- GUIDED -----------------------------------------------------------------------------------


def test_velocity_and_yaw_move_the_vehicle_accordingly(scenario: Scenario) -> None:
    # GIVEN still water and velocity 0.8 m/s north, yaw 0 (the vehicle faces north)
    # WHEN streamed at 10 Hz for 20 s THEN surge target = 0.8 (body-x of the velocity),
    # so the vehicle runs north at 0.8 m/s and barely moves east.
    v = guided_armed(scenario)
    n0, e0 = v.state.north_m, v.state.east_m
    stream(v, target(vel=(0.8, 0.0), yaw=0.0), 20.0)
    nav = v.nav()
    assert nav.vel_north_m_s == pytest.approx(0.8, abs=0.02)
    assert abs(nav.vel_east_m_s) < 0.02
    assert 14.0 < nav.north_m - n0 < 16.0
    assert abs(nav.east_m - e0) < 0.1
    assert abs(nav.yaw_rad) < math.radians(1.0)


def test_velocity_and_yaw_are_independent_targets(scenario: Scenario) -> None:
    # GIVEN velocity 0.8 m/s north with yaw 60 deg: THEN heading -> 60 deg, and the
    # underactuated vehicle surges at the body-x component 0.8 cos 60 = 0.4 m/s along it:
    # ground velocity (0.4 cos 60, 0.4 sin 60) = (0.2, 0.346) m/s.
    v = guided_armed(scenario)
    stream(v, target(vel=(0.8, 0.0), yaw=math.radians(60.0)), 20.0)
    nav = v.nav()
    assert math.degrees(nav.yaw_rad) == pytest.approx(60.0, abs=0.5)
    assert nav.vel_north_m_s == pytest.approx(0.2, abs=0.01)
    assert nav.vel_east_m_s == pytest.approx(0.4 * math.sin(math.radians(60.0)), abs=0.01)


def test_velocity_expires_after_the_timeout_and_the_vehicle_stops(scenario: Scenario) -> None:
    v = guided_armed(scenario)
    stream(v, target(vel=(0.8, 0.0), yaw=0.0), 10.0)
    t_last = v.t_s - 0.1  # the last setpoint arrived one period ago
    run(v, t_last + 2.9 - v.t_s)
    assert v.setpoint.vel_north_m_s == pytest.approx(0.8), "still commanded before 3 s"
    assert speed(v) == pytest.approx(0.8, abs=0.02)
    run(v, 0.2)  # now 3.1 s after the last setpoint
    assert v.setpoint.vel_north_m_s == 0.0 and v.setpoint.thrust
    run(v, 2.0)
    assert speed(v) < 0.02, "stopped within 2 s of the 3 s timeout"
    assert abs(v.nav().yaw_rad) < math.radians(1.0), "the heading is held"


def test_the_timeout_is_a_parameter(scenario: Scenario) -> None:
    v = guided_armed(scenario)
    v.handle(ParamSet("GUID_TIMEOUT", 1.0, 9), GCS, 0.0)
    stream(v, target(vel=(0.8, 0.0), yaw=0.0), 5.0)
    run(v, 1.0)
    assert v.setpoint.vel_north_m_s == 0.0


def test_yaw_rate_only_spin_outlives_the_velocity_timeout(scenario: Scenario) -> None:
    # ArduSub's guided_vel_control_run zeroes only the velocity at GUIDED_VEL_TIMEOUT_MS
    v = guided_armed(scenario)
    stream(v, target(vel=(0.0, 0.0), yaw_rate=0.2), 5.0)
    turned = v.nav().yaw_rad
    assert turned == pytest.approx(1.0, abs=0.15)
    run(v, 5.0)
    assert v.setpoint.vel_north_m_s == 0.0 and v.setpoint.vel_east_m_s == 0.0
    assert ssa(v.nav().yaw_rad - turned) == pytest.approx(0.2 * 5.0, abs=0.15)
    # still spinning at the commanded rate (averaged: the heading target moves in 20 Hz
    # steps, so the instantaneous rate ripples within each control tick)
    before = v.nav().yaw_rad
    run(v, 1.0)
    assert ssa(v.nav().yaw_rad - before) == pytest.approx(0.2, abs=0.01)


def test_yaw_with_yaw_rate_turns_at_most_at_that_rate(scenario: Scenario) -> None:
    v = guided_armed(scenario)
    stream(v, target(vel=(0.0, 0.0), yaw=math.radians(90.0), yaw_rate=0.1), 5.0)
    assert v.nav().yaw_rad == pytest.approx(0.5, abs=0.06)
    stream(v, target(vel=(0.0, 0.0), yaw=math.radians(90.0), yaw_rate=0.1), 15.0)
    assert math.degrees(v.nav().yaw_rad) == pytest.approx(90.0, abs=0.5)


def test_a_setpoint_without_yaw_holds_the_current_heading(scenario: Scenario) -> None:
    v = guided_armed(scenario)
    stream(v, target(vel=(0.0, 0.0), yaw=math.radians(30.0)), 10.0)
    stream(v, target(vel=(0.5, 0.0)), 10.0)  # cancels the yaw target
    assert math.degrees(v.nav().yaw_rad) == pytest.approx(30.0, abs=1.0)


def test_a_position_target_is_reached_and_held(scenario: Scenario) -> None:
    # GIVEN a LOCAL_NED position 10 m north of the vehicle, no yaw (the vehicle points at it)
    v = guided_armed(scenario)
    goal = (scenario.initial.north_m + 10.0, scenario.initial.east_m)
    assert v.handle(target(pos=goal), COMPANION, 0.0) == []
    run(v, 60.0)  # no timeout for position targets
    nav = v.nav()
    assert math.hypot(nav.north_m - goal[0], nav.east_m - goal[1]) < 1.0
    assert speed(v) < 0.05


def _nav(yaw_deg: float) -> NavSample:
    return NavSample(0.0, 10.0, 20.0, math.radians(yaw_deg), 0.0, 0.0)


@pytest.mark.parametrize(
    ("frame", "yaw_deg", "expected_ne"),
    [
        (1, 90.0, (3.0, 4.0)),  # LOCAL_NED: absolute
        (7, 90.0, (13.0, 24.0)),  # LOCAL_OFFSET_NED: vehicle + offset, not rotated
        (8, 90.0, (6.0, 23.0)),  # BODY_NED: forward 3 = east, right 4 = south
        (9, 90.0, (6.0, 23.0)),  # BODY_OFFSET_NED: the same offset
    ],
)
def test_position_frames(frame: int, yaw_deg: float, expected_ne: tuple[float, float]) -> None:
    # vehicle at (10, 20) heading east; x = 3, y = 4 in the given frame
    tgt = resolve_position_target(target(pos=(3.0, 4.0), frame=frame), _nav(yaw_deg))
    assert not isinstance(tgt, DropReason)
    assert (tgt.north_m, tgt.east_m) == pytest.approx(expected_ne)
    assert tgt.kind is TargetKind.POSITION and tgt.yaw_mode is YawMode.TOWARDS_TARGET


def test_body_velocity_is_rotated_by_the_heading_and_yaw_stays_absolute() -> None:
    tgt = resolve_position_target(target(vel=(0.5, 0.0), yaw=0.3, frame=8), _nav(90.0))
    assert not isinstance(tgt, DropReason)
    assert (tgt.vel_north_m_s, tgt.vel_east_m_s) == pytest.approx((0.0, 0.5))
    assert tgt.yaw_rad == pytest.approx(0.3)
    # BODY_OFFSET_NED: yaw relative to the heading (ArduCopter's reading)
    rel = resolve_position_target(target(vel=(0.5, 0.0), yaw=0.3, frame=9), _nav(90.0))
    assert not isinstance(rel, DropReason)
    assert rel.yaw_rad == pytest.approx(math.radians(90.0) + 0.3)


def test_any_bit_of_a_group_ignores_the_whole_group() -> None:
    # velocity with only vz ignored: the velocity group is ignored, position used
    pt = target(pos=(1.0, 2.0))
    pt = PositionTarget(1, (pt.type_mask & ~0b111_000) | 0b100_000, 1.0, 2.0, 0, 9, 9, 0, 0, 0)
    tgt = resolve_position_target(pt, _nav(0.0))
    assert not isinstance(tgt, DropReason)
    assert tgt.kind is TargetKind.POSITION


def test_the_companions_path_setpoint_is_a_position_velocity_target() -> None:
    # `velocity_setpoint: path` sends position + velocity + yaw, type_mask 2496, through the
    # companion's own encoder; the bridge decodes it as ArduSub's posvel branch does
    from companion.mavlink.encode import setpoint_message
    from sim_bridge.mavlink.codec import to_event

    msg = setpoint_message(
        target_system=1,
        target_component=1,
        time_boot_ms=1000,
        vel_north_m_s=0.0,
        vel_east_m_s=0.8,
        yaw_rad=math.radians(90.0),
        position_ned_m=(3.0, 4.0, 2.5),
    )
    assert msg.type_mask == 2496
    pt = to_event(msg)
    assert isinstance(pt, PositionTarget)
    tgt = resolve_position_target(pt, _nav(0.0))
    assert not isinstance(tgt, DropReason)
    assert tgt.kind is TargetKind.POSITION_VELOCITY and tgt.yaw_mode is YawMode.ABSOLUTE
    assert (tgt.north_m, tgt.east_m) == pytest.approx((3.0, 4.0))
    assert (tgt.vel_north_m_s, tgt.vel_east_m_s) == pytest.approx((0.0, 0.8))
    assert tgt.yaw_rad == pytest.approx(math.radians(90.0))


@pytest.mark.parametrize(
    ("kind", "expected_vn_m_s"),
    [
        (TargetKind.POSITION, 0.0),  # arrived: inside WPNAV_RADIUS nothing pulls
        (TargetKind.POSITION_VELOCITY, POSITION_GAIN_1_S * 0.4),  # tracked all the way
    ],
)
def test_only_a_fixed_position_target_has_an_arrival_dead_zone(
    kind: TargetKind, expected_vn_m_s: float
) -> None:
    # GIVEN a target 0.4 m north of the vehicle, well inside a 2 m WPNAV_RADIUS, not moving
    nav = NavSample(1.0, 10.0, 20.0, 0.0, 0.0, 0.0)
    ctl = GuidedController()
    ctl.target = GuidedTarget(kind, 1.0, YawMode.ABSOLUTE, 0.0, north_m=10.4, east_m=20.0)
    limits = GuidedLimits(velocity_timeout_s=3.0, attitude_timeout_s=1.0, speed_m_s=1.0,
                          radius_m=2.0)  # fmt: skip
    # WHEN the controller turns it into a setpoint
    sp = ctl.setpoint(nav, 0.05, limits)
    # THEN only the posvel target (the companion's path mode) still corrects the 0.4 m
    assert (sp.vel_north_m_s, sp.vel_east_m_s) == pytest.approx((expected_vn_m_s, 0.0))


def test_a_moving_position_velocity_target_is_followed(scenario: Scenario) -> None:
    # GIVEN a point moving east at 0.5 m/s along the line north = n0 + 2, streamed at 10 Hz
    # (vehicle time) as the companion's path setpoint does, in still water
    v = guided_armed(scenario)
    n0, e0 = scenario.initial.north_m + 2.0, scenario.initial.east_m
    for i in range(600):
        t = 0.1 * i
        sp = target(pos=(n0, e0 + 0.5 * t), vel=(0.0, 0.5), yaw=math.radians(90.0))
        assert v.handle(sp, COMPANION, 0.0) == []
        run(v, 0.1)
    # THEN after a minute the vehicle is on the line, near the point, moving with it
    nav = v.nav()
    assert abs(nav.north_m - n0) < 0.3
    assert abs(nav.east_m - (e0 + 0.5 * 59.9)) < 1.5
    assert nav.vel_east_m_s == pytest.approx(0.5, abs=0.1)
    assert v.drops == {}


@pytest.mark.parametrize(
    ("setpoint", "reason"),
    [
        (target(vel=(0.5, 0.0), frame=6), DropReason.BAD_FRAME),  # GLOBAL_RELATIVE_ALT_INT
        (PositionTarget(1, 0b1111_1111_1111, 0, 0, 0, 0, 0, 0, 0, 0), DropReason.BAD_MASK),
        # ArduSub takes a target only with the acceleration ignored (2503 without bits 6-8)
        (
            PositionTarget(1, 2503 & ~0b111_000_000, 0, 0, 0, 0.5, 0, 0, 0, 0),
            DropReason.ACCELERATION,
        ),
        (target(vel=(math.nan, 0.0), yaw=0.0), DropReason.NON_FINITE),
        (AttitudeTarget(1 << 7, (1.0, 0.0, 0.0, 0.0), 0.5), DropReason.BAD_ATTITUDE_MASK),
        (AttitudeTarget(1 << 6, (1.0, 0.0, 0.0, 0.0), 0.5), DropReason.BAD_ATTITUDE_MASK),
        (AttitudeTarget(0, (0.0, 0.0, 0.0, 0.0), 0.5), DropReason.BAD_QUATERNION),
        (UnsupportedTarget("SET_POSITION_TARGET_GLOBAL_INT"), DropReason.UNSUPPORTED),
    ],
)
def test_bad_setpoints_are_dropped_and_counted(
    scenario: Scenario,
    setpoint: PositionTarget | AttitudeTarget | UnsupportedTarget,
    reason: DropReason,
) -> None:
    v = guided_armed(scenario)
    replies = v.handle(setpoint, COMPANION, 10.0)
    assert v.drops == {reason: 1}
    assert v.guided.target is None
    (report,) = replies
    assert report.to is None and isinstance(report.body, StatusText)
    assert reason.value in report.body.text


def test_setpoints_outside_guided_are_dropped_with_rate_limited_reports(scenario: Scenario) -> None:
    v = make(scenario)  # MANUAL
    first = v.handle(target(vel=(0.5, 0.0), yaw=0.0), COMPANION, 100.0)
    assert [type(r.body) for r in first] == [StatusText]
    for i in range(20):  # within 5 s of wall time: counted, not reported
        assert v.handle(target(vel=(0.5, 0.0), yaw=0.0), COMPANION, 100.1 + 0.1 * i) == []
    assert v.drops[DropReason.NOT_GUIDED] == 21
    assert v.poll(103.0) == []
    (summary,) = v.poll(105.1)
    assert isinstance(summary.body, StatusText)
    assert summary.body.text == "Dropped 20 setpoints (20 not in GUIDED)"


def test_attitude_target_sets_the_heading_then_times_out(scenario: Scenario) -> None:
    v = guided_armed(scenario)
    half = math.radians(45.0) / 2.0
    q = (math.cos(half), 0.0, 0.0, math.sin(half))
    assert yaw_from_quaternion(*q) == pytest.approx(math.radians(45.0))
    stream(v, AttitudeTarget(0, q, 0.5), 5.0)
    assert math.degrees(v.nav().yaw_rad) == pytest.approx(45.0, abs=0.5)
    assert v.setpoint.vel_north_m_s == 0.0 and v.setpoint.vel_east_m_s == 0.0
    run(v, 1.5)  # 1 s timeout: the yaw target stays (ArduSub keeps guided_angle_state.yaw_cd)
    assert math.degrees(v.setpoint.yaw_rad) == pytest.approx(45.0, abs=0.5)


def test_attitude_target_yaw_outlives_its_timeout(scenario: Scenario) -> None:
    # GIVEN a vehicle turned to 120 deg, WHEN one target of -150 deg arrives and nothing
    # after it, THEN it completes the 90 deg turn although the 1 s timeout passes mid-turn
    v = guided_armed(scenario)

    def quat(deg: float) -> tuple[float, float, float, float]:
        half = math.radians(deg) / 2.0
        return (math.cos(half), 0.0, 0.0, math.sin(half))

    stream(v, AttitudeTarget(0, quat(120.0), 0.5), 5.0)
    stream(v, AttitudeTarget(0, quat(-150.0), 0.5), 0.1)  # a single message
    run(v, 4.0)
    assert math.degrees(v.nav().yaw_rad) == pytest.approx(-150.0, abs=1.0)


# --- AUTO -------------------------------------------------------------------------------------


def run_auto(v: VehicleCore, max_s: float = 200.0) -> list[tuple[float, int]]:
    reached = []
    while v.mission_state is not MissionState.COMPLETE and v.t_s < max_s:
        for reply in run(v, 0.05):
            if isinstance(reply.body, MissionItemReached):
                assert reply.to is None  # to every link
                reached.append((v.t_s, reply.body.seq))
    return reached


def test_auto_runs_the_paper_mission_like_the_offline_llos_baseline(scenario: Scenario) -> None:
    # GIVEN the paper mission uploaded and AUTO engaged at t = 0 from the initial position
    v = make(scenario)
    upload_paper(v)
    assert set_mode(v, SubMode.AUTO) is MavResult.ACCEPTED
    assert command(v, 400, 1)[0] is MavResult.ACCEPTED
    samples = []
    reached = []
    while v.mission_state is not MissionState.COMPLETE and v.t_s < 200.0:
        replies, states = v.advance(5, sample_every=1)
        samples += states
        reached += [r.body.seq for r in replies if isinstance(r.body, MissionItemReached)]
    # THEN one MISSION_ITEM_REACHED per item, in order, and the run is the offline
    # closed loop with LLOS and no sideslip feedback ("the autopilot alone")
    assert reached == [1, 2, 3, 4, 5]
    offline = run_closed_loop(
        scenario.with_guidance(law=Law.LLOS, sideslip=False).closed_loop_config()
    )
    assert offline.t_complete_s is not None
    assert v.t_s == pytest.approx(offline.t_complete_s, abs=0.1)
    # waypoints went through 1e-7 degree and the flat earth: the tracks agree to 2 cm
    n = min(len(samples), len(offline.trace))
    gap = max(
        math.hypot(
            samples[i]["north_m"] - offline.trace.north_m[i],
            samples[i]["east_m"] - offline.trace.east_m[i],
        )
        for i in range(n)
    )
    assert gap < 0.02
    tel = v.telemetry()
    assert (tel.mission_seq, tel.mission_total, tel.mission_state) == (5, 5, MissionState.COMPLETE)
    run(v, 5.0)
    # after the mission: surge over ground 0 at the held heading (the current still
    # carries the vehicle sideways)
    assert abs(v.sim_state()["u_m_s"]) < 0.02
    assert v.setpoint.thrust


def test_auto_pauses_outside_auto_and_resumes_at_the_current_item(scenario: Scenario) -> None:
    v = make(scenario)
    upload_paper(v)
    set_mode(v, SubMode.AUTO)
    command(v, 400, 1)
    first = []
    while len(first) < 2:
        first += [r.body.seq for r in run(v, 0.05) if isinstance(r.body, MissionItemReached)]
    assert first == [1, 2]
    set_mode(v, SubMode.MANUAL)
    assert v.mission_state is MissionState.PAUSED and not v.setpoint.thrust
    run(v, 3.0)
    set_mode(v, SubMode.AUTO)
    assert v.mission_state is MissionState.ACTIVE and v.mission_seq == 3
    assert [s for _, s in run_auto(v)] == [3, 4, 5]


def test_set_current_jumps_to_an_item(scenario: Scenario) -> None:
    v = make(scenario)
    upload_paper(v)
    result, extra = command(v, 224, 4)
    assert result is MavResult.ACCEPTED and extra == [Reply(None, SendMessage(Msg.MISSION_CURRENT))]
    assert command(v, 224, 9)[0] is MavResult.FAILED
    assert v.mission_seq == 4
    v.handle(MissionSetCurrent(4), GCS, 0.0)
    set_mode(v, SubMode.AUTO)
    command(v, 400, 1)
    assert [s for _, s in run_auto(v)] == [4, 5]


def test_mission_start_switches_to_auto(scenario: Scenario) -> None:
    v = make(scenario)
    assert command(v, 300)[0] is MavResult.FAILED  # no mission
    upload_paper(v)
    command(v, 400, 1)
    assert command(v, 300, 2)[0] is MavResult.ACCEPTED
    assert v.mode is SubMode.AUTO and v.mission_state is MissionState.ACTIVE
    assert [s for _, s in run_auto(v)] == [2, 3, 4, 5]


# --- parameters -------------------------------------------------------------------------------


def test_parameters_are_listed_read_and_set(scenario: Scenario) -> None:
    v = make(scenario)
    listed = [r.body for r in v.handle(ParamRequestList(), GCS, 0.0)]
    names = [p.name for p in listed if isinstance(p, ParamValue)]
    for name in ("WPNAV_RADIUS", "SIM_CURRENT_SPD", "SIM_CURRENT_DIR", "GUID_TIMEOUT",
                 "GUID_ATT_TIMEOUT", "SYSID_THISMAV"):  # fmt: skip
        assert name in names
    assert all(isinstance(p, ParamValue) and p.count == len(names) for p in listed)
    (radius,) = v.handle(ParamRequestRead("WPNAV_RADIUS", -1), GCS, 0.0)
    assert radius.body == ParamValue(
        "WPNAV_RADIUS", 80.0, 9, len(names), names.index("WPNAV_RADIUS")
    )
    (by_index,) = v.handle(ParamRequestRead("", names.index("GUID_TIMEOUT")), GCS, 0.0)
    assert isinstance(by_index.body, ParamValue) and by_index.body.value == 3.0
    assert v.handle(ParamRequestRead("NO_SUCH_PARAM", -1), GCS, 0.0) == []


def test_setting_the_current_changes_it_live(scenario: Scenario) -> None:
    v = make(scenario)
    replies = v.handle(ParamSet("SIM_CURRENT_DIR", 180.0, 9), GCS, 0.0)
    assert replies[0].to is None and isinstance(replies[0].body, ParamValue)
    v.handle(ParamSet("SIM_CURRENT_SPD", 0.5, 9), GCS, 0.0)
    run(v, 20.0)
    # drifting south at 0.5 m/s (disarmed): ground velocity = the current
    nav = v.nav()
    assert nav.vel_north_m_s == pytest.approx(-0.5, abs=0.02)
    assert abs(nav.vel_east_m_s) < 0.02
    assert v.sim_state()["current_north_m_s"] == pytest.approx(-0.5)


def test_bad_parameter_values_are_refused(scenario: Scenario) -> None:
    v = make(scenario)
    for name, value in [
        ("WPNAV_RADIUS", 5000.0),
        ("SIM_CURRENT_SPD", math.inf),
        ("SYSID_THISMAV", 7),
    ]:
        replies = v.handle(ParamSet(name, value, 9), GCS, 0.0)
        value_reply, text = replies
        assert isinstance(value_reply.body, ParamValue)
        assert value_reply.body.value == v.params[name], "answers the unchanged value"
        assert isinstance(text.body, StatusText) and name in text.body.text
    assert v.params["WPNAV_RADIUS"] == 80.0
    assert v.handle(ParamSet("NO_SUCH_PARAM", 1.0, 9), GCS, 0.0) == []


# --- telemetry --------------------------------------------------------------------------------


def count_due(sched: TelemetryScheduler, seconds: float, start: float = 0.0) -> dict[Msg, int]:
    counts: dict[Msg, int] = {}
    for k in range(round(seconds / 0.01)):
        for msg in sched.due(start + k * 0.01):
            counts[msg] = counts.get(msg, 0) + 1
    return counts


def test_default_rates_are_ardusubs() -> None:
    counts = count_due(TelemetryScheduler(), 10.0)
    assert counts == {
        Msg.HEARTBEAT: 10,
        Msg.SYS_STATUS: 20,
        Msg.SCALED_PRESSURE2: 20,  # RAW_SENSORS at 2 Hz: the depth sensor
        Msg.MISSION_CURRENT: 20,
        Msg.GLOBAL_POSITION_INT: 30,
        Msg.LOCAL_POSITION_NED: 30,
        Msg.ATTITUDE: 100,
        Msg.VFR_HUD: 100,
        Msg.SYSTEM_TIME: 30,
    }


def test_message_interval_and_data_streams() -> None:
    sched = TelemetryScheduler()
    assert sched.set_message_interval(32, 50_000, 0.0) is MavResult.ACCEPTED  # 20 Hz
    assert sched.set_message_interval(30, -1, 0.0) is MavResult.ACCEPTED  # ATTITUDE off
    assert sched.set_message_interval(245, 500_000, 0.0) is MavResult.ACCEPTED
    assert sched.set_message_interval(9999, 1000, 0.0) is MavResult.FAILED
    counts = count_due(sched, 10.0)
    assert counts[Msg.LOCAL_POSITION_NED] == 200
    assert Msg.ATTITUDE not in counts
    assert counts[Msg.EXTENDED_SYS_STATE] == 20
    assert counts[Msg.GLOBAL_POSITION_INT] == 30, "the rest of the stream is untouched"
    assert sched.interval_us(32) == 50_000 and sched.interval_us(30) == -1
    # a whole stream, then everything off except heartbeats and per-message settings
    assert sched.request_data_stream(Stream.POSITION, 5, True, 10.0)
    assert count_due(sched, 10.0, 10.0)[Msg.GLOBAL_POSITION_INT] == 50
    assert sched.request_data_stream(Stream.ALL, 0, False, 20.0)
    assert set(count_due(sched, 10.0, 20.0)) == {
        Msg.HEARTBEAT,
        Msg.LOCAL_POSITION_NED,
        Msg.EXTENDED_SYS_STATE,
    }
    sched.set_message_interval(32, 0, 30.0)  # back to the stream's (now off) rate
    assert Msg.LOCAL_POSITION_NED not in count_due(sched, 10.0, 30.0)


def test_intervals_are_per_link_and_commands_ack(scenario: Scenario) -> None:
    v = make(scenario)
    assert command(v, 511, 32, 100_000)[0] is MavResult.ACCEPTED
    result, extra = command(v, 510, 32)
    assert result is MavResult.ACCEPTED and extra == [Reply(GCS, MessageInterval(32, 100_000))]
    other = Peer(3, 255, 230)
    assert command(v, 510, 32, peer=other)[1] == [Reply(other, MessageInterval(32, 333_333))]


def test_telemetry_reports_the_vehicle(scenario: Scenario) -> None:
    v = make(scenario)
    run(v, 2.5)
    tel = v.telemetry()
    lat, lon = geodetic_from_ned(
        v.state.north_m, v.state.east_m, origin_lat_deg=41.9794, origin_lon_deg=2.8214
    )
    assert (tel.lat_deg, tel.lon_deg) == (lat, lon)
    assert tel.t_s == pytest.approx(2.5)
    assert (tel.mission_total, tel.mission_id) == (0xFFFF, 0)
    upload_paper(v)
    tel = v.telemetry()
    assert (tel.mission_seq, tel.mission_total, tel.mission_state) == (
        1,
        5,
        MissionState.NOT_STARTED,
    )
    assert tel.mission_id == v.mission.mission_id() != 0


def test_noise_is_seeded(scenario: Scenario) -> None:
    def sequence(seed: int | None) -> list[float]:
        v = make(scenario, noise=NoiseModel() if seed is not None else None, noise_seed=seed or 0)
        out = []
        for _ in range(5):
            run(v, 0.1)
            tel = v.telemetry()
            out += [tel.north_m - v.state.north_m, tel.yaw_rad - v.state.yaw_rad]
        return out

    assert sequence(3) == sequence(3)
    assert sequence(3) != sequence(4)
    assert sequence(None) == [0.0] * 10
    assert 0.0 < max(abs(x) for x in sequence(3)) < 0.5


def test_gcs_failsafe_disarms_when_enabled(scenario: Scenario) -> None:
    v = guided_armed(scenario)
    v.handle(Heartbeat(6, 8, 0, 0, 4), GCS, 0.0)
    run(v, 10.0)
    assert v.armed, "FS_GCS_ENABLE is 0 by default"
    v.handle(ParamSet("FS_GCS_ENABLE", 1, 2), GCS, 0.0)
    v.handle(Heartbeat(6, 8, 0, 0, 4), GCS, 0.0)
    v.handle(Heartbeat(18, 8, 0, 0, 4), COMPANION, 0.0)
    run(v, 4.9)
    assert v.armed
    texts = [r.body.text for r in run(v, 0.3) if isinstance(r.body, StatusText)]
    assert texts == ["GCS Failsafe"]
    assert not v.armed and v.system_status is SystemStatus.CRITICAL
    v.handle(Heartbeat(6, 8, 0, 0, 4), GCS, 0.0)
    assert v.system_status is SystemStatus.STANDBY


# --- nothing a peer sends breaks the vehicle ----------------------------------------------------

_ANY_FLOAT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=32),
    st.sampled_from([0.0, 1.0, -1.0, 1e30, -1e30, 4.0, 3.0, 19.0]),
)
_COMMANDS = st.sampled_from([176, 400, 511, 510, 512, 410, 520, 224, 300, 178, 246, 31000, 0])


def _any_event() -> st.SearchStrategy[object]:
    f = _ANY_FLOAT
    return st.one_of(
        st.builds(CommandRequest, _COMMANDS, st.tuples(f, f, f, f, f, f, f)),
        st.builds(SetModeRequest, st.integers(0, 255), st.integers(0, 2**32 - 1)),
        st.builds(
            PositionTarget, st.integers(0, 21), st.integers(0, 0xFFFF), f, f, f, f, f, f, f, f
        ),
        st.builds(AttitudeTarget, st.integers(0, 255), st.tuples(f, f, f, f), f),
        st.builds(
            ParamSet,
            st.sampled_from(
                [
                    "WPNAV_RADIUS",
                    "WPNAV_SPEED",
                    "SIM_CURRENT_SPD",
                    "SIM_CURRENT_DIR",
                    "GUID_TIMEOUT",
                    "FS_GCS_ENABLE",
                    "SYSID_THISMAV",
                    "NOPE",
                    "",
                ]
            ),
            f,
            st.integers(0, 10),
        ),
        st.builds(ParamRequestRead, st.text(max_size=16), st.integers(-1, 20)),
        st.builds(MissionSetCurrent, st.integers(0, 0xFFFF)),
        st.builds(
            Heartbeat,
            st.integers(0, 255),
            st.integers(0, 255),
            st.integers(0, 255),
            st.integers(0, 2**32 - 1),
            st.integers(0, 255),
        ),
    )


@settings(max_examples=150, deadline=None)
@given(events=st.lists(st.tuples(_any_event(), st.sampled_from([GCS, COMPANION])), max_size=25))
def test_arbitrary_field_values_never_break_the_vehicle(scenario: Scenario, events) -> None:
    # GIVEN any sequence of well-formed messages with arbitrary values (NaN, inf, 1e30, modes
    # that do not exist, unknown commands) THEN the vehicle never raises and its physical
    # state stays finite.
    v = make(scenario)
    upload_paper(v)
    for i, (event, peer) in enumerate(events):
        v.handle(event, peer, float(i))  # type: ignore[arg-type]
        v.advance(7)
        v.poll(float(i))
        v.telemetry()
    v.advance(200)
    s = v.state
    assert all(
        math.isfinite(x) for x in (s.north_m, s.east_m, s.yaw_rad, s.u_r_m_s, s.v_r_m_s, s.r_rad_s)
    )

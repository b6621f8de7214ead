"""The yaw-sized guidance keys from the autopilot and from the vehicle's own turns
(companion/core/turning.py, companion/run/turnsetup.py, docs/MODEL.md §13.8): hand-derived
values, a vehicle that turns slower than its parameter says, an explicit key winning, the
read-only parameters, the crab seeded at engagement and the drifting vehicle's water speed."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.core.guidance import Guidance, NavSample, Path
from companion.core.guidance_params import GuidanceParams
from companion.core.turning import (
    GUIDED_YAW_SLEW_RAD_S,
    YawIdentifier,
    autopilot_yaw_limits,
    derive_turning,
    effective_limit,
)
from companion.mavlink.messages import Attitude, LocalPosition
from companion.run.autosetup import ARSPD_TYPE, FRAME_CONFIG
from companion.run.engage import seed_crab
from companion.run.navigation import DRIFT_OBSERVE_S, DRIFT_SETTLE_S, Navigation
from companion.run.params import NAMES, ParamTable
from companion.run.turnsetup import TurnSetup
from companion.settings import (
    CompanionConfig,
    FromAutopilot,
    LinkConfig,
    config_from_data,
    config_to_data,
)
from sim_bridge.mavlink.loopback import LoopbackLink as LoopbackLinkBase
from tests.test_autosetup import DeafToSetup, _run, paper_scenario  # noqa: F401 (fixture)

DEG = math.pi / 180.0


# --- the autopilot's parameters ----------------------------------------------------------------


def test_atc_rate_and_accel_in_their_units_and_guided_slew_caps_the_rate() -> None:
    rate, accel, why = autopilot_yaw_limits(
        {"ATC_RATE_Y_MAX": 40.0, "ATC_ACCEL_Y_MAX": 20000.0}, is_sub=True
    )
    assert rate == pytest.approx(40 * DEG) and accel == pytest.approx(200 * DEG)  # cdeg/s^2
    assert "ATC_RATE_Y_MAX 40 deg/s" in why
    # 0 is "no limit" in ArduPilot: GUIDED's 60 deg/s slew is then the limit, as above 60
    for value in (0.0, 90.0):
        rate, accel, _ = autopilot_yaw_limits({"ATC_RATE_Y_MAX": value}, is_sub=True)
        assert rate == GUIDED_YAW_SLEW_RAD_S == pytest.approx(60 * DEG) and accel is None
    # not an ArduSub: its own limit, or none
    assert autopilot_yaw_limits({"ATC_RATE_Y_MAX": 90.0}, is_sub=False)[0] == pytest.approx(
        90 * DEG
    )
    assert autopilot_yaw_limits({}, is_sub=False)[:2] == (None, None)


def test_the_rule_from_rate_and_accel_to_the_four_keys_by_hand() -> None:
    t = derive_turning(40 * DEG, 200 * DEG, r_min_m=0.8)
    assert t.corner_speed_m_s == pytest.approx(0.6981317 * 0.4)  # r R_min / 2 = 0.279 m/s
    assert t.sideslip_turn_rate_rad_s == pytest.approx(10 * DEG)  # a quarter
    assert derive_turning(None, 200 * DEG, r_min_m=0.8).corner_speed_m_s is None
    # (A2) with the ramp: U / r + U r / (2 alpha) = 1.43239 + 0.1 at 1 m/s
    p = GuidanceParams(yaw_time_s=None, yaw_rate_max_rad_s=40 * DEG, yaw_accel_max_rad_s2=200 * DEG)
    assert p.actuator_radius_m(1.0) == pytest.approx(1 / (40 * DEG) + 0.1)
    assert GuidanceParams(yaw_time_s=None, yaw_rate_max_rad_s=40 * DEG).actuator_radius_m(
        1.0
    ) == pytest.approx(1.4323945)
    with pytest.raises(ValueError, match="yaw_accel_max_rad_s2 must be a finite number > 0"):
        GuidanceParams(yaw_accel_max_rad_s2=0.0)


# --- the vehicle's own turns -------------------------------------------------------------------


def _turn(
    ident: YawIdentifier, *, t0: float, rate: float, accel: float, angle: float, dt: float = 0.05
) -> tuple[float, bool]:
    """A turn to `angle` from heading 0: r = min(accel t, rate) until there, then a still
    sample (the command reached). Returns (time after it, whether `observe` said changed)."""
    t, yaw, changed = 0.0, 0.0, False
    while yaw < angle:
        r = min(accel * t, rate)
        changed |= ident.observe(t0 + t, yaw, r, angle)
        yaw += r * dt
        t += dt
    changed |= ident.observe(t0 + t, angle, 0.0, angle)
    return t0 + t, changed


def test_a_saturated_turn_gives_its_plateau_and_its_rise_by_hand() -> None:
    ident = YawIdentifier()
    # 0.5 rad/s reached at 2 rad/s^2 (at t = 0.25 s, a sample instant at 20 Hz): 10 % to
    # 90 % of the plateau takes 0.4 / 2 = 0.2 s, so 0.8 x 0.5 / 0.2 = 2.0 rad/s^2
    _, changed = _turn(ident, t0=10.0, rate=0.5, accel=2.0, angle=90 * DEG)
    assert changed and ident.turns == 1
    assert ident.rate_rad_s == pytest.approx(0.5)
    assert ident.accel_rad_s2 == pytest.approx(2.0)


def test_a_short_turn_or_no_command_is_no_evidence() -> None:
    ident = YawIdentifier()
    # 25 deg: saturated (>= 15 deg off) for 10 deg of it, far under MIN_TURN_S
    _, changed = _turn(ident, t0=0.0, rate=0.5, accel=2.0, angle=25 * DEG)
    assert not changed and ident.rate_rad_s is None
    assert not ident.observe(5.0, 0.0, 0.5, None)  # not steering
    assert ident.rate_rad_s is None


def test_a_vehicle_that_turns_slower_than_its_parameter_says_is_believed() -> None:
    param = 40 * DEG
    slow = YawIdentifier()
    _turn(slow, t0=0.0, rate=0.5, accel=2.0, angle=90 * DEG)  # 28.6 deg/s < 0.85 x 40
    assert effective_limit(param, slow.rate_rad_s) == pytest.approx(0.5)
    # one at the limit reads a little under it: the parameter stays
    able = YawIdentifier()
    _turn(able, t0=0.0, rate=0.9 * param, accel=4.0, angle=90 * DEG)
    assert effective_limit(param, able.rate_rad_s) == param
    assert effective_limit(None, 0.3) is None  # no autopilot limit: nothing identified


def test_turnsetup_keeps_the_estimate_current_and_says_each_change() -> None:
    setup = TurnSetup(FromAutopilot(), r_min_m=0.8)
    assert setup.on_param("ATC_RATE_Y_MAX", 40.0, frame_known=True) is None  # until set up
    line = setup.announce()
    assert line is not None and "yaw rate 40 deg/s" in line and "corner speed 0.279" in line
    assert setup.announce() is None  # said once
    assert setup.on_param("ATC_RATE_Y_MAX", 40.0, frame_known=True) is None  # no change
    # the vehicle turns at 0.5 rad/s: the keys follow it
    t, yaw = 0.0, 0.0
    lines = []
    while yaw < 90 * DEG:
        r = min(2.0 * t, 0.5)
        lines.append(setup.observe(t, yaw, r, 90 * DEG))
        yaw += r * 0.05
        t += 0.05
    lines.append(setup.observe(t, 90 * DEG, 0.0, 90 * DEG))
    said = [text for text in lines if text]
    assert len(said) == 1 and "vehicle's own turns (1) are slower" in said[0]
    steered = setup.apply(GuidanceParams())
    assert steered.yaw_rate_max_rad_s == pytest.approx(0.5)
    assert steered.corner_speed_m_s == pytest.approx(0.5 * 0.4)
    assert steered.sideslip_turn_rate_rad_s == pytest.approx(0.125)


def test_an_explicit_key_wins_and_what_follows_from_it_follows_it() -> None:
    config = config_from_data({"guidance": {"yaw_rate_max_rad_s": 0.5}}, source="c.yaml")
    assert config.from_autopilot.turning == (
        "yaw_accel_max_rad_s2",
        "corner_speed_m_s",
        "sideslip_turn_rate_rad_s",
    )
    setup = TurnSetup(config.from_autopilot, r_min_m=0.8)
    setup.on_param("ATC_RATE_Y_MAX", 40.0, frame_known=True)
    steered = setup.apply(config.guidance)
    assert steered.yaw_rate_max_rad_s == 0.5  # the file's
    assert steered.corner_speed_m_s == pytest.approx(0.2)  # from the file's rate
    # null is an explicit "none" too, and auto round-trips through the file's data
    off = config_from_data({"guidance": {"corner_speed_m_s": None}}, source="c.yaml")
    assert "corner_speed_m_s" not in off.from_autopilot.turning
    assert config_from_data(config_to_data(off), source="x") == off
    assert config_to_data(CompanionConfig())["guidance"]["yaw_rate_max_rad_s"] == "auto"


# --- the parameters -----------------------------------------------------------------------------


def _read(table: ParamTable, name: str) -> float:
    msg = mavlink.MAVLink_param_request_read_message(1, 191, name.encode(), -1)
    msg.pack(mavlink.MAVLink(None, srcSystem=255, srcComponent=190))
    reply = table.handle(msg, own_system=1)
    assert reply is not None and len(reply.messages) == 1
    return float(reply.messages[0].param_value)


def _set(table: ParamTable, name: str, value: float) -> Any:
    msg = mavlink.MAVLink_param_set_message(1, 191, name.encode(), value, 9)
    msg.pack(mavlink.MAVLink(None, srcSystem=255, srcComponent=190))
    return table.handle(msg, own_system=1)


def test_auto_is_minus_one_on_the_wire_and_the_values_in_use_are_read_only() -> None:
    table = ParamTable(CompanionConfig())
    assert len(NAMES) == 18
    assert _read(table, "SEL_YAW_RATE") == -1.0  # auto, the default
    reply = _set(table, "SEL_YAW_RATE", 0.5)
    assert reply.config.guidance.yaw_rate_max_rad_s == 0.5
    assert not reply.config.from_autopilot.yaw_rate_max_rad_s
    reply = _set(table, "SEL_YAW_RATE", -1.0)
    assert reply.config.from_autopilot.yaw_rate_max_rad_s  # auto again
    table.derived["yaw_rate_max_rad_s"] = 40 * DEG
    assert _read(table, "SEL_AU_YAWR") == pytest.approx(40 * DEG, rel=1e-6)
    assert _read(table, "SEL_AU_CRN") == 0.0  # none
    refused = _set(table, "SEL_AU_YAWR", 1.0)
    assert refused.changed is None and refused.config is None
    assert refused.said[0][1].startswith("SEL_AU_YAWR is read-only")
    assert "set SEL_YAW_RATE" in refused.said[0][1]
    assert _read(table, "SEL_AU_YAWR") == pytest.approx(40 * DEG, rel=1e-6)


# --- the run loop against the in-process vehicle, answering as ArduSub --------------------------


class GironaArduSub(DeafToSetup):
    """The bridge's vehicle behind what ArduSub answers for the Girona 500's parameter file
    (missions/ardusub/girona500.parm): the bridge itself has no ATC_* parameters."""

    dropped: ClassVar[tuple[str, ...]] = (
        FRAME_CONFIG,
        ARSPD_TYPE,
        "ATC_RATE_Y_MAX",
        "ATC_ACCEL_Y_MAX",
    )
    answers: ClassVar[dict[str, float] | None] = {
        FRAME_CONFIG: 4.0,
        ARSPD_TYPE: 0.0,
        "ATC_RATE_Y_MAX": 40.0,
        "ATC_ACCEL_Y_MAX": 20000.0,
    }


def test_the_companion_sizes_its_turns_from_ardusubs_parameters_with_no_config(
    paper_scenario: Any,  # noqa: F811
) -> None:
    runner, said, _link = _run(paper_scenario, GironaArduSub, 3.0)
    p = runner.follower.params
    assert p.yaw_rate_max_rad_s == pytest.approx(40 * DEG)
    assert p.yaw_accel_max_rad_s2 == pytest.approx(200 * DEG)
    assert p.corner_speed_m_s == pytest.approx(40 * DEG * 0.4)
    assert p.sideslip_turn_rate_rad_s == pytest.approx(10 * DEG)
    lines = [s for s in said if "yaw-sized keys:" in s]
    assert len(lines) == 1 and "ATC_RATE_Y_MAX 40 deg/s" in lines[0]
    assert "ATC_ACCEL_Y_MAX 20000" in lines[0]  # both answered by the time it is said
    assert runner.params.derived["corner_speed_m_s"] == pytest.approx(40 * DEG * 0.4)


# --- engagement in a current -------------------------------------------------------------------


def test_the_crab_starts_from_the_current_triangle_by_hand() -> None:
    # a leg north, 1 m/s across it eastwards: the water velocity is (1, -1), the crab 45 deg
    p = GuidanceParams(sideslip_turn_rate_rad_s=10 * DEG)
    path = Path(((0.0, 0.0), (40.0, 0.0)))
    sample = NavSample(5.0, 0.0, 0.0, 0.0, 0.0, 1.0)  # drifting east, bow north
    state = seed_crab(p, path, sample, (0.0, 1.0))
    assert state.beta_f_rad == pytest.approx(45 * DEG)
    assert state.sway_f_m_s == pytest.approx(math.sqrt(0.5))  # 1 m/s along, at 45 deg
    g = Guidance(p, path)
    g.state = state
    out = g.update(sample)
    assert out.heading_cmd_rad == pytest.approx(-45 * DEG)  # turned into the current
    assert out.surge_cmd_m_s == pytest.approx(math.sqrt(0.5))
    # the paper's start, from the drift itself: a 90 deg crab and only steerage speed
    cold = Guidance(p, path).update(sample)
    assert cold.heading_cmd_rad == pytest.approx(-90 * DEG)
    assert cold.surge_cmd_m_s == pytest.approx(0.2)


def test_a_vehicle_disarmed_for_a_while_drifts_with_the_water() -> None:
    nav = Navigation(LinkConfig(), say=lambda *a, **k: None)
    nav.airspeed_paired = False  # ARSPD_TYPE 0: no water speed of its own
    nav.on_attitude(Attitude(time_boot_ms=1000, yaw_rad=0.0, yaw_rate_rad_s=0.0))

    def sample_at(t_s: float) -> NavSample | None:
        ms = round(t_s * 1000)
        nav.on_attitude(Attitude(time_boot_ms=ms, yaw_rad=0.0, yaw_rate_rad_s=0.0))
        pos = LocalPosition(ms, 0.0, t_s, 0.0, 0.0, 1.0, 0.0)
        return nav.sample(pos, t_s, t_s, clock_t_s=t_s)

    assert nav.drift_known(0.5)  # no heartbeat yet: nothing to wait for
    nav.on_armed(False)  # a HEARTBEAT has no time: the span starts at the next sample
    assert not nav.drift_known(0.5)
    assert sample_at(1.0) is not None
    first = sample_at(1.0 + DRIFT_SETTLE_S - 0.1)
    assert first is not None and first.water_speed_m_s is None  # it may still have way on
    later = sample_at(1.0 + DRIFT_SETTLE_S)
    assert later is not None and later.water_speed_m_s == 0.0
    assert not nav.drift_known(1.0 + DRIFT_SETTLE_S + DRIFT_OBSERVE_S - 0.1)
    assert nav.drift_known(1.0 + DRIFT_SETTLE_S + DRIFT_OBSERVE_S)  # `--engage` may arm
    nav.on_armed(True)
    armed = sample_at(9.0)
    assert armed is not None and armed.water_speed_m_s is None


# --- corners in a current ------------------------------------------------------------------------


def test_a_corner_downstream_ends_its_leg_early_by_the_turns_drift_by_hand() -> None:
    from companion.core.geometry import Leg
    from companion.core.turning import corner_lead_m

    p = GuidanceParams(yaw_rate_max_rad_s=40 * DEG, yaw_accel_max_rad_s2=200 * DEG)
    east = Leg.between((40.0, 0.0), (40.0, 10.0))  # a connector, downstream in 1 m/s east
    south = Leg.between((40.0, 10.0), (0.0, 10.0))
    north = Leg.between((0.0, 0.0), (40.0, 0.0))
    west = Leg.between((40.0, 10.0), (40.0, 0.0))
    current = (0.0, 1.0)
    # east: c_par 1 leaves the steerage 0.2 through the water, no crab (heading 90 deg);
    # south: c_perp -1, along 1, crab -45 deg (heading 225 deg): a 135 deg turn, at 40 deg/s
    # after 0.2 s of ramp, 3.375 + 0.2 s, carried 3.575 m east, past the south lane
    assert corner_lead_m(p, east, south, 1.0, 1.0, current) == pytest.approx(3.575, abs=1e-3)
    # a corner whose drift is along the next leg, or away from it, needs no lead
    assert corner_lead_m(p, north, east, 1.0, 1.0, current) == 0.0
    onward = Leg.between((40.0, 0.0), (80.0, 0.0))
    assert corner_lead_m(p, west, onward, 1.0, 1.0, current) == 0.0  # drift away from it
    # capped at half the leg; nothing without a yaw rate limit
    assert corner_lead_m(p, east, south, 1.0, 1.0, (0.0, 3.0)) == 5.0
    assert corner_lead_m(GuidanceParams(), east, south, 1.0, 1.0, current) == 0.0


def test_the_waypoint_manager_takes_the_lead_only_with_a_current_and_a_yaw_limit() -> None:
    p = GuidanceParams(yaw_rate_max_rad_s=40 * DEG, yaw_accel_max_rad_s2=200 * DEG)
    path = Path(((40.0, 0.0), (40.0, 10.0), (0.0, 10.0)))
    g = Guidance(p, path)
    # 6.0 m along the connector: 4 m before its end, outside the 1.53 m circle, inside the
    # 3.575 m lead: the south leg is already the one steered
    sample = NavSample(1.0, 40.0, 6.0, math.pi / 2, 0.0, 1.2)
    assert g.update(sample, (0.0, 1.0)).leg == 0  # 4.0 > 3.575: still the connector
    g = Guidance(p, path)
    sample = NavSample(1.0, 40.0, 6.6, math.pi / 2, 0.0, 1.2)
    assert g.update(sample, (0.0, 1.0)).leg == 1  # 3.4 m before the end: turned
    assert Guidance(p, path).update(sample, None).leg == 0  # no current estimate: no lead


def test_what_the_drift_showed_stays_known_on_a_straight_leg_after_it() -> None:
    from companion.core.current_estimate import CurrentEstimator, EstimateSource

    est = CurrentEstimator()
    t = 0.0
    # 20 s drifting disarmed with the bow where it will be on the leg (45 deg left of
    # north): water speed 0 (navigation), the ground velocity the current
    for _ in range(400):
        est.update(t, -math.pi / 4, 0.0, 1.0, 0.0)
        t += 0.05
    # then 30 s making good 1 m/s north with no water speed, crabbed 45 deg into it: 1.414
    # m/s through the water along the bow, ground velocity (1, 0); on one heading the sway
    # alone tells only the current's component across the bow
    for _ in range(600):
        out = est.update(t, -math.pi / 4, 1.0, 0.0, None)
        t += 0.05
    assert out.source is EstimateSource.SWAY_RLS and out.valid
    assert (out.north_m_s, out.east_m_s) == (
        pytest.approx(0.0, abs=0.05),
        pytest.approx(1.0, abs=0.05),
    )


def test_a_long_straight_leg_does_not_forget_the_current_it_cannot_see() -> None:
    from companion.core.current_estimate import HELD_S, CurrentEstimator, EstimateSource

    est = CurrentEstimator()
    t = 0.0
    for yaw in (0.0, math.pi / 2):  # two headings through the water: both components seen
        for _ in range(400):
            est.update(t, yaw, 0.0, 1.0, 0.0)
            t += 0.05
    assert est.estimate.valid
    # 4 minutes on one heading, no water speed: the forgetting (60 s) erodes the other
    # direction; the held component keeps the estimate (the observed one is the fit's)
    for _ in range(4800):
        out = est.update(t, -math.pi / 4, 1.0, 0.0, None)
        t += 0.05
    assert out.valid and out.source is EstimateSource.SWAY_RLS
    assert (out.north_m_s, out.east_m_s) == (
        pytest.approx(0.0, abs=0.02),
        pytest.approx(1.0, abs=0.02),
    )
    # held no longer than HELD_S
    for _ in range(round(HELD_S / 0.05)):
        out = est.update(t, -math.pi / 4, 1.0, 0.0, None)
        t += 0.05
    assert not out.valid


def test_what_the_current_takes_away_while_turning_is_not_steered_for_by_hand() -> None:
    from companion.core.turning import drift_allowance_m

    p = GuidanceParams(yaw_rate_max_rad_s=40 * DEG)
    current = (0.0, 1.0)  # east, 1 m/s
    # a south leg, the vehicle 2.93 m west of it (its right), still heading 107 deg: the leg's
    # crab heading is 225 deg, 118 deg to turn at 40 deg/s, 2.95 s at 1 m/s towards the leg
    allowance = drift_allowance_m(p, math.pi, 1.0, 2.93, 107 * DEG, current)
    assert allowance == pytest.approx(2.93)  # all of it: no crossing over first
    assert drift_allowance_m(p, math.pi, 1.0, 5.0, 107 * DEG, current) == pytest.approx(2.95)
    # on the crab heading nothing is left to turn; carried away from the leg, nothing allowed
    assert drift_allowance_m(p, math.pi, 1.0, 2.0, -135 * DEG, current) == pytest.approx(
        0.0, abs=1e-9
    )
    assert drift_allowance_m(p, math.pi, 1.0, -2.0, 107 * DEG, current) == 0.0
    assert drift_allowance_m(GuidanceParams(), math.pi, 1.0, 2.0, 107 * DEG, current) == 0.0
    # in the guidance: the course is the leg's (south) instead of towards the leg (east)
    path = Path(((40.0, 10.0), (0.0, 10.0)))
    sample = NavSample(1.0, 38.0, 7.07, 107 * DEG, 0.0, 1.2)
    steered = Guidance(p, path).update(sample, current)
    assert steered.cross_track_m == pytest.approx(2.93)  # reported as it is
    assert steered.course_cmd_rad == pytest.approx(math.pi)
    assert Guidance(p, path).update(sample, None).course_cmd_rad < 0.9 * math.pi  # towards it


# --- a mission uploaded after the companion started, on an ArduPilot without mission_id ---------


class NoMissionId(DeafToSetup):
    """The bridge's vehicle behind MISSION_CURRENT as ArduPilot up to 2598e9d4 sends it: no
    mission_id (GCS_MAVLINK::send_mission_current), which pymavlink then reads as 0."""

    dropped: ClassVar[tuple[str, ...]] = ()
    answers: ClassVar[dict[str, float] | None] = None

    def send(self, msg: Any) -> None:
        LoopbackLinkBase.send(self, msg)

    def poll(self, timeout_s: float) -> Any:
        for msg, t in super().poll(timeout_s):
            if msg.get_type() == "MISSION_CURRENT":  # the same, without the extensions
                plain = mavlink.MAVLink_mission_current_message(
                    msg.seq, msg.total, msg.mission_state, msg.mission_mode
                )
                frame = plain.pack(mavlink.MAVLink(None, srcSystem=1, srcComponent=1))
                (msg,) = mavlink.MAVLink(None).parse_buffer(bytearray(frame))
            yield msg, t


def test_a_mission_uploaded_later_is_downloaded_without_a_mission_id(
    paper_scenario: Any,  # noqa: F811
) -> None:
    from companion.missions.geodesy import geodetic_from_ned
    from companion.missions.model import Mission, MissionItem
    from companion.run.engage import Phase
    from companion.run.runner import Runner
    from sim_bridge.mavlink.ardusub import VehicleCore
    from tests.test_autosetup import LAT0, LON0, STEP_S

    wall = [100.0]
    link = NoMissionId(VehicleCore(paper_scenario), wall=lambda: wall[0])
    link.gcs_clear()  # the vehicle boots with no mission
    said: list[str] = []
    runner = Runner(
        CompanionConfig(), link, auto_engage=True, report=said.append, clock=lambda: wall[0]
    )

    def run(seconds: float) -> None:
        for _ in range(round(seconds / STEP_S)):
            link.advance(STEP_S)
            wall[0] += STEP_S
            runner.step(0.0)

    run(6.0)
    assert runner.follower.phase is Phase.NO_MISSION
    home = MissionItem.global_position(seq=0, lat_deg=LAT0, lon_deg=LON0, alt_m=0.0, frame=0)
    lat, lon = geodetic_from_ned(10.0, 5.0, LAT0, LON0)
    item = MissionItem.global_position(seq=1, lat_deg=lat, lon_deg=lon, alt_m=0.0)
    link.gcs_upload(Mission(home=home, items=(item,)))
    run(6.0)
    assert any("mission changed on the autopilot (1 items): downloading" in s for s in said)
    assert runner.follower.phase is Phase.ENGAGED


def test_the_seed_takes_the_speed_of_the_leg_it_seeds_for() -> None:
    # a zero-length first leg is skipped: the seed is the second leg's, at its own 0.5 m/s
    # (a DO_CHANGE_SPEED): c_perp 1, along 0.5 -> crab atan2(1, 0.5) = 63.4 deg
    p = GuidanceParams()
    path = Path(((0.0, 0.0), (0.0, 0.0), (40.0, 0.0)), speeds_m_s=(None, None, 0.5))
    state = seed_crab(p, path, NavSample(5.0, 0.0, 0.0, 0.0, 0.0, 1.0), (0.0, 1.0))
    assert state.beta_f_rad == pytest.approx(math.atan2(1.0, 0.5))


@pytest.mark.parametrize(
    ("value", "message"),
    [
        (
            '"fast"',
            r"c\.yaml: guidance\.corner_speed_m_s: expected a number, null or auto, got 'fast'",
        ),
        (
            "-0.3",
            r"c\.yaml: guidance: corner_speed_m_s must be a finite number > 0 or null, got -0\.3",
        ),
        ("true", r"c\.yaml: guidance\.corner_speed_m_s: expected a number, got True"),
    ],
)
def test_a_bad_yaw_sized_key_is_one_line_naming_it(tmp_path: Any, value: str, message: str) -> None:
    from companion.errors import ConfigError
    from companion.settings import load_companion_config

    path = tmp_path / "c.yaml"
    path.write_text(f"guidance:\n  corner_speed_m_s: {value}\n")
    with pytest.raises(ConfigError, match=message) as caught:
        load_companion_config(path)
    assert "\n" not in str(caught.value)

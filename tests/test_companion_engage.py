"""companion.run.engage: mission -> plan, and the engagement state machine (pure)."""

from __future__ import annotations

import math

import pytest

from companion.core.geometry import Leg
from companion.core.guidance import NavSample
from companion.core.guidance_params import FirstLeg, GuidanceParams, VelocitySetpoint
from companion.errors import MissionError
from companion.missions.geodesy import geodetic_from_ned
from companion.missions.model import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_DO_SET_SERVO,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_FRAME_MISSION,
    Mission,
    MissionItem,
)
from companion.run.engage import (
    REST_SPEED_M_S,
    REST_WAIT_S,
    TURN_ON_LINE_DONE_RAD,
    Follower,
    MissionPlan,
    Phase,
    on_line_setpoint,
    plan_route,
)
from companion.settings import EndAction

LAT0, LON0 = 41.9794, 2.8214
PAPER_NE = [(10.0, 5.0), (14.0, 22.0), (21.0, 22.0), (26.0, 8.0), (32.0, 17.5)]


def waypoint(seq: int, north: float, east: float, radius: float = 0.0) -> MissionItem:
    lat, lon = geodetic_from_ned(north, east, LAT0, LON0)
    return MissionItem.global_position(seq=seq, lat_deg=lat, lon_deg=lon, alt_m=0.0, param2=radius)


def do_item(seq: int, command: int, p1: float = 0.0, p2: float = 0.0) -> MissionItem:
    return MissionItem(seq=seq, frame=MAV_FRAME_MISSION, command=command, current=0,
                       autocontinue=1, param1=p1, param2=p2, param3=0.0, param4=0.0, x=0, y=0,
                       z=0.0)  # fmt: skip


def mission(items: list[MissionItem]) -> Mission:
    home = MissionItem.global_position(seq=0, lat_deg=LAT0, lon_deg=LON0, alt_m=0.0, frame=0)
    return Mission(home=home, items=tuple(items))


def paper_plan(points=PAPER_NE) -> MissionPlan:
    return MissionPlan.from_mission(
        mission([waypoint(i + 1, n, e) for i, (n, e) in enumerate(points)]), LAT0, LON0
    )


def sample(t: float, n: float, e: float, yaw: float = 0.0) -> NavSample:
    return NavSample(t, n, e, yaw, 0.0, 0.0)


# --- MissionPlan -------------------------------------------------------------------------------


def test_plan_honours_acceptance_radius_and_change_speed_and_skips_do_items() -> None:
    plan = MissionPlan.from_mission(
        mission([
            waypoint(1, 10.0, 5.0, radius=1.5),
            do_item(2, MAV_CMD_DO_CHANGE_SPEED, 1.0, 0.6),
            do_item(3, MAV_CMD_DO_SET_SERVO, 9.0, 1500.0),
            waypoint(4, 14.0, 22.0),
        ]),
        LAT0,
        LON0,
    )  # fmt: skip
    assert plan.seqs == (1, 4)
    (w1, w2) = plan.waypoints
    assert (w1.north_m, w1.east_m) == (pytest.approx(10.0, abs=0.01), pytest.approx(5.0, abs=0.01))
    assert w1.acceptance_radius_m == pytest.approx(1.5) and w1.speed_m_s is None
    assert w2.acceptance_radius_m is None and w2.speed_m_s == pytest.approx(0.6)
    assert len(plan.warnings) == 1 and "item 3" in plan.warnings[0] and "183" in plan.warnings[0]
    route = plan_route(plan, GuidanceParams(), from_wp=0, vehicle_ne_m=(4.0, 5.0),
                       first_engagement=True)  # fmt: skip
    assert route.path.acceptance_radii_m == (None, pytest.approx(1.5), None)
    assert route.path.speeds_m_s == (None, None, pytest.approx(0.6))


def test_a_navigation_command_it_cannot_follow_is_refused_naming_the_item() -> None:
    loiter = waypoint(2, 14.0, 22.0)
    loiter = MissionItem(**{**{f: getattr(loiter, f) for f in loiter.__slots__},
                            "command": MAV_CMD_NAV_LOITER_UNLIM})  # fmt: skip
    with pytest.raises(
        MissionError,
        match=r"mission: item 2: navigation command 17 \(NAV_LOITER_UNLIM\) is not supported",
    ):
        MissionPlan.from_mission(mission([waypoint(1, 10.0, 5.0), loiter]), LAT0, LON0)


def test_a_mission_without_waypoints_is_refused() -> None:
    with pytest.raises(MissionError, match="no NAV_WAYPOINT items"):
        MissionPlan.from_mission(mission([]), LAT0, LON0)


# --- routes ------------------------------------------------------------------------------------


def test_first_route_starts_at_the_vehicle_the_paper_convention() -> None:
    route = plan_route(paper_plan(), GuidanceParams(), from_wp=0, vehicle_ne_m=(4.0, 5.0),
                       first_engagement=True)  # fmt: skip
    assert route.path.waypoints_ne_m[0] == (4.0, 5.0)
    assert len(route.path.legs) == 5
    assert [route.target_wp(k) for k in range(6)] == [0, 1, 2, 3, 4, None]


def test_first_waypoint_start_and_resume_from_the_vehicle() -> None:
    params = GuidanceParams(first_leg_from=FirstLeg.FIRST_WAYPOINT)
    first = plan_route(paper_plan(), params, from_wp=0, vehicle_ne_m=(0.0, 0.0),
                       first_engagement=True)  # fmt: skip
    assert len(first.path.legs) == 4 and first.target_wp(0) == 1
    resumed = plan_route(paper_plan(), params, from_wp=2, vehicle_ne_m=(30.0, 0.0),
                         first_engagement=False)  # fmt: skip
    assert resumed.path.waypoints_ne_m[0] == (30.0, 0.0)
    assert resumed.path.waypoints_ne_m[1] == pytest.approx((21.0, 22.0), abs=0.01)
    assert [resumed.target_wp(k) for k in range(4)] == [2, 3, 4, None]


# --- the follower ------------------------------------------------------------------------------


def engaged_follower(**kwargs) -> Follower:
    f = Follower(GuidanceParams(), **kwargs)
    f.set_plan(paper_plan())
    step = f.on_sample(sample(0.0, 4.0, 5.0), guided_and_armed=True)
    assert f.phase is Phase.ENGAGED and step.setpoint is not None
    return f


def test_nothing_is_sent_until_guided_and_armed() -> None:
    f = Follower(GuidanceParams())
    assert f.on_sample(sample(0.0, 4.0, 5.0), guided_and_armed=True).setpoint is None  # no plan
    events = f.set_plan(paper_plan())
    assert f.phase is Phase.READY and "ready" in events[0].text and f.wants_engage()
    assert f.on_sample(sample(0.0, 4.0, 5.0), guided_and_armed=False).setpoint is None
    step = f.on_sample(sample(0.05, 4.0, 5.0), guided_and_armed=True)
    assert step.setpoint is not None and step.route is not None and step.target_seq == 1
    assert step.route.path.waypoints_ne_m[0] == (4.0, 5.0)
    assert [e.text for e in step.events] == ["engaged: 5 waypoints", "waypoint 1/5 (item 1)"]
    assert not f.wants_engage()


def test_the_setpoint_is_the_guidance_velocity_and_heading() -> None:
    f = Follower(GuidanceParams())
    f.set_plan(paper_plan())
    step = f.on_sample(sample(0.0, 4.0, 5.0), guided_and_armed=True)
    out, sp = step.output, step.setpoint
    assert out is not None and sp is not None
    # first leg (4, 5) -> (10, 5) points north (to the 1e-7 degree rounding of the mission:
    # < 1 mrad); at rest there is no crab, so heading = course, and u_d = U_d = 1 m/s
    assert sp.yaw_rad == out.heading_cmd_rad == out.course_cmd_rad
    assert sp.yaw_rad == pytest.approx(0.0, abs=1e-3)
    assert (sp.vel_north_m_s, sp.vel_east_m_s) == (
        pytest.approx(math.cos(sp.yaw_rad)),
        pytest.approx(math.sin(sp.yaw_rad)),
    )


def test_pilot_takeover_stops_setpoints_and_return_resumes_from_the_vehicle() -> None:
    f = engaged_follower()
    f.on_sample(sample(1.0, 6.0, 5.0), guided_and_armed=True)
    # GIVEN the pilot switches to MANUAL
    events = f.on_vehicle(guided_and_armed=False, mode="MANUAL", armed=True)
    assert f.phase is Phase.SUSPENDED and "pilot has control (mode MANUAL)" in events[0].text
    # THEN no setpoint, even if a sample arrives before the next heartbeat says GUIDED
    assert f.on_sample(sample(2.0, 7.0, 9.0), guided_and_armed=False).setpoint is None
    # and --engage would not fight the pilot
    assert not f.wants_engage()
    # WHEN back in GUIDED, far off the leg
    step = f.on_sample(sample(5.0, 8.0, 12.0), guided_and_armed=True)
    # THEN the leg towards waypoint 1 is re-planned from where the vehicle is
    assert step.route is not None and step.setpoint is not None
    assert step.route.path.waypoints_ne_m[0] == (8.0, 12.0)
    assert step.route.path.waypoints_ne_m[1] == pytest.approx((10.0, 5.0), abs=0.01)
    assert len(step.route.path.legs) == 5
    assert "resumed towards waypoint 1/5" in step.events[0].text


def test_autopilot_restart_keeps_progress_and_allows_engaging_again() -> None:
    f = engaged_follower()
    # run into waypoint 1's circle: the follower heads for waypoint 2
    step = f.on_sample(sample(6.0, 9.8, 5.0), guided_and_armed=True)
    assert f.progress == 1 and step.target_seq == 2
    f.on_restart()
    assert f.phase is Phase.SUSPENDED and f.wants_engage()
    step = f.on_sample(sample(7.0, 4.0, 5.0), guided_and_armed=True)
    assert step.route is not None
    assert step.route.path.waypoints_ne_m[1] == pytest.approx((14.0, 22.0), abs=0.01)
    assert step.target_seq == 2


def test_a_mission_that_goes_away_and_comes_back_keeps_its_progress() -> None:
    f = engaged_follower()
    f.on_sample(sample(6.0, 9.8, 5.0), guided_and_armed=True)
    f.on_restart()
    events = f.set_plan(None, why="the autopilot has no mission")
    assert f.phase is Phase.NO_MISSION and events[0].level.name == "ERROR"
    assert f.on_sample(sample(7.0, 9.8, 5.0), guided_and_armed=True).setpoint is None
    f.set_plan(paper_plan())
    assert f.phase is Phase.SUSPENDED and f.progress == 1


def test_the_same_mission_again_keeps_progress_a_new_one_restarts_it() -> None:
    f = engaged_follower()
    f.on_sample(sample(6.0, 9.8, 5.0), guided_and_armed=True)
    assert f.set_plan(paper_plan()) == [] and f.progress == 1
    shifted = paper_plan([(n + 50.0, e) for n, e in PAPER_NE])
    events = f.set_plan(shifted)
    assert "new mission of 5 waypoints" in events[0].text
    step = f.on_sample(sample(6.05, 9.8, 5.0), guided_and_armed=True)
    assert step.route is not None and step.route.path.waypoints_ne_m[0] == (9.8, 5.0)
    assert step.route.path.waypoints_ne_m[1] == pytest.approx((60.0, 5.0), abs=0.01)
    assert step.target_seq == 1 and f.progress == 0


def test_a_refused_mission_while_engaged_stops_the_setpoints() -> None:
    f = engaged_follower()
    events = f.set_plan(None, why="refused: item 2: ...")
    assert "no mission to follow: setpoints stopped: refused: item 2" in events[0].text
    assert f.on_sample(sample(1.0, 5.0, 5.0), guided_and_armed=True).setpoint is None


def run_to_the_end(f: Follower) -> list:
    steps = []
    for k, (n, e) in enumerate(PAPER_NE):
        steps.append(f.on_sample(sample(10.0 * (k + 1), n, e), guided_and_armed=True))
    return steps


@pytest.mark.parametrize("action", [EndAction.HOLD, EndAction.RELEASE])
def test_completion_then_hold_or_release(action: EndAction) -> None:
    f = engaged_follower(end_action=action)
    steps = run_to_the_end(f)
    assert f.phase is Phase.COMPLETE
    assert "mission complete in 50.0 s" in [e.text for s in steps for e in s.events]
    later = f.on_sample(sample(60.0, 32.0, 17.5, yaw=0.3), guided_and_armed=True)
    if action is EndAction.HOLD:
        sp = later.setpoint
        assert sp is not None and (sp.vel_north_m_s, sp.vel_east_m_s) == (0.0, 0.0)
        assert math.isfinite(sp.yaw_rad)
    else:
        assert later.setpoint is None
    assert not f.wants_engage()


# --- engaging from rest (`path`) ----------------------------------------------------------------


def moving(t: float, n: float, e: float, vel_east: float) -> NavSample:
    return NavSample(t, n, e, 0.0, 0.0, vel_east)


def test_path_mode_waits_for_the_autopilot_to_stop_a_carried_vehicle_and_plans_from_there() -> None:
    # GIVEN `path` and a vehicle just armed while the current carries it east at 1 m/s
    f = Follower(GuidanceParams(velocity_setpoint=VelocitySetpoint.PATH))
    f.set_plan(paper_plan())
    step = f.on_sample(moving(0.0, 4.0, 5.0, 1.0), guided_and_armed=True)
    # THEN nothing is sent (the autopilot's own hold brakes it) and that is said once
    assert step.setpoint is None and f.phase is Phase.READY
    assert [e.text for e in step.events] == [
        f"moving at 1.00 m/s over ground: engaging once the autopilot has stopped it "
        f"(at most {REST_WAIT_S:g} s)"
    ]
    step = f.on_sample(moving(0.5, 4.0, 5.4, REST_SPEED_M_S + 0.01), guided_and_armed=True)
    assert step.setpoint is None and not step.events
    # AND at rest it engages, the route starting where it stopped (paper §6's waypoint 0)
    step = f.on_sample(moving(1.0, 4.0, 5.6, REST_SPEED_M_S), guided_and_armed=True)
    assert f.phase is Phase.ENGAGED and step.setpoint is not None and step.route is not None
    assert step.route.path.waypoints_ne_m[0] == (4.0, 5.6)
    assert (step.setpoint.north_m, step.setpoint.east_m) == pytest.approx((4.0, 5.6))


def test_the_wait_for_rest_is_bounded_and_starts_again_after_a_takeover() -> None:
    f = Follower(GuidanceParams(velocity_setpoint=VelocitySetpoint.PATH))
    f.set_plan(paper_plan())
    assert f.on_sample(moving(10.0, 4.0, 5.0, 0.9), guided_and_armed=True).setpoint is None
    assert f.on_sample(moving(14.9, 4.0, 9.0, 0.9), guided_and_armed=True).setpoint is None
    # the pilot takes over and gives it back: the wait starts again from there
    assert f.on_sample(moving(15.0, 4.0, 9.1, 0.9), guided_and_armed=False).setpoint is None
    step = f.on_sample(moving(15.1, 4.0, 9.2, 0.9), guided_and_armed=True)
    assert step.setpoint is None and len(step.events) == 1
    # never carried along for longer than REST_WAIT_S: then it engages where it is
    step = f.on_sample(moving(15.1 + REST_WAIT_S, 4.0, 13.0, 0.9), guided_and_armed=True)
    assert f.phase is Phase.ENGAGED and step.setpoint is not None


@pytest.mark.parametrize("mode", [VelocitySetpoint.SURGE, VelocitySetpoint.COURSE])
def test_an_underactuated_setpoint_engages_at_once_even_when_carried(mode) -> None:
    # an underactuated vehicle cannot be held still across a current: no wait
    f = Follower(GuidanceParams(velocity_setpoint=mode))
    f.set_plan(paper_plan())
    step = f.on_sample(moving(0.0, 4.0, 5.0, 1.0), guided_and_armed=True)
    assert f.phase is Phase.ENGAGED and step.setpoint is not None


# --- turning on the line (docs/MODEL.md §13.8) ---------------------------------------------------


def test_the_turn_on_the_line_targets_the_foot_and_the_velocity_along_the_leg_by_hand() -> None:
    leg = Leg.between((0.0, 0.0), (10.0, 10.0))  # north-east, 45 deg
    s = NavSample(0.0, 3.0, 5.0, 2.0, 0.2, 0.6)
    sp = on_line_setpoint(leg, s, yaw_rad=0.7, vel_down_m_s=0.1)
    # foot: along = (3 + 5) / sqrt 2, i.e. (4, 4); along speed (0.2 + 0.6) / sqrt 2 on the leg
    assert (sp.north_m, sp.east_m) == (pytest.approx(4.0), pytest.approx(4.0))
    assert (sp.vel_north_m_s, sp.vel_east_m_s) == (pytest.approx(0.4), pytest.approx(0.4))
    assert (sp.yaw_rad, sp.vel_down_m_s) == (0.7, 0.1)


def facing_south(t: float, yaw: float = math.pi) -> NavSample:
    # held still facing upstream, the water about to carry it north, along the first leg
    return NavSample(t, 0.0, 0.0, yaw, 0.1, 0.05)


def test_engaged_facing_away_from_the_leg_the_vehicle_turns_on_the_line_first() -> None:
    f = Follower(GuidanceParams(velocity_setpoint=VelocitySetpoint.SURGE))
    f.set_plan(paper_plan([(20.0, 0.0), (40.0, 0.0)]))  # north from where it is
    step = f.on_sample(facing_south(0.0), guided_and_armed=True)
    sp, out = step.setpoint, step.output
    assert sp is not None and out is not None and f.phase is Phase.ENGAGED
    # the foot on the line, the ground velocity along the leg, the guidance's heading
    assert (sp.north_m, sp.east_m) == (pytest.approx(0.0), pytest.approx(0.0))
    assert (sp.vel_north_m_s, sp.vel_east_m_s) == (pytest.approx(0.1), pytest.approx(0.0))
    assert sp.yaw_rad == out.heading_cmd_rad and abs(out.heading_cmd_rad) < math.radians(30.0)
    # still more than TURN_ON_LINE_DONE_RAD off: on the line
    mid = f.on_sample(facing_south(0.05, math.radians(100.0)), guided_and_armed=True).setpoint
    assert mid is not None and mid.north_m is not None
    # round: the guidance's velocity setpoint, no position, and not again in this engagement
    done = TURN_ON_LINE_DONE_RAD - math.radians(5.0)
    for k, yaw in enumerate((done, math.pi)):
        after = f.on_sample(facing_south(0.1 + 0.05 * k, yaw), guided_and_armed=True).setpoint
        assert after is not None and after.north_m is None and after.east_m is None


@pytest.mark.parametrize(
    ("mode", "yaw"),
    [(VelocitySetpoint.SURGE, math.radians(80.0)), (VelocitySetpoint.COURSE, math.pi)],
)
def test_no_turn_on_the_line_within_90_deg_of_the_command_or_without_surge(mode, yaw) -> None:
    f = Follower(GuidanceParams(velocity_setpoint=mode))
    f.set_plan(paper_plan([(20.0, 0.0), (40.0, 0.0)]))
    sp = f.on_sample(facing_south(0.0, yaw), guided_and_armed=True).setpoint
    assert sp is not None and sp.north_m is None

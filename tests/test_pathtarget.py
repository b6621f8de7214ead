"""`velocity_setpoint: path`: position + velocity targets on the path (core.pathtarget)."""

from __future__ import annotations

import math

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from companion.core.geometry import Leg
from companion.core.guidance import GuidanceState, NavSample, Path, guidance_step
from companion.core.guidance_params import GuidanceParams, VelocitySetpoint
from companion.core.pathtarget import corner_speed, path_target
from companion.missions.geodesy import geodetic_from_ned
from companion.missions.model import Mission, MissionItem
from companion.run.engage import Follower, MissionPlan

PATH = GuidanceParams(
    velocity_setpoint=VelocitySetpoint.PATH,
    speed_m_s=1.0,
    path_accel_m_s2=0.5,
    path_corner_speed_m_s=0.2,
    path_corner_lead_m=0.0,
    path_cross_gain_1_s=0.0,
)
#: 40 m north, 10 m east, 40 m south: two right-angle corners.
LANES = Path(((0.0, 0.0), (40.0, 0.0), (40.0, 10.0), (0.0, 10.0)))


def nav(t: float, n: float, e: float, yaw: float = 0.0) -> NavSample:
    return NavSample(t, n, e, yaw, 0.0, 0.0)


def test_corner_speed_by_turn_angle() -> None:
    north = Leg.between((0.0, 0.0), (10.0, 0.0))
    east = Leg.between((10.0, 0.0), (10.0, 10.0))
    north_again = Leg.between((10.0, 0.0), (20.0, 0.0))
    half_right = Leg.between((10.0, 0.0), (20.0, 10.0))
    south = Leg.between((10.0, 0.0), (0.0, 0.0))
    kw = {"speed_m_s": 1.0, "corner_speed_m_s": 0.2}
    assert corner_speed(north, north_again, **kw) == pytest.approx(1.0)  # straight on
    assert corner_speed(north, east, **kw) == pytest.approx(0.2)  # right angle
    assert corner_speed(north, south, **kw) == pytest.approx(0.2)  # turning back
    # 45 degrees: 0.2 + 0.8 cos 45
    assert corner_speed(north, half_right, **kw) == pytest.approx(0.2 + 0.8 / math.sqrt(2.0))
    assert corner_speed(None, north, **kw) == corner_speed(north, None, **kw) == 0.2
    # never above the leg's speed
    assert corner_speed(None, north, speed_m_s=0.1, corner_speed_m_s=0.2) == 0.1


def test_the_target_is_the_foot_point_moving_along_the_leg_at_the_profile_speed() -> None:
    legs = LANES.legs
    kw = {"speed_m_s": 1.0, "accel_m_s2": 0.5, "corner_speed_m_s": 0.2}
    mid = path_target(legs, 0, 20.0, **kw)
    assert (mid.north_m, mid.east_m, mid.yaw_rad) == pytest.approx((20.0, 0.0, 0.0))
    assert (mid.vel_north_m_s, mid.vel_east_m_s) == pytest.approx((1.0, 0.0))
    # 0.5 m after the start (v_in = 0.2): sqrt(0.04 + 2 * 0.5 * 0.5) = 0.7348 m/s
    start = path_target(legs, 0, 0.5, **kw)
    assert start.speed_m_s == pytest.approx(math.sqrt(0.54))
    # 1 m before the right-angle corner: sqrt(0.04 + 2 * 0.5 * 1) = 1.0198 -> capped at 1
    assert path_target(legs, 0, 39.0, **kw).speed_m_s == pytest.approx(1.0)
    # 0.3 m before it: sqrt(0.04 + 0.3) = 0.5831 m/s
    assert path_target(legs, 0, 39.7, **kw).speed_m_s == pytest.approx(math.sqrt(0.34))
    # on the 10 m connector heading east, 2 m in: the profile's climb out of the corner
    conn = path_target(legs, 1, 2.0, **kw)
    assert (conn.north_m, conn.east_m) == pytest.approx((40.0, 2.0))
    assert conn.yaw_rad == pytest.approx(math.pi / 2)
    assert (conn.vel_north_m_s, conn.vel_east_m_s) == pytest.approx((0.0, 1.0))
    # off the ends, the target is clamped to the leg and moves at the corner speed
    before = path_target(legs, 0, -3.0, **kw)
    assert (before.north_m, before.east_m, before.speed_m_s) == pytest.approx((0.0, 0.0, 0.2))
    past = path_target(legs, 2, 45.0, **kw)
    assert (past.north_m, past.east_m, past.speed_m_s) == pytest.approx((0.0, 10.0, 0.2))


def test_the_cross_gain_adds_a_velocity_towards_the_track() -> None:
    # 0.5 m to starboard (east) of the northward lane, gain 0.4 1/s: 0.2 m/s westwards
    legs = LANES.legs
    kw = {"speed_m_s": 1.0, "accel_m_s2": 0.5, "corner_speed_m_s": 0.2}
    t = path_target(legs, 0, 20.0, cross_m=0.5, cross_gain_1_s=0.4, **kw)
    assert (t.vel_north_m_s, t.vel_east_m_s) == pytest.approx((1.0, -0.2))
    assert (t.north_m, t.east_m) == pytest.approx((20.0, 0.0))  # the position is unchanged
    # on the lane back (southwards) starboard is west: 0.5 m west -> 0.2 m/s eastwards
    back = path_target(legs, 2, 20.0, cross_m=0.5, cross_gain_1_s=0.4, **kw)
    assert (back.vel_north_m_s, back.vel_east_m_s) == pytest.approx((-1.0, 0.2))


def test_the_corner_lead_ends_the_braking_before_the_corner() -> None:
    legs = LANES.legs
    kw = {"speed_m_s": 1.0, "accel_m_s2": 0.5, "corner_speed_m_s": 0.2, "corner_lead_m": 0.6}
    # 1 m before the corner: as if 0.4 m before it, sqrt(0.04 + 2 * 0.5 * 0.4) = 0.6633
    assert path_target(legs, 0, 39.0, **kw).speed_m_s == pytest.approx(math.sqrt(0.44))
    # inside the lead: the corner speed already
    assert path_target(legs, 0, 39.5, **kw).speed_m_s == pytest.approx(0.2)
    # the climb out of a corner is not shifted
    assert path_target(legs, 1, 0.5, **kw).speed_m_s == pytest.approx(math.sqrt(0.54))


def test_zero_length_legs_are_not_corners() -> None:
    # a repeated waypoint between two collinear legs: the corner is straight on
    legs = Path(((0.0, 0.0), (10.0, 0.0), (10.0, 0.0), (20.0, 0.0))).legs
    kw = {"speed_m_s": 1.0, "accel_m_s2": 0.5, "corner_speed_m_s": 0.2}
    assert path_target(legs, 0, 9.9, **kw).speed_m_s == pytest.approx(1.0)
    with pytest.raises(ValueError, match="zero length"):
        path_target(legs, 1, 0.0, **kw)


def test_guidance_in_path_mode_targets_the_foot_point_and_keeps_the_bow_on_the_leg() -> None:
    # GIVEN a vehicle 0.7 m east of the first lane, 20 m up it, pointing 30 degrees off
    _, out = guidance_step(PATH, LANES, GuidanceState(), nav(0.0, 20.0, 0.7, math.radians(30)))
    assert (out.target_north_m, out.target_east_m) == pytest.approx((20.0, 0.0))
    assert (out.vel_north_cmd_m_s, out.vel_east_cmd_m_s) == pytest.approx((1.0, 0.0))
    assert out.heading_cmd_rad == pytest.approx(0.0)
    assert out.cross_track_m == pytest.approx(0.7)
    # with a cross gain the velocity points back to the lane (west), through the real leg
    gain = GuidanceParams(
        velocity_setpoint=VelocitySetpoint.PATH, path_cross_gain_1_s=0.4, path_corner_lead_m=0.0
    )
    for n, e, lane in ((20.0, 0.7, 0), (20.0, 10.7, 2)):
        state = GuidanceState(leg=lane)
        _, out = guidance_step(gain, LANES, state, nav(0.0, n, e))
        assert out.leg == lane and out.vel_east_cmd_m_s == pytest.approx(-0.28)
    # the velocity-only modes carry no position
    _, plain = guidance_step(GuidanceParams(), LANES, GuidanceState(), nav(0.0, 20.0, 0.7))
    assert math.isnan(plain.target_north_m) and math.isnan(plain.target_east_m)


def test_path_mode_turns_at_the_corner_not_at_the_circle_of_acceptance() -> None:
    # 0.5 m before the corner, inside the 0.8 m circle: still on the first lane
    state, out = guidance_step(PATH, LANES, GuidanceState(), nav(0.0, 39.5, 0.0))
    assert out.leg == 0 and out.target_north_m == pytest.approx(39.5)
    # the velocity modes have already switched there
    _, surge = guidance_step(GuidanceParams(), LANES, GuidanceState(), nav(0.0, 39.5, 0.0))
    assert surge.leg == 1
    # at the corner the connector starts, from the corner itself
    _, out = guidance_step(PATH, LANES, state, nav(0.1, 40.0, 0.0))
    assert out.leg == 1
    assert (out.target_north_m, out.target_east_m) == pytest.approx((40.0, 0.0))
    assert (out.vel_north_cmd_m_s, out.vel_east_cmd_m_s) == pytest.approx((0.0, 0.2))


def test_path_mode_holds_the_final_waypoint() -> None:
    state = GuidanceState(leg=2)
    state, out = guidance_step(PATH, LANES, state, nav(0.0, 0.0, 10.0, 1.0))
    assert out.finished
    assert (out.target_north_m, out.target_east_m) == (0.0, 10.0)
    assert (out.vel_north_cmd_m_s, out.vel_east_cmd_m_s, out.heading_cmd_rad) == (0.0, 0.0, 1.0)


@settings(max_examples=200, deadline=None)
@given(
    n=st.floats(-20.0, 60.0),
    e=st.floats(-20.0, 30.0),
    leg=st.integers(0, 2),
)
def test_the_target_is_on_the_path_and_moves_along_it_within_the_speed(
    n: float, e: float, leg: int
) -> None:
    state = GuidanceState(leg=leg, t_prev_s=0.0)
    _, out = guidance_step(PATH, LANES, state, nav(0.1, n, e))
    assume(not out.finished)  # past the last waypoint there is no target on the path
    active = LANES.legs[out.leg]
    along, cross = active.track_errors(out.target_north_m, out.target_east_m)
    assert cross == pytest.approx(0.0, abs=1e-9)
    assert -1e-9 <= along <= active.length_m + 1e-9
    speed = math.hypot(out.vel_north_cmd_m_s, out.vel_east_cmd_m_s)
    assert 0.2 - 1e-9 <= speed <= 1.0 + 1e-9
    assert math.atan2(out.vel_east_cmd_m_s, out.vel_north_cmd_m_s) == pytest.approx(
        active.alpha_rad, abs=1e-9
    )


def test_follower_setpoint_carries_the_position_only_in_path_mode() -> None:
    lat0, lon0 = 41.9794, 2.8214
    home = MissionItem.global_position(seq=0, lat_deg=lat0, lon_deg=lon0, alt_m=0.0, frame=0)
    items = []
    for seq, (n, e) in enumerate([(40.0, 0.0), (40.0, 10.0)], start=1):
        lat, lon = geodetic_from_ned(n, e, lat0, lon0)
        items.append(MissionItem.global_position(seq=seq, lat_deg=lat, lon_deg=lon, alt_m=0.0))
    plan = MissionPlan.from_mission(Mission(home=home, items=tuple(items)), lat0, lon0)
    for params, expect_position in ((PATH, True), (GuidanceParams(), False)):
        follower = Follower(params)
        follower.set_plan(plan)
        step = follower.on_sample(nav(0.0, 10.0, 0.4), guided_and_armed=True)
        sp = step.setpoint
        assert sp is not None
        if expect_position:
            # the engagement position is waypoint 0 (paper §6): the target starts there
            assert (sp.north_m, sp.east_m) == pytest.approx((10.0, 0.4), abs=1e-6)
        else:
            assert (sp.north_m, sp.east_m) == (None, None)

"""The guidance step: hand-derived cases, singular cases, and properties."""

from __future__ import annotations

import math

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from companion.core.angles import ssa
from companion.core.guidance import (
    Guidance,
    GuidanceState,
    NavSample,
    Path,
    build_path,
    guidance_step,
)
from companion.core.guidance_params import FirstLeg, GuidanceParams, Law


def sample(t: float, n: float, e: float, yaw: float = 0.0, vn: float = 0.0, ve: float = 0.0):
    return NavSample(t, n, e, yaw, vn, ve)


def step(p: GuidanceParams, path: Path, s: NavSample, state: GuidanceState | None = None):
    return guidance_step(p, path, state or GuidanceState(), s)


NORTH_LEG = Path(((0.0, 0.0), (100.0, 0.0)))


def test_on_the_path_the_course_is_the_path_angle() -> None:
    # GIVEN a leg due north and the vehicle on it, moving north
    _, out = step(GuidanceParams(), NORTH_LEG, sample(0, 10, 0, 0, 1, 0))
    # THEN chi_d = alpha = 0, no crab, heading = course, u_d = U_d
    assert out.cross_track_m == 0.0
    assert out.along_track_m == 10.0
    assert out.course_cmd_rad == 0.0
    assert out.heading_cmd_rad == 0.0
    assert out.surge_cmd_m_s == 1.0
    assert (out.vel_north_cmd_m_s, out.vel_east_cmd_m_s) == (1.0, 0.0)


def test_starboard_offset_steers_to_port_by_the_elos_angle() -> None:
    # GIVEN y_e = +0.5 m (east of a north leg), R_min = 0.8 (inside: R = R_min for selos)
    p = GuidanceParams(law=Law.SELOS, sideslip=False)
    _, out = step(p, NORTH_LEG, sample(0, 10, 0.5, 0, 1, 0))
    delta = math.sqrt(0.8**2 - 0.5**2)
    assert out.cross_track_m == pytest.approx(0.5)
    assert out.lookahead_m == pytest.approx(delta)
    assert out.course_cmd_rad == pytest.approx(-math.atan(0.5 / delta))


def test_large_offset_selos_approaches_at_right_angles() -> None:
    # |y| = 20 > R_min with a = 1.001: R = 20.02, Delta = sqrt(20.02^2 - 400) ~ 0.89 m
    p = GuidanceParams(law=Law.SELOS, sideslip=False)
    _, out = step(p, NORTH_LEG, sample(0, 10, 20.0))
    assert out.radius_m == pytest.approx(20.02)
    assert out.course_cmd_rad == pytest.approx(-math.atan2(20.0, math.sqrt(20.02**2 - 400)))
    assert out.course_cmd_rad < math.radians(-85)


def test_sideslip_feedback_subtracts_the_crab_angle() -> None:
    # GIVEN heading north with ground velocity (1, 0.5): beta = atan2(0.5, 1)
    p = GuidanceParams(law=Law.SELOS_CONTINUOUS)
    _, out = step(p, NORTH_LEG, sample(0, 10, 0, 0, 1.0, 0.5))
    beta = math.atan2(0.5, 1.0)
    assert out.sideslip_rad == pytest.approx(beta)  # the first sample initialises the filter
    assert out.heading_cmd_rad == pytest.approx(-beta)
    # paper (18): u_d = sqrt(U^2 - v^2) with the measured ground sway
    assert out.surge_cmd_m_s == pytest.approx(math.sqrt(1 - 0.25))
    # the setpoint's body-x component at the commanded heading is u_d
    h = out.heading_cmd_rad
    body_x = out.vel_north_cmd_m_s * math.cos(h) + out.vel_east_cmd_m_s * math.sin(h)
    assert body_x == pytest.approx(out.surge_cmd_m_s)


def test_sideslip_filter_is_first_order_with_its_time_constant() -> None:
    p = GuidanceParams(sideslip_tau_s=1.0)
    state, _ = step(p, NORTH_LEG, sample(0, 10, 0, 0, 1.0, 0.0))
    state, out = step(p, NORTH_LEG, sample(0.5, 11, 0, 0, 1.0, 1.0), state)
    # half a time constant later the filter has covered 1 - exp(-1/2) of the step to pi/4
    assert out.sideslip_rad == pytest.approx((1 - math.exp(-0.5)) * math.pi / 4)


def test_after_a_long_gap_the_filter_forgets_the_stale_crab() -> None:
    # 10 s without samples (a telemetry pause): the exact low-pass covers 1 - exp(-10)
    p = GuidanceParams(sideslip_tau_s=1.0)
    state, _ = step(p, NORTH_LEG, sample(0, 10, 0, 0, 1.0, 0.0))
    _, out = step(p, NORTH_LEG, sample(10.0, 11, 0, 0, 1.0, 1.0), state)
    assert out.sideslip_rad == pytest.approx((1 - math.exp(-10.0)) * math.pi / 4)


def test_no_crab_angle_below_the_minimum_speed() -> None:
    p = GuidanceParams()
    _, out = step(p, NORTH_LEG, sample(0, 10, 0, 0, 0.0, 0.01))
    assert out.sideslip_rad == 0.0
    assert out.heading_cmd_rad == 0.0


def test_crab_angle_ramps_in_between_one_and_two_minimum_speeds() -> None:
    # 0.075 m/s straight to starboard: beta = 90 deg, weighted by (0.075 - 0.05)/0.05; a
    # sample 600 s after the first (no crab) takes the low-pass all the way there
    state, _ = step(GuidanceParams(), NORTH_LEG, sample(0, 10, 0, 0, 1.0, 0.0))
    _, out = step(GuidanceParams(), NORTH_LEG, sample(600, 10, 0, 0, 0.0, 0.075), state)
    assert out.sideslip_rad == pytest.approx(0.5 * math.pi / 2)


def test_the_crab_starts_at_zero_from_a_ground_speed_within_the_ramp() -> None:
    # held still, 0.067 m/s of noise 65 deg off the bow: no crab to start the filter with
    # (MODEL.md §13.8); from twice the minimum speed on, the measured crab itself
    held = sample(0, 10, 0, math.pi, 0.028, -0.061)
    _, out = step(GuidanceParams(), NORTH_LEG, held)
    assert out.sideslip_rad == 0.0
    _, out = step(GuidanceParams(), NORTH_LEG, sample(0, 10, 0, 0, 0.1, 0.1))
    assert out.sideslip_rad == pytest.approx(math.pi / 4)


def test_surge_floor_when_the_cross_current_equals_the_speed() -> None:
    # |v| = U_d: the printed law would command u_d = 0 and drift (MODEL.md §3)
    p = GuidanceParams(steerage_speed_m_s=0.25)
    _, out = step(p, NORTH_LEG, sample(0, 10, 0, 0, 0.0, 1.0))
    assert out.surge_cmd_m_s == 0.25


def test_backward_ground_velocity_crab_is_bounded() -> None:
    # A current stronger than the vehicle from ahead: beta would be ~180 degrees.
    _, out = step(GuidanceParams(), NORTH_LEG, sample(0, 10, 0, 0, -1.0, 0.01))
    assert abs(out.sideslip_rad) <= math.pi / 2 + 1e-12


def test_acceptance_circle_switches_leg() -> None:
    path = Path(((0.0, 0.0), (10.0, 0.0), (10.0, 10.0)))
    p = GuidanceParams(law=Law.SELOS, acceptance_radius_m=0.8, sideslip=False)
    state, out = step(p, path, sample(0, 9.0, 0.1))
    assert out.leg == 0
    state, out = step(p, path, sample(0.1, 9.5, 0.1), state)
    assert out.leg == 1  # 0.51 m from wp1, inside its 0.8 m circle
    # the new leg runs east; 0.5 m south of it is starboard (y_e = +0.5): turn to port
    assert out.cross_track_m == pytest.approx(0.5)
    assert out.course_cmd_rad == pytest.approx(math.pi / 2 - math.atan(0.5 / math.sqrt(0.39)))


def test_passing_the_waypoint_outside_the_circle_switches_leg() -> None:
    # a crossflow carries the vehicle 2 m wide of the 0.8 m circle: the perpendicular
    # through the waypoint ends the leg all the same
    path = Path(((0.0, 0.0), (10.0, 0.0), (10.0, 10.0)))
    p = GuidanceParams(acceptance_radius_m=0.8)
    state, out = step(p, path, sample(0, 9.9, 2.0))
    assert out.leg == 0
    _, out = step(p, path, sample(0.1, 10.01, 2.0), state)
    assert out.leg == 1


def test_per_waypoint_acceptance_radius_and_speed() -> None:
    path = Path(((0.0, 0.0), (10.0, 0.0), (10.0, 10.0)), (None, 3.0, None), (None, 0.5, None))
    state, out = step(GuidanceParams(), path, sample(0, 5.0, 0.0, 0, 0.5, 0))
    assert out.surge_cmd_m_s == 0.5
    _, out = step(GuidanceParams(), path, sample(0.1, 7.5, 0.0), state)
    assert out.leg == 1  # inside the 3 m circle of wp1


def test_zero_length_and_repeated_waypoints_are_skipped() -> None:
    path = Path(((0.0, 0.0), (0.0, 0.0), (10.0, 0.0), (10.0, 0.0), (10.0, 10.0)))
    _, out = step(GuidanceParams(), path, sample(0, 1.0, 0.0))
    assert out.leg == 1
    assert out.course_cmd_rad == pytest.approx(0.0, abs=0.2)
    assert math.isfinite(out.heading_cmd_rad)


def test_end_of_mission_stops_and_holds_the_heading() -> None:
    path = Path(((0.0, 0.0), (10.0, 0.0)))
    g = Guidance(GuidanceParams(), path)
    g.update(sample(0, 5, 0, 0.0, 1, 0))
    out = g.update(sample(0.1, 9.8, 0, 0.3, 1, 0))
    assert out.finished and g.finished
    assert out.surge_cmd_m_s == 0.0
    assert out.heading_cmd_rad == pytest.approx(0.3)
    out = g.update(sample(0.2, 9.9, 0.5, -1.0, 0, 1))
    assert out.heading_cmd_rad == pytest.approx(0.3)  # held, not the new yaw


def test_first_leg_conventions() -> None:
    wps = [(10.0, 5.0), (14.0, 22.0)]
    from_vehicle = build_path(wps, first_leg_from=FirstLeg.VEHICLE, vehicle_ne_m=(4.0, 5.0))
    assert from_vehicle.waypoints_ne_m == ((4.0, 5.0), (10.0, 5.0), (14.0, 22.0))
    direct = build_path(wps, first_leg_from=FirstLeg.FIRST_WAYPOINT, vehicle_ne_m=(4.0, 5.0))
    assert direct.waypoints_ne_m == ((10.0, 5.0), (14.0, 22.0))
    with pytest.raises(ValueError, match="at least two waypoints"):
        build_path(wps[:1], first_leg_from=FirstLeg.FIRST_WAYPOINT, vehicle_ne_m=(0, 0))


def test_inadmissible_continuous_selos_gains_are_named() -> None:
    with pytest.raises(
        ValueError, match=r"selos_continuous gains a=1, c=0\.01, r_min_m=3.*1\.00167"
    ):
        GuidanceParams(law=Law.SELOS_CONTINUOUS, a=1.0, c=0.01, r_min_m=3.0)
    with pytest.raises(ValueError, match="a must be >= 1"):
        GuidanceParams(law=Law.SELOS, a=0.9)
    with pytest.raises(ValueError, match="r_min_m must be a finite number > 0"):
        GuidanceParams(r_min_m=0.0)


def test_ilos_integral_grows_against_a_steady_offset() -> None:
    p = GuidanceParams(law=Law.ILOS, lookahead_m=2.0)
    state = GuidanceState()
    for k in range(40):
        state, out = step(p, NORTH_LEG, sample(0.05 * k, 10, 0.5), state)
    # y_int' = Delta y / (Delta^2 + (y + kappa y_int)^2) > 0: the course turns further to port
    assert state.y_int_s > 0
    assert out.course_cmd_rad < -math.atan(0.5 / 2.0)


def test_alos_estimate_is_projected_onto_its_bound() -> None:
    p = GuidanceParams(law=Law.ALOS, gamma_per_m_s=50.0, alos_beta_max_rad=0.3)
    state = GuidanceState()
    for k in range(200):
        state, out = step(p, NORTH_LEG, sample(0.05 * k, 10, 3.0), state)
    assert state.beta_hat_rad == pytest.approx(0.3)
    assert out.heading_cmd_rad == pytest.approx(ssa(out.course_cmd_rad - 0.3))


def test_non_finite_sample_is_refused() -> None:
    with pytest.raises(ValueError, match="non-finite"):
        step(GuidanceParams(), NORTH_LEG, sample(0, math.nan, 0))


def test_time_going_backwards_does_not_run_the_filters_backwards() -> None:
    p = GuidanceParams()
    state, _ = step(p, NORTH_LEG, sample(10.0, 10, 0, 0, 1.0, 0.0))
    state2, out = step(p, NORTH_LEG, sample(1.0, 10, 0, 0, 1.0, 1.0), state)  # restart
    assert out.sideslip_rad == 0.0  # dt clamped to 0: no update
    assert state2.t_prev_s == 1.0


finite = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False)
speed = st.floats(min_value=-20.0, max_value=20.0, allow_nan=False)
point = st.tuples(finite, finite)


@settings(max_examples=300, deadline=None)
@given(
    law=st.sampled_from(list(Law)),
    waypoints=st.lists(point, min_size=1, max_size=5),
    repeat_first=st.booleans(),
    samples=st.lists(
        st.tuples(st.floats(0.0, 2.0), finite, finite, st.floats(-50.0, 50.0), speed, speed),
        min_size=1,
        max_size=6,
    ),
    sideslip=st.booleans(),
)
def test_never_nan_and_angles_always_wrapped(law, waypoints, repeat_first, samples, sideslip):
    if repeat_first:
        waypoints = [waypoints[0], *waypoints]  # repeated waypoint: a zero-length leg
    p = GuidanceParams(law=law, sideslip=sideslip)
    path = build_path(waypoints, first_leg_from=FirstLeg.VEHICLE, vehicle_ne_m=waypoints[0])
    state = GuidanceState()
    t = 0.0
    for dt, n, e, yaw, vn, ve in samples:
        t += dt
        state, out = guidance_step(p, path, state, NavSample(t, n, e, yaw, vn, ve))
        values = [
            out.cross_track_m,
            out.along_track_m,
            out.radius_m,
            out.lookahead_m,
            out.course_cmd_rad,
            out.sideslip_rad,
            out.heading_cmd_rad,
            out.surge_cmd_m_s,
            out.vel_north_cmd_m_s,
            out.vel_east_cmd_m_s,
        ]
        assert all(math.isfinite(v) for v in values), out
        for angle in (out.course_cmd_rad, out.heading_cmd_rad, out.sideslip_rad):
            assert -math.pi < angle <= math.pi
        if not out.finished and law is not Law.ELOS:
            assert out.radius_m >= abs(out.cross_track_m) * (1 - 1e-12)
        assert 0.0 <= out.surge_cmd_m_s <= p.speed_m_s + 1e-12


@settings(max_examples=200, deadline=None)
@given(
    law=st.sampled_from(list(Law)),
    theta=st.floats(-math.pi, math.pi),
    shift=point,
    n=finite,
    e=finite,
    yaw=st.floats(-math.pi, math.pi),
    vn=speed,
    ve=speed,
)
def test_one_step_is_invariant_under_rotation_and_translation(law, theta, shift, n, e, yaw, vn, ve):
    wps = [(10.0, 5.0), (14.0, 22.0), (21.0, 22.0)]
    c, s = math.cos(theta), math.sin(theta)

    def rot(pn: float, pe: float) -> tuple[float, float]:
        return (c * pn - s * pe + shift[0], s * pn + c * pe + shift[1])

    p = GuidanceParams(law=law)
    path_a = build_path(wps, first_leg_from=FirstLeg.VEHICLE, vehicle_ne_m=(4.0, 5.0))
    path_b = build_path(
        [rot(*w) for w in wps], first_leg_from=FirstLeg.VEHICLE, vehicle_ne_m=rot(4.0, 5.0)
    )
    _, a = guidance_step(p, path_a, GuidanceState(), NavSample(0, n, e, yaw, vn, ve))
    rn, re = rot(n, e)
    rvn, rve = c * vn - s * ve, s * vn + c * ve
    _, b = guidance_step(p, path_b, GuidanceState(), NavSample(0, rn, re, yaw + theta, rvn, rve))
    tol = 1e-6 * (1 + abs(n) + abs(e) + abs(shift[0]) + abs(shift[1]))
    assume(a.leg == b.leg)  # they differ only exactly on a switching boundary
    assert b.cross_track_m == pytest.approx(a.cross_track_m, abs=tol)
    assert ssa(b.heading_cmd_rad - a.heading_cmd_rad - theta) == pytest.approx(0.0, abs=1e-6)
    assert b.surge_cmd_m_s == pytest.approx(a.surge_cmd_m_s, abs=1e-9)


def test_course_velocity_setpoint_is_the_speed_along_the_course() -> None:
    # MAVLINK.md's recommendation for a fully actuated vehicle: U_d at chi_d
    from companion.core.guidance_params import VelocitySetpoint

    p = GuidanceParams(velocity_setpoint=VelocitySetpoint.COURSE, speed_m_s=0.5)
    _, out = step(p, NORTH_LEG, sample(0, 10, 0.3, 0.4, 0.2, 0.9))
    assert math.hypot(out.vel_north_cmd_m_s, out.vel_east_cmd_m_s) == pytest.approx(0.5)
    assert math.atan2(out.vel_east_cmd_m_s, out.vel_north_cmd_m_s) == pytest.approx(
        out.course_cmd_rad
    )
    # the default (surge) keeps (18)'s floor in the body-x component instead
    _, out = step(GuidanceParams(speed_m_s=0.5), NORTH_LEG, sample(0, 10, 0.3, 0.4, 0.2, 0.9))
    h = out.heading_cmd_rad
    assert out.vel_north_cmd_m_s * math.cos(h) + out.vel_east_cmd_m_s * math.sin(h) == (
        pytest.approx(out.surge_cmd_m_s)
    )

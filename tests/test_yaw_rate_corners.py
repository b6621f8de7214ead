"""The radius from the autopilot's yaw rate limit (A2) and the corner speed of `surge` and
`course` (docs/MODEL.md §13.7): hand-derived values on the pure guidance step, and the
configuration's errors."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from companion.core.guidance import GuidanceState, NavSample, guidance_step
from companion.core.guidance import Path as GuidancePath
from companion.core.guidance_params import GuidanceParams, VelocitySetpoint
from companion.core.radius import radius_selos_continuous
from companion.errors import ConfigError
from companion.settings import load_companion_config

THIRTY_DEG_S = math.radians(30.0)
#: 20 m north, then 20 m east: a right-angle corner at (20, 0).
CORNER = GuidancePath(((0.0, 0.0), (20.0, 0.0), (20.0, 20.0)))
#: 20 m north, then 20 m further north: no corner at (20, 0).
STRAIGHT = GuidancePath(((0.0, 0.0), (20.0, 0.0), (40.0, 0.0)))


def _step(p: GuidanceParams, path: GuidancePath, north_m: float, east_m: float = 0.0):
    """One step from a fresh state, heading north at 1 m/s over ground in still water."""
    sample = NavSample(0.0, north_m, east_m, 0.0, 1.0, 0.0)
    return guidance_step(p, path, GuidanceState(), sample)[1]


# --- (A2): the turn radius at the autopilot's yaw rate ---------------------------------------


def test_the_radius_is_the_turn_radius_at_the_yaw_rate_limit() -> None:
    # U_d / r_max = 1 / (pi / 6) = 1.9099 m, above (A1)'s 0.8 m for the paper's Girona 500
    p = GuidanceParams(yaw_rate_max_rad_s=THIRTY_DEG_S)
    assert p.actuator_radius_m(1.0) == pytest.approx(6.0 / math.pi)
    assert p.actuator_radius_m(0.5) == pytest.approx(3.0 / math.pi)  # a slower leg
    # a fast limit leaves (A1) in charge: 1 / (pi / 2) = 0.64 m < 1.856 x 0.43095 = 0.80 m
    assert GuidanceParams(yaw_rate_max_rad_s=math.pi / 2).actuator_radius_m(1.0) == (
        pytest.approx(GuidanceParams().actuator_radius_m(1.0))
    )
    assert GuidanceParams(yaw_time_s=None, yaw_rate_max_rad_s=1.0).actuator_radius_m(2.0) == 2.0
    out = _step(p, STRAIGHT, 10.0)
    assert out.radius_m == pytest.approx(
        radius_selos_continuous(0.0, 6.0 / math.pi, p.a, p.c), abs=1e-3
    )


def test_the_circle_of_acceptance_grows_with_the_turn_radius() -> None:
    # 1.5 m short of the corner: inside 1.91 m, outside the paper's 0.8 m
    assert _step(GuidanceParams(yaw_rate_max_rad_s=THIRTY_DEG_S), CORNER, 18.5).leg == 1
    assert _step(GuidanceParams(), CORNER, 18.5).leg == 0


@pytest.mark.parametrize("bad", [0.0, -0.5, math.nan, math.inf])
def test_a_yaw_rate_limit_must_be_positive_and_finite(bad: float) -> None:
    with pytest.raises(ValueError, match="yaw_rate_max_rad_s must be a finite number > 0"):
        GuidanceParams(yaw_rate_max_rad_s=bad)


# --- the corner speed ------------------------------------------------------------------------


def test_the_ground_speed_slows_into_a_corner_and_speeds_up_out_of_it() -> None:
    p = GuidanceParams(yaw_rate_max_rad_s=THIRTY_DEG_S, corner_speed_m_s=0.4)
    # the circle of acceptance at the corner's 0.4 m/s: max(0.8, 1.856 x 0.4 x 0.43095,
    # 0.4 / (pi / 6)) = 0.8 m; the braking (0.5 m/s^2) ends path_corner_lead_m = 0.8 m
    # before it, at s = 18.4 m: v(s) = min(1, sqrt(0.4^2 + 2 x 0.5 x (18.4 - s)))
    assert _step(p, CORNER, 10.0).surge_cmd_m_s == pytest.approx(1.0)
    assert _step(p, CORNER, 17.5).surge_cmd_m_s == pytest.approx(1.0)
    assert _step(p, CORNER, 18.0).surge_cmd_m_s == pytest.approx(math.sqrt(0.16 + 0.4))
    assert _step(p, CORNER, 18.3).surge_cmd_m_s == pytest.approx(math.sqrt(0.16 + 0.1))
    assert _step(p, CORNER, 18.5).surge_cmd_m_s == pytest.approx(0.4)
    assert _step(p, CORNER, 18.5).leg == 0  # 1.5 m short: outside 0.8 m (1.91 m at U_d)
    # past the corner, 0.3 m along the east leg, bow already east: sqrt(0.4^2 + 2 x 0.5 x 0.3)
    sample = NavSample(0.0, 20.0, 0.3, math.pi / 2, 0.0, 1.0)
    out = guidance_step(p, CORNER, GuidanceState(), sample)[1]
    assert out.leg == 1
    assert out.surge_cmd_m_s == pytest.approx(math.sqrt(0.16 + 0.3), rel=1e-3)
    # the velocity setpoint carries it: surge along the commanded heading
    assert math.hypot(out.vel_north_cmd_m_s, out.vel_east_cmd_m_s) == pytest.approx(
        out.surge_cmd_m_s
    )


def test_the_vehicle_turns_before_it_speeds_up() -> None:
    # on the leg, 60 deg off its course (and moving along its bow: no crab): the speed above
    # the corner's is cut by cos(60 deg): 0.4 + (1 - 0.4) x 0.5
    p = GuidanceParams(corner_speed_m_s=0.4)
    yaw = math.radians(60.0)
    sample = NavSample(0.0, 10.0, 0.0, yaw, math.cos(yaw), math.sin(yaw))
    out = guidance_step(p, CORNER, GuidanceState(), sample)[1]
    assert out.heading_cmd_rad == pytest.approx(0.0, abs=1e-3)
    assert out.surge_cmd_m_s == pytest.approx(0.4 + 0.6 * math.cos(yaw), abs=2e-3)
    # pointing backwards: the corner's speed
    back = NavSample(0.0, 10.0, 0.0, math.pi, -1.0, 0.0)
    assert guidance_step(p, CORNER, GuidanceState(), back)[1].surge_cmd_m_s == pytest.approx(0.4)


def test_no_corner_no_slowing_and_the_path_mode_keeps_its_own_profile() -> None:
    p = GuidanceParams(corner_speed_m_s=0.4)
    # the first leg's start is the path's start (a corner of 0.4 m/s); at 19 m along, the
    # straight continuation asks for U_d
    assert _step(p, STRAIGHT, 19.0).surge_cmd_m_s == pytest.approx(1.0)
    # the last leg's end is a corner of 0.4 m/s: 2 m short of the end, braking ends 1.6 m
    # before it: sqrt(0.16 + 2 x 0.5 x 0.4)
    assert _step(p, STRAIGHT, 38.0).surge_cmd_m_s == pytest.approx(math.sqrt(0.56))
    path_mode = GuidanceParams(velocity_setpoint=VelocitySetpoint.PATH)
    with_corner = GuidanceParams(velocity_setpoint=VelocitySetpoint.PATH, corner_speed_m_s=0.4)
    assert _step(path_mode, CORNER, 19.0) == _step(with_corner, CORNER, 19.0)


def test_without_a_corner_speed_the_step_is_unchanged() -> None:
    for north in (0.5, 10.0, 18.5, 19.5):
        assert _step(GuidanceParams(), CORNER, north).surge_cmd_m_s == pytest.approx(1.0)


# --- configuration ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("guidance: {yaw_rate_max_rad_s: -1}\n", r"yaw_rate_max_rad_s must be a finite number > 0"),
        ("guidance: {corner_speed_m_s: 0}\n", r"corner_speed_m_s must be a finite number > 0"),
        ("guidance: {corner_speed_m_s: slow}\n", r"guidance\.corner_speed_m_s: expected a number"),
    ],
)
def test_bad_values_are_one_line_errors(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "c.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message) as err:
        load_companion_config(path)
    assert "\n" not in str(err.value)


def test_both_keys_load_from_a_file(tmp_path: Path) -> None:
    path = tmp_path / "c.yaml"
    path.write_text("guidance: {yaw_rate_max_rad_s: 0.5236, corner_speed_m_s: 0.4}\n")
    g = load_companion_config(path).guidance
    assert (g.yaw_rate_max_rad_s, g.corner_speed_m_s) == (0.5236, 0.4)


# --- the measured crab angle in a turn -------------------------------------------------------


def test_the_measured_crab_is_slow_to_believe_a_turn() -> None:
    """(32) low-passed with tau = 1 s; turning at r, tau (1 + (r / 10 deg/s)^2)."""
    from companion.core.crab import measured_crab

    p = GuidanceParams(sideslip_turn_rate_rad_s=math.radians(10.0))
    paper = GuidanceParams()
    # previous filter state 0; now heading 3 deg further round than 0.1 s ago (30 deg/s),
    # moving north at 1 m/s: beta = atan2(v, |u|) = -3 deg
    yaw = math.radians(3.0)
    beta_now = math.atan2(-math.sin(yaw), math.cos(yaw))
    args = (0.0, 0.0, False, 0.1, yaw, 1.0, 0.0)
    slow, _ = measured_crab(p, *args, 0.0)
    fast, _ = measured_crab(paper, *args, 0.0)
    assert fast == pytest.approx((1.0 - math.exp(-0.1)) * beta_now)
    assert slow == pytest.approx((1.0 - math.exp(-0.1 / 10.0)) * beta_now)
    # a steady heading: the paper's filter, with or without the key
    assert measured_crab(p, *args, yaw)[0] == pytest.approx(fast)
    # the sway filter slows the same way
    sway_slow = measured_crab(p, 0.0, 0.0, False, 0.1, yaw, 1.0, 0.0, 0.0)[1]
    assert sway_slow == pytest.approx((1.0 - math.exp(-0.01)) * -math.sin(yaw))


def test_the_guidance_step_takes_the_previous_heading_from_its_state() -> None:
    p = GuidanceParams(sideslip_turn_rate_rad_s=math.radians(10.0))
    state, _ = guidance_step(p, STRAIGHT, GuidanceState(), NavSample(0.0, 5.0, 0.0, 0.0, 1.0, 0.0))
    assert state.hold_yaw_rad == 0.0
    turned = NavSample(0.1, 5.1, 0.0, math.radians(3.0), 1.0, 0.0)
    state2, _ = guidance_step(p, STRAIGHT, state, turned)
    beta_now = -math.radians(3.0)
    assert state2.beta_f_rad == pytest.approx((1.0 - math.exp(-0.01)) * beta_now, rel=1e-6)
    assert state2.hold_yaw_rad == pytest.approx(math.radians(3.0))

"""PWM to thrust and ArduSub's SimpleROV-3 allocation, by hand (docs/MODEL.md §13.2)."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from sim_bridge.physics.thrusters import SimpleRov3, ThrusterCurve, girona500_thrusters
from sim_bridge.sim.vehicle import VehicleParams

CURVE = ThrusterCurve(175.0)  # deadband 25 us, 1100-1500-1900 us


@pytest.mark.parametrize(
    ("pwm", "thrust"),
    [
        (1500, 0.0),
        (1525, 0.0),  # the deadband's edge
        (1475, 0.0),
        (1900, 175.0),
        (1100, -175.0),
        (1712.5, 87.5),  # (1712.5 - 1525) / (1900 - 1525) = 0.5
        (1300, -175.0 * 175.0 / 375.0),  # (1300 - 1475) / (1475 - 1100)
        (2000, 175.0),  # beyond the range: clipped
        (900, -175.0),
        (0, 0.0),  # a disabled channel
    ],
)
def test_thrust_curve_by_hand(pwm: float, thrust: float) -> None:
    assert CURVE.thrust_n(pwm) == pytest.approx(thrust, abs=1e-12)


def test_a_reversed_thruster_pushes_the_other_way() -> None:
    reversed_curve = ThrusterCurve(175.0, direction=-1)
    assert reversed_curve.thrust_n(1900) == -175.0
    assert reversed_curve.thrust_n(1300) == pytest.approx(-CURVE.thrust_n(1300))
    assert ThrusterCurve(175.0, deadband_us=0.0).thrust_n(1504) == pytest.approx(175.0 * 4 / 400)


@given(st.floats(1000, 2000), st.floats(1000, 2000))
def test_the_curve_is_monotonic_and_bounded(a: float, b: float) -> None:
    lo, hi = sorted((a, b))
    assert CURVE.thrust_n(lo) <= CURVE.thrust_n(hi)
    assert abs(CURVE.thrust_n(a)) <= 175.0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"max_thrust_n": 0.0}, "max_thrust_n must be > 0"),
        ({"max_thrust_n": 1.0, "direction": 2}, "direction must be 1 or -1"),
        ({"max_thrust_n": 1.0, "deadband_us": 450.0}, "need min_us < neutral_us - deadband_us"),
        ({"max_thrust_n": 1.0, "deadband_us": -1.0}, "need min_us"),
    ],
)
def test_bad_curves_are_refused(kwargs: dict[str, float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ThrusterCurve(**kwargs)  # type: ignore[arg-type]


def _pwm(m1: int, m2: int, m3: int) -> tuple[int, ...]:
    return (m1, m2, m3) + (1500,) * 13


def test_girona500_sizing_from_the_vehicle_file(girona: VehicleParams) -> None:
    # 350 N, 350 N m, 150 N: two horizontal thrusters of 175 N at +-1.0 m, one vertical of 150 N
    rov = girona500_thrusters(girona)
    assert rov.starboard.max_thrust_n == rov.port.max_thrust_n == 175.0
    assert rov.vertical.max_thrust_n == 150.0
    assert rov.lever_arm_m == 1.0


def test_allocation_by_hand(girona: VehicleParams) -> None:
    rov = girona500_thrusters(girona)
    full_ahead = rov.forces(_pwm(1900, 1900, 1500))
    assert (full_ahead.tau_x_n, full_ahead.tau_n_nm, full_ahead.tau_z_n) == (350.0, 0.0, 0.0)
    # ArduSub's positive yaw (nose to starboard, AP_Motors6DOF: motor 1 -1, motor 2 +1)
    yaw = rov.forces(_pwm(1100, 1900, 1500))
    assert (yaw.tau_x_n, yaw.tau_n_nm) == (0.0, 350.0)
    # half ahead and a quarter of yaw: t1 = 0.5 - 0.25, t2 = 0.5 + 0.25 (ArduSub's mix),
    # PWM 1500 + 400 t; thrust 175 (400 t - 25) / 375
    t1, t2 = 0.25, 0.75
    f = rov.forces(_pwm(1500 + round(400 * t1), 1500 + round(400 * t2), 1500))
    f1, f2 = 175.0 * (400 * t1 - 25) / 375, 175.0 * (400 * t2 - 25) / 375
    assert f.thrust_n == pytest.approx((f1, f2, 0.0))
    assert f.tau_x_n == pytest.approx(f1 + f2) and f.tau_n_nm == pytest.approx(1.0 * (f2 - f1))
    # a climb: ArduSub's throttle factor -1 puts motor 3 below 1500, which pushes up
    climb = rov.forces(_pwm(1500, 1500, 1100))
    assert climb.tau_z_n == -150.0


@given(st.integers(1100, 1900), st.integers(1100, 1900), st.integers(1100, 1900))
def test_forces_stay_within_the_vehicle_file_limits(m1: int, m2: int, m3: int) -> None:
    vp = VehicleParams(
        m11=185, m22=290, m33=65, m23=0, x_u=30, x_uu=150, y_v=40, y_vv=400, n_r=20, n_rr=100,
        tau_x_max_n=350, tau_n_max_nm=120,
    )  # fmt: skip
    f = girona500_thrusters(vp).forces(_pwm(m1, m2, m3))
    assert abs(f.tau_x_n) / 350 + abs(f.tau_n_nm) / 120 <= 1.0 + 1e-12
    assert abs(f.tau_z_n) <= vp.tau_z_max_n


def test_missing_channels_give_no_thrust(girona: VehicleParams) -> None:
    rov = girona500_thrusters(girona)
    moved = SimpleRov3(rov.starboard, rov.port, rov.vertical, 1.0, channels=(0, 1, 20))
    assert moved.forces(_pwm(1900, 1900, 1100)).tau_z_n == 0.0  # channel 21 of 16
    with pytest.raises(ValueError, match="lever_arm_m must be > 0"):
        SimpleRov3(rov.starboard, rov.port, rov.vertical, 0.0)

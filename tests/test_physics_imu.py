"""The IMU's specific force and rates against the motion (docs/MODEL.md §13.3)."""

from __future__ import annotations

import math

import pytest

from sim_bridge.physics.imu import GRAVITY_M_S2, ground_velocity_ned, imu_reading
from sim_bridge.sim.vehicle import VehicleParams, VehicleState, derivatives


def test_at_rest_the_accelerometer_reads_minus_g(girona: VehicleParams) -> None:
    # at 2 m, the vertical thruster holding the buoyancy (10 N up): nothing moves
    s = VehicleState(yaw_rad=0.7, down_m=2.0)
    imu = imu_reading(
        girona, s, tau_x_n=0.0, tau_n_nm=0.0, tau_z_n=girona.buoyancy_n, current_ned_m_s=(0, 0)
    )
    assert imu.gyro_rad_s == (0.0, 0.0, 0.0)
    assert imu.specific_force_m_s2 == pytest.approx((0.0, 0.0, -9.80665), abs=1e-12)
    assert GRAVITY_M_S2 == 9.80665


def test_at_the_surface_the_buoyancy_is_held_by_the_surface(girona: VehicleParams) -> None:
    s = VehicleState()  # floating, idle
    imu = imu_reading(girona, s, tau_x_n=0, tau_n_nm=0, tau_z_n=0, current_ned_m_s=(0.5, 0.5))
    assert imu.specific_force_m_s2 == pytest.approx((0.0, 0.0, -GRAVITY_M_S2), abs=1e-12)


def test_drifting_with_a_constant_current_is_no_acceleration(girona: VehicleParams) -> None:
    s = VehicleState(yaw_rad=1.0, down_m=3.0)
    imu = imu_reading(
        girona, s, tau_x_n=0, tau_n_nm=0, tau_z_n=girona.buoyancy_n, current_ned_m_s=(1.0, -0.5)
    )
    assert imu.specific_force_m_s2 == pytest.approx((0.0, 0.0, -GRAVITY_M_S2), abs=1e-12)
    assert ground_velocity_ned(s, (1.0, -0.5)) == pytest.approx((1.0, -0.5, 0.0))


def test_a_steady_turn_measures_the_centripetal_acceleration(girona: VehicleParams) -> None:
    # u_r = 1 m/s, r = 0.2 rad/s: the sway balance -m11 u r - (y_v + y_vv |v|) v = 0 gives,
    # with v < 0 (skidding out of the turn), 400 v^2 - 40 v - 37 = 0:
    u, r = 1.0, 0.2
    v = (40.0 - math.sqrt(40.0**2 + 4 * 400 * 37)) / 800.0  # -0.2582207 m/s
    # the forces that hold it: tau_X = d11 u + c13 r, tau_N = d33 r - c13 u - c23 v
    # (MODEL.md §2, m23 = 0: c13 = -m22 v, c23 = m11 u)
    c13, c23 = -290.0 * v, 185.0 * u
    tau_x = (30.0 + 150.0) * u + c13 * r
    tau_n = (20.0 + 100.0 * r) * r - c13 * u - c23 * v
    s = VehicleState(u_r_m_s=u, v_r_m_s=v, r_rad_s=r, yaw_rad=-2.0, down_m=5.0)
    d = derivatives(girona, s.yaw_rad, u, v, r, tau_x, tau_n, 0.0, 0.0)
    assert d[3:] == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)  # steady: nu_r' = 0
    imu = imu_reading(
        girona, s, tau_x_n=tau_x, tau_n_nm=tau_n, tau_z_n=girona.buoyancy_n, current_ned_m_s=(0, 0)
    )
    assert imu.gyro_rad_s == (0.0, 0.0, 0.2)
    # (-r v, r u): the velocity (u, v) turning at r; |a| = r |V| points at the centre
    assert imu.specific_force_m_s2 == pytest.approx((0.2 * 0.2582207, 0.2, -GRAVITY_M_S2), abs=1e-7)


def test_the_same_turn_in_a_current_reads_the_same(girona: VehicleParams) -> None:
    # a constant current moves the vehicle but does not accelerate it
    u, r = 1.0, 0.2
    v = (40.0 - math.sqrt(40.0**2 + 4 * 400 * 37)) / 800.0
    tau_x = 180.0 - 290.0 * v * r
    tau_n = 24.0 * r + 290.0 * v * u - 185.0 * u * v
    s = VehicleState(u_r_m_s=u, v_r_m_s=v, r_rad_s=r, down_m=5.0)
    still = imu_reading(
        girona, s, tau_x_n=tau_x, tau_n_nm=tau_n, tau_z_n=10.0, current_ned_m_s=(0, 0)
    )
    moving = imu_reading(
        girona, s, tau_x_n=tau_x, tau_n_nm=tau_n, tau_z_n=10.0, current_ned_m_s=(1.0, 0.3)
    )
    assert moving.specific_force_m_s2 == pytest.approx(still.specific_force_m_s2, abs=1e-12)


def test_a_changing_current_is_felt_in_body_axes(girona: VehicleParams) -> None:
    # heading east (psi = pi/2), the current speeding up towards north at 0.1 m/s^2: the
    # water drags the vehicle to port (body -y)
    s = VehicleState(yaw_rad=math.pi / 2, down_m=5.0)
    imu = imu_reading(
        girona, s, tau_x_n=0, tau_n_nm=0, tau_z_n=10.0, current_ned_m_s=(0.0, 0.0),
        current_rate_ned_m_s2=(0.1, 0.0),
    )  # fmt: skip
    assert imu.specific_force_m_s2 == pytest.approx((0.0, -0.1, -GRAVITY_M_S2), abs=1e-12)


def test_full_thrust_from_rest_accelerates_by_f_over_m(girona: VehicleParams) -> None:
    # 350 N on m11 = 185 kg from rest: 1.892 m/s^2 ahead; 150 N down, less 10 N buoyancy, on
    # m_z = 290 kg: 0.483 m/s^2 down
    s = VehicleState(yaw_rad=0.3, down_m=1.0)
    imu = imu_reading(girona, s, tau_x_n=350, tau_n_nm=0, tau_z_n=150, current_ned_m_s=(0, 0))
    assert imu.specific_force_m_s2 == pytest.approx(
        (350 / 185, 0.0, 140 / 290 - GRAVITY_M_S2), abs=1e-12
    )
    # beyond the limits the dynamics saturate, and so does the IMU
    over = imu_reading(girona, s, tau_x_n=900, tau_n_nm=0, tau_z_n=900, current_ned_m_s=(0, 0))
    assert over.specific_force_m_s2 == imu.specific_force_m_s2

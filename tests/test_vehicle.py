"""Open-loop physics of the 3-DOF model (MODEL.md §2) and the inner loops (§4)."""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from sim_bridge.sim.autopilot import (
    AutopilotCommand,
    AutopilotGains,
    YawMode,
    autopilot_tau,
    inner_loops,
    sqrt_controller,
)
from sim_bridge.sim.plant import closed_loop_stage
from sim_bridge.sim.vehicle import (
    VehicleParams,
    VehicleState,
    derivatives,
    forced_step,
    heave_accel,
    rk4_step,
)


def run_open_loop(vp, s, tau_x, tau_n, cn, ce, seconds, h=0.01):
    for _ in range(round(seconds / h)):
        s = rk4_step(vp, s, tau_x, tau_n, cn, ce, h)
    return s


def ground_velocity(s: VehicleState, cn: float, ce: float) -> tuple[float, float]:
    c, sn = math.cos(s.yaw_rad), math.sin(s.yaw_rad)
    return (s.u_r_m_s * c - s.v_r_m_s * sn + cn, s.u_r_m_s * sn + s.v_r_m_s * c + ce)


def test_without_thrust_the_vehicle_drifts_with_the_current(girona) -> None:
    # GIVEN a vehicle moving and turning through the water, no thrust, 1 m/s towards NE
    cn, ce = math.cos(math.pi / 4), math.sin(math.pi / 4)
    s = VehicleState(0, 0, 0.3, 1.2, 0.4, 0.5)
    s = run_open_loop(girona, s, 0.0, 0.0, cn, ce, 120.0)
    # THEN the water-relative motion dies out and it moves with the water
    assert ground_velocity(s, cn, ce) == pytest.approx((cn, ce), abs=2e-3)
    assert s.r_rad_s == pytest.approx(0.0, abs=1e-3)


def test_constant_thrust_steady_surge_matches_the_damping_balance(girona) -> None:
    # tau_X = X_u u + X_uu u^2  ->  u = (-X_u + sqrt(X_u^2 + 4 X_uu tau)) / (2 X_uu)
    tau = 200.0
    expected = (-30.0 + math.sqrt(30.0**2 + 4 * 150.0 * tau)) / (2 * 150.0)
    s = run_open_loop(girona, VehicleState(), tau, 0.0, 0.0, 0.0, 60.0)
    assert s.u_r_m_s == pytest.approx(expected, rel=1e-6)
    assert expected == pytest.approx(1.0590, abs=1e-4)
    # and the paper's 350 N gives MODEL.md §5's top speed of about 1.43 m/s
    s = run_open_loop(girona, VehicleState(), 350.0, 0.0, 0.0, 0.0, 60.0)
    assert s.u_r_m_s == pytest.approx(1.43, abs=0.005)


def test_constant_rate_turn_matches_the_yaw_balance(girona) -> None:
    # still water, tau_N = N_r r + N_rr r^2 at steady state
    tau = 50.0
    expected = (-20.0 + math.sqrt(20.0**2 + 4 * 100.0 * tau)) / (2 * 100.0)
    s = run_open_loop(girona, VehicleState(), 0.0, tau, 0.0, 0.0, 30.0)
    assert s.r_rad_s == pytest.approx(expected, rel=1e-6)
    assert (s.u_r_m_s, s.v_r_m_s) == (0.0, 0.0)


def test_inputs_are_saturated(girona) -> None:
    s = run_open_loop(girona, VehicleState(), 1e6, 0.0, 0.0, 0.0, 60.0)
    assert s.u_r_m_s == pytest.approx(1.43, abs=0.005)


def test_sway_yaw_coupling_uses_the_2x2_inverse() -> None:
    vp = VehicleParams(
        m11=185, m22=290, m33=65, m23=20, x_u=30, x_uu=150, y_v=40, y_vv=400,
        n_r=20, n_rr=100, tau_x_max_n=350, tau_n_max_nm=350,
    )  # fmt: skip
    u, v, r, tn = 1.0, 0.2, 0.3, 40.0
    _, _, _, _, v_dot, r_dot = derivatives(vp, 0.0, u, v, r, 0.0, tn, 0.0, 0.0)
    # M nu_r' = tau - C nu_r - D nu_r, rows 2 and 3 (MODEL.md §2)
    c13 = -(vp.m22 * v + vp.m23 * r)
    c23 = vp.m11 * u
    rhs_y = -c23 * r - (40 + 400 * v) * v
    rhs_n = tn + c13 * u + c23 * v - (20 + 100 * r) * r
    assert vp.m22 * v_dot + vp.m23 * r_dot == pytest.approx(rhs_y)
    assert vp.m23 * v_dot + vp.m33 * r_dot == pytest.approx(rhs_n)


def test_singular_mass_matrix_is_refused(girona) -> None:
    with pytest.raises(ValueError, match="m23"):
        dataclasses.replace(girona, m23=1000.0)


def test_rk4_is_fourth_order(girona) -> None:
    s0 = VehicleState(0, 0, 0, 0.5, 0.3, 0.8)
    ref = run_open_loop(girona, s0, 100.0, 20.0, 0.3, 0.2, 2.0, h=0.0005)
    err = []
    for h in (0.02, 0.01):
        s = run_open_loop(girona, s0, 100.0, 20.0, 0.3, 0.2, 2.0, h=h)
        err.append(math.hypot(s.north_m - ref.north_m, s.east_m - ref.east_m))
    assert err[0] / err[1] > 10.0  # 2^4 = 16 in theory


def test_surge_law_gives_first_order_ground_surge_tracking(girona) -> None:
    # MODEL.md §4: u' = (k_1 + k_u) (u_d - u) with u = u_r + u_c, unsaturated
    g = AutopilotGains()
    cn, ce = 0.3, -0.2
    s = VehicleState(0, 0, 0.4, 0.6, 0.1, 0.2)
    u_d = 0.82  # ground surge is 0.798 m/s here: a small error, unsaturated
    tx, tn = autopilot_tau(girona, g, s, AutopilotCommand(u_d, 0.4), cn, ce)
    assert abs(tx) < girona.tau_x_max_n
    d = derivatives(girona, s.yaw_rad, s.u_r_m_s, s.v_r_m_s, s.r_rad_s, tx, tn, cn, ce)
    u_c = cn * math.cos(s.yaw_rad) + ce * math.sin(s.yaw_rad)
    v_c = -cn * math.sin(s.yaw_rad) + ce * math.cos(s.yaw_rad)
    u_dot = d[3] + s.r_rad_s * v_c  # u_c' = r v_c (MODEL.md §2)
    assert u_dot == pytest.approx((g.k_1 + g.k_u) * (u_d - (s.u_r_m_s + u_c)))


def test_paper_yaw_law_cancels_the_model_and_has_the_papers_poles(girona) -> None:
    g = AutopilotGains(yaw_mode=YawMode.PAPER)
    assert (g.k_heading, g.k_rate) == (3147.0, 146.0)
    # e'' + K_r e' + K_e e = 0: poles near -26 and -120 1/s (MODEL.md §2)
    disc = math.sqrt(g.k_rate**2 - 4 * g.k_heading)
    poles = sorted(((-g.k_rate - disc) / 2, (-g.k_rate + disc) / 2))
    assert poles == pytest.approx([-119.7, -26.3], abs=0.1)
    s = VehicleState(0, 0, 0.0, 1.0, 0.2, 0.01)
    e = 1e-5  # small enough not to saturate
    tx, tn = autopilot_tau(girona, g, s, AutopilotCommand(1.0, e), 0.0, 0.0)
    r_dot = derivatives(girona, 0.0, 1.0, 0.2, 0.01, tx, tn, 0.0, 0.0)[5]
    assert r_dot == pytest.approx(g.k_heading * e - g.k_rate * 0.01)


def test_shaped_yaw_law_is_the_papers_near_zero_error(girona) -> None:
    g = AutopilotGains()  # shaped, no rate-gain bound
    assert g.yaw_mode is YawMode.SHAPED and g.k_rate_shaped == g.k_rate
    s = VehicleState(0, 0, 0.0, 1.0, 0.2, 0.001)
    e = 1e-6  # inside the linear zone of the square-root reference
    tx, tn = autopilot_tau(girona, g, s, AutopilotCommand(1.0, e), 0.0, 0.0)
    r_dot = derivatives(girona, 0.0, 1.0, 0.2, 0.001, tx, tn, 0.0, 0.0)[5]
    assert r_dot == pytest.approx(g.k_heading * e - g.k_rate * 0.001)
    bounded = AutopilotGains(yaw_rate_gain_max_per_s=40.0)
    assert bounded.k_rate_shaped == 40.0


@pytest.mark.parametrize("bad", [0.0, -5.0, math.nan, math.inf])
def test_rate_gain_bound_is_validated(bad: float) -> None:
    with pytest.raises(ValueError, match="yaw_rate_gain_max_per_s must be a finite number > 0"):
        AutopilotGains(yaw_rate_gain_max_per_s=bad)


def test_sqrt_controller_is_continuous_at_the_knee() -> None:
    p, a = 21.5, 2.0
    knee = a / p**2
    assert sqrt_controller(knee * (1 + 1e-9), p, a) == pytest.approx(p * knee, rel=1e-6)
    assert sqrt_controller(-knee * (1 + 1e-9), p, a) == pytest.approx(-p * knee, rel=1e-6)
    assert sqrt_controller(1.0, p, a) == pytest.approx(math.sqrt(2 * a * (1 - knee / 2)))


def test_no_thrust_command_gives_zero_inputs(girona) -> None:
    s = VehicleState(0, 0, 0, 1, 0, 0)
    assert autopilot_tau(girona, AutopilotGains(), s, AutopilotCommand(thrust=False), 1, 1) == (
        0.0,
        0.0,
    )


GAINS = {
    "shaped": AutopilotGains(),
    "paper": AutopilotGains(yaw_mode=YawMode.PAPER),
    "shaped, K_r <= 40": AutopilotGains(yaw_rate_gain_max_per_s=40.0),
}


@given(
    gains=st.sampled_from(sorted(GAINS)),
    tau_n_max=st.sampled_from([350.0, 70.0]),
    state=st.tuples(
        st.floats(-4.0, 4.0), st.floats(-2.0, 2.0), st.floats(-1.0, 1.0), st.floats(-2.0, 2.0)
    ),
    command=st.tuples(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(-4.0, 4.0)),
    current=st.tuples(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5)),
    thrust=st.booleans(),
)
def test_the_plants_stage_is_the_inner_loops_then_the_dynamics(
    girona, gains, tau_n_max, state, command, current, thrust
) -> None:
    # The plant's fused RK4 stage (constants bound once, shared terms computed once) gives
    # the numbers of autopilot.inner_loops followed by vehicle.derivatives, to rounding.
    vp = dataclasses.replace(girona, tau_n_max_nm=tau_n_max)
    g = GAINS[gains]
    y, u, v, r = state
    vn, ve, yaw_cmd = command
    cn, ce = current
    if thrust:
        surge = vn * math.cos(y) + ve * math.sin(y)
        tx, tn = inner_loops(vp, g, y, u, v, r, surge, yaw_cmd, cn, ce)
    else:
        tx = tn = 0.0
    expected = (*derivatives(vp, y, u, v, r, tx, tn, cn, ce), tx, tn)
    got = closed_loop_stage(vp, g)(y, u, v, r, thrust, vn - cn, ve - ce, yaw_cmd, cn, ce)
    assert got == pytest.approx(expected, rel=1e-12, abs=1e-9)


@given(
    m23=st.sampled_from([0.0, 12.0]),
    state=st.tuples(
        st.floats(-4.0, 4.0),
        st.floats(-2.0, 2.0),
        st.floats(-1.0, 1.0),
        st.floats(-2.0, 2.0),
        st.sampled_from([0.0, 0.001, 3.0]),
        st.floats(-0.6, 0.6),
    ),
    forces=st.tuples(st.floats(-500, 500), st.floats(-500, 500), st.floats(-200, 200)),
    current=st.tuples(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5)),
    h=st.sampled_from([0.0025, 1 / 1200, 0.01]),
)
def test_the_forced_step_is_rk4_step_with_its_constants_bound(
    girona, m23, state, forces, current, h
) -> None:
    # vehicle.forced_step (ArduPilot's JSON physics) gives rk4_step's numbers, to rounding,
    # and the rates it returns are `derivatives` and `heave_accel` at the new state
    vp = dataclasses.replace(girona, m23=m23)
    y, u, v, r, z, w = state
    tx, tn, tz = forces
    cn, ce = current
    s0 = VehicleState(10.0, -5.0, y, u, v, r, z, w)
    want = rk4_step(vp, s0, tx, tn, cn, ce, h, tz)
    dn, de, *rest = forced_step(vp)(y, u, v, r, z, w, tx, tn, tz, cn, ce, h)
    got = (10.0 + dn, -5.0 + de, *rest[:6])
    assert got == pytest.approx(
        (want.north_m, want.east_m, want.yaw_rad, want.u_r_m_s, want.v_r_m_s, want.r_rad_s,
         want.down_m, want.w_m_s),
        rel=1e-12, abs=1e-12,
    )  # fmt: skip
    sat = (max(-350.0, min(350.0, tx)), max(-350.0, min(350.0, tn)))
    d = derivatives(vp, want.yaw_rad, want.u_r_m_s, want.v_r_m_s, want.r_rad_s, *sat, cn, ce)
    dw = heave_accel(vp, want.w_m_s, max(-150.0, min(150.0, tz)))
    if want.down_m <= 0.0 and want.w_m_s <= 0.0 and dw < 0.0:
        dw = 0.0
    assert rest[6:] == pytest.approx((d[3], d[4], dw), rel=1e-12, abs=1e-12)

"""The simulated vehicle with its autopilot: one physics step of the closed inner loop.

The autopilot's inner loops run far faster than the physics step on a real vehicle
(ArduSub: 400 Hz), and the paper's yaw loop has a pole near -120 1/s: holding its torque
over a 10 ms step makes the rate loop alternate step to step (K_r h = 1.46). So the inner
loops are modelled as continuous and evaluated in every RK4 stage (MODEL.md §2: RK4 at
h <= 0.01 s); the setpoint and the current are held over the step.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from companion.core.angles import ssa
from companion.core.depth import DEFAULT_SPEED_DOWN_M_S, DEFAULT_SPEED_UP_M_S
from sim_bridge.sim.autopilot import AutopilotGains, YawMode, heave_tau, sqrt_controller
from sim_bridge.sim.vehicle import (
    VehicleParams,
    VehicleState,
    heave_accel,
    heave_rk4_step,
    saturate,
    surface_limit,
)


@dataclass(slots=True)  # not frozen: VehicleState's PERFORMANCE_NOTE (one per guidance step)
class Setpoint:
    """A velocity + yaw setpoint as SET_POSITION_TARGET_LOCAL_NED carries it (LOCAL_NED).

    The underactuated vehicle reads it as: surge target = body-x component of the
    commanded ground velocity at the current heading, heading target = yaw
    (MAVLINK.md "Setpoints"). `thrust = False` means no horizontal thrust.

    Depth (docs/MODEL.md §10): with `heave` the autopilot's depth loop holds `depth_m` (m, down)
    with the feed-forward `vel_down_m_s` (m/s, down) at vertical speeds up to `speed_up_m_s`
    / `speed_down_m_s`; without it the vertical thrusters are idle (the vehicle floats up).
    `NO_THRUST`: no thrust at all.
    """

    vel_north_m_s: float = 0.0
    vel_east_m_s: float = 0.0
    yaw_rad: float = 0.0
    thrust: bool = True
    heave: bool = False
    depth_m: float = 0.0
    vel_down_m_s: float = 0.0
    speed_up_m_s: float = DEFAULT_SPEED_UP_M_S
    speed_down_m_s: float = DEFAULT_SPEED_DOWN_M_S

    def surge_at(self, yaw_rad: float) -> float:
        return self.vel_north_m_s * math.cos(yaw_rad) + self.vel_east_m_s * math.sin(yaw_rad)


NO_THRUST = Setpoint(thrust=False)


class Plant:
    """The vehicle under its inner loops for one (vehicle, gains) pair, built once per run:
    `step` advances it by one physics step (the hot path of every run; `plant_step` is the
    same for a single step).

    PERFORMANCE_NOTE: an offline run spends most of its time in the four RK4 stages of
    every step, so `closed_loop_stage` binds the constants of `inner_loops` and
    `derivatives` (gains, mass terms, the shaped yaw's slope and deceleration) once and
    shares the terms both compute (the heading's cos/sin, the damping and Coriolis terms).
    It computes what the two do, to rounding (`tests/test_vehicle.py` checks).
    """

    __slots__ = ("_stage", "gains", "vehicle")

    def __init__(self, vp: VehicleParams, g: AutopilotGains) -> None:
        self.vehicle = vp
        self.gains = g
        self._stage = closed_loop_stage(vp, g)

    def step(
        self,
        s: VehicleState,
        sp: Setpoint,
        current_north_m_s: float,
        current_east_m_s: float,
        dt_s: float,
    ) -> tuple[VehicleState, float, float]:
        """Advance the vehicle and its inner loops by dt_s with RK4.

        Returns the new state and (tau_X, tau_N) at the step's start, for logging. The heave
        is decoupled (docs/MODEL.md §10) and integrated by its own RK4 over the same step; at
        rest at the surface with nothing pushing it down it is not integrated at all (the
        horizontal step costs what it did in 3 DOF).
        """
        stage = self._stage
        cn = current_north_m_s
        ce = current_east_m_s
        thrust = sp.thrust
        # the setpoint's velocity relative to the water (its ground velocity minus the current)
        rel_n = sp.vel_north_m_s - cn
        rel_e = sp.vel_east_m_s - ce
        yaw_cmd = sp.yaw_rad
        n0, e0, y0, u0, v0, r0 = s.north_m, s.east_m, s.yaw_rad, s.u_r_m_s, s.v_r_m_s, s.r_rad_s
        h = dt_s
        hh = 0.5 * h
        # (N', E', psi', u_r', v_r', r') of each stage; the inner loops' torques of the first
        # are the step's, for logging
        dn1, de1, dy1, du1, dv1, dr1, tau_x0, tau_n0 = stage(
            y0, u0, v0, r0, thrust, rel_n, rel_e, yaw_cmd, cn, ce
        )
        dn2, de2, dy2, du2, dv2, dr2, _, _ = stage(
            y0 + hh * dy1, u0 + hh * du1, v0 + hh * dv1, r0 + hh * dr1,
            thrust, rel_n, rel_e, yaw_cmd, cn, ce,
        )  # fmt: skip
        dn3, de3, dy3, du3, dv3, dr3, _, _ = stage(
            y0 + hh * dy2, u0 + hh * du2, v0 + hh * dv2, r0 + hh * dr2,
            thrust, rel_n, rel_e, yaw_cmd, cn, ce,
        )  # fmt: skip
        dn4, de4, dy4, du4, dv4, dr4, _, _ = stage(
            y0 + h * dy3, u0 + h * du3, v0 + h * dv3, r0 + h * dr3,
            thrust, rel_n, rel_e, yaw_cmd, cn, ce,
        )  # fmt: skip
        w = h / 6.0
        north = n0 + w * (dn1 + 2.0 * (dn2 + dn3) + dn4)
        east = e0 + w * (de1 + 2.0 * (de2 + de3) + de4)
        yaw = ssa(y0 + w * (dy1 + 2.0 * (dy2 + dy3) + dy4))
        u_r = u0 + w * (du1 + 2.0 * (du2 + du3) + du4)
        v_r = v0 + w * (dv1 + 2.0 * (dv2 + dv3) + dv4)
        r = r0 + w * (dr1 + 2.0 * (dr2 + dr3) + dr4)
        z0 = s.down_m
        wz0 = s.w_m_s
        heave = sp.heave
        if z0 <= 0.0 and wz0 <= 0.0 and not (heave and (sp.depth_m > 0.0 or sp.vel_down_m_s > 0.0)):
            # At rest at the surface and nothing pushes it down (idle thrusters and the
            # buoyancy, or a depth loop whose w_ref <= 0): it stays there, nothing to integrate.
            return VehicleState(north, east, yaw, u_r, v_r, r), tau_x0, tau_n0
        vp = self.vehicle
        if heave:
            g = self.gains
            depth_t = sp.depth_m
            ff = sp.vel_down_m_s
            up = sp.speed_up_m_s
            dn = sp.speed_down_m_s
            t1 = heave_tau(vp, g, z0, wz0, depth_t, ff, up, dn)
            a1 = heave_accel(vp, wz0, t1)
            z2 = z0 + hh * wz0
            wz2 = wz0 + hh * a1
            a2 = heave_accel(vp, wz2, heave_tau(vp, g, z2, wz2, depth_t, ff, up, dn))
            z3 = z0 + hh * wz2
            wz3 = wz0 + hh * a2
            a3 = heave_accel(vp, wz3, heave_tau(vp, g, z3, wz3, depth_t, ff, up, dn))
            z4 = z0 + h * wz3
            wz4 = wz0 + h * a3
            a4 = heave_accel(vp, wz4, heave_tau(vp, g, z4, wz4, depth_t, ff, up, dn))
            z1, wz1 = surface_limit(
                z0 + w * (wz0 + 2.0 * wz2 + 2.0 * wz3 + wz4),
                wz0 + w * (a1 + 2.0 * a2 + 2.0 * a3 + a4),
            )
        else:
            z1, wz1 = heave_rk4_step(vp, z0, wz0, 0.0, h)
        return VehicleState(north, east, yaw, u_r, v_r, r, z1, wz1), tau_x0, tau_n0


def plant_step(
    vp: VehicleParams,
    g: AutopilotGains,
    s: VehicleState,
    sp: Setpoint,
    current_north_m_s: float,
    current_east_m_s: float,
    dt_s: float,
) -> tuple[VehicleState, float, float]:
    """`Plant.step` for a single step (run loops build the `Plant` once)."""
    return Plant(vp, g).step(s, sp, current_north_m_s, current_east_m_s, dt_s)


#: (psi, u_r, v_r, r, thrust, the setpoint's velocity relative to the water north and east
#: (its ground velocity minus the current), yaw_cmd, current_north, current_east)
#: -> (N', E', psi', u_r', v_r', r', tau_X, tau_N)
StageFn = Callable[
    [float, float, float, float, bool, float, float, float, float, float],
    tuple[float, float, float, float, float, float, float, float],
]


def closed_loop_stage(vp: VehicleParams, g: AutopilotGains) -> StageFn:
    """The right-hand side of one RK4 stage: the inner loops' (tau_X, tau_N) for the held
    setpoint at this state (`autopilot.inner_loops`, MODEL.md §4; surge target = the
    setpoint's body-x component at this heading), then the state derivative with them
    (`vehicle.derivatives`, MODEL.md §2). `thrust` False: no thrust at all.

    The same formulas as those two functions, to rounding: the constants bound here once, the
    heading's cos/sin and the model terms (C + D) nu_r computed once for both.
    """
    m11, m22, m23, m33 = vp.m11, vp.m22, vp.m23, vp.m33
    x_u, x_uu, y_v, y_vv, n_r, n_rr = vp.x_u, vp.x_uu, vp.y_v, vp.y_vv, vp.n_r, vp.n_rr
    tau_x_max, tau_n_max = vp.tau_x_max_n, vp.tau_n_max_nm
    det = vp.det_sway_yaw
    # the inverse of M's sway-yaw block [[m22, m23], [m23, m33]] (MODEL.md §2)
    i22, i23, i33 = m33 / det, -m23 / det, m22 / det
    # r' = r'_cmd needs rhs_n = (r'_cmd - i23 rhs_y) / i33: the yaw inertia the loop sees
    # and the sway row's share (autopilot.inner_loops)
    yaw_inertia = det / m22
    sway_share = m23 / m22
    paper_yaw = g.yaw_mode is YawMode.PAPER
    k_heading = g.k_heading
    k_rate = g.k_rate
    k_rate_shaped = g.k_rate_shaped
    ref_slope = g.k_heading / k_rate  # sqrt_controller's linear slope (autopilot docstring)
    yaw_accel = g.yaw_accel_fraction * vp.tau_n_max_nm / vp.m33
    k_surge = g.k_1 + g.k_u
    cos = math.cos
    sin = math.sin

    def stage(
        y: float,
        u: float,
        v: float,
        r: float,
        thrust: bool,
        rel_n: float,
        rel_e: float,
        yaw_cmd: float,
        cn: float,
        ce: float,
    ) -> tuple[float, float, float, float, float, float, float, float]:
        cos_yaw = cos(y)
        sin_yaw = sin(y)
        d11 = x_u + x_uu * abs(u)
        d22 = y_v + y_vv * abs(v)
        d33 = n_r + n_rr * abs(r)
        c13 = -(m22 * v + m23 * r)
        c23 = m11 * u
        # (C + D) nu_r by rows (MODEL.md §2): the inner loops cancel it, the dynamics subtract it
        bias_x = c13 * r + d11 * u
        bias_y = c23 * r + d22 * v
        bias_n = d33 * r - c13 * u - c23 * v
        if thrust:
            # inner_loops: the yaw law, then the model cancellation for r' = r_dot_cmd (with
            # rhs_y = -bias_y) and the surge law (autopilot docstring)
            v_c = ce * cos_yaw - cn * sin_yaw
            psi_t = ssa(yaw_cmd - y)
            if paper_yaw:
                r_dot_cmd = k_heading * psi_t - k_rate * r
            else:
                r_dot_cmd = k_rate_shaped * (sqrt_controller(psi_t, ref_slope, yaw_accel) - r)
            tn = saturate(yaw_inertia * r_dot_cmd - sway_share * bias_y + bias_n, tau_n_max)
            # u_d - (u_r + u_c): the body-x part of the setpoint relative to the water, less u_r
            u_t = rel_n * cos_yaw + rel_e * sin_yaw - u
            tx = saturate(bias_x + m11 * (k_surge * u_t - r * v_c), tau_x_max)
        else:
            tx = tn = 0.0
        # derivatives: M nu_r' = tau - (C + D) nu_r (no sway force: rhs_y = -bias_y), the
        # sway-yaw pair through the 2x2 inverse
        rhs_n = tn - bias_n
        return (
            u * cos_yaw - v * sin_yaw + cn,
            u * sin_yaw + v * cos_yaw + ce,
            r,
            (tx - bias_x) / m11,
            i23 * rhs_n - i22 * bias_y,
            i33 * rhs_n - i23 * bias_y,
            tx,
            tn,
        )

    return stage

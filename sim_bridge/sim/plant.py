"""The simulated vehicle with its autopilot: one physics step of the closed inner loop.

The autopilot's inner loops run far faster than the physics step on a real vehicle
(ArduSub: 400 Hz), and the paper's yaw loop has a pole near -120 1/s: holding its torque
over a 10 ms step makes the rate loop alternate step to step (K_r h = 1.46). So the inner
loops are modelled as continuous and evaluated in every RK4 stage (MODEL.md §2: RK4 at
h <= 0.01 s); the setpoint and the current are held over the step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.core.angles import ssa
from companion.core.depth import DEFAULT_SPEED_DOWN_M_S, DEFAULT_SPEED_UP_M_S
from sim_bridge.sim.autopilot import AutopilotGains, heave_tau, inner_loops
from sim_bridge.sim.vehicle import (
    VehicleParams,
    VehicleState,
    derivatives,
    heave_accel,
    heave_rk4_step,
    surface_limit,
)


@dataclass(frozen=True, slots=True)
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


def plant_step(
    vp: VehicleParams,
    g: AutopilotGains,
    s: VehicleState,
    sp: Setpoint,
    current_north_m_s: float,
    current_east_m_s: float,
    dt_s: float,
) -> tuple[VehicleState, float, float]:
    """Advance the vehicle and its inner loops by dt_s with RK4.

    Returns the new state and (tau_X, tau_N) at the step's start, for logging. The heave is
    decoupled (docs/MODEL.md §10) and integrated by its own RK4 over the same step; at rest at
    the surface with nothing pushing it down it is not integrated at all (the horizontal
    step costs what it did in 3 DOF).
    """
    cn = current_north_m_s
    ce = current_east_m_s
    thrust = sp.thrust
    vn = sp.vel_north_m_s
    ve = sp.vel_east_m_s
    yaw_cmd = sp.yaw_rad

    def stage(
        y: float, u: float, v: float, r: float
    ) -> tuple[tuple[float, float, float, float, float, float], float, float]:
        if thrust:
            surge = vn * math.cos(y) + ve * math.sin(y)
            tx, tn = inner_loops(vp, g, y, u, v, r, surge, yaw_cmd, cn, ce)
        else:
            tx = tn = 0.0
        return derivatives(vp, y, u, v, r, tx, tn, cn, ce), tx, tn

    n0, e0, y0, u0, v0, r0 = s.north_m, s.east_m, s.yaw_rad, s.u_r_m_s, s.v_r_m_s, s.r_rad_s
    h = dt_s
    hh = 0.5 * h
    k1, tau_x0, tau_n0 = stage(y0, u0, v0, r0)
    k2 = stage(y0 + hh * k1[2], u0 + hh * k1[3], v0 + hh * k1[4], r0 + hh * k1[5])[0]
    k3 = stage(y0 + hh * k2[2], u0 + hh * k2[3], v0 + hh * k2[4], r0 + hh * k2[5])[0]
    k4 = stage(y0 + h * k3[2], u0 + h * k3[3], v0 + h * k3[4], r0 + h * k3[5])[0]
    w = h / 6.0
    north = n0 + w * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
    east = e0 + w * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
    yaw = ssa(y0 + w * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]))
    u_r = u0 + w * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])
    v_r = v0 + w * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4])
    r = r0 + w * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5])
    z0 = s.down_m
    wz0 = s.w_m_s
    if z0 <= 0.0 and wz0 <= 0.0 and not (sp.heave and (sp.depth_m > 0.0 or sp.vel_down_m_s > 0.0)):
        # At rest at the surface and nothing pushes it down (idle thrusters and the
        # buoyancy, or a depth loop whose w_ref <= 0): it stays there, nothing to integrate.
        return VehicleState(north, east, yaw, u_r, v_r, r), tau_x0, tau_n0
    if sp.heave:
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

"""What the vehicle's IMU measures, from its state and the forces on it (docs/MODEL.md §13.3).
Pure.

The model has no roll or pitch (MODEL.md §2, §10: the Girona 500 keeps both near zero), so
the body axes are the heading's axes, level. The ground velocity is R(psi) nu_r + V_c
(MODEL.md §2) plus the heave w, so its rate in body axes is

    a_x = u_r' - r v_r + (R^T V_c')_x        a_y = v_r' + r u_r + (R^T V_c')_y        a_z = w'

(nu_r' from `vehicle.derivatives` with the forces held, w' from `vehicle.heave_accel`, zero
at the surface when it pushes up: the surface holds the vehicle). The accelerometer measures
the specific force f = a - g (g = (0, 0, g) in NED and in the level body axes): (0, 0, -g)
at rest, (0, r u, -g) in a steady turn (the centripetal acceleration, towards the turn's
centre). The gyro measures (0, 0, r).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

from sim_bridge.sim.vehicle import VehicleParams, VehicleState, derivatives, heave_accel

#: Standard gravity, as ArduPilot's GRAVITY_MSS [m/s^2].
GRAVITY_M_S2: Final = 9.80665


@dataclass(slots=True)  # not frozen: PERFORMANCE_NOTE
class ImuReading:
    """Body axes (x ahead, y to starboard, z down).

    PERFORMANCE_NOTE: a plain slots dataclass, one per frame (STYLE.md practice 2)."""

    gyro_rad_s: tuple[float, float, float]
    specific_force_m_s2: tuple[float, float, float]


def imu_reading(
    vp: VehicleParams,
    s: VehicleState,
    *,
    tau_x_n: float,
    tau_n_nm: float,
    tau_z_n: float,
    current_ned_m_s: tuple[float, float],
    current_rate_ned_m_s2: tuple[float, float] = (0.0, 0.0),
) -> ImuReading:
    """The IMU's rates and specific force at state `s` under these forces (module docstring).

    The forces are saturated as the dynamics saturate them (`vehicle.rk4_step`)."""
    tx = max(-vp.tau_x_max_n, min(vp.tau_x_max_n, tau_x_n))
    tn = max(-vp.tau_n_max_nm, min(vp.tau_n_max_nm, tau_n_nm))
    tz = max(-vp.tau_z_max_n, min(vp.tau_z_max_n, tau_z_n))
    cn, ce = current_ned_m_s
    _, _, _, u_dot, v_dot, _ = derivatives(
        vp, s.yaw_rad, s.u_r_m_s, s.v_r_m_s, s.r_rad_s, tx, tn, cn, ce
    )
    w_dot = heave_accel(vp, s.w_m_s, tz)
    if s.down_m <= 0.0 and s.w_m_s <= 0.0 and w_dot < 0.0:
        w_dot = 0.0  # at the surface, pushed up: the surface holds it
    return ImuReading(
        (0.0, 0.0, s.r_rad_s),
        specific_force(
            s.yaw_rad, s.u_r_m_s, s.v_r_m_s, s.r_rad_s, u_dot, v_dot, w_dot, current_rate_ned_m_s2
        ),
    )


def specific_force(
    yaw_rad: float,
    u_r: float,
    v_r: float,
    r: float,
    u_r_dot: float,
    v_r_dot: float,
    w_dot: float,
    current_rate_ned_m_s2: tuple[float, float] = (0.0, 0.0),
) -> tuple[float, float, float]:
    """f = a - g in the level body axes, from the state's rates (module docstring)."""
    dcn, dce = current_rate_ned_m_s2
    c = math.cos(yaw_rad)
    sn = math.sin(yaw_rad)
    return (
        u_r_dot - r * v_r + dcn * c + dce * sn,
        v_r_dot + r * u_r - dcn * sn + dce * c,
        w_dot - GRAVITY_M_S2,
    )


def ground_velocity_ned(
    s: VehicleState, current_ned_m_s: tuple[float, float]
) -> tuple[float, float, float]:
    """(north, east, down) velocity over ground (MODEL.md §2: R(psi) nu_r + V_c, and w)."""
    c = math.cos(s.yaw_rad)
    sn = math.sin(s.yaw_rad)
    return (
        s.u_r_m_s * c - s.v_r_m_s * sn + current_ned_m_s[0],
        s.u_r_m_s * sn + s.v_r_m_s * c + current_ned_m_s[1],
        s.w_m_s,
    )

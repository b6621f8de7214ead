"""The crab angle beta = chi - psi the heading command subtracts: measured, or from the current.

References
----------
- The paper's (32): the crab angle measured from the ground velocity at the vehicle's heading;
  MODEL.md §3 for its low-pass filter and its ramp at low speed.
- MODEL.md §8, (C2)-(C3): the crab angle of the current triangle, from the estimated current
  and the desired course, which does not depend on the instantaneous heading.

Two stages of `companion.core.guidance.guidance_step`, pure functions of their inputs.
"""

from __future__ import annotations

import math

from companion.core.angles import ssa
from companion.core.guidance_params import GuidanceParams


def measured_crab(
    p: GuidanceParams,
    beta_f_prev_rad: float,
    sway_f_prev_m_s: float,
    first: bool,
    elapsed_s: float,
    yaw_rad: float,
    vel_north_m_s: float,
    vel_east_m_s: float,
    yaw_prev_rad: float = 0.0,
) -> tuple[float, float]:
    """The low-pass filtered crab angle (32) and ground sway at this sample.

    Positional, for the guidance step's hot path. `first`: the sample initialises the
    filters; `elapsed_s`: time since the previous sample (>= 0), taken whole (exact for
    any dt: after a long gap the filters forget stale data). With
    `p.sideslip_turn_rate_rad_s` (None: the paper's filter), a sample taken while the
    heading turns at r (from `yaw_prev_rad`, the previous sample's) counts
    1 / (1 + (r / sideslip_turn_rate_rad_s)^2): (32) is the crab of a steady course, and in
    a turn the ground velocity lags the bow, so beta = chi - psi then reads the turn, not
    the current (MODEL.md §13.7).

    Returns (beta_f rad, sway_f m/s).
    """
    # Ground velocity in body axes (MODEL.md §1): u, v over ground.
    cos_yaw = math.cos(yaw_rad)
    sin_yaw = math.sin(yaw_rad)
    u_ground = vel_north_m_s * cos_yaw + vel_east_m_s * sin_yaw
    v_ground = -vel_north_m_s * sin_yaw + vel_east_m_s * cos_yaw

    # Paper (32); 0 below the minimum ground speed (beta undefined at rest), ramped in
    # linearly up to twice that speed so that the command has no step there. With the
    # vehicle pushed backwards over ground (a current from ahead stronger than it),
    # atan2(v, u) would approach +-pi and turn the bow around; atan2(v, |u|) keeps the crab
    # in [-pi/2, pi/2] and continuous through u = 0.
    ground_speed = math.hypot(u_ground, v_ground)
    v_min = p.sideslip_min_speed_m_s
    if ground_speed <= v_min:
        beta = 0.0
    else:
        beta = math.atan2(v_ground, abs(u_ground))
        if ground_speed < 2.0 * v_min:
            beta *= (ground_speed - v_min) / v_min
    # First-order low-pass, updated on the circle with ssa (MODEL.md §3); exact for ZOH
    # input, stable for any dt. The first sample initialises the filter, at 0 within the
    # ramp: at a few cm/s over ground (a vehicle held still) the direction of the ground
    # velocity off the bow is noise, and a start at its ramped value is a crab the filter
    # then holds through the first turn (MODEL.md §13.8).
    if first:
        return (beta if ground_speed >= 2.0 * v_min else 0.0), v_ground
    rate_scale = p.sideslip_turn_rate_rad_s
    if rate_scale is not None and elapsed_s > 0.0:
        rate = ssa(yaw_rad - yaw_prev_rad) / elapsed_s / rate_scale
        gain = 1.0 - math.exp(-elapsed_s / (p.sideslip_tau_s * (1.0 + rate * rate)))
    else:
        gain = 1.0 - math.exp(-elapsed_s / p.sideslip_tau_s)
    return (
        ssa(beta_f_prev_rad + gain * ssa(beta - beta_f_prev_rad)),
        sway_f_prev_m_s + gain * (v_ground - sway_f_prev_m_s),
    )


def crab_for_course(
    p: GuidanceParams, course_rad: float, speed_m_s: float, cur_n: float, cur_e: float
) -> float:
    """The crab angle of `current_triangle` (rad)."""
    return current_triangle(p, course_rad, speed_m_s, cur_n, cur_e)[0]


def current_triangle(
    p: GuidanceParams, course_rad: float, speed_m_s: float, cur_n: float, cur_e: float
) -> tuple[float, float]:
    """(C2)-(C3): the crab angle beta = chi - psi that makes good the course chi_d at the
    desired ground speed in the estimated current (the current triangle).

    With c_par, c_perp the current along and across the course, the water velocity needed
    is (U_d - c_par, -c_perp) in course axes, so beta = atan2(c_perp, U_d - c_par). Its
    along-course part is floored at the steerage speed (a current along the course stronger
    than U_d), and when the vehicle's top speed through the water W cannot give it, the
    along-course part is what W leaves after cancelling c_perp: the crab that still holds
    the course, at a lower ground speed.

    Returns (beta rad, the ground speed along the course this gives, a + c_par, m/s).
    """
    cos_c = math.cos(course_rad)
    sin_c = math.sin(course_rad)
    c_par = cur_n * cos_c + cur_e * sin_c
    c_perp = -cur_n * sin_c + cur_e * cos_c
    floor = min(p.steerage_speed_m_s, speed_m_s)
    along = max(speed_m_s - c_par, floor)
    w_max = p.water_speed_max_m_s
    if w_max is not None and along * along + c_perp * c_perp > w_max * w_max:
        along = max(math.sqrt(max(w_max * w_max - c_perp * c_perp, 0.0)), floor)
    return math.atan2(c_perp, along), along + c_par

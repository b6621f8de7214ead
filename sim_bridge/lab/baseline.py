"""Straightforward numpy implementations of the guidance and plant steps.

The benchmarks' baseline (issue: "a straightforward numpy implementation of the same
step, measured in the same run"): vectors and matrices as numpy arrays, the mass matrix
solved with `numpy.linalg.solve`, rotation matrices built per call. They compute the same
numbers as `companion.core.guidance.guidance_step` (law selos_continuous, sideslip on) and
`sim_bridge.sim.plant.plant_step`, which a test checks; they are not used by the product.
"""

from __future__ import annotations

import math

import numpy as np

from companion.core.guidance_params import GuidanceParams
from sim_bridge.sim.autopilot import AutopilotGains, sqrt_controller
from sim_bridge.sim.vehicle import VehicleParams


def _ssa(angle: float) -> float:
    return float((angle + np.pi) % (2 * np.pi) - np.pi) if angle != np.pi else math.pi


def _rot(psi: float) -> np.ndarray:
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s], [s, c]])


def guidance_step_numpy(
    p: GuidanceParams,
    leg_start: np.ndarray,
    leg_end: np.ndarray,
    beta_f_prev: float,
    sway_f_prev: float,
    dt: float,
    pos_ne: np.ndarray,
    yaw: float,
    vel_ne: np.ndarray,
) -> tuple[float, float, float, float, float]:
    """(heading_cmd, surge_cmd, course_cmd, beta_f, sway_f) for one leg, numpy style."""
    d = leg_end - leg_start
    alpha = float(np.arctan2(d[1], d[0]))
    e = _rot(alpha).T @ (pos_ne - leg_start)  # [along, cross]
    y = float(e[1])
    offset = abs(y) - p.r_min_m
    radius = p.r_min_m + 0.5 * (
        (p.a * abs(y) - p.r_min_m) * offset / (p.c + abs(offset)) + p.a * abs(y) - p.r_min_m
    )
    delta = float(np.sqrt(np.maximum(radius**2 - y**2, 0.0)))
    course = _ssa(alpha + float(np.arctan2(-y, delta)))
    nu = _rot(yaw).T @ vel_ne  # ground velocity in body axes
    speed = float(np.linalg.norm(nu))
    v_min = p.sideslip_min_speed_m_s
    ramp = float(np.clip((speed - v_min) / v_min, 0.0, 1.0))
    beta = ramp * float(np.arctan2(nu[1], abs(nu[0])))
    gain = 1.0 - float(np.exp(-dt / p.sideslip_tau_s))
    beta_f = _ssa(beta_f_prev + gain * _ssa(beta - beta_f_prev))
    sway_f = sway_f_prev + gain * (float(nu[1]) - sway_f_prev)
    heading = _ssa(course - beta_f)
    surge = max(
        float(np.sqrt(max(p.speed_m_s**2 - sway_f**2, 0.0))), min(p.steerage_speed_m_s, p.speed_m_s)
    )
    return heading, surge, course, beta_f, sway_f


def plant_step_numpy(
    vp: VehicleParams,
    g: AutopilotGains,
    x: np.ndarray,
    vel_cmd_ne: np.ndarray,
    yaw_cmd: float,
    current_ne: np.ndarray,
    h: float,
) -> np.ndarray:
    """One RK4 step of x = [N, E, psi, u_r, v_r, r] with the inner loops in every stage."""
    M = np.array([[vp.m11, 0.0, 0.0], [0.0, vp.m22, vp.m23], [0.0, vp.m23, vp.m33]])
    accel = g.yaw_accel_fraction * vp.tau_n_max_nm / vp.m33
    k_rate = g.k_rate_shaped

    def f(x: np.ndarray) -> np.ndarray:
        psi = x[2]
        nu_r = x[3:6]
        u_r, v_r, r = nu_r
        R = _rot(psi)
        nu_c = R.T @ current_ne
        C = np.array(
            [
                [0.0, 0.0, -(vp.m22 * v_r + vp.m23 * r)],
                [0.0, 0.0, vp.m11 * u_r],
                [vp.m22 * v_r + vp.m23 * r, -vp.m11 * u_r, 0.0],
            ]
        )
        D = np.diag(
            [
                vp.x_u + vp.x_uu * abs(u_r),
                vp.y_v + vp.y_vv * abs(v_r),
                vp.n_r + vp.n_rr * abs(r),
            ]
        )
        bias = C @ nu_r + D @ nu_r
        # inner loops: desired accelerations, then tau = M a + bias (model cancellation)
        surge_cmd = float((R.T @ vel_cmd_ne)[0])
        u_t = surge_cmd - (u_r + nu_c[0])
        a_u = (g.k_1 + g.k_u) * u_t - r * nu_c[1]
        r_ref = sqrt_controller(_ssa(yaw_cmd - psi), g.k_heading / g.k_rate, accel)
        a_r = k_rate * (r_ref - r)
        # the sway acceleration is whatever the dynamics give; solve for tau_N with it free
        tau_x = M[0, 0] * a_u + bias[0]
        # r' = a_r: from rows 2-3 of M nu' = tau - bias with tau_Y = 0
        v_dot = (-bias[1] - vp.m23 * a_r) / vp.m22
        tau_n = vp.m23 * v_dot + vp.m33 * a_r + bias[2]
        tau = np.clip(
            [tau_x, 0.0, tau_n],
            [-vp.tau_x_max_n, 0, -vp.tau_n_max_nm],
            [vp.tau_x_max_n, 0, vp.tau_n_max_nm],
        )
        nu_r_dot = np.linalg.solve(M, tau - bias)
        eta_dot = np.concatenate([R @ nu_r[:2] + current_ne, [r]])
        return np.concatenate([eta_dot, nu_r_dot])

    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    out: np.ndarray = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    out[2] = _ssa(float(out[2]))
    return out

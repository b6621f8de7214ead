"""The autopilot's inner loops the bridge emulates (MODEL.md §4).

References
----------
- The paper (34)–(39): yaw sliding-mode controller with its reference model, corrected
  in MODEL.md §4 (the model terms of (36) carry the opposite sign; only then does (37)
  hold). (40) is read as the description of the reference model, not a second filter.
- The paper (41)–(43): surge control, corrected in MODEL.md §4 (the current term is
  `-r v_c`, outside the bracket; (43)'s `u_d_dot = k_1 u_t` kept as documented extra gain).
- ArduPilot AP_Math `sqrt_controller`: the square-root shaping used by the `shaped` yaw
  mode, the boundary layer that keeps the saturated high-gain loop from limit-cycling
  with realistic yaw authority.
- ArduPilot AC_PosControl's z axis (depth P with square-root shaping, a velocity loop, the
  WPNAV_SPEED_UP / WPNAV_SPEED_DN limits): the heave loop of `heave_tau` (docs/MODEL.md §10).

The yaw law written out. With psi_t = ssa(psi_cmd - psi), (38)–(39) and s = psi_t' + lambda
psi_t, the commanded yaw acceleration of (36) is

    r'_cmd = K_e psi_t - K_r r,   K_e = k_r (k_a + lambda + k_d) + k_psi + k_d lambda,
                                  K_r = k_a + lambda + k_d,

that is r'_cmd = K_r (r_ref - r) with r_ref = (K_e / K_r) psi_t. With the paper's gains
K_e = 3147 1/s², K_r = 146 1/s: poles near -26 and -120 1/s, and a yaw moment that
saturates for any heading error above about 0.1 degree. In `paper` mode that is all.
In `shaped` mode (default) r_ref is the square-root controller of psi_t with the same
linear slope K_e / K_r near zero and a deceleration the actuator can deliver
(`yaw_accel_fraction` of tau_N_max / m33) further out, so the vehicle arrives at the
commanded heading without overshoot and the saturated loop cannot limit-cycle. Near zero
error the shaped loop is the paper's (same poles); `yaw_rate_gain_max_per_s` can bound
K_r below 146 1/s for a smoother torque (40 1/s: poles -20 +- 21.5j, 5 % overshoot).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from companion.core.angles import ssa
from sim_bridge.sim.vehicle import VehicleParams, VehicleState, saturate


class YawMode(enum.Enum):
    PAPER = "paper"  # (34)-(39) corrected, nothing else
    SHAPED = "shaped"  # the same near zero error; sqrt shaping of the rate reference


@dataclass(frozen=True, slots=True)
class AutopilotGains:
    """Inner-loop gains, paper §6 defaults (MODEL.md §4).

    | name | unit | meaning |
    |---|---|---|
    | lam | 1/s | sliding-surface bandwidth lambda, (35) |
    | k_d | 1/s | sliding gain, (36) |
    | k_r | 1/s | reference model rate gain, (38) |
    | k_a | 1/s | reference model acceleration gain, (39) |
    | k_psi | 1/s² | heading error gain, (36) |
    | k_1 | 1/s | surge reference derivative gain, (43) |
    | k_u | 1/s | surge gain, (42) |
    | yaw_mode | - | `paper` or `shaped` (see the module) |
    | yaw_accel_fraction | 1 | share of tau_N_max / m33 the shaped reference may use |
    | yaw_rate_gain_max_per_s | 1/s | bound on K_r in `shaped` mode (None: K_r itself) |
    | k_z | 1/s | depth error -> vertical velocity gain (AC_PosControl's PSC_POSZ_P = 1) |
    | k_w | 1/s | vertical velocity loop gain (w' = k_w (w_ref - w)) |
    | accel_z_m_s2 | m/s² | the depth loop's deceleration (WPNAV_ACCEL_Z = 1 m/s²) |
    """

    lam: float = 120.0
    k_d: float = 25.0
    k_r: float = 1.0
    k_a: float = 1.0
    k_psi: float = 1.0
    k_1: float = 1.0
    k_u: float = 25.0
    yaw_mode: YawMode = YawMode.SHAPED
    yaw_accel_fraction: float = 0.5
    yaw_rate_gain_max_per_s: float | None = None
    k_z: float = 1.0
    k_w: float = 5.0
    accel_z_m_s2: float = 1.0

    def __post_init__(self) -> None:
        for name in ("lam", "k_d", "k_psi", "k_u", "k_z", "k_w", "accel_z_m_s2"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        for name in ("k_r", "k_a", "k_1"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        bound = self.yaw_rate_gain_max_per_s
        if bound is not None and not (math.isfinite(bound) and bound > 0.0):
            raise ValueError(f"yaw_rate_gain_max_per_s must be a finite number > 0, got {bound!r}")
        if not (0.0 < self.yaw_accel_fraction <= 1.0):
            raise ValueError(
                f"yaw_accel_fraction must be in (0, 1], got {self.yaw_accel_fraction!r}"
            )

    @property
    def k_rate_shaped(self) -> float:
        """The rate gain of the `shaped` mode: K_r, bounded by `yaw_rate_gain_max_per_s`."""
        bound = self.yaw_rate_gain_max_per_s
        return self.k_rate if bound is None else min(self.k_rate, bound)

    @property
    def k_rate(self) -> float:
        """K_r of the module docstring (1/s)."""
        return self.k_a + self.lam + self.k_d

    @property
    def k_heading(self) -> float:
        """K_e of the module docstring (1/s²)."""
        return self.k_r * (self.k_a + self.lam + self.k_d) + self.k_psi + self.k_d * self.lam


@dataclass(frozen=True, slots=True)
class AutopilotCommand:
    """What the inner loops track.

    | field | unit | meaning |
    |---|---|---|
    | surge_m_s | m/s | desired ground surge u_d (body x, over ground) |
    | yaw_rad | rad | heading command psi_cmd |
    | thrust | bool | False: no thrust at all (disarmed, or a mode without control) |
    """

    surge_m_s: float = 0.0
    yaw_rad: float = 0.0
    thrust: bool = True


NO_THRUST = AutopilotCommand(thrust=False)


def sqrt_controller(error: float, p: float, accel_max: float) -> float:
    """ArduPilot's square-root controller: linear (slope p) near zero, then the speed
    from which `accel_max` stops at the target, sqrt(2 a (|e| - a/(2 p^2)))."""
    linear_dist = accel_max / (p * p)
    if error > linear_dist:
        return math.sqrt(2.0 * accel_max * (error - 0.5 * linear_dist))
    if error < -linear_dist:
        return -math.sqrt(2.0 * accel_max * (-error - 0.5 * linear_dist))
    return error * p


def autopilot_tau(
    vp: VehicleParams,
    g: AutopilotGains,
    s: VehicleState,
    cmd: AutopilotCommand,
    current_north_m_s: float,
    current_east_m_s: float,
) -> tuple[float, float]:
    """(tau_X N, tau_N N·m) for the command, saturated to the vehicle's limits.

    The autopilot measures the current as ground minus water-relative velocity (a DVL's
    bottom and water track give both, MODEL.md §4).
    """
    if not cmd.thrust:
        return 0.0, 0.0
    return inner_loops(
        vp,
        g,
        s.yaw_rad,
        s.u_r_m_s,
        s.v_r_m_s,
        s.r_rad_s,
        cmd.surge_m_s,
        cmd.yaw_rad,
        current_north_m_s,
        current_east_m_s,
    )


def inner_loops(
    vp: VehicleParams,
    g: AutopilotGains,
    yaw_rad: float,
    u_r: float,
    v_r: float,
    r: float,
    surge_cmd_m_s: float,
    yaw_cmd_rad: float,
    current_north_m_s: float,
    current_east_m_s: float,
) -> tuple[float, float]:
    """`autopilot_tau` on scalars (the simulator evaluates it inside every RK4 stage)."""
    cos_yaw = math.cos(yaw_rad)
    sin_yaw = math.sin(yaw_rad)
    u_c = current_north_m_s * cos_yaw + current_east_m_s * sin_yaw
    v_c = -current_north_m_s * sin_yaw + current_east_m_s * cos_yaw

    # Yaw, paper (34)-(39) with MODEL.md §4 signs.
    psi_t = ssa(yaw_cmd_rad - yaw_rad)
    k_rate = g.k_rate
    if g.yaw_mode is YawMode.PAPER:
        r_dot_cmd = g.k_heading * psi_t - k_rate * r
    else:
        accel = g.yaw_accel_fraction * vp.tau_n_max_nm / vp.m33
        r_ref = sqrt_controller(psi_t, g.k_heading / k_rate, accel)
        r_dot_cmd = g.k_rate_shaped * (r_ref - r)
    d11 = vp.x_u + vp.x_uu * abs(u_r)
    d22 = vp.y_v + vp.y_vv * abs(v_r)
    d33 = vp.n_r + vp.n_rr * abs(r)
    c13 = -(vp.m22 * v_r + vp.m23 * r)
    c23 = vp.m11 * u_r
    # Cancel the model terms of MODEL.md §2 so that r' = r_dot_cmd; with m23 != 0 the
    # sway equation's share comes through the 2x2 inverse: r' = (m22 rhs_n - m23 rhs_y)/det.
    rhs_y = -c23 * r - d22 * v_r
    rhs_n_needed = (vp.det_sway_yaw * r_dot_cmd + vp.m23 * rhs_y) / vp.m22
    tau_n = rhs_n_needed - (c13 * u_r + c23 * v_r - d33 * r)

    # Surge, paper (41)-(43) corrected: u = u_r + u_c, u_t = u_d - u, u_d' = k_1 u_t, so
    # tau_X = c13 r + d11 u_r + m11 ((k_1 + k_u) u_t - r v_c) gives u' = (k_1 + k_u) u_t.
    u_t = surge_cmd_m_s - (u_r + u_c)
    tau_x = c13 * r + d11 * u_r + vp.m11 * ((g.k_1 + g.k_u) * u_t - r * v_c)
    return saturate(tau_x, vp.tau_x_max_n), saturate(tau_n, vp.tau_n_max_nm)


def heave_tau(
    vp: VehicleParams,
    g: AutopilotGains,
    down_m: float,
    w_m_s: float,
    depth_target_m: float,
    vel_down_ff_m_s: float,
    speed_up_m_s: float,
    speed_down_m_s: float,
) -> float:
    """The vertical thrust tau_Z (N, down positive) of the depth loop, saturated.

    w_ref = w_ff + sqrt_controller(depth_target - depth, k_z, accel_z), limited to
    [-speed_up, speed_down]; tau_Z = B + d_z(w) w + m_z k_w (w_ref - w) cancels the
    buoyancy and the damping (as the surge law does, MODEL.md §4), so w' = k_w (w_ref - w)
    until the thrust saturates.
    """
    w_ref = vel_down_ff_m_s + sqrt_controller(depth_target_m - down_m, g.k_z, g.accel_z_m_s2)
    if w_ref > speed_down_m_s:
        w_ref = speed_down_m_s
    elif w_ref < -speed_up_m_s:
        w_ref = -speed_up_m_s
    d_z = vp.z_w + vp.z_ww * abs(w_m_s)
    tau_z = vp.buoyancy_n + d_z * w_m_s + vp.m_z * g.k_w * (w_ref - w_m_s)
    return saturate(tau_z, vp.tau_z_max_n)

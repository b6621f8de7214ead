"""4-DOF vehicle dynamics in an irrotational current: the horizontal 3-DOF of MODEL.md §2
and a decoupled heave (docs/MODEL.md §10).

References
----------
- Fossen (2011), Handbook of Marine Craft Hydrodynamics and Motion Control, §10.3:
  relative-velocity equations of motion, M nu_r' + C(nu_r) nu_r + D(nu_r) nu_r = tau.
- The paper (10)–(12) for the structure of M, C, D; MODEL.md §2 for the corrected
  kinematics (ground = water-relative + current, paper (3)–(4) erratum) and the 2x2
  inverse that replaces the paper's (14)–(15).

State (`VehicleState`):

| field | unit | frame | meaning |
|---|---|---|---|
| north_m, east_m | m | local NED | position |
| yaw_rad | rad | from north, clockwise | heading psi, wrapped to (-pi, pi] |
| u_r_m_s, v_r_m_s | m/s | body | velocity through the water |
| r_rad_s | rad/s | body | yaw rate |
| down_m | m | local NED | depth below the surface, >= 0 (the surface is a hard limit) |
| w_m_s | m/s | NED, down | heave velocity (no vertical current: over ground = through water) |

Inputs: tau_X (N, surge force), tau_N (N·m, yaw moment) and tau_Z (N, vertical thrust,
positive down), saturated by `VehicleParams`.

Heave (docs/MODEL.md §10): decoupled from the horizontal motion, as is usual for the Girona 500
(it keeps roll and pitch near zero by its metacentric height and has dedicated vertical
thrusters), m_z w' = tau_Z - B - (z_w + z_ww |w|) w, with B the net buoyancy (upward, > 0
for a slightly positive vehicle).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from companion.core.angles import ssa

#: The largest physics step (s): the paper's yaw gains put closed-loop poles near -25 and
#: -120 1/s, and RK4 at h = 0.04 s is unstable (MODEL.md §2).
MAX_STEP_S = 0.01


@dataclass(frozen=True, slots=True)
class VehicleParams:
    """Rigid-body + added mass, damping and input limits (MODEL.md §5 for Girona 500).

    | name | unit | meaning |
    |---|---|---|
    | m11, m22, m33, m23 | kg, kg, kg·m², kg·m | mass matrix incl. added mass, paper (10) |
    | x_u, x_uu | N·s/m, kg/m | surge damping d11 = x_u + x_uu |u_r| |
    | y_v, y_vv | N·s/m, kg/m | sway damping d22 = y_v + y_vv |v_r| |
    | n_r, n_rr | N·m·s, N·m·s² | yaw damping d33 = n_r + n_rr |r| |
    | tau_x_max_n | N | surge force limit |
    | tau_n_max_nm | N·m | yaw moment limit |
    | m_z | kg | heave mass m - Z_w' (incl. added mass) |
    | z_w, z_ww | N·s/m, kg/m | heave damping d_z = z_w + z_ww |w| |
    | tau_z_max_n | N | vertical thrust limit (both ways) |
    | buoyancy_n | N | net buoyancy B - W, upward (>= 0: the vehicle floats when idle) |

    The heave fields default to the Girona 500 estimates (sim_bridge/sim/vehicles/girona500.yaml).
    """

    m11: float
    m22: float
    m33: float
    m23: float
    x_u: float
    x_uu: float
    y_v: float
    y_vv: float
    n_r: float
    n_rr: float
    tau_x_max_n: float
    tau_n_max_nm: float
    m_z: float = 290.0
    z_w: float = 40.0
    z_ww: float = 400.0
    tau_z_max_n: float = 150.0
    buoyancy_n: float = 10.0

    def __post_init__(self) -> None:
        for name in ("m11", "m22", "m33", "tau_x_max_n", "tau_n_max_nm", "m_z", "tau_z_max_n"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        for name in ("x_u", "x_uu", "y_v", "y_vv", "n_r", "n_rr", "z_w", "z_ww", "buoyancy_n"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if self.buoyancy_n >= self.tau_z_max_n:
            raise ValueError(
                f"buoyancy_n={self.buoyancy_n!r} must be below tau_z_max_n={self.tau_z_max_n!r} "
                "(the vertical thrusters could not hold any depth)"
            )
        if not math.isfinite(self.m23) or self.det_sway_yaw <= 0.0:
            raise ValueError(
                f"m23={self.m23!r} makes the sway-yaw mass matrix singular or indefinite "
                "(need m22 m33 - m23^2 > 0)"
            )

    @property
    def det_sway_yaw(self) -> float:
        """det of the sway–yaw block of M (MODEL.md §2)."""
        return self.m22 * self.m33 - self.m23 * self.m23


@dataclass(slots=True)  # not frozen: PERFORMANCE_NOTE
class VehicleState:
    """Vehicle state (see the module's table).

    PERFORMANCE_NOTE: a plain (not frozen) slots dataclass, as the guidance's per-step
    records: one is built at every physics step, and a frozen one costs about 0.7 µs more to
    build. No function changes a state it is given; treat it as a value.
    """

    north_m: float = 0.0
    east_m: float = 0.0
    yaw_rad: float = 0.0
    u_r_m_s: float = 0.0
    v_r_m_s: float = 0.0
    r_rad_s: float = 0.0
    down_m: float = 0.0
    w_m_s: float = 0.0


def saturate(value: float, limit: float) -> float:
    """Clip `value` to [-limit, limit]."""
    return limit if value > limit else -limit if value < -limit else value


def derivatives(
    p: VehicleParams,
    yaw_rad: float,
    u_r: float,
    v_r: float,
    r: float,
    tau_x_n: float,
    tau_n_nm: float,
    current_north_m_s: float,
    current_east_m_s: float,
) -> tuple[float, float, float, float, float, float]:
    """(N', E', psi', u_r', v_r', r') of MODEL.md §2.

    Kinematics: ground velocity = R(psi) nu_r + V_c (paper (3)–(4) erratum).
    Kinetics: M nu_r' = tau - C(nu_r) nu_r - D(nu_r) nu_r with c13 = -(m22 v_r + m23 r),
    c23 = m11 u_r (paper (11)); the sway–yaw pair through the 2x2 inverse.
    """
    cos_yaw = math.cos(yaw_rad)
    sin_yaw = math.sin(yaw_rad)
    north_dot = u_r * cos_yaw - v_r * sin_yaw + current_north_m_s
    east_dot = u_r * sin_yaw + v_r * cos_yaw + current_east_m_s
    d11 = p.x_u + p.x_uu * abs(u_r)
    d22 = p.y_v + p.y_vv * abs(v_r)
    d33 = p.n_r + p.n_rr * abs(r)
    c13 = -(p.m22 * v_r + p.m23 * r)
    c23 = p.m11 * u_r
    rhs_x = tau_x_n - c13 * r - d11 * u_r
    rhs_y = -c23 * r - d22 * v_r
    rhs_n = tau_n_nm + c13 * u_r + c23 * v_r - d33 * r
    det = p.m22 * p.m33 - p.m23 * p.m23
    u_r_dot = rhs_x / p.m11
    v_r_dot = (p.m33 * rhs_y - p.m23 * rhs_n) / det
    r_dot = (p.m22 * rhs_n - p.m23 * rhs_y) / det
    return north_dot, east_dot, r, u_r_dot, v_r_dot, r_dot


def heave_accel(p: VehicleParams, w_m_s: float, tau_z_n: float) -> float:
    """w' = (tau_Z - B - (z_w + z_ww |w|) w) / m_z (down positive, docs/MODEL.md §10)."""
    return (tau_z_n - p.buoyancy_n - (p.z_w + p.z_ww * abs(w_m_s)) * w_m_s) / p.m_z


def surface_limit(down_m: float, w_m_s: float) -> tuple[float, float]:
    """The surface as a hard limit: depth >= 0 and, at the surface, no upward velocity."""
    if down_m <= 0.0:
        return 0.0, (w_m_s if w_m_s > 0.0 else 0.0)
    return down_m, w_m_s


def heave_rk4_step(
    p: VehicleParams, down_m: float, w_m_s: float, tau_z_n: float, dt_s: float
) -> tuple[float, float]:
    """One RK4 step of the open-loop heave with the thrust held (saturated here), then the
    surface limit."""
    tz = saturate(tau_z_n, p.tau_z_max_n)
    h = dt_s
    k1 = heave_accel(p, w_m_s, tz)
    w2 = w_m_s + 0.5 * h * k1
    k2 = heave_accel(p, w2, tz)
    w3 = w_m_s + 0.5 * h * k2
    k3 = heave_accel(p, w3, tz)
    w4 = w_m_s + h * k3
    k4 = heave_accel(p, w4, tz)
    down = down_m + h / 6.0 * (w_m_s + 2.0 * w2 + 2.0 * w3 + w4)
    w = w_m_s + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return surface_limit(down, w)


def rk4_step(
    p: VehicleParams,
    s: VehicleState,
    tau_x_n: float,
    tau_n_nm: float,
    current_north_m_s: float,
    current_east_m_s: float,
    dt_s: float,
    tau_z_n: float = 0.0,
) -> VehicleState:
    """One classical RK4 step of `derivatives` (and of the decoupled heave), inputs and
    current held over the step.

    The inputs are saturated here, so no caller can exceed the limits.
    """
    tx = saturate(tau_x_n, p.tau_x_max_n)
    tn = saturate(tau_n_nm, p.tau_n_max_nm)
    cn = current_north_m_s
    ce = current_east_m_s
    n0, e0, y0, u0, v0, r0 = s.north_m, s.east_m, s.yaw_rad, s.u_r_m_s, s.v_r_m_s, s.r_rad_s
    h = dt_s
    hh = 0.5 * h
    k1 = derivatives(p, y0, u0, v0, r0, tx, tn, cn, ce)
    k2 = derivatives(
        p, y0 + hh * k1[2], u0 + hh * k1[3], v0 + hh * k1[4], r0 + hh * k1[5], tx, tn, cn, ce
    )
    k3 = derivatives(
        p, y0 + hh * k2[2], u0 + hh * k2[3], v0 + hh * k2[4], r0 + hh * k2[5], tx, tn, cn, ce
    )
    k4 = derivatives(
        p, y0 + h * k3[2], u0 + h * k3[3], v0 + h * k3[4], r0 + h * k3[5], tx, tn, cn, ce
    )
    w = h / 6.0
    down, w_z = heave_rk4_step(p, s.down_m, s.w_m_s, tau_z_n, dt_s)
    return VehicleState(
        down_m=down,
        w_m_s=w_z,
        north_m=n0 + w * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
        east_m=e0 + w * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
        yaw_rad=ssa(y0 + w * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])),
        u_r_m_s=u0 + w * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
        v_r_m_s=v0 + w * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]),
        r_rad_s=r0 + w * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]),
    )


#: (psi, u_r, v_r, r, down, w, tau_X, tau_N, tau_Z, current_north, current_east, dt)
#: -> (dN, dE, psi, u_r, v_r, r, down, w, u_r', v_r', w') (`forced_step`)
ForcedStepFn = Callable[
    [float, float, float, float, float, float, float, float, float, float, float, float],
    tuple[float, float, float, float, float, float, float, float, float, float, float],
]


def forced_step(p: VehicleParams) -> ForcedStepFn:
    """`rk4_step` for one vehicle with its constants bound once: the state under forces held
    over the step (ArduPilot's JSON physics, docs/MODEL.md §13, drives the vehicle by its
    thrusters' forces, not by `plant`'s inner loops).

    PERFORMANCE_NOTE: it runs once or more per ArduPilot frame (1,200 or 400 per second of
    vehicle time), so the model's terms are bound here and the state travels as floats. It
    computes what `rk4_step` does, to rounding (`tests/test_vehicle.py` checks), and returns
    the position's change (north, east), the new state, and u_r', v_r' and w' at the new state
    under the same forces (the IMU's, `physics.imu`). The forces are saturated here.
    """
    m11, m22, m23, m33 = p.m11, p.m22, p.m23, p.m33
    x_u, x_uu, y_v, y_vv, n_r, n_rr = p.x_u, p.x_uu, p.y_v, p.y_vv, p.n_r, p.n_rr
    det = p.det_sway_yaw
    i22, i23, i33 = m33 / det, -m23 / det, m22 / det
    m_z, z_w, z_ww, buoyancy = p.m_z, p.z_w, p.z_ww, p.buoyancy_n
    tx_max, tn_max, tz_max = p.tau_x_max_n, p.tau_n_max_nm, p.tau_z_max_n
    cos = math.cos
    sin = math.sin

    def rates(
        y: float, u: float, v: float, r: float, tx: float, tn: float, cn: float, ce: float
    ) -> tuple[float, float, float, float, float]:
        cos_yaw = cos(y)
        sin_yaw = sin(y)
        c13 = -(m22 * v + m23 * r)
        c23 = m11 * u
        rhs_y = -c23 * r - (y_v + y_vv * abs(v)) * v
        rhs_n = tn + c13 * u + c23 * v - (n_r + n_rr * abs(r)) * r
        return (
            u * cos_yaw - v * sin_yaw + cn,
            u * sin_yaw + v * cos_yaw + ce,
            (tx - c13 * r - (x_u + x_uu * abs(u)) * u) / m11,
            i22 * rhs_y + i23 * rhs_n,
            i23 * rhs_y + i33 * rhs_n,
        )

    def step(
        y0: float,
        u0: float,
        v0: float,
        r0: float,
        z0: float,
        w0: float,
        tau_x: float,
        tau_n: float,
        tau_z: float,
        cn: float,
        ce: float,
        h: float,
    ) -> tuple[float, float, float, float, float, float, float, float, float, float, float]:
        tx = tx_max if tau_x > tx_max else -tx_max if tau_x < -tx_max else tau_x
        tn = tn_max if tau_n > tn_max else -tn_max if tau_n < -tn_max else tau_n
        tz = tz_max if tau_z > tz_max else -tz_max if tau_z < -tz_max else tau_z
        hh = 0.5 * h
        dn1, de1, du1, dv1, dr1 = rates(y0, u0, v0, r0, tx, tn, cn, ce)
        dn2, de2, du2, dv2, dr2 = rates(
            y0 + hh * r0, u0 + hh * du1, v0 + hh * dv1, r0 + hh * dr1, tx, tn, cn, ce
        )
        r2 = r0 + hh * dr1
        dn3, de3, du3, dv3, dr3 = rates(
            y0 + hh * r2, u0 + hh * du2, v0 + hh * dv2, r0 + hh * dr2, tx, tn, cn, ce
        )
        r3 = r0 + hh * dr2
        r4 = r0 + h * dr3
        dn4, de4, du4, dv4, dr4 = rates(y0 + h * r3, u0 + h * du3, v0 + h * dv3, r4, tx, tn, cn, ce)
        w6 = h / 6.0
        yaw = ssa(y0 + w6 * (r0 + 2.0 * (r2 + r3) + r4))
        u1 = u0 + w6 * (du1 + 2.0 * (du2 + du3) + du4)
        v1 = v0 + w6 * (dv1 + 2.0 * (dv2 + dv3) + dv4)
        r1 = r0 + w6 * (dr1 + 2.0 * (dr2 + dr3) + dr4)
        # the heave (heave_rk4_step), then the surface limit
        a1 = (tz - buoyancy - (z_w + z_ww * abs(w0)) * w0) / m_z
        w2 = w0 + hh * a1
        a2 = (tz - buoyancy - (z_w + z_ww * abs(w2)) * w2) / m_z
        w3 = w0 + hh * a2
        a3 = (tz - buoyancy - (z_w + z_ww * abs(w3)) * w3) / m_z
        w4 = w0 + h * a3
        a4 = (tz - buoyancy - (z_w + z_ww * abs(w4)) * w4) / m_z
        z1 = z0 + w6 * (w0 + 2.0 * (w2 + w3) + w4)
        wz1 = w0 + w6 * (a1 + 2.0 * (a2 + a3) + a4)
        if z1 <= 0.0:
            z1, wz1 = 0.0, (wz1 if wz1 > 0.0 else 0.0)
        # the rates at the new state, under the same forces (the IMU's)
        _, _, du, dv, _ = rates(yaw, u1, v1, r1, tx, tn, cn, ce)
        dw = (tz - buoyancy - (z_w + z_ww * abs(wz1)) * wz1) / m_z
        if z1 <= 0.0 and wz1 <= 0.0 and dw < 0.0:
            dw = 0.0  # at the surface, pushed up: the surface holds it
        return (
            w6 * (dn1 + 2.0 * (dn2 + dn3) + dn4),
            w6 * (de1 + 2.0 * (de2 + de3) + de4),
            yaw, u1, v1, r1, z1, wz1, du, dv, dw,
        )  # fmt: skip

    return step

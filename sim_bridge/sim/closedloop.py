"""The offline closed loop: guidance -> setpoint -> autopilot -> dynamics, in process.

Pure: the run is a function of its configuration (no clock, no files). The guidance runs at
its own rate with a zero-order hold, as the companion does over MAVLink, and its output
passes through the same setpoint mapping the bridge applies to
SET_POSITION_TARGET_LOCAL_NED (surge target = body-x component of the commanded ground
velocity at the vehicle's heading, heading target = yaw; MAVLINK.md "Setpoints").

The current supervisor (`companion.core.feasibility`, docs/MODEL.md §9) runs as in the
companion: it estimates the current from each sample (ground velocity, heading, and the
speed through the water the bridge reports as VFR_HUD airspeed), watches whether the leg
can be made good and applies the policy (`currents`; None: off).

Depth (docs/MODEL.md §10): with waypoint depths, the companion's depth law
(`companion.core.depth`) gives vz at each guidance step, and the autopilot treats it as
ArduSub GUIDED does (`sim_bridge.sim.heave.DepthTarget`); without depths vz = 0, the depth held.
"""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass, field

from companion.core.current_estimate import CurrentEstimator
from companion.core.depth import DepthOutput, DepthParams, DepthProfile, along_speed, depth_step
from companion.core.feasibility import (
    CurrentEvent,
    CurrentsParams,
    CurrentSupervisor,
    Supervision,
    top_speed_m_s,
)
from companion.core.guidance import (
    GuidanceOutput,
    GuidanceState,
    NavSample,
    Path,
    build_path,
    guidance_step,
    skip_leg,
)
from companion.core.guidance_params import FirstLeg, GuidanceParams
from sim_bridge.sim.autopilot import AutopilotGains
from sim_bridge.sim.current import CurrentModel
from sim_bridge.sim.heave import DepthTarget
from sim_bridge.sim.navnoise import NavNoise, NoiseModel
from sim_bridge.sim.plant import Plant, Setpoint
from sim_bridge.sim.vehicle import MAX_STEP_S, VehicleParams, VehicleState


def noisy_sample(sample: NavSample, noise: NavNoise | None) -> NavSample:
    """The sample as the autopilot would report it, with the bridge's sensor errors."""
    if noise is None:
        return sample
    e = noise.error_at(sample.t_s)
    yaw = sample.yaw_rad + e.yaw_rad
    water = sample.water_speed_m_s
    return NavSample(
        t_s=sample.t_s,
        north_m=sample.north_m + e.north_m,
        east_m=sample.east_m + e.east_m,
        yaw_rad=math.atan2(math.sin(yaw), math.cos(yaw)),
        vel_north_m_s=sample.vel_north_m_s + e.vel_north_m_s,
        vel_east_m_s=sample.vel_east_m_s + e.vel_east_m_s,
        water_speed_m_s=None if water is None else water + e.water_speed_m_s,
    )


def nav_sample(t_s: float, s: VehicleState, current_ned_m_s: tuple[float, float]) -> NavSample:
    """What a DVL/EKF reports: position, heading and ground velocity in NED, and the speed
    through the water (the bridge's VFR_HUD airspeed)."""
    c = math.cos(s.yaw_rad)
    sn = math.sin(s.yaw_rad)
    return NavSample(  # in field order (the guidance's PERFORMANCE_NOTE: one per step)
        t_s,  # t_s
        s.north_m,  # north_m
        s.east_m,  # east_m
        s.yaw_rad,  # yaw_rad
        s.u_r_m_s * c - s.v_r_m_s * sn + current_ned_m_s[0],  # vel_north_m_s
        s.u_r_m_s * sn + s.v_r_m_s * c + current_ned_m_s[1],  # vel_east_m_s
        math.hypot(s.u_r_m_s, s.v_r_m_s),  # water_speed_m_s
    )


@dataclass(frozen=True, slots=True)
class ClosedLoopConfig:
    """Everything one offline run depends on."""

    vehicle: VehicleParams
    gains: AutopilotGains
    current: CurrentModel
    guidance: GuidanceParams
    waypoints_ne_m: tuple[tuple[float, float], ...]
    initial: VehicleState
    acceptance_radii_m: tuple[float | None, ...] = ()
    speeds_m_s: tuple[float | None, ...] = ()
    duration_s: float = 200.0
    step_s: float = 0.01
    guidance_rate_hz: float = 20.0
    stop_at_completion: bool = True
    noise: NoiseModel | None = None
    noise_seed: int = 0
    #: The current supervisor's detection and policy (None: off; the estimate still runs).
    currents: CurrentsParams | None = field(default_factory=CurrentsParams)
    #: Whether the vehicle reports its speed through the water (VFR_HUD airspeed); without
    #: it the current estimate is the sway fit (docs/MODEL.md §9).
    water_speed: bool = True
    depths_m: tuple[float, ...] = ()
    depth: DepthParams = field(default_factory=DepthParams)

    def __post_init__(self) -> None:
        if self.depths_m and len(self.depths_m) != len(self.waypoints_ne_m):
            raise ValueError(
                f"depths_m has {len(self.depths_m)} entries for "
                f"{len(self.waypoints_ne_m)} waypoints: need one each (or none)"
            )
        if not (0.0 < self.step_s <= MAX_STEP_S):
            raise ValueError(f"step_s must be in (0, {MAX_STEP_S}] s, got {self.step_s!r}")
        if not (self.duration_s > 0.0 and math.isfinite(self.duration_s)):
            raise ValueError(f"duration_s must be > 0, got {self.duration_s!r}")
        if not (0.0 < self.guidance_rate_hz <= 1.0 / self.step_s):
            raise ValueError(
                f"guidance_rate_hz must be in (0, {1.0 / self.step_s:g}] (the physics rate), "
                f"got {self.guidance_rate_hz!r}"
            )

    @property
    def vehicle_max_speed_m_s(self) -> float:
        """The top speed through the water the guidance and the supervisor assume: the
        guidance's `water_speed_max_m_s`, else the vehicle's own."""
        if self.guidance.water_speed_max_m_s is not None:
            return self.guidance.water_speed_max_m_s
        v = self.vehicle
        return top_speed_m_s(v.x_u, v.x_uu, v.tau_x_max_n)

    @property
    def steps_per_guidance(self) -> int:
        return max(1, round(1.0 / (self.guidance_rate_hz * self.step_s)))


def _doubles() -> array[float]:
    return array("d")


@dataclass(slots=True)
class SimTrace:
    """Ground truth at every physics step (the fields of `/sim/state`), column-wise, as
    arrays of doubles (PERFORMANCE_NOTE: lists held 1.1 million float objects for a 1,000 s
    run, whose release at the end of `simulate` cost about a tenth of the loop's time, and
    which the metrics then copied one by one)."""

    t_s: array[float] = field(default_factory=_doubles)
    north_m: array[float] = field(default_factory=_doubles)
    east_m: array[float] = field(default_factory=_doubles)
    yaw_rad: array[float] = field(default_factory=_doubles)
    u_r_m_s: array[float] = field(default_factory=_doubles)
    v_r_m_s: array[float] = field(default_factory=_doubles)
    r_rad_s: array[float] = field(default_factory=_doubles)
    tau_x_n: array[float] = field(default_factory=_doubles)
    tau_n_nm: array[float] = field(default_factory=_doubles)
    current_north_m_s: array[float] = field(default_factory=_doubles)
    current_east_m_s: array[float] = field(default_factory=_doubles)
    down_m: array[float] = field(default_factory=_doubles)
    w_m_s: array[float] = field(default_factory=_doubles)

    def append(
        self, t: float, s: VehicleState, tau_x: float, tau_n: float, cn: float, ce: float
    ) -> None:
        self.t_s.append(t)
        self.north_m.append(s.north_m)
        self.east_m.append(s.east_m)
        self.yaw_rad.append(s.yaw_rad)
        self.u_r_m_s.append(s.u_r_m_s)
        self.v_r_m_s.append(s.v_r_m_s)
        self.r_rad_s.append(s.r_rad_s)
        self.tau_x_n.append(tau_x)
        self.tau_n_nm.append(tau_n)
        self.current_north_m_s.append(cn)
        self.current_east_m_s.append(ce)

    def append_heave(self, s: VehicleState) -> None:
        """The heave of the record just appended (runs that leave the surface only: without
        these columns the vehicle is at rest at the surface throughout)."""
        self.down_m.append(s.down_m)
        self.w_m_s.append(s.w_m_s)

    def __len__(self) -> int:
        return len(self.t_s)

    def row(self, i: int) -> dict[str, float]:
        """Record i as a `/sim/state` message."""
        return sim_state_message(
            self.t_s[i],
            VehicleState(
                self.north_m[i],
                self.east_m[i],
                self.yaw_rad[i],
                self.u_r_m_s[i],
                self.v_r_m_s[i],
                self.r_rad_s[i],
                self.down_m[i] if self.down_m else 0.0,
                self.w_m_s[i] if self.w_m_s else 0.0,
            ),
            self.tau_x_n[i],
            self.tau_n_nm[i],
            self.current_north_m_s[i],
            self.current_east_m_s[i],
        )


def sim_state_message(
    t_s: float,
    s: VehicleState,
    tau_x_n: float,
    tau_n_nm: float,
    current_north_m_s: float,
    current_east_m_s: float,
) -> dict[str, float]:
    """A `/sim/state` message (ARCHITECTURE.md): ground truth, u and v over ground in
    body axes, u_r and v_r through the water."""
    c = math.cos(s.yaw_rad)
    sn = math.sin(s.yaw_rad)
    u_c = current_north_m_s * c + current_east_m_s * sn
    v_c = -current_north_m_s * sn + current_east_m_s * c
    return {
        "t_s": t_s,
        "north_m": s.north_m,
        "east_m": s.east_m,
        "yaw_rad": s.yaw_rad,
        "u_m_s": s.u_r_m_s + u_c,
        "v_m_s": s.v_r_m_s + v_c,
        "r_rad_s": s.r_rad_s,
        "u_r_m_s": s.u_r_m_s,
        "v_r_m_s": s.v_r_m_s,
        "tau_x_n": tau_x_n,
        "tau_n_nm": tau_n_nm,
        "current_north_m_s": current_north_m_s,
        "current_east_m_s": current_east_m_s,
        "down_m": s.down_m,
        "w_m_s": s.w_m_s,
    }


@dataclass(slots=True)
class ClosedLoopResult:
    config: ClosedLoopConfig
    path: Path
    trace: SimTrace
    guidance: list[GuidanceOutput]
    t_engage_s: float
    t_complete_s: float | None
    #: the supervisor's answer at each guidance step (empty with `currents` None)
    supervision: list[Supervision] = field(default_factory=list)
    events: list[CurrentEvent] = field(default_factory=list)
    #: the depth law's output at each guidance step (NaN command without waypoint depths;
    #: empty when the vehicle stays at the surface throughout: no depths, starting at 0 m)
    depth: list[DepthOutput] = field(default_factory=list)


def run_closed_loop(cfg: ClosedLoopConfig) -> ClosedLoopResult:
    """Run the closed loop from t = 0 (engagement) until completion or `duration_s`.

    Each physics step: `Plant.step` integrates the vehicle and its (continuous) inner
    loops with the setpoint and the current held over the step.
    Every `steps_per_guidance` steps the guidance takes a sample (ground truth, plus the
    bridge's sensor errors when `noise` is set) and
    produces a new setpoint. The trace records the state at the start of each step with
    the inputs applied over it.
    """
    plant = Plant(cfg.vehicle, cfg.gains)
    current = cfg.current
    gp = cfg.guidance
    h = cfg.step_s
    s = cfg.initial
    path = build_path(
        cfg.waypoints_ne_m,
        first_leg_from=gp.first_leg_from,
        vehicle_ne_m=(s.north_m, s.east_m),
        acceptance_radii_m=cfg.acceptance_radii_m,
        speeds_m_s=cfg.speeds_m_s,
    )
    trace = SimTrace()
    outputs: list[GuidanceOutput] = []
    g_state = GuidanceState()
    every = cfg.steps_per_guidance
    n_steps = math.ceil(cfg.duration_s / h - 1e-9)
    t_complete: float | None = None
    setpoint = Setpoint(0.0, 0.0, s.yaw_rad)
    cn, ce = current.ned_at(0.0)
    noise = None if cfg.noise is None else NavNoise(cfg.noise, cfg.noise_seed)
    supervisor = (
        None if cfg.currents is None else CurrentSupervisor(cfg.currents, cfg.vehicle_max_speed_m_s)
    )
    # one current estimate for the guidance's crab angle, the supervisor and the log
    estimator = supervisor.estimator if supervisor is not None else CurrentEstimator()
    supervision: list[Supervision] = []
    n_wp = len(cfg.waypoints_ne_m)
    # the supervisor's name of each leg (for its events), made once; a finished guidance
    # reports leg == len(path.legs)
    leg_labels = [_leg_label(leg, gp, n_wp) for leg in range(len(path.legs) + 1)]
    events: list[CurrentEvent] = []
    profile = _depth_profile(cfg, path, s.down_m)
    depth_target = DepthTarget(s.down_m, 0.0)
    depth_log: list[DepthOutput] = []
    # Without depths and from the surface the vehicle stays there (vz = 0 holds it): the
    # run is the 3-DOF one, with nothing spent on the heave.
    heave = profile is not None or s.down_m > 0.0
    varies = current.varies
    for k in range(n_steps + 1):
        t = k * h
        if varies:
            cn, ce = current.ned_at(t)
        if k % every == 0:
            sample = noisy_sample(nav_sample(t, s, (cn, ce)), noise)
            vn, ve = sample.vel_north_m_s, sample.vel_east_m_s
            water = sample.water_speed_m_s if cfg.water_speed else None
            est = estimator.update(t, sample.yaw_rad, vn, ve, water)
            estimate = (est.north_m_s, est.east_m_s) if est.valid else None
            g_state, out = guidance_step(gp, path, g_state, sample, estimate)
            if supervisor is not None:
                alpha = path.legs[out.leg].alpha_rad if not out.finished else 0.0
                sup = supervisor.supervise(out, alpha, vn, ve, leg_labels[out.leg])
                supervision.append(sup)
                out = sup.output
                if sup.event is not None:
                    events.append(sup.event)
                if sup.skip_leg:
                    g_state = skip_leg(g_state)
            outputs.append(out)
            if heave:
                setpoint = _guided_setpoint(
                    cfg, path, profile, depth_target, depth_log, out, s, t, cn, ce
                )
            else:
                setpoint = Setpoint(
                    out.vel_north_cmd_m_s, out.vel_east_cmd_m_s, out.heading_cmd_rad
                )
            if out.finished and t_complete is None:
                t_complete = t
                if cfg.stop_at_completion:
                    trace.append(t, s, 0.0, 0.0, cn, ce)
                    if heave:
                        trace.append_heave(s)
                    break
        if k == n_steps:
            trace.append(t, s, 0.0, 0.0, cn, ce)
            if heave:
                trace.append_heave(s)
            break
        s_next, tau_x, tau_n = plant.step(s, setpoint, cn, ce, h)
        trace.append(t, s, tau_x, tau_n, cn, ce)
        if heave:
            trace.append_heave(s)
        s = s_next
    return ClosedLoopResult(
        config=cfg,
        path=path,
        trace=trace,
        guidance=outputs,
        t_engage_s=0.0,
        t_complete_s=t_complete,
        supervision=supervision,
        events=events,
        depth=depth_log,
    )


def _leg_label(leg: int, gp: GuidanceParams, count: int) -> str:
    """A leg named by the waypoint it heads for, numbered as in the scenario (1-based), as
    the companion names it."""
    target = leg + (1 if gp.first_leg_from is FirstLeg.VEHICLE else 2)
    return f"to waypoint {target}/{count}"


def _guided_setpoint(
    cfg: ClosedLoopConfig,
    path: Path,
    profile: DepthProfile | None,
    depth_target: DepthTarget,
    depth_log: list[DepthOutput],
    out: GuidanceOutput,
    s: VehicleState,
    t: float,
    cn: float,
    ce: float,
) -> Setpoint:
    """The companion's setpoint with its vz (the depth law; 0 without a profile), as the
    autopilot's GUIDED reads it (the depth target moves with vz)."""
    dp = cfg.depth
    vz = 0.0
    if profile is None:
        depth_log.append(DepthOutput(s.down_m, math.nan, math.nan, 0.0))
    else:
        speed = along_speed(path.waypoints_ne_m, out.leg, *_ground_ne(s, cn, ce))
        d = depth_step(dp, profile, out.leg, out.along_track_m, speed, s.down_m)
        depth_log.append(d)
        vz = d.vel_down_cmd_m_s
    if vz != depth_target.vel_down_m_s:
        depth_target.set_velocity(vz, t, s.down_m)
    return Setpoint(
        out.vel_north_cmd_m_s,
        out.vel_east_cmd_m_s,
        out.heading_cmd_rad,
        heave=True,
        depth_m=depth_target.advance(t, s.down_m),
        vel_down_m_s=vz,
        speed_up_m_s=dp.speed_up_m_s,
        speed_down_m_s=dp.speed_down_m_s,
    )


def _ground_ne(s: VehicleState, cn: float, ce: float) -> tuple[float, float]:
    c = math.cos(s.yaw_rad)
    sn = math.sin(s.yaw_rad)
    return s.u_r_m_s * c - s.v_r_m_s * sn + cn, s.u_r_m_s * sn + s.v_r_m_s * c + ce


def _depth_profile(cfg: ClosedLoopConfig, path: Path, start_depth_m: float) -> DepthProfile | None:
    """The depth profile along `path` (None without waypoint depths): the engagement depth
    for a zeroth waypoint at the vehicle, then the waypoints' own."""
    if not cfg.depths_m:
        return None
    depths = tuple(cfg.depths_m)
    if len(path.waypoints_ne_m) == len(depths) + 1:
        depths = (max(start_depth_m, 0.0), *depths)
    else:  # the path starts at the first waypoint
        depths = depths[len(depths) - len(path.waypoints_ne_m) :]
    return DepthProfile.along(path.waypoints_ne_m, depths)


__all__ = [
    "ClosedLoopConfig",
    "ClosedLoopResult",
    "Setpoint",
    "SimTrace",
    "nav_sample",
    "run_closed_loop",
    "sim_state_message",
]

"""The ocean current, estimated from what the autopilot reports. Pure.

Inputs at each navigation sample: ground velocity in NED (LOCAL_POSITION_NED), heading psi
(ATTITUDE) and, where the vehicle reports one, the speed through the water S_w (VFR_HUD
airspeed; the SITL bridge puts |(u_r, v_r)| there). Ground = water-relative + current
(MODEL.md §1), so with the water-relative velocity w:

    V_c = v_ground - w,   w = R(psi) (u_r, v_r).

Two estimators run side by side; the output says which one it is (`source`):

`water_track` (a water speed is reported). An underactuated vehicle moves through the
water almost along its bow (v_r small; its sway is only excited in turns), so
w ~ +-S_w (cos psi, sin psi) and each sample gives the current directly:
c_k = v_ground -+ S_w (cos psi, sin psi). VFR_HUD airspeed has no sign, and a vehicle
running with a current faster than its ground-speed command does go astern through the
water, so of the two candidates the one nearer the running estimate is taken (ahead at a
restart). The branch is followed continuously: both candidates coincide whenever S_w
passes through zero, and the estimate starts exact with the vehicle at rest in the water
(disarmed, drifting). Both NED components are low-pass filtered with time constant
`tau_s` (exact first-order hold, any sample rate; a running mean until it holds `tau_s` of
samples). A sample without a water speed keeps the water-track estimate for up to
`MAX_GAP_S`; after that the sway fit answers. Observable on one straight leg; it lags a
slowly varying current by at most `tau_s` (0.4 s measured with the default 2 s, docs/MODEL.md §9).
Error: the neglected sway through the water (in turns).

`sway_rls` (no water speed). With v_r ~ 0 the ground velocity's body-y component is the
current's cross component: v_ground,y = -V_N sin psi + V_E cos psi = phi(psi)^T V_c. A
least-squares fit of V_c with exponential forgetting (time constant `rls_forget_s`, samples
weighted by their duration, so the fit does not depend on the rate; samples taken while
turning, when the sway through the water is excited, weigh 1 / (1 + (r / RLS_TURN_RATE)^2))
recovers both components once the heading has turned: one heading (or two reciprocal
ones) gives one direction only. The fit is `valid` when its weakest direction holds at
least `rls_min_info` of the total weight (a full spread of headings gives it half) and the
total is at least what `RLS_MIN_WEIGHT_S` of straight running leave. On one straight leg
it knows only the cross component (it then reports that component and `valid` false).
A sample with a water speed observes both components, and enters the fit as two more rows
(with the same turn weighting): the fit keeps what the water track knew once the speed
through the water is gone, as after a disarmed drift (docs/MODEL.md §13.8), where the
vehicle then runs a straight leg that alone would leave the fit one-sided.
A vehicle with lateral thrust holds its track or its place with its sway, so v_r ~ 0 fails
for it (holding still across a current, its ground velocity is 0 whatever the current):
its samples enter no sway row (`sway` False, from the frame), and its current comes from
the water track alone (a reported water speed, or a disarmed drift).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

# PERFORMANCE_NOTE: the per-sample records here and in `feasibility` are plain (not frozen)
# slots dataclasses: a frozen one costs several microseconds to build, and they are built
# at every guidance step. No function changes a record it is given; treat them as values.


class EstimateSource(enum.Enum):
    NONE = "none"  # no sample yet
    WATER_TRACK = "water_track"
    SWAY_RLS = "sway_rls"


@dataclass(frozen=True, slots=True)
class CurrentEstimateParams:
    """Gains of the current estimator (module docstring).

    | name | unit | meaning |
    |---|---|---|
    | tau_s | s | low-pass time constant of the water-track estimate (its lag) |
    | rls_forget_s | s | forgetting time constant of the sway fit |
    | rls_min_info | 1 | weakest-direction information share for a valid sway fit |
    """

    tau_s: float = 2.0
    rls_forget_s: float = 60.0
    rls_min_info: float = 0.1

    def __post_init__(self) -> None:
        if not (math.isfinite(self.tau_s) and 0.0 < self.tau_s <= 600.0):
            raise ValueError(f"tau_s must be in (0, 600] s, got {self.tau_s!r}")
        if not (math.isfinite(self.rls_forget_s) and 1.0 <= self.rls_forget_s <= 3600.0):
            raise ValueError(f"rls_forget_s must be in [1, 3600] s, got {self.rls_forget_s!r}")
        if not (math.isfinite(self.rls_min_info) and 0.0 < self.rls_min_info <= 0.5):
            raise ValueError(f"rls_min_info must be in (0, 0.5], got {self.rls_min_info!r}")


@dataclass(slots=True)  # not frozen (PERFORMANCE_NOTE)
class CurrentEstimate:
    """The estimated current over ground.

    | field | unit | meaning |
    |---|---|---|
    | north_m_s, east_m_s | m/s | current velocity, NED |
    | valid | bool | both components are observed (module docstring) |
    | source | - | `EstimateSource` |
    """

    north_m_s: float = 0.0
    east_m_s: float = 0.0
    valid: bool = False
    source: EstimateSource = EstimateSource.NONE

    @property
    def speed_m_s(self) -> float:
        return math.hypot(self.north_m_s, self.east_m_s)

    @property
    def direction_rad(self) -> float:
        """Where the water flows towards, clockwise from north, in [0, 2 pi)."""
        return math.atan2(self.east_m_s, self.north_m_s) % math.tau


@dataclass(slots=True)  # not frozen (PERFORMANCE_NOTE)
class EstimatorState:
    """What the estimator remembers: the water-track filter and the sway fit's sums."""

    t_prev_s: float | None = None
    wt_north_m_s: float = 0.0
    wt_east_m_s: float = 0.0
    wt_age_s: float = -1.0  # time the water-track filter has run (< 0: never)
    wt_t_s: float = -math.inf  # time of its latest water speed
    # information matrix [[i_nn, i_ne], [i_ne, i_ee]] and vector (b_n, b_e) of the sway fit
    i_nn: float = 0.0
    i_ne: float = 0.0
    i_ee: float = 0.0
    b_n: float = 0.0
    b_e: float = 0.0
    yaw_prev_rad: float = 0.0
    # the latest estimate that observed both components, and its time (HELD_S)
    held_north_m_s: float = 0.0
    held_east_m_s: float = 0.0
    held_t_s: float = -math.inf


#: The weight (s) of the water-track filter's first sample: one sample at 20 Hz.
WT_FIRST_WEIGHT_S = 0.05
#: Yaw rate (rad/s) at which a sample counts half in the sway fit (3 deg/s).
RLS_TURN_RATE = math.radians(3.0)
#: The sway fit is valid only once it holds this much weight (s of straight running).
RLS_MIN_WEIGHT_S = 10.0

#: A fit that has become one-sided (a long straight leg: the forgetting erodes the other
#: direction) keeps the component it no longer sees from its latest two-sided estimate, for
#: this long at most (s), with the component it does see from the fit: a steady current is
#: not forgotten by running straight through it.
HELD_S = 300.0
#: ... an estimate is held only from a fit whose weakest direction has this share of the
#: weight (twice the default `rls_min_info`: a fit just valid is held back from it).
HELD_MIN_INFO = 0.2

#: Longest gap (s) integrated at once: after a telemetry pause the filters restart
#: from the sample rather than trust a state that old.
MAX_GAP_S = 5.0


def estimate_step(
    p: CurrentEstimateParams,
    state: EstimatorState,
    t_s: float,
    yaw_rad: float,
    vel_north_m_s: float,
    vel_east_m_s: float,
    water_speed_m_s: float | None,
    sway: bool = True,
) -> tuple[EstimatorState, CurrentEstimate]:
    """One navigation sample in, the new state and the estimate out.

    `water_speed_m_s` None: the vehicle reports no speed through the water (or it is stale).
    `sway` False: the sample is no sway-fit row (a vehicle with lateral thrust: its sway
    through the water is whatever holds its track, not ~0); its water track still enters.
    Non-finite inputs leave the state unchanged.
    """
    if not math.isfinite(t_s + yaw_rad + vel_north_m_s + vel_east_m_s) or (
        water_speed_m_s is not None and not math.isfinite(water_speed_m_s)
    ):
        return state, _estimate(
            p, state, water=state.wt_age_s >= 0.0 and t_s - state.wt_t_s <= MAX_GAP_S
        )
    first = state.t_prev_s is None
    dt = 0.0 if first else max(t_s - state.t_prev_s, 0.0)  # type: ignore[operator]
    restart = first or dt > MAX_GAP_S
    c = math.cos(yaw_rad)
    s = math.sin(yaw_rad)

    # water track: c_k = v_ground - S_w (cos psi, sin psi)
    wt_n, wt_e, wt_age = state.wt_north_m_s, state.wt_east_m_s, state.wt_age_s
    cn = ce = 0.0
    if water_speed_m_s is not None:
        speed_w = max(water_speed_m_s, 0.0)
        cn = vel_north_m_s - speed_w * c
        ce = vel_east_m_s - speed_w * s
        fresh = restart or wt_age < 0.0
        if not fresh:
            # astern through the water: v_ground + S_w (cos, sin) is nearer the estimate
            an = vel_north_m_s + speed_w * c
            ae = vel_east_m_s + speed_w * s
            dan, dae, dcn, dce = an - wt_n, ae - wt_e, cn - wt_n, ce - wt_e
            if dan * dan + dae * dae < dcn * dcn + dce * dce:
                cn, ce = an, ae
        if fresh:
            wt_n, wt_e, wt_age = cn, ce, WT_FIRST_WEIGHT_S
        else:
            # the running mean until it has tau_s of samples, then the low-pass: one
            # sample's error at the start (a water speed from the previous tick while the
            # vehicle starts) cannot hold the estimate for tau_s
            gain = max(1.0 - math.exp(-dt / p.tau_s), dt / (wt_age + dt))
            wt_n += gain * (cn - wt_n)
            wt_e += gain * (ce - wt_e)
            wt_age += dt

    # sway fit: y = v_ground,y = phi^T V_c, phi = (-sin psi, cos psi); turning samples
    # (sway through the water excited) weigh less: 1 / (1 + (r / RLS_TURN_RATE)^2)
    y = -vel_north_m_s * s + vel_east_m_s * c
    phi_n, phi_e = -s, c
    if restart:
        keep, weight = 0.0, 0.0
    else:
        keep = math.exp(-dt / p.rls_forget_s)
        if dt > 0.0:
            rate = math.remainder(yaw_rad - state.yaw_prev_rad, math.tau) / dt / RLS_TURN_RATE
            weight = dt / (1.0 + rate * rate)
        else:
            weight = 0.0
    # a water-track sample observes both components (c_n, c_e) = (cn, ce): it enters the
    # fit as two more rows, so the fit keeps what the water track knew when the speed
    # through the water is gone (a vehicle that drifted disarmed, then runs on one heading)
    wt_weight = weight if water_speed_m_s is not None else 0.0
    if not sway:
        weight = 0.0
    # positionally, in field order, each argument commented with its field (keywords cost
    # a fifth of the step: guidance.py's PERFORMANCE_NOTE)
    new = EstimatorState(
        t_s,  # t_prev_s
        wt_n,  # wt_north_m_s
        wt_e,  # wt_east_m_s
        wt_age,  # wt_age_s
        t_s if water_speed_m_s is not None else state.wt_t_s,  # wt_t_s
        keep * state.i_nn + weight * phi_n * phi_n + wt_weight,  # i_nn
        keep * state.i_ne + weight * phi_n * phi_e,  # i_ne
        keep * state.i_ee + weight * phi_e * phi_e + wt_weight,  # i_ee
        keep * state.b_n + weight * phi_n * y + wt_weight * cn,  # b_n
        keep * state.b_e + weight * phi_e * y + wt_weight * ce,  # b_e
        yaw_rad,  # yaw_prev_rad
        state.held_north_m_s,  # held_north_m_s
        state.held_east_m_s,  # held_east_m_s
        -math.inf if restart else state.held_t_s,  # held_t_s
    )
    recent = water_speed_m_s is not None or (new.wt_age_s >= 0.0 and t_s - new.wt_t_s <= MAX_GAP_S)
    est = _estimate(p, new, water=recent)
    if est.valid and (est.source is _WATER_TRACK or _weakest_share(new) >= HELD_MIN_INFO):
        new.held_north_m_s, new.held_east_m_s, new.held_t_s = est.north_m_s, est.east_m_s, t_s
    elif est.source is _SWAY_RLS and t_s - new.held_t_s <= HELD_S:
        est = _held(new, est)
    return new, est


#: Bound once: reading an enum member through its class costs ~70 ns in CPython 3.11, and
#: the water-track estimate is built at every sample (guidance.py's PERFORMANCE_NOTE).
_WATER_TRACK = EstimateSource.WATER_TRACK
_SWAY_RLS = EstimateSource.SWAY_RLS


def _spread(st: EstimatorState) -> tuple[float, float]:
    """The sway fit's total weight (the trace of its information matrix) and half the gap
    between its two eigenvalues: they are trace / 2 +- that."""
    a, b, d = st.i_nn, st.i_ne, st.i_ee
    return a + d, math.sqrt(max(0.25 * (a - d) ** 2 + b * b, 0.0))


def _strong_direction(st: EstimatorState, trace: float, half_gap: float) -> tuple[float, float]:
    """The unit vector of the fit's strongest direction (its largest eigenvalue's)."""
    a, b, d = st.i_nn, st.i_ne, st.i_ee
    if abs(b) > 1e-12 * trace:
        en, ee = b, 0.5 * (d - a) + half_gap  # lam_max - a
    elif a >= d:
        en, ee = 1.0, 0.0
    else:
        en, ee = 0.0, 1.0
    norm = math.hypot(en, ee)
    return en / norm, ee / norm


def _weakest_share(st: EstimatorState) -> float:
    """The sway fit's weakest direction's share of its weight (0.5: all headings alike)."""
    trace, half_gap = _spread(st)
    return 0.0 if trace <= 0.0 else (0.5 * trace - half_gap) / trace


def _held(st: EstimatorState, one_sided: CurrentEstimate) -> CurrentEstimate:
    """A one-sided fit (its estimate lies along the direction it observes) completed with the
    held estimate's component across that direction (`HELD_S`); valid."""
    n, e = one_sided.north_m_s, one_sided.east_m_s
    norm = math.hypot(n, e)
    if norm < 1e-9:  # no component seen: the direction is the fit's strongest
        en, ee = _strong_direction(st, *_spread(st))
    else:
        en, ee = n / norm, e / norm
    across = -st.held_north_m_s * ee + st.held_east_m_s * en
    return CurrentEstimate(n - across * ee, e + across * en, True, _SWAY_RLS)


def _estimate(p: CurrentEstimateParams, st: EstimatorState, *, water: bool) -> CurrentEstimate:
    if st.t_prev_s is None:
        return CurrentEstimate()
    if water and st.wt_age_s >= 0.0:
        return CurrentEstimate(st.wt_north_m_s, st.wt_east_m_s, True, _WATER_TRACK)  # valid, source
    return _sway_fit(p, st)


def _sway_fit(p: CurrentEstimateParams, st: EstimatorState) -> CurrentEstimate:
    """Solve the 2x2 normal equations; project on the observed direction when singular."""
    trace, half_gap = _spread(st)
    if trace <= 0.0:
        return CurrentEstimate(source=EstimateSource.SWAY_RLS)
    lam_max = 0.5 * trace + half_gap
    lam_min = 0.5 * trace - half_gap
    # trace = total weight (phi is a unit vector); a full spread of headings gives each
    # direction half of it.
    # the weight RLS_MIN_WEIGHT_S of straight running leaves after forgetting
    enough = p.rls_forget_s * (1.0 - math.exp(-RLS_MIN_WEIGHT_S / p.rls_forget_s))
    if lam_min >= p.rls_min_info * trace and trace >= enough:
        a, b, d = st.i_nn, st.i_ne, st.i_ee
        det = a * d - b * b
        north = (d * st.b_n - b * st.b_e) / det
        east = (a * st.b_e - b * st.b_n) / det
        return CurrentEstimate(north, east, valid=True, source=EstimateSource.SWAY_RLS)
    # Only the strongest direction e is known: report (b . e / lam_max) e.
    en, ee = _strong_direction(st, trace, half_gap)
    along = (st.b_n * en + st.b_e * ee) / lam_max
    return CurrentEstimate(along * en, along * ee, valid=False, source=EstimateSource.SWAY_RLS)


class CurrentEstimator:
    """Convenience holder of (params, state) around `estimate_step`."""

    def __init__(self, params: CurrentEstimateParams | None = None) -> None:
        self.params = params or CurrentEstimateParams()
        self.state = EstimatorState()
        self.estimate = CurrentEstimate()
        #: whether samples enter the sway fit (`estimate_step`'s `sway`)
        self.sway = True

    def update(
        self,
        t_s: float,
        yaw_rad: float,
        vel_north_m_s: float,
        vel_east_m_s: float,
        water_speed_m_s: float | None,
    ) -> CurrentEstimate:
        self.state, self.estimate = estimate_step(
            self.params,
            self.state,
            t_s,
            yaw_rad,
            vel_north_m_s,
            vel_east_m_s,
            water_speed_m_s,
            self.sway,
        )
        return self.estimate

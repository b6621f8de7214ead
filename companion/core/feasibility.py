"""Currents stronger than the vehicle: detection, the policy, and the hold heading. Pure.

The vehicle makes at most V (its top speed through the water, `max_speed_m_s`) through the
water. On a leg of direction alpha, with the current split into its along-leg component
c_a and its cross component c_x (positive to starboard of the leg), the best speed made
good while holding the line is

    SMG* = sqrt(V^2 - c_x^2) + c_a     if |c_x| < V,   and no such speed when |c_x| >= V

(crab by asin(c_x / V) against the cross component, the rest of V along the leg).

Detection (hysteresis, so it cannot flap):

- *infeasible* once, for `confirm_s` without a break, both the predicted SMG* from a valid
  current estimate and the measured ground speed made good along the leg (low-passed over
  `SMG_TAU_S`) are below `min_speed_made_good_m_s` (or |c_x| >= V);
- *feasible again* once SMG* has been above `resume_speed_made_good_m_s` (> the entry level)
  for `clear_s` without a break. A new leg starts feasible. Without a valid estimate
  nothing changes state (the measured speed alone cannot tell a perpendicular approach
  from a current too strong).

Policies (what the guidance does while the leg is infeasible):

- `hold` (default): steer the best achievable heading and keep trying. At full speed V
  through the water, the heading psi whose cross-leg ground velocity is a saturated
  return to the line, V sin(psi - alpha) + c_x = v_x* with
  v_x* = -HOLD_RETURN_FRACTION V y_e / sqrt(y_e^2 + HOLD_LOOKAHEAD_M^2), and the rest of V
  along the leg: psi = alpha + asin((v_x* - c_x) / V), the argument clipped to [-1, 1]
  (beam-on against a cross current stronger than V). On the line this is the heading that
  loses the least ground along the leg for zero cross drift (the maximum of progress
  subject to holding the line); the ground-velocity setpoint is V (cos psi, sin psi) + V_c.
  The leg resumes (normal guidance) as soon as the current allows.
- `skip`: give up the leg and go on with the next one (the waypoint is missed).
- `warn`: say it, change nothing.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field, replace

from companion.core.angles import ssa
from companion.core.current_estimate import (
    CurrentEstimate,
    CurrentEstimateParams,
    CurrentEstimator,
)
from companion.core.guidance import GuidanceOutput

#: Low-pass time constant of the measured speed made good along the leg (s).
SMG_TAU_S = 1.0
#: The `hold` policy's return to the line: at most this share of V across the leg ...
HOLD_RETURN_FRACTION = 0.5
#: ... reached at this cross-track error (m), linear below it.
HOLD_LOOKAHEAD_M = 2.0


class Policy(enum.Enum):
    HOLD = "hold"
    SKIP = "skip"
    WARN = "warn"


@dataclass(frozen=True, slots=True)
class CurrentsParams:
    """The `currents` configuration section (module docstring).

    | name | unit | meaning |
    |---|---|---|
    | policy | - | `hold`, `skip` or `warn` while a leg is infeasible |
    | min_speed_made_good_m_s | m/s | infeasible below this speed made good along the leg |
    | resume_speed_made_good_m_s | m/s | feasible again above this achievable speed made good |
    | confirm_s | s | the infeasible condition must hold this long |
    | clear_s | s | the feasible-again condition must hold this long |
    | estimate | - | `CurrentEstimateParams` (tau_s, rls_forget_s, rls_min_info) |
    """

    policy: Policy = Policy.HOLD
    min_speed_made_good_m_s: float = 0.1
    resume_speed_made_good_m_s: float = 0.25
    confirm_s: float = 2.0
    clear_s: float = 5.0
    estimate: CurrentEstimateParams = field(default_factory=CurrentEstimateParams)

    def __post_init__(self) -> None:
        low, high = self.min_speed_made_good_m_s, self.resume_speed_made_good_m_s
        if not (math.isfinite(low) and 0.0 <= low <= 2.0):
            raise ValueError(f"min_speed_made_good_m_s must be in [0, 2] m/s, got {low!r}")
        if not (math.isfinite(high) and low < high <= 3.0):
            raise ValueError(
                f"resume_speed_made_good_m_s must be in (min_speed_made_good_m_s = {low:g}, 3] "
                f"m/s (hysteresis), got {high!r}"
            )
        for name in ("confirm_s", "clear_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= 600.0):
                raise ValueError(f"{name} must be in [0, 600] s, got {value!r}")


def top_speed_m_s(x_u: float, x_uu: float, tau_x_max_n: float) -> float:
    """Steady speed through the water at full surge force: x_u u + x_uu u^2 = tau_X,max."""
    if x_uu > 0.0:
        return (-x_u + math.sqrt(x_u * x_u + 4.0 * x_uu * tau_x_max_n)) / (2.0 * x_uu)
    if x_u > 0.0:
        return tau_x_max_n / x_u
    raise ValueError("a vehicle without surge damping has no top speed")


def achievable_speed_made_good(
    alpha_rad: float, current_north_m_s: float, current_east_m_s: float, max_speed_m_s: float
) -> float:
    """SMG* of the module docstring; -inf when the cross component is >= V."""
    ca = current_north_m_s * math.cos(alpha_rad) + current_east_m_s * math.sin(alpha_rad)
    cx = -current_north_m_s * math.sin(alpha_rad) + current_east_m_s * math.cos(alpha_rad)
    if abs(cx) >= max_speed_m_s:
        return -math.inf
    return math.sqrt(max_speed_m_s * max_speed_m_s - cx * cx) + ca


def hold_heading(
    alpha_rad: float,
    cross_track_m: float,
    current_north_m_s: float,
    current_east_m_s: float,
    max_speed_m_s: float,
) -> float:
    """The `hold` heading of the module docstring on a leg of direction `alpha_rad`."""
    v = max_speed_m_s
    c_x = -current_north_m_s * math.sin(alpha_rad) + current_east_m_s * math.cos(alpha_rad)
    y = cross_track_m
    v_x = -HOLD_RETURN_FRACTION * v * y / math.hypot(y, HOLD_LOOKAHEAD_M)
    ratio = min(max((v_x - c_x) / v, -1.0), 1.0)
    return ssa(alpha_rad + math.asin(ratio))


@dataclass(slots=True)  # not frozen (current_estimate.py's PERFORMANCE_NOTE)
class MonitorState:
    leg: int = -1
    infeasible: bool = False
    t_condition_s: float | None = None  # since when the transition condition holds
    t_prev_s: float | None = None
    smg_f_m_s: float = 0.0


@dataclass(slots=True)  # not frozen (current_estimate.py's PERFORMANCE_NOTE)
class Feasibility:
    """The monitor's answer to one sample.

    | field | unit | meaning |
    |---|---|---|
    | infeasible | bool | the active leg cannot be made good (after this sample) |
    | changed | bool | it became infeasible, or feasible again, at this sample |
    | predicted_smg_m_s | m/s | SMG* from the estimate (nan: no valid estimate; -inf: cross) |
    | measured_smg_m_s | m/s | ground speed made good along the leg, low-passed |
    """

    infeasible: bool = False
    changed: bool = False
    predicted_smg_m_s: float = math.nan
    measured_smg_m_s: float = math.nan


def monitor_step(
    p: CurrentsParams,
    max_speed_m_s: float,
    state: MonitorState,
    t_s: float,
    leg: int,
    alpha_rad: float,
    vel_north_m_s: float,
    vel_east_m_s: float,
    estimate: CurrentEstimate,
) -> tuple[MonitorState, Feasibility]:
    """Advance the detector of the module docstring by one sample on leg `leg`."""
    measured = vel_north_m_s * math.cos(alpha_rad) + vel_east_m_s * math.sin(alpha_rad)
    if leg != state.leg or state.t_prev_s is None:
        state = MonitorState(leg=leg, t_prev_s=t_s, smg_f_m_s=measured)
        smg_f = measured
    else:
        dt = max(t_s - state.t_prev_s, 0.0)
        smg_f = state.smg_f_m_s + (1.0 - math.exp(-dt / SMG_TAU_S)) * (measured - state.smg_f_m_s)
    if estimate.valid:
        predicted = achievable_speed_made_good(
            alpha_rad, estimate.north_m_s, estimate.east_m_s, max_speed_m_s
        )
    else:
        predicted = math.nan
    if state.infeasible:
        condition = predicted > p.resume_speed_made_good_m_s
        wait = p.clear_s
    else:
        low = p.min_speed_made_good_m_s
        condition = predicted < low and smg_f < low
        wait = p.confirm_s
    infeasible = state.infeasible
    changed = False
    t_cond = state.t_condition_s
    if not condition:
        t_cond = None
    else:
        if t_cond is None:
            t_cond = t_s
        if t_s - t_cond >= wait:
            infeasible = not infeasible
            changed = True
            t_cond = None
    # in field order (leg, infeasible, t_condition_s, t_prev_s, smg_f_m_s): built at every
    # sample (guidance.py's PERFORMANCE_NOTE)
    new = MonitorState(leg, infeasible, t_cond, t_s, smg_f)
    return new, Feasibility(infeasible, changed, predicted, smg_f)


@dataclass(frozen=True, slots=True)
class CurrentEvent:
    """A change of feasibility, for the operator (STATUSTEXT) and `/guidance/event`."""

    t_s: float
    kind: str  # "infeasible" or "feasible"
    leg: int
    leg_label: str
    policy: Policy
    measured_smg_m_s: float
    predicted_smg_m_s: float
    current_speed_m_s: float
    current_direction_deg: float
    text: str


@dataclass(slots=True)  # not frozen (current_estimate.py's PERFORMANCE_NOTE)
class Supervision:
    """The supervisor's answer: the (possibly replaced) guidance output, whether to give
    up the active leg now, and an event to report (None: nothing new)."""

    output: GuidanceOutput
    feasibility: Feasibility
    estimate: CurrentEstimate
    skip_leg: bool = False
    event: CurrentEvent | None = None
    holding: bool = False


class CurrentSupervisor:
    """The current estimate, the feasibility monitor and the policy around one guidance.

    Call `observe` with every navigation sample (the estimate runs engaged or not), then
    `supervise` with the guidance's output while it is steering a leg.
    """

    def __init__(self, params: CurrentsParams, max_speed_m_s: float) -> None:
        # inf: a vehicle with no top speed (guidance.water_speed_max_m_s null): never infeasible
        if not max_speed_m_s > 0.0:
            raise ValueError(f"max_speed_m_s must be > 0, got {max_speed_m_s!r}")
        self.params = params
        self.max_speed_m_s = max_speed_m_s
        self.estimator = CurrentEstimator(params.estimate)
        self.monitor = MonitorState()

    @property
    def estimate(self) -> CurrentEstimate:
        return self.estimator.estimate

    def observe(
        self,
        t_s: float,
        yaw_rad: float,
        vel_north_m_s: float,
        vel_east_m_s: float,
        water_speed_m_s: float | None,
    ) -> CurrentEstimate:
        return self.estimator.update(t_s, yaw_rad, vel_north_m_s, vel_east_m_s, water_speed_m_s)

    def reset_leg(self) -> None:
        """A new route (re-planned): the next leg starts feasible."""
        self.monitor = MonitorState()

    def supervise(
        self,
        out: GuidanceOutput,
        alpha_rad: float,
        vel_north_m_s: float,
        vel_east_m_s: float,
        leg_label: str,
    ) -> Supervision:
        est = self.estimator.estimate
        if out.finished:
            self.monitor = MonitorState()
            return Supervision(out, Feasibility(), est)
        p = self.params
        self.monitor, feas = monitor_step(
            p,
            self.max_speed_m_s,
            self.monitor,
            out.t_s,
            out.leg,
            alpha_rad,
            vel_north_m_s,
            vel_east_m_s,
            est,
        )
        event = None
        if feas.changed:
            event = self._event(out, feas, est, leg_label)
        # skip while infeasible, not only when it became so: a policy changed to `skip` on
        # a leg already infeasible (a parameter set over MAVLink) gives it up at once; a
        # skipped leg's successor starts feasible, so a leg is given up once
        skip = feas.infeasible and p.policy is Policy.SKIP
        holding = feas.infeasible and p.policy is Policy.HOLD
        if holding:
            out = self._hold(out, alpha_rad, est)
        return Supervision(out, feas, est, skip_leg=skip, event=event, holding=holding)

    def _hold(self, out: GuidanceOutput, alpha_rad: float, est: CurrentEstimate) -> GuidanceOutput:
        v = self.max_speed_m_s
        heading = hold_heading(alpha_rad, out.cross_track_m, est.north_m_s, est.east_m_s, v)
        c = math.cos(heading)
        s = math.sin(heading)
        vel_north = v * c + est.north_m_s
        vel_east = v * s + est.east_m_s
        return replace(
            out,
            heading_cmd_rad=heading,
            surge_cmd_m_s=vel_north * c + vel_east * s,
            vel_north_cmd_m_s=vel_north,
            vel_east_cmd_m_s=vel_east,
        )

    def _event(
        self, out: GuidanceOutput, feas: Feasibility, est: CurrentEstimate, label: str
    ) -> CurrentEvent:
        p = self.params
        speed = est.speed_m_s
        direction = math.degrees(est.direction_rad)
        if feas.infeasible:
            action = {
                Policy.HOLD: "holding the best heading",
                Policy.SKIP: "skipping to the next waypoint",
                Policy.WARN: "guidance unchanged",
            }[p.policy]
            text = (
                f"leg {label}: current {speed:.2f} m/s towards {direction:03.0f} deg too strong "
                f"for {self.max_speed_m_s:.2f} m/s: made good {feas.measured_smg_m_s:+.2f} m/s; "
                f"{action}"
            )
            kind = "infeasible"
        else:
            text = (
                f"leg {label}: current {speed:.2f} m/s towards {direction:03.0f} deg allows "
                f"{feas.predicted_smg_m_s:+.2f} m/s again: guidance resumed"
            )
            kind = "feasible"
        return CurrentEvent(
            t_s=out.t_s,
            kind=kind,
            leg=out.leg,
            leg_label=label,
            policy=p.policy,
            measured_smg_m_s=feas.measured_smg_m_s,
            predicted_smg_m_s=feas.predicted_smg_m_s,
            current_speed_m_s=speed,
            current_direction_deg=direction,
            text=text,
        )

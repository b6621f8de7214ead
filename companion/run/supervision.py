"""The current around the companion's guidance (docs/MODEL.md §9): one estimate from every
sample, for the guidance's crab angle, the leg's feasibility and the ground station.

Every sample feeds the estimator (`observe`); while a leg is steered, `supervise` runs the
feasibility monitor and `currents.policy` on it (`hold` replaces the setpoint's velocity
and heading with the best heading on the line; `skip` gives the leg up), and a change is
said once (STATUSTEXT, `/guidance/event`). `report` gives the estimate's NAMED_VALUE_FLOATs
once a second of vehicle time: `CUR_SPD` (m/s), `CUR_DIR` (deg, towards, clockwise from
north) and, on a leg, `SMG_LEG` (m/s). The decisions are `companion.core.feasibility`'s;
this is the glue to the follower's steps. Time arrives as an argument.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Final

from companion.core.current_estimate import CurrentEstimate
from companion.core.feasibility import CurrentsParams, CurrentSupervisor, Supervision
from companion.core.guidance import NavSample
from companion.mavlink.encode import named_value_float_message
from companion.run.engage import Follower, Level, Step
from companion.run.operator import Say
from companion.run.runlog import RunLog

#: Vehicle-time interval of the current estimate's NAMED_VALUE_FLOATs (s).
CURRENT_REPORT_S: Final = 1.0


class CurrentWatch:
    """The current estimate and the feasibility supervisor of one run (module docstring).
    `max_speed_m_s` None: a vehicle with no top speed, whose legs are never infeasible."""

    def __init__(
        self,
        params: CurrentsParams,
        max_speed_m_s: float | None,
        *,
        say: Say,
        log: RunLog | None,
    ) -> None:
        self.supervisor = CurrentSupervisor(
            params, math.inf if max_speed_m_s is None else max_speed_m_s
        )
        self.say = say
        self.log = log
        self._next_report_s = -math.inf

    @property
    def estimate(self) -> CurrentEstimate:
        return self.supervisor.estimate

    @property
    def max_speed_m_s(self) -> float:
        return self.supervisor.max_speed_m_s

    def observe(self, sample: NavSample) -> CurrentEstimate:
        return self.supervisor.observe(
            sample.t_s,
            sample.yaw_rad,
            sample.vel_north_m_s,
            sample.vel_east_m_s,
            sample.water_speed_m_s,
        )

    def supervise(
        self, sample: NavSample, step: Step, follower: Follower
    ) -> tuple[Step, Supervision | None]:
        """While a leg is steered, the feasibility monitor and its policy on the current
        estimate of this sample (docs/MODEL.md §9). Returns the step to act on."""
        f = follower
        out = step.output
        if step.route is not None:
            self.supervisor.reset_leg()
        if out is None or f.route is None or f.plan is None:
            return step, None
        legs = f.route.path.legs
        alpha = legs[out.leg].alpha_rad if out.leg < len(legs) else 0.0
        target = f.route.target_wp(out.leg)
        label = f"to waypoint {target + 1}/{len(f.plan)}" if target is not None else "final"
        sup = self.supervisor.supervise(
            out, alpha, sample.vel_north_m_s, sample.vel_east_m_s, label
        )
        if sup.holding and step.setpoint is not None:
            held = sup.output
            step = replace(
                step,
                output=held,
                setpoint=replace(  # the depth law's vz stays; a `path` position does not
                    step.setpoint,
                    vel_north_m_s=held.vel_north_cmd_m_s,
                    vel_east_m_s=held.vel_east_cmd_m_s,
                    yaw_rad=held.heading_cmd_rad,
                    north_m=None,
                    east_m=None,
                ),
            )
        event = sup.event
        if event is not None:
            level = Level.WARNING if event.kind == "infeasible" else Level.NOTICE
            self.say(level, event.text)
            if self.log is not None:
                self.log.guidance_event(event)
        if sup.skip_leg:
            f.skip_leg()
        return step, sup

    def report(self, t_s: float, time_boot_ms: int, supervision: Supervision | None) -> list[Any]:
        """NAMED_VALUE_FLOAT CUR_SPD, CUR_DIR (valid estimate) and SMG_LEG, at 1 Hz of vehicle
        time (empty between)."""
        if t_s < self._next_report_s:
            return []
        self._next_report_s = t_s + CURRENT_REPORT_S
        est = self.supervisor.estimate
        values: list[tuple[str, float]] = []
        if est.valid:
            values += [("CUR_SPD", est.speed_m_s), ("CUR_DIR", math.degrees(est.direction_rad))]
        if supervision is not None and math.isfinite(supervision.feasibility.measured_smg_m_s):
            values.append(("SMG_LEG", supervision.feasibility.measured_smg_m_s))
        return [named_value_float_message(name, value, time_boot_ms) for name, value in values]

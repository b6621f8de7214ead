"""The current around the companion's guidance (docs/MODEL.md §9): one estimate from every
sample, for the guidance's crab angle, the leg's feasibility and the ground station.

Every sample feeds the estimator (`observe`); while a leg is steered, `supervise` runs the
feasibility monitor and `currents.policy` on it (`hold` replaces the setpoint's velocity
and heading with the best heading on the line; `skip` gives the leg up), and a change is
said once (STATUSTEXT, `/guidance/event`). `report` gives the estimate's NAMED_VALUE_FLOATs
once a second of vehicle time: `CUR_SPD` (m/s), `CUR_DIR` (deg, towards, clockwise from
north) and, on a leg, `SMG_LEG` (m/s). The decisions are `companion.core.feasibility`'s;
this is the glue to the follower's steps. Time arrives as an argument.

Mission progress (`companion.core.progress`, docs/MAVLINK.md "Mission progress"): at every
steered sample, the distance and time to go in the same estimate, averaged over half a
minute (`progress`, `companion.core.progress.SlowCurrent`); once a
second with the current, NAMED_VALUE_FLOAT `DTG_LEG`, `DTG_MIS` (m), `ETA_LEG`, `ETA_MIS`
(s; `ETA_BLOCKED` = -1 while a remaining leg cannot be made good) and `XTE` (m). A leg that
cannot be made good is said once (STATUSTEXT warning), and again only after every
remaining leg could be made good for `currents.clear_s`.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Final

from companion.core.current_estimate import CurrentEstimate
from companion.core.feasibility import CurrentsParams, CurrentSupervisor, Supervision
from companion.core.guidance import NavSample
from companion.core.progress import Progress, SlowCurrent, mission_progress
from companion.mavlink.encode import named_value_float_message
from companion.run.engage import Follower, Level, Step
from companion.run.operator import Say
from companion.run.runlog import RunLog

#: Vehicle-time interval of the current estimate's NAMED_VALUE_FLOATs (s).
CURRENT_REPORT_S: Final = 1.0
#: ETA_LEG / ETA_MIS while a remaining leg cannot be made good (s; docs/MAVLINK.md).
ETA_BLOCKED: Final = -1.0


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
        #: the progress at the last steered sample (None: not steering)
        self.progress: Progress | None = None
        self._at: tuple[float, int, float, float] | None = None  # (t, leg, along, cross)
        #: the last sample's position (north, east; m), where a plan starts before engaging
        self.position_ne_m: tuple[float, float] | None = None
        #: the estimate averaged, the current progress and plans are predicted in
        self.slow = SlowCurrent()
        self._blocked_said = False
        self._clear_since_s: float | None = None

    @property
    def estimate(self) -> CurrentEstimate:
        return self.supervisor.estimate

    @property
    def max_speed_m_s(self) -> float:
        return self.supervisor.max_speed_m_s

    def observe(self, sample: NavSample) -> CurrentEstimate:
        self.position_ne_m = (sample.north_m, sample.east_m)
        est = self.supervisor.observe(
            sample.t_s,
            sample.yaw_rad,
            sample.vel_north_m_s,
            sample.vel_east_m_s,
            sample.water_speed_m_s,
        )
        self.slow.update(sample.t_s, est)
        return est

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
            self._at = None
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
        self._at = (out.t_s, out.leg, out.along_track_m, out.cross_track_m)
        return step, sup

    def update_progress(self, f: Follower) -> Progress | None:
        """The progress at the sample `supervise` last saw (None: not steering), and the
        once-said warning of a leg that cannot be made good (module docstring). Called after
        the sample's setpoint has gone out: nothing here is on the way to the autopilot."""
        if self._at is None or f.route is None or f.plan is None:
            self.progress = None
            return None
        t_s, leg, along_m, cross_m = self._at
        params = self.supervisor.params
        current = self.slow.current
        progress = mission_progress(
            f.running_params,
            f.route.path,
            leg,
            along_m,
            cross_m,
            current,
            params.min_speed_made_good_m_s,
        )
        self.progress = progress
        blocked = progress.blocked_leg
        if blocked is None:
            if self._clear_since_s is None:
                self._clear_since_s = t_s
            if t_s - self._clear_since_s >= params.clear_s:
                self._blocked_said = False
            return progress
        self._clear_since_s = None
        if self._blocked_said:
            return progress
        self._blocked_said = True
        target = f.route.target_wp(blocked)
        label = f"to waypoint {target + 1}/{len(f.plan)}" if target is not None else "final"
        smg = progress.blocked_smg_m_s
        made = (
            f"at most {smg:+.2f} m/s made good"
            if math.isfinite(smg)
            else "its cross current exceeds the top speed"
        )
        self.say(
            Level.WARNING,
            f"no ETA: leg {label} cannot be made good in the estimated current "
            f"({describe_current(current)}): {made}",
        )
        return progress

    def report(self, t_s: float, time_boot_ms: int, supervision: Supervision | None) -> list[Any]:
        """NAMED_VALUE_FLOAT CUR_SPD, CUR_DIR (valid estimate), SMG_LEG and the progress
        (while steering), at 1 Hz of vehicle time (empty between)."""
        if t_s < self._next_report_s:
            return []
        self._next_report_s = t_s + CURRENT_REPORT_S
        est = self.supervisor.estimate
        values: list[tuple[str, float]] = []
        if est.valid:
            values += [("CUR_SPD", est.speed_m_s), ("CUR_DIR", math.degrees(est.direction_rad))]
        if supervision is not None and math.isfinite(supervision.feasibility.measured_smg_m_s):
            values.append(("SMG_LEG", supervision.feasibility.measured_smg_m_s))
        p = self.progress
        if p is not None:
            values += [
                ("DTG_LEG", p.dtg_leg_m),
                ("DTG_MIS", p.dtg_mission_m),
                ("ETA_LEG", p.eta_leg_s if math.isfinite(p.eta_leg_s) else ETA_BLOCKED),
                ("ETA_MIS", p.eta_mission_s if math.isfinite(p.eta_mission_s) else ETA_BLOCKED),
                ("XTE", p.cross_track_m),
            ]
        return [named_value_float_message(name, value, time_boot_ms) for name, value in values]


def describe_current(current: tuple[float, float] | None) -> str:
    """`0.50 m/s towards 090 deg` (None: `none estimated`)."""
    if current is None:
        return "none estimated"
    north, east = current
    direction = math.degrees(math.atan2(east, north)) % 360.0
    return f"{math.hypot(north, east):.2f} m/s towards {direction:03.0f} deg"

"""Engagement: which mission, which leg, and whether to steer at all. Pure.

The companion follows the autopilot's mission only while the autopilot is in GUIDED and
armed (MAVLINK.md: SET_POSITION_TARGET_LOCAL_NED is used only in GUIDED). `Follower` is the
state machine between the link (vehicle status, navigation samples, downloaded missions)
and the guidance core; it returns what to send and what to say, and keeps no clock.

| phase | meaning | setpoints |
|---|---|---|
| `NO_MISSION` | no mission it can follow (none yet, or refused) | none |
| `READY` | a mission, waiting for GUIDED + armed | none |
| `ENGAGED` | following the mission | one per sample |
| `SUSPENDED` | was engaged; the pilot left GUIDED or disarmed, or the autopilot restarted | none |
| `COMPLETE` | final waypoint reached | `hold`: zero velocity + heading held; `release`: none |

Paths (MODEL.md §3, paper §6): on first engagement the vehicle's position is the zeroth
waypoint (or, with `first_leg_from: first_waypoint`, the path starts at waypoint 1). On
resuming (after a takeover, an autopilot restart, or a new mission while engaged) the path
is re-planned from wherever the vehicle is to the waypoint it was heading for, then the rest
of the mission: SELOS's large-offset approach is made for exactly this. A new mission with
the same waypoints (re-uploaded, or seen again after a restart) keeps the progress. The
same after a link outage longer than the autopilot's setpoint timeout (a gap between two
samples of more than 3 s of vehicle time): the autopilot stopped steering and the vehicle
drifted, perhaps past the waypoint it was heading for, so the route is re-planned from
where the vehicle is to that waypoint (a shorter gap carries on along the same route).

Engaging from rest (`velocity_setpoint: path`, docs/MODEL.md §11): a fully actuated
autopilot stops the vehicle itself when it enters GUIDED or is armed there (ArduSub: a
position hold at its stopping point), but its thrusters give nothing for the first half
second after arming and its velocity integrator has not learnt the current yet. A path
planned from where the vehicle is at that instant is left behind while the vehicle is still
carried off at the current's speed (1 m on ArduSub SITL in a 1 m/s current, measured). So
while the vehicle moves faster than `REST_SPEED_M_S` over ground, the follower waits (no
setpoints: the autopilot's hold brakes it), at most `REST_WAIT_S` of vehicle time, and plans
the route from where it has come to rest. `surge` and `course` engage at once: an
underactuated vehicle cannot be held still across a current.

Turning on the line (`surge`, docs/MODEL.md §13.8): engaged with its bow more than
`TURN_ON_LINE_RAD` from the guidance's heading (held facing upstream, the leg downstream),
the vehicle turns with a position target at its foot on the leg and its ground velocity
along the leg (`on_line_setpoint`), so the autopilot holds the line across and the water
carries it along, until the bow is within `TURN_ON_LINE_DONE_RAD`; once per engagement.

Depth (docs/MODEL.md §10): with waypoint depths (`MissionPlan.depths_m`), each route gets a
depth profile (`companion.core.depth`) starting at the vehicle's depth where it engages,
and the setpoint's vz is the depth law's; a mission without depths streams vz = 0 (the
autopilot holds the depth it is at), as before depths existed.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, replace
from typing import Final

from companion.core.angles import ssa
from companion.core.crab import current_triangle
from companion.core.depth import DepthOutput, DepthParams, DepthProfile, along_speed, depth_step
from companion.core.geometry import MIN_LEG_LENGTH_M, Leg
from companion.core.guidance import (
    Guidance,
    GuidanceOutput,
    GuidanceState,
    NavSample,
    Path,
    build_path,
)
from companion.core.guidance_params import FirstLeg, GuidanceParams, VelocitySetpoint
from companion.errors import MissionError
from companion.missions.model import MAV_CMD_NAV_WAYPOINT, Mission
from companion.missions.waypoints import NedWaypoint, waypoint_depths, waypoints_ned_from_mission
from companion.settings import AUTOPILOT_SETPOINT_TIMEOUT_S, EndAction

#: `path`: the vehicle is at rest for engaging below this ground speed (m/s; ArduSub SITL's
#: hold brakes a vehicle carried at 1 m/s to this in about 1.5 s of thrust).
REST_SPEED_M_S: Final = 0.2
#: ... and the follower engages after this much vehicle time at most, at rest or not (s).
REST_WAIT_S: Final = 5.0
#: `surge`: engaged with the bow this far from its command, the vehicle turns on the line
#: (`on_line_setpoint`, docs/MODEL.md §13.8) ...
TURN_ON_LINE_RAD: Final = math.radians(90.0)
#: ... until the bow is within this of it; then the guidance's setpoints.
TURN_ON_LINE_DONE_RAD: Final = math.radians(30.0)


class Phase(enum.Enum):
    NO_MISSION = "no_mission"
    READY = "ready"
    ENGAGED = "engaged"
    SUSPENDED = "suspended"
    COMPLETE = "complete"


class Level(enum.IntEnum):
    """Importance of an event (mapped to STATUSTEXT severities by the shell)."""

    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6


@dataclass(frozen=True, slots=True)
class Event:
    level: Level
    text: str


@dataclass(frozen=True, slots=True)
class MissionPlan:
    """A downloaded mission as waypoints in local NED about the origin.

    `seqs[i]` is the mission sequence number of `waypoints[i]` (for MISSION_SET_CURRENT);
    `depths_m[i]` its depth (m, down), None for a mission without depths.
    """

    waypoints: tuple[NedWaypoint, ...]
    seqs: tuple[int, ...]
    warnings: tuple[str, ...] = ()
    depths_m: tuple[float, ...] | None = None

    @classmethod
    def from_mission(
        cls, mission: Mission, origin_lat_deg: float, origin_lon_deg: float
    ) -> MissionPlan:
        """The plan of `mission`, the same conversion the offline runs use.

        Raises MissionError naming the item for navigation commands it cannot follow.
        """
        waypoints, warnings = waypoints_ned_from_mission(
            mission, origin_lat_deg, origin_lon_deg, source="mission"
        )
        # waypoints_ned_from_mission keeps NAV_WAYPOINTs in order and refuses every other
        # navigation command, so the NAV_WAYPOINT items are the waypoints, one to one.
        seqs = tuple(item.seq for item in mission.items if item.command == MAV_CMD_NAV_WAYPOINT)
        depths, depth_warnings = waypoint_depths(mission, source="mission")
        if len(seqs) != len(waypoints) or (depths is not None and len(depths) != len(seqs)):
            raise MissionError("mission: waypoint count mismatch")  # pragma: no cover
        return cls(tuple(waypoints), seqs, (*warnings, *depth_warnings), depths)

    def __len__(self) -> int:
        return len(self.waypoints)


def _same_route(a: MissionPlan, b: MissionPlan) -> bool:
    """The same waypoints at the same depths: progress carries over from one to the other."""
    return a.waypoints == b.waypoints and a.depths_m == b.depths_m


@dataclass(frozen=True, slots=True)
class Route:
    """The path being followed and, for each of its points, the mission waypoint index
    (None for the vehicle's position at engagement)."""

    path: Path
    wp_index: tuple[int | None, ...]

    def target_wp(self, leg: int) -> int | None:
        """Index of the mission waypoint leg `leg` heads for (None when finished)."""
        return self.wp_index[leg + 1] if leg + 1 < len(self.wp_index) else None


def plan_route(
    plan: MissionPlan,
    params: GuidanceParams,
    *,
    from_wp: int,
    vehicle_ne_m: tuple[float, float],
    first_engagement: bool,
) -> Route:
    """The route from the vehicle to `plan.waypoints[from_wp]` and on (module docstring)."""
    remaining = plan.waypoints[from_wp:]
    if not remaining:
        raise ValueError(f"no waypoint left from index {from_wp}")
    points = [(w.north_m, w.east_m) for w in remaining]
    radii = tuple(w.acceptance_radius_m for w in remaining)
    speeds = tuple(w.speed_m_s for w in remaining)
    start_at_waypoint = (
        first_engagement
        and from_wp == 0
        and params.first_leg_from is FirstLeg.FIRST_WAYPOINT
        and len(points) >= 2
    )
    if start_at_waypoint:
        path = build_path(
            points,
            first_leg_from=FirstLeg.FIRST_WAYPOINT,
            vehicle_ne_m=vehicle_ne_m,
            acceptance_radii_m=radii,
            speeds_m_s=speeds,
        )
        return Route(path, tuple(range(len(points))))
    path = build_path(
        points,
        first_leg_from=FirstLeg.VEHICLE,
        vehicle_ne_m=vehicle_ne_m,
        acceptance_radii_m=radii,
        speeds_m_s=speeds,
    )
    return Route(path, (None, *range(from_wp, len(plan.waypoints))))


@dataclass(frozen=True, slots=True)
class Setpoint:
    """Velocity over ground in NED and the heading to hold (MAVLINK.md "Setpoints"), the
    vertical velocity (down positive) of the depth law, and with `velocity_setpoint: path` a
    position in local NED too (None: velocity only)."""

    vel_north_m_s: float
    vel_east_m_s: float
    yaw_rad: float
    vel_down_m_s: float = 0.0
    north_m: float | None = None
    east_m: float | None = None


@dataclass(frozen=True, slots=True)
class Step:
    """The follower's answer to one navigation sample.

    | field | meaning |
    |---|---|
    | output | the guidance output (None when not following) |
    | setpoint | what to send (None: send nothing) |
    | events | what to say (STATUSTEXT, log) |
    | route | a route planned at this sample (log `/mission/path`), else None |
    | target_seq | mission seq of a newly active target waypoint (MISSION_SET_CURRENT) |
    | depth | the depth law's output (None when not following or no depth measured) |
    """

    output: GuidanceOutput | None = None
    setpoint: Setpoint | None = None
    events: tuple[Event, ...] = ()
    route: Route | None = None
    target_seq: int | None = None
    depth: DepthOutput | None = None


def on_line_setpoint(leg: Leg, sample: NavSample, yaw_rad: float, vel_down_m_s: float) -> Setpoint:
    """A turn on the line (docs/MODEL.md §13.8): the position target is the vehicle's foot
    on the leg's line and the velocity its ground velocity along the leg, so the autopilot's
    position loop acts only across the leg (on what the bow can push) while the water
    carries the vehicle along it, and the heading turns to `yaw_rad`."""
    along_m = (sample.north_m - leg.start_north_m) * leg.cos_alpha + (
        sample.east_m - leg.start_east_m
    ) * leg.sin_alpha
    speed_m_s = sample.vel_north_m_s * leg.cos_alpha + sample.vel_east_m_s * leg.sin_alpha
    return Setpoint(
        speed_m_s * leg.cos_alpha,
        speed_m_s * leg.sin_alpha,
        yaw_rad,
        vel_down_m_s=vel_down_m_s,
        north_m=leg.start_north_m + along_m * leg.cos_alpha,
        east_m=leg.start_east_m + along_m * leg.sin_alpha,
    )


def seed_crab(
    params: GuidanceParams, path: Path, sample: NavSample, current_ned_m_s: tuple[float, float]
) -> GuidanceState:
    """The guidance's first state when it engages with the current known (docs/MODEL.md
    §13.8): the measured crab (32)-(33) and ground sway filters start at the current
    triangle's (C2)-(C3) for the first leg's course at its speed, as if the vehicle had
    been on that leg already; the first sample then takes no filter step (its time is the
    state's). Without this the filters start from the drift, a ground velocity across a
    bow that is not yet turned into the current (a crab of 90 deg and no surge). With
    `crab_source: current` the heading comes from the triangle anyway and this only
    starts the fallback right."""
    index = next((i for i, g in enumerate(path.legs) if g.length_m >= MIN_LEG_LENGTH_M), None)
    if index is None:
        return GuidanceState()
    leg = path.legs[index]
    leg_speed = path.speeds_m_s[index + 1]  # the leg's own (DO_CHANGE_SPEED), else U_d
    speed = params.speed_m_s if leg_speed is None else leg_speed
    crab, along_m_s = current_triangle(params, leg.alpha_rad, speed, *current_ned_m_s)
    return GuidanceState(
        t_prev_s=sample.t_s,
        beta_f_rad=crab,
        sway_f_m_s=along_m_s * math.sin(crab),
        hold_yaw_rad=ssa(sample.yaw_rad),
    )


class Follower:
    """The engagement state machine (module docstring). All inputs are arguments."""

    def __init__(
        self,
        params: GuidanceParams,
        *,
        end_action: EndAction = EndAction.HOLD,
        depth_params: DepthParams | None = None,
    ) -> None:
        self.params = params
        self.end_action = end_action
        self.phase = Phase.NO_MISSION
        self.plan: MissionPlan | None = None
        self.route: Route | None = None
        self._guidance: Guidance | None = None
        #: Index of the mission waypoint being headed for (len(plan) when complete).
        self.progress = 0
        #: Whether the vehicle was engaged since the autopilot (re)booted: `--engage`
        #: requests GUIDED and arming only before that, never against a pilot's takeover.
        self.engaged_this_boot = False
        self._ever_engaged_plan = False
        self._t_engaged_s: float | None = None
        self._last_target_seq: int | None = None
        #: The plan set aside when the mission went away: (plan, progress, engaged).
        self._parked: tuple[MissionPlan, int, bool] | None = None
        self._hold_yaw_rad: float | None = None
        #: Vehicle time of the last sample seen (a longer gap than the autopilot's setpoint
        #: timeout is an outage: `on_sample` re-plans).
        self._last_sample_t_s: float | None = None
        #: Vehicle time the wait for rest began (`path`, module docstring); None: not waiting.
        self._rest_wait_from_s: float | None = None
        #: The depth law's gain and the autopilot's vertical speeds (WPNAV_SPEED_UP / _DN).
        self.depth_params = DepthParams() if depth_params is None else depth_params
        self._profile: DepthProfile | None = None
        self._leg_seen = -1  # the running guidance's leg at the last sample
        #: turning on the line since the engagement (None: not decided yet)
        self._on_line: bool | None = None
        #: The autopilot's MISSION_CURRENT.seq, last seen (`on_autopilot_current`).
        self._autopilot_seq: int | None = None

    @property
    def running_params(self) -> GuidanceParams:
        """The parameters the guidance steers by now (`params` once its leg changes)."""
        return self.params if self._guidance is None else self._guidance.params

    def set_params(self, params: GuidanceParams, *, keep: tuple[str, ...] = ()) -> bool:
        """New guidance parameters (docs/MAVLINK.md "Parameters"): every route planned from
        now on uses them; the running guidance takes them at once, except the fields in
        `keep`, which it keeps until its leg changes. False when the running values and the
        new ones do not make an admissible set together: then all wait for the next leg."""
        self.params = params
        guidance = self._guidance
        if guidance is None:
            return True
        try:
            guidance.params = replace(
                params, **{name: getattr(guidance.params, name) for name in keep}
            )
        except ValueError:  # e.g. a new R_min the running law's gains do not allow
            return False
        return True

    # --- inputs -------------------------------------------------------------------------------

    def set_plan(
        self,
        plan: MissionPlan | None,
        *,
        why: str = "",
        level: Level = Level.ERROR,
        reframed: bool = False,
    ) -> list[Event]:
        """A newly downloaded mission (None: refused or empty, said at `level`); `why` says
        what happened. `reframed`: the same mission re-expressed about a new EKF origin, so
        the progress is kept and the current leg re-planned from the vehicle."""
        if reframed and plan is not None and self.plan is not None and len(plan) == len(self.plan):
            self.plan = plan
            self.route = None
            self._guidance = None
            return [Event(Level.NOTICE, "EKF origin changed: waypoints moved, progress kept")]
        if plan is None:
            was_steering = self.phase in (Phase.ENGAGED, Phase.COMPLETE)
            if self.plan is not None:
                self._parked = (self.plan, self.progress, self._ever_engaged_plan)
            self.plan = None
            self.route = None
            self._guidance = None
            self.progress = 0
            self.phase = Phase.NO_MISSION
            self._ever_engaged_plan = False
            tail = ": setpoints stopped" if was_steering else ""
            return [Event(level, f"no mission to follow{tail}{': ' + why if why else ''}")]
        if self.plan is not None and _same_route(plan, self.plan):
            self.plan = plan
            return []
        parked = self._parked
        self._parked = None
        if self.plan is None and parked is not None and _same_route(parked[0], plan):
            # The same mission back (an autopilot that restarted without it, then got it
            # again): carry on where it was, re-planned from the vehicle.
            self.plan = plan
            self.progress = parked[1]
            self._ever_engaged_plan = parked[2]
            if self.progress >= len(plan):
                self.phase = Phase.COMPLETE  # held at the vehicle's heading (on_sample)
            else:
                self.phase = Phase.SUSPENDED if self._ever_engaged_plan else Phase.READY
            return [Event(Level.INFO, f"mission of {len(plan)} waypoints back: progress kept")]
        self.plan = plan
        self.progress = 0
        self.route = None
        self._guidance = None
        self._ever_engaged_plan = False
        self._last_target_seq = None
        text = f"mission of {len(plan)} waypoints{' (' + why + ')' if why else ''}"
        if self.phase in (Phase.ENGAGED, Phase.COMPLETE):
            self.phase = Phase.ENGAGED  # re-planned from the vehicle at the next sample
            return [Event(Level.NOTICE, f"new {text}: following it from waypoint 1")]
        if self.phase is not Phase.SUSPENDED:
            self.phase = Phase.READY
        return [Event(Level.INFO, f"{text} ready"), *self._start_at_autopilot_current()]

    def on_autopilot_current(self, seq: int) -> list[Event]:
        """The autopilot's MISSION_CURRENT.seq: where a companion that has not engaged yet
        starts (`_start_at_autopilot_current`)."""
        self._autopilot_seq = seq
        return self._start_at_autopilot_current()

    def _start_at_autopilot_current(self) -> list[Event]:
        """A companion started again mid-mission (killed, restarted with the same command
        line) starts at the waypoint the autopilot's current item is, which this companion
        set (MISSION_SET_CURRENT) as it went, not at waypoint 1: only before this process
        has engaged any plan, and only for a waypoint past the first (a new upload resets
        the autopilot's current item to 0)."""
        seq, plan = self._autopilot_seq, self.plan
        if (
            seq is None
            or plan is None
            or self.phase is not Phase.READY
            or self._t_engaged_s is not None
            or seq not in plan.seqs
            or plan.seqs.index(seq) <= self.progress
        ):
            return []
        self.progress = plan.seqs.index(seq)
        self._ever_engaged_plan = True  # engaging resumes towards it, from the vehicle
        return [
            Event(
                Level.NOTICE,
                f"the autopilot's current item is {seq}: "
                f"starting at waypoint {self.progress + 1}/{len(plan)}",
            )
        ]

    def on_vehicle(self, *, guided_and_armed: bool, mode: str, armed: bool) -> list[Event]:
        """The autopilot's mode / arming state (from HEARTBEAT)."""
        if self.phase is Phase.ENGAGED and not guided_and_armed:
            self.phase = Phase.SUSPENDED
            self._guidance = None
            why = "disarmed" if not armed else f"mode {mode}"
            return [Event(Level.WARNING, f"pilot has control ({why}): setpoints stopped")]
        return []

    def on_restart(self) -> list[Event]:
        """The autopilot rebooted: its state is new, the mission's progress is kept."""
        self.engaged_this_boot = False
        if self.phase is Phase.ENGAGED:
            self.phase = Phase.SUSPENDED
            self._guidance = None
        return [Event(Level.WARNING, "autopilot restarted: progress kept, GUIDED and armed needed")]

    def wants_engage(self) -> bool:
        """Whether `--engage` should ask for GUIDED and arming now (module docstring)."""
        return not self.engaged_this_boot and self.phase in (Phase.READY, Phase.SUSPENDED)

    def on_sample(
        self,
        sample: NavSample,
        *,
        guided_and_armed: bool,
        current_ned_m_s: tuple[float, float] | None = None,
        depth_m: float | None = None,
    ) -> Step:
        """One navigation sample (with the current estimate at it, when valid; `depth_m`:
        the vehicle's depth, m, down): engage, steer, hold, or stay silent."""
        last_t_s, self._last_sample_t_s = self._last_sample_t_s, sample.t_s
        if self.plan is None or self.phase is Phase.NO_MISSION or not guided_and_armed:
            self._rest_wait_from_s = None
            return Step()
        events: list[Event] = []
        route = None
        gap_s = 0.0 if last_t_s is None else sample.t_s - last_t_s
        if self.phase is Phase.ENGAGED and gap_s > AUTOPILOT_SETPOINT_TIMEOUT_S:
            # An outage longer than the autopilot's setpoint timeout: it stopped steering
            # and the vehicle drifted, maybe past the waypoint it was heading for (whose
            # leg the waypoint manager would then end at once). Resume towards that
            # waypoint from wherever the vehicle is, as after a takeover (module docstring).
            self._guidance = None
            events.append(
                Event(
                    Level.WARNING,
                    f"no samples for {gap_s:.1f} s, past the autopilot's "
                    f"{AUTOPILOT_SETPOINT_TIMEOUT_S:g} s setpoint timeout: the vehicle drifted",
                )
            )
        if self._guidance is None and self.phase is Phase.COMPLETE:
            # Complete without a guidance to hold with (mission back after a restart).
            if self._hold_yaw_rad is None:
                self._hold_yaw_rad = sample.yaw_rad
            if self.end_action is EndAction.HOLD:
                return Step(setpoint=Setpoint(0.0, 0.0, self._hold_yaw_rad))
            return Step()
        if self._guidance is None or self.phase in (Phase.READY, Phase.SUSPENDED):
            if self._waits_for_rest(sample, events):
                return Step(events=tuple(events))
            route = self._engage(sample, events, depth_m, current_ned_m_s)
        assert self._guidance is not None and self.route is not None
        out = self._guidance.update(sample, current_ned_m_s)
        if out.leg != self._leg_seen:
            # a new leg: parameters held back until now (`set_params`) take effect
            self._leg_seen = out.leg
            self._guidance.params = self.params
        target_seq = None
        if self.phase is Phase.ENGAGED:
            target = self.route.target_wp(out.leg)
            if out.finished or target is None:
                self.phase = Phase.COMPLETE
                self.progress = len(self.plan)
                took = (
                    "" if self._t_engaged_s is None else f" in {out.t_s - self._t_engaged_s:.1f} s"
                )
                events.append(Event(Level.NOTICE, f"mission complete{took}"))
            elif target != self.progress or self._last_target_seq is None:
                self.progress = target
                target_seq = self.plan.seqs[target]
                self._last_target_seq = target_seq
                events.append(
                    Event(Level.INFO, f"waypoint {target + 1}/{len(self.plan)} (item {target_seq})")
                )
        depth = self._depth(sample, out, depth_m)
        setpoint = None
        if self.phase is Phase.ENGAGED or self.end_action is EndAction.HOLD:
            has_position = self._guidance.params.velocity_setpoint is VelocitySetpoint.PATH
            setpoint = Setpoint(
                out.vel_north_cmd_m_s,
                out.vel_east_cmd_m_s,
                out.heading_cmd_rad,
                vel_down_m_s=0.0 if depth is None else depth.vel_down_cmd_m_s,
                north_m=out.target_north_m if has_position else None,
                east_m=out.target_east_m if has_position else None,
            )
            if self.phase is Phase.ENGAGED and self._turns_on_line(out, sample):
                leg = self.route.path.legs[out.leg]
                setpoint = on_line_setpoint(leg, sample, out.heading_cmd_rad, setpoint.vel_down_m_s)
                has_position = True
            if not (
                math.isfinite(setpoint.vel_north_m_s)
                and math.isfinite(setpoint.vel_east_m_s)
                and math.isfinite(setpoint.yaw_rad)
                and math.isfinite(setpoint.vel_down_m_s)
                and (
                    not has_position
                    or (
                        setpoint.north_m is not None
                        and setpoint.east_m is not None
                        and math.isfinite(setpoint.north_m + setpoint.east_m)
                    )
                )
            ):
                events.append(Event(Level.ERROR, "non-finite setpoint from the guidance: not sent"))
                setpoint = None
        return Step(out, setpoint, tuple(events), route, target_seq, depth)

    def _depth(
        self, sample: NavSample, out: GuidanceOutput, depth_m: float | None
    ) -> DepthOutput | None:
        """The depth law at this sample (vz 0 and no command without a depth profile)."""
        if depth_m is None or not math.isfinite(depth_m):
            return None
        profile = self._profile
        if profile is None or self.route is None:
            return DepthOutput(depth_m, math.nan, math.nan, 0.0)
        points = self.route.path.waypoints_ne_m
        speed = along_speed(points, out.leg, sample.vel_north_m_s, sample.vel_east_m_s)
        return depth_step(self.depth_params, profile, out.leg, out.along_track_m, speed, depth_m)

    def skip_leg(self) -> None:
        """Give up the active leg (current policy `skip`, docs/MODEL.md §9): the next
        sample heads for the next waypoint, or completes the mission."""
        if self._guidance is not None and self.phase is Phase.ENGAGED:
            self._guidance.skip_leg()

    # --- internals ----------------------------------------------------------------------------

    def _turns_on_line(self, out: GuidanceOutput, sample: NavSample) -> bool:
        """`surge`: whether this setpoint is a turn on the line (`TURN_ON_LINE_RAD`), decided
        at the first setpoint of an engagement and kept until the bow is round."""
        if self._on_line is False:  # round already: nothing to compute on every sample
            return False
        error = abs(ssa(out.heading_cmd_rad - sample.yaw_rad))
        if self._on_line is None:
            surge = self.running_params.velocity_setpoint is VelocitySetpoint.SURGE
            self._on_line = surge and error > TURN_ON_LINE_RAD
        elif self._on_line and error <= TURN_ON_LINE_DONE_RAD:
            self._on_line = False
        return self._on_line

    def _waits_for_rest(self, sample: NavSample, events: list[Event]) -> bool:
        """`path`: whether to wait for the vehicle to come to rest before engaging (module
        docstring); said once when the wait begins."""
        if self.params.velocity_setpoint is not VelocitySetpoint.PATH:
            return False
        speed = math.hypot(sample.vel_north_m_s, sample.vel_east_m_s)
        start = self._rest_wait_from_s
        if start is None:
            if speed <= REST_SPEED_M_S:
                return False
            self._rest_wait_from_s = sample.t_s
            events.append(
                Event(
                    Level.INFO,
                    f"moving at {speed:.2f} m/s over ground: engaging once the autopilot "
                    f"has stopped it (at most {REST_WAIT_S:g} s)",
                )
            )
            return True
        if speed <= REST_SPEED_M_S or sample.t_s - start >= REST_WAIT_S:
            self._rest_wait_from_s = None
            return False
        return True

    def _engage(
        self,
        sample: NavSample,
        events: list[Event],
        depth_m: float | None,
        current_ned_m_s: tuple[float, float] | None = None,
    ) -> Route:
        """Plan the route from the vehicle's position and start steering along it, the
        measured crab starting from the current's (`seed_crab`) when the current is known."""
        assert self.plan is not None
        first = not self._ever_engaged_plan
        route = plan_route(
            self.plan,
            self.params,
            from_wp=self.progress,
            vehicle_ne_m=(sample.north_m, sample.east_m),
            first_engagement=first,
        )
        self.route = route
        self._guidance = Guidance(self.params, route.path)
        self._on_line = None
        if current_ned_m_s is not None:
            self._guidance.state = seed_crab(self.params, route.path, sample, current_ned_m_s)
        self._leg_seen = -1
        self._profile = None
        depths = self.plan.depths_m
        if depths is not None:
            start = max(depth_m, 0.0) if depth_m is not None and math.isfinite(depth_m) else 0.0
            self._profile = DepthProfile.along(
                route.path.waypoints_ne_m,
                tuple(start if i is None else depths[i] for i in route.wp_index),
            )
        self.phase = Phase.ENGAGED
        self.engaged_this_boot = True
        self._ever_engaged_plan = True
        self._last_target_seq = None
        if first:
            self._t_engaged_s = sample.t_s
            events.append(Event(Level.NOTICE, f"engaged: {len(self.plan)} waypoints"))
        else:
            events.append(
                Event(
                    Level.NOTICE, f"resumed towards waypoint {self.progress + 1}/{len(self.plan)}"
                )
            )
        return route

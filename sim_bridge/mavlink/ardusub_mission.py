"""The simulated ArduSub vehicle's mission: AUTO's plan from the mission store, its current
item and state, its start, pause and resume, and its guidance step. Pure.

A layer of `sim_bridge.mavlink.ardusub.VehicleCore` (its docstring says how AUTO behaves),
on `ardusub_state.VehicleBase`.
"""

from __future__ import annotations

from companion.core.guidance import NavSample
from companion.core.guidance_params import GuidanceParams
from sim_bridge.mavlink.ardusub_state import VehicleBase
from sim_bridge.mavlink.control import AutoRunner, auto_guidance_params, auto_plan
from sim_bridge.mavlink.types import MissionItemReached, MissionState, Reply, Severity, SubMode
from sim_bridge.sim.plant import NO_THRUST


class VehicleMission(VehicleBase):
    """AUTO's mission (see the module docstring)."""

    def _sync_mission(self) -> None:
        """React to a changed mission store: new plan, restart AUTO, new path to log."""
        if self.mission.revision == self._mission_revision:
            return
        self._mission_revision = self.mission.revision
        mission = self.mission.mission
        self._plan, warnings = auto_plan(
            mission, self.scenario.origin_lat_deg, self.scenario.origin_lon_deg
        )
        self.counters["auto_plan_warnings"] += len(warnings)
        self.mission_seq = 1 if mission.items else 0
        self.mission_state = MissionState.NOT_STARTED if self._plan else MissionState.NO_MISSION
        self._auto = None
        located = [wp for wp in self._plan if wp.north_m is not None and wp.east_m is not None]
        self._publish_path(tuple((wp.north_m or 0.0, wp.east_m or 0.0) for wp in located))
        if self.mode is SubMode.AUTO and self.armed:
            self._engage_auto()
        elif self.mode is SubMode.AUTO:
            self._setpoint = NO_THRUST

    def _publish_path(self, path: tuple[tuple[float, float], ...]) -> None:
        self.path_ne_m = tuple((float(n), float(e)) for n, e in path)
        self.path_revision += 1

    def _auto_params(self) -> GuidanceParams:
        speed = self._auto_speed_override_m_s or self.params.auto_speed_m_s
        return auto_guidance_params(
            self.scenario.guidance, speed_m_s=speed, radius_m=self.params.acceptance_radius_m
        )

    def _engage_auto(self) -> None:
        """Start or resume the mission from the current item, from where the vehicle is."""
        if not self._plan:
            self._auto = None
            self._setpoint = NO_THRUST
            return
        last = self._plan[-1].seq
        if self.mission_state is MissionState.COMPLETE or self.mission_seq > last:
            self.mission_seq = self._plan[0].seq
        nav = self.nav()
        start = max(self.mission_seq, self._plan[0].seq)
        start = next(wp.seq for wp in self._plan if wp.seq >= start)
        self.mission_seq = start
        self._auto = AutoRunner(
            self._auto_params(),
            self._plan,
            start,
            (nav.north_m, nav.east_m),
            vehicle_depth_m=self.state.down_m,
        )
        self.mission_state = MissionState.ACTIVE
        self._publish_path(self._auto.path_ne_m)
        self.counters["auto_starts"] += 1

    def _pause_auto(self) -> None:
        self._auto = None
        if self.mission_state is MissionState.ACTIVE:
            self.mission_state = MissionState.PAUSED

    def _set_current(self, seq: int) -> bool:
        count = self.mission.mission.count
        if seq == 0 and count > 1:
            seq = 1
        if not 1 <= seq < count:
            return False
        self.mission_seq = seq
        if self.mission_state is MissionState.COMPLETE:
            self.mission_state = MissionState.NOT_STARTED
        if self._auto is not None:
            self._engage_auto()
        return True

    def _auto_tick(self) -> list[Reply]:
        assert self._auto is not None
        truth = self.nav()
        est = self._estimate(truth)
        sample = NavSample(
            t_s=truth.t_s,
            north_m=est.north_m,
            east_m=est.east_m,
            yaw_rad=est.yaw_rad,
            vel_north_m_s=est.vel_north_m_s,
            vel_east_m_s=est.vel_east_m_s,
        )
        step = self._auto.update(sample, self.params.speed_up_m_s, self.params.speed_down_m_s)
        if self.options.keep_guidance:
            self._guidance_log.append((step.output, self.state.down_m, step.setpoint.depth_m))
        self._setpoint = step.setpoint
        replies = [Reply(None, MissionItemReached(seq)) for seq in step.reached]
        for seq in step.reached:
            replies.append(self._text(Severity.INFO, f"Reached command #{seq}"))
        self.mission_seq = step.current_seq
        if step.finished:
            self._auto = None
            self.mission_state = MissionState.COMPLETE
            replies.append(self._text(Severity.INFO, "Mission complete"))
        return replies

"""`selos-bridge simulate`: one offline closed-loop run, its log messages and metrics.

The run itself is `closedloop.run_closed_loop` (pure); this shell turns its result into
the messages of the MCAP contract (ARCHITECTURE.md) when they are asked for (a log, a
figure) and writes them. The metrics come from the run's columns at once
(`companion.logs.metrics.metrics_from_columns`, the function a log's messages go through
too), not from per-step messages: building those would cost a quarter of the loop.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from companion.core.feasibility import Supervision
from companion.logs.messages import guidance_event_message, guidance_message
from companion.logs.metrics import RunInputs, convergence_time_of, metrics_from_columns
from sim_bridge.sim.closedloop import ClosedLoopResult, run_closed_loop
from sim_bridge.sim.scenario import Scenario

#: Foxglove pose and location are logged at the guidance rate: enough for a track.
NS_PER_S = 1_000_000_000


def run_info(scenario: Scenario) -> dict[str, Any]:
    """A `/run/info` message: what was run, and the limits the metrics need."""
    g = scenario.guidance
    return {
        "scenario": scenario.name,
        "law": g.law.value,
        "sideslip": g.sideslip_feedback,
        "tau_x_max_n": scenario.vehicle.tau_x_max_n,
        "tau_n_max_nm": scenario.vehicle.tau_n_max_nm,
        "origin_lat_deg": scenario.origin_lat_deg,
        "origin_lon_deg": scenario.origin_lon_deg,
        "duration_s": scenario.duration_s,
        "step_s": scenario.sim.step_s,
        "guidance_rate_hz": scenario.sim.guidance_rate_hz,
        "vehicle": scenario.vehicle_name,
        "currents_policy": None if scenario.currents is None else scenario.currents.policy.value,
        "max_speed_m_s": scenario.closed_loop_config().vehicle_max_speed_m_s,
    }


@dataclass(slots=True)
class OfflineRun:
    """One offline run: its result, and its messages built on first use."""

    scenario: Scenario
    result: ClosedLoopResult
    info: dict[str, Any]
    events: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    _sim_states: list[dict[str, Any]] | None = None
    _guidance: list[dict[str, Any]] | None = None

    @property
    def path_ne_m(self) -> list[list[float]]:
        return [[n, e] for n, e in self.result.path.waypoints_ne_m]

    @property
    def sim_states(self) -> list[dict[str, Any]]:
        """The `/sim/state` messages, one per physics step."""
        if self._sim_states is None:
            trace = self.result.trace
            self._sim_states = [trace.row(i) for i in range(len(trace))]
        return self._sim_states

    @property
    def guidance(self) -> list[dict[str, Any]]:
        """The `/guidance/state` messages, one per guidance step."""
        if self._guidance is None:
            result = self.result
            law = self.scenario.guidance.law.value
            supervision: list[Supervision | None] = list(result.supervision) or [None] * len(
                result.guidance
            )
            self._guidance = [
                guidance_message(g, law, sup, depth_m=d[0], depth_cmd_m=d[1])
                for g, sup, d in zip(result.guidance, supervision, self._depths(), strict=True)
            ]
        return self._guidance

    def _depths(self) -> list[tuple[float, float]]:
        """The depth law's (measured, commanded) depth per guidance step; at the surface
        without depths."""
        result = self.result
        return [(d.depth_m, d.depth_cmd_m) for d in result.depth] or [(0.0, math.nan)] * len(
            result.guidance
        )

    def metrics(self) -> dict[str, Any]:
        """The metrics of `companion.logs.metrics`, from the run's columns: the same as from
        its messages (`metrics_from_messages(info, path_ne_m, guidance, sim_states)`)."""
        result = self.result
        trace = result.trace
        outputs = result.guidance
        depths = self._depths()
        info = self.info
        return metrics_from_columns(
            path_ne_m=self.path_ne_m,
            guidance_t_s=[g.t_s for g in outputs],
            t_complete_s=next((g.t_s for g in outputs if g.finished), None),
            depth_error_m=[measured - commanded for measured, commanded in depths],
            t_s=trace.t_s,
            north_m=trace.north_m,
            east_m=trace.east_m,
            inputs=RunInputs(
                tau_x_n=trace.tau_x_n,
                tau_n_nm=trace.tau_n_nm,
                u_r_m_s=trace.u_r_m_s,
                r_rad_s=trace.r_rad_s,
            ),
            tau_x_max_n=info.get("tau_x_max_n"),
            tau_n_max_nm=info.get("tau_n_max_nm"),
            law=info.get("law"),
            sideslip=info.get("sideslip"),
        )

    def convergence_time_s(self) -> float | None:
        """`companion.logs.metrics.convergence_time_s` of the run's guidance samples."""
        return convergence_time_of(
            (g.t_s, g.leg, g.finished, g.cross_track_m) for g in self.result.guidance
        )


def simulate(scenario: Scenario) -> OfflineRun:
    """Run the scenario offline (its messages are built when first asked for)."""
    result = run_closed_loop(scenario.closed_loop_config())
    return OfflineRun(
        scenario=scenario,
        result=result,
        info=run_info(scenario),
        events=[guidance_event_message(e) for e in result.events],
    )


def write_log(run: OfflineRun, path: Path) -> None:
    """Write the run as an MCAP file (ARCHITECTURE.md's topics)."""
    from companion.logs.messages import location_message, pose_message
    from companion.logs.writer import LogWriter
    from companion.missions.geodesy import geodetic_from_ned

    sc = run.scenario
    with LogWriter(path, metadata={"source": "selos-bridge simulate", "scenario": sc.name}) as log:
        log.write("/run/info", 0, run.info)
        log.write(
            "/mission/path",
            0,
            {
                "waypoints_ned_m": run.path_ne_m,
                "origin_lat_deg": sc.origin_lat_deg,
                "origin_lon_deg": sc.origin_lon_deg,
            },
        )
        for msg in run.sim_states:
            log.write("/sim/state", round(msg["t_s"] * NS_PER_S), msg)
        states = run.sim_states
        every = max(1, round(len(states) / max(len(run.guidance), 1)))
        for msg in states[::every]:
            t_ns = round(msg["t_s"] * NS_PER_S)
            log.write(
                "/vehicle/pose",
                t_ns,
                pose_message(
                    msg["t_s"], msg["north_m"], msg["east_m"], msg["down_m"], msg["yaw_rad"]
                ),
            )
            lat, lon = geodetic_from_ned(
                msg["north_m"], msg["east_m"], sc.origin_lat_deg, sc.origin_lon_deg
            )
            log.write(
                "/vehicle/location", t_ns, location_message(msg["t_s"], lat, lon, -msg["down_m"])
            )
        for msg in run.guidance:
            log.write("/guidance/state", round(msg["t_s"] * NS_PER_S), msg)
        for msg in run.events:
            log.write("/guidance/event", round(msg["t_s"] * NS_PER_S), msg)

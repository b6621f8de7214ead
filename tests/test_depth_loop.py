"""The paper mission with depths (2, 5, 5, 1, 1 m), followed by the companion.

1. In process, deterministic: the companion's `Follower` against the bridge's `VehicleCore`
   (its GUIDED reading of type_mask 2503 with vz, its depth loop), one sample and one
   setpoint every 50 ms of vehicle time, as over MAVLink without the transport. It must
   agree with offline `simulate` (which runs the same depth law and ArduSub's vz reading) to
   the float-rounding of the telemetry it skips: the two loops are the same arithmetic.
2. Over UDP (`run_demo`, two processes, in real time: the "depths" run of `realtime_runs`,
   tests/conftest.py): the mission completes with depth RMS <= 0.15 m, and within 0.05 m
   of offline from the same engagement (the transport and timing effects of
   tests/test_sitl_loop.py, which in depth are small: the depth loop is slow). In the
   plane it does as well as the same mission without depths flown at the same time (the
   "clean" run, which saw the same load): each run's xte RMS over offline's from its own
   engagement, the depths' at most 15 % above the plane's. Measured, three runs at once:

   | load average | depth RMS - offline | depths' ratio / plane's |
   |---|---|---|
   | 6-8 (two busy loops and other jobs) | -0.001, -0.000 m | 0.987, 1.004 |
   | 13 (two such trios at once) | +0.007, +0.013 m | 1.056, 1.095 |
   | 11-20 (other jobs; real time not kept) | +0.050 m | 0.863 |

   The 0.05 m is the worst seen; 15 % covers 1.095 with a margin of 1.5.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from companion.core.current_estimate import CurrentEstimator
from companion.core.guidance_params import GuidanceParams
from companion.logs.metrics import distances_to_polyline
from companion.logs.reader import read_log
from companion.logs.report import load_runs
from companion.missions.files import read_mission
from companion.run.engage import Follower, MissionPlan
from sim_bridge.mavlink.ardusub import VehicleCore
from sim_bridge.mavlink.types import (
    CommandRequest,
    MissionCount,
    MissionItemIn,
    MissionRequestOut,
    MissionSetCurrent,
    Peer,
    PositionTarget,
)
from sim_bridge.sim.offline import simulate
from sim_bridge.sim.scenario import load_scenario
from sim_bridge.sim.vehicle import VehicleState

ROOT = Path(__file__).resolve().parent.parent
DEPTHS_YAML = ROOT / "missions" / "paper_depths.yaml"
DEPTHS_WPL = ROOT / "missions" / "paper_depths.waypoints"
PLAIN_YAML = ROOT / "missions" / "paper.yaml"
GCS = Peer(0, 255, 190)
COMPANION = Peer(1, 1, 191)


def in_process_run(scenario_path: Path, mission_path: Path) -> dict[str, float]:
    sc = load_scenario(scenario_path)
    mission = read_mission(mission_path)
    v = VehicleCore(sc)
    items = mission.all_items()
    replies = v.handle(MissionCount(len(items), 0), GCS, 0.0)
    while isinstance(replies[-1].body, MissionRequestOut):
        item = items[replies[-1].body.seq]
        replies = v.handle(MissionItemIn(item.seq, 0, item, True), GCS, 0.0)
    v.handle(CommandRequest(176, (1, 4, 0, 0, 0, 0, 0)), GCS, 0.0)  # GUIDED
    v.handle(CommandRequest(400, (1, 0, 0, 0, 0, 0, 0)), GCS, 0.0)  # arm
    follower = Follower(GuidanceParams())
    follower.set_plan(MissionPlan.from_mission(mission, sc.origin_lat_deg, sc.origin_lon_deg))
    errors: list[float] = []
    track: list[tuple[float, float]] = []
    path = None
    t_end = None
    deepest = 0.0
    shallowest = math.inf
    estimator = CurrentEstimator()  # the companion's: its estimate gives the crab angle
    for _ in range(4000):
        nav = v.nav()
        est = estimator.update(
            nav.t_s, nav.yaw_rad, nav.vel_north_m_s, nav.vel_east_m_s, nav.water_speed_m_s
        )
        step = follower.on_sample(
            nav,
            guided_and_armed=True,
            current_ned_m_s=(est.north_m_s, est.east_m_s) if est.valid else None,
            depth_m=v.state.down_m,
        )
        if step.route is not None and path is None:
            path = step.route.path.waypoints_ne_m
        if step.setpoint is not None:
            sp = step.setpoint
            v.handle(
                PositionTarget(
                    1, 2503, 0.0, 0.0, 0.0, sp.vel_north_m_s, sp.vel_east_m_s, sp.vel_down_m_s,
                    sp.yaw_rad, 0.0,
                ),
                COMPANION,
                0.0,
            )  # fmt: skip
        if step.target_seq is not None:
            v.handle(MissionSetCurrent(step.target_seq), COMPANION, 0.0)
        if step.depth is not None and math.isfinite(step.depth.depth_error_m):
            errors.append(step.depth.depth_error_m)
        track.append((v.state.north_m, v.state.east_m))
        if step.output is not None and step.output.finished:
            t_end = nav.t_s
            break
        v.advance(5)
        deepest = max(deepest, v.state.down_m)
        shallowest = min(shallowest, v.state.down_m)
    assert path is not None and t_end is not None
    p = np.asarray(track)
    d = distances_to_polyline(p[:, 0], p[:, 1], path)
    return {
        "mission_time_s": t_end,
        "xte_rms_m": float(np.sqrt(np.mean(d * d))),
        "depth_rms_m": float(np.sqrt(np.mean(np.square(errors)))) if errors else math.nan,
        "deepest_m": deepest,
        "shallowest_m": shallowest,
    }


def test_in_process_bridge_loop_agrees_with_offline_in_depth_and_plane() -> None:
    bridge = in_process_run(DEPTHS_YAML, DEPTHS_WPL)
    offline = simulate(load_scenario(DEPTHS_YAML)).metrics()
    plain = simulate(load_scenario(PLAIN_YAML)).metrics()
    assert bridge["mission_time_s"] == pytest.approx(offline["mission_time_s"], abs=0.051)
    assert bridge["depth_rms_m"] == pytest.approx(offline["depth_rms_m"], abs=0.002)
    assert bridge["xte_rms_m"] == pytest.approx(offline["xte_rms_m"], abs=0.002)
    assert bridge["depth_rms_m"] <= 0.15
    # the heave is decoupled: with or without depths the plane is the same (to the 1e-7
    # degree rounding of the mission file's waypoints, under 1 cm)
    assert offline["xte_rms_m"] == pytest.approx(plain["xte_rms_m"], abs=1e-3)
    assert offline["mission_time_s"] == pytest.approx(plain["mission_time_s"], abs=0.051)
    assert bridge["shallowest_m"] >= 0.0 and bridge["deepest_m"] < 5.3


#: The depths' horizontal RMS over offline's from its engagement may exceed the plane's
#: (the same ratio of the mission without depths, flown at the same time) by this factor
#: (the module docstring's measurements).
DEPTH_PLANE_MARGIN = 1.15
#: Depth RMS over UDP against offline from the same engagement (m).
DEPTH_RMS_TOLERANCE_M = 0.05


def offline_from_the_engagement(run_dir: Path, scenario_path: Path) -> dict[str, Any]:
    """Offline's metrics from the bridge's ground truth at the run's engagement (the vehicle
    drifts at the surface until engaged)."""
    data = load_runs([run_dir / "companion.mcap", run_dir / "bridge.mcap"])
    t_engage = data.guidance[0]["t_s"]
    truth = min(data.sim_states, key=lambda s: abs(s["t_s"] - t_engage))
    assert truth["down_m"] == 0.0 and min(s["down_m"] for s in data.sim_states) >= 0.0
    start = VehicleState(truth["north_m"], truth["east_m"], truth["yaw_rad"])
    return simulate(dataclasses.replace(load_scenario(scenario_path), initial=start)).metrics()


@pytest.mark.integration
@pytest.mark.slow
def test_over_udp_the_companion_follows_the_depths(realtime_runs) -> None:
    run = realtime_runs["depths"]
    result = run.done()
    sitl = result.metrics
    assert sitl is not None, result.problem
    assert sitl["completed"]
    assert sitl["depth_rms_m"] is not None and sitl["depth_rms_m"] <= 0.15
    # the companion read the autopilot's vertical speed limits (the bridge's defaults)
    log = read_log(run.out_dir / "companion.mcap")
    events = [m["text"] for _, m in log.topic("/companion/event")]
    assert "WPNAV_SPEED_UP 250 cm/s: vz limit of the depth law" in events
    assert "WPNAV_SPEED_DN 150 cm/s: vz limit of the depth law" in events
    # in depth: offline from the same engagement
    offline = offline_from_the_engagement(run.out_dir, DEPTHS_YAML)
    why = f"SITL {sitl}, offline {offline}"
    assert sitl["depth_rms_m"] == pytest.approx(offline["depth_rms_m"], abs=DEPTH_RMS_TOLERANCE_M)
    # in the plane: as well as the mission without depths, under the same load
    clean = realtime_runs["clean"]
    plain = clean.done().metrics
    assert plain is not None and plain["completed"], clean.result.problem
    plain_offline = offline_from_the_engagement(clean.out_dir, PLAIN_YAML)
    depths_ratio = sitl["xte_rms_m"] / offline["xte_rms_m"]
    plain_ratio = plain["xte_rms_m"] / plain_offline["xte_rms_m"]
    why += f"; depths {depths_ratio:.4f}, plane {plain_ratio:.4f} of offline"
    assert depths_ratio <= DEPTH_PLANE_MARGIN * plain_ratio, why

"""The full loop, bridge and companion as two processes over UDP, against offline `simulate`.

`sim_bridge.lab.demo.run_demo` (what `make demo` runs) at --speedup 1: upload, engagement,
the paper mission to completion, report (the "clean" run of `realtime_runs`,
tests/conftest.py, made alongside two others). Three checks.

1. Replay. The companion's log holds every navigation sample it used and every setpoint it
   sent. Fed through the same guidance, the samples give the logged commands exactly: the
   companion computes what an offline run computes from the same inputs. Everything else
   below is transport and timing.

2. Offline from the same engagement. Before it is engaged the vehicle is disarmed and
   drifts with the current (u_r = v_r = r = 0), so the SITL run from engagement on is the
   offline initial-value problem started from the bridge's ground truth at that instant
   (the zeroth waypoint is the engagement position in both). What remains:

   | source | effect |
   |---|---|
   | setpoints applied at the bridge's next 20 Hz control tick | 0-50 ms more loop delay |
   | the processes' own delays, compensated by the lead (docs/MODEL.md §12) | a few ms |
   | telemetry in float32 | ~1e-6 m, m/s at 30 m: nothing |
   | wall-clock stalls (machine load) | as long in vehicle time, open loop |

   In real time a stall of the machine costs the loop as much vehicle time as wall time:
   tens of milliseconds, where at --speedup 5 it cost five times that (with other test
   sessions running, up to +3.2 s of mission time, +0.023 m of xte RMS, +0.22 m of xte
   max, +13 % of energy). Measured at 1x on this 2-core machine, three runs at once
   (mission time, xte RMS, xte max, energy, saturation):

   | load average | runs | mission time | xte RMS | xte max | energy | saturation |
   |---|---|---|---|---|---|---|
   | 6-8 (1) | 4 | -0.16..-0.06 s | -0.001..+0.001 m | +0.000..+0.002 m | < 0.4 % | < 0.011 |
   | 11-20 (2) | 3 | -1.42..-0.52 s | -0.008..+0.015 m | -0.05..+0.03 m | < 2.4 % | < 0.014 |

   (1) two busy loops and other jobs; (2) other jobs, the bridge falling behind real time.
   The tolerances are about twice the worst: 3 s, 0.03 m, 0.1 m, 5 %, 0.03.

3. Offline exactly as `selos-bridge simulate` runs it (engaged at t = 0 at the scenario's
   start). The SITL vehicle drifts at 1 m/s until engaged (0.2-3 s of vehicle time), so its
   first leg starts up to ~3 m further north-east: mission time within 5 s, xte RMS within
   0.1 m, and below MODEL.md §7's acceptance level of 0.35 m.
"""


from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path

import pytest

from companion.core.feasibility import CurrentsParams, CurrentSupervisor
from companion.core.guidance import Guidance, NavSample
from companion.core.guidance_params import GuidanceParams
from companion.core.latency import predict
from companion.core.progress import SlowCurrent, mission_progress
from companion.logs.messages import guidance_message
from companion.logs.reader import read_log
from companion.logs.report import load_runs
from companion.missions.files import read_mission
from companion.run.engage import MissionPlan, plan_route
from sim_bridge.sim.offline import simulate
from sim_bridge.sim.scenario import load_scenario
from sim_bridge.sim.vehicle import VehicleState

ROOT = Path(__file__).resolve().parent.parent
#: Offline from the same engagement, the tolerances of check 2 (the module docstring).
SAME_ENGAGEMENT = {
    "mission_time_s": 3.0,
    "xte_rms_m": 0.03,
    "xte_max_m": 0.1,
    "saturation_fraction": 0.03,
}
ENERGY_RTOL = 0.05


@pytest.mark.integration
@pytest.mark.slow
def test_the_full_loop_completes_the_paper_mission_like_offline(realtime_runs, paper_yaml) -> None:
    run = realtime_runs["clean"]
    result = run.done()
    sitl = result.metrics
    assert sitl is not None, result.problem
    assert sitl["completed"] and (sitl["law"], sitl["sideslip"]) == ("selos_continuous", True)
    tmp_path = run.out_dir
    log = read_log(tmp_path / "companion.mcap")

    # 1. replay: the logged samples through the guidance give the logged commands, exactly
    guidance = [m for _, m in log.topic("/guidance/state")]
    setpoints = [m for _, m in log.topic("/companion/setpoint")]
    first_route = log.topic("/mission/path")[0][1]["waypoints_ned_m"]
    scenario = load_scenario(paper_yaml)
    params = GuidanceParams()
    plan = MissionPlan.from_mission(
        read_mission(ROOT / "missions" / "paper.waypoints"),
        scenario.origin_lat_deg,
        scenario.origin_lon_deg,
    )
    route = plan_route(plan, params, from_wp=0, vehicle_ne_m=tuple(first_route[0]),
                       first_engagement=True)  # fmt: skip
    replay = Guidance(params, route.path)
    currents = CurrentSupervisor(CurrentsParams(), params.water_speed_max_m_s or math.inf)
    slow = SlowCurrent()  # the averaged estimate the progress is predicted in
    navs = [m for _, m in log.topic("/vehicle/nav")]
    for nav in navs:  # the estimate runs from the first sample, engaged or not
        if nav["t_s"] >= guidance[0]["t_s"]:
            break
        est = currents.observe(nav["t_s"], nav["yaw_rad"], nav["vel_north_m_s"],
                               nav["vel_east_m_s"], nav["water_speed_m_s"])  # fmt: skip
        slow.update(nav["t_s"], est)
    samples = [m for m in navs if m["t_s"] >= guidance[0]["t_s"]]
    assert len(samples) == len(guidance) == len(setpoints)
    for nav, logged, sent in zip(samples, guidance, setpoints, strict=True):
        # the companion's order: the current estimate, the guidance with it, the supervisor
        est = currents.observe(nav["t_s"], nav["yaw_rad"], nav["vel_north_m_s"],
                               nav["vel_east_m_s"], nav["water_speed_m_s"])  # fmt: skip
        slow.update(nav["t_s"], est)
        measured = NavSample(nav["t_s"], nav["north_m"], nav["east_m"], nav["yaw_rad"],
                             nav["vel_north_m_s"], nav["vel_east_m_s"],
                             nav["water_speed_m_s"])  # fmt: skip
        out = replay.update(  # steered from where the link's delay says the vehicle will be
            predict(measured, nav["yaw_rate_rad_s"], nav["lead_s"]),
            (est.north_m_s, est.east_m_s) if est.valid else None,
        )
        alpha = route.path.legs[out.leg].alpha_rad if not out.finished else 0.0
        sup = currents.supervise(out, alpha, nav["vel_north_m_s"], nav["vel_east_m_s"], "")
        assert not sup.holding and sup.event is None  # 1 m/s: every leg can be made good
        progress = mission_progress(
            params, route.path, out.leg, out.along_track_m, out.cross_track_m, slow.current,
            CurrentsParams().min_speed_made_good_m_s,
        )  # fmt: skip
        replayed = guidance_message(
            out, "selos_continuous", sup, depth_m=nav["down_m"], progress=progress
        )
        assert {k: None if v != v else v for k, v in replayed.items()} == logged  # NaN is null
        assert (out.vel_north_cmd_m_s, out.vel_east_cmd_m_s, out.heading_cmd_rad) == (
            sent["vel_north_m_s"], sent["vel_east_m_s"], sent["yaw_rad"],
        )  # fmt: skip
    raw = log.mavlink
    assert {f.direction for f in raw} == {"in", "out"}
    sent_frames = [f for f in raw if f.direction == "out" and f.data[7:10] == bytes([84, 0, 0])]
    assert len(sent_frames) == len(setpoints)  # SET_POSITION_TARGET_LOCAL_NED (84), each

    # 2. offline from the same engagement
    data = load_runs([tmp_path / "companion.mcap", tmp_path / "bridge.mcap"])
    t_engage = data.guidance[0]["t_s"]
    # the last state before the first setpoint can act (a nearer one just after it may
    # already have the thrust: a loaded bridge takes the setpoint within its 20 ms step)
    truth = max((s for s in data.sim_states if s["t_s"] <= t_engage), key=lambda s: s["t_s"])
    assert t_engage - truth["t_s"] <= 0.021  # /sim/state every 20 ms
    assert (truth["u_r_m_s"], truth["v_r_m_s"], truth["r_rad_s"]) == (0.0, 0.0, 0.0)  # drifting
    same_start = dataclasses.replace(
        scenario, initial=VehicleState(truth["north_m"], truth["east_m"], truth["yaw_rad"])
    )
    offline = simulate(same_start).metrics()
    assert offline["completed"]
    gap = max(b["t_s"] - a["t_s"] for a, b in itertools.pairwise(samples))
    why = f"SITL {sitl}, offline {offline}, longest telemetry gap {gap:.2f} s"
    for key, tolerance in SAME_ENGAGEMENT.items():
        assert sitl[key] == pytest.approx(offline[key], abs=tolerance), f"{key}: {why}"
    assert sitl["energy_kj"] == pytest.approx(offline["energy_kj"], rel=ENERGY_RTOL), why

    # 3. offline as `simulate` runs it
    plain = simulate(scenario).metrics()
    assert sitl["mission_time_s"] == pytest.approx(plain["mission_time_s"], abs=5.0), why
    assert sitl["xte_rms_m"] == pytest.approx(plain["xte_rms_m"], abs=0.1), why
    assert sitl["xte_rms_m"] < 0.35  # MODEL.md §7

"""Depth: the heave physics, the autopilot's depth behaviour, depth telemetry, the depth law.

Every number below is derived by hand from the Girona 500 estimates
(sim_bridge/sim/vehicles/girona500.yaml): m_z = 290 kg, z_w = 40 N s/m, z_ww = 400 kg/m,
tau_z_max = 150 N, buoyancy B = 10 N (up). Heave: m_z w' = tau_z - B - (z_w + z_ww |w|) w.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.core.depth import DepthConfig, DepthParams, DepthProfile, along_speed, depth_step
from companion.missions.files import read_mission
from companion.missions.model import (
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT,
    MAV_FRAME_LOCAL_NED,
    MissionItem,
    item_depth_m,
)
from companion.missions.waypoints import mission_from_waypoints_ned, waypoint_depths
from companion.run.engage import Follower, MissionPlan
from sim_bridge.mavlink.ardusub import VehicleCore
from sim_bridge.mavlink.encode import encode_telemetry
from sim_bridge.mavlink.telemetry import Msg
from sim_bridge.mavlink.types import (
    AttitudeTarget,
    CommandRequest,
    MissionCount,
    MissionItemIn,
    MissionRequestOut,
    ParamSet,
    Peer,
    PositionTarget,
    SubMode,
)
from sim_bridge.sim.plant import Setpoint, plant_step
from sim_bridge.sim.scenario import Scenario, load_scenario
from sim_bridge.sim.vehicle import VehicleParams, VehicleState, heave_rk4_step

ROOT = Path(__file__).resolve().parent.parent
GCS = Peer(0, 255, 190)
COMPANION = Peer(1, 1, 191)
MASK_POSITION_ONLY = 3576  # MAVProxy's `position`: velocity, accel, yaw, yaw rate ignored
MASK_VELOCITY_YAW = 2503


@pytest.fixture(scope="module")
def paper() -> Scenario:
    return load_scenario(ROOT / "missions" / "paper.yaml")


@pytest.fixture(scope="module")
def girona(paper: Scenario) -> VehicleParams:
    return paper.vehicle


# --- open-loop heave physics ------------------------------------------------------------------


def open_loop(vp: VehicleParams, down_m: float, tau_z_n: float, seconds: float) -> list[float]:
    """Depth every 0.01 s from rest with the vertical thrust held."""
    z, w = down_m, 0.0
    out = [z]
    for _ in range(round(seconds / 0.01)):
        z, w = heave_rk4_step(vp, z, w, tau_z_n, 0.01)
        out.append(z)
    return out


def test_idle_the_buoyant_vehicle_rises_at_its_terminal_speed(girona: VehicleParams) -> None:
    # B = z_w w + z_ww w^2: w = (-40 + sqrt(40^2 + 4 * 400 * 10)) / 800 = 0.11583 m/s up;
    # from rest the first acceleration is B / m_z = 10 / 290 = 0.03448 m/s^2 upwards.
    w_terminal = (-40.0 + math.sqrt(40.0**2 + 4 * 400.0 * 10.0)) / 800.0
    assert w_terminal == pytest.approx(0.11583, abs=1e-5)
    _, w = heave_rk4_step(girona, 10.0, 0.0, 0.0, 0.01)
    assert w / 0.01 == pytest.approx(-10.0 / 290.0, rel=1e-2)
    depths = open_loop(girona, 10.0, 0.0, 40.0)
    assert (depths[-101] - depths[-1]) / 1.0 == pytest.approx(w_terminal, rel=1e-3)


def test_thrust_equal_to_the_buoyancy_holds_the_depth(girona: VehicleParams) -> None:
    depths = open_loop(girona, 5.0, 10.0, 30.0)
    assert max(abs(d - 5.0) for d in depths) < 1e-12


def test_full_thrust_down_reaches_the_damping_limited_speed(girona: VehicleParams) -> None:
    # tau_z_max - B = 140 N = 40 w + 400 w^2: w = (-40 + sqrt(1600 + 224000)) / 800 = 0.5438.
    depths = open_loop(girona, 0.0, 1e6, 20.0)  # saturated to 150 N
    assert (depths[-1] - depths[-101]) == pytest.approx(0.54378, rel=1e-3)


def test_the_surface_is_a_hard_limit(girona: VehicleParams) -> None:
    depths = open_loop(girona, 0.5, -150.0, 10.0)  # full thrust up from 0.5 m
    assert min(depths) >= 0.0 and depths[-1] < 0.01  # the target is the surface, not above
    z, w = heave_rk4_step(girona, 0.0, -0.3, -150.0, 0.01)
    assert (z, w) == (0.0, 0.0)  # no velocity through it


def test_at_rest_at_the_surface_the_horizontal_step_is_the_3dof_one(paper: Scenario) -> None:
    s = VehicleState(5.0, 5.0, 0.1, 0.8, 0.1, 0.05)
    vp, g = paper.vehicle, paper.gains
    plain, tx, tn = plant_step(vp, g, s, Setpoint(0.9, 0.3, 0.2), 0.7, 0.7, 0.01)
    held = Setpoint(0.9, 0.3, 0.2, heave=True, depth_m=0.0)
    at_surface, tx2, tn2 = plant_step(paper.vehicle, paper.gains, s, held, 0.7, 0.7, 0.01)
    assert (plain, tx, tn) == (at_surface, tx2, tn2)
    assert (plain.down_m, plain.w_m_s) == (0.0, 0.0)
    # and the heave does not touch the horizontal state at depth either (decoupled)
    deep = VehicleState(5.0, 5.0, 0.1, 0.8, 0.1, 0.05, down_m=3.0, w_m_s=0.2)
    dived, _, _ = plant_step(
        paper.vehicle, paper.gains, deep, Setpoint(0.9, 0.3, 0.2, heave=True, depth_m=4.0),
        0.7, 0.7, 0.01,
    )  # fmt: skip
    horizontal = (dived.north_m, dived.east_m, dived.yaw_rad, dived.u_r_m_s)
    assert horizontal == (plain.north_m, plain.east_m, plain.yaw_rad, plain.u_r_m_s)
    assert dived.down_m > 3.0


# --- the autopilot's depth behaviour (the bridge's vehicle, in process) -----------------------


def command(v: VehicleCore, cmd: int, *params: float) -> None:
    padded = (list(params) + [0.0] * 7)[:7]
    v.handle(CommandRequest(cmd, tuple(padded)), GCS, 0.0)  # type: ignore[arg-type]


def armed_in(scenario: Scenario, mode: SubMode, **state: float) -> VehicleCore:
    v = VehicleCore(scenario)
    if state:
        v.state = VehicleState(**state)
    command(v, 176, 1, int(mode))
    command(v, 400, 1)
    assert (v.mode, v.armed) == (mode, True)
    return v


def run(v: VehicleCore, seconds: float) -> list[float]:
    """Depths every 0.1 s of vehicle time."""
    out = []
    for _ in range(round(seconds * 10)):
        v.advance(10)
        out.append(v.state.down_m)
    return out


@pytest.mark.parametrize("frame", [8, 7, 9])  # BODY_NED (MAVProxy), LOCAL_OFFSET, BODY_OFFSET
def test_mavproxy_position_3_0_1_ends_one_metre_deeper(paper: Scenario, frame: int) -> None:
    v = armed_in(paper, SubMode.GUIDED)
    v.handle(ParamSet("SIM_CURRENT_SPD", 0.0, 9), GCS, 0.0)
    start = v.nav()
    v.handle(PositionTarget(frame, MASK_POSITION_ONLY, 3.0, 0.0, 1.0, 0, 0, 0, 0, 0), GCS, 0.0)
    depths = run(v, 30.0)
    assert depths[-1] == pytest.approx(1.0, abs=0.05)
    assert max(depths) < 1.1 and min(depths) >= 0.0
    assert math.hypot(v.state.north_m - start.north_m - 3.0, v.state.east_m - start.east_m) < 1.0


def test_a_position_above_the_surface_is_clipped(paper: Scenario) -> None:
    v = armed_in(paper, SubMode.GUIDED, down_m=2.0)
    v.handle(PositionTarget(1, MASK_POSITION_ONLY, 0.0, 0.0, -5.0, 0, 0, 0, 0, 0), GCS, 0.0)
    depths = run(v, 30.0)
    assert min(depths) >= 0.0 and depths[-1] < 0.01  # the target is the surface, not above


def test_alt_hold_holds_the_depth_without_input(paper: Scenario) -> None:
    # GIVEN the vehicle at 3 m in the paper's 1 m/s current, ALT_HOLD engaged
    v = armed_in(paper, SubMode.ALT_HOLD, down_m=3.0)
    depths = run(v, 60.0)
    assert max(abs(d - 3.0) for d in depths) < 0.1
    # and disarmed it floats up (buoyancy), as in MANUAL
    command(v, 400, 0)
    assert run(v, 10.0)[-1] < 3.0 - 0.5


def test_manual_without_pilot_input_floats_up(paper: Scenario) -> None:
    v = armed_in(paper, SubMode.MANUAL, down_m=3.0)
    depths = run(v, 20.0)
    assert depths[-1] < 3.0 - 1.5  # ~0.116 m/s once at its terminal speed


def test_velocity_vz_dives_at_that_speed_and_vz_0_holds(paper: Scenario) -> None:
    v = armed_in(paper, SubMode.GUIDED)
    sp = PositionTarget(1, MASK_VELOCITY_YAW, 0, 0, 0, 0.0, 0.0, 0.3, 0.0, 0)
    for _ in range(100):  # 10 s at 10 Hz
        v.handle(sp, COMPANION, 0.0)
        v.advance(10)
    assert v.state.w_m_s == pytest.approx(0.3, abs=0.01)
    assert v.state.down_m == pytest.approx(3.0, abs=0.3)
    hold = PositionTarget(1, MASK_VELOCITY_YAW, 0, 0, 0, 0.0, 0.0, 0.0, 0.0, 0)
    v.handle(hold, COMPANION, 0.0)
    held_at = v.state.down_m
    depths = run(v, 20.0)  # outlives GUID_TIMEOUT: vz 0, the depth still held
    assert max(abs(d - held_at) for d in depths) < 0.1


def test_vertical_speed_is_limited_by_wpnav_speed_dn(paper: Scenario) -> None:
    v = armed_in(paper, SubMode.GUIDED)
    v.handle(ParamSet("WPNAV_SPEED_DN", 20.0, 9), GCS, 0.0)
    v.handle(PositionTarget(1, MASK_POSITION_ONLY, 4.0, 5.0, 10.0, 0, 0, 0, 0, 0), GCS, 0.0)
    run(v, 10.0)
    assert v.state.w_m_s == pytest.approx(0.20, abs=0.005)


def test_attitude_thrust_is_a_climb_rate(paper: Scenario) -> None:
    v = armed_in(paper, SubMode.GUIDED, down_m=5.0)
    v.handle(ParamSet("WPNAV_SPEED_UP", 40.0, 9), GCS, 0.0)
    up = AttitudeTarget(0, (1.0, 0.0, 0.0, 0.0), 0.75)  # half of WPNAV_SPEED_UP: 0.2 m/s up
    for _ in range(20):
        v.handle(up, COMPANION, 0.0)
        v.advance(10)
    assert v.state.w_m_s == pytest.approx(-0.2, abs=0.01)


def upload(v: VehicleCore, mission_items: list[MissionItem]) -> None:
    replies = v.handle(MissionCount(len(mission_items), 0), GCS, 0.0)
    while isinstance(replies[-1].body, MissionRequestOut):
        item = mission_items[replies[-1].body.seq]
        replies = v.handle(MissionItemIn(item.seq, 0, item, True), GCS, 0.0)


def test_auto_follows_the_waypoint_depths(paper: Scenario) -> None:
    # GIVEN a 40 m straight leg from the surface to 4 m, then 20 m level, in still water
    mission = mission_from_waypoints_ned(
        [[40.0, 0.0, 4.0], [60.0, 0.0, 4.0]], paper.origin_lat_deg, paper.origin_lon_deg
    )
    v = armed_in(paper, SubMode.GUIDED, north_m=0.0, east_m=0.0)
    v.handle(ParamSet("SIM_CURRENT_SPD", 0.0, 9), GCS, 0.0)
    v.handle(ParamSet("WPNAV_SPEED", 100.0, 9), GCS, 0.0)
    upload(v, list(mission.all_items()))
    command(v, 176, 1, int(SubMode.AUTO))
    worst = 0.0
    for _ in range(900):
        v.advance(10)
        n = v.state.north_m
        if 5.0 < n < 38.0:  # along the ramp: depth = 4 n / 40 (target along the 3-D segment)
            worst = max(worst, abs(v.state.down_m - 0.1 * n))
        assert v.state.down_m >= 0.0
    assert v.mission_state.name == "COMPLETE"
    assert worst < 0.15
    assert v.state.down_m == pytest.approx(4.0, abs=0.05)


@settings(max_examples=30, deadline=None)
@given(
    z=st.floats(-20.0, 20.0),
    vz=st.floats(-3.0, 3.0),
    frame=st.sampled_from([1, 7, 8, 9]),
    mask=st.sampled_from([MASK_POSITION_ONLY, MASK_VELOCITY_YAW, 0b1_1100_0000]),
)
def test_no_setpoint_crosses_the_surface(
    paper: Scenario, z: float, vz: float, frame: int, mask: int
) -> None:
    v = armed_in(paper, SubMode.GUIDED, down_m=0.5)
    for _ in range(30):
        v.handle(PositionTarget(frame, mask, 1.0, 0.0, z, 0.2, 0.0, vz, 0.0, 0.0), COMPANION, 0.0)
        v.advance(10)
        assert v.state.down_m >= 0.0


# --- telemetry -----------------------------------------------------------------------------


def test_depth_telemetry_as_ardusub_reports_it(paper: Scenario) -> None:
    v = VehicleCore(paper)
    v.state = VehicleState(north_m=4.0, east_m=5.0, down_m=5.0, w_m_s=0.25)
    tel = v.telemetry()
    lpn = encode_telemetry(Msg.LOCAL_POSITION_NED, tel).msg
    assert (lpn.z, lpn.vz) == pytest.approx((5.0, 0.25))
    gpi = encode_telemetry(Msg.GLOBAL_POSITION_INT, tel).msg
    assert (gpi.alt, gpi.relative_alt, gpi.vz) == (-5000, -5000, 25)  # mm, mm, cm/s
    hud = encode_telemetry(Msg.VFR_HUD, tel).msg
    assert (hud.alt, hud.climb) == pytest.approx((-5.0, -0.25))
    # 101325 Pa + 1024 kg/m3 * 9.80665 m/s2 * 5 m = 101325 + 50210.05 Pa = 1515.3505 hPa
    sp2 = encode_telemetry(Msg.SCALED_PRESSURE2, tel).msg
    assert sp2.press_abs == pytest.approx(1515.3505, abs=1e-3)
    assert sp2.temperature == 1500


# --- mission depths -------------------------------------------------------------------------


def item(frame: int, z: float, seq: int = 1) -> MissionItem:
    return MissionItem.global_position(seq=seq, lat_deg=41.98, lon_deg=2.82, alt_m=z, frame=frame)


def test_item_depth_by_frame() -> None:
    assert item_depth_m(item(MAV_FRAME_GLOBAL_RELATIVE_ALT, -5.0)) == 5.0
    assert item_depth_m(item(MAV_FRAME_GLOBAL, -3.0)) == 3.0
    assert item_depth_m(item(MAV_FRAME_LOCAL_NED, 2.0)) == 2.0
    assert item_depth_m(item(MAV_FRAME_GLOBAL_TERRAIN_ALT, 2.0)) is None


def test_mission_depths_are_clipped_at_the_surface_naming_the_item() -> None:
    origin = (41.9794, 2.8214)
    mission = mission_from_waypoints_ned([[10, 0, 2.0], [20, 0, 0.0]], *origin)
    items = list(mission.items)
    items[1] = MissionItem.global_position(
        seq=2, lat_deg=items[1].lat_deg, lon_deg=items[1].lon_deg, alt_m=3.0
    )
    depths, warnings = waypoint_depths(type(mission)(mission.home, tuple(items)))
    assert depths == (2.0, 0.0)
    assert len(warnings) == 1 and "item 2" in warnings[0] and "above the surface" in warnings[0]


def test_a_mission_at_altitude_0_has_no_depths() -> None:
    depths, warnings = waypoint_depths(read_mission(ROOT / "missions" / "paper.waypoints"))
    assert (depths, warnings) == (None, [])
    depths, _ = waypoint_depths(read_mission(ROOT / "missions" / "paper_depths.waypoints"))
    assert depths == (2.0, 5.0, 5.0, 1.0, 1.0)


def test_scenario_depth_keys(tmp_path: Path) -> None:
    sc = load_scenario(ROOT / "missions" / "paper_depths.yaml")
    assert sc.waypoints.depths_m == (2.0, 5.0, 5.0, 1.0, 1.0)
    text = (
        "origin: {lat_deg: 41.9794, lon_deg: 2.8214}\n"
        "initial: {north_m: 0, east_m: 0, down_m: 1.5}\n"
        "waypoints_ned_m: [[10, 0, 2], [20, 0, 3]]\n"
    )
    (tmp_path / "d.yaml").write_text(text)
    sc = load_scenario(tmp_path / "d.yaml")
    assert (sc.initial.down_m, sc.waypoints.depths_m) == (1.5, (2.0, 3.0))


@pytest.mark.parametrize(
    ("snippet", "key"),
    [
        ("initial: {down_m: -1}\nwaypoints_ned_m: [[10, 0]]\n", "initial"),
        ("waypoints_ned_m: [[10, 0, -2]]\n", "waypoints_ned_m[0]"),
        ("waypoints_ned_m: [[10, 0, 2], [20, 0]]\n", "waypoints_ned_m[1]"),
    ],
)
def test_bad_depth_keys_name_file_and_key(tmp_path: Path, snippet: str, key: str) -> None:
    from companion.errors import ConfigError

    path = tmp_path / "bad.yaml"
    path.write_text("origin: {lat_deg: 41.9794, lon_deg: 2.8214}\n" + snippet)
    with pytest.raises(ConfigError, match=re.escape(f"bad.yaml: {key}")):
        load_scenario(path)


# --- the depth law ------------------------------------------------------------------------------


def test_the_profile_interpolates_along_track() -> None:
    profile = DepthProfile.along(((0.0, 0.0), (30.0, 40.0), (30.0, 50.0)), (1.0, 6.0, 6.0))
    assert profile.leg_lengths_m == (50.0, 10.0)
    assert profile.at(0, 10.0) == (2.0, 0.1)  # 1 + 5 * 10 / 50, slope 5 / 50
    assert profile.at(0, -3.0) == (1.0, 0.0)
    assert profile.at(0, 60.0) == (6.0, 0.0)
    assert profile.at(2, 0.0) == (6.0, 0.0)  # finished: the last depth


def test_the_law_is_feed_forward_plus_a_depth_loop_limited_to_the_speeds() -> None:
    profile = DepthProfile.along(((0.0, 0.0), (50.0, 0.0)), (0.0, 5.0))
    p = DepthParams(gain_per_s=1.0, speed_up_m_s=0.5, speed_down_m_s=0.4)
    out = depth_step(p, profile, 0, 20.0, 1.0, 1.8)  # cmd 2.0, ff 0.1 * 1 m/s, error -0.2
    assert out.depth_cmd_m == 2.0 and out.depth_error_m == pytest.approx(-0.2)
    assert out.vel_down_cmd_m_s == pytest.approx(0.1 + 0.2)
    assert depth_step(p, profile, 0, 20.0, 1.0, 0.0).vel_down_cmd_m_s == 0.4  # limited down
    assert depth_step(p, profile, 0, 20.0, 1.0, 4.0).vel_down_cmd_m_s == -0.5  # limited up
    assert depth_step(p, profile, 0, 20.0, -1.0, 2.0).vel_down_cmd_m_s == 0.0  # no ff backwards
    assert along_speed(((0.0, 0.0), (0.0, 10.0)), 0, 1.0, 0.5) == 0.5


@given(
    d0=st.floats(0.0, 100.0),
    d1=st.floats(0.0, 100.0),
    s=st.floats(-50.0, 150.0),
)
def test_the_command_never_leaves_the_legs_depths(d0: float, d1: float, s: float) -> None:
    profile = DepthProfile.along(((0.0, 0.0), (100.0, 0.0)), (d0, d1))
    d, _ = profile.at(0, s)
    assert min(d0, d1) - 1e-9 <= d <= max(d0, d1) + 1e-9


def test_the_follower_streams_vz_for_a_mission_with_depths() -> None:
    from companion.core.guidance import NavSample
    from companion.core.guidance_params import GuidanceParams

    mission = read_mission(ROOT / "missions" / "paper_depths.waypoints")
    plan = MissionPlan.from_mission(mission, 41.9794, 2.8214)
    assert plan.depths_m == (2.0, 5.0, 5.0, 1.0, 1.0)
    f = Follower(GuidanceParams())
    f.set_plan(plan)
    at_rest = NavSample(0.0, 4.0, 5.0, 0.0, 0.0, 0.0)
    step = f.on_sample(at_rest, guided_and_armed=True, depth_m=0.0)
    # the first leg runs from the vehicle (engaged at the surface) to waypoint 1 at 2 m: at
    # s = 0 the command is 0 m, and at rest there is no feed-forward: vz = 1/s * (0 - 0) = 0
    assert step.setpoint is not None and step.setpoint.vel_down_m_s == 0.0
    deeper = NavSample(0.05, 4.0, 5.0, 0.0, 0.0, 0.0)
    step = f.on_sample(deeper, guided_and_armed=True, depth_m=0.3)
    assert step.depth is not None and step.depth.depth_cmd_m == 0.0
    assert step.setpoint is not None and step.setpoint.vel_down_m_s == pytest.approx(-0.3)

    plain = read_mission(ROOT / "missions" / "paper.waypoints")
    f2 = Follower(GuidanceParams())
    f2.set_plan(MissionPlan.from_mission(plain, 41.9794, 2.8214))
    step = f2.on_sample(at_rest, guided_and_armed=True, depth_m=3.0)
    assert step.setpoint is not None and step.setpoint.vel_down_m_s == 0.0  # 3 m held
    assert step.depth is not None and math.isnan(step.depth.depth_cmd_m)


# --- the moving depth target of vz setpoints --------------------------------------------------


def test_the_depth_target_moves_with_vz_within_its_leash_and_never_above_the_surface() -> None:
    from sim_bridge.sim.heave import LEASH_M, DepthTarget

    target = DepthTarget(2.0, 0.0)
    target.set_velocity(0.5, 0.0, 2.0)
    assert target.advance(1.0, 2.4) == pytest.approx(2.5)  # 2 + 0.5 * 1 s
    assert target.advance(5.0, 2.4) == pytest.approx(2.4 + LEASH_M)  # held within the leash
    target.set_velocity(-1.0, 5.0, 0.2)
    assert target.advance(9.0, 0.2) == 0.0  # up to the surface, not above it


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.floats(-3.0, 3.0), st.floats(0.0, 2.0), st.floats(0.0, 30.0))))
def test_the_depth_target_is_never_above_the_surface(
    steps: list[tuple[float, float, float]],
) -> None:
    from sim_bridge.sim.heave import LEASH_M, DepthTarget

    target = DepthTarget(1.0, 0.0)
    t = 0.0
    for vz, dt, depth in steps:
        t += dt
        target.set_velocity(vz, t, depth)
        d = target.advance(t, depth)
        assert d >= 0.0 and abs(d - depth) <= LEASH_M + 1e-9


def test_a_resumed_route_starts_its_depth_profile_at_the_vehicle() -> None:
    from companion.core.guidance import NavSample
    from companion.core.guidance_params import GuidanceParams

    plan = MissionPlan.from_mission(
        read_mission(ROOT / "missions" / "paper_depths.waypoints"), 41.9794, 2.8214
    )
    f = Follower(GuidanceParams())
    f.set_plan(plan)
    f.on_sample(NavSample(0.0, 4.0, 5.0, 0.0, 0.0, 0.0), guided_and_armed=True, depth_m=0.0)
    f.on_vehicle(guided_and_armed=False, mode="MANUAL", armed=True)  # pilot takes over
    # back in GUIDED at 3.2 m, still heading for waypoint 1 (2 m): the resumed first leg
    # runs from 3.2 m to 2 m, so at its start the command is the vehicle's own depth
    step = f.on_sample(NavSample(9.0, 4.5, 5.0, 0.0, 0.0, 0.0), guided_and_armed=True, depth_m=3.2)
    assert step.route is not None and step.depth is not None
    assert step.depth.depth_cmd_m == pytest.approx(3.2)
    assert step.setpoint is not None and step.setpoint.vel_down_m_s == pytest.approx(0.0)


def test_a_mission_whose_depths_change_is_a_new_mission() -> None:
    from companion.core.guidance import NavSample
    from companion.core.guidance_params import GuidanceParams

    mission = read_mission(ROOT / "missions" / "paper_depths.waypoints")
    plan = MissionPlan.from_mission(mission, 41.9794, 2.8214)
    f = Follower(GuidanceParams())
    f.set_plan(plan)
    f.on_sample(NavSample(0.0, 4.0, 5.0, 0.0, 0.0, 0.0), guided_and_armed=True, depth_m=0.0)
    assert f.set_plan(plan) == []  # the same mission again: nothing to say, progress kept
    flat = MissionPlan.from_mission(
        read_mission(ROOT / "missions" / "paper.waypoints"), 41.9794, 2.8214
    )
    events = f.set_plan(flat)  # same horizontal waypoints (to 1e-7 degree), no depths
    assert events and "new mission" in events[0].text


def test_position_and_velocity_moves_the_depth_until_the_timeout(paper: Scenario) -> None:
    # z = 1 m with vz = 0.2 m/s, sent once: the target moves with vz until GUID_TIMEOUT
    # (3 s), then holds: 1 + 0.2 * 3 = 1.6 m.
    v = armed_in(paper, SubMode.GUIDED)
    v.handle(ParamSet("SIM_CURRENT_SPD", 0.0, 9), GCS, 0.0)
    start = v.nav()
    pos_vel = PositionTarget(
        1, 0b1_1100_0000 | (1 << 10) | (1 << 11), start.north_m, start.east_m, 1.0,
        0.0, 0.0, 0.2, 0.0, 0.0,
    )  # fmt: skip
    v.handle(pos_vel, GCS, 0.0)
    depths = run(v, 30.0)
    assert depths[-1] == pytest.approx(1.6, abs=0.03)
    assert max(depths) < 1.7


def test_the_depth_gain_is_a_key_of_the_companion_and_of_a_scenario(tmp_path) -> None:
    from companion.run.runner import Runner
    from companion.settings import load_companion_config
    from sim_bridge.mavlink.loopback import LoopbackLink

    # GIVEN a companion file and a scenario that set the depth law's gain to 2 1/s
    config_path = tmp_path / "companion.yaml"
    config_path.write_text("depth: {gain_per_s: 2.0}\n")
    config = load_companion_config(config_path)
    scenario = load_scenario(ROOT / "missions" / "paper_depths.yaml")
    runner = Runner(config, LoopbackLink(VehicleCore(scenario), wall=lambda: 0.0))
    # THEN the companion's follower and the offline loop both use it ...
    assert runner.follower.depth_params.gain_per_s == 2.0
    text = (ROOT / "missions" / "paper_depths.yaml").read_text() + "depth: {gain_per_s: 2.0}\n"
    (tmp_path / "paper_depths.waypoints").write_text(
        (ROOT / "missions" / "paper_depths.waypoints").read_text()
    )
    (tmp_path / "s.yaml").write_text(text)
    assert load_scenario(tmp_path / "s.yaml").closed_loop_config().depth.gain_per_s == 2.0
    # ... 0.5 m too shallow on a level leg: vz = 2 1/s * 0.5 m = 1 m/s down (within 1.5)
    profile = DepthProfile((3.0, 3.0), (10.0,))
    out = depth_step(config.depth.params(), profile, 0, 5.0, 0.5, 2.5)
    assert out.vel_down_cmd_m_s == pytest.approx(1.0)
    # ... and a gain out of range is refused with the key named
    with pytest.raises(ValueError, match="gain_per_s must be in"):
        DepthConfig(gain_per_s=20.0)

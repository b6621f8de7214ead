"""The current estimate and the infeasible-current supervisor (docs/MODEL.md §9).

Hand-derived values for the pure pieces, hypothesis properties for the detector's
hysteresis, the estimator's accuracy on the bridge's in-process vehicle (with its sensor
noise), the lag in a slowly varying current measured on the offline loop, the offline
detection and policies on `missions/current_against_leg.yaml`, and config validation.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import re
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.cli import main as companion_main
from companion.core.current_estimate import (
    CurrentEstimate,
    CurrentEstimateParams,
    CurrentEstimator,
    EstimateSource,
)
from companion.core.feasibility import (
    CurrentsParams,
    MonitorState,
    Policy,
    achievable_speed_made_good,
    hold_heading,
    monitor_step,
    top_speed_m_s,
)
from companion.core.guidance import Guidance, NavSample, build_path
from companion.core.guidance_params import FirstLeg, GuidanceParams
from companion.errors import ConfigError
from companion.settings import load_companion_config
from sim_bridge.cli import main as bridge_main
from sim_bridge.mavlink.ardusub import VehicleCore
from sim_bridge.mavlink.ardusub_state import VehicleOptions
from sim_bridge.mavlink.types import Peer, PositionTarget, SubMode
from sim_bridge.sim.closedloop import run_closed_loop
from sim_bridge.sim.navnoise import NoiseModel
from sim_bridge.sim.offline import simulate
from sim_bridge.sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "missions"
AGAINST = MISSIONS / "current_against_leg.yaml"
DEG = math.pi / 180.0
COMPANION = Peer(1, 1, 191)  # as the bridge sees the companion


# --- the pure pieces, by hand -------------------------------------------------------------------


def test_top_speed_of_the_girona_500_from_its_damping(girona) -> None:
    # 30 u + 150 u^2 = 350 -> u = (-30 + sqrt(900 + 210000)) / 300 = 1.43081
    v = top_speed_m_s(girona.x_u, girona.x_uu, girona.tau_x_max_n)
    assert v == pytest.approx((-30.0 + math.sqrt(900.0 + 4 * 150.0 * 350.0)) / 300.0)
    assert v == pytest.approx(1.4308, abs=1e-4)
    assert top_speed_m_s(50.0, 0.0, 100.0) == 2.0  # linear damping only


def test_achievable_speed_made_good_by_hand() -> None:
    # straight against: V - |c|; with: V + |c|
    assert achievable_speed_made_good(math.pi, 1.5, 0.0, 1.43) == pytest.approx(-0.07)
    assert achievable_speed_made_good(0.0, 0.5, 0.0, 1.0) == pytest.approx(1.5)
    # a cross current of 0.8 at V = 1: crab by asin(0.8), sqrt(1 - 0.64) = 0.6 along
    assert achievable_speed_made_good(0.0, 0.0, 0.8, 1.0) == pytest.approx(0.6)
    # leg east (alpha = 90 deg), current 0.6 north (to port), 0.3 west (against)
    assert achievable_speed_made_good(90 * DEG, 0.6, -0.3, 1.0) == pytest.approx(0.8 - 0.3)
    # a cross component >= V: no speed made good on the line at all
    assert achievable_speed_made_good(0.0, 0.0, 1.2, 1.0) == -math.inf


def test_hold_heading_by_hand() -> None:
    # on the line, cross current 0.5 to starboard at V = 1: crab 30 deg to port
    assert hold_heading(0.0, 0.0, 0.0, 0.5, 1.0) == pytest.approx(-30 * DEG)
    # straight against the leg: head along it
    assert hold_heading(math.pi, 0.0, 1.5, 0.0, 1.43) == pytest.approx(math.pi)
    # cross current stronger than V: beam-on against it
    assert hold_heading(0.0, 0.0, 0.0, 1.5, 1.0) == pytest.approx(-90 * DEG)
    # 2 m to starboard in still water: return at 0.5 V * 2 / sqrt(8) = 0.3536 V
    assert hold_heading(0.0, 2.0, 0.0, 0.0, 1.0) == pytest.approx(-math.asin(0.5 / math.sqrt(2)))


def test_water_track_is_exact_for_straight_motion_and_follows_the_astern_branch() -> None:
    est = CurrentEstimator()
    # at rest in the water (drifting): the ground velocity is the current
    e = est.update(0.0, 0.3, 1.5, 0.0, 0.0)
    assert (e.north_m_s, e.east_m_s, e.valid) == (1.5, 0.0, True)
    assert e.source is EstimateSource.WATER_TRACK
    # ahead at 1 m/s through the water, heading north: ground 2.5 north
    est2 = CurrentEstimator()
    e = est2.update(0.0, 0.0, 2.5, 0.0, 1.0)
    assert (e.north_m_s, e.east_m_s) == pytest.approx((1.5, 0.0))
    # going astern (u_r = -0.5) with the current, as a vehicle asked for 1 m/s over
    # ground in 1.5 m/s does: VFR_HUD says 0.5, the nearer candidate is 1.0 + 0.5
    for k in range(1, 100):
        e = est.update(0.05 * k, 0.0, 1.0, 0.0, 0.5)
    assert (e.north_m_s, e.east_m_s) == pytest.approx((1.5, 0.0))
    assert e.speed_m_s == pytest.approx(1.5)
    assert e.direction_rad == pytest.approx(0.0, abs=1e-12)


def test_water_track_low_pass_is_first_order_with_tau() -> None:
    est = CurrentEstimator(CurrentEstimateParams(tau_s=5.0))
    for k in range(201):  # 10 s of still water: past the running-mean start
        est.update(0.05 * k, 0.0, 0.0, 0.0, 0.0)
    for k in range(201, 301):  # a step to 1 m/s east at t > 10 s, 5 s of samples
        e = est.update(0.05 * k, 0.0, 0.0, 1.0, 0.0)
    assert e.east_m_s == pytest.approx(1.0 - math.exp(-1.0), rel=1e-9)  # one tau
    assert e.direction_rad == pytest.approx(math.pi / 2)


def test_water_track_starts_as_a_running_mean() -> None:
    est = CurrentEstimator(CurrentEstimateParams(tau_s=5.0))
    est.update(0.0, 0.0, 1.0, 0.0, 0.0)  # one bad first sample: 1 m/s
    for k in range(1, 20):  # then 19 samples of still water
        e = est.update(0.05 * k, 0.0, 0.0, 0.0, 0.0)
    assert e.north_m_s == pytest.approx(1.0 / 20.0)  # the mean of the 20, not 0.83


def test_a_vehicle_that_pushes_sideways_gives_no_sway_rows_but_its_drift_still_counts() -> None:
    # A vectored vehicle holds still in 0.5 m/s towards the east, bow north for 30 s, then
    # bow east for 30 s: its ground velocity is 0 on both headings, so sway rows would make
    # a well-conditioned fit of a current of 0 (wrong). Without them nothing is known...
    rows = CurrentEstimator()
    none = CurrentEstimator()
    none.sway = False
    for k in range(1200):
        yaw = 0.0 if k < 600 else math.pi / 2
        rows.update(0.05 * k, yaw, 0.0, 0.0, None)
        none.update(0.05 * k, yaw, 0.0, 0.0, None)
    assert (
        rows.estimate.valid and math.hypot(rows.estimate.north_m_s, rows.estimate.east_m_s) < 1e-9
    )
    assert not none.estimate.valid
    # ... until a disarmed drift's water track (speed through the water 0) shows the current
    for k in range(1200, 1300):
        none.update(0.05 * k, 0.3, 0.0, 0.5, 0.0)
    for k in range(1300, 1900):  # armed again, holding: still known, from the drift's rows
        none.update(0.05 * k, 0.3, 0.0, 0.0, None)
    est = none.estimate
    assert est.valid and est.source is EstimateSource.SWAY_RLS
    assert est.north_m_s == pytest.approx(0.0, abs=1e-9)
    assert est.east_m_s == pytest.approx(0.5, abs=1e-9)


def test_sway_fit_needs_heading_diversity() -> None:
    c_n, c_e = 0.3, -0.6
    est = CurrentEstimator()

    def sample(t: float, yaw: float, surge: float = 1.0) -> CurrentEstimate:
        # v_r = 0: ground = surge along the bow + current; no water speed reported
        return est.update(t, yaw, surge * math.cos(yaw) + c_n, surge * math.sin(yaw) + c_e, None)

    for k in range(200):  # one straight leg, heading 40 deg
        e = sample(0.05 * k, 40 * DEG)
    assert e.source is EstimateSource.SWAY_RLS and not e.valid
    # it knows the cross component only: the current's projection on the body y axis
    y_n, y_e = -math.sin(40 * DEG), math.cos(40 * DEG)
    assert e.north_m_s * y_n + e.east_m_s * y_e == pytest.approx(c_n * y_n + c_e * y_e)
    assert e.north_m_s * math.cos(40 * DEG) + e.east_m_s * math.sin(40 * DEG) == pytest.approx(
        0.0, abs=1e-9
    )
    for k in range(200, 400):  # a second leg at 130 deg
        e = sample(0.05 * k, 130 * DEG)
    assert e.valid
    assert (e.north_m_s, e.east_m_s) == pytest.approx((c_n, c_e), abs=1e-9)


# --- the detector: hysteresis ------------------------------------------------------------------

P = CurrentsParams()
V = 1.43


def _estimate_for(predicted_smg: float) -> CurrentEstimate:
    """A valid estimate straight along the leg (alpha = 0) giving SMG* = `predicted_smg`."""
    return CurrentEstimate(predicted_smg - V, 0.0, valid=True, source=EstimateSource.WATER_TRACK)


def _feed(values: list[tuple[float, float]], dt: float = 0.05) -> list[tuple[float, bool]]:
    """(t, infeasible) at each transition for a series of (SMG*, measured SMG)."""
    state = MonitorState()
    changes = []
    for k, (predicted, measured) in enumerate(values):
        state, f = monitor_step(
            P, V, state, k * dt, 0, 0.0, measured, 0.0, _estimate_for(predicted)
        )
        if f.changed:
            changes.append((k * dt, f.infeasible))
    return changes


def test_detector_enters_after_confirm_s_and_does_not_flap_inside_the_band() -> None:
    import random

    rng = random.Random(1)
    series = [(-0.05, -0.05)] * 200  # 10 s infeasible
    # 60 s of noise between the entry (0.1) and exit (0.25) levels, and across entry
    series += [(rng.uniform(0.0, 0.24), rng.uniform(-0.1, 0.3)) for _ in range(1200)]
    series += [(0.4, 0.4)] * 200  # 10 s clearly feasible
    changes = _feed(series)
    assert [c[1] for c in changes] == [True, False]
    assert changes[0][0] == pytest.approx(P.confirm_s)
    assert changes[1][0] == pytest.approx(10.0 + 60.0 + P.clear_s)


def test_measured_speed_alone_never_declares_a_leg_infeasible() -> None:
    # a perpendicular approach makes no progress along the leg: the estimate says feasible
    assert _feed([(1.0, 0.0)] * 400) == []
    # nor does a measurement without a valid estimate
    state = MonitorState()
    for k in range(400):
        state, f = monitor_step(P, V, state, 0.05 * k, 0, 0.0, -1.0, 0.0, CurrentEstimate())
        assert not f.infeasible


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)), min_size=1, max_size=600))
def test_property_transitions_respect_levels_and_dwell_times(
    values: list[tuple[float, float]],
) -> None:
    dt = 0.05
    # stretch each value over 10 samples so the dwell times can elapse
    series = [v for v in values for _ in range(10)]
    state = MonitorState()
    since: float | None = None
    last_change = -math.inf
    infeasible = False
    for k, (predicted, measured) in enumerate(series):
        t = k * dt
        state, f = monitor_step(P, V, state, t, 0, 0.0, measured, 0.0, _estimate_for(predicted))
        cond = (
            predicted > P.resume_speed_made_good_m_s
            if infeasible
            else predicted < P.min_speed_made_good_m_s
        )
        if not cond:
            since = None
        elif since is None:
            since = t
        if f.changed:
            assert since is not None  # only on its own condition ...
            assert t - since >= (P.clear_s if infeasible else P.confirm_s) - 1e-9  # ... held
            assert t - last_change >= min(P.confirm_s, P.clear_s) - 1e-9  # never flapping
            last_change = t
            infeasible = f.infeasible
            since = None
        assert f.infeasible == infeasible


# --- the estimator on the bridge's vehicle -------------------------------------------------


@pytest.mark.parametrize(
    ("speed", "direction_deg"),
    [(0.5, 0.0), (0.5, 135.0), (0.75, 250.0), (1.0, 45.0), (1.0, 180.0), (1.0, 300.0)],
)
def test_estimate_within_0p1_m_s_and_10_deg_after_30_s_of_a_straight_leg_on_the_bridge(
    speed: float, direction_deg: float
) -> None:
    """The bridge's in-process vehicle (its sensor noise on), GUIDED, the companion's
    guidance on one 80 m leg east; the estimator fed what the bridge reports (noisy
    LOCAL_POSITION_NED velocity, ATTITUDE yaw, VFR_HUD water speed) at 20 Hz."""
    scenario = load_scenario(
        MISSIONS / "paper.yaml",
        {"current.speed_m_s": speed, "current.direction_deg": direction_deg, "initial.yaw_deg": 90},
    )
    v = VehicleCore(scenario, VehicleOptions(noise=NoiseModel(), noise_seed=7))
    v.set_mode(int(SubMode.GUIDED))
    v.arm()
    assert v.mode is SubMode.GUIDED and v.armed
    start = (v.state.north_m, v.state.east_m)
    path = build_path(
        [(start[0], start[1] + 80.0)], first_leg_from=FirstLeg.VEHICLE, vehicle_ne_m=start
    )
    guidance = Guidance(GuidanceParams(), path)
    est = CurrentEstimator()
    truth_n = speed * math.cos(direction_deg * DEG)
    truth_e = speed * math.sin(direction_deg * DEG)
    worst_speed = worst_dir = 0.0
    steps = round(0.05 / v.step_s)
    for k in range(round(45.0 / 0.05)):
        tel = v.telemetry()
        t = tel.t_s
        out = guidance.update(
            NavSample(t, tel.north_m, tel.east_m, tel.yaw_rad, tel.vel_north_m_s, tel.vel_east_m_s)
        )
        e = est.update(t, tel.yaw_rad, tel.vel_north_m_s, tel.vel_east_m_s, tel.water_speed_m_s)
        if k * 0.05 >= 30.0:
            assert e.valid
            worst_speed = max(worst_speed, abs(e.speed_m_s - speed))
            diff = math.remainder(e.direction_rad - direction_deg * DEG, math.tau)
            worst_dir = max(worst_dir, abs(diff))
        target = PositionTarget(
            1, 2503, 0, 0, 0, out.vel_north_cmd_m_s, out.vel_east_cmd_m_s, 0, out.heading_cmd_rad, 0
        )
        assert v.handle(target, COMPANION, 0.0) == []
        v.advance(steps)
    assert not guidance.finished  # still on the straight leg
    assert worst_speed < 0.1, (worst_speed, truth_n, truth_e)
    assert worst_dir < 10 * DEG, math.degrees(worst_dir)


# --- the lag in a slowly varying current (offline loop) ----------------------------------------


def _lag_and_rms(run, max_lag_s: float = 15.0) -> tuple[float, float, float]:
    """The shift of the estimate against the simulator's current that fits best (s), the
    RMS vector error at that shift and unshifted (m/s); guidance samples after 20 s."""
    sup = run.result.supervision
    trace = run.result.trace
    every = round(len(trace) / max(len(sup), 1))
    t = [s.output.t_s for s in sup]
    est = [(s.estimate.north_m_s, s.estimate.east_m_s) for s in sup]
    truth = [(trace.current_north_m_s[i * every], trace.current_east_m_s[i * every])
             for i in range(len(sup))]  # fmt: skip
    dt = t[1] - t[0]
    first = next(i for i, ti in enumerate(t) if ti >= 20.0)

    def rms(shift: int) -> float:
        errs = [(est[i][0] - truth[i - shift][0]) ** 2 + (est[i][1] - truth[i - shift][1]) ** 2
                for i in range(first, len(t))]  # fmt: skip
        return math.sqrt(sum(errs) / len(errs))

    shifts = range(0, round(max_lag_s / dt))
    best = min(shifts, key=rms)
    return best * dt, rms(best), rms(0)


@pytest.mark.parametrize(
    ("waypoints", "lag_s", "rms_m_s"),
    [(None, 0.4, 0.085), ([[0, 200]], 0.4, 0.022)],
    ids=["lawnmower", "straight"],
)
def test_estimate_follows_a_slowly_varying_current_with_a_stated_lag(
    waypoints: list[list[float]] | None, lag_s: float, rms_m_s: float
) -> None:
    """`current.variation` (+-0.3 m/s, +-30 deg, slowest period 120 s, seed 3) on the
    lawnmower (turns every 30 m) and on one straight 200 m leg: the water-track estimate
    (tau_s = 2 s) is the simulator's current delayed by about 0.4 s (docs/MODEL.md §9: a
    first-order low-pass delays a sinusoid of angular frequency w by atan(w tau) / w <= tau,
    2 s at the 120 s period, less for the variation's faster components; on the lawnmower
    most of the error is the turns' transients, not the delay)."""
    overrides: dict[str, object] = {
        "current.variation": {
            "speed_amplitude_m_s": 0.3,
            "direction_amplitude_deg": 30.0,
            "period_s": 120.0,
            "seed": 3,
        },
        "sim.stop_at_completion": False,
        "duration_s": 150.0,
    }
    if waypoints is not None:
        overrides["waypoints_ned_m"] = waypoints
    lag, rms_at_lag, rms_now = _lag_and_rms(
        simulate(load_scenario(MISSIONS / "lawnmower.yaml", overrides))
    )
    assert lag == pytest.approx(lag_s, abs=0.3)  # measured: 0.4 s and 0.4 s
    assert rms_at_lag < rms_m_s + 0.005  # measured: 0.084 and 0.021 m/s
    assert rms_now < 2.5 * rms_at_lag + 0.01  # the delay is most of the error on the leg


@pytest.mark.parametrize("direction_deg", [0, 90, 225])
def test_without_a_water_speed_the_sway_fit_is_accurate_once_valid(direction_deg: int) -> None:
    """No VFR_HUD airspeed: the sway fit needs the paper mission's turns to see both
    components (valid after 18-69 s here); once valid it is within 0.1 m/s (measured
    worst 0.072 m/s, RMS 0.03-0.04)."""
    sc = load_scenario(MISSIONS / "paper.yaml", {"current.direction_deg": direction_deg})
    cfg = dataclasses.replace(sc.closed_loop_config(), water_speed=False)
    sup = run_closed_loop(cfg).supervision
    c = sc.current
    truth = (c.speed_m_s * math.cos(c.direction_rad), c.speed_m_s * math.sin(c.direction_rad))
    valid = [s.estimate for s in sup if s.estimate.valid]
    assert valid and all(e.source is EstimateSource.SWAY_RLS for e in valid)
    assert not sup[0].estimate.valid  # one heading is not enough
    worst = max(math.hypot(e.north_m_s - truth[0], e.east_m_s - truth[1]) for e in valid)
    assert worst < 0.1


# --- the offline loop: detection and policies ---------------------------------------------------


def _leg_start(run, leg: int) -> float:
    return next(g.t_s for g in run.result.guidance if g.leg == leg)


def test_offline_hold_detects_the_leg_against_the_current_once_and_holds_the_line() -> None:
    run = simulate(load_scenario(AGAINST))
    (event,) = run.events
    t_leg = _leg_start(run, 1)
    assert event["kind"] == "infeasible" and event["leg_label"] == "to waypoint 2/3"
    assert 0.0 < event["t_s"] - t_leg <= 3.0
    assert event["speed_made_good_m_s"] < 0.0 and event["current_speed_m_s"] > 1.4
    held = [g for g in run.guidance if g["holding"]]
    assert held and all(g["leg"] == 1 for g in held)
    after_turn = [g for g in held if g["t_s"] > event["t_s"] + 5.0]
    assert max(abs(g["cross_track_m"]) for g in after_turn) < 0.3  # measured 0.17 m
    late = [g for g in held if g["t_s"] > event["t_s"] + 15.0]
    assert max(abs(g["cross_track_m"]) for g in late) < 0.1
    assert all(abs(abs(g["heading_cmd_rad"]) - math.pi) < 3 * DEG for g in late)
    assert not run.metrics()["completed"]  # it keeps trying: 1.43 m/s against 1.5 m/s
    # the estimate on /guidance/state, as the companion logs it
    last = run.guidance[-1]
    assert last["current_valid"] and last["current_source"] == "water_track"
    assert last["current_speed_m_s"] == pytest.approx(1.5, abs=0.01)
    assert last["speed_made_good_max_m_s"] == pytest.approx(1.4308 - 1.5, abs=0.01)


def test_offline_skip_goes_on_with_the_next_leg_and_completes() -> None:
    run = simulate(load_scenario(AGAINST, {"currents.policy": "skip"}))
    (event,) = run.events
    assert event["policy"] == "skip"
    assert _leg_start(run, 2) == pytest.approx(event["t_s"] + 0.05)  # at the next sample
    m = run.metrics()
    assert m["completed"] and m["mission_time_s"] < 45.0


def test_warn_only_says_it_and_changes_nothing() -> None:
    sc = load_scenario(AGAINST, {"currents.policy": "warn"})
    warned = simulate(sc)
    silent = simulate(dataclasses.replace(sc, currents=None))  # type: ignore[arg-type]
    assert len(warned.events) == 1 and silent.events == []
    keys = ("heading_cmd_rad", "surge_cmd_m_s", "cross_track_m", "leg")
    assert [[g[k] for k in keys] for g in warned.guidance] == [
        [g[k] for k in keys] for g in silent.guidance
    ]


def test_offline_cross_current_stronger_than_the_vehicle_holds_beam_on() -> None:
    """1.5 m/s east across a leg north: |c_x| >= V, detected within 5 s of engagement
    (from rest); `hold` heads beam-on against it (west), drifting the least."""
    run = simulate(
        load_scenario(
            AGAINST,
            {
                "current.direction_deg": 90.0,
                "waypoints_ned_m": [[40, 0], [40, 30]],
                "duration_s": 40,
            },
        )
    )
    (event,) = run.events
    assert event["t_s"] <= 5.0 and event["speed_made_good_max_m_s"] is None  # no SMG* at all
    late = [g for g in run.guidance if g["t_s"] > event["t_s"] + 10.0]
    assert all(g["holding"] and g["heading_cmd_rad"] == pytest.approx(-math.pi / 2) for g in late)


def test_offline_varying_current_around_the_limit_changes_state_once_per_swing() -> None:
    """1.3 +- 0.3 m/s against a 130 m leg (period 60 s): the leg goes infeasible and back a
    few times, alternating, never within the dwell times, each at a current on the right
    side of the two levels (V - 0.1 = 1.33 m/s to enter, V - 0.25 = 1.18 m/s to leave)."""
    sc = load_scenario(
        AGAINST,
        {
            "current.speed_m_s": 1.3,
            "current.variation": {"speed_amplitude_m_s": 0.3, "period_s": 60.0, "seed": 1},
            "waypoints_ned_m": [[30, 0], [-100, 0]],
            "duration_s": 300,
        },
    )
    events = simulate(sc).events
    kinds = [e["kind"] for e in events]
    assert 6 <= len(events) <= 12  # measured: 9 in 300 s
    assert kinds == ["infeasible", "feasible"] * (len(kinds) // 2) + ["infeasible"] * (
        len(kinds) % 2
    )
    gaps = [b["t_s"] - a["t_s"] for a, b in itertools.pairwise(events)]
    assert min(gaps) > 10.0  # measured >= 14.2 s: one change per swing of the current
    for e in events:
        if e["kind"] == "infeasible":
            assert e["current_speed_m_s"] > 1.43 - 0.1 - 0.02
        else:
            assert e["current_speed_m_s"] < 1.43 - 0.25 + 0.02


@pytest.mark.parametrize("direction_deg", [0, 45, 90, 135, 180, 225, 270, 315])
def test_no_false_alarm_in_the_paper_mission_from_any_direction(direction_deg: int) -> None:
    """1 m/s from any of 8 directions is within what the Girona 500 can make good on every
    leg of the paper mission: nothing is said, nothing changes."""
    sc = load_scenario(MISSIONS / "paper.yaml", {"current.direction_deg": direction_deg})
    run = simulate(sc)
    assert run.events == []
    assert not any(g["holding"] for g in run.guidance)
    assert run.metrics()["completed"]


# --- configuration ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("currents: {polcy: hold}\n", r"c\.yaml: currents\.polcy: unknown key"),
        ("currents: {policy: drift}\n", r"c\.yaml: currents\.policy: expected one of hold, skip"),
        (
            "currents: {min_speed_made_good_m_s: 0.3, resume_speed_made_good_m_s: 0.2}\n",
            r"c\.yaml: currents: resume_speed_made_good_m_s must be in \(min_speed",
        ),
        ("currents: {confirm_s: -1}\n", r"c\.yaml: currents: confirm_s must be in \[0, 600\]"),
        ("currents: {estimate: {tau_s: 0}}\n", r"currents\.estimate: tau_s must be in \(0, 600\]"),
        ("currents: {estimate: {tau: 3}}\n", r"currents\.estimate\.tau: unknown key"),
        (
            "guidance: {water_speed_max_m_s: 0}\n",
            r"c\.yaml: guidance: water_speed_max_m_s must be a finite number > 0 or null",
        ),
        ("vehicle: {max_speed_m_s: 1}\n", r"c\.yaml: vehicle: unknown key"),
    ],
)
def test_companion_config_rejects_bad_current_keys_with_one_line_exit_2(
    tmp_path, capsys, text: str, message: str
) -> None:
    path = tmp_path / "c.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError, match=message):
        load_companion_config(path)
    assert companion_main(["run", "--connect", "udpin:127.0.0.1:1", "--config", str(path)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and re.search(message, lines[0]), lines


def test_companion_config_defaults_and_file(tmp_path) -> None:
    config = load_companion_config(MISSIONS / "companion.yaml")
    assert config.currents == CurrentsParams()
    assert config.guidance.water_speed_max_m_s == 1.4308  # the supervisor's top speed too
    path = tmp_path / "c.yaml"
    path.write_text("currents: {policy: skip, estimate: {tau_s: 3}}\n", encoding="utf-8")
    config = load_companion_config(path)
    assert config.currents.policy is Policy.SKIP and config.currents.estimate.tau_s == 3.0


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("currents: {policy: drift}\n", r"currents\.policy: expected one of hold, skip, warn"),
        ("currents: {clear_s: 1000}\n", r"currents: clear_s must be in \[0, 600\]"),
    ],
)
def test_scenario_rejects_bad_current_keys_with_one_line_exit_2(
    tmp_path, capsys, text: str, message: str
) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(AGAINST.read_text(encoding="utf-8").replace("currents: {policy: hold}\n", text))
    assert bridge_main(["simulate", str(path), "--json"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and re.search(message, lines[0]), lines

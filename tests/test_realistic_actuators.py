"""SELOS with a realistic yaw authority (docs/MODEL.md §8): the crab angle from
the current triangle, R_min and R_k from the yaw time, the torque-reversal metric and the
INS/DVL noise model shared by the offline loop and the bridge."""

from __future__ import annotations

import dataclasses
import math
import statistics
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.core.angles import ssa
from companion.core.crab import crab_for_course, current_triangle
from companion.core.guidance import GuidanceState, NavSample, guidance_step
from companion.core.guidance import Path as GuidancePath
from companion.core.guidance_params import CrabSource, FirstLeg, GuidanceParams
from companion.core.radius import radius_selos_continuous
from companion.logs.metrics import torque_reversals
from sim_bridge.mavlink.ardusub import VehicleCore
from sim_bridge.mavlink.ardusub_state import VehicleOptions
from sim_bridge.sim.navnoise import NavNoise, NoiseModel
from sim_bridge.sim.offline import simulate
from sim_bridge.sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "missions"
NORTH_LEG = GuidancePath(((0.0, 0.0), (100.0, 0.0)))


# --- the torque-reversal metric ----------------------------------------------------------------


def _trace(
    segments: list[tuple[float, float]], dt: float = 0.01
) -> tuple[list[float], list[float]]:
    """Samples of a piecewise-constant torque: [(value, duration_s), ...]."""
    t: list[float] = []
    tau: list[float] = []
    now = 0.0
    for value, duration in segments:
        for _ in range(round(duration / dt)):
            t.append(now)
            tau.append(value)
            now += dt
    t.append(now)
    tau.append(0.0)
    return t, tau


def test_torque_reversals_hand_counted() -> None:
    lim = 100.0
    # A clean turn: full torque to start it, full opposite torque to stop it: one reversal.
    assert torque_reversals(*_trace([(100, 0.5), (0, 1.0), (-100, 0.5)]), lim) == 1
    # A limit cycle: +, -, +, -, + (each 0.8 s): four reversals.
    cycle = [(100.0 if i % 2 == 0 else -100.0, 0.8) for i in range(5)]
    assert torque_reversals(*_trace(cycle), lim) == 4
    # 96 % of the limit counts, 90 % does not (fraction 0.95).
    assert torque_reversals(*_trace([(96, 0.5), (-96, 0.5)]), lim) == 1
    assert torque_reversals(*_trace([(90, 0.5), (-90, 0.5)]), lim) == 0
    # Inner-loop chatter at a 20 Hz setpoint step: 40 ms at +limit, 10 ms at -limit,
    # repeated: the -limit episodes are shorter than the 0.25 s dwell, so no reversal.
    chatter = [(100.0, 0.04), (-100.0, 0.01)] * 40
    assert torque_reversals(*_trace(chatter), lim) == 0
    # Opposite limits 5 s apart (window 3 s): two separate manoeuvres, not a reversal.
    assert torque_reversals(*_trace([(100, 0.5), (0, 5.0), (-100, 0.5)]), lim) == 0
    # Same sign twice: no reversal.
    assert torque_reversals(*_trace([(100, 0.5), (0, 0.5), (100, 0.5)]), lim) == 0


def test_torque_reversals_in_the_metrics() -> None:
    run = simulate(load_scenario(MISSIONS / "paper.yaml"))
    m = run.metrics()
    t = [s["t_s"] for s in run.sim_states]
    tau = [s["tau_n_nm"] for s in run.sim_states]
    assert m["torque_reversals"] == torque_reversals(t, tau, 350.0)
    assert 0 <= m["torque_reversals"] <= 2


# --- the crab angle from the current triangle --------------------------------------------------


def test_crab_for_course_hand_derived() -> None:
    p = GuidanceParams(water_speed_max_m_s=None)
    # Course north, 0.5 m/s current towards the east, U_d = 1: the water velocity must be
    # (1, -0.5): beta = atan2(0.5, 1) = 26.565 deg (heading left of the course).
    assert math.degrees(crab_for_course(p, 0.0, 1.0, 0.0, 0.5)) == pytest.approx(26.5651, abs=1e-4)
    # The same with a top water speed of 1 m/s: along = sqrt(1 - 0.25): beta = 30 deg.
    capped = dataclasses.replace(p, water_speed_max_m_s=1.0)
    assert math.degrees(crab_for_course(capped, 0.0, 1.0, 0.0, 0.5)) == pytest.approx(30.0)
    # A following current stronger than U_d: the along part is floored at steerage speed.
    assert crab_for_course(p, 0.0, 1.0, 1.5, 0.1) == pytest.approx(math.atan2(0.1, 0.2))
    # A head current: beta = atan2(c_perp, U_d + 1).
    assert crab_for_course(p, 0.5 * math.pi, 1.0, -0.3, -1.0) == pytest.approx(math.atan2(0.3, 2.0))
    # No current, no crab.
    assert crab_for_course(p, 1.0, 1.0, 0.0, 0.0) == 0.0
    # The ground speed along the course: U_d when the triangle closes, more with the floor
    # (0.2 m/s through the water + 1.5 m/s of current), less when W caps it.
    assert current_triangle(p, 0.0, 1.0, 0.0, 0.5)[1] == pytest.approx(1.0)
    assert current_triangle(p, 0.0, 1.0, 1.5, 0.1)[1] == pytest.approx(1.7)
    assert current_triangle(capped, 0.0, 1.0, 0.0, 0.5)[1] == pytest.approx(math.sqrt(0.75))


def _sample(t: float, yaw: float, vn: float, ve: float, water: float | None) -> NavSample:
    return NavSample(t, 10.0, 0.3, yaw, vn, ve, water)


def test_the_crab_comes_from_the_current_estimate_it_is_given() -> None:
    """(C2)-(C3) on the estimate the caller passes (companion/core/current_estimate.py: the
    same one the operator sees), whatever the measured crab angle is."""
    p = GuidanceParams(first_leg_from=FirstLeg.FIRST_WAYPOINT)
    cur = (0.3, 0.6)
    state = GuidanceState()
    for k in range(20):
        state, out = guidance_step(
            p, NORTH_LEG, state, _sample(0.05 * k, -0.3, 1.0, 0.2, 1.2), current_ned_m_s=cur
        )
    course = out.course_cmd_rad
    assert out.heading_cmd_rad == pytest.approx(ssa(course - crab_for_course(p, course, 1.0, *cur)))
    assert out.sideslip_rad == pytest.approx(crab_for_course(p, course, 1.0, *cur))
    # (C4): the setpoint is the triangle's ground velocity, along chi_d; its body-x
    # component at psi_cmd is the surge command.
    beta, along = current_triangle(p, course, 1.0, *cur)
    assert (out.vel_north_cmd_m_s, out.vel_east_cmd_m_s) == pytest.approx(
        (along * math.cos(course), along * math.sin(course)), abs=1e-12
    )
    assert out.surge_cmd_m_s == pytest.approx(along * math.cos(beta))


def test_without_a_current_estimate_the_law_is_the_papers() -> None:
    current = GuidanceParams(first_leg_from=FirstLeg.FIRST_WAYPOINT)
    measured = dataclasses.replace(current, crab_source=CrabSource.MEASURED)
    s1 = s2 = GuidanceState()
    for k in range(40):
        sample = _sample(0.05 * k, 0.3 - 0.01 * k, 0.8, 0.5, None)
        s1, o1 = guidance_step(current, NORTH_LEG, s1, sample, current_ned_m_s=None)
        s2, o2 = guidance_step(measured, NORTH_LEG, s2, sample, current_ned_m_s=(0.5, 0.5))
        assert o1.heading_cmd_rad == o2.heading_cmd_rad  # `measured` ignores the estimate


@settings(max_examples=200, deadline=None)
@given(
    yaw=st.floats(-math.pi, math.pi),
    vn=st.floats(-2.0, 2.0),
    ve=st.floats(-2.0, 2.0),
    water=st.floats(0.0, 1.5),
    cn=st.floats(-1.0, 1.0),
    ce=st.floats(-1.0, 1.0),
)
def test_heading_command_does_not_depend_on_the_heading(
    yaw: float, vn: float, ve: float, water: float, cn: float, ce: float
) -> None:
    """What removes the loop that limit-cycles: for a given current estimate the heading
    command is a function of the path geometry only, whatever the vehicle's heading and
    ground velocity are at this instant. The paper's (33) depends on both."""
    p = GuidanceParams(first_leg_from=FirstLeg.FIRST_WAYPOINT)
    state = GuidanceState(t_prev_s=1.0)
    _, out = guidance_step(p, NORTH_LEG, state, _sample(1.0, yaw, vn, ve, water), (cn, ce))
    _, ref = guidance_step(p, NORTH_LEG, state, _sample(1.0, 0.0, 1.0, 0.0, 1.0), (cn, ce))
    assert out.heading_cmd_rad == pytest.approx(ref.heading_cmd_rad, abs=1e-12)
    assert out.heading_cmd_rad == pytest.approx(
        ssa(out.course_cmd_rad - crab_for_course(p, out.course_cmd_rad, 1.0, cn, ce)), abs=1e-12
    )


# --- R_min and R_k from the yaw authority ------------------------------------------------------


@pytest.mark.parametrize(("tau_n", "r_min"), [(350.0, 0.8), (100.0, 1.4964), (70.0, 1.7885)])
def test_radius_from_the_yaw_time(tau_n: float, r_min: float) -> None:
    """(A1): R_min = max(0.8, 1.856 U_d sqrt(m33 / tau_N)), m33 = 65 kg m^2, U_d = 1 m/s."""
    sc = load_scenario(MISSIONS / "paper.yaml", {"limits.tau_n_nm": tau_n})
    p = sc.guidance
    assert p.yaw_time_s == pytest.approx(math.sqrt(65.0 / tau_n))
    assert p.water_speed_max_m_s == pytest.approx((-30 + math.sqrt(900 + 600 * 350)) / 300)
    path = GuidancePath(((0.0, 0.0), (100.0, 0.0)))
    _, out = guidance_step(p, path, GuidanceState(), NavSample(0.0, 10.0, 0.0, 0.0, 1.0, 0.0))
    assert out.radius_m == pytest.approx(radius_selos_continuous(0.0, r_min, p.a, p.c), abs=2e-4)
    # The circle of acceptance grows the same way: 1.2 m short of the end ends the leg
    # when R_k >= 1.2.
    near = NavSample(0.0, 98.8, 0.0, 0.0, 1.0, 0.0)
    _, end = guidance_step(p, path, GuidanceState(), near)
    assert end.finished == (r_min >= 1.2)


def test_a_scenario_can_set_the_vehicle_values_itself() -> None:
    sc = load_scenario(
        MISSIONS / "paper.yaml",
        {"guidance.yaw_time_s": None, "guidance.water_speed_max_m_s": 2.0},
    )
    assert sc.guidance.yaw_time_s is None and sc.guidance.water_speed_max_m_s == 2.0


# --- the noise model ---------------------------------------------------------------------------


def test_noise_is_a_function_of_seed_and_time_only() -> None:
    times = [0.05 * k for k in range(400)]
    a = NavNoise(NoiseModel(), 7)
    b = NavNoise(NoiseModel(), 7)
    forward = [a.error_at(t) for t in times]
    backward = [b.error_at(t) for t in reversed(times)][::-1]
    assert forward == backward
    assert NavNoise(NoiseModel(), 8).error_at(3.0) != forward[60]


def test_noise_has_the_stated_sizes() -> None:
    n = NavNoise(NoiseModel(), 1)
    errs = [n.error_at(0.05 * k) for k in range(20_000)]  # 1000 s
    vel = [e.vel_north_m_s for e in errs]
    assert statistics.pstdev(vel) == pytest.approx(0.01, rel=0.05)
    assert abs(statistics.fmean(vel)) < 0.001
    # Position: wandering 0.10 m (tau 100 s) + 0.01 m jitter (tau 1 s). Over 0.05 s a
    # Gauss-Markov process of sigma s and time constant tau moves by s sqrt(2 (1 - e^-dt/tau)):
    # the jitter's 0.01 sqrt(2 (1 - e^-0.05)) = 3.1 mm dominates the wander's 0.3 mm.
    north = np.array([e.north_m for e in errs])
    step = 0.01 * math.sqrt(2 * (1 - math.exp(-0.05)))
    assert np.std(np.diff(north)) == pytest.approx(step, rel=0.1)
    assert 0.03 < np.std(north) < 0.3
    # The implied velocity error is the DVL's level, not tenths of m/s.
    assert np.std(np.diff(north)) / 0.05 < 0.1
    yaw = np.degrees([e.yaw_rad for e in errs])
    assert np.std(np.diff(yaw)) == pytest.approx(0.1 * math.sqrt(2), rel=0.1)
    assert np.max(np.abs(yaw)) < 1.5


def test_bridge_and_offline_loop_see_the_same_errors() -> None:
    sc = load_scenario(MISSIONS / "paper.yaml")
    v = VehicleCore(sc, VehicleOptions(noise=NoiseModel(), noise_seed=5))
    noise = NavNoise(NoiseModel(), 5)
    for _ in range(3):
        v.advance(round(0.7 / v.step_s))
        tel = v.telemetry()
        e = noise.error_at(v.t_s)
        assert tel.north_m - v.state.north_m == pytest.approx(e.north_m, abs=1e-9)
        assert ssa(tel.yaw_rad - v.state.yaw_rad) == pytest.approx(e.yaw_rad, abs=1e-9)
        assert tel.water_speed_m_s == pytest.approx(
            math.hypot(v.state.u_r_m_s, v.state.v_r_m_s) + e.water_speed_m_s, abs=1e-9
        )


def test_simulate_with_noise_is_deterministic_and_measures_the_truth() -> None:
    base = load_scenario(MISSIONS / "paper.yaml", {"sim.noise_seed": 3})
    m1 = simulate(base).metrics()
    m2 = simulate(base).metrics()
    clean = simulate(load_scenario(MISSIONS / "paper.yaml")).metrics()
    assert m1 == m2
    assert m1["completed"] and m1["xte_rms_m"] != clean["xte_rms_m"]
    assert m1["xte_rms_m"] < 1.2 * clean["xte_rms_m"]


# --- closed loop: every current direction, three yaw authorities -------------------------------

DIRECTIONS = (0, 45, 90, 135, 180, 225, 270, 315)


@pytest.mark.slow
@pytest.mark.parametrize("mission", ["paper", "zigzag"])
@pytest.mark.parametrize("tau_n", [350.0, 100.0, 70.0])
def test_completes_in_every_direction(mission: str, tau_n: float) -> None:
    """The default configuration completes in all 8 current directions without a yaw limit
    cycle (full-scale reversals at a clean run's level: <= 8). Guidance at 10 Hz to halve
    the test's CPU (the 20 Hz table is in the bench report); the physics step is 0.01 s."""
    rms = []
    for direction in DIRECTIONS:
        sc = load_scenario(
            MISSIONS / f"{mission}.yaml",
            {
                "limits.tau_n_nm": tau_n,
                "current.direction_deg": direction,
                "sim.guidance_rate_hz": 10,
            },
        )
        m = simulate(sc).metrics()
        assert m["completed"], f"{mission} {tau_n} N m {direction} deg: not completed"
        assert m["torque_reversals"] <= 8, f"{mission} {tau_n} N m {direction} deg"
        rms.append(m["xte_rms_m"])
    if tau_n == 100.0:
        assert statistics.fmean(rms) <= 0.30


def test_the_failing_run_of_the_analysis_before_and_after() -> None:
    """docs/MODEL.md §8's failing run (paper mission, 100 N m, current towards
    180 deg): the paper's crab feedback limit-cycles on the leg into the current, the
    default law completes it with no full-scale reversal."""
    from sim_bridge.lab.figures import realistic_yaw_runs

    before, after = realistic_yaw_runs()
    mb, ma = before.metrics(), after.metrics()
    assert not mb["completed"] and mb["torque_reversals"] > 30
    # the limit cycle: the heading swings by more than +-60 deg on the 3rd leg
    yaw = [math.degrees(s["yaw_rad"]) for s in before.sim_states if s["t_s"] > 60.0]
    assert max(yaw) > 60.0 and min(yaw) < -60.0
    assert ma["completed"] and ma["torque_reversals"] == 0 and ma["xte_rms_m"] < 0.2

"""Closed-loop acceptance in process (no sockets): the paper scenario and its variants."""

from __future__ import annotations

import dataclasses
import itertools
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.core.angles import ssa
from companion.core.guidance_params import Law
from sim_bridge.sim.autopilot import YawMode
from sim_bridge.sim.current import CurrentModel
from sim_bridge.sim.offline import OfflineRun, simulate
from sim_bridge.sim.scenario import Scenario, load_scenario
from sim_bridge.sim.vehicle import VehicleState


@pytest.fixture(scope="module")
def paper(paper_yaml) -> Scenario:
    return load_scenario(paper_yaml)


@pytest.fixture(scope="module")
def paper_run(paper) -> OfflineRun:
    return simulate(paper)


def full_scale_reversals(run: OfflineRun, limit: float) -> int:
    """tau_N jumping from one limit to the other between physics steps: bang-bang chatter."""
    taus = [m["tau_n_nm"] for m in run.sim_states]
    hi = limit * (1 - 1e-6)
    return sum(
        1 for a, b in itertools.pairwise(taus) if (a >= hi and b <= -hi) or (a <= -hi and b >= hi)
    )


def test_paper_scenario_meets_the_acceptance_level(paper_run) -> None:
    m = paper_run.metrics()
    assert m["completed"]
    assert m["law"] == "selos_continuous" and m["sideslip"] is True
    # MODEL.md §7: 0.35 m or better at the default 20 Hz, RMS over the whole run
    assert m["xte_rms_m"] <= 0.35
    assert 50.0 < m["mission_time_s"] < 75.0


def test_without_sideslip_feedback_it_is_clearly_worse(paper, paper_run) -> None:
    with_sf = paper_run.metrics()["xte_rms_m"]
    without = simulate(paper.with_guidance(sideslip=False)).metrics()
    assert without["sideslip"] is False
    assert without["xte_rms_m"] > 1.8 * with_sf


def test_surge_saturates_on_the_fourth_leg(paper, paper_run) -> None:
    # The 4th leg (course -70 deg, 115 deg off the current) needs ~1.7 m/s through the
    # water; 350 N gives 1.43 m/s (MODEL.md §5), so tau_X sits at its limit there.
    run = paper_run
    leg_of_step = []
    for g in run.guidance:
        leg_of_step.extend([g["leg"]] * 5)
    on_leg4 = [m for m, leg in zip(run.sim_states, leg_of_step) if leg == 3]
    assert len(on_leg4) > 500
    saturated = sum(1 for m in on_leg4 if m["tau_x_n"] >= paper.vehicle.tau_x_max_n * (1 - 1e-6))
    assert saturated / len(on_leg4) > 0.6
    ground_speed = [math.hypot(m["u_m_s"], m["v_m_s"]) for m in on_leg4[len(on_leg4) // 2 :]]
    assert max(ground_speed) < 0.95 * paper.guidance.speed_m_s
    # elsewhere the surge limit is not hit in steady state: leg 2 (the long one) after 5 s
    on_leg2 = [m for m, leg in zip(run.sim_states, leg_of_step) if leg == 1][500:]
    assert all(m["tau_x_n"] < paper.vehicle.tau_x_max_n for m in on_leg2)


def realistic_yaw(sc: Scenario, mode: YawMode) -> Scenario:
    return dataclasses.replace(
        sc,
        vehicle=dataclasses.replace(sc.vehicle, tau_n_max_nm=100.0),
        gains=dataclasses.replace(sc.gains, yaw_mode=mode),
    )


def test_realistic_yaw_authority_completes_without_a_limit_cycle(paper) -> None:
    run = simulate(realistic_yaw(paper, YawMode.SHAPED))
    m = run.metrics()
    assert m["completed"]
    assert m["xte_rms_m"] < 0.5
    assert full_scale_reversals(run, 100.0) <= 3  # isolated, not a cycle (literal: > 30)
    # on the long 2nd leg, once settled, the heading holds its command
    errors = [
        math.degrees(ssa(g["heading_cmd_rad"] - run.sim_states[5 * i]["yaw_rad"]))
        for i, g in enumerate(run.guidance)
        if g["leg"] == 1
    ]
    tail = errors[len(errors) // 2 :]
    assert math.sqrt(sum(e * e for e in tail) / len(tail)) < 1.0


def test_the_literal_paper_loop_limit_cycles_with_realistic_authority(paper) -> None:
    # what the shaped mode is for: the same check fails for the literal high-gain loop
    run = simulate(realistic_yaw(paper, YawMode.PAPER))
    # 47 step-to-step jumps with the default guidance (the paper's crab feedback: > 50);
    # the shaped mode above: <= 3
    assert full_scale_reversals(run, 100.0) > 30


def test_runs_are_deterministic(paper) -> None:
    a = simulate(paper).sim_states
    b = simulate(paper).sim_states
    assert a == b


def test_a_current_stronger_than_the_vehicle_gives_finite_results(paper) -> None:
    sc = dataclasses.replace(paper, current=CurrentModel(2.0, math.radians(200.0)), duration_s=40.0)
    run = simulate(sc)
    m = run.metrics()
    assert not m["completed"]
    for msg in run.sim_states[::50]:
        assert all(math.isfinite(v) for v in msg.values())


def test_varying_current_is_seeded_and_reproducible(paper) -> None:
    model = CurrentModel(1.0, 0.8, speed_amplitude_m_s=0.3, direction_amplitude_rad=0.4, seed=7)
    assert model.ned_at(12.5) == CurrentModel(1.0, 0.8, 0.3, 0.4, seed=7).ned_at(12.5)
    assert model.ned_at(12.5) != CurrentModel(1.0, 0.8, 0.3, 0.4, seed=8).ned_at(12.5)
    speeds = [model.speed_direction_at(t)[0] for t in range(0, 600, 5)]
    assert min(speeds) >= 0.7 - 1e-9 and max(speeds) <= 1.3 + 1e-9
    run = simulate(dataclasses.replace(paper, current=model))
    assert run.metrics()["completed"]


def transformed(sc: Scenario, theta: float, dn: float, de: float, mirror: bool) -> Scenario:
    """Rotate by theta about the origin, mirror east <-> -east first if asked, then shift."""
    c, s = math.cos(theta), math.sin(theta)

    def pt(n: float, e: float) -> tuple[float, float]:
        if mirror:
            e = -e
        return (c * n - s * e + dn, s * n + c * e + de)

    sign = -1.0 if mirror else 1.0
    wps = tuple(pt(n, e) for n, e in sc.waypoints.points_ne_m)
    n0, e0 = pt(sc.initial.north_m, sc.initial.east_m)
    cur = sc.current
    return dataclasses.replace(
        sc,
        waypoints=dataclasses.replace(sc.waypoints, points_ne_m=wps),
        initial=VehicleState(n0, e0, ssa(sign * sc.initial.yaw_rad + theta)),
        current=dataclasses.replace(cur, direction_rad=sign * cur.direction_rad + theta),
    )


@settings(max_examples=6, deadline=None, derandomize=True)
@given(
    theta=st.floats(-math.pi, math.pi),
    dn=st.floats(-500.0, 500.0),
    de=st.floats(-500.0, 500.0),
    mirror=st.booleans(),
    law=st.sampled_from([Law.SELOS_CONTINUOUS, Law.ILOS, Law.ALOS, Law.LLOS]),
)
def test_cross_track_history_is_invariant_under_rotation_translation_and_mirroring(
    paper, theta, dn, de, mirror, law
) -> None:
    base = dataclasses.replace(paper, duration_s=25.0).with_guidance(law=law)
    a = simulate(base).guidance
    b = simulate(transformed(base, theta, dn, de, mirror)).guidance
    assert len(a) == len(b)
    sign = -1.0 if mirror else 1.0
    for ga, gb in zip(a, b):
        assert gb["leg"] == ga["leg"]
        assert gb["cross_track_m"] == pytest.approx(sign * ga["cross_track_m"], abs=1e-6)

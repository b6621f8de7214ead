"""The numpy baselines of the benchmarks compute what the product computes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.core.guidance import GuidanceState, NavSample, Path, guidance_step
from companion.core.guidance_params import GuidanceParams
from sim_bridge.lab.baseline import guidance_step_numpy, plant_step_numpy
from sim_bridge.sim.autopilot import AutopilotGains
from sim_bridge.sim.plant import Setpoint, plant_step
from sim_bridge.sim.vehicle import VehicleState


@pytest.mark.parametrize("cross", [0.0, 0.3, -0.7, 2.5, -30.0])
@pytest.mark.parametrize("speed_scale", [1.0, 0.08])  # 0.08: inside the crab-angle ramp
def test_numpy_guidance_matches_the_core(cross: float, speed_scale: float) -> None:
    p = GuidanceParams()
    path = Path(((0.0, 0.0), (10.0, 4.0)))
    c, s = 10 / math.hypot(10, 4), 4 / math.hypot(10, 4)
    pos = (3.0 * c - cross * s, 3.0 * s + cross * c)
    vn, ve = 0.7 * speed_scale, 0.5 * speed_scale
    state, _ = guidance_step(p, path, GuidanceState(), NavSample(0.0, *pos, 0.2, 0.8, 0.3))
    _, out = guidance_step(p, path, state, NavSample(0.05, *pos, 0.25, vn, ve))
    h, u, chi, _, _ = guidance_step_numpy(
        p, np.array([0.0, 0.0]), np.array([10.0, 4.0]), state.beta_f_rad, state.sway_f_m_s,
        0.05, np.array(pos), 0.25, np.array([vn, ve]),
    )  # fmt: skip
    assert (h, u, chi) == pytest.approx(
        (out.heading_cmd_rad, out.surge_cmd_m_s, out.course_cmd_rad), abs=1e-12
    )


@pytest.mark.parametrize("tau_n_max", [350.0, 100.0])
def test_numpy_plant_matches_the_core(girona, tau_n_max: float) -> None:
    import dataclasses

    vp = dataclasses.replace(girona, tau_n_max_nm=tau_n_max)
    g = AutopilotGains()
    s = VehicleState(1.0, 2.0, 0.4, 0.8, -0.1, 0.2)
    sp = Setpoint(0.6, 0.7, 1.2)
    x = np.array([1.0, 2.0, 0.4, 0.8, -0.1, 0.2])
    for _ in range(50):
        s, _, _ = plant_step(vp, g, s, sp, 0.5, 0.4, 0.01)
        x = plant_step_numpy(vp, g, x, np.array([0.6, 0.7]), 1.2, np.array([0.5, 0.4]), 0.01)
    got = [s.north_m, s.east_m, s.yaw_rad, s.u_r_m_s, s.v_r_m_s, s.r_rad_s]
    assert got == pytest.approx(list(x), abs=1e-9)

"""The metrics of ARCHITECTURE.md on hand-built messages."""

from __future__ import annotations

import numpy as np
import pytest

from companion.logs.metrics import (
    compute_metrics,
    convergence_time_s,
    distances_to_polyline,
    metrics_from_messages,
)

PATH = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]


def guidance(times, finished_at=None, leg=0, xte=0.0):
    return [
        {
            "t_s": t,
            "leg": leg,
            "cross_track_m": xte,
            "finished": finished_at is not None and t >= finished_at,
        }
        for t in times
    ]


def state(t, n, e, tau_x=0.0, tau_n=0.0, u_r=0.0, r=0.0):
    return {
        "t_s": t,
        "north_m": n,
        "east_m": e,
        "tau_x_n": tau_x,
        "tau_n_nm": tau_n,
        "u_r_m_s": u_r,
        "r_rad_s": r,
    }


def test_distance_to_polyline_by_hand() -> None:
    n = np.array([5.0, 12.0, -3.0, 10.0])
    e = np.array([2.0, 5.0, 0.0, 10.0])
    # 2 m beside leg 1; 2 m north of leg 2; 3 m behind the start; on the last waypoint
    assert distances_to_polyline(n, e, PATH) == pytest.approx([2.0, 2.0, 3.0, 0.0])


def test_rms_max_completion_and_window() -> None:
    # GIVEN 1 m off the path for the whole run, finished at t = 2, then 5 m off afterwards
    sims = [state(0.0, 1.0, 1.0), state(1.0, 2.0, 1.0), state(2.0, 3.0, 1.0), state(3.0, 3.0, 5.0)]
    m = compute_metrics(
        path_ne_m=PATH, guidance=guidance([0.0, 1.0, 2.0, 3.0], 2.0), sim_states=sims
    )
    # THEN the post-completion sample is outside the window
    assert m["completed"] is True
    assert m["mission_time_s"] == 2.0
    assert m["xte_rms_m"] == pytest.approx(1.0)
    assert m["xte_max_m"] == pytest.approx(1.0)


def test_rms_is_over_time_not_over_samples() -> None:
    # 1 m off from 0 to 9 s sampled once a second, 3 m off from 10 to 11 s sampled ten
    # times a second. Over time (trapezoid on d^2): 9 * 1 + (1 + 9) / 2 + 1 * 9 = 23 m^2 s
    # in 11 s; over samples it would be sqrt((10 + 11 * 9) / 21) = 2.28 m.
    times = [float(i) for i in range(11)] + [10.0 + 0.1 * k for k in range(1, 11)]
    east = [1.0] * 10 + [3.0] * 11
    sims = [state(t, 5.0, e) for t, e in zip(times, east)]
    m = compute_metrics(
        path_ne_m=[[0.0, 0.0], [20.0, 0.0]], guidance=guidance(times), sim_states=sims
    )
    assert m["xte_rms_m"] == pytest.approx((23.0 / 11.0) ** 0.5)


def test_energy_and_saturation_fraction() -> None:
    # 100 N at 1 m/s for 1 s, then 10 N m at 0.5 rad/s for 1 s: 100 J + 5 J
    sims = [
        state(0.0, 0, 0, tau_x=100.0, u_r=1.0),
        state(1.0, 1, 0, tau_n=10.0, r=-0.5),
        state(2.0, 2, 0),
    ]
    m = compute_metrics(
        path_ne_m=PATH, guidance=guidance([0.0, 1.0, 2.0]), sim_states=sims,
        tau_x_max_n=100.0, tau_n_max_nm=350.0,
    )  # fmt: skip
    assert m["energy_kj"] == pytest.approx(0.105)
    assert m["saturation_fraction"] == pytest.approx(0.5)  # tau_X at its limit for 1 of 2 s
    assert m["completed"] is False and m["mission_time_s"] is None


def test_positions_only_logs_have_no_energy() -> None:
    m = metrics_from_messages(
        {"law": "selos", "sideslip": True},
        PATH,
        guidance([0.0, 1.0]),
        positions=[(0.0, 1.0, 0.5), (1.0, 2.0, -0.5)],
    )
    assert m["xte_rms_m"] == pytest.approx(0.5)
    assert m["energy_kj"] is None and m["saturation_fraction"] is None
    assert (m["law"], m["sideslip"]) == ("selos", True)


def test_no_guidance_is_an_error() -> None:
    with pytest.raises(ValueError, match="no /guidance/state"):
        compute_metrics(path_ne_m=PATH, guidance=[], sim_states=[state(0, 0, 0)])


def test_convergence_time_is_the_last_entry_into_the_band() -> None:
    xtes = [20.0, 5.0, 0.2, 0.4, 0.1, 0.05, 0.0]
    g = [
        {"t_s": float(i), "leg": 0, "cross_track_m": x, "finished": False}
        for i, x in enumerate(xtes)
    ]
    assert convergence_time_s(g, band_m=0.25) == 4.0
    g.append({"t_s": 7.0, "leg": 1, "cross_track_m": 3.0, "finished": False})  # next leg: ignored
    assert convergence_time_s(g, band_m=0.25) == 4.0
    assert convergence_time_s([{"t_s": 0.0, "leg": 0, "cross_track_m": 1.0}], band_m=0.25) is None

"""sim_bridge.lab.bench_soak: the soak's mission and its figures.

The soak itself (an hour of vehicle time, ~4 min) is a benchmark (`make soak`, `make bench
--only soak`), not a test; here: the shipped mission is the generator's, and the figures
are computed as stated from readings derived by hand.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest

from companion.missions.files import read_mission
from companion.missions.waypoints import waypoints_ned_from_mission
from sim_bridge.lab.bench_soak import (
    LANE_M,
    LANE_SPACING_M,
    SOAK_MISSION,
    SOAK_SCENARIO,
    SoakResult,
    lawnmower_points_ne_m,
    rss_kb,
    write_lawnmower,
)
from sim_bridge.sim.scenario import load_scenario


def test_the_shipped_soak_mission_is_the_generators_lawnmower(tmp_path: Path) -> None:
    scenario = load_scenario(SOAK_SCENARIO)
    again = tmp_path / "again.waypoints"
    write_lawnmower(
        again, 72, lat_deg=scenario.origin_lat_deg, lon_deg=scenario.origin_lon_deg
    )
    assert again.read_text() == SOAK_MISSION.read_text()
    mission = read_mission(SOAK_MISSION)
    assert mission.count == 1 + 144  # the home and 144 waypoints
    # 72 lanes north and back, 5 m apart: waypoint 2k-1, 2k at east 5 (k - 1)
    points = lawnmower_points_ne_m(72)
    assert points[:4] == [(0.0, 0.0), (LANE_M, 0.0), (LANE_M, LANE_SPACING_M), (0.0, 5.0)]
    ned, warnings = waypoints_ned_from_mission(
        mission, scenario.origin_lat_deg, scenario.origin_lon_deg
    )
    assert warnings == []
    assert len(ned) == len(points)
    assert max(math.dist((w.north_m, w.east_m), p) for w, p in zip(ned, points)) < 0.01
    assert {w.acceptance_radius_m for w in ned} == {0.8}
    assert scenario.current.speed_m_s == 0.5  # across the lanes (towards the east)
    assert scenario.current.direction_rad == pytest.approx(math.pi / 2)


def test_the_figures_are_read_at_20_percent_and_at_the_end() -> None:
    # engaged at 100 s, complete at 1100 s: 20 % of the run is 300 s
    result = SoakResult(
        completed=True,
        engaged_t_s=100.0,
        complete_t_s=1100.0,
        rss=((100.0, 50_000), (250.0, 59_000), (300.0, 60_000), (700.0, 60_300), (1100.0, 61_200)),
        log_bytes=45_000_000,
        log_files=1,
        wall_s=50.0,
        light=False,
    )
    assert result.run_s == 1000.0
    assert result.rss_at(0.2) == 60_000 and result.rss_at(1.0) == 61_200
    assert result.growth == pytest.approx(1200 / 60_000)  # 2 %
    assert result.mb_per_hour == pytest.approx(45.0 / (1000.0 / 3600.0))  # 162 MB/h


def test_rss_is_read_for_a_live_process_and_none_for_a_gone_one() -> None:
    kb = rss_kb(os.getpid())
    assert kb is not None and 10_000 < kb < 10_000_000
    assert rss_kb(2**22 + 1) is None  # above Linux's largest pid

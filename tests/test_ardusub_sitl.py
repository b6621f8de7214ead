"""Against ArduPilot's real ArduSub SITL, and the measurement's own arithmetic.

The SITL tests are opt-in: they run only when `SELOS_ARDUSUB_SITL` names an `ardusub`
binary built from ArduPilot's source (docs/REAL_FIRMWARE.md, "On a real ArduSub SITL"), and
they take minutes (the SITL flies in real time; the runs of a test overlap, each in its own network
namespace). The metric tests below always run.
"""

from __future__ import annotations

import dataclasses
import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from sim_bridge.lab.sitl_ardusub import (
    ENV_SITL,
    RunResult,
    main,
    markdown_table,
    run_many,
    variant_specs,
)
from sim_bridge.lab.sitl_missions import depth_mission, depth_reference, lawnmower, track_metrics

SITL = os.environ.get(ENV_SITL)
needs_sitl = pytest.mark.skipif(
    not SITL or not Path(SITL).is_file() or shutil.which("unshare") is None,
    reason=f"{ENV_SITL} does not name an ardusub binary (or no unshare)",
)


# --- the arithmetic ---------------------------------------------------------------------------


def test_lawnmower_lanes_go_north_and_back_stepping_east() -> None:
    m = lawnmower(lanes=4, length_m=40.0, spacing_m=10.0, depth_m=3.0)
    assert m.waypoints_ne_m == (
        (40.0, 0.0), (40.0, 10.0), (0.0, 10.0), (0.0, 20.0), (40.0, 20.0), (40.0, 30.0),
        (0.0, 30.0),
    )  # fmt: skip
    assert m.depths_m == (3.0,) * 7 and m.start_depth_m == 3.0


def test_track_metrics_by_hand() -> None:
    # lanes of 10 m, 5 m apart: start (0, 0), (10, 0), (10, 5), (0, 5)
    mission = lawnmower(lanes=2, length_m=10.0, spacing_m=5.0, depth_m=3.0)
    samples = [
        (-1.0, 50.0, 50.0, 0.0),  # before engagement: not counted
        (0.0, 0.0, 0.0, 3.0),  # the engagement point: on the path
        (1.0, 5.0, 0.3, 3.1),  # 0.3 m off the lane, 0.1 m deep
        (2.0, 10.0, 2.5, 3.0),  # on the connector
        (3.0, 5.0, 5.4, 2.8),  # 0.4 m off the lane back, 0.2 m shallow
        (4.0, 50.0, 50.0, 0.0),  # after completion: not counted
    ]
    m = track_metrics(samples, mission, t_start_s=0.0, t_end_s=3.0)
    assert m.samples == 4
    assert m.horizontal_rms_m == pytest.approx(math.sqrt((0.09 + 0.16) / 4))  # 0.25
    assert m.horizontal_max_m == pytest.approx(0.4)
    assert m.depth_rms_m == pytest.approx(math.sqrt((0.01 + 0.04) / 4))
    assert m.depth_max_m == pytest.approx(0.2)
    assert m.mission_time_s == 3.0
    with pytest.raises(ValueError, match="fewer than two"):
        track_metrics(samples, mission, t_start_s=10.0, t_end_s=20.0)


def test_depth_reference_is_interpolated_along_each_leg() -> None:
    # start (0, 0) at 2 m, then (30, 0) 2 m, (30, 10) 5 m, (0, 10) 5 m, (0, 20) 1 m
    m = depth_mission()
    poly = np.asarray([(0.0, 0.0), *m.waypoints_ne_m])
    depths = np.asarray([m.start_depth_m, *m.depths_m])
    north = np.array([15.0, 30.0, 31.0, 15.0, 0.0, -0.5])
    east = np.array([0.0, 5.0, 7.5, 10.2, 15.0, 20.0])
    ref = depth_reference(north, east, poly, depths)
    assert ref == pytest.approx([2.0, 3.5, 4.25, 5.0, 3.0, 1.0])


def test_the_legs_are_counted_from_waypoint_1_by_hand() -> None:
    # lanes of 10 m, 5 m apart, 2 m deep, from the surface (the drifting start): start
    # (0, 0) at 0 m, then (10, 0), (10, 5), (0, 5), each 2 m
    mission = dataclasses.replace(
        lawnmower(lanes=2, length_m=10.0, spacing_m=5.0, depth_m=2.0), start_depth_m=0.0
    )
    samples = [
        (0.0, 0.0, 0.0, 0.0),  # engagement, on the path at the surface
        (1.0, 5.0, 0.6, 1.0),  # 0.6 m off the first leg, halfway down it: 1 m is the depth
        (2.0, 9.5, 0.3, 2.0),  # 0.58 m from waypoint 1: reached; 0.3 m off, 1.9 m expected
        (3.0, 10.4, 2.5, 2.0),  # 0.4 m off the connector
        (4.0, 5.0, 5.2, 2.0),  # 0.2 m off the lane back
    ]
    m = track_metrics(samples, mission, t_start_s=0.0, t_end_s=4.0, wp1_radius_m=1.0)
    assert m.t_wp1_s == 2.0
    assert m.legs_rms_m == pytest.approx(math.sqrt((0.09 + 0.16 + 0.04) / 3))
    assert m.legs_max_m == pytest.approx(0.4)
    # the whole run has the first leg's 0.6 m too
    assert m.horizontal_rms_m == pytest.approx(math.sqrt((0.36 + 0.09 + 0.16 + 0.04) / 5))
    assert m.horizontal_max_m == m.first_seconds_max_m == pytest.approx(0.6)
    # the depth from the start's 0 m at engagement down to waypoint 1's 2 m along the leg
    assert m.depth_max_m == pytest.approx(0.1)  # at (9.5, 0.3): 2.0 against 1.9
    assert m.depth_rms_m == pytest.approx(math.sqrt(0.01 / 5))
    # by default waypoint 1's circle is ArduSub's WPNAV_RADIUS (2 m): the same sample
    default = track_metrics(samples, mission, t_start_s=0.0, t_end_s=4.0)
    assert (default.t_wp1_s, default.legs_max_m) == (2.0, m.legs_max_m)
    # never within 0.5 m of it: no legs to measure
    never = track_metrics(samples, mission, t_start_s=0.0, t_end_s=4.0, wp1_radius_m=0.5)
    assert math.isnan(never.t_wp1_s) and math.isnan(never.legs_rms_m)
    assert math.isnan(never.legs_max_m)


def test_markdown_table_lists_every_run() -> None:
    metrics = {
        "samples": 10, "horizontal_rms_m": 0.1234, "horizontal_max_m": 0.5, "depth_rms_m": 0.05,
        "depth_max_m": 0.1, "mission_time_s": 170.04, "first_seconds_max_m": 0.25,
        "t_wp1_s": 80.0, "legs_rms_m": 0.0876, "legs_max_m": 0.4,
    }  # fmt: skip
    never = {**metrics, "t_wp1_s": math.nan, "legs_rms_m": math.nan, "legs_max_m": math.nan}
    old = {k: v for k, v in metrics.items() if not k.startswith(("legs", "t_wp1", "first"))}
    text = markdown_table(
        [
            RunResult("auto", "auto", "lawnmower", 0.5, True, metrics),
            RunResult("companion path", "companion", "lawnmower", 1.0, False, None, ["exit 1"]),
            RunResult("auto", "auto", "lawnmower", 1.0, False, never, start="drift"),
            RunResult("auto", "auto", "lawnmower", 0.5, True, old),  # a result.json from before
        ]
    )
    lines = text.splitlines()
    assert lines[0] == (
        "| current (m/s) | who | completed | first 15 s max (m) | legs RMS (m) | legs max (m) "
        "| whole RMS (m) | whole max (m) | depth RMS (m) | mission time (s) |"
    )
    assert lines[1] == "|" + "---|" * 10
    whole = "| 0.123 | 0.500 | 0.050 | 170.0 |"
    assert lines[2] == "| 0.5 | auto | yes | 0.250 | 0.088 | 0.400 " + whole
    assert lines[3].startswith("| 1 | companion path | no run |") and lines[3].count("|") == 11
    assert lines[4] == "| 1 | auto, drift | NO | 0.250 | - | - " + whole
    assert lines[5] == "| 0.5 | auto | yes | - | - | - " + whole


def test_without_a_sitl_binary_the_harness_says_so_and_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = str(tmp_path / "ardusub")
    with pytest.raises(SystemExit) as exc:
        main(["run", "--mode", "auto", "--out", str(tmp_path), "--sitl", missing])
    assert exc.value.code == 2
    assert f"must name the ardusub binary, got {missing!r}" in capsys.readouterr().err


# --- the real autopilot (opt-in) --------------------------------------------------------------


def _by_label(results: list[RunResult]) -> dict[str, RunResult]:
    for r in results:
        assert r.metrics is not None, f"{r.label}: {r.notes}"
    return {r.label: r for r in results}


@needs_sitl
def test_path_mode_beats_auto_in_a_strong_cross_current(tmp_path: Path) -> None:
    # Issue 9 item 3: lawnmower (4 lanes of 40 m, 10 m apart, 1 m/s) in a 1.0 m/s current
    # across the lanes: the companion's `path` mode against ArduSub's own AUTO
    assert SITL is not None
    specs = variant_specs(SITL, tmp_path, currents=[1.0], variants=["auto", "companion path"])
    results = run_many(specs, jobs=2)
    print("\n" + markdown_table(results))
    runs = _by_label(results)
    auto, path = runs["auto"], runs["companion path"]
    assert auto.completed and path.completed
    assert auto.metrics is not None and path.metrics is not None
    assert path.metrics["horizontal_rms_m"] < auto.metrics["horizontal_rms_m"]
    assert path.metrics["horizontal_max_m"] <= auto.metrics["horizontal_max_m"]
    assert path.metrics["mission_time_s"] <= auto.metrics["mission_time_s"]


@needs_sitl
def test_the_default_beats_auto_on_the_vectored_frame_in_a_cross_current(tmp_path: Path) -> None:
    # Issue 16: no --config at all. The companion reads FRAME_CONFIG 1 (Vectored: lateral
    # thrust) and ARSPD_TYPE 0 (no speed through the water) and picks `path` and the
    # measured crab; on the lawnmower in a 0.5 m/s current across the lanes it holds the
    # track better than ArduSub's own AUTO, in RMS and in maximum from engagement on
    assert SITL is not None
    specs = variant_specs(SITL, tmp_path, currents=[0.5], variants=["auto", "companion default"])
    results = run_many(specs, jobs=2)
    print("\n" + markdown_table(results))
    runs = _by_label(results)
    auto, default = runs["auto"], runs["companion default"]
    assert auto.completed and default.completed
    assert auto.metrics is not None and default.metrics is not None
    assert default.metrics["horizontal_rms_m"] < auto.metrics["horizontal_rms_m"]
    assert default.metrics["horizontal_max_m"] < auto.metrics["horizontal_max_m"]
    log = (tmp_path / "lawnmower_0.5_companion_default" / "companion.log").read_text()
    assert "velocity_setpoint path (FRAME_CONFIG 1 Vectored: pushes sideways)" in log
    assert "crab_source current (ARSPD_TYPE 0" in log


@pytest.fixture(scope="module")
def depth_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, RunResult]:
    """Issue 9 item 4: the depth mission (-2, -5, -5, -1 m) in a 0.5 m/s cross current,
    flown by AUTO, the companion's default and its `path` mode."""
    assert SITL is not None
    out = tmp_path_factory.mktemp("depths")
    specs = variant_specs(
        SITL,
        out,
        currents=[0.5],
        mission="depths",
        variants=["auto", "companion default", "companion path"],
    )
    results = run_many(specs, jobs=3)
    print("\n" + markdown_table(results))
    return _by_label(results)


@needs_sitl
def test_depth_mission_completes_and_holds_the_track_beside_auto(
    depth_runs: dict[str, RunResult],
) -> None:
    for label, run in depth_runs.items():
        assert run.completed, label
        assert run.metrics is not None
        assert run.metrics["horizontal_rms_m"] < 0.25, label
        assert run.metrics["horizontal_max_m"] < 1.0, label
    # the comparison flies the depths: AUTO follows the interpolated profile
    auto = depth_runs["auto"].metrics
    assert auto is not None and auto["depth_rms_m"] < 0.3


@needs_sitl
def test_companion_follows_the_mission_depths(depth_runs: dict[str, RunResult]) -> None:
    for label in ("companion default", "companion path"):
        metrics = depth_runs[label].metrics
        assert metrics is not None
        assert metrics["depth_rms_m"] <= 0.15, label

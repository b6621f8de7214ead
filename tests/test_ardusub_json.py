"""The real ArduSub firmware flying the Girona 500 (`--model JSON`, docs/MODEL.md §13), and the
harness's own arithmetic for those runs.

The firmware tests are opt-in: they run only when `SELOS_ARDUSUB_SITL` names an `ardusub`
binary built from ArduPilot's source (docs/REAL_FIRMWARE.md, "On a real ArduSub SITL"). They fly at
`SELOS_ARDUSUB_SPEEDUP` (default 10; the physics runs in lock-step, so ArduSub and the
vehicle do the same at any speed, and the companion steps on the vehicle's clock,
docs/MODEL.md §12). The other tests always run.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path

import pytest

from companion.core.guidance_params import GuidanceParams
from companion.core.turning import autopilot_yaw_limits, derive_turning
from companion.missions.geodesy import geodetic_from_ned
from sim_bridge.lab.sitl_ardusub import (
    ENV_SITL,
    RunResult,
    RunSpec,
    companion_config,
    markdown_table,
    parse_currents,
    parse_param,
    run_many,
    variant_specs,
)
from sim_bridge.lab.sitl_json import (
    GIRONA500_PARM,
    scenario_text,
)
from sim_bridge.lab.sitl_missions import lawnmower, mission_items, paper_mission, track_metrics
from sim_bridge.sim.scenario import load_scenario

SITL = os.environ.get(ENV_SITL)
SPEEDUP = float(os.environ.get("SELOS_ARDUSUB_SPEEDUP", "10"))
needs_sitl = pytest.mark.skipif(
    not SITL or not Path(SITL).is_file() or shutil.which("unshare") is None,
    reason=f"{ENV_SITL} does not name an ardusub binary (or no unshare)",
)


def girona500_parm() -> dict[str, float]:
    """NAME -> value of missions/ardusub/girona500.parm (one `NAME VALUE` per line, `#`
    comments on lines of their own)."""
    params = {}
    for line in GIRONA500_PARM.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, value = line.split()
            params[name] = float(value)
    return params


# --- the arithmetic ---------------------------------------------------------------------------


def test_the_runs_scenario_is_a_scenario_with_the_current_from_where_it_is_said(
    tmp_path: Path,
) -> None:
    path = tmp_path / "scenario.yaml"
    path.write_text(
        scenario_text(lawnmower(), current_m_s=0.5, current_from_deg=270.0, noise_seed=7)
    )
    sc = load_scenario(path)
    # from the west: towards the east (90 deg)
    cn, ce = sc.current.ned_at(0.0)
    assert (cn, ce) == pytest.approx((0.0, 0.5), abs=1e-12)
    assert sc.initial.north_m == sc.initial.east_m == 0.0 and sc.sim.noise_seed == 7
    assert sc.vehicle_name == "girona500"
    assert (sc.origin_lat_deg, sc.origin_lon_deg) == (41.9794, 2.8214)


def test_currents_are_speeds_from_the_west_unless_said() -> None:
    assert parse_currents("0,0.5,1.0,0.5@180") == [
        (0.0, 270.0), (0.5, 270.0), (1.0, 270.0), (0.5, 180.0),
    ]  # fmt: skip


def test_the_companion_picks_its_setpoint_mode_itself_on_both_frames() -> None:
    assert companion_config("companion default") is None  # auto, both frames
    assert companion_config("companion ilos") == {"guidance": {"law": "ilos"}}


def test_on_the_json_model_the_companion_reads_its_yaw_from_girona500_parm(tmp_path: Path) -> None:
    # no vehicle file any more: ArduSub's ATC_RATE_Y_MAX 40 deg/s (below GUIDED's 60 deg/s
    # slew) and ATC_ACCEL_Y_MAX in girona500.parm give what girona500_companion.yaml used to
    # say (40 deg/s, a 0.3 m/s corner, 10 deg/s for the crab's turn rate), by the rule of
    # companion/core/turning.py
    parm = girona500_parm()
    rate, accel, _ = autopilot_yaw_limits(parm, is_sub=True)
    turning = derive_turning(rate, accel, r_min_m=GuidanceParams().r_min_m)
    assert turning.yaw_rate_max_rad_s == pytest.approx(math.radians(40.0))
    assert turning.yaw_accel_max_rad_s2 == pytest.approx(math.radians(200.0))
    assert turning.corner_speed_m_s == pytest.approx(0.279, abs=1e-3)
    assert turning.sideslip_turn_rate_rad_s == pytest.approx(math.radians(10.0))
    # the same body on either model and at any speed-up: the default needs no file at all
    specs = variant_specs("/bin/true", tmp_path, currents=[0.5], model="json",
                          variants=["companion default", "companion ilos"],
                          speedup=10.0)  # fmt: skip
    assert specs[0][0].config is None
    assert json.loads(Path(specs[1][0].config or "").read_text()) == {"guidance": {"law": "ilos"}}


@pytest.mark.parametrize(
    ("text", "expected"),
    [("ATC_RATE_Y_MAX=30", ("ATC_RATE_Y_MAX", 30.0)), ("psc_velxy_p=1.5", ("PSC_VELXY_P", 1.5))],
)
def test_a_parameter_on_the_command_line(text: str, expected: tuple[str, float]) -> None:
    assert parse_param(text) == expected


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("ATC_RATE_Y_MAX", "want NAME=VALUE"),
        ("=30", "want NAME=VALUE"),
        ("A_VERY_LONG_PARAMETER=1", "want NAME=VALUE"),
        ("ATC_RATE_Y_MAX=fast", "'fast' is not a number"),
        ("ATC_RATE_Y_MAX=nan", "'nan' is not finite"),
    ],
)
def test_a_bad_parameter_is_a_usage_error(text: str, message: str, capsys) -> None:
    from sim_bridge.lab.sitl_ardusub import main

    with pytest.raises(SystemExit) as exit_:
        main(["run", "--mode", "auto", "--out", "x", "--sitl", "/bin/true", "--param", text])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


#: Parameters whose values a `--param` must carry exactly: an integer, a float32-unfriendly
#: decimal and a value `{:g}` would round (1.0000001 is "1" in six digits).
PARAMS = (("ATC_RATE_Y_MAX", 45.0), ("PSC_VELXY_P", 0.1), ("WPNAV_ACCEL", 1.0000001))


def test_parameters_go_to_the_isolated_run_and_the_table(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """`table --param` gives every run of the matrix the parameters, and each isolated run
    gets them as `--param NAME=VALUE` that the module's own parser reads back to the same
    values (the namespace is not made: `in_netns` is replaced, no SITL starts)."""
    import sim_bridge.lab.sitl_ardusub as lab

    calls: list[tuple[str, list[str]]] = []

    def in_netns(module: str, argv: list[str]) -> int:
        calls.append((module, list(argv)))
        return 3  # no result.json: the run is "exit 3"

    monkeypatch.setattr(lab, "in_netns", in_netns)
    monkeypatch.delenv(lab._ENV_IN_NETNS, raising=False)
    sitl = tmp_path / "ardusub"
    sitl.write_bytes(b"")  # `main` only checks that it is a file
    out = tmp_path / "table"
    params = [f"--param={name.lower()}={value!r}" for name, value in PARAMS]
    # WHEN a table of 2 currents x 2 variants is asked for with three parameters
    code = lab.main(
        ["table", "--out", str(out), "--sitl", str(sitl), "--currents", "0,0.5@180",
         "--variants", "auto,companion ilos", "--model", "json", *params]
    )  # fmt: skip
    # THEN no run had a result (exit 1), and each of the four was started once, in its
    # own folder, with every parameter as given
    assert code == 1
    assert len(calls) == 4 and {module for module, _ in calls} == {lab.MODULE}
    parsed = [lab._parser().parse_args(argv) for _, argv in calls]
    assert sorted((a.current, a.current_from, a.label) for a in parsed) == [
        (0.0, 270.0, "auto"), (0.0, 270.0, "companion ilos"),
        (0.5, 180.0, "auto"), (0.5, 180.0, "companion ilos"),
    ]  # fmt: skip
    assert len({a.out for a in parsed}) == 4
    for args in parsed:
        assert args.command == "run" and args.model == "json"
        assert args.param == list(PARAMS), args.param
    # AND a single isolated run passes them on too, as does `run` itself (which goes into
    # its namespace with its own command line)
    calls.clear()
    spec = RunSpec(str(sitl), "auto", 0.5, params=PARAMS)
    result = lab.run_isolated(spec, tmp_path / "one")
    assert result.notes == ["exit 3"] and result.metrics is None
    ((_, argv),) = calls
    assert lab._parser().parse_args(argv).param == list(PARAMS)
    calls.clear()
    run = ["run", "--mode", "auto", "--out", str(tmp_path / "r"), "--sitl", str(sitl), *params]
    assert lab.main(run) == 3
    assert calls == [(lab.MODULE, run)]


def test_the_paper_mission_starts_where_the_vehicle_is() -> None:
    m = paper_mission().moved(2.0, -1.0)
    assert m.waypoints_ne_m[0] == (8.0, -1.0)  # (10, 5) from the paper's start (4, 5)
    assert m.waypoints_ne_m[-1] == (30.0, 11.5)
    items = mission_items(m, (41.9794, 2.8214))
    assert [i.param2 for i in items[1:]] == [0.8] * 5  # the paper's circle of acceptance
    lat, lon = geodetic_from_ned(8.0, -1.0, 41.9794, 2.8214)
    assert (items[1].x, items[1].y) == (round(lat * 1e7), round(lon * 1e7))


def test_the_first_seconds_maximum() -> None:
    mission = lawnmower(lanes=1, length_m=10.0)
    samples = [
        (0.0, 0.0, 0.0, 3.0),
        (5.0, 5.0, 0.8, 3.0),
        (20.0, 8.0, 0.2, 3.0),
        (25.0, 10.0, 0.0, 3.0),
    ]
    m = track_metrics(samples, mission, t_start_s=0.0, t_end_s=25.0, first_seconds_s=15.0)
    assert m.first_seconds_max_m == pytest.approx(0.8) and m.horizontal_max_m == pytest.approx(0.8)
    late = track_metrics(samples, mission, t_start_s=0.0, t_end_s=25.0, first_seconds_s=4.0)
    assert late.first_seconds_max_m == 0.0


def test_the_json_table_says_where_the_current_comes_from() -> None:
    metrics = {
        "samples": 10, "horizontal_rms_m": 0.1, "horizontal_max_m": 0.5, "depth_rms_m": 0.01,
        "depth_max_m": 0.02, "mission_time_s": 200.0, "first_seconds_max_m": 0.25,
        "t_wp1_s": 60.0, "legs_rms_m": 0.08, "legs_max_m": 0.3,
    }  # fmt: skip
    text = markdown_table(
        [RunResult("auto", "auto", "lawnmower", 0.5, True, metrics, [], 180.0, "json")]
    )
    row = "| 0.5 from 180 | auto | yes | 0.250 | 0.080 | 0.300 | 0.100 | 0.500 | 0.010 | 200.0 |"
    assert row in text


def test_the_parameter_file_is_for_the_frame_without_lateral_thrust() -> None:
    params = girona500_parm()
    assert params["FRAME_CONFIG"] == 4  # SimpleROV-3
    assert params["WPNAV_SPEED"] == 100
    assert {params[f"MOT_{n}_DIRECTION"] for n in (1, 2, 3)} == {1.0}
    # GUIDED slews at its rate until within 5 deg: the vehicle must stop within them at
    # ATC_ACCEL_Y_MAX (cdeg/s^2) from ATC_RATE_Y_MAX (deg/s)
    stop_deg = params["ATC_RATE_Y_MAX"] ** 2 / (2 * params["ATC_ACCEL_Y_MAX"] / 100)
    assert stop_deg < 5.0
    # and it asks no more deceleration than 350 N m and the yaw damping (20 + 100 |r|) r
    # give the 65 kg m^2 at that rate
    r = math.radians(params["ATC_RATE_Y_MAX"])
    assert math.radians(params["ATC_ACCEL_Y_MAX"] / 100) <= (350 + (20 + 100 * r) * r) / 65
    # ... and half of it, the rest of the two horizontal thrusters pushing the vehicle
    # forward (at 60 deg/s it took 360 deg/s^2: the yaw limit-cycled, docs/MODEL.md §13.7)
    assert math.radians(params["ATC_ACCEL_Y_MAX"] / 100) <= (175 + (20 + 100 * r) * r) / 65


# --- the real firmware (opt-in) --------------------------------------------------------------


@needs_sitl
def test_the_girona500_on_ardusub_follows_a_cross_current_lawnmower_twice_as_well(
    tmp_path: Path,
) -> None:
    # issue 15: the lawnmower in 0.5 m/s across the first lane; AUTO and the companion's
    # default with no --config (it picks velocity_setpoint: surge itself and sizes its yaw
    # keys from ATC_RATE_Y_MAX and ATC_ACCEL_Y_MAX), ground truth from the physics
    assert SITL is not None
    specs = variant_specs(
        SITL,
        tmp_path,
        currents=[0.5],
        variants=["auto", "companion default"],
        model="json",
        speedup=SPEEDUP,
    )
    results = run_many(specs, jobs=2)
    print("\n" + markdown_table(results))
    runs = {r.label: r for r in results}
    for label, run in runs.items():
        assert run.metrics is not None, f"{label}: {run.notes}"
        assert run.completed, label
        warnings = [n for n in run.notes if n.startswith("autopilot:")]
        assert not warnings, f"{label}: {warnings}"  # no EKF failsafe, no variance warnings
    auto, default = runs["auto"].metrics, runs["companion default"].metrics
    assert auto is not None and default is not None
    assert default["horizontal_rms_m"] <= 0.5 * auto["horizontal_rms_m"]
    # the run folder is what `report` measures: the same ground truth
    folder = specs[1][1]
    assert default["report_xte_rms_m"] == pytest.approx(default["horizontal_rms_m"], rel=0.05)
    assert json.loads((folder / "report" / "metrics.json").read_text())["completed"]


@needs_sitl
def test_the_girona500_on_ardusub_completes_the_lawnmower_in_a_1_m_s_cross_current(
    tmp_path: Path,
) -> None:
    # issue 15: a current of 70 % of the vehicle's top speed through the water across the
    # lanes; ArduSub's AUTO is carried off (docs/REAL_FIRMWARE.md), the companion's default
    # completes and stays within 2.5 m of the path (1.80 and 1.82 m measured, at its corners;
    # docs/REAL_FIRMWARE.md)
    assert SITL is not None
    specs = variant_specs(
        SITL, tmp_path, currents=[1.0], variants=["companion default"], model="json",
        speedup=SPEEDUP,
    )  # fmt: skip
    (run,) = run_many(specs, jobs=1)
    print("\n" + markdown_table([run]))
    assert run.metrics is not None, run.notes
    assert run.completed
    assert not [n for n in run.notes if n.startswith("autopilot:")]
    assert run.metrics["horizontal_max_m"] < 2.5


@needs_sitl
def test_the_girona500_out_of_the_box_from_a_drifting_start_in_a_1_m_s_cross_current(
    tmp_path: Path,
) -> None:
    # issue 23: launched at the surface, disarmed, drifting with 1 m/s across the first
    # lane; the companion with no --config (its yaw keys from ATC_RATE_Y_MAX and
    # ATC_ACCEL_Y_MAX, the crab from the current the drift showed) within the issue's
    # targets from engagement: RMS <= 0.40 m, and for the max 1.2 x the floor of a start
    # pointing along the lane (2.2 m: docs/MODEL.md §13.8, above the 1.5 m target), 2.6 m
    # (measured 0.326 / 1.912 m)
    assert SITL is not None
    specs = variant_specs(
        SITL, tmp_path, currents=[1.0], variants=["companion default"], model="json",
        speedup=SPEEDUP, start="drift",
    )  # fmt: skip
    (run,) = run_many(specs, jobs=1)
    print("\n" + markdown_table([run]))
    assert run.metrics is not None, run.notes
    assert run.completed
    assert run.metrics["horizontal_rms_m"] <= 0.40
    assert run.metrics["horizontal_max_m"] <= 2.6
    log = (specs[0][1] / "companion.log").read_text()
    assert "yaw-sized keys: yaw rate 40 deg/s" in log and "crab_source current" in log

"""Every file shipped in missions/ loads and validates; the scenario keys and the commands
no other test reaches do what the README and docs/ say.

The shipped-file test globs `missions/**/*.yaml`, so files added later are checked too: a
file with `scenarios` is a sweep grid, with `flyers` a real-firmware campaign grid, with
`origin` a scenario, with `m11` a vehicle, anything else a companion configuration.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import pytest

from companion.cli import main as companion_main
from companion.logs.reader import read_log
from companion.missions.files import read_mission
from companion.missions.waypoints import waypoints_ned_from_mission
from companion.settings import CompanionConfig, load_companion_config
from companion.typed_yaml import build, load_yaml
from sim_bridge.cli import main as bridge_main
from sim_bridge.lab.sitl_campaign import load_campaign
from sim_bridge.lab.sweep import load_grid
from sim_bridge.sim.autopilot import YawMode
from sim_bridge.sim.offline import simulate
from sim_bridge.sim.scenario import VEHICLES_DIR, VehicleFile, load_scenario

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "missions"
SHIPPED = sorted(MISSIONS.glob("**/*.yaml"))
PAPER_YAML = MISSIONS / "paper.yaml"


# (grid, expected runs): hand-counted from each file's keys
GRID_RUNS = {
    # 6 scenarios x 9 variants x 8 directions, but offset_line has no current: 9 runs
    "laws.yaml": 5 * 9 * 8 + 9,
    "paper_1000.yaml": 10 * 100,  # ten r_min_m values x 100 repeats
    "rmin_realistic_yaw.yaml": 8 * 5,  # 8 directions x 5 r_min_m values
}
# 8 directions x 2 speeds x 2 missions x AUTO and the companion's defaults
CAMPAIGN_RUNS = {"site_survey.yaml": 8 * 2 * 2 * 2}


def kind_of(path: Path) -> str:
    data = load_yaml(path)
    if "scenarios" in data:
        return "grid"
    if "flyers" in data:
        return "campaign"
    if "origin" in data:
        return "scenario"
    if "m11" in data:
        return "vehicle"
    return "companion"


def test_the_glob_finds_the_shipped_files() -> None:
    names = {p.relative_to(MISSIONS).as_posix() for p in SHIPPED}
    assert {"paper.yaml", "companion.yaml", "grids/laws.yaml", "grids/paper_1000.yaml",
            "grids/rmin_realistic_yaw.yaml"} <= names  # fmt: skip
    kinds = [kind_of(p) for p in SHIPPED]
    assert kinds.count("scenario") >= 6 and kinds.count("grid") >= 3


@pytest.mark.parametrize("path", SHIPPED, ids=[p.relative_to(MISSIONS).as_posix() for p in SHIPPED])
def test_every_shipped_file_loads_validates_and_runs(path: Path) -> None:
    kind = kind_of(path)
    if kind == "grid":
        grid = load_grid(path)  # validates every scenario and override set it names
        assert grid.specs and len({s.run_id for s in grid.specs}) == len(grid.specs)
        if path.parent.name == "grids" and path.name in GRID_RUNS:
            assert len(grid.specs) == GRID_RUNS[path.name]
    elif kind == "campaign":
        # validates every key; the runs need the firmware (tests/test_campaign_sitl.py)
        campaign = load_campaign(path, out_dir=path.parent, sitl="")
        assert campaign.specs and len({s.run_id for s in campaign.specs}) == len(campaign.specs)
        if path.name in CAMPAIGN_RUNS:
            assert len(campaign.specs) == CAMPAIGN_RUNS[path.name]
    elif kind == "scenario":
        scenario = load_scenario(path)
        assert scenario.waypoints.points_ne_m
        # and a finite run can use it: the first 5 s of vehicle time
        run = simulate(load_scenario(path, {"duration_s": 5.0}))
        assert run.sim_states[-1]["t_s"] == pytest.approx(5.0, abs=0.02)
        assert all(math.isfinite(m["north_m"] + m["east_m"]) for m in run.sim_states)
    elif kind == "vehicle":
        build(VehicleFile, load_yaml(path), where="", source=str(path))
    else:
        load_companion_config(path)


def test_the_shipped_companion_config_is_the_defaults_it_says_it_is() -> None:
    assert load_companion_config(MISSIONS / "companion.yaml") == CompanionConfig()


def test_the_shipped_mission_files_are_the_paper_scenario() -> None:
    scenario = load_scenario(PAPER_YAML)
    for name in ("paper.waypoints", "paper.plan"):
        mission = read_mission(MISSIONS / name)
        legs, warnings = waypoints_ned_from_mission(
            mission, scenario.origin_lat_deg, scenario.origin_lon_deg
        )
        assert warnings == []
        got = [c for n, e, _, _ in legs for c in (n, e)]
        want = [c for point in scenario.waypoints.points_ne_m for c in point]
        assert got == pytest.approx(want, abs=0.01)  # to the file's 1e-7 degree
        assert [r for _, _, r, _ in legs] == [scenario.guidance.acceptance_radius_m] * 5


# --- scenario keys ---------------------------------------------------------------------------


def scenario_file(tmp_path: Path, text: str, name: str = "s.yaml") -> Path:
    base = PAPER_YAML.read_text().replace("sim: {step_s: 0.01, guidance_rate_hz: 20}\n", "")
    path = tmp_path / name
    path.write_text(base + text)
    return path


def test_mission_key_gives_the_same_run_as_the_waypoints(tmp_path: Path) -> None:
    text = PAPER_YAML.read_text().replace(
        "waypoints_ned_m: [[10, 5], [14, 22], [21, 22], [26, 8], [32, 17.5]]\n", ""
    )
    assert "waypoints_ned_m" not in text
    path = tmp_path / "from_file.yaml"
    path.write_text(text + f"mission: {MISSIONS / 'paper.waypoints'}\n")
    from_file = load_scenario(path)
    assert from_file.waypoints.acceptance_radii_m == (0.8,) * 5  # param2 of each item
    a = simulate(from_file).metrics()
    b = simulate(load_scenario(PAPER_YAML)).metrics()
    assert a["completed"] and b["completed"]
    # the same mission to 1e-7 degree (about 1 cm)
    assert a["xte_rms_m"] == pytest.approx(b["xte_rms_m"], abs=0.005)
    assert a["mission_time_s"] == pytest.approx(b["mission_time_s"], abs=0.1)


def current_speeds(run) -> list[float]:
    """Current speed at each step, from ground and water-relative velocities."""
    return [
        math.hypot(m["u_m_s"] - m["u_r_m_s"], m["v_m_s"] - m["v_r_m_s"]) for m in run.sim_states
    ]


def test_current_variation_varies_the_current_within_its_amplitude(tmp_path: Path) -> None:
    path = scenario_file(
        tmp_path,
        "current: {speed_m_s: 1.0, direction_deg: 45.0, variation: {speed_amplitude_m_s: 0.3,"
        " direction_amplitude_deg: 20, period_s: 30, seed: 7}}\n",
    )
    text = path.read_text().replace("current: {speed_m_s: 1.0, direction_deg: 45.0}\n", "")
    path.write_text(text)
    scenario = load_scenario(path)
    assert scenario.current.varies and scenario.current.seed == 7
    speeds = current_speeds(simulate(scenario))
    assert min(speeds) >= 0.7 - 1e-6 and max(speeds) <= 1.3 + 1e-6
    assert max(speeds) - min(speeds) > 0.2  # over two periods it does vary
    # seeded: the same seed is the same current, another seed another
    again = current_speeds(simulate(load_scenario(path)))
    assert again == speeds
    other = current_speeds(simulate(load_scenario(path, {"current.variation.seed": 8})))
    assert other != speeds
    # without a variation the current is constant
    steady = current_speeds(simulate(load_scenario(PAPER_YAML)))
    assert max(steady) == pytest.approx(1.0, abs=1e-9) and min(steady) == pytest.approx(1.0)


def test_a_vehicle_yaml_path_is_read_relative_to_the_scenario(tmp_path: Path) -> None:
    (tmp_path / "boats").mkdir()
    vehicle = (VEHICLES_DIR / "girona500.yaml").read_text()
    vehicle = vehicle.replace("name: girona500", "name: heavy").replace("m11: 185.0", "m11: 370.0")
    (tmp_path / "boats" / "heavy.yaml").write_text(vehicle)
    path = scenario_file(tmp_path, "")
    path.write_text(
        path.read_text().replace("vehicle: girona500", "vehicle: boats/heavy.yaml")
        + "vehicle_params: {m22: 300.0}\n"
    )
    scenario = load_scenario(path)
    assert scenario.vehicle_name == "heavy"
    assert (scenario.vehicle.m11, scenario.vehicle.m22) == (370.0, 300.0)  # file, then override
    assert scenario.vehicle.tau_n_max_nm == 350.0  # limits still apply on top
    heavy = simulate(load_scenario(path, {"duration_s": 20.0})).sim_states
    light = simulate(load_scenario(PAPER_YAML, {"duration_s": 20.0})).sim_states
    assert heavy[-1]["north_m"] != light[-1]["north_m"]  # twice the surge mass: another run


def test_autopilot_yaw_mode_selects_the_inner_yaw_loop(tmp_path: Path) -> None:
    realistic = MISSIONS / "paper_realistic_yaw.yaml"
    paper_mode = tmp_path / "paper_mode.yaml"
    paper_mode.write_text(realistic.read_text() + "autopilot: {yaw_mode: paper}\n")
    shaped = load_scenario(realistic)
    literal = load_scenario(paper_mode)
    assert (shaped.gains.yaw_mode, literal.gains.yaw_mode) == (YawMode.SHAPED, YawMode.PAPER)

    def reversals(scenario) -> int:
        """tau_N from one limit to the other between physics steps (bang-bang chatter)."""
        taus = [m["tau_n_nm"] for m in simulate(scenario).sim_states]
        hi = scenario.vehicle.tau_n_max_nm * (1 - 1e-6)
        return sum(1 for a, b in itertools.pairwise(taus) if abs(a) >= hi and b == -a)

    # docs/CHOICES.md: the literal law limit-cycles at 100 N m, the shaped one does not
    assert reversals(shaped) <= 3 and reversals(literal) > 50


def test_sim_guidance_rate_hz_sets_the_guidance_period(tmp_path: Path) -> None:
    path = scenario_file(tmp_path, "sim: {step_s: 0.01, guidance_rate_hz: 10}\nduration_s: 5\n")
    path.write_text(path.read_text().replace("duration_s: 200\n", ""))
    scenario = load_scenario(path)
    assert scenario.sim.guidance_rate_hz == 10.0
    assert scenario.closed_loop_config().steps_per_guidance == 10
    times = [g["t_s"] for g in simulate(scenario).guidance]
    assert {round(b - a, 6) for a, b in itertools.pairwise(times)} == {0.1}
    default = [g["t_s"] for g in simulate(load_scenario(PAPER_YAML, {"duration_s": 5})).guidance]
    assert {round(b - a, 6) for a, b in itertools.pairwise(default)} == {0.05}


# --- commands --------------------------------------------------------------------------------


def test_simulate_log_from_the_command_line_is_a_log_report_measures_alike(
    tmp_path: Path, capsys
) -> None:
    log = tmp_path / "run.mcap"
    assert bridge_main(["simulate", str(PAPER_YAML), "--log", str(log)]) == 0
    summary = capsys.readouterr().out
    assert f"  log            {log}" in summary
    run = read_log(log)
    assert run.complete
    assert {"/sim/state", "/guidance/state", "/mission/path", "/run/info"} <= set(run.topics)
    assert run.topic("/guidance/state")[-1][1]["finished"] is True
    assert companion_main(["report", str(log), "--json", "--no-figures"]) == 0
    metrics = json.loads(capsys.readouterr().out)
    # the report of the log measures what the run printed
    assert f"mission time   {metrics['mission_time_s']:.2f} s" in summary
    assert f"xte rms / max  {metrics['xte_rms_m']:.3f} m / {metrics['xte_max_m']:.3f} m" in summary


@pytest.mark.slow
def test_figures_from_the_command_line_writes_the_papers_figures(tmp_path: Path, capsys) -> None:
    out = tmp_path / "figs"
    assert bridge_main(["figures", "--out", str(out)]) == 0
    listed = [Path(line) for line in capsys.readouterr().out.splitlines()]
    names = sorted(p.name for p in listed)
    assert names == ["fig2_radius.png", "fig3_paths.png", "fig5_speeds.png",
                     "fig6_heading_xte.png", "laws_paper.png", "realistic_yaw.png"]  # fmt: skip
    assert sorted(p.name for p in out.iterdir()) == names
    for p in listed:
        data = p.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000

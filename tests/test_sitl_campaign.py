"""The real-SITL campaign (`sim_bridge.lab.sitl_campaign`) without the SITL: the grid file
(its runs, and every bad key or value one line, exit 2), the row writer and its resume, and
the refusal of a worker without the binary. The runs themselves are opt-in
(`tests/test_campaign_sitl.py`)."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from sim_bridge.lab import sitl_ardusub, sitl_campaign
from sim_bridge.lab.sitl_ardusub import RunResult, RunSpec
from sim_bridge.lab.sitl_campaign import (
    COLUMNS,
    CampaignSpec,
    NoSitlError,
    load_campaign,
    run_campaign,
    run_campaign_spec,
)
from sim_bridge.lab.sweep import ProcessExecutor, SerialExecutor

ROOT = Path(__file__).resolve().parent.parent
SITE_SURVEY = ROOT / "missions" / "campaigns" / "site_survey.yaml"
GRID = """\
frames: [json]
missions: [paper]
current_speeds_m_s: [0.0, 0.5]
current_from_deg: [0, 90]
starts: [drift]
flyers: [auto, default, ilos]
variants:
  ilos: {guidance: {law: ilos}}
budget_s: 300
"""


def grid_file(tmp_path: Path, text: str = GRID) -> Path:
    path = tmp_path / "grid.yaml"
    path.write_text(text)
    return path


def test_the_site_survey_is_64_distinct_runs(tmp_path: Path) -> None:
    campaign = load_campaign(SITE_SURVEY, out_dir=tmp_path, sitl="")
    specs = campaign.specs
    assert campaign.name == "site_survey" and len(specs) == 8 * 2 * 2 * 2 == 64
    assert len({s.run_id for s in specs}) == 64
    assert {s.current_from_deg for s in specs} == {45.0 * k for k in range(8)}
    assert {(s.frame, s.start, s.speedup) for s in specs} == {("json", "drift", 10.0)}
    assert {s.who for s in specs} == {"auto", "default"}


def test_a_grid_is_the_product_of_its_lists_and_a_still_sea_is_run_once(tmp_path: Path) -> None:
    specs = load_campaign(grid_file(tmp_path), out_dir=tmp_path, sitl="").specs
    # 3 flyers x (0 m/s once + 0.5 m/s from two directions)
    assert len(specs) == 3 * (1 + 2)
    assert sorted({(s.current_m_s, s.current_from_deg) for s in specs}) == [
        (0.0, 0.0), (0.5, 0.0), (0.5, 90.0)
    ]  # fmt: skip
    ilos = [s for s in specs if s.who == "ilos"]
    assert {s.config_json for s in ilos} == {'{"guidance": {"law": "ilos"}}'}
    assert {s.config_json for s in specs if s.who != "ilos"} == {""}


def test_the_run_id_names_the_run_not_the_folder_or_the_binary(tmp_path: Path) -> None:
    a = load_campaign(grid_file(tmp_path), out_dir=tmp_path / "a", sitl="/x").specs
    b = load_campaign(grid_file(tmp_path), out_dir=tmp_path / "b", sitl="/y").specs
    assert [s.run_id for s in a] == [s.run_id for s in b]
    faster = load_campaign(
        grid_file(tmp_path, GRID + "speedup: 20\n"), out_dir=tmp_path, sitl=""
    ).specs
    assert not {s.run_id for s in a} & {s.run_id for s in faster}


BAD_GRIDS = [
    (GRID + "speed_up: 10\n", "speed_up: unknown key (expected one of budget_s, current_"),
    (GRID.replace("[json]", "[girona]"), "frames[0]: expected one of vectored, json"),
    (GRID.replace("[paper]", "[spiral]"), "missions[0]: expected one of depths, lawnmower"),
    (GRID.replace("[0.0, 0.5]", "[0.5, 4]"), "current_speeds_m_s[1]: expected 0 to 3 m/s"),
    (GRID.replace("[0.0, 0.5]", "[0.5, fast]"), "current_speeds_m_s[1]: expected a number"),
    (GRID.replace("[0, 90]", "[0, 360]"), "current_from_deg[1]: expected [0, 360), got 360.0"),
    (GRID.replace("[0, 90]", "[0, 0]"), "current_from_deg: names a value twice"),
    (GRID.replace("[drift]", "[]"), "starts: expected a non-empty list"),
    (GRID.replace("[drift]", "[sink]"), "starts[0]: expected one of drift, hold"),
    (GRID.replace("default, ilos", "default, alos"), "flyers[2]: expected auto, default or a"),
    (GRID.replace("law: ilos", "law: spiral"), "variants.ilos: guidance.law: expected one of"),
    (GRID.replace("{law: ilos}", "{lwa: ilos}"), "variants.ilos: guidance.lwa: unknown key"),
    (GRID.replace("budget_s: 300", "budget_s: 0"), "budget_s: expected more than 0, at most"),
    (GRID.replace("budget_s: 300\n", ""), "budget_s: missing required key"),
    (GRID + "speedup: 1000\n", "speedup: expected 1 to 100, got 1000.0"),
    (GRID + "frames: [vectored]\n", "line 10: duplicate key 'frames' (first given at line 1)"),
]


@pytest.mark.parametrize(("text", "message"), BAD_GRIDS)
def test_a_bad_grid_is_one_line_naming_the_key_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, message: str
) -> None:
    path = grid_file(tmp_path, text)
    code = sitl_ardusub.main(["campaign", str(path), "--out", str(tmp_path / "o"),
                              "--sitl", sys.executable])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1
    assert err.startswith(f"sitl_ardusub campaign: error: {path}: ")
    assert message in err
    assert not (tmp_path / "o").exists()  # nothing ran


def test_the_command_line_refuses_without_the_binary_in_one_line(tmp_path: Path) -> None:
    # a process: the refusal is what a user sees, and SELOS_ARDUSUB_SITL is not set in it
    cmd = [sys.executable, "-m", "sim_bridge.lab.sitl_ardusub", "campaign",
           str(grid_file(tmp_path)), "--out", str(tmp_path / "o"),
           "--sitl", str(tmp_path / "ardusub")]  # fmt: skip
    env = {k: v for k, v in os.environ.items() if k != "SELOS_ARDUSUB_SITL"}
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env)
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1
    assert "error: worker on " in done.stderr
    assert "no ArduSub SITL binary (SELOS_ARDUSUB_SITL or --sitl names it; got " in done.stderr
    assert str(tmp_path / "ardusub") in done.stderr


def test_a_worker_process_without_the_binary_refuses_and_writes_no_row(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("SELOS_ARDUSUB_SITL", raising=False)  # the workers inherit this
    campaign = load_campaign(grid_file(tmp_path), out_dir=tmp_path, sitl="/nowhere/ardusub")
    with pytest.raises(NoSitlError, match=r"^worker on .*: no ArduSub SITL binary .*nowhere"):
        run_campaign(campaign, tmp_path, ProcessExecutor(2), progress=False)
    with (tmp_path / "results.csv").open(newline="") as fh:
        assert list(csv.reader(fh)) == [list(COLUMNS)]


def _fake_run(calls: list[RunSpec]) -> Any:
    """`run_isolated` without the SITL (that is the opt-in tests'): the result a run of each
    kind gives, from its spec alone. The 0 m/s runs complete, the 0.5 m/s from 0 deg fly out
    their budget, the 0.5 m/s from 90 deg fail."""

    def fake(spec: RunSpec, out_dir: Path, *, quiet: bool = False) -> RunResult:
        assert quiet  # the campaign's stdout is its summary alone
        calls.append(spec)
        assert out_dir.is_dir()
        metrics = {"legs_rms_m": 0.25, "legs_max_m": 0.5, "horizontal_rms_m": 0.3,
                   "horizontal_max_m": 0.75, "first_seconds_max_m": 0.75,
                   "depth_rms_m": 0.125, "mission_time_s": 64.0, "t_wp1_s": 10.5}  # fmt: skip
        if spec.current_m_s == 0.5 and spec.current_from_deg == 90.0:
            return RunResult(spec.label, spec.mode, spec.mission, 0.5, False, None, ["exit 1"],
                             90.0, spec.model, spec.start)  # fmt: skip
        return RunResult(spec.label, spec.mode, spec.mission, spec.current_m_s,
                         spec.current_m_s == 0.0, metrics, [], spec.current_from_deg,
                         spec.model, spec.start)  # fmt: skip

    return fake


def test_rows_are_written_as_runs_finish_and_a_rerun_resumes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: list[RunSpec] = []
    monkeypatch.setattr(sitl_ardusub, "run_isolated", _fake_run(calls))
    monkeypatch.setenv("SELOS_ARDUSUB_SITL", sys.executable)  # a file: the run's binary
    campaign = load_campaign(grid_file(tmp_path), out_dir=tmp_path, sitl="")
    first = type(campaign)(campaign.name, campaign.specs[:4])
    assert run_campaign(first, tmp_path, SerialExecutor(), progress=False) == (4, 0)
    assert run_campaign(campaign, tmp_path, SerialExecutor(), progress=False) == (5, 4)
    assert run_campaign(campaign, tmp_path, SerialExecutor(), progress=False) == (0, 9)
    assert len(calls) == 9  # every run once
    with (tmp_path / "results.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == COLUMNS
    assert sorted(r["run_id"] for r in rows) == sorted(s.run_id for s in campaign.specs)
    by = {(r["who"], r["current_m_s"], r["current_from_deg"]): r for r in rows}
    still, budget, failed = by["ilos", "0.0", "0.0"], by["auto", "0.5", "0.0"], by[
        "default", "0.5", "90.0"
    ]
    assert (still["completed"], still["ended"], still["error"]) == ("True", "complete", "")
    assert (still["legs_rms_m"], still["mission_time_s"], still["budget_s"]) == (
        "0.25", "64.0", "300.0"
    )  # fmt: skip
    assert (budget["completed"], budget["ended"]) == ("False", "budget")
    assert budget["legs_max_m"] == "0.5"
    assert (failed["ended"], failed["legs_rms_m"]) == ("failed", "")
    assert failed["error"] == f"no metrics (exit 1; see runs/{failed['run_id']}/)"
    assert float(still["wall_s"]) >= 0.0
    # what the harness was asked for: the binary, the budget, who flies with what
    ilos = next(c for c in calls if c.label == "ilos")
    assert (ilos.sitl, ilos.budget_s, ilos.mode, ilos.speedup) == (
        str(Path(sys.executable).resolve()), 300.0, "companion", 10.0
    )  # fmt: skip
    assert Path(ilos.config or "").read_text() == '{"guidance": {"law": "ilos"}}\n'
    assert next(c for c in calls if c.label == "default").config is None


def test_a_results_file_of_another_format_is_refused(tmp_path: Path) -> None:
    (tmp_path / "results.csv").write_text("run_id,scenario\n")
    campaign = load_campaign(grid_file(tmp_path), out_dir=tmp_path, sitl="")
    with pytest.raises(ValueError, match="not a results file of this sweep format"):
        run_campaign(campaign, tmp_path, SerialExecutor(), progress=False)


def test_the_run_without_a_binary_raises_before_it_starts(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("SELOS_ARDUSUB_SITL", raising=False)
    spec = CampaignSpec("json", "paper", 0.5, 0.0, "drift", "auto", "", 10.0, 300.0,
                        str(tmp_path), "")  # fmt: skip
    with pytest.raises(NoSitlError, match=r"got ''\)$"):
        run_campaign_spec(spec)
    assert not (tmp_path / "runs").exists()
    # the worker's own binary first: a cluster's machines need not keep it in one place
    monkeypatch.setenv("SELOS_ARDUSUB_SITL", sys.executable)
    assert sitl_campaign.sitl_binary(spec) == str(Path(sys.executable).resolve())


def test_the_bench_says_the_campaign_rate_skipped_without_the_binary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from sim_bridge.lab.bench_campaign import campaign_figures

    monkeypatch.delenv("SELOS_ARDUSUB_SITL", raising=False)
    rows = campaign_figures(tmp_path)
    assert [r["figure"] for r in rows] == [
        "real-firmware campaign rate", "fastest lock-step rate, ArduSub + JSON physics"
    ]  # fmt: skip
    assert all(r["unit"] == "skipped: SELOS_ARDUSUB_SITL names no ArduSub SITL binary"
               for r in rows)  # fmt: skip
    assert not list(tmp_path.iterdir())  # nothing ran

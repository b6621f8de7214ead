"""companion.logs.report and `selos-companion report`: the same metrics as `simulate --json`."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from companion.cli import main
from companion.logs.messages import path_message, pose_message
from companion.logs.reader import read_log
from companion.logs.report import compute, load_runs, make_report
from companion.logs.writer import LogWriter
from sim_bridge.sim.offline import simulate, write_log
from sim_bridge.sim.scenario import load_scenario


@pytest.fixture(scope="module")
def offline_log(tmp_path_factory, paper_yaml) -> tuple[Path, dict]:
    run = simulate(load_scenario(paper_yaml))
    path = tmp_path_factory.mktemp("offline") / "offline.mcap"
    write_log(run, path)
    return path, run.metrics()


def test_an_offline_log_gives_exactly_the_simulate_metrics(offline_log, tmp_path) -> None:
    path, metrics = offline_log
    report = make_report([path], tmp_path, figures=False)
    assert report.problem is None and report.segments == 1
    assert report.metrics == metrics
    assert json.loads((tmp_path / "metrics.json").read_text()) == metrics


def test_the_figures_of_a_log_with_ground_truth(offline_log, tmp_path) -> None:
    report = make_report([offline_log[0]], tmp_path)
    names = sorted(p.name for p in report.figures)
    assert names == [
        "cross_track.png", "current.png", "heading.png", "inputs.png", "speeds.png", "track.png",
    ]  # fmt: skip
    assert all(p.stat().st_size > 10_000 for p in report.figures)


def guidance(t: float, leg: int, finished: bool = False) -> dict:
    return {
        "t_s": t, "leg": leg, "finished": finished, "cross_track_m": 0.0,
        "along_track_m": 0.0, "radius_m": 1.0, "lookahead_m": 1.0, "course_cmd_rad": 0.0,
        "sideslip_rad": 0.0, "heading_cmd_rad": 0.0, "surge_cmd_m_s": 1.0, "law": "selos",
    }  # fmt: skip


def companion_log(path: Path, routes: list[tuple[float, list[list[float]]]], track) -> Path:
    """A companion-style log: routes at their times, a track along north, guidance."""
    with LogWriter(path) as log:
        log.write("/run/info", 0, {"law": "selos", "sideslip": True})
        for t, route in routes:
            log.write("/mission/path", round(t * 1e9), path_message(route))
        for i, (t, n, e) in enumerate(track):
            ns = round(t * 1e9)
            log.write("/vehicle/pose", ns, pose_message(t, n, e, 0.0, 0.0))
            log.write("/guidance/state", ns, guidance(t, 0, finished=i == len(track) - 1))
    return path


def test_a_resume_keeps_measuring_against_the_first_route(tmp_path) -> None:
    first = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]
    resumed = [[6.0, 3.0], [10.0, 0.0], [10.0, 10.0]]  # re-planned from the vehicle
    # 1 m east of the first leg, never nearer the second one
    track = [(0.1 * k, 0.1 * k, 1.0) for k in range(91)]
    data = load_runs([companion_log(tmp_path / "c.mcap", [(0.0, first), (5.0, resumed)], track)])
    metrics, problem, segments = compute(data)
    assert problem is None and segments == 1
    assert metrics["xte_rms_m"] == pytest.approx(1.0, abs=1e-9)  # pose (ENU) read back as NED
    assert metrics["mission_time_s"] == pytest.approx(9.0)


def test_a_new_mission_is_measured_from_its_engagement(tmp_path) -> None:
    old = [[0.0, 0.0], [100.0, 0.0]]
    new = [[5.0, 1.0], [5.0, 50.0]]  # another mission: a new segment at t = 5 s
    track = [(0.1 * k, 0.1 * k, 1.0) for k in range(101)]
    data = load_runs([companion_log(tmp_path / "c.mcap", [(0.0, old), (5.0, new)], track)])
    metrics, _, segments = compute(data)
    assert segments == 2 and metrics["mission_time_s"] == pytest.approx(5.0)


def test_a_log_without_guidance_has_figures_but_no_metrics(offline_log, tmp_path) -> None:
    # what a bridge logs of a GUIDED run: ground truth, the path, the pose, no guidance (the
    # offline run's log without its /guidance/state)
    run = read_log(offline_log[0])
    path = tmp_path / "bridge.mcap"
    with LogWriter(path, metadata={"source": "test"}) as log:
        for topic in ("/run/info", "/mission/path", "/sim/state", "/vehicle/pose"):
            for t_ns, msg in run.topic(topic):
                log.write(topic, t_ns, msg)
    report = make_report([path], tmp_path / "out")
    assert report.metrics is None and "no /guidance/state" in (report.problem or "")
    assert report.metrics_path is None and not (tmp_path / "out" / "metrics.json").exists()
    names = sorted(p.name for p in report.figures)
    assert names == ["cross_track.png", "heading.png", "inputs.png", "speeds.png", "track.png"]
    assert all(p.stat().st_size > 10_000 for p in report.figures)


def test_cli_report_prints_json_metrics(offline_log, tmp_path, capsys) -> None:
    path, metrics = offline_log
    assert main(["report", str(path), "--out", str(tmp_path), "--json", "--no-figures"]) == 0
    assert json.loads(capsys.readouterr().out) == metrics


def test_cli_report_on_a_file_that_is_not_a_log_is_bad_input(tmp_path, capsys) -> None:
    bad = tmp_path / "x.mcap"
    bad.write_text("hello")
    assert main(["report", str(bad), "--no-figures"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("selos-companion: error: ") and "x.mcap" in err[0]


def test_cli_report_without_metrics_exits_1_and_says_why(tmp_path, capsys) -> None:
    # a bridge log of a GUIDED run alone: ground truth and the path, no guidance
    from companion.cli import main
    from companion.logs.writer import LogWriter

    log = tmp_path / "bridge.mcap"
    with LogWriter(log, metadata={"source": "test"}) as w:
        w.write("/mission/path", 0, {"waypoints_ned_m": [[0.0, 0.0], [10.0, 0.0]]})
    assert main(["report", str(log), "--json", "--no-figures"]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "no metrics: the log has no /guidance/state" in captured.err

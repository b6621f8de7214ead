"""An offline run's metrics come from its columns at once (`OfflineRun.metrics`); they are the
metrics its messages give (`metrics_from_messages`, what `report` computes from a log), on
every scenario shipped in missions/."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from companion.logs.metrics import convergence_time_s, metrics_from_messages
from companion.logs.report import make_report
from sim_bridge.sim.offline import simulate, write_log
from sim_bridge.sim.scenario import load_scenario

MISSIONS = Path(__file__).resolve().parent.parent / "missions"
#: every scenario file; missions/companion.yaml is the companion's configuration, not one
SCENARIOS = sorted(p for p in MISSIONS.glob("*.yaml") if p.name != "companion.yaml")


def _same(a: object, b: object) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == pytest.approx(b, rel=1e-12, abs=1e-12) or (math.isnan(a) and math.isnan(b))
    return a == b


def test_every_shipped_scenario_is_compared() -> None:
    assert len(SCENARIOS) >= 10 and MISSIONS / "straight_1km.yaml" in SCENARIOS


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_metrics_from_columns_equal_those_from_messages(path: Path) -> None:
    run = simulate(load_scenario(path))
    new = run.metrics()
    old = metrics_from_messages(run.info, run.path_ne_m, run.guidance, run.sim_states)
    assert new.keys() == old.keys()
    differ = {k: (new[k], old[k]) for k in new if not _same(new[k], old[k])}
    assert not differ, differ
    assert _same(run.convergence_time_s(), convergence_time_s(run.guidance))


def test_report_on_the_log_gives_the_run_s_metrics(tmp_path: Path) -> None:
    run = simulate(load_scenario(MISSIONS / "paper_depths.yaml"))
    write_log(run, tmp_path / "run.mcap")
    report = make_report([tmp_path / "run.mcap"], tmp_path / "report", figures=False)
    assert report.metrics is not None
    new = run.metrics()
    differ = {k: (new[k], report.metrics[k]) for k in new if not _same(new[k], report.metrics[k])}
    assert not differ, differ

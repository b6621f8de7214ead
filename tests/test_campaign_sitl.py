"""Campaigns on the real ArduSub firmware (opt-in: `SELOS_ARDUSUB_SITL` names an `ardusub`
binary built from ArduPilot's source, README): a four-run grid on a Dask `LocalCluster`
gives the process pool's rows, and the companion's run at ten times real time is the
real-time run's (docs/CAMPAIGNS.md, "Faster than real time").

Each run is the real firmware in lock-step with the JSON Girona 500, flown by a companion
that is not in lock-step: two runs of one case differ by what the machine did meanwhile, so
"the same rows" is the same runs, ids, keys and endings, and metrics within the spread of
repeat runs (bounds below, each with the measurement it rests on).
"""

from __future__ import annotations

import math
import os
import shutil
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from sim_bridge.lab.sitl_ardusub import ENV_SITL, RunResult, RunSpec, run_isolated
from sim_bridge.lab.sitl_campaign import COLUMNS, METRIC_COLUMNS, load_campaign, run_campaign
from sim_bridge.lab.sweep import ProcessExecutor, read_results

SITL = os.environ.get(ENV_SITL)
needs_sitl = pytest.mark.skipif(
    not SITL or not Path(SITL).is_file() or shutil.which("unshare") is None,
    reason=f"{ENV_SITL} does not name an ardusub binary (or no unshare)",
)
pytestmark = [needs_sitl, pytest.mark.slow]

FOUR = """\
frames: [json]
missions: [paper]
current_speeds_m_s: [0.5]
current_from_deg: [0, 270]
starts: [drift]
flyers: [auto, default]
speedup: 10
budget_s: 300
"""
#: Two runs of one case at 10 x differ in the legs' RMS by up to 2 % (docs/CAMPAIGNS.md,
#: measured on the paper mission in 0.5 m/s, two runs at once on a 2-core machine shared
#: with other work); max by up to 10 %. The rows of two engines are two such runs.
REPEAT_RMS: float = 0.02
REPEAT_MAX: float = 0.10
#: Speed-up 1 against 10 (the issue's bounds).
SPEEDUP_RMS: float = 0.03
SPEEDUP_MAX: float = 0.10
#: Metrics measured at a resolution of centimetres: a relative bound of a few per cent of a
#: value of 0.1 m is below the EKF's noise, so every comparison allows this much too [m].
FLOOR_M: float = 0.01


def _close(a: float, b: float, rel: float) -> bool:
    return abs(a - b) <= rel * max(abs(a), abs(b)) + FLOOR_M


def test_a_four_run_grid_on_a_local_cluster_gives_the_pool_rows(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    from sim_bridge.lab.sweep_dask import DaskExecutor

    grid = tmp_path / "four.yaml"
    grid.write_text(FOUR)
    tables = {}
    for engine in ("pool", "dask"):
        out = tmp_path / engine
        campaign = load_campaign(grid, out_dir=out, sitl=SITL or "")
        assert len(campaign.specs) == 4
        if engine == "pool":
            run_campaign(campaign, out, ProcessExecutor(2), progress=False)
        else:
            with DaskExecutor(local_workers=2) as dask:
                run_campaign(campaign, out, dask, progress=False)
        tables[engine] = {r["run_id"]: r for r in read_results(out / "results.csv")}
    pool, dask_rows = tables["pool"], tables["dask"]
    assert set(pool) == set(dask_rows) and len(pool) == 4
    exact = [c for c in COLUMNS if c not in METRIC_COLUMNS and c != "wall_s"]
    for run_id, row in pool.items():
        other = dask_rows[run_id]
        assert [row[c] for c in exact] == [other[c] for c in exact]
        assert row["error"] == "" and row["ended"] == other["ended"] == "complete"
        for key, rel in (("legs_rms_m", REPEAT_RMS), ("legs_max_m", REPEAT_MAX)):
            assert _close(float(row[key]), float(other[key]), rel), (run_id, key, row, other)


def _paper(speedup: float, label: str, out: Path) -> tuple[RunSpec, Path]:
    spec = RunSpec(
        sitl=SITL or "", mode="companion", current_m_s=0.5, mission="paper", label=label,
        speedup=speedup, model="json", start="drift", budget_s=300.0,
    )  # fmt: skip
    return spec, out / label


def test_the_companion_at_ten_times_real_time_flies_the_real_time_run(tmp_path: Path) -> None:
    # the real-time run and the first sped-up one at once (the same load, STYLE.md), then a
    # second sped-up run beside a third
    with ThreadPoolExecutor(max_workers=2) as pool:
        first = list(pool.map(lambda sp: run_isolated(*sp), [
            _paper(1.0, "x1", tmp_path), _paper(10.0, "x10_a", tmp_path)
        ]))  # fmt: skip
        second = list(pool.map(lambda sp: run_isolated(*sp), [
            _paper(10.0, "x10_b", tmp_path), _paper(10.0, "x10_c", tmp_path)
        ]))  # fmt: skip
    runs: dict[str, RunResult] = {r.label: r for r in (*first, *second)}
    for r in runs.values():
        assert r.completed and r.metrics is not None, (r.label, r.notes)
    m = {k: r.metrics or {} for k, r in runs.items()}
    rms = {k: v["legs_rms_m"] for k, v in m.items()}
    top = {k: v["legs_max_m"] for k, v in m.items()}
    print({k: (round(rms[k], 4), round(top[k], 4), v["mission_time_s"]) for k, v in m.items()})
    fast = ("x10_a", "x10_b", "x10_c")
    mean_rms = sum(rms[k] for k in fast) / 3
    mean_max = sum(top[k] for k in fast) / 3
    assert _close(rms["x1"], mean_rms, SPEEDUP_RMS), rms
    assert _close(top["x1"], mean_max, SPEEDUP_MAX), top
    assert max(rms[k] for k in fast) - min(rms[k] for k in fast) <= (
        REPEAT_RMS * mean_rms + FLOOR_M
    ), rms
    assert all(math.isfinite(v) for v in rms.values())

"""Campaigns on the real ArduSub firmware (opt-in: `SELOS_ARDUSUB_SITL` names an `ardusub`
binary built from ArduPilot's source, docs/REAL_FIRMWARE.md): a four-run grid on a Dask
`LocalCluster` gives the process pool's rows, and the companion's run at ten times real time is the
real-time run's (docs/CAMPAIGNS.md, "Faster than real time").

Each run is the real firmware in lock-step with the JSON Girona 500, flown by AUTO (in
lock-step too, but for the ground station's start) or by a companion that is not: two runs
of one case differ by what the machine did meanwhile, so "the same rows" is the same runs,
ids, keys and endings, and metrics within the spread of repeat runs (bounds below, each
with the measurement it rests on). The current comes from across the first leg (90 and
270 deg): along it (0 deg) the drifting start's first seconds spread wider, 5 % in the
legs' RMS between two runs at a load average of 14.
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
current_from_deg: [90, 270]
starts: [drift]
flyers: [auto, default]
speedup: 10
budget_s: 300
"""
#: Repeat runs of one case at 10 x, made side by side (the same load, STYLE.md), within 2 %
#: in the legs' RMS (the target; measured on the paper mission in 0.5 m/s across, drifting
#: start, on a 2-core machine shared with other work: 0.1455 / 0.1463 m, 0.1495 / 0.1490 m
#: and 0.1502 / 0.1472 m, 0.5 %, 0.3 % and 2.0 %: the target, not a margin over what was
#: measured). A 10 x run beside the real-time one (a lighter load) flew 0.1445, 0.1450 and
#: 0.1476 m, up to 3 % from the pairs, so runs are compared with runs of their load.
REPEAT_RMS: float = 0.02
#: ... and their max within 10 % (measured 0.3003 / 0.2981, 0.3018 / 0.2966 and 0.3028 /
#: 0.2918 m).
REPEAT_MAX: float = 0.10
#: Speed-up 1 against the mean of the three runs at 10 x, the target (measured three times:
#: 0.1489 / 0.3047 m against 0.1454 / 0.2980 m, 2.4 % / 2.2 %; 0.1494 / 0.3002 m against
#: 0.1478 / 0.2934 m, 1.1 % / 2.3 %; 0.1492 / 0.2968 m against 0.1483 / 0.2989 m, 0.6 % /
#: 0.7 %).
SPEEDUP_RMS: float = 0.03
SPEEDUP_MAX: float = 0.10
#: The companion's run on a machine loaded far beyond its cores (load average 14 on 2
#: cores, other work): the firmware is in lock-step, the companion is not, and a stall of
#: it costs ten times as much vehicle time at 10 x. Measured: a pair of runs of the paper
#: mission in 0.5 m/s from 270 deg at 0.1815 / 0.4471 m and 0.1484 / 0.3007 m (22 % / 49 %),
#: the same case 0.1418 / 0.2918 and 0.1433 / 0.2875 m on a lighter load. AUTO's pairs stayed
#: within 1 % / 4 % at either load. So the engines' rows are compared at the loaded spread
#: with a margin for the companion (a bound that fails only on a broken engine, which gives
#: another run's row or none), and at the repeat spread for AUTO.
LOADED_RMS: float = 0.35
LOADED_MAX: float = 0.70


def _close(a: float, b: float, rel: float) -> bool:
    return abs(a - b) <= rel * max(abs(a), abs(b))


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
        bounds = (REPEAT_RMS, REPEAT_MAX) if row["who"] == "auto" else (LOADED_RMS, LOADED_MAX)
        for key, rel in zip(("legs_rms_m", "legs_max_m"), bounds):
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
    # the repeat: the two runs made side by side
    assert _close(rms["x10_b"], rms["x10_c"], REPEAT_RMS), rms
    assert _close(top["x10_b"], top["x10_c"], REPEAT_MAX), top
    assert all(math.isfinite(v) for v in rms.values())

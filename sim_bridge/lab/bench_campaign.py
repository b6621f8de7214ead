"""The real-firmware campaign's rate for `make bench` (docs/CAMPAIGNS.md), when
`SELOS_ARDUSUB_SITL` names an ArduSub SITL binary; said as skipped otherwise.

1. A tiny campaign (`TINY`: the paper mission in 0.5 m/s across its first leg, AUTO and the
   companion's defaults, drifting start, 10 x, two runs at once): runs per hour of wall
   time, start-up of every run included, against the site survey's target (64 runs in
   20 minutes).
2. The fastest lock-step rate: one AUTO run asked for `FASTEST_ASKED` x real time, which
   this machine cannot give, so ArduSub and the physics go as fast as they can: the
   autopilot's seconds (from its boot to the run's end) per wall second of the run.
"""

from __future__ import annotations

import math
import os
import shutil
import time
from pathlib import Path
from typing import Any, Final

from sim_bridge.lab.sitl_ardusub import ENV_SITL
from sim_bridge.lab.sitl_campaign import load_campaign, run_campaign
from sim_bridge.lab.sweep import ProcessExecutor, SerialExecutor, read_results

TINY: Final = """\
name: bench_tiny
frames: [json]
missions: [paper]
current_speeds_m_s: [0.5]
current_from_deg: [270]
starts: [drift]
flyers: [auto, default]
speedup: 10
budget_s: 300
"""
#: A speed-up beyond what two cores sustain for ArduSub and its physics.
FASTEST_ASKED: Final = 50.0
#: The site survey's target: 64 runs in 20 minutes [runs per hour].
TARGET_RUNS_PER_HOUR: Final = 64 * 3.0


def _skipped(why: str) -> list[dict[str, Any]]:
    return [
        {"figure": name, "value": math.nan, "unit": f"skipped: {why}", "target": target,
         "baseline": math.nan, "ratio": math.nan}
        for name, target in (
            ("real-firmware campaign rate", "64 runs in 20 min"),
            ("fastest lock-step rate, ArduSub + JSON physics", ">= 20 x (physics alone)"),
        )
    ]  # fmt: skip


def campaign_figures(out: Path) -> list[dict[str, Any]]:
    """The two figures (module docstring), or the two said as skipped."""
    sitl = os.environ.get(ENV_SITL)
    if not sitl or not Path(sitl).is_file():
        return _skipped(f"{ENV_SITL} names no ArduSub SITL binary")
    if shutil.which("unshare") is None:
        return _skipped("no unshare (util-linux)")
    grid = out / "bench_tiny.yaml"
    out.mkdir(parents=True, exist_ok=True)
    grid.write_text(TINY)
    tiny = out / "tiny"
    (tiny / "results.csv").unlink(missing_ok=True)  # measure afresh
    campaign = load_campaign(grid, out_dir=tiny, sitl=sitl)
    t0 = time.perf_counter()
    run_campaign(campaign, tiny, ProcessExecutor(2), progress=False)
    wall_s = time.perf_counter() - t0
    rows = read_results(tiny / "results.csv")
    rate = 3600.0 * len(rows) / wall_s
    figures = [
        {
            "figure": f"real-firmware campaign rate ({len(rows)} paper runs at 10 x, 2 at once)",
            "value": rate, "unit": "runs per hour", "target": "64 runs in 20 min (192/h)",
            "baseline": TARGET_RUNS_PER_HOUR, "ratio": rate / TARGET_RUNS_PER_HOUR,
        }
    ]  # fmt: skip
    fastest = out / "fastest.yaml"
    asked = f"speedup: {FASTEST_ASKED:g}"
    fastest.write_text(TINY.replace("[auto, default]", "[auto]").replace("speedup: 10", asked))
    one = out / "fastest"
    (one / "results.csv").unlink(missing_ok=True)
    run_campaign(load_campaign(fastest, out_dir=one, sitl=sitl), one, SerialExecutor(),
                 progress=False)  # fmt: skip
    row = read_results(one / "results.csv")[0]
    achieved = float(row["vehicle_s"] or "nan") / float(row["wall_s"])
    figures.append(
        {
            "figure": f"fastest lock-step rate, ArduSub + JSON physics (asked {FASTEST_ASKED:g} x)",
            "value": achieved, "unit": "x real time, one run, start-up included",
            "target": ">= 20 x (physics alone)", "baseline": 1.0, "ratio": achieved,
        }
    )  # fmt: skip
    return figures

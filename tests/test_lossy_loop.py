"""The full loop over a bad radio: bridge and companion as two processes over UDP, the
bridge's link to the companion losing 20 % of the datagrams and delaying each by 50 ms,
both ways (`--link udpout:...?loss=0.2&delay_ms=50`), against the same loop on a clean link.

Both at `--speedup 1`, about 65 s of wall time each: the radio's delay and every wall-clock
timeout of the companion (mission download, GUIDED and arm commands) are then what they
would be on a vehicle. (At 5x the 1.5 s wall-clock timeouts become 7.5 s of vehicle time,
the vehicle drifts far upstream before it is engaged, and the comparison says more about
the test's time compression than about the radio.)

Where the companion engages changes the RMS more than the radio does (the vehicle drifts
with the current until then; a late engagement starts upstream, on a first leg into the
current): 0.23 m from the scenario's start, 0.36 m from 4 s later. So each run is measured
against an offline run started from the bridge's ground truth at its own engagement (a
perfect link, as in `test_sitl_loop.py`), and the radio's run must stay within 15 % of the
clean link's on that measure: both runs see the same machine load. Measured on an idle
machine before the companion compensated the link's delay: clean 1.00, radio 1.11, 1.12,
1.11 (20 % loss alone +3 %, 50 ms alone +12 %; under the full suite's load once 1.15). With
the compensation (docs/MODEL.md §12), over seeds 1-8: median 1.03, mean 1.04, 1.13 at
worst, against median 1.10, mean 1.12, 1.21 at worst without it (this seed: 0.99-1.02
with, 1.09-1.13 without). The companion's TIMESYNC must have measured the radio's 50 ms
each way.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from companion.logs.reader import read_log
from companion.logs.report import load_runs
from sim_bridge.lab.demo import run_demo
from sim_bridge.sim.offline import simulate
from sim_bridge.sim.scenario import load_scenario
from sim_bridge.sim.vehicle import VehicleState

RADIO = "loss=0.2&delay_ms=50&seed=4"


def against_a_perfect_link(run_dir: Path, paper_yaml: Path, radio: str) -> tuple[float, str]:
    """The run's RMS over an offline run's from the same engagement, and what both were."""
    result = run_demo(run_dir, speedup=1.0, timeout_s=150.0, figures=False, companion_radio=radio)
    sitl = result.metrics
    assert sitl is not None, result.problem
    assert sitl["completed"], sitl
    data = load_runs([run_dir / "companion.mcap", run_dir / "bridge.mcap"])
    t_engage = data.guidance[0]["t_s"]
    truth = min(data.sim_states, key=lambda s: abs(s["t_s"] - t_engage))
    start = VehicleState(truth["north_m"], truth["east_m"], truth["yaw_rad"])
    offline = simulate(dataclasses.replace(load_scenario(paper_yaml), initial=start)).metrics()
    assert offline["completed"]
    ratio = sitl["xte_rms_m"] / offline["xte_rms_m"]
    return ratio, (
        f"{radio or 'clean'}: engaged at {t_engage:.2f} s, RMS {sitl['xte_rms_m']:.3f} m over "
        f"the link, {offline['xte_rms_m']:.3f} m offline from there ({ratio:.3f})"
    )


@pytest.mark.integration
@pytest.mark.slow
def test_the_paper_mission_over_a_lossy_delayed_link_stays_within_15_percent_of_clean(
    tmp_path, paper_yaml
) -> None:
    # GIVEN the demo's loop in real time, once on a clean link and once with the radio
    clean, clean_why = against_a_perfect_link(tmp_path / "clean", paper_yaml, "")
    lossy, lossy_why = against_a_perfect_link(tmp_path / "radio", paper_yaml, RADIO)
    # THEN the radio really was in the way (about a fifth lost each way) ...
    stats = read_log(tmp_path / "radio" / "bridge.mcap").topic("/bridge/stats")[-1][1]
    (radio,) = [c for url, c in stats["links"].items() if "loss=0.2" in url]
    for side in ("in", "out"):
        assert 0.15 < radio[f"{side}_dropped"] / radio[f"{side}_offered"] < 0.25, radio
    # ... the companion measured the delay (50 ms down, 50 ms up) and steered ahead of it ...
    companion = read_log(tmp_path / "radio" / "companion.mcap").topic("/companion/stats")
    lead_ms = companion[-1][1]["lead_median_ms"]
    assert lead_ms is not None and 85.0 < lead_ms < 125.0, lead_ms
    # ... both completed the mission, and the radio's distance-to-path RMS is within 15 %
    # of the clean link's (each against a perfect link from its own engagement)
    assert lossy <= 1.15 * clean, f"{lossy_why}; {clean_why}"

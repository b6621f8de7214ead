"""The full loop over a bad radio: bridge and companion as two processes over UDP, the
bridge's link to the companion losing 20 % of the datagrams and delaying each by 50 ms,
both ways (`--link udpout:...?loss=0.2&delay_ms=50`).

At `--speedup 1`, about 65 s of wall time: the radio's delay and every wall-clock timeout
of the companion (mission download, GUIDED and arm commands) are then what they would be
on a vehicle. (At 5x the 1.5 s wall-clock timeouts become 7.5 s of vehicle time, the
vehicle drifts far upstream before it is engaged, and the comparison says more about the
test's time compression than about the radio.)

The clean link is an offline run started from the bridge's ground truth at the companion's
engagement (as in `test_sitl_loop.py`): the same start, a perfect link. A clean SITL link
agrees with it within 0.003-0.023 m (`test_sitl_loop.py`), so this is the stricter
reference. Measured: 20 % loss alone +3 %, 50 ms delay alone +12 % (at 5x), both +11 %.
"""

from __future__ import annotations

import dataclasses

import pytest

from companion.mcaplog import read_log
from companion.report import load_runs
from sim_bridge.demo import run_demo
from sim_bridge.offline import simulate
from sim_bridge.scenario import load_scenario
from sim_bridge.vehicle import VehicleState

RADIO = "loss=0.2&delay_ms=50&seed=4"


@pytest.mark.integration
@pytest.mark.slow
def test_the_paper_mission_over_a_lossy_delayed_link_stays_within_15_percent(
    tmp_path, paper_yaml
) -> None:
    # GIVEN the demo's loop with a bad radio on the companion's link, in real time
    result = run_demo(tmp_path, speedup=1.0, timeout_s=150.0, figures=False, companion_radio=RADIO)
    sitl = result.metrics
    assert sitl is not None, result.problem
    # THEN the mission is completed ...
    assert sitl["completed"], sitl
    # ... the radio really was in the way (about a fifth lost each way) ...
    stats = read_log(tmp_path / "bridge.mcap").topic("/bridge/stats")[-1][1]
    (radio,) = [c for url, c in stats["links"].items() if "loss=0.2" in url]
    for side in ("in", "out"):
        assert 0.15 < radio[f"{side}_dropped"] / radio[f"{side}_offered"] < 0.25, radio
    # ... and the distance-to-path RMS is within 15 % of a perfect link's from the same start
    data = load_runs([tmp_path / "companion.mcap", tmp_path / "bridge.mcap"])
    t_engage = data.guidance[0]["t_s"]
    truth = min(data.sim_states, key=lambda s: abs(s["t_s"] - t_engage))
    start = VehicleState(truth["north_m"], truth["east_m"], truth["yaw_rad"])
    clean = simulate(dataclasses.replace(load_scenario(paper_yaml), initial=start)).metrics()
    assert clean["completed"]
    why = f"over the radio {sitl}, clean from the same engagement at {t_engage:.2f} s {clean}"
    assert sitl["xte_rms_m"] <= 1.15 * clean["xte_rms_m"], why

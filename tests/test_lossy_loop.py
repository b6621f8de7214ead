"""The full loop over a bad radio: bridge and companion as two processes over UDP, the
bridge's link to the companion losing 20 % of the datagrams and delaying each by 50 ms,
both ways (`--link udpout:...?loss=0.2&delay_ms=50`), against the same loop on a clean link.

Both runs are `realtime_runs` (tests/conftest.py): at `--speedup 1`, so that the radio's
delay and every wall-clock timeout of the companion (mission download, GUIDED and arm
commands) are what they would be on a vehicle, and at the same time, so that both see the
same machine load. (At 5x the 1.5 s wall-clock timeouts become 7.5 s of vehicle time, the
vehicle drifts far upstream before it is engaged, and the comparison says more about the
test's time compression than about the radio.)

Where the companion engages changes the RMS more than the radio does (the vehicle drifts
with the current until then; a late engagement starts upstream, on a first leg into the
current): 0.23 m from the scenario's start, 0.36 m from 4 s later. So each run is measured
against an offline run started from the bridge's ground truth at its own engagement (a
perfect link, as in `test_sitl_loop.py`), and the radio's run must stay within 15 % of the
clean link's on that measure. Before the companion compensated the link's delay the radio
cost 11-12 % (20 % loss alone +3 %, 50 ms alone +12 %); with the compensation (docs/MODEL.md
§12), over seeds 1-8: median 1.03, mean 1.04, 1.13 at worst, against median 1.10, mean
1.12, 1.21 at worst without it. This seed, the runs made at once, each ratio over offline
from its own engagement:

| load average (2 cores) | runs | radio / clean | lead, radio - clean |
|---|---|---|---|
| 6-8 (two busy loops and other jobs) | 4 | 1.018-1.030 | 96.0-98.2 ms |
| 11-20 (other jobs, real time not kept) | 1 | 0.983 | 96.1 ms |
| 13 (six runs at once) | 2 | 0.61, 1.34 | -5.8, 78.1 ms |

The 15 % bound is the worst seed's 1.13 with a margin; this seed stays within 1.03 up to
the load a machine can run it in real time (at 13 it could not: the clean run's own lead
was 179-193 ms).

The companion's TIMESYNC must have measured the radio: its lead (how old a sample is when
its setpoint takes effect, docs/MODEL.md §12) is at least the radio's 50 ms each way (the
clock is anchored on the fastest round trip, and the radio delays both ways alike;
measured 98-102 ms at load 6-20), less a margin of 15 ms; and at most that plus the
processes' own delays, which the clean link's lead measures under the same load (2-4 ms
at load 6-20; the same 15 ms margin for their variation between the two runs).
"""

from __future__ import annotations

import dataclasses

import pytest

from companion.logs.reader import read_log
from companion.logs.report import load_runs
from sim_bridge.sim.offline import simulate
from sim_bridge.sim.scenario import load_scenario
from sim_bridge.sim.vehicle import VehicleState

#: The radio's delay each way (LOSSY_RADIO's delay_ms), and the margin on the lead (ms).
RADIO_DELAY_MS = 50.0
LEAD_MARGIN_MS = 15.0


def against_a_perfect_link(run, paper_yaml) -> tuple[float, str]:
    """The run's RMS over an offline run's from the same engagement, and what both were."""
    sitl = run.done().metrics
    assert sitl is not None, run.result.problem
    assert sitl["completed"], sitl
    data = load_runs([run.out_dir / "companion.mcap", run.out_dir / "bridge.mcap"])
    t_engage = data.guidance[0]["t_s"]
    truth = min(data.sim_states, key=lambda s: abs(s["t_s"] - t_engage))
    start = VehicleState(truth["north_m"], truth["east_m"], truth["yaw_rad"])
    offline = simulate(dataclasses.replace(load_scenario(paper_yaml), initial=start)).metrics()
    assert offline["completed"]
    ratio = sitl["xte_rms_m"] / offline["xte_rms_m"]
    return ratio, (
        f"{run.radio or 'clean'}: engaged at {t_engage:.2f} s, RMS {sitl['xte_rms_m']:.3f} m "
        f"over the link, {offline['xte_rms_m']:.3f} m offline from there ({ratio:.3f})"
    )


def lead_median_ms(run, *, may_be_zero: bool = False) -> float:
    """The run's median lead (ms). `may_be_zero`: a clean link's lead is the bridge's
    clock from a sample's stamp to the TIMESYNC answer behind its setpoint, and that clock
    moves in physics steps: an answer within its sample's step reads 0 (and a lead of 0 is
    not counted, so the median is None when every one was)."""
    stats = read_log(run.out_dir / "companion.mcap").topic("/companion/stats")
    lead = stats[-1][1]["lead_median_ms"]
    if lead is None and may_be_zero:
        return 0.0
    assert lead is not None, "the companion never measured the link's delay"
    return float(lead)


@pytest.mark.integration
@pytest.mark.slow
def test_the_paper_mission_over_a_lossy_delayed_link_stays_within_15_percent_of_clean(
    realtime_runs, paper_yaml
) -> None:
    # GIVEN the demo's loop in real time, on a clean link and with the radio, at once
    clean_run, radio_run = realtime_runs["clean"], realtime_runs["radio"]
    clean, clean_why = against_a_perfect_link(clean_run, paper_yaml)
    lossy, lossy_why = against_a_perfect_link(radio_run, paper_yaml)
    # THEN the radio really was in the way (about a fifth lost each way) ...
    stats = read_log(radio_run.out_dir / "bridge.mcap").topic("/bridge/stats")[-1][1]
    (radio,) = [c for url, c in stats["links"].items() if "loss=0.2" in url]
    for side in ("in", "out"):
        assert 0.15 < radio[f"{side}_dropped"] / radio[f"{side}_offered"] < 0.25, radio
    # ... the companion measured the delay (50 ms down, 50 ms up) and steered ahead of it ...
    radio_ms, clean_ms = lead_median_ms(radio_run), lead_median_ms(clean_run, may_be_zero=True)
    assert radio_ms >= 2 * RADIO_DELAY_MS - LEAD_MARGIN_MS, (radio_ms, clean_ms)
    assert radio_ms <= 2 * RADIO_DELAY_MS + clean_ms + LEAD_MARGIN_MS, (radio_ms, clean_ms)
    # ... both completed the mission, and the radio's distance-to-path RMS is within 15 %
    # of the clean link's (each against a perfect link from its own engagement)
    assert lossy <= 1.15 * clean, f"{lossy_why}; {clean_why}"

"""Link-delay compensation (companion.core.latency, companion.run.linkdelay): the autopilot's
clock from TIMESYNC round trips, the lead of a sample, and the sample moved forward."""

from __future__ import annotations

import math

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from companion.core.guidance import NavSample
from companion.core.latency import REBOOT_STEP_S, ClockSync, predict
from companion.run.linkdelay import PERIOD_S, LinkDelay


def test_one_round_trip_gives_the_remote_clock_and_the_lead_by_hand() -> None:
    # GIVEN a request sent at local 10.0 s, answered at 10.2 s with the remote time 105.1 s
    sync = ClockSync()
    assert sync.add(10.0, 10.2, 105.1)
    # THEN the remote clock read 105.1 s at 10.1 s (equal delays), and runs at local rate
    assert sync.rtt_s == pytest.approx(0.2)
    assert sync.remote_s(10.1) == pytest.approx(105.1)
    assert sync.remote_s(10.3) == pytest.approx(105.3)
    # ... so a sample stamped 105.0 s, in hand at local 10.3 s, is 0.3 s old, and its
    # setpoint needs 0.1 s more to arrive: lead 0.4 s
    assert sync.lead_s(105.0, 10.3, max_lead_s=1.0) == pytest.approx(0.4)
    # ... within [0, max_lead_s]
    assert sync.lead_s(105.0, 10.3, max_lead_s=0.25) == 0.25
    assert sync.lead_s(106.0, 10.3, max_lead_s=1.0) == 0.0


def test_the_fastest_round_trip_is_the_anchor() -> None:
    # GIVEN a quick round trip (20 ms) and a slow one held in a queue (500 ms, of which the
    # way back took 450 ms: its remote time is early for its midpoint)
    sync = ClockSync()
    sync.add(0.0, 0.02, 50.01)  # remote = local + 50
    sync.add(1.0, 1.5, 51.05)
    # THEN the estimate is the quick one's: the queue does not bias the clock
    assert sync.rtt_s == pytest.approx(0.02)
    assert sync.remote_s(2.0) == pytest.approx(52.0)


def test_the_rate_is_measured_once_the_round_trips_span_two_seconds() -> None:
    # GIVEN the bridge at --speedup 20: 20 remote seconds per local second, 10 ms each way
    sync = ClockSync()
    sync.add(0.0, 0.02, 0.2)  # remote read 0.2 s at local 0.01 s
    assert sync.rate == 1.0  # one trip: no rate yet
    sync.add(3.0, 3.02, 60.2)
    # THEN rate 20, and the uplink's 10 ms are 0.2 s of the remote clock
    assert sync.rate == pytest.approx(20.0)
    assert sync.lead_s(sync.remote_s(3.5) or 0.0, 3.5, max_lead_s=1.0) == pytest.approx(0.2)


def test_a_reboot_forgets_the_old_clock_and_impossible_trips_are_refused() -> None:
    sync = ClockSync()
    sync.add(0.0, 0.01, 500.0)
    # an answer from before the previous one by more than REBOOT_STEP_S: a new boot
    assert sync.add(1.0, 1.01, 500.0 - REBOOT_STEP_S - 1.0)
    assert sync.remote_s(1.005) == pytest.approx(497.0)
    # received before sent, a negative or non-finite remote time: nothing learnt
    for trip in ((2.0, 1.9, 10.0), (2.0, 2.1, -1.0), (2.0, 2.1, math.nan), (math.inf, 1.0, 1.0)):
        assert not sync.add(*trip)
    assert sync.remote_s(1.005) == pytest.approx(497.0)
    assert ClockSync().lead_s(1.0, 1.0, max_lead_s=1.0) == 0.0  # never synced: no lead


@given(
    offset_s=st.floats(-1e5, 1e5),
    delay_s=st.floats(0.0, 0.3),
    age_s=st.floats(0.0, 0.3),
    start_s=st.floats(0.0, 1e4),
)
def test_symmetric_delays_give_the_true_lead(
    offset_s: float, delay_s: float, age_s: float, start_s: float
) -> None:
    # the remote clock would read before its boot: not a clock a vehicle has
    assume(start_s + delay_s + offset_s >= 0.0)
    # GIVEN a link `delay_s` each way and clocks `offset_s` apart (remote = local + offset)
    sync = ClockSync()
    for k in range(4):
        sent = start_s + k * PERIOD_S
        sync.add(sent, sent + 2 * delay_s, sent + delay_s + offset_s)
    # WHEN a sample measured `age_s` ago (remote time) is in hand now
    now = start_s + 10.0
    stamp = now + offset_s - age_s
    # THEN its lead is its age plus the uplink's delay
    assert sync.lead_s(stamp, now, max_lead_s=10.0) == pytest.approx(age_s + delay_s, abs=1e-6)


def test_predict_moves_position_by_the_ground_velocity_and_heading_by_the_yaw_rate() -> None:
    s = NavSample(12.0, 1.0, 2.0, math.radians(179.0), 0.5, -0.2, water_speed_m_s=0.8)
    p = predict(s, yaw_rate_rad_s=math.radians(10.0), lead_s=0.2)
    assert (p.north_m, p.east_m) == pytest.approx((1.1, 1.96))
    assert p.yaw_rad == pytest.approx(math.radians(-179.0))  # 181 degrees, wrapped
    assert (p.t_s, p.vel_north_m_s, p.vel_east_m_s, p.water_speed_m_s) == (12.0, 0.5, -0.2, 0.8)
    assert predict(s, 1.0, 0.0) is s


def test_link_delay_asks_once_a_period_and_learns_only_its_own_answers() -> None:
    sent: list = []
    delay = LinkDelay(0.5, send=sent.append)
    delay.tick(100.0)
    delay.tick(100.5)  # not due yet
    assert len(sent) == 1
    ts1 = sent[0].ts1
    assert sent[0].tc1 == 0 and ts1 == 100_000_000_000
    # a request from the autopilot, and an answer to somebody else's: not learnt
    assert not delay.on_timesync(0, ts1, 100.1)
    assert not delay.on_timesync(5_000_000_000, ts1 + 1, 100.1)
    # the answer: 40 ms round trip, remote 5.02 s at local 100.02 s
    assert delay.on_timesync(5_020_000_000, ts1, 100.04)
    assert not delay.on_timesync(5_020_000_000, ts1, 100.05)  # a duplicate
    # a sample stamped 5.000 s (time_boot_ms 5000), in hand at local 100.05 s: age 0.05 s,
    # uplink 0.02 s
    assert delay.lead_s(5000, 100.05) == pytest.approx(0.07)
    delay.tick(101.0)
    assert len(sent) == 2
    delay.forget()  # the autopilot restarted
    assert delay.lead_s(5000, 100.05) == 0.0


def test_link_delay_off_sends_nothing_and_leads_nothing() -> None:
    sent: list = []
    delay = LinkDelay(0.0, send=sent.append)
    delay.tick(0.0)
    assert sent == [] and delay.lead_s(1000, 5.0) == 0.0
